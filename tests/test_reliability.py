"""Faults in the sensors and the physics: estimators that cope, and errors that never pass as outcomes."""

import numpy as np
import pytest

from batbot.core.config import load_config
from batbot.core.experiments.executor import SIMULATE_LOGS, execute_trial
from batbot.core.experiments.sweep import SweepSpec, run_sweep
from batbot.core.experiments.trial import Throw
from batbot.core.provenance import versions
from batbot.core.throws.aiming import generate_throws
from batbot.core.world.simulation import BatWorld

CONFIG = load_config()


def test_estimators_hit_80_percent_under_30_percent_frame_loss_and_1_percent_outliers(tmp_path):
    spec = SweepSpec(name="faults", seed=9, log="none", throws={"n": 40},
                     grid={"estimator.kind": ["rls", "kalman"], "vision.frame_drop_probability": [0.3],
                           "vision.frame_drop_mean_burst": [3.0], "vision.outlier_probability": [0.01]})
    throws = generate_throws(CONFIG.throws, CONFIG.ball, 40, spec.seed)
    frame = run_sweep(spec, throws, tmp_path, workers=2)
    for kind, part in frame.groupby("estimator"):
        assert part.hit.mean() >= 0.8, (kind, part.hit.mean())
    assert (frame.outcome == "error").sum() == 0


@pytest.mark.parametrize("kind", ["rls", "kalman"])
def test_an_early_outlier_does_not_lock_the_estimator_out(kind):
    """An outlier let in before the gate is armed: the estimator recovers and predicts well."""
    from batbot.core.sensing.estimation import make_estimator
    from batbot.core.world.ball import ForceModel, fly, plane_crossing

    ball = CONFIG.ball
    flight = fly([2.5, -0.93, 0.5], [-7.0, 0.0, 1.0], [0, 0, 0], ForceModel.of(ball))
    t_cross, p_cross, _ = plane_crossing(flight, 0.33)
    times = np.arange(0.06, t_cross - 0.03, 0.001)
    predictions = []
    for outlier in (False, True):
        est = make_estimator(CONFIG.estimator.model_copy(update={"kind": kind}), ball)
        for i, t in enumerate(times):
            est.update(t, flight.position(t) + (np.array([0.0, 0.4, -0.3]) if outlier and i == 1 else 0.0))
        predictions.append(est.predict_crossing(times[-1], 0.33))
    clean, dirty = predictions
    assert dirty is not None and dirty.confident
    assert np.linalg.norm(dirty.point - clean.point) < 0.01  # m: a few mm of the outlier stay in a plain RLS
    assert np.linalg.norm(clean.point - p_cross) < 0.03  # (the RLS's own drag bias is a few cm)


def test_non_finite_physics_is_an_error_row_not_an_outcome(robot, monkeypatch):
    throw = Throw.from_row(generate_throws(CONFIG.throws, CONFIG.ball, 1, 2).iloc[0].to_dict())
    with BatWorld(robot, CONFIG.sim, CONFIG.ball) as world:
        real = world.ball_position  # (what the trial loop reads every tick)
        calls = {"n": 0}

        def broken():
            calls["n"] += 1
            p = real()
            return tuple(x * np.nan for x in p) if calls["n"] > 150 else p

        monkeypatch.setattr(world, "ball_position", broken)
        row = execute_trial(CONFIG, robot, world, throw, 2, None, SIMULATE_LOGS["none"])
    assert row["outcome"] == "error" and row["error"].startswith("TrialError: ") and "non-finite" in row["error"]
    assert row["hit"] is False


def test_outputs_carry_the_versions_and_the_commit():
    v = versions()
    assert {"batbot", "git_commit", "code_hash", "pin", "pybullet", "ruckig"} <= set(v)

