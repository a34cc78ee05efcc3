"""Image synthesis (the camera hardware, a simulation cost): the ball's anti-aliased silhouette in a window
of each image, pixel noise and 8-bit quantisation, both cameras in one padded stack.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from .config import VisionConfig


@functools.lru_cache(maxsize=8)
def normalised_coords(n: int, f: float) -> np.ndarray:
    """(i - c) / f for the pixel indices i = 0 .. n-1 (read-only, cached per optics)."""
    out = (np.arange(n) - 0.5 * (n - 1)) / f
    out.setflags(write=False)
    return out


@functools.lru_cache(maxsize=2)
def _unit_rays(n: int, f: float) -> np.ndarray:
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
    rays = _unit_rays(n, f)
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
