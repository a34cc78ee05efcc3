"""`batbot analyze`: the paper's section-4 analyses (Figs. 11-14) for every trajectory generator, as Parquet tables,
PNG figures and a table of the paper's numbers beside batbot's.

A plain function: the main app registers it with `app.command("analyze")(analyze)`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

console = Console()


def analyze(
    which: Annotated[str, typer.Option(
        help="all, or a comma list of swing (4.1, Fig. 11), zone (4.2, Fig. 12), track (4.3, Fig. 13), "
             "timing (4.4, Fig. 14).")] = "all",
    variant: Annotated[str, typer.Option(help="all, or one of quintic (the paper's), septic (7th order), ruckig "
                                              "(jerk-limited).")] = "all",
    out: Annotated[Path, typer.Option(help="Output folder: <analysis>.parquet, <analysis>.png, comparison.json "
                                           "(and .csv), "
                                           "summary.json.")] = Path("reports/analyses"),
    config: Annotated[Path | None, typer.Option(help="Experiment config (TOML); default: the paper's.")] = None,
    quick: Annotated[bool, typer.Option("--quick", help="Coarse grids: seconds instead of about a minute.")] = False,
) -> None:
    """The section-4 analyses: swing torques, strike zone, trackable region, timing tolerance."""
    from batbot.core.atomic import writable_dir
    from batbot.core.config import load_config
    from batbot.core.experiments.analyses.run import paper_comparison, parse_selection, run_analyses, write_results

    parse_selection(which, variant)  # InputError (exit 2) before any work
    cfg = load_config(config)
    out = writable_dir(out)
    with _progress() as bar:
        task = bar.add_task("analyses", total=1.0, what="")
        results = run_analyses(cfg, which, variant, quick=quick,
                               progress=lambda label, f: bar.update(task, completed=f, what=label))
    paths = write_results(results, out)
    _print_comparison(paper_comparison(results), results)
    console.print(f"wrote {len(paths)} files to {out}: " + ", ".join(p.name for p in paths))


def _progress():
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from .common import err_console

    return Progress(TextColumn("{task.fields[what]}"), BarColumn(), TimeElapsedColumn(), console=err_console,
                    transient=True, disable=not err_console.is_interactive)  # (common.progress_bar: no blank line)


def _print_comparison(rows: list, results) -> None:
    from rich.table import Table

    variants = list(rows[0].values) if rows else []
    table = Table(title=f"Section 4 of the paper beside batbot ({results.config_name} config, "
                        f"{results.robot_profile} limits{', quick grids' if results.quick else ''})")
    for col in ("quantity", "paper", *(f"batbot {v}" for v in variants), "note"):
        table.add_column(col, overflow="fold")
    for r in rows:
        table.add_row(r.quantity, r.paper, *(r.value(v) for v in variants), r.note)
    console.print(table)
    times = Table(title="Runtime per analysis (s)")
    for col in ("analysis", *variants):
        times.add_column(col, justify="left" if col == "analysis" else "right")
    for name, per in results.runtimes().items():
        if per:
            times.add_row(name, *(f"{per[v]:.1f}" if v in per else "—" for v in variants))
    console.print(times)
