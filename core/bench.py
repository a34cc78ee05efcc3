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


def run_benchmarks(config: ExperimentConfig, swings: int = 30, trials: int = 6, tmp: Path | None = None) -> dict:
    """All benchmarks as one JSON-able record."""
    import tempfile

    core = pin_to_one_core()
    robot = Robot(config.robot_profile)
    results = {"batbot": __version__, "python": platform.python_version(), "machine": platform.machine(),
               "cpu_count": os.cpu_count(), "pinned_core": core, "planner_tick": {}, "swing_start": {},
               "estimator_tick": {}, "vision_tick": {}, "trial_throughput": {}}
    for variant in ("quintic", "ruckig"):
        results["planner_tick"][variant] = summary(planner_tick_times(robot, config, variant, swings))
        results["swing_start"][variant] = summary(swing_start_times(robot, config, variant))
    per_tick = vision_and_estimator_times(config)
    results["vision_tick"]["stereo"] = summary(per_tick["vision"])
    for kind in ("rls", "kalman"):
        results["estimator_tick"][kind] = summary(per_tick[kind])
    with tempfile.TemporaryDirectory(dir=tmp) as scratch:
        for log in ("none", "all"):
            results["trial_throughput"][f"log {log}"] = trial_throughput(config, trials, log, Path(scratch))
    results["trial_throughput"]["pybullet alone"] = pybullet_ceiling(config)
    return results


def write_results(results: dict, path: Path) -> Path:
    """JSON, written atomically."""
    return write_text(path, json.dumps(results, indent=2) + "\n")
