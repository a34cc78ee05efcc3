"""The commands of runs: `estimate`, `simulate`, `sweep`, `export` and `report`."""

from __future__ import annotations

from contextlib import nullcontext
from pathlib import Path
from typing import Annotated

import typer

from batbot.core.atomic import writable_dir, writable_file
from batbot.core.errors import InputError

from .common import check_variant, console, print_run_summary, progress_bar, throw_set, write_parquet


def estimate(
    config: Annotated[Path | None, typer.Option(help="Experiment config (TOML); default: the paper's.")] = None,
    throws: Annotated[Path | None, typer.Option(help="Throws file (.parquet/.csv); default: --n seeded throws.")]
    = None,
    n: Annotated[int, typer.Option(min=1, max=100_000, help="Throws to generate when no --throws.")] = 50,
    seed: Annotated[int, typer.Option(min=0, help="Root seed of throws and vision noise.")] = 0,
    out: Annotated[Path, typer.Option(help="Output folder: estimator_eval.png, .parquet")] = Path("reports/estimate"),
) -> None:
    """Evaluate the estimators: the throws through the cameras and both estimators (RLS, Kalman), with and
    without drag and spin; hitting-point and arrival-time error against time before impact."""
    from rich.table import Table

    from batbot.core.config import load_config
    from batbot.core.experiments.estimator_eval import evaluate, plot_evaluation, summary_table

    cfg = load_config(config)
    out = writable_dir(out)
    df = throw_set(cfg, throws, n, seed)
    with progress_bar("estimating") as bar:
        task = bar.add_task("throws", total=2 * len(df))
        result = evaluate(cfg, df, seed, progress=lambda k: bar.update(task, completed=k))
    table = summary_table(result)
    write_parquet(result.summary, out / "estimator_eval.parquet")
    write_parquet(result.ticks, out / "estimator_eval_ticks.parquet")
    view = Table(title=f"Estimators on {len(df)} throws (medians; errors vs the true crossing)")
    for col in ("condition", "estimator", "point error at swing start (cm)", "arrival-time error at swing start (ms)",
                "point error at impact (cm)", "hitting point moved during swing (cm)"):
        view.add_column(col, justify="left" if col in ("condition", "estimator") else "right")
    for row in table.itertuples(index=False):
        view.add_row(row.condition, row.estimator, f"{100 * row.start_point_error:.2f}",
                     f"{1000 * row.start_time_error:+.1f}", f"{100 * row.final_point_error:.2f}",
                     f"{100 * row.hit_point_moved:.2f}")
    console.print(view)
    console.print(f"wrote {plot_evaluation(result, out / 'estimator_eval.png')} and the tables beside it")


def simulate(
    config: Annotated[Path | None, typer.Option(help="Experiment config (TOML); default: the paper's.")] = None,
    variant: Annotated[str | None, typer.Option(help="quintic (the paper's), septic or ruckig; default: the "
                                                     "config's.")] = None,
    estimator: Annotated[str | None, typer.Option(help="rls (the paper's) or kalman; default: the config's.")]
    = None,
    throws: Annotated[Path | None, typer.Option(help="Throws file (.parquet/.csv); default: --n seeded throws.")]
    = None,
    n: Annotated[int, typer.Option(min=1, max=1_000_000, help="Throws to generate when no --throws.")] = 20,
    seed: Annotated[int, typer.Option(min=0, help="Root seed of the throws and of every trial's noise.")] = 0,
    out: Annotated[Path, typer.Option(help="Output folder: results.parquet, logs/*.mcap, strobe/*.png")]
    = Path("runs/simulate"),
    log: Annotated[str, typer.Option(help="MCAP per trial: all (every topic at 1 kHz), summary, none.")]
    = "summary",
    render: Annotated[bool, typer.Option("--render", help="Strobe pictures 30 ms apart (paper Fig. 10).")]
    = False,
    image_rate: Annotated[float, typer.Option(help="Both cameras' images in each MCAP, per simulated second "
                                                   "(0: none; up to 1000, every frame).")] = 100.0,
    overwrite: Annotated[bool, typer.Option("--overwrite", help="Replace another run's outputs in --out (by default "
                                                                "a folder holding another run is refused).")] = False,
) -> None:
    """Run trials in PyBullet: vision, estimator, hybrid planner and PD servo closed at 1 kHz."""
    from batbot.core.config import load_config
    from batbot.core.experiments.executor import SIMULATE_LOGS, LogPolicy, log_policy
    from batbot.core.experiments.runs import simulate as run_simulation

    cfg = load_config(config)
    check_variant(variant)
    if estimator is not None and estimator not in ("rls", "kalman"):
        raise InputError("--estimator", f"{estimator!r} is not allowed; use rls or kalman")
    log_policy(log, SIMULATE_LOGS)  # InputError (exit 2) before any work
    LogPolicy().with_images(image_rate)
    out = writable_dir(out)
    cfg = cfg.with_overrides(planner={"variant": variant or cfg.planner.variant},
                             estimator={"kind": estimator or cfg.estimator.kind},
                             sim={"follow_through": cfg.sim.follow_through or log == "all"})
    df = throw_set(cfg, throws, n, seed)
    with progress_bar("trials") as bar:
        task = bar.add_task("trials", total=len(df))
        frame = run_simulation(cfg, df, seed, out, log=log, strobe=render,
                               progress=lambda k: bar.update(task, completed=k), image_rate_hz=image_rate,
                               overwrite=overwrite)
    print_run_summary(frame, f"{cfg.planner.variant} + {cfg.estimator.kind} on {len(df)} throws (seed {seed})")
    console.print(f"wrote {out / 'results.parquet'}" + ("" if log == "none" else f" and {out / 'logs'}"))


def sweep(
    spec: Annotated[list[Path], typer.Argument(help="Sweep spec (TOML) or a shipped name (paper, smoke); several run "
                                                    "one after the other on one cluster.")],
    out: Annotated[list[Path] | None, typer.Option(help="Run folder: trials/, logs/, results.parquet; one per spec, "
                                                        "in the specs' order (default: runs/sweep for one spec).")]
    = None,
    scheduler: Annotated[str | None, typer.Option(help="Dask scheduler address (tcp://host:8786); "
                                                       "default: a local cluster on all cores.")] = None,
    workers: Annotated[int | None, typer.Option(min=0, max=1024, help="Local worker processes (0: in this "
                                                                      "process); default: one per core.")] = None,
    log: Annotated[str | None, typer.Option(help="MCAP per trial: none, failures, all; default: the spec's.")] = None,
    image_rate: Annotated[float | None, typer.Option(help="Both cameras' images in each MCAP kept, per simulated "
                                                          "second (0: none); default: the spec's (0).")] = None,
    recompute_stale: Annotated[bool, typer.Option(
        "--recompute-stale", help="Recompute finished trials in --out that other code, or another environment (CPU, "
                                  "BLAS kernel, library versions), computed (by default the sweep refuses to mix them "
                                  "in).")] = False,
    overwrite: Annotated[bool, typer.Option("--overwrite", help="Replace another spec's run in --out (by default a "
                                                                "folder holding another run is refused).")] = False,
    connect_timeout: Annotated[float, typer.Option(min=0.1, max=600.0, help="Seconds to wait for --scheduler to "
                                                                            "answer.")] = 10.0,
) -> None:
    """Run a grid of configurations x a throw set x a seed, in parallel; resumable; paired variants."""
    import os

    from batbot.core.experiments.cluster import SharedCluster, check_scheduler
    from batbot.core.experiments.executor import SWEEP_LOGS, LogPolicy, log_policy
    from batbot.core.experiments.sweep import load_spec

    if scheduler is not None:
        scheduler = check_scheduler(scheduler)
    if log is not None:
        log_policy(log, SWEEP_LOGS)
    if image_rate is not None:
        LogPolicy().with_images(image_rate)
    outs = _sweep_outs(spec, out)
    sweeps = [(load_spec(path), writable_dir(folder)) for path, folder in zip(spec, outs, strict=True)]  # all checked
    # before any runs (writable_dir: absolute, as a worker's working directory is not the client's)
    local = scheduler is None and workers != 0
    with SharedCluster(workers or os.cpu_count() or 1) if local else nullcontext() as cluster:
        throws, trials = _ThrowSets(), {}  # trials: the row files of the trials run so far, for the later specs
        for sweep_spec, folder in sweeps:
            _run_one_sweep(sweep_spec, folder, throws, trials, scheduler, workers, log, image_rate, recompute_stale,
                           cluster, overwrite, connect_timeout)


def _sweep_outs(specs: list[Path], outs: list[Path] | None) -> list[Path]:
    """One run folder per spec: as given (as many, all different), or runs/sweep for a single spec."""
    if not outs:
        if len(specs) > 1:
            raise InputError("--out", f"none given for {len(specs)} specs; give one --out per spec, in their order")
        return [Path("runs/sweep")]
    if len(outs) != len(specs):
        raise InputError("--out", f"{len(outs)} given for {len(specs)} specs; give one --out per spec, in their order")
    resolved = [folder.expanduser().absolute() for folder in outs]
    twice = [str(folder) for folder, where in zip(outs, resolved, strict=True) if resolved.count(where) > 1]
    if twice:
        raise InputError("--out", f"{twice[0]!r} is given twice; every spec needs its own run folder")
    return outs


class _ThrowSets:
    """The throw sets of the sweeps of one command: a spec whose throws are the first n of a set already drawn (the
    same config, ball and seed: throw i does not depend on n) takes them from it instead of aiming them again."""

    def __init__(self):
        self._drawn: dict[tuple, object] = {}

    def of(self, spec, base):
        source = spec.throws
        if source.file:
            return throw_set(base, Path(source.file), 0, spec.seed)
        key = (base.throws.model_dump_json(), base.ball.model_dump_json(), spec.seed)
        drawn = self._drawn.get(key)
        if drawn is None or len(drawn) < source.n:
            drawn = self._drawn[key] = throw_set(base, None, source.n, spec.seed)
        return drawn if len(drawn) == source.n else drawn.iloc[: source.n].copy()  # (the copy keeps the attrs)


def _run_one_sweep(sweep_spec, out: Path, throws: _ThrowSets, trials: dict, scheduler, workers, log, image_rate,
                   recompute_stale, cluster, overwrite, connect_timeout) -> None:
    """One spec of `batbot sweep`: its throws, its trials (with a progress bar; a trial an earlier spec of the command
    ran, the same config, throw and seed, is taken from it: `trials`, which this spec's join) and its summary
    tables."""
    from batbot.core.experiments.rows import condition_column
    from batbot.core.experiments.sweep import base_config, reusable_trials, run_sweep

    df = throws.of(sweep_spec, base_config(sweep_spec))
    with progress_bar(f"{sweep_spec.name} trials") as bar:
        task = bar.add_task("trials", total=None)
        frame = run_sweep(sweep_spec, df, out, scheduler=scheduler, workers=workers, log=log,
                          progress=lambda done, total: bar.update(task, completed=done, total=total),
                          recompute_stale=recompute_stale, image_rate_hz=image_rate, cluster=cluster, reuse=trials,
                          overwrite=overwrite, connect_timeout_s=connect_timeout)
    trials.update(reusable_trials(frame, out))
    variant = condition_column("planner.variant")
    for label, part in frame.groupby([variant, "condition"] if variant in frame else ["condition"], sort=False):
        print_run_summary(part, f"{sweep_spec.name}: {label}")
    console.print(f"wrote {out / 'results.parquet'} ({len(frame)} trials)")


def export(
    run_dir: Annotated[Path, typer.Argument(help="A run folder with logs/*.mcap (simulate or sweep).")],
    out: Annotated[Path | None, typer.Option(help="parquet: the per-tick table (.parquet; default dataset.parquet); "
                                                  "lerobot: a new folder (default dataset-lerobot).")] = None,
    format: Annotated[str, typer.Option("--format", help="parquet (batbot's tidy per-tick table) or lerobot "
                                                         "(a LeRobot v3.0 dataset, one episode per trial).")]
    = "parquet",
    images: Annotated[bool, typer.Option("--images/--no-images", help="lerobot: the cameras' images as features "
                                                                      "(frames at the logs' image rate).")] = True,
    channels: Annotated[int, typer.Option("--channels", help="lerobot: the images' channels: 3 (RGB, the grey in "
                                                            "each; what LeRobot's writer, tools and vision policies "
                                                            "take) or 1 (grey, as logged).")] = 3,
) -> None:
    """Turn a run's MCAP logs into a dataset: batbot's per-tick table or a LeRobot v3.0 dataset."""
    from batbot.core.experiments.export import export_run
    from batbot.core.experiments.lerobot import export_lerobot

    if format not in ("parquet", "lerobot"):
        raise InputError("--format", f"{format!r} is not allowed; use parquet or lerobot")
    if channels not in (1, 3):
        raise InputError("--channels", f"{channels} is not allowed; use 3 (RGB) or 1 (grey)")
    if format == "lerobot":
        path, episodes = export_lerobot(run_dir, writable_dir(out or Path("dataset-lerobot")), with_images=images,
                                        channels=channels)
        console.print(f"wrote {path} (LeRobot v3.0, {episodes} episodes)")
        return
    out = out or Path("dataset.parquet")
    if out.suffix != ".parquet":
        raise InputError("--out", f"{str(out)!r} must end in .parquet")
    out = writable_file(out)
    path, trials = export_run(run_dir, out)
    console.print(f"wrote {path} ({trials} trials)")


def report(
    run_dirs: Annotated[list[Path], typer.Argument(help="One or more run folders with results.parquet (sweep or "
                                                         "simulate); several are reported side by side.")],
    out: Annotated[Path, typer.Option(help="Report folder: report.md, report.html, figures.")]
    = Path("reports/report"),
    figures_from: Annotated[Path | None, typer.Option(help="A run with --log all for the paper's figures; "
                                                             "default: the first RUN_DIR.")] = None,
    include: Annotated[list[Path] | None, typer.Option(help="Folders of batbot estimate / analyze outputs "
                                                            "to include (repeatable).")] = None,
) -> None:
    """Statistical report of a run: success with Wilson intervals, paired variant comparison, the paper's
    figures and numbers beside batbot's. Markdown and a self-contained HTML page."""
    from batbot.core.reporting.reproduction import build_report

    md, html = build_report(run_dirs, writable_dir(out), figures_from, tuple(include or ()))
    console.print(f"wrote {md} and {html}")
