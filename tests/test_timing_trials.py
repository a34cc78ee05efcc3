"""The timing tolerance on trials: the estimate's timing error reaches the swing as the configured Δt, and the
study's per-throw windows are the runs of batted levels around Δt = 0, computed here by hand."""

import pandas as pd
import pytest

from batbot.core.config import load_config
from batbot.core.experiments.trial import Throw, run_trial
from batbot.core.reporting import timing_trials
from batbot.core.reporting.timing_trials import GRID_END, trial_timing
from batbot.core.throws.aiming import generate_throws
from batbot.core.world.simulation import BatWorld

CONFIG = load_config().with_overrides(estimator={"kind": "kalman"})
LEVELS = (-0.02, -0.01, 0.0, 0.01, 0.02)


def _rows(pattern: dict[int, str]) -> pd.DataFrame:
    """One row per throw and level from a pattern per throw: "b" batted, otherwise the outcome's initial."""
    names = {"b": "batted", "f": "foul", "m": "miss", "p": "parked_bat"}
    rows = []
    for throw_id, marks in pattern.items():
        for level, mark in zip(LEVELS, marks, strict=True):
            rows.append({"throw_id": throw_id, "seed": 1, "estimator": "rls", "variant": "quintic",
                         timing_trials.ARRIVAL: level, "outcome": names[mark], "hit": mark == "b"})
    return pd.DataFrame(rows)


def test_a_throws_window_is_the_run_of_batted_levels_around_zero():
    """Throw 1 bats -10..+10 ms (a foul before, a miss after); throw 2 bats at -20 ms and 0..+20 ms but not at
    -10 ms, so its window starts at 0 and reaches the grid's end; throw 3 is not batted at 0 and has no window."""
    (t,) = trial_timing(_rows({1: "fbbbm", 2: "bpbbb", 3: "bbmbb"}))
    assert (t.throws, t.windowed) == (3, 2)
    assert sorted([t.dt_minus.q1, t.dt_minus.q3]) == pytest.approx([-0.0075, -0.0025])
    assert t.dt_minus.median == pytest.approx(-0.005) and t.dt_plus.median == pytest.approx(0.015)
    assert t.tolerance.median == pytest.approx(0.005)  # min(10, 10) and min(0, 20) ms
    assert t.width.median == pytest.approx(0.02)  # 20 ms each
    assert t.ends_minus == {"foul": 1, "parked_bat": 1} and t.ends_plus == {"miss": 1, GRID_END: 1}
    assert t.at_grid_end == 1
    assert [r.rate for r in t.rates] == pytest.approx([2 / 3, 2 / 3, 2 / 3, 1.0, 2 / 3])
    assert t.step == pytest.approx(0.01)


def test_no_study_without_a_zero_level_or_the_grid_column():
    assert trial_timing(_rows({1: "bbbbb"}).drop(columns=[timing_trials.ARRIVAL])) == []
    shifted = _rows({1: "bbbbb"})
    shifted[timing_trials.ARRIVAL] += 0.005
    assert trial_timing(shifted) == []


@pytest.fixture(scope="module")
def delayed(robot):
    """One throw flown with the estimate's time to the crossing exact and 20 ms short (the ball 20 ms late)."""
    throw = Throw.from_row(generate_throws(CONFIG.throws, CONFIG.ball, 1, seed=11).to_dict("records")[0])
    with BatWorld(robot, CONFIG.sim, CONFIG.ball) as world:
        return {dt: run_trial(CONFIG.with_fields({"estimator.arrival_delay": dt}), robot, throw, 11, world=world).row
                for dt in (0.0, 0.02)}


def test_the_arrival_delay_moves_the_swing_not_the_ball(delayed):
    """Told the crossing comes 20 ms sooner than it does, the planner starts its swing 20 ms early (to the 1 ms
    tick), while what the cameras see of the ball, its first detection, is the same."""
    on_time, late = delayed[0.0], delayed[0.02]
    assert on_time["swing_start_t"] - late["swing_start_t"] == pytest.approx(0.02, abs=1.5e-3)
    assert on_time["first_seen_t"] == late["first_seen_t"]
    assert on_time["contact_t"] != late["contact_t"]  # the bat meets the same ball at another time
