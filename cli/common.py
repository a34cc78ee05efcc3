"""What the commands share: the consoles, option parsers, the throw set of a run, progress bars, summaries."""

from __future__ import annotations

import math
import os
from pathlib import Path

from rich.console import Console

from batbot.core.errors import InputError

console = Console()
err_console = Console(stderr=True, highlight=False, soft_wrap=True)


def check_variant(variant: str | None) -> None:
    """InputError unless `variant` is None or one of the planner's trajectory generators."""
    from batbot.core.planning.generators import VARIANTS

    if variant is not None and variant not in VARIANTS:
        raise InputError("--variant", f"{variant!r} is not allowed; use {', '.join(VARIANTS)}")


def parse_vector(name: str, text: str, n: int) -> list[float]:
    """'x,y,z' -> [x, y, z]; InputError naming the option otherwise."""
    parts = text.replace(" ", "").split(",")  # an empty item ("1,,2,3") is refused, not dropped
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise InputError(name, f"{text!r} is not {n} comma-separated numbers") from None
    if len(values) != n or not all(math.isfinite(v) for v in values):
        raise InputError(name, f"{text!r} must be {n} finite comma-separated numbers (m)")
    return values


def throw_set(cfg, throws: Path | None, n: int, seed: int):
    """The throws of a run: a validated file, or n seeded throws from the config's distributions."""
    from batbot.core.throws.aiming import generate_throws, with_crossings
    from batbot.core.throws.files import read_throws

    if throws is not None:
        df = read_throws(throws)
        return df if "cross_t" in df else with_crossings(df, cfg.ball, cfg.throws.hit_plane_x)
    return generate_throws(cfg.throws, cfg.ball, n, seed, workers=os.cpu_count() or 1)


def progress_bar(label: str):
    """A rich progress bar with rate and ETA on stderr; none when stderr is not a terminal (a transient bar draws
    nothing there, and rich's Progress would end it with a blank line)."""
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    return Progress(TextColumn(label), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), TextColumn("ETA"),
                    TimeRemainingColumn(), console=err_console, transient=True, disable=not err_console.is_interactive)


def print_run_summary(frame, title: str) -> None:
    """Success (batted balls) with its Wilson 95 % interval, the outcomes, the bat at contact beside the
    paper's figures, timing, torque."""
    from rich.table import Table

    from batbot.core.reporting.run_summary import summarize

    s = summarize(frame)
    table = Table(title=title)
    table.add_column("figure")
    table.add_column("batbot", justify="right")
    table.add_column("paper", justify="right")
    lo, hi = s["success_ci"]
    table.add_row("success (batted balls / throws)", f"{100 * s['success']:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}] "
                  f"({s['hits']}/{s['trials']})", "over 90 %")
    table.add_row("batted / swings", f"{100 * s['hits_of_swung']:.1f} % ({s['hits']}/{s['swung']})", "")
    table.add_row("outcomes", ", ".join(f"{k} {v}" for k, v in s["outcomes"].items() if v), "")
    table.add_row("bat speed at contact (median; along the normal)",
                  f"{s['bat_speed_at_contact']:.2f} m/s ({s['bat_normal_speed']:.2f})",
                  "about 6 m/s near the hitting point")
    table.add_row("bat speed, peak during the swing (median)", f"{s['peak_bat_speed']:.2f} m/s", "")
    table.add_row("exit speed of batted balls (median)", f"{s['exit_speed']:.2f} m/s", "")
    table.add_row("contact time − planned impact (median; median |.|)",
                  f"{1000 * s['timing_error']:+.1f} ms ({1000 * s['abs_timing_error']:.1f})", "tolerance ±48 ms")
    table.add_row("bat-ball restitution measured at contact (median)", f"{s['contact_cor']:.3f}", "")
    table.add_row("swing start after first detection (median)", f"{1000 * s['swing_start_delay']:.0f} ms",
                  "about 100 ms")
    table.add_row("peak |τ| / τ_max (median over swings)", f"{s['peak_tau_ratio']:.2f}", "below 1, with a margin")
    console.print(table)


def write_parquet(df, path: Path) -> None:
    """Atomically (temp name, then rename)."""
    from batbot.core.atomic import write_atomic

    write_atomic(path, lambda tmp: df.to_parquet(tmp, index=False))
