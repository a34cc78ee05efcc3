"""`batbot throws`: a seeded set of human-like throws, aimed through the hitting plane, to Parquet or CSV.

A plain function: the main app registers it with `app.command("throws")(throws)`.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

console = Console()
PROGRESS_FROM = 100  # throws: show a progress bar from this many on (about 10 ms each)


def throws(
    n: Annotated[int, typer.Option(min=1, max=1_000_000, help="Number of throws.")] = 200,
    seed: Annotated[int, typer.Option(min=0, max=2**63 - 1,
                                      help="Root seed: throw i comes from SeedSequence(seed).spawn(n)\\[i].")] = 0,
    out: Annotated[Path, typer.Option(help="Output file: .parquet or .csv")] = Path("throws.parquet"),
    config: Annotated[Path | None, typer.Option(
        help="Experiment config (TOML; its \\[throws] and \\[ball] tables); default: the paper's")] = None,
) -> None:
    """Generate seeded throws (release state, spin and the true crossing of the hitting plane) and write them."""
    from batbot.core.atomic import writable_file
    from batbot.core.config import load_config
    from batbot.core.throws.aiming import generate_throws
    from batbot.core.throws.files import check_suffix, write_throws

    check_suffix(out, "--out")
    out = writable_file(out)
    experiment = load_config(config)
    throw_config, ball = experiment.throws, experiment.ball
    if n >= PROGRESS_FROM:
        df = _generate_with_progress(throw_config, ball, n, seed)
    else:
        df = generate_throws(throw_config, ball, n, seed, workers=os.cpu_count() or 1)
    path = write_throws(df, out)
    _print_summary(df)
    console.print(f"wrote {path}")


def _generate_with_progress(throw_config, ball, n: int, seed: int):
    """generate_throws with the commands' progress bar on stderr (none when it is not a terminal)."""
    from batbot.core.throws.aiming import generate_throws

    from .common import progress_bar

    with progress_bar("aiming throws") as bar:
        task = bar.add_task("throws", total=n)
        return generate_throws(throw_config, ball, n, seed, progress=lambda k: bar.update(task, completed=k),
                               workers=os.cpu_count() or 1)


def _print_summary(df) -> None:
    from batbot.core.throws.aiming import summarize_throws

    s = summarize_throws(df)
    console.print(f"{int(s['n'])} throws, seed {int(df['seed'].iloc[0])}: speed {s['speed_min']:.2f}-"
                  f"{s['speed_max']:.2f} m/s, {100 * s['spin_share']:.0f} % with spin")
    console.print(f"hitting plane: y {s['cross_y_mean']:+.3f} ± {s['cross_y_sd']:.3f} m, "
                  f"z {s['cross_z_mean']:+.3f} ± {s['cross_z_sd']:.3f} m (mean ± sd)")
    console.print(f"crossing time: {s['cross_t_min']:.3f}-{s['cross_t_max']:.3f} s after release")
