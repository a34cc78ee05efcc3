"""The batbot command line: parse, validate, call batbot.core, print. Nothing of substance lives here."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from typer.core import TyperGroup

from batbot.cli.cmd_analyze import analyze as analyze_command
from batbot.cli.cmd_throws import throws as throws_command
from batbot.core import __version__
from batbot.core.errors import BatbotError, InputError

console = Console()
err_console = Console(stderr=True, highlight=False, soft_wrap=True)


class BatbotGroup(TyperGroup):
    """Turns every bad-input error into one line on stderr and exit code 2, with no traceback.

    `--debug` anywhere on the command line shows the traceback instead.
    """

    def main(self, args=None, prog_name=None, **kwargs):  # noqa: D102
        args = list(sys.argv[1:] if args is None else args)
        debug = "--debug" in args
        args = [a for a in args if a != "--debug"]
        try:
            return super().main(args=args, prog_name=prog_name or "batbot", standalone_mode=False, **kwargs)
        except typer.Exit as exc:
            sys.exit(exc.exit_code)
        except typer.Abort:
            err_console.print("batbot: interrupted")
            sys.exit(130)
        except typer.TyperException as exc:  # usage errors: bad option, bad value (exit_code 2)
            if debug:
                raise
            ctx = getattr(exc, "ctx", None)
            where = f" ({ctx.command_path})" if ctx is not None else ""
            err_console.print(f"batbot: error{where}: {exc.format_message()}")
            sys.exit(exc.exit_code)
        except InputError as exc:
            if debug:
                raise
            err_console.print(f"batbot: error: {exc}")
            sys.exit(2)
        except BatbotError as exc:
            if debug:
                raise
            err_console.print(f"batbot: failed: {exc}")
            sys.exit(1)


app = typer.Typer(cls=BatbotGroup, add_completion=False, no_args_is_help=True,
                  pretty_exceptions_enable=False, rich_markup_mode="rich",
                  help="High-speed robotic batting in simulation: throws, vision, hybrid trajectories, "
                       "PyBullet trials, MCAP logs and statistical reports "
                       "(Senoo, Namiki, Ishikawa 2006).\n\n"
                       "Add --debug to any command to see a traceback instead of a one-line error.")


def _version(value: bool) -> None:
    if value:
        console.print(f"batbot {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                          help="Print the version and exit.")] = False,
) -> None:
    """batbot: reproduce and extend hybrid trajectory generation for high-speed batting."""


@app.command()
def robot(
    profile: Annotated[str, typer.Option(
        help="Limits profile: a shipped name (stock, paper) or a .toml path.")] = "paper",
    write_urdf: Annotated[bool, typer.Option(
        "--write-urdf", help="Regenerate data/robot/wam4_bat.urdf from wam4.toml.")] = False,
) -> None:
    """Print the robot model: joints, axes, limits, masses, reach, the bat and its virtual joint q5."""
    from batbot.core.robot import URDF_PATH, load_limits, load_params, urdf_limits
    from batbot.core.robot_report import describe_robot
    from batbot.core.robot_urdf import build_urdf
    from batbot.core.robot_urdf import write_urdf as write

    limits = load_limits(profile)
    if write_urdf:
        write(build_urdf(load_params(), urdf_limits(load_limits("stock"))), Path(URDF_PATH))
        console.print(f"wrote {URDF_PATH}")
    describe_robot(limits, console)


def check_variant(variant: str | None) -> None:
    """InputError unless `variant` is None or one of the planner's trajectory generators."""
    from batbot.core.swing_generators import VARIANTS

    if variant is not None and variant not in VARIANTS:
        raise InputError("--variant", f"{variant!r} is not allowed; use {', '.join(VARIANTS)}")


def parse_vector(name: str, text: str, n: int) -> list[float]:
    """'x,y,z' -> [x, y, z]; InputError naming the option otherwise."""
    import math

    parts = [p for p in text.replace(" ", "").split(",") if p]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise InputError(name, f"{text!r} is not {n} comma-separated numbers") from None
    if len(values) != n or not all(math.isfinite(v) for v in values):
        raise InputError(name, f"{text!r} must be {n} finite comma-separated numbers (m)")
    return values


@app.command()
def plan(
    config: Annotated[Path | None, typer.Option(help="Experiment config (TOML); default: the paper's.")]
    = None,
    variant: Annotated[str | None, typer.Option(help="quintic (the paper's), septic (7th order, jerk-continuous) or "
                                                     "ruckig (jerk-limited).")] = None,
    point: Annotated[str | None, typer.Option(
        help="Hitting point r_b(0) as x,y,z in m (world = shoulder frame); default: the config's nominal.")]
    = None,
    move: Annotated[str, typer.Option(
        help="How far r_b moves during the swing, dx,dy,dz in m (paper Fig. 11: 0,0,0.1).")] = "0,0,0",
    out: Annotated[Path, typer.Option(help="PNG of q, q̇, q̈, τ against the limits.")]
    = Path("reports/plan.png"),
) -> None:
    """One hybrid swing without physics: limit margins, and q, q̇, q̈, τ plotted against the limits."""
    import numpy as np

    from batbot.core.config import load_config
    from batbot.core.plan_preview import moving_point, plot_plan, preview
    from batbot.core.planner import HybridPlanner
    from batbot.core.robot import Robot

    cfg = load_config(config)
    check_variant(variant)
    planner_cfg = cfg.planner.model_copy(update={"variant": variant or cfg.planner.variant})
    start = np.array(parse_vector("--point", point, 3) if point else planner_cfg.nominal_hit_point)
    shift = np.array(parse_vector("--move", move, 3))
    robot = Robot(cfg.robot_profile)
    planner = HybridPlanner(robot, planner_cfg)
    record = preview(planner, moving_point(start, shift, planner_cfg.hit_time))
    if record is None:
        raise BatbotError(f"no swing: {planner.refusal.describe()}")
    describe_plan(planner, record)
    title = (f"{planner_cfg.variant} swing, r_b(0) = {np.round(start, 3).tolist()} m, "
             f"moving {np.round(shift, 3).tolist()} m; profile {robot.limits.name}")
    console.print(f"wrote {plot_plan(record, planner, out, title)}")


def describe_plan(planner, record) -> None:
    """Print the plan's limit margins and figures."""
    import numpy as np
    from rich.table import Table

    u = planner.checker.usage
    lim = planner.robot.limits
    table = Table(title=f"{planner.variant} plan: peak use of each limit over swing + follow-through")
    for col in ("joint", "q_b(0) (rad)", "q_b(t_b) (rad)", "peak |q̇| / ω_max", "peak |τ| (N m)",
                "peak |τ| / τ_max", "min margin to a stop (rad)"):
        table.add_column(col, justify="right")
    for j in range(4):
        table.add_row(f"J{j + 1}", f"{planner.q_b_initial[j]:+.3f}", f"{planner.q_b[j]:+.3f}",
                      f"{u.velocity[j]:.2f}", f"{u.peak_torque[j]:.1f}", f"{u.torque[j]:.2f}",
                      f"{u.position_margin[j]:.3f}")
    console.print(table)
    swing = record.t <= record.hit_time + 1e-12
    cfg = planner.config
    how = "derived: q_b − c_v t_b / 2 at the nominal point" if cfg.start_posture is None else "given"
    console.print(f"start posture q_s: {np.round(planner.q_s, 3).tolist()} rad ({how})")
    design = (f"designed for {cfg.bat_speed:g} m/s toward +x at the hitting point" if cfg.end_state == "bat_speed"
              else "given (end_state = joint)")
    q_b0 = planner.q_b_initial
    bat_v = planner.robot.bat_jacobian(q_b0[:4], q_b0[4])[:, :4] @ planner.end_velocity
    console.print(f"terminal state: c_v = {np.round(planner.end_velocity, 3).tolist()} rad/s, "
                  f"c_a = {np.round(planner.end_acceleration, 3).tolist()} rad/s² ({design}); J(q_b(0)) c_v = "
                  f"{np.round(bat_v, 2).tolist()} m/s")
    console.print(f"q5 (contact point along the bat): {planner.q_b_initial[4]:.3f} → {planner.q_b[4]:.3f} m "
                  f"(range {lim.q5_min}–{lim.q5_max})")
    console.print(f"J2/J3 motor coupling peak: {u.j23_motor:.2f} of {lim.j23_motor_torque_max} N m")
    console.print(f"bat speed: peak {record.bat_speed[swing].max():.2f} m/s during the swing, "
                  f"{record.bat_speed[swing][-1]:.2f} m/s at impact (paper: about 6 m/s near the hitting point)")
    if planner.lateness:
        console.print(f"Ruckig lateness: max {planner.max_lateness * 1e3:.2f} ms over {len(planner.lateness)} plans")
    if planner.violations:
        console.print(f"[red]{len(planner.violations)} limit violations[/red], first: "
                      f"{planner.violations[0].describe()}")
    else:
        console.print("no limit violations")
    del np


@app.command()
def bench(
    config: Annotated[Path | None, typer.Option(help="Experiment config (TOML); default: the paper's.")]
    = None,
    swings: Annotated[int, typer.Option(min=1, max=10000, help="Swings per variant (planner tick).")] = 30,
    trials: Annotated[int, typer.Option(min=1, max=10000, help="Closed-loop trials per measurement.")] = 10,
    out: Annotated[Path, typer.Option(help="Where the figures are written (JSON).")]
    = Path("benchmarks/results.json"),
) -> None:
    """Measure speed: the controller's 1 kHz loop per stage, the planner tick, library floors, trial
    throughput against PyBullet alone, sweep scaling, memory; against issue 8's targets."""
    from rich.table import Table

    from batbot.core.bench import run_benchmarks, write_results
    from batbot.core.config import load_config

    results = run_benchmarks(load_config(config), swings, trials, config_path=config,
                             progress=lambda name: console.print(f"[dim]measuring {name} ...[/dim]"))
    loop = Table(title="The 1 kHz loop in closed-loop trials: µs per tick, median / p99 (controller = "
                       "vision + estimator + planner + pd)")
    combos = results["controller_loop"]
    loop.add_column("stage")
    for name in combos:
        loop.add_column(name, justify="right")
    for stage in next(iter(combos.values()))["stages"]:
        loop.add_row(stage, *(f"{r['stages'][stage]['median_us']:.0f} / {r['stages'][stage]['p99_us']:.0f}"
                              for r in combos.values()))
    loop.add_row("controller", *(f"{r['controller loop']['median_us']:.0f} / {r['controller loop']['p99_us']:.0f}"
                                 for r in combos.values()), style="bold")
    loop.add_row("p99 / 1 ms", *(f"{100 * r['p99 share of 1 ms']:.0f} %" for r in combos.values()))
    console.print(loop)
    table = Table(title=f"Isolated ticks and floors, µs (pinned core: {results['pinned_core']})")
    for col in ("what", "variant", "median", "p99", "max", "samples"):
        table.add_column(col, justify="right" if col not in ("what", "variant") else "left")
    for what in ("planner_tick", "swing_start", "floors"):
        for variant, s in results[what].items():
            table.add_row(what.replace("_", " "), variant, f"{s['median_us']:.1f}", f"{s['p99_us']:.1f}",
                          f"{s['max_us']:.1f}", str(s["samples"]))
    console.print(table)
    jitter = results["machine_jitter"]
    console.print(f"Machine jitter: the same pure-Python work timed {jitter['samples']} times, "
                  f"{jitter['median_us']:.1f} / {jitter['p99_us']:.1f} µs median / p99 "
                  f"(p99 {jitter['p99 / median']:.2f}× the median, whatever the code)")
    speed = Table(title="Trial throughput on one core (simulated seconds per wall second)")
    for col in ("run", "simulated (s)", "× real time (median)", "range"):
        speed.add_column(col, justify="left" if col == "run" else "right")
    for name, r in results["trial_throughput"].items():
        lo, hi = r["realtime_factor_range"]
        speed.add_row(name, f"{r['sim_s']:.2f}", f"{r['realtime_factor']:.1f}", f"{lo:.1f}–{hi:.1f}")
    console.print(speed)
    scaling = results["sweep_scaling"]
    console.print("Sweep scaling, steady state: " + ", ".join(
        f"{k} {v['trials_per_s']:.2f} trials/s" for k, v in scaling.items() if isinstance(v, dict))
        + f"; speed-up 2 vs 1 worker {scaling['speed-up 2 vs 1 (dask)']:.2f}×")
    console.print(f"Peak RSS {results['peak_rss_mb']:.0f} MB; MCAP {results['mcap_bytes_per_sim_s'] / 1e6:.2f} MB "
                  "per simulated second with --log all")
    spots = Table(title=f"Hot spots of a trial (cProfile, quintic + RLS): own time; "
                        f"{results['hot_spots']['calls_per_tick']:.0f} Python-level calls per tick")
    for col in ("function", "share", "calls per tick"):
        spots.add_column(col, justify="left" if col == "function" else "right")
    for row in results["hot_spots"]["top"][:10]:
        spots.add_row(row["function"], f"{100 * row['own_time_share']:.1f} %", f"{row['calls_per_tick']:.2f}")
    console.print(spots)
    console.print(native_profile_table(results["native_profile"]))
    targets = Table(title="Targets (issue 8)")
    for col in ("what", "target", "measured", "met"):
        targets.add_column(col, justify="left" if col == "what" else "right")
    for row in results["targets"]:
        targets.add_row(row["what"], f"{row['target']:g}", f"{row['measured']:.2f}", "yes" if row["met"] else "NO")
    console.print(targets)
    console.print(f"wrote {write_results(results, out)}")


def native_profile_table(profile: dict):
    """The py-spy table of `batbot bench`: share of a trial's samples per stage, split by the code the CPU
    was in (or the line saying why there is no profile)."""
    from rich.table import Table

    from batbot.core.bench import CODE_GROUPS

    if "skipped" in profile:
        return f"Where the time goes: not measured ({profile['skipped']})"
    table = Table(title=f"Where the time of batbot simulate --log summary goes (py-spy --native, "
                        f"{profile['samples']} samples): % of all samples, by stage and by the code the CPU was in")
    table.add_column("stage")
    for col in ("all", *CODE_GROUPS):
        table.add_column(col, justify="right")

    def cells(shares: dict) -> list[str]:
        return [f"{100 * sum(shares.get(c, 0.0) for c in codes):.1f}" for codes in CODE_GROUPS.values()]

    for stage, share in profile["by_stage"].items():
        table.add_row(stage, f"{100 * share:.1f}", *cells(profile["by_stage_code"][stage]))
    table.add_row("all", "100.0", *cells(profile["by_code"]), style="bold")
    return table


app.command("throws")(throws_command)
app.command("analyze")(analyze_command)


def throw_set(cfg, throws: Path | None, n: int, seed: int):
    """The throws of a run: a validated file, or n seeded throws from the config's distributions."""
    from batbot.core.throws import generate_throws, read_throws, with_crossings

    if throws is not None:
        df = read_throws(throws)
        return df if "cross_t" in df else with_crossings(df, cfg.ball, cfg.throws.hit_plane_x)
    return generate_throws(cfg.throws, cfg.ball, n, seed)


def progress_bar(label: str):
    """A rich progress bar with rate and ETA on stderr."""
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    return Progress(TextColumn(label), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), TextColumn("ETA"),
                    TimeRemainingColumn(), console=err_console, transient=True)


@app.command()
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
    from batbot.core.estimator_eval import evaluate, plot_evaluation, summary_table

    cfg = load_config(config)
    df = throw_set(cfg, throws, n, seed)
    with progress_bar("estimating") as bar:
        task = bar.add_task("throws", total=2 * len(df))
        result = evaluate(cfg, df, seed, progress=lambda k: bar.update(task, completed=k))
    out.mkdir(parents=True, exist_ok=True)
    table = summary_table(result)
    _write_parquet(result.summary, out / "estimator_eval.parquet")
    _write_parquet(result.ticks, out / "estimator_eval_ticks.parquet")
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


@app.command()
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
) -> None:
    """Run trials in PyBullet: vision, estimator, hybrid planner and PD servo closed at 1 kHz."""
    from batbot.core.config import load_config
    from batbot.core.runs import simulate as run_simulation
    from batbot.core.trial_log import LOG_LEVELS

    cfg = load_config(config)
    check_variant(variant)
    if estimator is not None and estimator not in ("rls", "kalman"):
        raise InputError("--estimator", f"{estimator!r} is not allowed; use rls or kalman")
    if log not in LOG_LEVELS:
        raise InputError("--log", f"{log!r} is not allowed; use {', '.join(LOG_LEVELS)}")
    cfg = cfg.with_overrides(planner={"variant": variant or cfg.planner.variant},
                             estimator={"kind": estimator or cfg.estimator.kind},
                             sim={"follow_through": cfg.sim.follow_through or log == "all"})
    df = throw_set(cfg, throws, n, seed)
    with progress_bar("trials") as bar:
        task = bar.add_task("trials", total=len(df))
        frame = run_simulation(cfg, df, seed, out, log=log, strobe=render,
                               progress=lambda k: bar.update(task, completed=k))
    print_run_summary(frame, f"{cfg.planner.variant} + {cfg.estimator.kind} on {len(df)} throws (seed {seed})")
    console.print(f"wrote {out / 'results.parquet'}" + ("" if log == "none" else f" and {out / 'logs'}"))


@app.command()
def sweep(
    spec: Annotated[Path, typer.Argument(help="Sweep spec (TOML) or a shipped name (paper, smoke).")],
    out: Annotated[Path, typer.Option(help="Run folder: trials/, logs/, results.parquet.")] = Path("runs/sweep"),
    scheduler: Annotated[str | None, typer.Option(help="Dask scheduler address (tcp://host:8786); "
                                                       "default: a local cluster on all cores.")] = None,
    workers: Annotated[int | None, typer.Option(min=0, max=1024, help="Local worker processes (0: in this "
                                                                      "process); default: one per core.")] = None,
    log: Annotated[str | None, typer.Option(help="MCAP per trial: none, failures, all; default: the spec's.")] = None,
    recompute_stale: Annotated[bool, typer.Option(
        "--recompute-stale", help="Recompute finished trials in --out that other code computed (by default the "
                                  "sweep refuses to mix them in).")] = False,
) -> None:
    """Run a grid of configurations x a throw set x a seed, in parallel; resumable; paired variants."""
    from batbot.core.sweep import load_spec, run_sweep

    if log is not None and log not in ("none", "failures", "all"):
        raise InputError("--log", f"{log!r} is not allowed; use none, failures, all")
    sweep_spec = load_spec(spec)
    from batbot.core.sweep import base_config

    base = base_config(sweep_spec)
    source = sweep_spec.throws
    df = throw_set(base, Path(source.file) if source.file else None, source.n or 0, sweep_spec.seed)
    out.mkdir(parents=True, exist_ok=True)
    from batbot.core.throws import write_throws

    write_throws(df, out / "throws.parquet")
    with progress_bar("trials") as bar:
        task = bar.add_task("trials", total=None)
        frame = run_sweep(sweep_spec, df, out, scheduler=scheduler, workers=workers, log=log,
                          progress=lambda done, total: bar.update(task, completed=done, total=total),
                          recompute_stale=recompute_stale)
    for label, part in frame.groupby(["cond.planner.variant", "condition"] if "cond.planner.variant" in frame
                                     else ["condition"], sort=False):
        print_run_summary(part, f"{sweep_spec.name}: {label}")
    console.print(f"wrote {out / 'results.parquet'} ({len(frame)} trials)")


@app.command()
def export(
    run_dir: Annotated[Path, typer.Argument(help="A run folder with logs/*.mcap (simulate or sweep).")],
    out: Annotated[Path, typer.Option(help="The per-tick table (.parquet).")] = Path("dataset.parquet"),
) -> None:
    """Turn a run's MCAP logs into one tidy per-tick table (schema: batbot.core.export)."""
    from batbot.core.export import export_run

    if out.suffix != ".parquet":
        raise InputError("--out", f"{str(out)!r} must end in .parquet")
    path, trials = export_run(run_dir, out)
    console.print(f"wrote {path} ({trials} trials)")


@app.command()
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
    from batbot.core.reproduction import build_report

    md, html = build_report(run_dirs, out, figures_from, tuple(include or ()))
    console.print(f"wrote {md} and {html}")


def print_run_summary(frame, title: str) -> None:
    """Success (batted balls) with its Wilson 95 % interval, the outcomes, the bat at contact beside the
    paper's figures, timing, torque."""
    from rich.table import Table

    from batbot.core.runs import summarize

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


def _write_parquet(df, path: Path) -> None:
    """Atomically (temp name, then rename)."""
    from batbot.core.atomic import write_atomic

    write_atomic(path, lambda tmp: df.to_parquet(tmp, index=False))


if __name__ == "__main__":  # pragma: no cover
    app()
