"""The swing designed from the bat velocity at the hitting point (core/planning/swing_design.py)."""

import numpy as np
import pytest

from batbot.core.config import load_config
from batbot.core.errors import InputError
from batbot.core.planning.polynomials import Quintic
from batbot.core.planning.swing_design import bat_velocity_end, design_swing

CONFIG = load_config()
PAPER = CONFIG.planner


def finite_difference_velocity(robot, q, q5, qd, h=1e-6):
    """The bat point's velocity along qd by central differences of Pinocchio's forward kinematics (not the
    Jacobian the design uses)."""
    return (robot.bat_point(q + h * qd, q5) - robot.bat_point(q - h * qd, q5)) / (2 * h)


@pytest.mark.parametrize("speed", [3.0, 6.0, 8.0])
@pytest.mark.parametrize("offset", [(0.0, 0.0, 0.0), (0.0, 0.08, -0.06), (0.0, -0.1, 0.1)])
def test_the_designed_end_velocity_moves_the_bat_toward_the_pitcher_at_the_speed(robot, speed, offset):
    design = design_swing(robot, PAPER)
    posture = robot.hitting_posture(np.asarray(PAPER.nominal_hit_point) + offset, PAPER.q2, design.branch)
    c_v = bat_velocity_end(robot, posture.q, posture.q5, speed)
    v = finite_difference_velocity(robot, posture.q, posture.q5, c_v)
    axis = robot.bat_axis(posture.q)
    across = np.cross(axis, [1.0, 0.0, 0.0])
    across /= np.linalg.norm(across)
    assert c_v[1] == 0.0  # q2 is held
    assert v[0] == pytest.approx(speed, abs=1e-5)  # toward the pitcher at the speed asked
    assert v @ across == pytest.approx(0.0, abs=1e-5)  # no motion across the bat but +x
    perpendicular = v - (v @ axis) * axis
    assert np.linalg.norm(perpendicular) == pytest.approx(speed, rel=0.01)  # the bat's own speed into the ball


def test_the_free_motion_along_the_bat_uses_the_least_of_the_velocity_limits(robot):
    """Among every c_v giving the same bat velocity across the bat, the design's has the least
    sum (qd_j / omega_max_j)^2: moving along the one free direction only increases it."""
    design = design_swing(robot, PAPER)
    q, q5 = design.nominal.q, design.nominal.q5
    c_v = design.nominal_end_velocity
    jac = robot.bat_jacobian(q, q5)
    axis = jac[:, 4]
    across = np.cross(axis, [1.0, 0.0, 0.0])
    cols = [0, 2, 3]
    system = np.vstack([[1.0, 0.0, 0.0] @ jac[:, cols], across @ jac[:, cols]])
    free = np.linalg.svd(system)[2][-1]  # the null direction in (q1, q3, q4)
    v_max = np.asarray(robot.limits.velocity_max)[cols]

    def use(x):
        return float(np.sum((x / v_max) ** 2))

    for step in (-0.3, -0.01, 0.01, 0.3):
        assert use(c_v[cols] + step * free) > use(c_v[cols])


def test_the_derived_start_posture_makes_the_velocity_a_smooth_step_to_c_v(robot):
    """q_s = q_b - c_v t_b / 2 with zero start state and c_a = 0: eq. 11 gives qd = c_v (3 s^2 - 2 s^3)."""
    design = design_swing(robot, PAPER)
    t_b = PAPER.hit_time
    quintic = Quintic.from_boundary(design.start_posture, 0.0, 0.0, design.nominal.q, design.nominal_end_velocity,
                                    0.0, t_b)
    s = np.linspace(0.0, 1.0, 11)
    _, qd, qdd = quintic.evaluate(s * t_b)
    np.testing.assert_allclose(qd, np.outer(3 * s**2 - 2 * s**3, design.nominal_end_velocity), atol=1e-9)
    assert np.all(np.diff(np.abs(qd), axis=0) >= -1e-12)  # monotone: no overshoot, no reversal
    np.testing.assert_allclose(qdd[-1], 0.0, atol=1e-9)
    assert design.start_posture[1] == PAPER.q2


def test_the_paper_printed_vectors_give_a_slow_bat_on_this_arm(robot):
    """The issue's finding, kept as a condition: J(q_b) c_v with the printed c_v is under 1 m/s here."""
    printed = load_config("data/configs/paper-printed.toml").planner
    design = design_swing(robot, printed)
    c_v, c_a = design.end_velocity_acceleration(robot, design.nominal)
    np.testing.assert_array_equal(c_v, [1.5, 0.0, -1.0, 1.5])
    np.testing.assert_array_equal(c_a, [1.5, 0.0, -2.0, 2.5])
    v = robot.bat_jacobian(design.nominal.q, design.nominal.q5)[:, :4] @ c_v
    assert np.linalg.norm(v) < 1.0
    np.testing.assert_array_equal(design.start_posture, printed.start_posture)


def test_a_bat_speed_the_arm_cannot_wind_up_for_is_one_input_error(robot):
    with pytest.raises(InputError, match=r"planner.bat_speed: .* beyond its range"):
        design_swing(robot, PAPER.model_copy(update={"bat_speed": 10.0, "hit_time": 0.5}))
