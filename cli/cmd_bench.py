"""`batbot bench`: measure speed (the work and its tables live in the batbot.bench package)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from .common import console


def bench(
    config: Annotated[Path | None, typer.Option(help="Experiment config (TOML); default: the paper's.")]
    = None,
    swings: Annotated[int, typer.Option(min=1, max=10000, help="Swings per variant (planner tick).")] = 30,
    trials: Annotated[int, typer.Option(min=1, max=10000, help="Closed-loop trials per measurement.")] = 10,
    out: Annotated[Path, typer.Option(help="Where the figures are written (JSON).")]
    = Path("benchmarks/results.json"),
) -> None:
    """Measure speed: the controller's 1 kHz loop per stage, the planner tick, library floors, trial
    throughput against PyBullet alone, sweep scaling, memory; against the targets in docs/speed.md."""
    from batbot.bench.bench import run_benchmarks, write_results
    from batbot.bench.tables import print_results
    from batbot.core.atomic import writable_file
    from batbot.core.config import load_config

    out = writable_file(out)
    results = run_benchmarks(load_config(config), swings, trials, config_path=config,
                             progress=lambda name: console.print(f"[dim]measuring {name} ...[/dim]"))
    print_results(results, console)
    console.print(f"wrote {write_results(results, out)}")
