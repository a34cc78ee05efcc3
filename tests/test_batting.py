"""Closed-loop trials bat the ball: a fast bat at contact, near the planned impact, measured against independent
calculations (the impact law with Pinocchio's effective mass, the ball's momentum)."""

import numpy as np
import pinocchio as pin
import pytest

from batbot.core.config import load_config
from batbot.core.experiments.outcome import Outcome
from batbot.core.experiments.trial import Throw, run_trial
from batbot.core.throws.aiming import generate_throws
from batbot.core.world.simulation import BatWorld

CONFIG = load_config().with_overrides(estimator={"kind": "kalman"})


@pytest.fixture(scope="module")
def trials(robot):
    throws = generate_throws(CONFIG.throws, CONFIG.ball, 4, seed=11)
    with BatWorld(robot, CONFIG.sim, CONFIG.ball) as world:
        return [run_trial(CONFIG, robot, Throw.from_row(r), 11, world=world)
                for r in throws.to_dict("records")]


def test_the_designed_swing_bats_the_ball_at_speed_near_the_planned_impact(trials):
    batted = [t for t in trials if t.row["outcome"] == str(Outcome.BATTED)]
    assert len(batted) >= 3
    for t in batted:
        row = t.row
        assert row["bat_speed_at_contact"] >= 5.0 and row["bat_normal_speed"] >= 4.5
        assert abs(row["timing_error"]) <= 0.010
        assert row["exit_speed"] > 8.0 and row["exit_vx"] > 0.0  # back toward the pitcher, fast
        assert row["contact_cor"] == pytest.approx(CONFIG.ball.restitution, abs=0.03)


def test_the_impulse_is_the_ball_momentum_change_and_the_impact_law(robot, trials):
    """The recorded normal impulse equals the ball's momentum change along the normal, and the rigid-body impact
    law with the configured restitution and the arm's effective mass at the contact point (Pinocchio's link-only
    mass matrix: PyBullet's bodies carry no rotor inertia, the simulator adds the rotors' reaction to the
    commanded torque only) predicts it."""
    m_ball = CONFIG.ball.mass
    model = robot.model.copy()
    model.armature[:] = 0.0
    data = model.createData()
    checked = 0
    for c in (t.contact for t in trials if t.contact is not None):
        momentum = m_ball * float((c.ball_velocity_out - c.ball_velocity_in) @ c.normal)
        assert c.impulse == pytest.approx(momentum, rel=1e-3)
        j6 = pin.computeFrameJacobian(model, data, c.q, robot.bat_frame, pin.LOCAL_WORLD_ALIGNED)
        jac = j6[:3] - pin.skew(c.point - data.oMf[robot.bat_frame].translation) @ j6[3:]  # the contact point's
        m_eff = 1.0 / float(c.normal @ jac @ np.linalg.inv(pin.crba(model, data, c.q)) @ jac.T @ c.normal)
        approach = -float((c.ball_velocity_in - c.bat_velocity) @ c.normal)
        predicted = (1.0 + CONFIG.ball.restitution) * approach / (1.0 / m_ball + 1.0 / m_eff)
        assert c.impulse == pytest.approx(predicted, rel=0.03)
        checked += 1
    assert checked >= 3
