"""Benchmarks (`batbot bench`, `make bench`): speed is measured here, never in timed tests.

- controller loop: whole closed-loop trials with a clock at every stage boundary of every tick
  (trial.STAGES). The robot's own computer would run "vision" (centroid, servo, stereo, delivery),
  "estimator" (update + hitting-point prediction), "planner" (incl. its dynamics check) and "pd": their sum
  per tick is the controller's 1 kHz loop. Image synthesis, physics and bookkeeping are the simulator's.
- planner tick in isolation: one 1 ms cycle during a swing whose hitting point moves 10 cm (the paper's
  Fig. 11 case), and the swing-start tick (l^-1, both plans, the whole-plan check); the same swing tick in each of
  the planner's modes (hybrid, sw, ht) for the quintic and Ruckig ("planner_tick_by_mode");
- floors: one Ruckig calculate, one Pinocchio RNEA, one PyBullet step of the same world;
- trial throughput: simulated seconds per wall second of whole trials with log none / summary / all,
  beside PyBullet stepping the same world with no controller (the ceiling), repeated;
- sweep scaling: trials per second in-process and on a local Dask cluster of 1 and 2 workers, timed
  after the cluster is up and every worker has its world (steady state), repeated;
- memory and size: peak RSS of one process running trials, MCAP bytes per simulated second;
- where the time goes: py-spy samples `batbot simulate --log summary` with native frames, and every sample
  is sorted by the stage of the loop it is in and by the code the CPU was executing (Python, numpy, the
  libraries' C++, libc); a cProfile pass counts the Python-level calls per tick;
- what bounds it: the controller loop's trials again with every call into PyBullet, Pinocchio, Ruckig, the pixel
  noise's Generator and batbot's kernels timed (library_floor.py): µs per tick by who spends it, and the real-time
  factor and loop p99 the libraries alone would allow, set beside the targets.
Per-tick figures are taken with the garbage collector paused (a real-time loop would not collect
mid-swing) on one pinned core where the OS allows it.
"""

from __future__ import annotations

import gc
import json
import math
import os
import platform
import time
from collections.abc import Callable
from datetime import datetime
from pathlib import Path

import numpy as np

from batbot.core import __version__
from batbot.core.atomic import write_text
from batbot.core.config import ExperimentConfig
from batbot.core.experiments.executor import DEFAULT_IMAGE_RATE_HZ
from batbot.core.planning.generators import TICK, VARIANTS
from batbot.core.planning.planner import EventKind, HitEstimate, HybridPlanner
from batbot.core.planning.swing_design import design_swing
from batbot.core.world.robot import Robot

from .library_floor import library_floor
from .native_profile import native_profile


def pin_to_one_core() -> int | None:
    """Pin this process to its last allowed core (less jitter); the core, or None if not possible."""
    try:
        core = max(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {core})
        return core
    except (AttributeError, OSError):
        return None


def planner_tick_times(robot: Robot, config: ExperimentConfig, variant: str, swings: int = 30,
                       mode: str = "hybrid") -> np.ndarray:
    """Seconds per planner tick over `swings` swings (swing-start tick excluded: it plans once), in the planner's
    `mode` (hybrid, sw, ht)."""
    planner_cfg = config.planner.model_copy(update={"variant": variant, "mode": mode})
    planner = HybridPlanner(robot, planner_cfg)
    t_b = planner_cfg.hit_time
    start = np.asarray(planner_cfg.nominal_hit_point, float)
    move = np.array([0.0, 0.0, 0.10])
    n = int(round(t_b / TICK))
    estimates = [HitEstimate(start + move * k / n, t_b - k * TICK) for k in range(n + 1)]
    times = np.empty((swings, n))
    gc.collect()
    gc.disable()
    try:
        for rep in range(swings):
            planner.reset()
            planner.tick(0.0, estimates[0])
            for k in range(1, n + 1):
                t0 = time.perf_counter_ns()
                planner.tick(k * TICK, estimates[k])
                times[rep, k - 1] = time.perf_counter_ns() - t0
    finally:
        gc.enable()
    return times.ravel() * 1e-9


MODES = ("hybrid", "sw", "ht")  # the planner's modes, timed per swing tick on the moving point of planner_tick_times
MODE_VARIANTS = ("quintic", "ruckig")
MODE_SWINGS = 10  # swings per mode and variant (a few seconds in all)


def swing_start_times(robot: Robot, config: ExperimentConfig, variant: str, repeats: int = 30) -> np.ndarray:
    """Seconds for the swing-start tick (l^-1, both plans, the whole-plan dynamics check)."""
    planner = HybridPlanner(robot, config.planner.model_copy(update={"variant": variant}))
    estimate = HitEstimate(np.asarray(config.planner.nominal_hit_point, float), config.planner.hit_time)
    out = np.empty(repeats)
    for i in range(repeats):
        planner.reset()
        t0 = time.perf_counter_ns()
        planner.tick(0.0, estimate)
        out[i] = time.perf_counter_ns() - t0
    return out * 1e-9


class StageClock:
    """The clock handed to run_trial: a perf_counter_ns mark at every stage boundary of every tick."""

    def __init__(self):
        self._marks: list[int] = []

    def __call__(self, _stage: int) -> None:
        self._marks.append(time.perf_counter_ns())

    def stage_seconds(self) -> np.ndarray:
        """(ticks, len(STAGES)) seconds per stage per complete tick."""
        from batbot.core.experiments.trial import STAGES

        width = len(STAGES) + 1
        marks = np.array(self._marks[: len(self._marks) // width * width], dtype=np.int64).reshape(-1, width)
        return np.diff(marks, axis=1) * 1e-9


# A tick's phase, as the planner's command of that tick has it, and whether the ball has been seen yet
PHASES = ("before first detection", "tracking", "swing", "follow-through", "not swung")


def tick_phases(events, ticks: int) -> np.ndarray:
    """The PHASES index of each of a trial's first `ticks` ticks, from the trial's events: swing from the tick
    that starts it to the one before the planned impact, follow-through from the impact on, "not swung" from the
    decision on, and before a swing "tracking" from the first detection on."""
    at = {}
    for event in events:
        at.setdefault(event.name, event.t)
    t = np.arange(ticks) * TICK + TICK / 2  # between the tick's time and the next: no rounding at the edges
    phase = np.where(t > at.get(EventKind.FIRST_DETECTION, np.inf), 1, 0)
    if EventKind.SWING_START in at:
        phase[t > at[EventKind.SWING_START]] = 2
        phase[t > at.get(EventKind.PLANNED_IMPACT, np.inf)] = 3  # none: the trial ended mid-swing
    if EventKind.NO_SWING in at:
        phase[t > at[EventKind.NO_SWING]] = 4
    return phase


def _by_phase(ticks: np.ndarray, phases: np.ndarray, trials: int) -> dict:
    """Per phase: ticks per trial, the median tick (all stages), and the phase's share of the trials' time."""
    total = ticks.sum(axis=1)
    return {name: {"ticks per trial": float((phases == k).sum() / trials),
                   "median_us": float(np.median(total[phases == k]) * 1e6) if (phases == k).any() else math.nan,
                   "share of time": float(total[phases == k].sum() / total.sum())}
            for k, name in enumerate(PHASES)}


def controller_loop(config: ExperimentConfig, trials: int, seed: int = 7, repeats: int = 5) -> dict:
    """Per-stage and whole-controller-loop cost per tick over `trials` closed-loop trials, for every
    planner variant x estimator: {"quintic+rls": {"stages": {...}, "controller loop": {...}}, ...}.

    The trials are run `repeats` times (the same ticks each time); the figures are the first run's, and "controller
    loop, least of the runs" takes each tick's smallest loop time over the runs: what the tick's code costs with
    most of the machine's noise (interrupts, the host's other guests) taken out, beside the jitter figure. "runs"
    gives each run's loop p99 and its host-slowed share (`host_slowed_share`): a run whose share is above 1 % has its
    p99 set by the machine, not by the code. The targets are judged on both, the first run's (noise included) and
    the least of the runs."""
    from batbot.core.experiments.trial import CONTROLLER_STAGES, STAGES, Throw, run_trial
    from batbot.core.throws.aiming import generate_throws
    from batbot.core.world.simulation import BatWorld

    robot = Robot(config.robot_profile)
    throws = [Throw.from_row(r) for r in generate_throws(config.throws, config.ball, trials, seed).to_dict("records")]
    columns = [STAGES.index(s) for s in CONTROLLER_STAGES]
    out = {}
    with BatWorld(robot, config.sim, config.ball) as world:
        for variant in VARIANTS:
            for kind in ("rls", "kalman"):
                cfg = config.with_fields({"planner.variant": variant, "estimator.kind": kind})
                run_trial(cfg, robot, throws[0], seed, world=world)  # warm caches (Ruckig planners, imports)
                runs, phases = [], []
                gc.collect()
                gc.disable()
                try:
                    for _ in range(repeats):
                        per_tick = []
                        for throw in throws:
                            clock = StageClock()
                            events = run_trial(cfg, robot, throw, seed, world=world, clock=clock).events
                            per_tick.append(clock.stage_seconds())
                            if len(runs) == 0:
                                phases.append(tick_phases(events, len(per_tick[-1])))
                        runs.append(np.concatenate(per_tick))
                finally:
                    gc.enable()
                ticks = runs[0]
                loops = [run[:, columns].sum(axis=1) for run in runs]  # s, each run's controller loop per tick
                wholes = [run.sum(axis=1) for run in runs]  # s, each run's whole ticks, all stages
                loop, least, least_whole = loops[0], np.min(loops, axis=0), np.min(wholes, axis=0)
                out[f"{variant}+{kind}"] = {
                    "stages": {name: summary(ticks[:, i]) for i, name in enumerate(STAGES)},
                    "controller loop": summary(loop),
                    "controller loop, least of the runs": {**summary(least), "runs": repeats},
                    "runs": [{"p99_us": float(np.percentile(run_loop, 99) * 1e6),
                              "host-slowed share": host_slowed_share(whole, least_whole)}
                             for run_loop, whole in zip(loops, wholes, strict=True)],
                    "p99 share of 1 ms": float(np.percentile(loop, 99) / TICK),
                    "ticks": int(loop.size),
                    "by phase": _by_phase(ticks, np.concatenate(phases), len(throws))}
    return out


SLOWED = 1.5  # a tick this many times its least time over identical runs was slowed by the machine


def host_slowed_share(ticks: np.ndarray, least: np.ndarray | float) -> float:
    """The share of a run's ticks (seconds) that took more than SLOWED times their `least` (per tick, or one for all)
    over runs of the same ticks. The runs compute the same thing tick by tick (same seeds, same code path), so such a
    tick's excess is the machine's: the host running this core slower for a while (the slowed ticks come in stretches
    of tens to a thousand, every stage slower alike), not an interrupt inside one stage."""
    return float(np.mean(ticks > SLOWED * least))


def trial_throughput(config: ExperimentConfig, trials: int, log: str, tmp: Path, repeats: int = 3) -> dict:
    """Simulated seconds per wall second for whole trials (one core), with `log` none / summary / all,
    through `simulate` as the CLI runs it; median and range over `repeats` runs."""
    from batbot.core.experiments.runs import simulate
    from batbot.core.throws.aiming import generate_throws

    throws = generate_throws(config.throws, config.ball, trials, seed=123)
    config = config.with_overrides(sim={"follow_through": log == "all"})  # as `batbot simulate` does
    factors, simulated, walls = [], 0.0, []
    for rep in range(repeats):
        t0 = time.perf_counter()
        frame = simulate(config, throws, seed=123, out=tmp / f"{log}-{rep}", log=log,
                         image_rate_hz=DEFAULT_IMAGE_RATE_HZ)  # as `batbot simulate` logs by default
        walls.append(time.perf_counter() - t0)
        simulated = float(np.nansum(frame.get("sim_time", np.full(len(frame), np.nan))))
        factors.append(simulated / walls[-1])
    return {"trials": trials, "sim_s": simulated, "wall_s": float(np.median(walls)),
            "realtime_factor": float(np.median(factors)), "realtime_factor_range": [min(factors), max(factors)],
            "repeats": repeats}


def mcap_bytes_per_sim_s(config: ExperimentConfig, trials: int, tmp: Path,
                         image_rates_hz: tuple[float, ...] = (0.0, DEFAULT_IMAGE_RATE_HZ, 1000.0)) -> dict:
    """Bytes of `--log all` MCAPs per simulated second, by the cameras' image rate (Hz; 0: no images)."""
    from batbot.core.experiments.runs import simulate
    from batbot.core.throws.aiming import generate_throws

    throws = generate_throws(config.throws, config.ball, trials, seed=123)
    config = config.with_overrides(sim={"follow_through": True})  # as `batbot simulate --log all` does
    out = {}
    for rate in image_rates_hz:
        folder = tmp / f"bytes-{rate:g}"
        frame = simulate(config, throws, seed=123, out=folder, log="all", image_rate_hz=rate)
        size = sum(f.stat().st_size for f in (folder / "logs").glob("*.mcap"))
        out[f"images {rate:g} Hz"] = size / float(np.nansum(frame["sim_time"]))
    return out


def hot_spots(config: ExperimentConfig, trials: int = 4, top: int = 15) -> dict:
    """Where a trial's time goes: cProfile over `trials` whole trials (quintic + RLS, no log): the
    functions with the most own time, with their share of the total and their calls per simulated tick,
    and the profiled function calls per tick in all. (cProfile's own overhead inflates small functions;
    the ranking and the flatness are what matter.)"""
    import cProfile
    import pstats

    from batbot.core.experiments.trial import Throw, run_trial
    from batbot.core.throws.aiming import generate_throws
    from batbot.core.world.simulation import BatWorld

    robot = Robot(config.robot_profile)
    throws = [Throw.from_row(r) for r in generate_throws(config.throws, config.ball, trials + 1, 3).to_dict("records")]
    profiler = cProfile.Profile()
    ticks = 0
    with BatWorld(robot, config.sim, config.ball) as world:
        run_trial(config, robot, throws[0], 3, world=world)  # warm
        profiler.enable()
        for throw in throws[1:]:
            ticks += round(run_trial(config, robot, throw, 3, world=world).row["sim_time"] / TICK)
        profiler.disable()
    stats = pstats.Stats(profiler).stats  # {(file, line, name): (calls, primitive calls, tottime, cumtime, ...)}
    total = sum(v[2] for v in stats.values())
    rows = sorted(stats.items(), key=lambda kv: kv[1][2], reverse=True)[:top]
    return {"calls_per_tick": sum(v[0] for v in stats.values()) / ticks,
            "top": [{"function": f"{Path(file).name}:{line}({name})", "own_time_share": v[2] / total,
                     "calls_per_tick": v[0] / ticks} for (file, line, name), v in rows]}


def pybullet_ceiling(config: ExperimentConfig, seconds: float = 2.0, repeats: int = 3) -> dict:
    """PyBullet stepping the same world (arm, bat, ball) with no controller, vision or planner."""
    from batbot.core.world.quiet_pybullet import pybullet as p
    from batbot.core.world.simulation import BatWorld

    robot = Robot(config.robot_profile)
    factors = []
    with BatWorld(robot, config.sim, config.ball) as world:
        for _ in range(repeats):
            world.reset(design_swing(robot, config.planner).start_posture, [2.5, -0.955, 0.5], [-7.0, 0.0, 1.0],
                        [0, 0, 0])
            steps = int(seconds / TICK)
            t0 = time.perf_counter()
            for _ in range(steps):
                p.stepSimulation(physicsClientId=world.client)
            factors.append(seconds / (time.perf_counter() - t0))
    median = float(np.median(factors))
    return {"sim_s": seconds, "wall_s": seconds / median, "realtime_factor": median,
            "realtime_factor_range": [min(factors), max(factors)], "repeats": repeats}


def machine_jitter(n: int = 20000, work: int = 1000) -> dict:
    """The same pure-Python work (`work` float multiply-adds, ~40 µs) timed `n` times (~1 s) with the collector
    paused: the spread this machine puts on any per-tick figure, whatever the code (the ratio p99 / median), and the
    share of the timings slowed beyond SLOWED times the least (`host_slowed_share`: the host's slow stretches, which
    slow every kind of work alike, arithmetic, cache-resident and memory-bound)."""
    times = np.empty(n)
    gc.disable()
    try:
        for k in range(n):
            t0 = time.perf_counter_ns()
            acc = 0.0
            for i in range(work):
                acc += i * 0.5
            times[k] = time.perf_counter_ns() - t0
    finally:
        gc.enable()
    out = summary(times * 1e-9)
    out["p99 / median"] = out["p99_us"] / out["median_us"]
    out["host-slowed share"] = host_slowed_share(times, times.min())
    return out


def host_gaps(seconds: float = 2.0, threshold_us: float = 5.0) -> dict:
    """The time the machine takes from this core unasked: a loop that only reads the clock (~0.1 µs a turn) for
    `seconds`, and every step between two reads longer than `threshold_us`: how often (per s), how long (median,
    p99, µs), their share of the time, and the median interval between them (µs). On this project's VM they come
    every 1 ms, ~10 µs each: the host's, as the guest's own timer ticks at 250 Hz; a loop of D µs then holds one in
    about D / 1000 of its ticks."""
    clock = time.perf_counter_ns
    threshold = int(threshold_us * 1000)
    starts, lengths = [], []
    gc.disable()
    try:
        begin = last = clock()
        end = begin + int(seconds * 1e9)
        while last < end:
            now = clock()
            if now - last > threshold:
                starts.append(last)
                lengths.append(now - last)
            last = now
    finally:
        gc.enable()
    span = (last - begin) * 1e-9
    us = np.array(lengths, float) * 1e-3
    return {"seconds": span, "threshold_us": threshold_us, "gaps per s": us.size / span,
            "median_us": float(np.median(us)) if us.size else math.nan,  # (no gap: no length)
            "p99_us": float(np.percentile(us, 99)) if us.size else math.nan,
            "share of time": float(us.sum() * 1e-6 / span),
            "median interval_us": float(np.median(np.diff(starts)) * 1e-3) if len(starts) > 1 else math.nan}


def summary(seconds: np.ndarray) -> dict:
    """Median, 99th percentile and max in microseconds."""
    us = seconds * 1e6
    return {"median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)),
            "max_us": float(us.max()), "samples": int(us.size)}


def floors(config: ExperimentConfig, n: int = 3000) -> dict[str, np.ndarray]:
    """Seconds per call of the libraries under the loop: one Ruckig calculate (2 joints), one Pinocchio
    RNEA, one PyBullet step of the batting world, and one PD + physics tick of batbot's world."""
    import pinocchio as pin
    import ruckig

    from batbot.core.world.quiet_pybullet import pybullet as p
    from batbot.core.world.simulation import BatWorld

    robot = Robot(config.robot_profile)
    q = design_swing(robot, config.planner).start_posture
    out: dict[str, list] = {"ruckig calculate": [], "pinocchio rnea": [], "pybullet step": [], "pd + physics tick": []}
    otg, inp = ruckig.Ruckig(2), ruckig.InputParameter(2)
    inp.current_position, inp.target_position = [0.0, 0.0], [0.5, -0.4]
    inp.target_velocity, inp.target_acceleration = [1.5, 1.0], [1.5, 2.0]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [10.0, 10.0], [400.0, 300.0], [2e4, 1.6e4]
    inp.minimum_duration = 0.2
    with BatWorld(robot, config.sim, config.ball) as world:
        world.reset(q, [2.5, -0.955, 0.5], [-7.0, 0.0, 1.0], [0, 0, 0])
        gc.disable()
        try:
            for _ in range(n):
                t0 = time.perf_counter_ns()
                otg.calculate(inp, ruckig.Trajectory(2))
                t1 = time.perf_counter_ns()
                pin.rnea(robot.model, robot.data, q, q, q)
                t2 = time.perf_counter_ns()
                p.stepSimulation(physicsClientId=world.client)
                t3 = time.perf_counter_ns()
                world.step(q, np.zeros(4))
                t4 = time.perf_counter_ns()
                for key, dt in zip(out, (t1 - t0, t2 - t1, t3 - t2, t4 - t3), strict=True):
                    out[key].append(dt)
        finally:
            gc.enable()
    return {k: np.array(v) * 1e-9 for k, v in out.items()}


def sweep_scaling(config_name: str, throws: int, tmp: Path, repeats: int = 3) -> dict:
    """Trials per second of the same sweep (both variants on `throws` throws) in-process and on a local
    Dask cluster of 1 and of 2 worker processes. Each cluster is started and warmed up (every worker has
    built its robot and world) before the clock starts: steady-state throughput, as in a long sweep, whose
    batches (cluster.batch_size) are 24 trials: `throws` must be enough for batches of that order (96 throws, 192
    trials: batches of 12; 24 throws gave batches of 2, whose per-task cost no long sweep pays).
    Median over `repeats` runs; the 2-vs-1-worker speed-up is the ratio of the medians."""
    from batbot.core.experiments.cluster import local_cluster
    from batbot.core.experiments.sweep import SweepSpec, base_config, run_sweep
    from batbot.core.throws.aiming import generate_throws

    def spec(seed: int, n: int) -> SweepSpec:
        return SweepSpec(name="bench", config=config_name, seed=seed, log="none", throws={"n": n},
                         grid={"planner.variant": ["quintic", "ruckig"]})

    timed = spec(11, throws)
    cfg = base_config(timed)
    frame = generate_throws(cfg.throws, cfg.ball, throws, timed.seed)
    warm = generate_throws(cfg.throws, cfg.ball, 4, 99)
    out = {}
    for label, workers in (("1 process", 0), ("dask, 1 worker", 1), ("dask, 2 workers", 2)):
        cluster = local_cluster(workers) if workers else None
        scheduler = None if cluster is None else cluster.scheduler_address
        try:
            run_sweep(spec(99, 4), warm, tmp / f"warm-{workers}", scheduler=scheduler,
                      workers=0 if not workers else None)
            rates = []
            for rep in range(repeats):
                t0 = time.perf_counter()
                rows = run_sweep(timed, frame, tmp / f"{workers}-{rep}", scheduler=scheduler,
                                 workers=0 if not workers else None)
                rates.append(len(rows) / (time.perf_counter() - t0))
        finally:
            if cluster is not None:
                cluster.close()
        out[label] = {"trials": len(rows), "trials_per_s": float(np.median(rates)),
                      "trials_per_s_range": [min(rates), max(rates)], "repeats": repeats}
    out["speed-up 2 vs 1 (dask)"] = out["dask, 2 workers"]["trials_per_s"] / out["dask, 1 worker"]["trials_per_s"]
    return out


def shared_frames_gain(config: ExperimentConfig, throws: int, seed: int = 11) -> dict:
    """The paper sweep's grid (three generators x both estimators) on `throws` throws in this process: every trial
    with its own camera frames (grid by grid, as before the frames were shared), then throw by throw with the frames
    shared (core/sensing/vision/replay.py), then with the ticks before the first swing attempt shared too
    (core/experiments/shared_start.py, as a sweep's batches run them): trials per second of each, the frames
    replayed, the replays that went on alone (and the frames they recorded after a recording's end, for the next
    replays), the starts taken over and the ticks they skipped, and whether every
    row came out the same."""
    from batbot.core.experiments.executor import SWEEP_LOGS, execute_trial
    from batbot.core.experiments.shared_start import SharedStarts
    from batbot.core.experiments.trial import Throw
    from batbot.core.sensing.vision.replay import SharedFrames
    from batbot.core.throws.aiming import generate_throws
    from batbot.core.world.simulation import BatWorld

    configs = [config.with_fields({"planner.variant": v, "estimator.kind": e}) for v in VARIANTS
               for e in ("rls", "kalman")]
    balls = [Throw.from_row(r) for r in generate_throws(config.throws, config.ball, throws, seed).to_dict("records")]
    robot, policy, frames = Robot(config.robot_profile), SWEEP_LOGS["none"], SharedFrames()
    both, starts = SharedFrames(), SharedStarts()
    with BatWorld(robot, config.sim, config.ball) as world:
        execute_trial(configs[0], robot, world, balls[0], seed, None, policy)  # warm
        t0 = time.perf_counter()
        alone = [execute_trial(c, robot, world, b, seed, None, policy) for c in configs for b in balls]
        t1 = time.perf_counter()
        shared = [execute_trial(c, robot, world, b, seed, None, policy, frames=frames) for b in balls for c in configs]
        t2 = time.perf_counter()
        started = [execute_trial(c, robot, world, b, seed, None, policy, frames=both, starts=starts) for b in balls
                   for c in configs]
        t3 = time.perf_counter()
        starts.release()
    by_id = {row["trial_id"]: json.dumps(row, sort_keys=True) for row in alone}
    return {"trials": len(alone), "alone_trials_per_s": len(alone) / (t1 - t0),
            "shared_trials_per_s": len(shared) / (t2 - t1), "speed-up": (t1 - t0) / (t2 - t1),
            "frames_replayed": frames.counts.replayed, "recordings": frames.counts.recorded,
            "replays_gone_alone": frames.counts.forked, "frames_extended": frames.counts.extended,
            "starts_shared_trials_per_s": len(started) / (t3 - t2), "starts speed-up": (t2 - t1) / (t3 - t2),
            "starts_saved": starts.counts.saved, "starts_taken_over": starts.counts.forked,
            "ticks_skipped": starts.counts.ticks_skipped,
            "rows_identical": all(by_id[row["trial_id"]] == json.dumps(row, sort_keys=True)
                                  for row in (*shared, *started))}


def compile_cost(tmp: Path) -> dict:
    """The compiled kernels' first-run cost on this machine: a fresh process runs one trial with an empty numba
    cache (every kernel compiled, then written to the cache) and another with that cache (loaded); their
    difference is what `cache=True` saves every later process."""
    import subprocess
    import sys

    code = ("import time; t0 = time.perf_counter()\n"
            "from batbot.core.config import load_config\n"
            "from batbot.core.experiments.trial import Throw, run_trial\n"
            "from batbot.core.throws.aiming import generate_throws\n"
            "from batbot.core.world.robot import Robot\n"
            "for kind in ('rls', 'kalman'):\n"
            "    c = load_config().with_fields({'estimator.kind': kind})\n"
            "    row = generate_throws(c.throws, c.ball, 1, 5).to_dict('records')[0]\n"
            "    run_trial(c, Robot(c.robot_profile), Throw.from_row(row), 5)\n"
            "print(time.perf_counter() - t0)\n")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp / "numba-cache")}
    runs = [float(subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                                 check=True).stdout.split()[-1]) for _ in range(2)]
    return {"first_process_s": runs[0], "cached_process_s": runs[1], "compile_s": runs[0] - runs[1]}


REPRODUCE_RECORD = Path("benchmarks/reproduce.json")  # written by `make reproduce` (bench/reproduce_time.py)
BASELINE_RECORD = Path("benchmarks/reproduce_baseline.json")  # written by `make reproduce-baseline`
SAME_SESSION_H = 12.0  # h between the two reproductions' ends within which their ratio counts as one session's


def reproduce_wall_time(path: Path = REPRODUCE_RECORD) -> dict | None:
    """`make reproduce`'s wall time as it last recorded it on this machine (with its commit), or None."""
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def reproduce_speedup(now: dict | None, baseline: dict | None) -> dict | None:
    """The baseline reproduction's wall time over this code's (both from their first step), with whether the two
    ended within SAME_SESSION_H of each other (on this noisy shared machine, runs days apart differ by 20 % and more);
    None unless both were recorded."""
    if now is None or baseline is None:
        return None
    apart = datetime.fromisoformat(now["finished_utc"]) - datetime.fromisoformat(baseline["finished_utc"])
    apart_h = abs(apart.total_seconds()) / 3600.0
    return {"speed-up": baseline["wall_s"] / now["wall_s"], "baseline_commit": baseline["git_commit"],
            "commit": now["git_commit"], "hours_apart": apart_h, "same_session": apart_h <= SAME_SESSION_H}


def peak_rss_mb() -> float:
    """Peak resident memory of this process (MB)."""
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


TARGETS = {  # on one core of a 2-core machine like CI's
    "controller loop p99 (us), quintic+rls": 100.0,
    "controller loop p99 (us), worst variant+estimator": 100.0,
    "controller loop p99 (us), worst variant+estimator, each tick's least of the runs": 100.0,  # the code's own
    "trial throughput, log summary (x real time)": 20.0,
    "trial throughput, log summary / PyBullet alone": 0.5,
    "sweep speed-up, 2 vs 1 worker": 1.8,
    "make reproduce speed-up vs the baseline, same session": 3.0,
}


def target_rows(results: dict) -> list[dict]:
    """Each target with the measured figure and whether it is met."""
    loops = results["controller_loop"]
    throughput = results["trial_throughput"]
    measured = {
        "controller loop p99 (us), quintic+rls": loops["quintic+rls"]["controller loop"]["p99_us"],
        "controller loop p99 (us), worst variant+estimator": max(v["controller loop"]["p99_us"]
                                                                 for v in loops.values()),
        "controller loop p99 (us), worst variant+estimator, each tick's least of the runs": max(
            v["controller loop, least of the runs"]["p99_us"] for v in loops.values()),
        "trial throughput, log summary (x real time)": throughput["log summary"]["realtime_factor"],
        "trial throughput, log summary / PyBullet alone": throughput["log summary"]["realtime_factor"]
        / throughput["pybullet alone"]["realtime_factor"],
        "sweep speed-up, 2 vs 1 worker": results["sweep_scaling"]["speed-up 2 vs 1 (dask)"],
    }
    speedup = results.get("reproduce_speedup")
    if speedup is not None and speedup["same_session"]:  # else not measured: two sessions' machines differ
        measured["make reproduce speed-up vs the baseline, same session"] = speedup["speed-up"]
    bounds = library_bounds(results) if "library_floor" in results else {}
    rows = []
    for name, target in TARGETS.items():
        if name not in measured:
            continue
        value = measured[name]
        met = value < target if "(us)" in name else value >= target
        row = {"what": name, "target": target, "measured": value, "met": bool(met)}
        if name in bounds:  # what the libraries alone allow (bench/library_floor.py)
            bound = bounds[name]
            # (not that it is reachable: only that the libraries, called as now, do not rule it out)
            row.update(libraries_bound=bound,
                       libraries_allow=bool(bound < target if "(us)" in name else bound >= target))
        rows.append(row)
    return rows


def library_bounds(results: dict) -> dict[str, float]:
    """Per target, the value it could reach if batbot's own per-tick code cost nothing and the libraries were called
    as now: the real-time factor ceiling of the config's own "variant+estimator" (the trial throughput's), the
    controller loop's library-only p99."""
    floor, own = results["library_floor"], results["config_variant"]
    p99 = {name: f["controller loop floor, libraries alone, us"]["p99"] for name, f in floor.items()}
    worst = max(p99.values())  # (the least of the runs has the same library calls: the same bound)
    return {"trial throughput, log summary (x real time)": floor[own]["realtime factor ceiling, libraries alone"],
            "controller loop p99 (us), quintic+rls": p99["quintic+rls"],
            "controller loop p99 (us), worst variant+estimator": worst,
            "controller loop p99 (us), worst variant+estimator, each tick's least of the runs": worst}


def run_benchmarks(config: ExperimentConfig, swings: int = 30, trials: int = 10, tmp: Path | None = None,
                   sweep_throws: int = 96, progress: Callable[[str], None] | None = None,
                   config_path: Path | None = None, profile_trials: int = 60, shared_throws: int = 8) -> dict:
    """All benchmarks as one JSON-able record; `progress` is told the name of each part as it starts.
    `config_path` is where `config` came from (None: the default config), for the sampled `batbot simulate`."""
    import tempfile

    from batbot.core.provenance import versions

    say = progress or (lambda _name: None)
    all_cores = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    results = {"batbot": __version__, "python": platform.python_version(), "machine": platform.machine(),
               "cpu_count": os.cpu_count(), "versions": versions(), "planner_tick": {}, "swing_start": {},
               "planner_tick_by_mode": {}, "floors": {}, "trial_throughput": {},
               "config_variant": f"{config.planner.variant}+{config.estimator.kind}"}
    say("sweep scaling (both cores)")
    with tempfile.TemporaryDirectory(dir=tmp) as scratch:
        results["sweep_scaling"] = sweep_scaling(config.name, sweep_throws, Path(scratch))
    say("where the time goes (py-spy, native frames)")  # before pinning: the sampler gets the other core
    with tempfile.TemporaryDirectory(dir=tmp) as scratch:
        results["native_profile"] = native_profile(config_path, profile_trials, Path(scratch))
    core = pin_to_one_core()
    results["pinned_core"] = core
    say("controller loop (closed-loop trials)")
    results["controller_loop"] = controller_loop(config, trials)
    say("the libraries' floor (the same trials, their calls timed)")
    results["library_floor"] = library_floor(config, trials, variants=tuple(results["controller_loop"]))
    robot = Robot(config.robot_profile)
    say("planner ticks")
    for variant in VARIANTS:
        results["planner_tick"][variant] = summary(planner_tick_times(robot, config, variant, swings))
        results["swing_start"][variant] = summary(swing_start_times(robot, config, variant))
    say("planner ticks by mode")
    for mode in MODES:
        for variant in MODE_VARIANTS:
            planner_tick_times(robot, config, variant, 1, mode)  # (warm: a mode's first swing builds its paths)
            results["planner_tick_by_mode"][f"{mode}+{variant}"] = summary(
                planner_tick_times(robot, config, variant, MODE_SWINGS, mode))
    say("floors")
    for name, seconds in floors(config).items():
        results["floors"][name] = summary(seconds)
    results["machine_jitter"] = machine_jitter()
    results["host_gaps"] = host_gaps()
    say("trial throughput")
    with tempfile.TemporaryDirectory(dir=tmp) as scratch:
        for log in ("none", "summary", "all"):
            results["trial_throughput"][f"log {log}"] = trial_throughput(config, trials, log, Path(scratch))
        results["mcap_bytes_per_sim_s"] = mcap_bytes_per_sim_s(config, trials, Path(scratch))
    results["trial_throughput"]["pybullet alone"] = pybullet_ceiling(config)
    say("shared camera frames (the paper grid, one core)")
    results["shared_frames"] = shared_frames_gain(config, shared_throws)
    say("hot spots (cProfile)")
    results["hot_spots"] = hot_spots(config)
    say("the kernels' compile cost (fresh processes)")
    with tempfile.TemporaryDirectory(dir=tmp) as scratch:
        results["compile_cost"] = compile_cost(Path(scratch))
    results["reproduce"] = reproduce_wall_time()
    results["reproduce_baseline"] = reproduce_wall_time(BASELINE_RECORD)
    results["reproduce_speedup"] = reproduce_speedup(results["reproduce"], results["reproduce_baseline"])
    results["peak_rss_mb"] = peak_rss_mb()
    results["targets"] = target_rows(results)
    if all_cores:
        os.sched_setaffinity(0, all_cores)
    return results


def write_results(results: dict, path: Path) -> Path:
    """JSON, written atomically."""
    return write_text(path, json.dumps(results, indent=2) + "\n")
