"""The one-camera reference versions of the vision kernels: the simple model the stacked, two-camera kernels of
batbot.core.sensing.vision (render_stack, stack_moments) must reproduce. Kept here as the tests' oracles."""

from __future__ import annotations

import numpy as np

from batbot.core.sensing.vision.config import VisionConfig
from batbot.core.sensing.vision.moments import INDEX, Blob, dilate, touches_border
from batbot.core.sensing.vision.render import expose_sensor, normalised_coords, window_geometry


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
