"""Benchmarks (`batbot bench`, `make bench`): speed is measured here, never in timed tests.

Planner tick: one 1 ms cycle of the hybrid planner during a swing whose hitting point moves 10 cm
(the paper's Fig. 11 case): l_HT^-1, the HT re-plan, the command, and the dynamics check. Measured
per tick with the garbage collector paused (a real-time loop would not collect mid-swing) on one
pinned core where the OS allows it. The estimator's share joins when the estimators exist.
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


def summary(seconds: np.ndarray) -> dict:
    """Median, 99th percentile and max in microseconds."""
    us = seconds * 1e6
    return {"median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)),
            "max_us": float(us.max()), "samples": int(us.size)}


def run_benchmarks(config: ExperimentConfig, swings: int = 30) -> dict:
    """All benchmarks as one JSON-able record."""
    core = pin_to_one_core()
    robot = Robot(config.robot_profile)
    results = {"batbot": __version__, "python": platform.python_version(), "machine": platform.machine(),
               "cpu_count": os.cpu_count(), "pinned_core": core, "planner_tick": {}, "swing_start": {}}
    for variant in ("quintic", "ruckig"):
        results["planner_tick"][variant] = summary(planner_tick_times(robot, config, variant, swings))
        results["swing_start"][variant] = summary(swing_start_times(robot, config, variant))
    return results


def write_results(results: dict, path: Path) -> Path:
    """JSON, written atomically."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(results, indent=2) + "\n")
    tmp.replace(path)
    return path
