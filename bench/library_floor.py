"""What bounds a trial's speed: the time spent inside the libraries a trial must call, measured in whole trials.

A trial is run twice on the same throws and seed (the ticks are the same, so are the calls):
- once with the benchmark's stage clock alone, for the true time of every stage of every tick;
- once with every entry point into PyBullet, Pinocchio and Ruckig, the pixel-noise draws (numpy's Generator) and
  batbot's compiled kernels (numba's) wrapped in a perf_counter_ns timer, each
  call's time charged to its stage of its tick.

Libraries a trial cannot do without are PyBullet (the physics), Pinocchio (the model, kinematics, Jacobians and the
contact's mass matrix; the dynamics check's RNEA is batbot's compiled kernel over Pinocchio's model, counted with
batbot's kernels), Ruckig (the jerk-limited plans) and numpy's Generator (the pixel noise's stream). Their time,
binding layer included, is the floor no rewrite of batbot's own per-tick code can go below while they are called as
they are now; the rest of a tick is batbot's: its compiled kernels (dispatch included) and its Python and numpy
glue, which a compiled tick would remove. The ceilings are the real-time factor and the controller loop's p99 with
that rest taken away.

The wrappers replace module attributes of batbot's modules (`pybullet`, `pinocchio`, the kernels), Ruckig's class
methods and the cameras' noise generator for the time of the measured trials only, and put
them back after.
"""

from __future__ import annotations

import gc
import sys
import time
from collections.abc import Callable
from contextlib import contextmanager
from types import ModuleType

import numpy as np

from batbot.core.config import ExperimentConfig
from batbot.core.experiments.trial import STAGES
from batbot.core.planning.generators import TICK
from batbot.core.world.robot import Robot

LIBRARIES = ("PyBullet", "Pinocchio", "Ruckig", "numpy pixel noise")  # what a trial cannot do without
KERNELS = "batbot's compiled kernels"  # numba's
CATEGORIES = (*LIBRARIES, KERNELS)
OUTSIDE = -1  # the stage of a call made outside the ticks (trial setup, the row)


class CallTally:
    """Every timed call's (tick, stage, entry point, ns), each entry point's name and category, and the stage clock
    that says which tick and stage it is."""

    def __init__(self):
        self.tick, self.stage = -1, OUTSIDE
        self.calls: list[tuple[int, int, int, int]] = []
        self.names: list[str] = []  # per entry point: "library: function"
        self.categories: list[int] = []  # per entry point: its index in CATEGORIES

    def __call__(self, stage: int) -> None:  # the trial's clock (run_trial's `clock`)
        if stage == 0:
            self.tick += 1
        self.stage = stage if stage < len(STAGES) else OUTSIDE  # (the last mark ends the tick's bookkeeping)

    def timed(self, fn: Callable, category: int, name: str) -> Callable:
        """`fn` with its calls timed and charged to entry point `name` of `category` at the current tick and stage."""
        calls, clock, entry = self.calls, time.perf_counter_ns, len(self.names)
        self.names.append(f"{CATEGORIES[category]}: {name}")
        self.categories.append(category)

        def timed_call(*args, **kwargs):
            t0 = clock()
            try:
                return fn(*args, **kwargs)
            finally:
                calls.append((self.tick, self.stage, entry, clock() - t0))

        return timed_call


def _timed_module(module: ModuleType, tally: CallTally, category: int) -> ModuleType:
    """A stand-in for `module` whose functions are timed; its classes, constants and submodules are the module's."""
    proxy = ModuleType(module.__name__)
    for name in dir(module):
        value = getattr(module, name)
        timed = callable(value) and not isinstance(value, type | ModuleType)
        setattr(proxy, name, tally.timed(value, category, name) if timed else value)
    return proxy


class _TimedGenerator:
    """The cameras' pixel-noise Generator with its `standard_normal` timed (the rest, its state included, passes)."""

    def __init__(self, generator: np.random.Generator, tally: CallTally):
        self._generator = generator
        self.standard_normal = tally.timed(generator.standard_normal, LIBRARIES.index("numpy pixel noise"),
                                           "Generator.standard_normal")

    def __getattr__(self, name):
        return getattr(self._generator, name)


@contextmanager
def timed_libraries(tally: CallTally):
    """Wrap the libraries' entry points and batbot's kernels (see the module docstring) while inside."""
    import numba
    import pinocchio
    import ruckig

    from batbot.core.sensing.vision.stereo import StereoVision
    from batbot.core.world.quiet_pybullet import pybullet

    modules = {pybullet: _timed_module(pybullet, tally, LIBRARIES.index("PyBullet")),
               pinocchio: _timed_module(pinocchio, tally, LIBRARIES.index("Pinocchio"))}
    undo: list[tuple[object, str, object]] = []

    def swap(owner, name: str, value) -> None:
        undo.append((owner, name, getattr(owner, name)))
        setattr(owner, name, value)

    kernel = CATEGORIES.index(KERNELS)
    for module_name, module in list(sys.modules.items()):
        if not module_name.startswith("batbot.core") or module is None:
            continue
        for name, value in list(vars(module).items()):
            if isinstance(value, ModuleType) and value in modules:
                swap(module, name, modules[value])
            elif isinstance(value, numba.core.registry.CPUDispatcher):
                swap(module, name, tally.timed(value, kernel, f"{module_name.rsplit('.', 1)[-1]}.{name}"))
    ruckig_category = LIBRARIES.index("Ruckig")
    # (the dynamics check's RNEA is batbot's compiled kernel over Pinocchio's model: charged to batbot's kernels)
    for cls, method, category in ((ruckig.Ruckig, "calculate", ruckig_category),
                                  (ruckig.Trajectory, "at_time", ruckig_category)):
        original = getattr(cls, method)
        swap(cls, method, tally.timed(lambda self, *a, _f=original: _f(self, *a), category,
                                      f"{cls.__name__}.{method}"))
    own_init = StereoVision.__init__

    def init_with_timed_noise(vision, *args, **kwargs):
        own_init(vision, *args, **kwargs)
        vision._rng_pixels = _TimedGenerator(vision._rng_pixels, tally)

    swap(StereoVision, "__init__", init_with_timed_noise)
    try:
        yield
    finally:
        for owner, name, value in reversed(undo):
            setattr(owner, name, value)


def wrapper_overhead_ns(repeats: int = 20000) -> float:
    """ns a timed call adds to its own measured interval (the call through the wrapper's *args): the median over
    `repeats` timed calls of a C function that does nothing worth timing, subtracted from every timed call."""
    tally = CallTally()
    nothing = tally.timed(abs, 0, "abs")
    for _ in range(repeats):
        nothing(0)
    return float(np.median([ns for *_, ns in tally.calls]))


def _stage_clock_run(config, robot, throws, seed, world) -> tuple[list[np.ndarray], float]:
    """(per trial, (ticks, stages) s of each stage of each tick; the trials' simulated s), by the stage clock."""
    from batbot.bench.bench import StageClock
    from batbot.core.experiments.trial import run_trial

    per_trial, sim_s = [], 0.0
    for throw in throws:
        clock = StageClock()
        sim_s += run_trial(config, robot, throw, seed, world=world, clock=clock).row["sim_time"]
        per_trial.append(clock.stage_seconds())
    return per_trial, sim_s


def _library_run(config, robot, throws, seed, world) -> tuple[list[np.ndarray], np.ndarray, dict, float]:
    """The timed trials: per trial, (ticks, stages, categories) s in the libraries and kernels by tick and stage;
    the categories' s outside the ticks; s and calls per entry point over all ticks; the ns subtracted per call."""
    from batbot.core.experiments.trial import run_trial

    overhead = wrapper_overhead_ns()
    inside, outside, entries = [], np.zeros(len(CATEGORIES)), {}
    for throw in throws:
        tally = CallTally()
        with timed_libraries(tally):
            ticks = round(run_trial(config, robot, throw, seed, world=world, clock=tally).row["sim_time"] / TICK)
        calls = np.array(tally.calls, dtype=np.int64).reshape(-1, 4)
        seconds = np.maximum(calls[:, 3] - overhead, 0.0) * 1e-9
        category = np.asarray(tally.categories, dtype=np.int64)[calls[:, 2]]
        in_tick = (calls[:, 1] != OUTSIDE) & (calls[:, 0] >= 0) & (calls[:, 0] < ticks)
        per_tick = np.zeros((ticks, len(STAGES), len(CATEGORIES)))
        np.add.at(per_tick, (calls[in_tick, 0], calls[in_tick, 1], category[in_tick]), seconds[in_tick])
        inside.append(per_tick)
        outside += np.bincount(category[~in_tick], seconds[~in_tick], minlength=len(CATEGORIES))
        entry_s = np.bincount(calls[in_tick, 2], seconds[in_tick], minlength=len(tally.names))
        entry_n = np.bincount(calls[in_tick, 2], minlength=len(tally.names))
        for name, s, n in zip(tally.names, entry_s.tolist(), entry_n.tolist(), strict=True):
            if n:
                total = entries.setdefault(name, [0.0, 0])
                total[0] += s
                total[1] += n
    return inside, outside, entries, overhead


def library_floor(config: ExperimentConfig, trials: int = 8, seed: int = 7,
                  variants: tuple[str, ...] = ("quintic+rls", "ruckig+rls"), top: int = 12) -> dict:
    """For each "variant+estimator": per-tick µs by category (the libraries, batbot's kernels, batbot's Python), the
    measured controller loop and real-time factor of the trials' ticks, and their ceilings with batbot's own code
    (kernels and Python) costing nothing: what the libraries alone allow. See the module docstring."""
    from batbot.core.experiments.trial import CONTROLLER_STAGES, Throw, run_trial
    from batbot.core.throws.aiming import generate_throws
    from batbot.core.world.simulation import BatWorld

    robot = Robot(config.robot_profile)
    rows = generate_throws(config.throws, config.ball, trials, seed).to_dict("records")
    throws = [Throw.from_row(r) for r in rows]
    controller = [STAGES.index(s) for s in CONTROLLER_STAGES]
    libraries = list(range(len(LIBRARIES)))
    out: dict = {}
    with BatWorld(robot, config.sim, config.ball) as world:
        for name in variants:
            variant, kind = name.split("+")
            cfg = config.with_fields({"planner.variant": variant, "estimator.kind": kind})
            run_trial(cfg, robot, throws[0], seed, world=world)  # warm (kernels loaded, Ruckig set up)
            gc.collect()
            gc.disable()
            try:
                stage_s, sim_s = _stage_clock_run(cfg, robot, throws, seed, world)
                inside, outside, entries, overhead = _library_run(cfg, robot, throws, seed, world)
            finally:
                gc.enable()
            if [s.shape[0] for s in stage_s] != [c.shape[0] for c in inside]:
                raise RuntimeError(f"{name}: the timed trials ran other ticks than the clocked ones")
            stages, calls = np.concatenate(stage_s), np.concatenate(inside)
            out[name] = _floor_figures(stages, calls, outside, sim_s, controller, libraries)
            out[name]["top entry points"] = _top_entries(entries, stages.shape[0], top)
            out[name]["wrapper_overhead_ns"] = overhead
    return out


def _floor_figures(stages: np.ndarray, calls: np.ndarray, outside: np.ndarray, sim_s: float,
                   controller: list[int], libraries: list[int]) -> dict:
    """The figures of `library_floor` from the clocked stage times (ticks, stages) s and the timed calls (ticks,
    stages, categories) s of the same ticks, with the categories' s outside the ticks."""
    ticks = stages.shape[0]
    us = 1e6 / ticks
    per_category = calls.sum(axis=(0, 1))
    tick_s = stages.sum()
    own = tick_s - per_category.sum()
    loop = stages[:, controller].sum(axis=1)
    loop_floor = calls[:, controller][:, :, libraries].sum(axis=(1, 2))
    library_s = per_category[libraries].sum()
    return {
        "ticks": int(ticks), "sim_s": float(sim_s),
        "per tick, us": {**{c: float(per_category[i] * us) for i, c in enumerate(CATEGORIES)},
                         "batbot's Python and numpy": float(own * us), "all": float(tick_s * us)},
        "outside the ticks, us per tick": float(outside.sum() * us),
        "libraries' share of the ticks": float(library_s / tick_s),
        "realtime factor of the ticks": float(ticks * TICK / tick_s),
        "realtime factor ceiling, libraries alone": float(ticks * TICK / library_s),
        "realtime factor ceiling, libraries and kernels": float(
            ticks * TICK / (library_s + per_category[CATEGORIES.index(KERNELS)])),
        "controller loop, us": {"median": float(np.median(loop) * 1e6), "p99": float(np.percentile(loop, 99) * 1e6)},
        "controller loop floor, libraries alone, us": {"median": float(np.median(loop_floor) * 1e6),
                                                       "p99": float(np.percentile(loop_floor, 99) * 1e6)},
    }


def _top_entries(entries: dict[str, list], ticks: int, top: int) -> list[dict]:
    """The `top` entry points by time in the ticks: µs and calls per tick, µs per call."""
    ranked = sorted(entries.items(), key=lambda kv: kv[1][0], reverse=True)[:top]
    return [{"entry": name, "us_per_tick": s * 1e6 / ticks, "calls_per_tick": n / ticks, "us_per_call": s * 1e6 / n}
            for name, (s, n) in ranked]
