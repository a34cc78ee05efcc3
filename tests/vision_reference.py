"""The numpy reference of the vision kernels, kept here as the tests' oracles: the model in plain Python and numpy
(window geometry, the one-camera render_window and blob_moments) and the stacked two-camera numpy path (render_stack,
stack_moments) that the compiled kernels of batbot.core.sensing.vision.frame_pipeline must reproduce."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from batbot.core.sensing.vision.config import VisionConfig
from batbot.core.sensing.vision.frame_pipeline import normalised_coords, unit_rays

INDEX = np.arange(1024.0)  # pixel indices 0, 1, 2, ... (for the moments; image_size <= 1024)
INDEX.setflags(write=False)

@dataclass(frozen=True)
class Blob:
    """The first moments of the thresholded blob in one image."""

    pixel_count: int  # pixels above threshold
    u: float  # px, centroid column
    v: float  # px, centroid row
    partial: bool  # the blob touches the image border: part of it is outside, the centroid is biased


def dilate(mask: np.ndarray) -> np.ndarray:
    """The mask grown by one pixel (3x3 neighbourhood) within its last two axes (an image or a stack)."""
    rows = mask.copy()
    rows[..., 1:, :] |= mask[..., :-1, :]
    rows[..., :-1, :] |= mask[..., 1:, :]
    out = rows.copy()
    out[..., 1:] |= rows[..., :-1]
    out[..., :-1] |= rows[..., 1:]
    return out


def touches_border(mask: np.ndarray, u0: int, v0: int, n: int) -> bool:
    """Whether the thresholded blob `mask` of a window at (u0, v0) px touches the border of an n px image."""
    h, w = mask.shape
    return bool((u0 == 0 and mask[:, 0].any()) or (v0 == 0 and mask[0, :].any())
                or (u0 + w == n and mask[:, -1].any()) or (v0 + h == n and mask[-1, :].any()))


def _silhouette_box(f: float, c: float, n: int, x: float, y: float, z: float, rho: float,
                    ) -> tuple[int, int, int, int] | None:
    """Pixel bounds (u0, u1, v0, v1), inclusive, of the sphere's image (an ellipse) plus a 1.5 px rim for the
    anti-aliasing, clipped to the image; None when it misses the image. Ball centre (x, y, z) in the camera
    frame, angular radius rho. Along the radial line the ellipse spans f tan(alpha -+ rho); its semi-axes
    are a = f sin(rho) cos(rho) / (cos²alpha - sin²rho) (radial) and b = f sin(rho) / sqrt(cos²alpha - sin²rho)."""
    r_xy = math.hypot(x, y)
    alpha = math.atan2(r_xy, z)
    den = math.cos(alpha) ** 2 - math.sin(rho) ** 2
    if alpha + rho >= 0.5 * math.pi - 1e-6 or den <= 0.0:  # the silhouette is unbounded: take the whole image
        return 0, n - 1, 0, n - 1
    cphi, sphi = (x / r_xy, y / r_xy) if r_xy > 0.0 else (1.0, 0.0)
    r_centre = 0.5 * f * (math.tan(alpha + rho) + math.tan(alpha - rho))
    a = f * math.sin(rho) * math.cos(rho) / den
    b = f * math.sin(rho) / math.sqrt(den)
    half_u = math.sqrt((a * cphi) ** 2 + (b * sphi) ** 2) + 1.5
    half_v = math.sqrt((a * sphi) ** 2 + (b * cphi) ** 2) + 1.5
    uc, vc = c + r_centre * cphi, c + r_centre * sphi
    u0, u1 = max(0, math.floor(uc - half_u)), min(n - 1, math.ceil(uc + half_u))
    v0, v1 = max(0, math.floor(vc - half_v)), min(n - 1, math.ceil(vc + half_v))
    if u0 > u1 or v0 > v1:
        return None
    return u0, u1, v0, v1


def window_geometry(config: VisionConfig, camera_p_ball: tuple[float, float, float], f: float, c: float,
                     ) -> tuple[tuple[int, int, int, int], tuple[float, float, float], float, float] | None:
    """What the renderers need of one camera's view of the ball (centre `camera_p_ball`, m, camera frame):
    the window box (u0, u1, v0, v1) px, the unit direction e to the ball centre, and the affine map of a
    pixel's angle gamma (rad) to its noise-free grey level before clipping, grey = scale * gamma + offset;
    None when no pixel of the image can see the ball (behind the camera or outside the image). f, c: the
    config's focal length and principal point (px), passed in because the config's properties recompute them."""
    x, y, z = camera_p_ball
    dist = math.sqrt(x * x + y * y + z * z)
    radius = config.ball_radius
    if z <= radius or dist <= radius * 1.0001:
        return None
    rho = math.asin(radius / dist)  # angular radius, rad
    xn, yn = x / z, y / z
    stretch = 1.0 + xn * xn + yn * yn  # radial image scale of an off-axis direction, relative to f
    box = _silhouette_box(f, c, config.image_size, x, y, z, rho)
    if box is None:
        return None
    # grey = background + contrast * clip(0.5 + k (rho - gamma), 0, 1), k = px per rad near the blob (geometric
    # mean of the radial and tangential image scales); the clip is applied by the renderer.
    bg, contrast = config.background_level, config.ball_level - config.background_level
    k = f * stretch**0.75
    return box, (x / dist, y / dist, z / dist), -contrast * k, bg + contrast * (0.5 + k * rho)



def expose_sensor(config: VisionConfig, img: np.ndarray, rng: np.random.Generator | None, quantise: bool) -> None:
    """In place, on noise-free grey levels before the clip (one image or a stack): clip to the background and
    ball levels, add the pixel noise (when `rng` is given; one draw for the whole array) and quantise."""
    np.maximum(img, config.background_level, out=img)
    np.minimum(img, config.ball_level, out=img)
    if rng is not None and config.pixel_noise_sd > 0:
        noise = rng.standard_normal(img.shape)
        noise *= config.pixel_noise_sd
        img += noise
    if quantise:
        np.rint(img, out=img)
        np.maximum(img, 0.0, out=img)
        np.minimum(img, 2**config.bit_depth - 1, out=img)


def render_window(config: VisionConfig, camera_p_ball: tuple[float, float, float],
                  rng: np.random.Generator | None = None, quantise: bool = True,
                  ) -> tuple[np.ndarray, int, int] | None:
    """Render the ball into the window of the image that can contain it (one camera: the simple reference
    of `render_stack`).

    camera_p_ball: ball centre in the camera frame (m). Returns (window, u0, v0): window[v - v0, u - u0] is
    the grey level (float64; integral after quantisation) of pixel (u, v); None when no pixel of the image
    can see the ball (behind the camera or outside the image). Noise is added when `rng` is given.
    """
    geometry = window_geometry(config, camera_p_ball, config.focal_px, config.principal_point)
    if geometry is None:
        return None
    (u0, u1, v0, v1), (ex, ey, ez), scale, offset = geometry
    coords = normalised_coords(config.image_size, config.focal_px)
    un, vn = coords[u0:u1 + 1], coords[v0:v1 + 1]  # normalised image coordinates of the columns and rows
    img = (ex * un)[None, :] + (ey * vn + ez)[:, None]  # ray . e for the rays (un, vn, 1), not normalised
    norm = (un * un)[None, :] + (vn * vn + 1.0)[:, None]
    np.sqrt(norm, out=norm)
    img /= norm
    np.minimum(img, 1.0, out=img)
    np.arccos(img, out=img)  # gamma: angle of each pixel's ray from the ball centre, rad
    img *= scale
    img += offset
    expose_sensor(config, img, rng, quantise)
    return img, u0, v0




def blob_moments(config: VisionConfig, window: np.ndarray, u0: int, v0: int) -> Blob | None:
    """Threshold the window and take its first moments (one camera: the simple reference of `stack_moments`).
    None when fewer than `min_pixels` are above."""
    mask = window > config.threshold
    count = int(np.count_nonzero(mask))
    if count < config.min_pixels:
        return None
    if config.moments == "grey":
        w = window - config.background_level
        w *= dilate(mask)
    else:
        w = mask.astype(float)
    cols, rows = w.sum(axis=0), w.sum(axis=1)
    m00 = float(cols.sum())
    if m00 <= 0.0:  # only with a pathological noise draw
        return None
    u = u0 + float(cols @ INDEX[:cols.size]) / m00
    v = v0 + float(rows @ INDEX[:rows.size]) / m00
    return Blob(count, u, v, touches_border(mask, u0, v0, config.image_size))


_ONE_INDEX = np.stack([np.ones(1024), INDEX], axis=1)  # (1024, 2): rows (1, i), the moments as matrix products


def render_stack(config: VisionConfig, camera_p_balls: list[tuple[float, float, float] | None],
                 rng: np.random.Generator | None = None, quantise: bool = True,
                 ) -> tuple[np.ndarray | None, list[tuple[int, int] | None]]:
    """Render several cameras' windows at once, as one stack of a common size (the 1 kHz path).

    camera_p_balls: per camera, the ball centre in its camera frame (m), or None for a camera that sees
    nothing. Returns (stack, origins): origins[i] is (u0, v0) of camera i's window, or None when it sees
    nothing (as `render_window`), and stack (k, H, W) holds the windows of the k cameras with an origin, in
    order (None when k = 0): stack[j, v - v0, u - u0] is the grey level of pixel (u, v). Every window has the
    largest camera's size (H, W), moved inward where it would cross the image border; the extra pixels are
    background plus noise, as the image is there. The model is `render_window`'s (without noise the pixels
    agree to ~1e-9 grey levels, float64 rounding of cos(gamma) near 1, and are the same integers once
    quantised); the numpy work is ~15 calls for all cameras: cos(gamma) is one matrix product per camera
    with a cached table of unit pixel rays, the rest runs on the whole stack.
    """
    f, c, n = config.focal_px, config.principal_point, config.image_size
    views = [None if p is None else window_geometry(config, p, f, c) for p in camera_p_balls]
    live = [g for g in views if g is not None]
    if not live:
        return None, [None] * len(views)
    h = max([box[3] - box[2] for box, *_ in live]) + 1
    w = max([box[1] - box[0] for box, *_ in live]) + 1
    rays = unit_rays(n, f)
    img = np.empty((len(live), h, w))
    origins: list[tuple[int, int]] = []
    for j, ((u0, _, v0, _), e, _, _) in enumerate(live):
        u0, v0 = min(u0, n - w), min(v0, n - h)  # the common size stays inside the image
        origins.append((u0, v0))
        np.matmul(rays[v0:v0 + h, u0:u0 + w], e, out=img[j])  # cos(gamma) of each pixel's ray to the ball centre
    np.minimum(img, 1.0, out=img)
    np.arccos(img, out=img)  # gamma, rad
    for j, (_, _, scale, offset) in enumerate(live):  # grey before the clip: per camera (its own k and rho)
        layer = img[j]
        layer *= scale
        layer += offset
    expose_sensor(config, img, rng, quantise)  # one noise draw for all cameras
    it = iter(origins)
    return img, [None if g is None else next(it) for g in views]


@functools.lru_cache(maxsize=256)
def _window_frames(k: int, h: int, w: int) -> np.ndarray:
    """Flat (k h w,) mask of the border pixels (first and last row and column) of k windows of h x w (read-only,
    cached per stack shape)."""
    frame = np.zeros((k, h, w), bool)
    frame[:, [0, -1], :] = True
    frame[:, :, [0, -1]] = True
    frame = frame.reshape(-1)
    frame.setflags(write=False)
    return frame


def _dilate_stack(mask: np.ndarray) -> np.ndarray:
    """`dilate` of a stack (k, H, W) of masks in a few contiguous numpy calls. When no mask touches its
    window's border (one test: a dot product with the border pixels), the growth runs on the flat array: a
    shift by one pixel or one row then never carries a pixel into another row or window."""
    k, h, w = mask.shape
    flat = mask.reshape(-1)
    if h < 3 or w < 3 or np.dot(flat, _window_frames(k, h, w)):
        return dilate(mask)
    rows = flat.copy()
    rows[1:] |= flat[:-1]
    rows[:-1] |= flat[1:]
    out = rows.copy()
    out[w:] |= rows[:-w]
    out[:-w] |= rows[w:]
    return out.reshape(k, h, w)


def stack_moments(config: VisionConfig, stack: np.ndarray, origins: list[tuple[int, int] | None],
                  ) -> list[tuple[int, float, float, bool] | None]:
    """`blob_moments` of every window of a `render_stack` stack (k, H, W) at once, with the same definition
    (threshold; grey: weights grey - background on the mask grown by one pixel; binary: the mask) in a fixed
    number of numpy calls for all windows. origins: `render_stack`'s, per camera (u0, v0) px or None (no
    window: no layer). Per camera (pixel_count, u px, v px, partial) as plain values, or None."""
    k, h, w = stack.shape
    mask = stack > config.threshold
    if config.moments == "grey":
        weights = stack - config.background_level
        weights *= _dilate_stack(mask)
    else:
        weights = mask
    # Two matrix products give every window's (m00, m10, m01): per row (sum, sum of u) = weights @ [1, u],
    # then [1, v] @ those over the rows.
    moments = (_ONE_INDEX[:h].T @ (weights @ _ONE_INDEX[:w])).tolist()  # (k, 2, 2): [[m00, m10], [m01, .]]
    n, layer = config.image_size, 0
    out: list[tuple[int, float, float, bool] | None] = []
    for origin in origins:
        if origin is None:
            out.append(None)
            continue
        u0, v0 = origin
        (m00, m10), (m01, _) = moments[layer]
        m = mask[layer]
        layer += 1
        count = int(np.count_nonzero(m))
        if count < config.min_pixels or m00 <= 0.0:  # m00 <= 0: only with a pathological noise draw
            out.append(None)
            continue
        on_edge = u0 == 0 or v0 == 0 or u0 + w == n or v0 + h == n  # the cheap test first
        partial = on_edge and touches_border(m, u0, v0, n)
        out.append((count, u0 + m10 / m00, v0 + m01 / m00, partial))
    return out
