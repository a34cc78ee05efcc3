"""Aiming the bat at the ball's centre at the contact instant (planner.aim = "contact", core/experiments/trial.py
`contact_aim`), checked against the contact found by root finding on the two bodies' paths, and in closed-loop trials
against aiming at the crossing."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

from batbot.core.config import load_config
from batbot.core.experiments.aim import contact_aim
from batbot.core.experiments.trial import Throw, run_trial
from batbot.core.throws.aiming import generate_throws
from batbot.core.world.robot import Robot

PLANE = 0.33  # m


@settings(max_examples=60, deadline=None)
@given(vx=st.floats(-9.0, -4.0), vy=st.floats(-1.0, 1.0), vz=st.floats(-4.0, 1.0), bat=st.floats(2.0, 9.0),
       ay=st.floats(-3.0, 3.0), az=st.floats(-3.0, 3.0), gap=st.floats(0.05, 0.08))
def test_the_bat_point_aimed_at_meets_the_balls_centre_when_the_gap_closes(vx, vy, vz, bat, ay, az, gap):
    """A ball on a straight line through the crossing P at t = 0, and the bat's point through the aim A at t = 0
    moving at (bat, a_y, a_z) (toward the ball, and sliding along the bat): they touch at the root of
    x_ball(t) - x_bat(t) = gap, found numerically; there the bat's point is at the ball centre's (y, z)."""
    point = np.array([PLANE, -0.9, -0.1])
    v, bat_v = np.array([vx, vy, vz]), np.array([bat, ay, az])
    t_contact = brentq(lambda t: (point[0] + vx * t) - (PLANE + bat * t) - gap, -1.0, 0.0)
    aim = contact_aim(point, v, gap, bat, np.array([0.0, ay, az]))
    centre, bat_point = point + v * t_contact, aim + bat_v * t_contact
    np.testing.assert_allclose(bat_point[1:], centre[1:], atol=1e-12)
    assert aim[0] == PLANE  # on the hitting plane
    assert t_contact < 0.0


def test_without_a_velocity_the_aim_is_the_crossing():
    point = np.array([PLANE, -0.9, -0.1])
    assert contact_aim(point, None, 0.06, 6.0) is point


def test_aiming_at_the_contact_instant_puts_the_ball_where_the_plan_put_it():
    """On descending balls the contact comes before the planned impact, higher on the ball's path: aimed at the
    crossing, the contact lands off the planned q5 by a systematic offset; aimed at the contact instant the offset
    (contact_q5 - planned_q5, measured at the simulated contact) falls to well under half."""
    config = load_config().with_fields({"estimator.kind": "kalman"})
    robot = Robot(config.robot_profile)
    throws = generate_throws(config.throws, config.ball, 8, seed=11)
    offsets = {}
    for aim in ("crossing", "contact"):
        run = config.with_fields({"planner.aim": aim})
        rows = [run_trial(run, robot, Throw.from_row(r), 11).row for r in throws.to_dict("records")]
        offsets[aim] = np.array([r["contact_q5"] - r["planned_q5"] for r in rows if r["contact"]])
    assert len(offsets["crossing"]) >= 6 and len(offsets["contact"]) >= 6
    crossing, contact = (float(np.median(np.abs(offsets[a]))) for a in ("crossing", "contact"))
    assert crossing > 0.01  # the offset the crossing aim leaves
    assert contact < 0.4 * crossing, (crossing, contact)


@pytest.mark.parametrize("aim", ["contact", "crossing"])
def test_the_aim_is_a_config_field(aim):
    assert load_config().with_fields({"planner.aim": aim}).planner.aim == aim
