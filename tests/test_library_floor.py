"""The libraries' floor of the benchmark (bench/library_floor.py): its timers observe without changing a trial, are
undone after, see every call of the libraries, and its figures add up. (Its speed figures are `make bench`'s.)"""

import numpy as np
import pinocchio
import pytest
import ruckig

from batbot.bench.bench import TARGETS, target_rows
from batbot.bench.library_floor import CATEGORIES, LIBRARIES, OUTSIDE, CallTally, library_floor, timed_libraries
from batbot.core.config import load_config
from batbot.core.experiments.trial import STAGES, Throw, run_trial
from batbot.core.planning import dynamics_check
from batbot.core.sensing.vision import stereo
from batbot.core.throws.aiming import generate_throws
from batbot.core.world import simulation
from batbot.core.world.quiet_pybullet import pybullet
from batbot.core.world.simulation import BatWorld

CONFIG = load_config()


def _throw(seed: int = 7) -> Throw:
    return Throw.from_row(generate_throws(CONFIG.throws, CONFIG.ball, 1, seed).to_dict("records")[0])


@pytest.mark.parametrize("variant", ["quintic", "ruckig"])
def test_timed_libraries_change_no_row_see_every_physics_step_and_are_undone(robot, variant):
    config = CONFIG.with_fields({"planner.variant": variant})
    throw = _throw()
    kernel, at_time, check = stereo.render_windows, ruckig.Trajectory.at_time, dynamics_check.check_samples
    with BatWorld(robot, config.sim, config.ball) as world:
        plain = run_trial(config, robot, throw, 7, world=world).row
        tally = CallTally()
        with timed_libraries(tally):
            assert simulation.p is not pybullet and stereo.render_windows is not kernel  # (inside: the stand-ins)
            timed = run_trial(config, robot, throw, 7, world=world, clock=tally).row
    assert timed == plain  # the timers observe; the trial is the same
    assert simulation.p is pybullet and simulation.pin is pinocchio and dynamics_check.pin is pinocchio
    assert stereo.render_windows is kernel and ruckig.Trajectory.at_time is at_time
    assert dynamics_check.check_samples is check
    ticks = round(plain["sim_time"] / 1e-3)
    calls = np.array(tally.calls)
    names = np.array(tally.names)[calls[:, 2]]
    steps = calls[names == "PyBullet: stepSimulation"]
    # one physics step per 1 ms tick (no substeps in the paper config), each in the tick's physics stage
    assert config.sim.substeps == 1
    assert sorted(steps[:, 0].tolist()) == list(range(ticks))
    assert set(steps[:, 1].tolist()) == {STAGES.index("physics")}
    ruckig_calls = np.isin(calls[:, 2], [i for i, c in enumerate(tally.categories) if c == LIBRARIES.index("Ruckig")])
    assert ruckig_calls.any() == (variant == "ruckig")
    # the dynamics check's RNEA, batbot's compiled kernel (inside the polynomial swing tick's, and on its own)
    rnea = calls[names == "batbot's compiled kernels: dynamics_check.check_samples"]
    stages = set(rnea[:, 1].tolist())  # in the planner's ticks, and outside them (the row's strike-zone test)
    assert STAGES.index("planner") in stages and stages <= {STAGES.index("planner"), OUTSIDE}
    noise = calls[names == "numpy pixel noise: Generator.standard_normal"]
    assert 0 < len(noise) < ticks  # the cameras draw pixel noise only while one sees the ball
    assert len(set(noise[:, 0].tolist())) == len(noise)  # and once per tick for both


def test_the_floor_s_figures_add_up_and_bound_the_measured_ones():
    floor = library_floor(CONFIG, trials=1, variants=("quintic+rls", "ruckig+kalman"))
    for name, f in floor.items():
        per_tick = f["per tick, us"]
        assert set(per_tick) == {*CATEGORIES, "batbot's Python and numpy", "all"}
        parts = sum(v for k, v in per_tick.items() if k != "all")
        assert parts == pytest.approx(per_tick["all"])
        assert all(per_tick[c] > 0 for c in ("PyBullet", "Pinocchio", "numpy pixel noise", "batbot's compiled kernels"))
        assert (per_tick["Ruckig"] > 0) == name.startswith("ruckig")
        assert per_tick["batbot's Python and numpy"] > 0
        libraries = sum(per_tick[c] for c in LIBRARIES)
        assert f["libraries' share of the ticks"] == pytest.approx(libraries / per_tick["all"])
        assert f["realtime factor of the ticks"] == pytest.approx(1e3 / per_tick["all"])
        assert f["realtime factor ceiling, libraries alone"] == pytest.approx(1e3 / libraries)
        assert (f["realtime factor of the ticks"] < f["realtime factor ceiling, libraries and kernels"]
                < f["realtime factor ceiling, libraries alone"])
        assert f["controller loop floor, libraries alone, us"]["p99"] < f["controller loop, us"]["p99"]
        top = f["top entry points"]
        assert top[0]["us_per_tick"] >= top[-1]["us_per_tick"]
        assert any(e["entry"] == "PyBullet: stepSimulation" and e["calls_per_tick"] == 1.0 for e in top)


def test_the_targets_carry_the_libraries_bound():
    least = "controller loop, least of the runs"
    loops = {"quintic+rls": {"controller loop": {"p99_us": 120.0}, least: {"p99_us": 70.0}},
             "ruckig+rls": {"controller loop": {"p99_us": 190.0}, least: {"p99_us": 90.0}}}
    floor = {"quintic+rls": {"realtime factor ceiling, libraries alone": 16.0,
                             "controller loop floor, libraries alone, us": {"p99": 20.0}},
             "ruckig+rls": {"realtime factor ceiling, libraries alone": 13.0,
                            "controller loop floor, libraries alone, us": {"p99": 110.0}}}
    results = {"controller_loop": loops, "library_floor": floor, "config_variant": "quintic+rls",
               "trial_throughput": {"log summary": {"realtime_factor": 4.0},
                                    "pybullet alone": {"realtime_factor": 100.0}},
               "sweep_scaling": {"speed-up 2 vs 1 (dask)": 1.9}}
    rows = {r["what"]: r for r in target_rows(results)}
    throughput = rows["trial throughput, log summary (x real time)"]
    assert throughput["libraries_bound"] == 16.0 and throughput["libraries_allow"] is False  # 16 < 20
    assert rows["controller loop p99 (us), quintic+rls"]["libraries_allow"] is True  # 20 us < 100
    worst = rows["controller loop p99 (us), worst variant+estimator"]
    assert worst["libraries_bound"] == 110.0 and worst["libraries_allow"] is False
    code_own = rows["controller loop p99 (us), worst variant+estimator, each tick's least of the runs"]
    assert code_own["met"] and code_own["libraries_bound"] == 110.0 and not code_own["libraries_allow"]  # 90, 110
    assert "libraries_bound" not in rows["sweep speed-up, 2 vs 1 worker"]
    assert set(rows) <= set(TARGETS)
