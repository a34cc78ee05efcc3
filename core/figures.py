"""Figures drawn from trials (PNG, matplotlib's Agg backend), like the paper's."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(fig, path: Path) -> Path:
    """Atomically: a temporary PNG beside the target, then rename."""
    plt = _pyplot()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
    return path


def strobe_sheet(frames: list[tuple[float, np.ndarray]], row: dict, path: Path) -> Path:
    """The paper's Fig. 10: the swing as a sequence of pictures 30 ms apart (PyBullet TinyRenderer)."""
    plt = _pyplot()
    cols = min(len(frames), 5)
    rows = int(np.ceil(len(frames) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.6 * rows), squeeze=False)
    start = row.get("swing_start_t", frames[0][0])
    for ax in axes.ravel():
        ax.axis("off")
    for ax, (t, image) in zip(axes.ravel(), frames, strict=False):
        ax.imshow(image)
        ax.set_title(f"{(t - start) * 1000:.0f} ms", fontsize=9)
    outcome = "hit" if row.get("hit") else "miss"
    fig.suptitle(f"throw {row.get('throw_id')}: {outcome} ({row.get('variant')}, {row.get('estimator')}); "
                 "frames 30 ms apart from swing start")
    fig.tight_layout()
    return save(fig, path)
