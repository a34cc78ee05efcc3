"""The paper's inverse kinematics l^-1 (eqs. 12, 14) and l_HT^-1 (eq. 13)."""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from batbot.core.errors import DomainError
from batbot.core.robot import EX

Q2_FIXED = 1.35  # rad, a shoulder pitch of a batting stance (any value inside the range works)


def forearm_world(robot, posture):
    q = posture.q
    return robot.upper_arm_rotation(q[0], q[1]) @ robot.forearm_vector(q[2], q[3], posture.q5)


def within_limits(robot, posture):
    lo, hi = robot.q_min, robot.q_max
    return (np.all(posture.q >= lo - 1e-12) and np.all(posture.q <= hi + 1e-12)
            and robot.limits.q5_min - 1e-12 <= posture.q5 <= robot.limits.q5_max + 1e-12)


@settings(max_examples=300, deadline=None)
@given(q1=st.floats(-2.5, 2.5), phi=st.floats(-math.pi, math.pi), length=st.floats(0.38, 0.62))
def test_fk_of_ik_is_the_point_with_q2_fixed_and_forearm_orthogonal(robot, q1, phi, length):
    """Points built from the paper's geometry (elbow + forearm in a plane x = const) are reached
    exactly, with q2 at its fixed value and (T r_HT) . e_x = 0 (eq. 14)."""
    r_b = robot.elbow_point(q1, Q2_FIXED) + length * np.array([0.0, math.cos(phi), math.sin(phi)])
    try:
        posture = robot.hitting_posture(r_b, Q2_FIXED, q_ref=np.array([q1, Q2_FIXED, 0.0, 1.5]))
    except DomainError as exc:
        # The only legitimate refusal for these points is a joint limit (they are inside the reach).
        assert "outside its range" in str(exc)
        assume(False)
    np.testing.assert_allclose(robot.bat_point(posture.q, posture.q5), r_b, atol=1e-9)
    assert posture.q[1] == Q2_FIXED
    assert abs(forearm_world(robot, posture) @ EX) < 1e-9
    assert within_limits(robot, posture)


def test_most_stance_points_are_solvable(robot, rng):
    """Guards the property test above against passing by refusing everything."""
    solved = 0
    for _ in range(200):
        q1, phi, length = rng.uniform(-2.5, 2.5), rng.uniform(-math.pi, math.pi), rng.uniform(0.38, 0.62)
        r_b = robot.elbow_point(q1, Q2_FIXED) + length * np.array([0.0, math.cos(phi), math.sin(phi)])
        try:
            robot.hitting_posture(r_b, Q2_FIXED)
            solved += 1
        except DomainError:
            pass
    assert solved > 100


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(-0.98, 0.98), min_size=5, max_size=5))
def test_hand_ik_inverts_the_forearm(robot, u):
    """l_HT^-1 recovers a posture (maybe the other branch) that puts the bat on the same point."""
    mid, half = (robot.q_min + robot.q_max) / 2, (robot.q_max - robot.q_min) / 2
    q = mid + half * np.array(u[:4])
    q5 = 0.5 + 0.12 * u[4]
    r_b = robot.bat_point(q, q5)
    posture = robot.hand_posture(r_b, q[0], q[1], q_ref=q, check_limits=False)
    np.testing.assert_allclose(robot.bat_point(posture.q, posture.q5), r_b, atol=1e-9)
    np.testing.assert_array_equal(posture.q[:2], q[:2])
    assert posture.q5 == pytest.approx(q5, abs=1e-9)  # q5 > 0 is unique: |w|^2 = q5^2 + a^2


def test_ik_picks_the_branch_nearest_the_reference(robot):
    r_b = robot.elbow_point(-0.9, Q2_FIXED) + np.array([0.0, 0.45, -0.1])
    a = robot.hitting_posture(r_b, Q2_FIXED, q_ref=np.array([-1.0, Q2_FIXED, 0.0, 1.5]))
    assert a.q[0] == pytest.approx(-0.9, abs=1e-9)
    b = robot.hitting_posture(r_b, Q2_FIXED, q_ref=np.array([1.0, Q2_FIXED, 0.0, 1.5]))
    assert b.q[0] == pytest.approx(0.9, abs=1e-9)


def test_point_beyond_the_reach_in_x_raises(robot):
    with pytest.raises(DomainError, match="beyond the elbow's reach"):
        robot.hitting_posture(np.array([1.5, 0.0, 0.0]), Q2_FIXED)


def test_point_beyond_the_bat_raises(robot):
    far = robot.elbow_point(-0.9, Q2_FIXED) + np.array([0.0, 0.0, -1.2])
    with pytest.raises(DomainError, match="q5 = .* outside its range"):
        robot.hitting_posture(far, Q2_FIXED)


def test_out_of_limit_solution_raises_naming_the_joint(robot):
    """Putting the bat point straight back along the upper arm needs the elbow folded past its stop."""
    q1, q2 = 0.2, Q2_FIXED
    r_b = robot.elbow_point(q1, q2) - 0.5 * robot.upper_arm_rotation(q1, q2)[:, 2]
    with pytest.raises(DomainError, match=r"q4 = .* outside its range"):
        robot.hand_posture(r_b, q1, q2)
    posture = robot.hand_posture(r_b, q1, q2, check_limits=False)  # the geometry itself is fine
    np.testing.assert_allclose(robot.bat_point(posture.q, posture.q5), r_b, atol=1e-9)
