"""Benchmarks (`batbot bench`, `make bench`): speed is measured here, never in timed tests.

- planner tick: one 1 ms cycle of the hybrid planner during a swing whose hitting point moves 10 cm
  (the paper's Fig. 11 case): l_HT^-1, the HT re-plan, the command, and the dynamics check;
- estimator tick: one measurement update plus the hitting-point prediction, per estimator;
- vision tick: both cameras rendered, thresholded, centroided, servoed and triangulated;
- trial throughput: simulated seconds per wall second of whole closed-loop trials, with no log and
  with the full MCAP log, beside PyBullet stepping the same world with no controller (the ceiling).
Per-tick figures are taken with the garbage collector paused (a real-time loop would not collect
mid-swing) on one pinned core where the OS allows it.
"""

from __future__ import annotations

import gc
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from batbot.core import __version__
from batbot.core.atomic import write_text
from batbot.core.config import ExperimentConfig
from batbot.core.planner import TICK, HitEstimate, HybridPlanner
from batbot.core.robot import Robot


def pin_to_one_core() -> int | None:
    """Pin this process to its last allowed core (less jitter); the core, or None if not possible."""
    try:
        core = max(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {core})
        return core
    except (AttributeError, OSError):
        return None


def planner_tick_times(robot: Robot, config: ExperimentConfig, variant: str, swings: int = 30) -> np.ndarray:
    """Seconds per planner tick over `swings` swings (swing-start tick excluded: it plans once)."""
    planner_cfg = config.planner.model_copy(update={"variant": variant})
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


def _throw_path(config: ExperimentConfig):
    from batbot.core.ball import ForceModel, fly

    flight = fly([2.5, -0.93, 0.5], [-7.0, 0.0, 1.0], [0.0, 0.0, 0.0], ForceModel.of(config.ball))
    return flight


def vision_and_estimator_times(config: ExperimentConfig, throws: int = 5) -> dict[str, np.ndarray]:
    """Seconds per vision tick and per estimator tick (update + prediction) along real flights."""
    from batbot.core.estimation import make_estimator
    from batbot.core.vision import StereoVision

    flight = _throw_path(config)
    out = {"vision": [], "rls": [], "kalman": []}
    gc.disable()
    try:
        for rep in range(throws):
            vision = StereoVision(config.vision, np.random.default_rng(rep))
            vision.reset(flight.position(0.0))
            estimators = {k: make_estimator(config.estimator.model_copy(update={"kind": k}), config.ball)
                          for k in ("rls", "kalman")}
            for k in range(330):
                t = k * TICK
                t0 = time.perf_counter_ns()
                m = vision.tick(t, flight.position(t))
                out["vision"].append(time.perf_counter_ns() - t0)
                if m is None:
                    continue
                for kind, est in estimators.items():
                    t0 = time.perf_counter_ns()
                    est.update(m.t_capture, m.position)
                    est.predict_crossing(t, config.estimator.zone_x)
                    out[kind].append(time.perf_counter_ns() - t0)
    finally:
        gc.enable()
    return {k: np.array(v) * 1e-9 for k, v in out.items()}


def trial_throughput(config: ExperimentConfig, trials: int, log: str, tmp: Path) -> dict:
    """Simulated seconds per wall second for whole trials (one core), with `log` ("none" or "all")."""
    from batbot.core.runs import simulate
    from batbot.core.throws import generate_throws

    throws = generate_throws(config.throws, config.ball, trials, seed=123)
    t0 = time.perf_counter()
    config = config.with_overrides(sim={"follow_through": log == "all"})  # as `batbot simulate` does
    frame = simulate(config, throws, seed=123, out=tmp / log, log=log)
    wall = time.perf_counter() - t0
    simulated = float(np.nansum(frame.get("sim_time", np.full(len(frame), np.nan))))
    return {"trials": trials, "wall_s": wall, "sim_s": simulated, "realtime_factor": simulated / wall}


def pybullet_ceiling(config: ExperimentConfig, seconds: float = 2.0) -> dict:
    """PyBullet stepping the same world (arm, bat, ball) with no controller, vision or planner."""
    from batbot.core.quiet_pybullet import pybullet as p
    from batbot.core.simulation import BatWorld

    robot = Robot(config.robot_profile)
    with BatWorld(robot, config.sim, config.ball) as world:
        world.reset(np.asarray(config.planner.start_posture), [2.5, -0.93, 0.5], [-7.0, 0.0, 1.0], [0, 0, 0])
        steps = int(seconds / TICK)
        t0 = time.perf_counter()
        for _ in range(steps):
            p.stepSimulation(physicsClientId=world.client)
        wall = time.perf_counter() - t0
    return {"sim_s": seconds, "wall_s": wall, "realtime_factor": seconds / wall}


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

    from batbot.core.quiet_pybullet import pybullet as p
    from batbot.core.simulation import BatWorld

    robot = Robot(config.robot_profile)
    q = np.asarray(config.planner.start_posture, float)
    out: dict[str, list] = {"ruckig calculate": [], "pinocchio rnea": [], "pybullet step": [], "pd + physics tick": []}
    otg, inp = ruckig.Ruckig(2), ruckig.InputParameter(2)
    inp.current_position, inp.target_position = [0.0, 0.0], [0.5, -0.4]
    inp.target_velocity, inp.target_acceleration = [1.5, 1.0], [1.5, 2.0]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [10.0, 10.0], [400.0, 300.0], [2e4, 1.6e4]
    inp.minimum_duration = 0.2
    with BatWorld(robot, config.sim, config.ball) as world:
        world.reset(q, [2.5, -0.93, 0.5], [-7.0, 0.0, 1.0], [0, 0, 0])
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


def sweep_scaling(config_name: str, throws: int, tmp: Path) -> dict:
    """Trials per second of the same small sweep in-process (1 worker), on a local Dask cluster with 1 and
    with 2 worker processes; the 2-vs-1 speed-up."""
    from batbot.core.sweep import SweepSpec, base_config, run_sweep
    from batbot.core.throws import generate_throws

    spec = SweepSpec(name="bench", config=config_name, seed=11, log="none", throws={"n": throws},
                     grid={"planner.variant": ["quintic", "ruckig"]})
    cfg = base_config(spec)
    frame = generate_throws(cfg.throws, cfg.ball, throws, spec.seed)
    out = {}
    for label, workers in (("1 process", 0), ("dask, 1 worker", 1), ("dask, 2 workers", 2)):
        t0 = time.perf_counter()
        rows = run_sweep(spec, frame, tmp / label.replace(" ", "_").replace(",", ""), workers=workers)
        out[label] = {"trials": len(rows), "wall_s": time.perf_counter() - t0,
                      "trials_per_s": len(rows) / (time.perf_counter() - t0)}
    out["speed-up 2 vs 1 (dask)"] = out["dask, 2 workers"]["trials_per_s"] / out["dask, 1 worker"]["trials_per_s"]
    return out


def peak_rss_mb() -> float:
    """Peak resident memory of this process (MB)."""
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run_benchmarks(config: ExperimentConfig, swings: int = 30, trials: int = 6, tmp: Path | None = None) -> dict:
    """All benchmarks as one JSON-able record."""
    import tempfile

    from batbot.core.runs import versions

    all_cores = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    results = {"batbot": __version__, "python": platform.python_version(), "machine": platform.machine(),
               "cpu_count": os.cpu_count(), "versions": versions(), "planner_tick": {}, "swing_start": {},
               "estimator_tick": {}, "vision_tick": {}, "floors": {}, "trial_throughput": {}}
    with tempfile.TemporaryDirectory(dir=tmp) as scratch:
        results["sweep_scaling"] = sweep_scaling(config.name, 16, Path(scratch))  # before pinning: 2 cores
    core = pin_to_one_core()
    results["pinned_core"] = core
    robot = Robot(config.robot_profile)
    for variant in ("quintic", "ruckig"):
        results["planner_tick"][variant] = summary(planner_tick_times(robot, config, variant, swings))
        results["swing_start"][variant] = summary(swing_start_times(robot, config, variant))
    per_tick = vision_and_estimator_times(config)
    results["vision_tick"]["stereo"] = summary(per_tick["vision"])
    for kind in ("rls", "kalman"):
        results["estimator_tick"][kind] = summary(per_tick[kind])
    for name, seconds in floors(config).items():
        results["floors"][name] = summary(seconds)
    loop = sum(results[k][v]["median_us"] for k, v in (("vision_tick", "stereo"), ("estimator_tick", "kalman"),
                                                       ("planner_tick", "ruckig"), ("floors", "pd + physics tick")))
    results["loop_share_of_1ms"] = {"slowest stages, medians (vision + kalman + ruckig + PD/physics)": loop / 1000.0}
    with tempfile.TemporaryDirectory(dir=tmp) as scratch:
        for log in ("none", "summary", "all"):
            results["trial_throughput"][f"log {log}"] = trial_throughput(config, trials, log, Path(scratch))
        logs = list((Path(scratch) / "all" / "logs").glob("*.mcap"))
        sim_s = results["trial_throughput"]["log all"]["sim_s"]
        results["mcap_bytes_per_sim_s"] = sum(f.stat().st_size for f in logs) / sim_s if sim_s else float("nan")
    results["trial_throughput"]["pybullet alone"] = pybullet_ceiling(config)
    results["peak_rss_mb"] = peak_rss_mb()
    if all_cores:
        os.sched_setaffinity(0, all_cores)
    return results


def write_results(results: dict, path: Path) -> Path:
    """JSON, written atomically."""
    return write_text(path, json.dumps(results, indent=2) + "\n")
