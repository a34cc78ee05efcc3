"""The benchmark's bookkeeping (not its speed: speed is measured by `make bench`, never asserted)."""

import numpy as np
import pytest

from batbot.core.bench import TARGETS, StageClock, controller_loop, target_rows
from batbot.core.config import load_config
from batbot.core.simulation import BatWorld
from batbot.core.throws import generate_throws
from batbot.core.trial import CONTROLLER_STAGES, STAGES, Throw, run_trial

CONFIG = load_config()


def test_the_clock_sees_every_stage_of_every_tick_and_changes_nothing(robot):
    throw = Throw.from_row(generate_throws(CONFIG.throws, CONFIG.ball, 1, 5).iloc[0].to_dict())
    with BatWorld(robot, CONFIG.sim, CONFIG.ball) as world:
        plain = run_trial(CONFIG, robot, throw, 5, world=world).row
        clock = StageClock()
        timed = run_trial(CONFIG, robot, throw, 5, world=world, clock=clock).row
    assert timed == plain  # the clock observes, the trial is the same
    stages = clock.stage_seconds()
    assert stages.shape == (round(plain["sim_time"] / 1e-3), len(STAGES))
    assert (stages >= 0.0).all()


def test_controller_loop_sums_the_controllers_stages():
    result = controller_loop(CONFIG, trials=1)
    assert set(result) == {"quintic+rls", "quintic+kalman", "ruckig+rls", "ruckig+kalman"}
    for r in result.values():
        assert set(r["stages"]) == set(STAGES)
        medians = [r["stages"][s]["median_us"] for s in CONTROLLER_STAGES]
        loop = r["controller loop"]
        # the median of a sum lies between the sum of the smallest and the sum of the largest parts
        assert max(medians) <= loop["median_us"] <= sum(r["stages"][s]["max_us"] for s in CONTROLLER_STAGES)
        assert loop["p99_us"] <= loop["max_us"]
        assert r["p99 share of 1 ms"] == pytest.approx(loop["p99_us"] / 1000.0)


def test_targets_are_judged_in_the_right_direction():
    loop = {"controller loop": {"p99_us": 80.0}}
    results = {"controller_loop": {"quintic+rls": loop, "ruckig+kalman": {"controller loop": {"p99_us": 120.0}}},
               "trial_throughput": {"log summary": {"realtime_factor": 25.0},
                                    "pybullet alone": {"realtime_factor": 100.0}},
               "sweep_scaling": {"speed-up 2 vs 1 (dask)": 1.9}}
    rows = {r["what"]: r for r in target_rows(results)}
    assert set(rows) == set(TARGETS)
    assert rows["controller loop p99 (us), quintic+rls"]["met"]
    assert not rows["controller loop p99 (us), worst variant+estimator"]["met"]
    assert rows["trial throughput, log summary (x real time)"]["met"]
    assert not rows["trial throughput, log summary / PyBullet alone"]["met"]  # 0.25 < 0.5
    assert rows["sweep speed-up, 2 vs 1 worker"]["met"]
    assert np.isclose(rows["trial throughput, log summary / PyBullet alone"]["measured"], 0.25)
