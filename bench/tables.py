"""The tables `batbot bench` prints from the results of `run_benchmarks` (the same figures as results.json)."""

from __future__ import annotations

from rich.console import Console
from rich.table import Table

from .bench import SLOWED
from .native_profile import CODE_GROUPS


def _phase_cell(p: dict) -> str:
    return f"{p['median_us']:.0f} / {p['ticks per trial']:.0f} / {100 * p['share of time']:.0f} %"


def print_results(results: dict, console: Console) -> None:
    """Every table of a benchmark run, in the order of docs/speed.md."""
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
    loop.add_row("controller, each tick's least of "
                 f"{next(iter(combos.values()))['controller loop, least of the runs']['runs']} runs",
                 *(f"{r['controller loop, least of the runs']['median_us']:.0f} / "
                   f"{r['controller loop, least of the runs']['p99_us']:.0f}" for r in combos.values()))
    loop.add_row("each run's p99 (host-slowed)",
                 *(", ".join(f"{run['p99_us']:.0f} ({100 * run['host-slowed share']:.0f} %)" for run in r["runs"])
                   for r in combos.values()))
    console.print(loop)
    phases = Table(title="The same ticks by phase: median µs of a whole tick (all stages) / ticks per trial / "
                         "share of the trials' time")
    phases.add_column("phase")
    for name in combos:
        phases.add_column(name, justify="right")
    for phase in next(iter(combos.values()))["by phase"]:
        phases.add_row(phase, *(_phase_cell(r["by phase"][phase]) for r in combos.values()))
    console.print(phases)
    table = Table(title=f"Isolated ticks and floors, µs (pinned core: {results['pinned_core']})")
    for col in ("what", "variant", "median", "p99", "max", "samples"):
        table.add_column(col, justify="right" if col not in ("what", "variant") else "left")
    for what in ("planner_tick", "planner_tick_by_mode", "swing_start", "floors"):
        for variant, s in results.get(what, {}).items():
            table.add_row(what.replace("_", " "), variant, f"{s['median_us']:.1f}", f"{s['p99_us']:.1f}",
                          f"{s['max_us']:.1f}", str(s["samples"]))
    console.print(table)
    jitter = results["machine_jitter"]
    console.print(f"Machine jitter: the same pure-Python work timed {jitter['samples']} times, "
                  f"{jitter['median_us']:.1f} / {jitter['p99_us']:.1f} µs median / p99 "
                  f"(p99 {jitter['p99 / median']:.2f}× the median, whatever the code; "
                  f"{100 * jitter['host-slowed share']:.1f} % of them slowed, over {SLOWED:g}× the least)")
    gaps = results["host_gaps"]
    console.print(f"Host gaps: a clock-reading loop lost the core {gaps['gaps per s']:.0f} times a second for more "
                  f"than {gaps['threshold_us']:g} µs ({gaps['median_us']:.1f} / {gaps['p99_us']:.1f} µs median / "
                  f"p99, every {gaps['median interval_us']:.0f} µs at the median, "
                  f"{100 * gaps['share of time']:.1f} % of the time)")
    speed = Table(title="Trial throughput on one core (simulated seconds per wall second)")
    for col in ("run", "simulated (s)", "× real time (median)", "range"):
        speed.add_column(col, justify="left" if col == "run" else "right")
    for name, r in results["trial_throughput"].items():
        lo, hi = r["realtime_factor_range"]
        speed.add_row(name, f"{r['sim_s']:.2f}", f"{r['realtime_factor']:.1f}", f"{lo:.1f}–{hi:.1f}")
    console.print(speed)
    shared = results.get("shared_frames")
    if shared is not None:
        console.print(f"Shared camera frames (the paper grid, {shared['trials']} trials, one core): "
                      f"{shared['alone_trials_per_s']:.2f} trials/s each alone, {shared['shared_trials_per_s']:.2f} "
                      f"throw by throw ({shared['speed-up']:.2f}×); {shared['frames_replayed']} frames replayed from "
                      f"{shared['recordings']} recordings, {shared['replays_gone_alone']} replays went on alone"
                      + (f" ({shared['frames_extended']} frames recorded after a recording's end)"
                         if "frames_extended" in shared else "")
                      + (f"; with the starts shared too {shared['starts_shared_trials_per_s']:.2f} "
                         f"({shared['starts speed-up']:.2f}× more; {shared['starts_taken_over']} trials took over one "
                         f"of {shared['starts_saved']} starts, skipping {shared['ticks_skipped']} ticks)"
                         if "starts_saved" in shared else "")
                      + f"; rows identical: {'yes' if shared['rows_identical'] else 'NO'}")
    scaling = results["sweep_scaling"]
    console.print("Sweep scaling, steady state: " + ", ".join(
        f"{k} {v['trials_per_s']:.2f} trials/s" for k, v in scaling.items() if isinstance(v, dict))
        + f"; speed-up 2 vs 1 worker {scaling['speed-up 2 vs 1 (dask)']:.2f}×")
    console.print(f"Peak RSS {results['peak_rss_mb']:.0f} MB; MCAP per simulated second with --log all: " + ", ".join(
        f"{v / 1e6:.2f} MB ({k})" for k, v in results["mcap_bytes_per_sim_s"].items()))
    spots = Table(title=f"Hot spots of a trial (cProfile, quintic + RLS): own time; "
                        f"{results['hot_spots']['calls_per_tick']:.0f} Python-level calls per tick")
    for col in ("function", "share", "calls per tick"):
        spots.add_column(col, justify="left" if col == "function" else "right")
    for row in results["hot_spots"]["top"][:10]:
        spots.add_row(row["function"], f"{100 * row['own_time_share']:.1f} %", f"{row['calls_per_tick']:.2f}")
    console.print(spots)
    console.print(native_profile_table(results["native_profile"]))
    cost = results["compile_cost"]
    console.print(f"Compiled kernels (numba, cache=True): a first process on this machine takes "
                  f"{cost['first_process_s']:.1f} s to run its first two trials, a later one "
                  f"{cost['cached_process_s']:.1f} s: "
                  f"the one-off compile costs {cost['compile_s']:.1f} s")
    repro = results.get("reproduce")
    console.print("make reproduce: " + ("not recorded on this machine yet" if repro is None else
                                        f"{repro['wall_s'] / 60:.1f} min wall at {repro['git_commit'][:7]} "
                                        f"({repro['finished_utc']}, {repro['cpu_count']} cores)"))
    base, speedup = results.get("reproduce_baseline"), results.get("reproduce_speedup")
    if base is not None:
        console.print(f"make reproduce-baseline: {base['wall_s'] / 60:.1f} min wall at {base['git_commit'][:7]} "
                      f"({base['finished_utc']})")
    if speedup is not None:
        console.print(f"make reproduce speed-up: {speedup['speed-up']:.2f}x, the two runs ended "
                      f"{speedup['hours_apart']:.1f} h apart" + ("" if speedup["same_session"] else
                                                                  " (not one session: not judged)"))
    console.print(library_floor_table(results["library_floor"]))
    targets = Table(title="Targets (the libraries' bound: the figure if batbot's own per-tick code cost nothing)")
    for col in ("what", "target", "measured", "met", "libraries' bound", "libraries allow it"):
        targets.add_column(col, justify="left" if col == "what" else "right")
    for row in results["targets"]:
        bound = "libraries_bound" in row
        targets.add_row(row["what"], f"{row['target']:g}", f"{row['measured']:.2f}", "yes" if row["met"] else "NO",
                        f"{row['libraries_bound']:.2f}" if bound else "",
                        ("yes" if row["libraries_allow"] else "NO") if bound else "")
    console.print(targets)


def library_floor_table(floor: dict) -> Table:
    """The libraries' floor (bench/library_floor.py): µs per tick by who spends it, and the ceilings it sets."""
    table = Table(title="What bounds a trial: µs per tick inside each library and in batbot's own code (the same "
                        "trials as the loop above, every library call timed)")
    table.add_column("")
    for name in floor:
        table.add_column(name, justify="right")
    first = next(iter(floor.values()))
    for what in first["per tick, us"]:
        table.add_row(what, *(f"{f['per tick, us'][what]:.1f}" for f in floor.values()),
                      style="bold" if what == "all" else None)
    table.add_row("× real time of the ticks", *(f"{f['realtime factor of the ticks']:.1f}" for f in floor.values()))
    table.add_row("ceiling, libraries alone", *(f"{f['realtime factor ceiling, libraries alone']:.1f}"
                                                for f in floor.values()), style="bold")
    table.add_row("ceiling, libraries + kernels", *(f"{f['realtime factor ceiling, libraries and kernels']:.1f}"
                                                    for f in floor.values()))
    table.add_row("controller loop p99, µs", *(f"{f['controller loop, us']['p99']:.0f}" for f in floor.values()))
    table.add_row("its libraries' p99, µs", *(f"{f['controller loop floor, libraries alone, us']['p99']:.0f}"
                                              for f in floor.values()), style="bold")
    return table


def native_profile_table(profile: dict):
    """The py-spy table of `batbot bench`: share of a trial's samples per stage, split by the code the CPU
    was in (or the line saying why there is no profile)."""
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
