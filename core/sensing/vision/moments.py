"""What the vision chip computes from an image: the threshold and the first moments (the centroid) of the
ball's blob, both cameras' windows in one pass.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from .config import VisionConfig

INDEX = np.arange(1024.0)  # pixel indices 0, 1, 2, ... (for the moments; image_size <= 1024)
INDEX.setflags(write=False)
_ONE_INDEX = np.stack([np.ones(1024), INDEX], axis=1)  # (1024, 2): rows (1, i), for the moments as matrix products
_ONE_INDEX.setflags(write=False)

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
