"""Images for every stage: matplotlib's Agg backend, the image formats a path may name, atomic saving, and the strobe
sheet of a trial's TinyRenderer frames. (The paper's figures drawn from a trial log are the report's:
core/reporting/figures.py.)"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .atomic import write_atomic
from .errors import InputError


def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


# matplotlib's file types that are not image files: LaTeX code (it needs a TeX system), RGBA bytes without a header
NOT_IMAGES = ("pgf", "raw", "rgba")


def image_suffixes() -> list[str]:
    """The suffixes `save` writes as an image: '.png', '.pdf', '.svg', ... (matplotlib's, but NOT_IMAGES)."""
    pyplot()
    from matplotlib.figure import Figure

    return [f".{kind}" for kind in Figure().canvas.get_supported_filetypes() if kind not in NOT_IMAGES]


def check_image_path(path: Path, field: str = "--out") -> None:
    """InputError naming `field` unless `path` ends in one of image_suffixes() (any case)."""
    suffixes = image_suffixes()
    if Path(path).suffix.lower() not in suffixes:
        raise InputError(field, f"{str(path)!r} does not end in an image suffix; use {', '.join(suffixes)}")


def save(fig, path: Path) -> Path:
    """Atomically: a temporary file beside the target, then rename; in the format of its suffix (PNG without one)."""
    plt = pyplot()
    kind = Path(path).suffix.lstrip(".").lower() or "png"
    try:
        return write_atomic(path, lambda tmp: fig.savefig(tmp, dpi=110, format=kind))
    finally:
        plt.close(fig)


def strobe_sheet(frames: list[tuple[float, np.ndarray]], row: dict, path: Path) -> Path:
    """The paper's Fig. 10: the swing as a sequence of pictures 30 ms apart (PyBullet TinyRenderer)."""
    plt = pyplot()
    cols = min(len(frames), 5)
    rows = int(np.ceil(len(frames) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.6 * rows), squeeze=False)
    start = row.get("swing_start_t", frames[0][0])
    for ax in axes.ravel():
        ax.axis("off")
    for ax, (t, image) in zip(axes.ravel(), frames, strict=False):
        ax.imshow(image)
        ax.set_title(f"{(t - start) * 1000:.0f} ms", fontsize=9)
    outcome = str(row.get("outcome", ""))
    fig.suptitle(f"throw {row.get('throw_id')}: {outcome} ({row.get('variant')}, {row.get('estimator')}); "
                 "frames 30 ms apart from swing start")
    fig.tight_layout()
    return save(fig, path)


# ---- the paper's figures from one logged trial (an MCAP read with trial_log.read_log) -------------------
