"""The paper's inverse kinematics l^-1 (eqs. 12, 14) and l_HT^-1 (eq. 13), on a fixed branch."""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from ik_reference import hand_candidates, worst_coordinate

from batbot.core.config import load_config
from batbot.core.planning.swing_design import design_swing
from batbot.core.world.robot import EX, Branch, ReachError, ReachFailure

Q2_FIXED = 1.35  # rad, a shoulder pitch of a batting stance (any value inside the range works)
NEAR = Branch(-1, 1)  # the batting stance's branch: elbow on the robot's right (q1 < 0), rho > 0


def forearm_world(robot, posture):
    q = posture.q
    return robot.upper_arm_rotation(q[0], q[1]) @ robot.forearm_vector(q[2], q[3], posture.q5)


def within_limits(robot, posture):
    lo, hi = robot.q_min, robot.q_max
    return (np.all(posture.q >= lo - 1e-12) and np.all(posture.q <= hi + 1e-12)
            and robot.limits.q5_min - 1e-12 <= posture.q5 <= robot.limits.q5_max + 1e-12)


@settings(max_examples=300, deadline=None)
@given(q1=st.floats(-2.5, 2.5), phi=st.floats(-math.pi, math.pi), length=st.floats(0.38, 0.62),
       elbow=st.sampled_from([1, -1]))
def test_fk_of_ik_is_the_point_with_q2_fixed_and_forearm_orthogonal(robot, q1, phi, length, elbow):
    """Points built from the paper's geometry (elbow + forearm in a plane x = const) are reached exactly on
    the branch asked for (the elbow at q1, either elbow sign), with q2 at its fixed value and (T r_HT) . e_x = 0
    (eq. 14)."""
    branch = Branch(1 if q1 >= 0 else -1, elbow)
    r_b = robot.elbow_point(q1, Q2_FIXED) + length * np.array([0.0, math.cos(phi), math.sin(phi)])
    try:
        posture = robot.hitting_posture(r_b, Q2_FIXED, branch)
    except ReachError as exc:
        # The only legitimate refusals for these points are the ranges (they are inside the reach).
        assert exc.kind in (ReachFailure.JOINT_RANGE, ReachFailure.Q5_RANGE) and exc.excess > 0
        assume(False)
    np.testing.assert_allclose(robot.bat_point(posture.q, posture.q5), r_b, atol=1e-9)
    assert posture.q[1] == Q2_FIXED
    assert abs(forearm_world(robot, posture) @ EX) < 1e-9
    assert within_limits(robot, posture)
    if abs(posture.q[0]) > 1e-9:  # (at q1 = 0 both shoulder branches are the same posture)
        assert robot.branch_of(posture.q, posture.q5) == branch  # computed from the posture, not the IK


@settings(max_examples=400, deadline=None)
@given(dy=st.floats(-0.6, 0.6), dz=st.floats(-0.6, 0.6), dx=st.floats(-0.25, 0.1))
def test_the_hitting_posture_stays_on_the_start_postures_branch(robot, dx, dy, dz):
    """Around the batting stance, l^-1 either returns a posture on the start posture's branch (checked from the
    posture itself: the signs of q1 and of rho) that reaches the point, or refuses with the joint and amount;
    it never returns another branch, even where another branch would be inside the limits."""
    design = design_swing(robot, load_config().planner)
    point = np.asarray(load_config().planner.nominal_hit_point) + np.array([dx, dy, dz])
    try:
        posture = robot.hitting_posture(point, Q2_FIXED, design.branch)
    except ReachError as exc:
        assert exc.kind is ReachFailure.UNREACHABLE or (exc.excess > 0 and 1 <= exc.joint <= 5)
        return
    assert robot.branch_of(posture.q, posture.q5) == design.branch
    np.testing.assert_allclose(robot.bat_point(posture.q, posture.q5), point, atol=1e-9)


def test_a_point_only_the_other_branch_reaches_is_refused_not_switched(robot):
    """The old behaviour fell back to the other elbow branch (q3 turned by ~pi, which no swing can do in t_b).
    Here the other branch is inside the limits and the start branch is not: a q5 refusal."""
    q1 = -0.9
    r_b = robot.elbow_point(q1, Q2_FIXED) + np.array([0.0, -0.12, -0.33])  # close to the elbow: q5 < q5_min
    others = [(b, p) for b, p in robot.postures(r_b, Q2_FIXED) if b != NEAR and within_limits(robot, p)]
    near = [p for b, p in robot.postures(r_b, Q2_FIXED) if b == NEAR]
    assert near and not within_limits(robot, near[0])
    with pytest.raises(ReachError) as caught:
        robot.hitting_posture(r_b, Q2_FIXED, NEAR)
    assert caught.value.kind in (ReachFailure.Q5_RANGE, ReachFailure.JOINT_RANGE)
    if others:  # the fallback the old code took; the test is sharper when it exists
        assert others[0][0] != NEAR


def test_most_stance_points_are_solvable(robot, rng):
    """Guards the property tests above against passing by refusing everything."""
    solved = 0
    for _ in range(200):
        q1, phi, length = rng.uniform(-2.5, 2.5), rng.uniform(-math.pi, math.pi), rng.uniform(0.38, 0.62)
        r_b = robot.elbow_point(q1, Q2_FIXED) + length * np.array([0.0, math.cos(phi), math.sin(phi)])
        branch = Branch(1 if q1 >= 0 else -1, 1)
        try:
            robot.hitting_posture(r_b, Q2_FIXED, branch)
            solved += 1
        except ReachError:
            pass
    assert solved > 100


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(-0.98, 0.98), min_size=5, max_size=5))
def test_hand_ik_inverts_the_forearm(robot, u):
    """l_HT^-1 on the posture's own elbow branch recovers it (the bat on the same point, the same q3, q4)."""
    mid, half = (robot.q_min + robot.q_max) / 2, (robot.q_max - robot.q_min) / 2
    q = mid + half * np.array(u[:4])
    q5 = 0.5 + 0.12 * u[4]
    r_b = robot.bat_point(q, q5)
    elbow = robot.branch_of(q, q5).elbow
    posture = robot.hand_posture(r_b, q[0], q[1], elbow, check_limits=False)
    np.testing.assert_allclose(robot.bat_point(posture.q, posture.q5), r_b, atol=1e-9)
    np.testing.assert_array_equal(posture.q[:2], q[:2])
    assert posture.q5 == pytest.approx(q5, abs=1e-9)  # q5 > 0 is unique: |w|^2 = q5^2 + a^2


def test_branches_give_both_shoulder_sides(robot):
    r_b = robot.elbow_point(-0.9, Q2_FIXED) + np.array([0.0, 0.45, -0.1])
    a = robot.hitting_posture(r_b, Q2_FIXED, Branch(-1, 1), check_limits=False)
    assert a.q[0] == pytest.approx(-0.9, abs=1e-9)
    b = robot.hitting_posture(r_b, Q2_FIXED, Branch(1, 1), check_limits=False)
    assert b.q[0] == pytest.approx(0.9, abs=1e-9)


def test_point_beyond_the_reach_in_x_raises(robot):
    with pytest.raises(ReachError, match="beyond the elbow's reach") as caught:
        robot.hitting_posture(np.array([1.5, 0.0, 0.0]), Q2_FIXED, NEAR)
    assert caught.value.kind is ReachFailure.UNREACHABLE


def test_point_beyond_the_bat_raises_with_q5_and_amount(robot):
    far = robot.elbow_point(-0.9, Q2_FIXED) + np.array([0.0, 0.0, -1.2])
    with pytest.raises(ReachError, match="q5 = .* outside its range") as caught:
        robot.hitting_posture(far, Q2_FIXED, NEAR)
    exc = caught.value
    assert exc.kind is ReachFailure.Q5_RANGE and exc.joint == 5
    assert exc.excess == pytest.approx(exc.value - robot.limits.q5_max)


def test_out_of_limit_solution_raises_naming_the_joint(robot):
    """Putting the bat point straight back along the upper arm needs the elbow folded past its stop."""
    q1, q2 = 0.2, Q2_FIXED
    r_b = robot.elbow_point(q1, q2) - 0.5 * robot.upper_arm_rotation(q1, q2)[:, 2]
    elbow = next(e for e, c in hand_candidates(robot, r_b, q1, q2) if abs(c[3]) > 2.0)
    with pytest.raises(ReachError, match=r"q4 = .* outside its range") as caught:
        robot.hand_posture(r_b, q1, q2, elbow)
    assert caught.value.kind is ReachFailure.JOINT_RANGE and caught.value.joint == 4
    posture = robot.hand_posture(r_b, q1, q2, elbow, check_limits=False)  # the geometry itself is fine
    np.testing.assert_allclose(robot.bat_point(posture.q, posture.q5), r_b, atol=1e-9)


@settings(max_examples=400, deadline=None)
@given(q1=st.floats(-2.8, 2.8), q2=st.floats(-2.0, 2.0), x=st.floats(-1.2, 1.2), y=st.floats(-1.2, 1.2),
       z=st.floats(-1.2, 1.2))
def test_the_compiled_hand_ik_is_the_plain_python_one_to_rounding(robot, q1, q2, x, y, z):
    """Robot.hand_posture (compiled) against the plain-Python eq. 13 it replaced (tests/ik_reference.py), on both
    elbow branches of any point and shoulder: the same solutions to rounding (libm's hypot and x * x where Python has
    its own hypot and pow: a few ulp), the same branches without one, and the same coordinate named when a solution
    is beyond its range."""
    r_b = np.array([x, y, z])
    found = dict(hand_candidates(robot, r_b, q1, q2))
    for elbow in (1, -1):
        if elbow not in found:
            with pytest.raises(ReachError, match="has no solution") as caught:
                robot.hand_posture(r_b, q1, q2, elbow, check_limits=False)
            assert caught.value.kind is ReachFailure.UNREACHABLE
            continue
        c = found[elbow]
        posture = robot.hand_posture(r_b, q1, q2, elbow, check_limits=False)
        np.testing.assert_allclose([*posture.q, posture.q5], c, rtol=0.0, atol=1e-14)
        assert posture.q[0] == q1 and posture.q[1] == q2
        worst = worst_coordinate(robot, c)
        if worst is None:
            np.testing.assert_array_equal(robot.hand_posture(r_b, q1, q2, elbow).q, posture.q)
        else:
            with pytest.raises(ReachError) as caught:
                robot.hand_posture(r_b, q1, q2, elbow)
            assert caught.value.joint == worst + 1 and caught.value.value == pytest.approx(c[worst], abs=1e-14)
