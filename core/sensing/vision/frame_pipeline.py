"""The compiled 1 kHz vision kernels (numba, cached once per machine): both cameras' windows laid out, rendered
into preallocated buffers (one call per tick) and their moments taken with the host's step (one more: host_frame).

The model is exactly `render.window_geometry` + the stacked numpy renderer and moments kept as the tests' oracles
(tests/vision_reference.py: `render_stack`, `stack_moments`): the same window boxes, the same common window size
(so the pixel-noise draw between the two calls has the same shape and values), the same float operations in the
same order per pixel. Grey moments of quantised images are sums of integers (exact in float64 in any order), so
the centroids agree bit for bit; a pixel could differ only where a rounding of acos lands within 1e-13 grey levels
of a quantisation step.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from ...compile_cache import njit  # numba's, its cache once per machine

# Columns of a layout row (per camera): the window box, the unit direction to the ball centre, the grey map
U0, U1, V0, V1, EX, EY, EZ, SCALE, OFFSET, SEES = range(10)
LAYOUT_COLUMNS = 10
# Columns of a blob row (per camera)
COUNT, M00, M10, M01, PARTIAL, FOUND = range(6)
BLOB_COLUMNS = 6


@functools.lru_cache(maxsize=8)
def normalised_coords(n: int, f: float) -> np.ndarray:
    """(i - c) / f for the pixel indices i = 0 .. n-1 (read-only, cached per optics)."""
    out = (np.arange(n) - 0.5 * (n - 1)) / f
    out.setflags(write=False)
    return out


@functools.lru_cache(maxsize=2)
def unit_rays(n: int, f: float) -> np.ndarray:
    """(n, n, 3): the unit direction, camera frame, of every pixel's ray [v, u] (read-only, cached per optics:
    0.4 MB at 128 px), so that a window's cos(gamma) to the ball direction e is one matrix product rays[window] @ e."""
    coords = normalised_coords(n, f)
    norms = np.sqrt((coords * coords)[None, :] + (coords * coords + 1.0)[:, None])  # |(un, vn, 1)|
    out = np.empty((n, n, 3))
    out[..., 0] = coords[None, :] / norms
    out[..., 1] = coords[:, None] / norms
    out[..., 2] = 1.0 / norms
    out.setflags(write=False)
    return out


@njit(cache=True)
def silhouette_box(f, c, n, x, y, z, rho):
    """`render._silhouette_box`: (found, u0, u1, v0, v1) px of the sphere's image plus a 1.5 px rim, clipped."""
    r_xy = math.hypot(x, y)
    alpha = math.atan2(r_xy, z)
    den = math.cos(alpha) ** 2 - math.sin(rho) ** 2
    if alpha + rho >= 0.5 * math.pi - 1e-6 or den <= 0.0:
        return True, 0, n - 1, 0, n - 1
    if r_xy > 0.0:
        cphi, sphi = x / r_xy, y / r_xy
    else:
        cphi, sphi = 1.0, 0.0
    r_centre = 0.5 * f * (math.tan(alpha + rho) + math.tan(alpha - rho))
    a = f * math.sin(rho) * math.cos(rho) / den
    b = f * math.sin(rho) / math.sqrt(den)
    half_u = math.sqrt((a * cphi) ** 2 + (b * sphi) ** 2) + 1.5
    half_v = math.sqrt((a * sphi) ** 2 + (b * cphi) ** 2) + 1.5
    uc, vc = c + r_centre * cphi, c + r_centre * sphi
    u0, u1 = max(0, math.floor(uc - half_u)), min(n - 1, math.ceil(uc + half_u))
    v0, v1 = max(0, math.floor(vc - half_v)), min(n - 1, math.ceil(vc + half_v))
    if u0 > u1 or v0 > v1:
        return False, 0, 0, 0, 0
    return True, u0, u1, v0, v1


@njit(cache=True)
def layout_windows(cams, sees, f, c, n, radius, bg, contrast, layout):
    """Lay out the windows of both cameras: `cams` (2, 3) m the ball centre in each camera frame, `sees` (2,) bool
    (False: hidden or blind). Fills `layout` (2, LAYOUT_COLUMNS) as `render.window_geometry` per camera, with the
    box moved inward to the common size; returns (k, h, w): the cameras with a window and the common size."""
    k, h, w = 0, 0, 0
    for i in range(2):
        layout[i, SEES] = 0.0
        if not sees[i]:
            continue
        x, y, z = cams[i, 0], cams[i, 1], cams[i, 2]
        dist = math.sqrt(x * x + y * y + z * z)
        if z <= radius or dist <= radius * 1.0001:
            continue
        rho = math.asin(radius / dist)
        xn, yn = x / z, y / z
        stretch = 1.0 + xn * xn + yn * yn
        found, u0, u1, v0, v1 = silhouette_box(f, c, n, x, y, z, rho)
        if not found:
            continue
        kk = f * stretch ** 0.75
        layout[i, U0], layout[i, U1], layout[i, V0], layout[i, V1] = u0, u1, v0, v1
        layout[i, EX], layout[i, EY], layout[i, EZ] = x / dist, y / dist, z / dist
        layout[i, SCALE], layout[i, OFFSET] = -contrast * kk, bg + contrast * (0.5 + kk * rho)
        layout[i, SEES] = 1.0
        h, w = max(h, v1 - v0 + 1), max(w, u1 - u0 + 1)
        k += 1
    for i in range(2):
        if layout[i, SEES] != 0.0:
            layout[i, U0] = min(layout[i, U0], n - w)  # the common size stays inside the image
            layout[i, V0] = min(layout[i, V0], n - h)
    return k, h, w


@njit(cache=True)
def expose_layout(x, y, z, hidden, blind0, blind1, heads, mounts, f, c, n, radius, bg, contrast, cams, sees, layout):
    """`layout_windows` of the ball centre (x, y, z) m (world) as both heads see it: a head sees it unless it is
    `hidden` (not yet in the field) or the head is blind (camera loss); then the ball in its camera frame is
    geometry.world_to_camera's (the mount `mounts` (2, 3) m, the head's true pan and tilt, columns PAN, TILT of `heads`:
    the same floats) into cams (2, 3). Returns layout_windows' (k, h, w)."""
    for i in range(2):
        sees[i] = not (hidden or (blind1 if i else blind0))
        if sees[i]:
            pan, tilt = heads[i, PAN], heads[i, TILT]
            cp, sp, ct, st = math.cos(pan), math.sin(pan), math.cos(tilt), math.sin(tilt)
            dx, dy, dz = x - mounts[i, 0], y - mounts[i, 1], z - mounts[i, 2]
            cams[i, 0] = sp * dx - cp * dy
            cams[i, 1] = cp * st * dx + sp * st * dy - ct * dz
            cams[i, 2] = cp * ct * dx + sp * ct * dy + st * dz
    return layout_windows(cams, sees, f, c, n, radius, bg, contrast, layout)


@njit(cache=True)
def render_windows(layout, h, w, rays, noise, noise_sd, bg, ball, top, quantise, pixels):
    """Render the laid-out windows into `pixels` (k, h, w), layers in camera order, with the pixel `noise`
    (k, h, w) already drawn (`expose_sensor`'s clip, noise and quantisation, per pixel).

    grey = clip(scale acos(cos gamma) + offset, bg, ball) is decided without the acos wherever the clip decides it:
    the pixels whose angle lies more than 1e-9 rad inside the saturated disc or outside the anti-aliased rim (all
    but a ring about a pixel wide); a margin a million times acos's rounding, so the grey levels are the same."""
    layer = 0
    for i in range(2):
        if layout[i, SEES] == 0.0:
            continue
        u0, v0 = int(layout[i, U0]), int(layout[i, V0])
        ex, ey, ez = layout[i, EX], layout[i, EY], layout[i, EZ]
        scale, offset = layout[i, SCALE], layout[i, OFFSET]
        gamma_ball, gamma_bg = (ball - offset) / scale, (bg - offset) / scale  # rad: the clip's edges (scale < 0)
        cos_ball = math.cos(gamma_ball - 1e-9) if gamma_ball - 1e-9 > 0.0 else 2.0  # above: surely ball level
        cos_bg = math.cos(gamma_bg + 1e-9) if gamma_bg + 1e-9 < math.pi else -2.0  # below: surely background
        for r in range(h):
            for s in range(w):
                cg = rays[v0 + r, u0 + s, 0] * ex + rays[v0 + r, u0 + s, 1] * ey + rays[v0 + r, u0 + s, 2] * ez
                if cg < cos_bg:
                    g = bg
                elif cg > cos_ball:
                    g = ball
                else:
                    g = math.acos(min(cg, 1.0)) * scale + offset
                    g = min(max(g, bg), ball)
                if noise_sd > 0.0:
                    g += noise[layer, r, s] * noise_sd
                if quantise:
                    g = min(max(np.rint(g), 0.0), top)
                pixels[layer, r, s] = g
        layer += 1


@njit(cache=True)
def window_moments(layout, h, w, pixels, threshold, grey, bg, n, mask, grown, blobs):
    """The moments of every rendered window into `blobs` (2, BLOB_COLUMNS): pixel count above threshold, m00,
    m10, m01 (window coordinates; grey: weights grey - background on the mask grown by one pixel within the
    window, binary: the mask), partial (the blob touches the image border). `mask`, `grown` (h, w) are scratch.
    The growth is separable (a 3-pixel OR along the rows, then along the columns) and only the mask's bounding
    box plus one pixel can carry weight."""
    layer = 0
    for i in range(2):
        blobs[i, FOUND] = 0.0
        if layout[i, SEES] == 0.0:
            continue
        u0, v0 = int(layout[i, U0]), int(layout[i, V0])
        img = pixels[layer]
        layer += 1
        count, r_lo, r_hi, s_lo, s_hi = 0, h, -1, w, -1
        for r in range(h):
            for s in range(w):
                on = img[r, s] > threshold
                mask[r, s] = on
                if on:
                    count += 1
                    r_lo, r_hi, s_lo, s_hi = min(r_lo, r), max(r_hi, r), min(s_lo, s), max(s_hi, s)
        m00 = m10 = m01 = 0.0
        if count > 0:
            r_lo, r_hi = max(r_lo - 1, 0), min(r_hi + 1, h - 1)
            s_lo, s_hi = max(s_lo - 1, 0), min(s_hi + 1, w - 1)
            for r in range(r_lo, r_hi + 1):  # rows grown: OR of the pixel and its left and right neighbours
                for s in range(s_lo, s_hi + 1):
                    grown[r, s] = mask[r, s] or (s > 0 and mask[r, s - 1]) or (s + 1 < w and mask[r, s + 1])
            for r in range(r_lo, r_hi + 1):
                for s in range(s_lo, s_hi + 1):
                    if grey:
                        near = grown[r, s] or (r > r_lo and grown[r - 1, s]) or (r < r_hi and grown[r + 1, s])
                        weight = (img[r, s] - bg) if near else 0.0
                    else:
                        weight = 1.0 if mask[r, s] else 0.0
                    m00 += weight
                    m10 += weight * s
                    m01 += weight * r
        partial = False
        if count > 0 and (u0 == 0 or v0 == 0 or u0 + w == n or v0 + h == n):
            for r in range(h):
                partial = partial or (u0 == 0 and mask[r, 0]) or (u0 + w == n and mask[r, w - 1])
            for s in range(w):
                partial = partial or (v0 == 0 and mask[0, s]) or (v0 + h == n and mask[h - 1, s])
        blobs[i, COUNT], blobs[i, M00], blobs[i, M10], blobs[i, M01] = count, m00, m10, m01
        blobs[i, PARTIAL] = 1.0 if partial else 0.0
        blobs[i, FOUND] = 1.0


# ---- the host's step: servo, rays, outliers, stereo --------------------------------------------------------------
# Columns of a head's state row
PAN, TILT, PAN_RATE, TILT_RATE, TARGET_PAN, TARGET_TILT, TARGET_RATE_PAN, TARGET_RATE_TILT, FRAMES_SINCE = range(9)
HEAD_COLUMNS = 9  # TARGET_PAN is NaN until a target was seen
# Columns of a camera's measurement row
CAM_U, CAM_V, CAM_PAN, CAM_TILT, CAM_COUNT, CAM_PARTIAL, CAM_OUTLIER = range(7)
CAM_COLUMNS = 7
# What the host step found
MEASURED, NOT_IN_VIEW, CAMERA_LOST = range(3)
TWO_PI = 2.0 * math.pi


@njit(cache=True)
def _wrap(a):
    return (a + math.pi) % TWO_PI - math.pi


@njit(cache=True)
def _to_world(pan, tilt, x, y, z):
    """geometry.camera_to_world_dir."""
    cp, sp, ct, st = math.cos(pan), math.sin(pan), math.cos(tilt), math.sin(tilt)
    return (sp * x + cp * st * y + cp * ct * z, -cp * x + sp * st * y + sp * ct * z, -ct * y + st * z)


@njit(cache=True)
def _motor_step(angle, rate, rate_cmd, dv, max_speed, lo, hi, dt):
    """stereo._motor_step: one frame of a DD motor following a rate command within its limits."""
    change = rate_cmd - rate
    new_rate = rate + (dv if change > dv else -dv if change < -dv else change)
    new_rate = max_speed if new_rate > max_speed else -max_speed if new_rate < -max_speed else new_rate
    new_angle = angle + 0.5 * (rate + new_rate) * dt
    if new_angle <= lo:
        return lo, 0.0
    if new_angle >= hi:
        return hi, 0.0
    return new_angle, new_rate


@njit(cache=True)
def _servo(head, seen, dx, dy, dz, pan_m, tilt_m, servo):
    """StereoVision._servo on a head's state row: servo = (dt, rate gain, dv, kp, kff, max speed, pan lo, pan hi,
    tilt lo, tilt hi)."""
    dt, gain, dv, kp, kff, vmax = servo[0], servo[1], servo[2], servo[3], servo[4], servo[5]
    head[FRAMES_SINCE] += 1.0
    err_pan = err_tilt = 0.0
    if seen:
        tp, tt = math.atan2(dy, dx), math.atan2(dz, math.hypot(dx, dy))
        if not math.isnan(head[TARGET_PAN]):
            span = head[FRAMES_SINCE] * dt
            head[TARGET_RATE_PAN] += gain * (_wrap(tp - head[TARGET_PAN]) / span - head[TARGET_RATE_PAN])
            head[TARGET_RATE_TILT] += gain * ((tt - head[TARGET_TILT]) / span - head[TARGET_RATE_TILT])
        head[TARGET_PAN], head[TARGET_TILT], head[FRAMES_SINCE] = tp, tt, 0.0
        err_pan, err_tilt = _wrap(tp - pan_m), tt - tilt_m
    head[PAN], head[PAN_RATE] = _motor_step(head[PAN], head[PAN_RATE], kff * head[TARGET_RATE_PAN] + kp * err_pan,
                                            dv, vmax, servo[6], servo[7], dt)
    head[TILT], head[TILT_RATE] = _motor_step(head[TILT], head[TILT_RATE],
                                              kff * head[TARGET_RATE_TILT] + kp * err_tilt, dv, vmax, servo[8],
                                              servo[9], dt)


@njit(cache=True)
def host_step(heads, layout, blobs, min_pixels, enc, outliers, p_outlier, top, f, c, servo, lost, mounts, cams,
              found):
    """The host's part of a frame after the moments: per camera the encoder readings at capture (true + enc), the
    blob's centroid and its world direction, the servo step of the head; then, unless `lost` or a camera has no
    blob, the outliers (outliers: this tick's uniforms [is, u, v] x 2) and the midpoint of the two rays from the
    believed `mounts`. Fills cams (2, CAM_COLUMNS) and found = (x, y, z, ray gap); returns MEASURED, NOT_IN_VIEW
    or CAMERA_LOST."""
    seen = [False, False]
    dirs = [(0.0, 0.0, 0.0), (0.0, 0.0, 0.0)]
    for i in range(2):
        pan_m, tilt_m = heads[i, PAN] + enc[2 * i], heads[i, TILT] + enc[2 * i + 1]
        count, m00 = blobs[i, COUNT], blobs[i, M00]
        seen[i] = layout[i, SEES] != 0.0 and blobs[i, FOUND] != 0.0 and count >= min_pixels and m00 > 0.0
        dx = dy = dz = 0.0
        if seen[i]:
            u, v = layout[i, U0] + blobs[i, M10] / m00, layout[i, V0] + blobs[i, M01] / m00
            dx, dy, dz = _to_world(pan_m, tilt_m, (u - c) / f, (v - c) / f, 1.0)
            cams[i, CAM_U], cams[i, CAM_V], cams[i, CAM_COUNT] = u, v, count
            cams[i, CAM_PARTIAL] = blobs[i, PARTIAL]
        dirs[i] = (dx, dy, dz)
        _servo(heads[i], seen[i], dx, dy, dz, pan_m, tilt_m, servo)
        cams[i, CAM_PAN], cams[i, CAM_TILT] = pan_m, tilt_m
    if lost:
        return CAMERA_LOST
    if not (seen[0] and seen[1]):
        return NOT_IN_VIEW
    for i in range(2):
        outlier = outliers[3 * i] < p_outlier
        cams[i, CAM_OUTLIER] = 1.0 if outlier else 0.0
        if outlier:
            u, v = outliers[3 * i + 1] * top, outliers[3 * i + 2] * top
            cams[i, CAM_U], cams[i, CAM_V] = u, v
            dirs[i] = _to_world(cams[i, CAM_PAN], cams[i, CAM_TILT], (u - c) / f, (v - c) / f, 1.0)
    _midpoint(mounts, dirs[0], dirs[1], found)
    return MEASURED


@njit(cache=True)
def host_frame(layout, h, w, pixels, threshold, grey, bg, n, mask, grown, blobs, heads, min_pixels, enc, outliers,
               p_outlier, top, f, c, servo, lost, mounts, cams, found):
    """What the host computes from one frame pair, in one call: the moments of the windows in pixels (k, h, w) into
    blobs (window_moments, on the first h w pixels of the flat scratch mask and grown), or, when pixels holds no
    window (k = 0: neither camera sees the ball), every blob not found; then host_step (its arguments and result)."""
    if pixels.shape[0] > 0:
        window_moments(layout, h, w, pixels, threshold, grey, bg, n, mask[:h * w].reshape((h, w)),
                       grown[:h * w].reshape((h, w)), blobs)
    else:
        for i in range(2):
            blobs[i, FOUND] = 0.0
    return host_step(heads, layout, blobs, min_pixels, enc, outliers, p_outlier, top, f, c, servo, lost, mounts,
                     cams, found)


@njit(cache=True)
def _midpoint(mounts, d1, d2, found):
    """geometry.midpoint: the midpoint of the common perpendicular of the rays from mounts[0] along d1 and from
    mounts[1] along d2 (not unit) into found[:3], its length into found[3]."""
    n1 = math.sqrt(d1[0] * d1[0] + d1[1] * d1[1] + d1[2] * d1[2])
    n2 = math.sqrt(d2[0] * d2[0] + d2[1] * d2[1] + d2[2] * d2[2])
    ax, ay, az = d1[0] / n1, d1[1] / n1, d1[2] / n1
    bx, by, bz = d2[0] / n2, d2[1] / n2, d2[2] / n2
    wx, wy, wz = mounts[0, 0] - mounts[1, 0], mounts[0, 1] - mounts[1, 1], mounts[0, 2] - mounts[1, 2]
    b = ax * bx + ay * by + az * bz
    d = ax * wx + ay * wy + az * wz
    e = bx * wx + by * wy + bz * wz
    den = 1.0 - b * b
    if den < 1e-12:
        s, t = 0.0, e
    else:
        s, t = (b * e - d) / den, (e - b * d) / den
    p1x, p1y, p1z = mounts[0, 0] + s * ax, mounts[0, 1] + s * ay, mounts[0, 2] + s * az
    p2x, p2y, p2z = mounts[1, 0] + t * bx, mounts[1, 1] + t * by, mounts[1, 2] + t * bz
    found[3] = math.sqrt((p1x - p2x) ** 2 + (p1y - p2y) ** 2 + (p1z - p2z) ** 2)
    found[0], found[1], found[2] = 0.5 * (p1x + p2x), 0.5 * (p1y + p2y), 0.5 * (p1z + p2z)
