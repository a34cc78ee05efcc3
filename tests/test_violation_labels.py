"""The dynamics check's typed violations (core/planning/dynamics_check.py) and the refusals made of them
(core/planning/refusal.py): a plan that breaks exactly one limit, on one side, of one joint, gets exactly that
label: the kind, the joint, the value there (signed) and the limit it broke (the nearer stop for a position), at the
first sample that breaks it; the refusal's amount is how far beyond.

The plans are built here: joint torques chosen first and the accelerations solved from Pinocchio's mass matrix
and bias forces (the rotor-loaded model), so that each sample's torque (M qdd + h) is known by construction."""

import numpy as np
import pinocchio as pin
import pytest

from batbot.core.planning.dynamics_check import J2_MOTOR_RATIO, J3_MOTOR_RATIO, DynamicsChecker, ViolationKind
from batbot.core.planning.refusal import Refusal, RefusalKind
from batbot.core.world.robot import ReachError, ReachFailure

Q0 = np.array([0.3, 0.6, -0.4, 1.2])  # rad, well inside every stop
TIMES = np.arange(6) * 0.001  # s, six samples 1 ms apart
OFFSET = 0.25  # s, the swing's start added to the reported times
FIRST = 2  # the first sample that breaks the limit; later samples break it further


def accelerations(robot, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """qdd (rad/s^2) with M(q) qdd + h(q, qd) = tau, from Pinocchio's CRBA and RNEA of the robot's model."""
    model = robot.model
    data = model.createData()
    m = pin.crba(model, data, q)
    m = np.triu(m) + np.triu(m, 1).T
    h = pin.rnea(model, data, q, qd, np.zeros(4))
    qdd = np.linalg.solve(m, tau - h)
    np.testing.assert_allclose(pin.rnea(model, data, q, qd, qdd), tau, atol=1e-8)  # the plan is what we meant
    return qdd


def plan(robot, q=None, qd=None, tau=None):
    """Six samples (q, qd, qdd): each argument (6, 4), default Q0, at rest, zero torque."""
    q = np.tile(Q0, (6, 1)) if q is None else q
    qd = np.zeros((6, 4)) if qd is None else qd
    tau = np.zeros((6, 4)) if tau is None else tau
    qdd = np.array([accelerations(robot, *row) for row in zip(q, qd, tau, strict=True)])
    return q, qd, qdd


def ramp(base: np.ndarray, joint: int, values: list[float]) -> np.ndarray:
    """`base` (4,) on every sample, with joint `joint` (0-based) taking `values` from sample FIRST on, and
    base's value before."""
    out = np.tile(base, (6, 1)).astype(float)
    out[FIRST:, joint] = values
    return out


def the_one(checker, times, q, qd, qdd, **kw):
    found = checker.check_many(times, q, qd, qdd, time_offset=OFFSET, **kw)
    assert len(found) == 1, found
    return found[0]


# ---- position: the lower and the upper stop of each joint ---------------------------------------------------------

@pytest.mark.parametrize("joint", [0, 1, 2, 3])
@pytest.mark.parametrize("side", ["lower", "upper"])
def test_a_joint_beyond_one_stop_is_labelled_with_that_stop(robot, joint, side):
    """q_j 0.05 rad beyond its lower (upper) stop from sample 2 on, further later: one POSITION violation of J(j+1)
    at sample 2 with the value there and the stop it passed; its refusal is JOINT_RANGE by 0.05 rad."""
    lo, hi = robot.limits.position_min[joint], robot.limits.position_max[joint]
    beyond = [lo - 0.05, lo - 0.07, lo - 0.09, lo - 0.1] if side == "lower" else [hi + 0.05, hi + 0.07, hi + 0.09,
                                                                                    hi + 0.1]
    stop = lo if side == "lower" else hi
    q = ramp(Q0, joint, beyond)
    v = the_one(DynamicsChecker(robot), TIMES, *plan(robot, q=q))
    assert (v.kind, v.joint) == (ViolationKind.POSITION, joint + 1)
    assert v.t == pytest.approx(OFFSET + TIMES[FIRST], abs=1e-12)
    assert v.value == pytest.approx(beyond[0], abs=1e-12) and v.limit == pytest.approx(stop, abs=1e-12)
    refusal = Refusal.of_violation(v, 0.5)
    assert (refusal.kind, refusal.joint, refusal.t) == (RefusalKind.JOINT_RANGE, joint + 1, 0.5)
    assert refusal.amount == pytest.approx(0.05, abs=1e-9)
    assert refusal.kind.unit == "rad" and f"J{joint + 1}" in refusal.describe()


@pytest.mark.parametrize("side", ["lower", "upper"])
def test_the_margin_to_the_stop_is_negative_by_the_overshoot(robot, side):
    """The recorded peaks: the smallest margin to a stop of the joint beyond it is minus its largest overshoot
    (0.1 rad); the other joints keep their distance to their nearer stop."""
    lo, hi = np.array(robot.limits.position_min), np.array(robot.limits.position_max)
    values = [lo[1] - 0.05, lo[1] - 0.1, lo[1] - 0.08, lo[1] - 0.06] if side == "lower" else \
        [hi[1] + 0.05, hi[1] + 0.1, hi[1] + 0.08, hi[1] + 0.06]
    checker = DynamicsChecker(robot)
    checker.check_many(TIMES, *plan(robot, q=ramp(Q0, 1, values)))
    margin = checker.usage.position_margin
    assert margin[1] == pytest.approx(-0.1, abs=1e-9)
    others = [0, 2, 3]
    np.testing.assert_allclose(margin[others], np.minimum(Q0 - lo, hi - Q0)[others], atol=1e-12)


# ---- velocity: both signs -----------------------------------------------------------------------------------------

@pytest.mark.parametrize("joint", [0, 1, 2, 3])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_a_joint_too_fast_either_way_is_a_velocity_violation_with_its_sign(robot, joint, sign):
    """qd_j = +-1.1 omega_max from sample 2 on (the torque kept zero: the accelerations cancel the bias forces):
    one VELOCITY violation of J(j+1) with the signed value and the limit omega_max; its refusal is VELOCITY by
    0.1 omega_max."""
    vmax = robot.limits.velocity_max[joint]
    values = [sign * 1.1 * vmax, sign * 1.2 * vmax, sign * 1.3 * vmax, sign * 1.15 * vmax]
    qd = ramp(np.zeros(4), joint, values)
    v = the_one(DynamicsChecker(robot), TIMES, *plan(robot, qd=qd))
    assert (v.kind, v.joint) == (ViolationKind.VELOCITY, joint + 1)
    assert v.t == pytest.approx(OFFSET + TIMES[FIRST], abs=1e-12)
    assert v.value == pytest.approx(values[0], rel=1e-12) and v.limit == pytest.approx(vmax, rel=1e-12)
    refusal = Refusal.of_violation(v, 0.5)
    assert (refusal.kind, refusal.joint) == (RefusalKind.VELOCITY, joint + 1)
    assert refusal.amount == pytest.approx(0.1 * vmax, rel=1e-9)


def test_the_velocity_limit_is_scaled_by_the_limit_fraction(robot):
    """limit_fraction 0.8: 0.85 omega_max breaks it, the limit reported is 0.8 omega_max; 0.75 does not break it.
    Positions are not scaled (a joint at its stop's 95 % is fine)."""
    vmax = robot.limits.velocity_max[2]
    checker = DynamicsChecker(robot, limit_fraction=0.8)
    v = the_one(checker, TIMES, *plan(robot, qd=ramp(np.zeros(4), 2, [-0.85 * vmax] * 4)))
    assert (v.kind, v.joint, v.value) == (ViolationKind.VELOCITY, 3, pytest.approx(-0.85 * vmax))
    assert v.limit == pytest.approx(0.8 * vmax, rel=1e-12)
    assert checker.check_many(TIMES, *plan(robot, qd=ramp(np.zeros(4), 2, [0.75 * vmax] * 4))) == []
    near_stop = ramp(Q0, 0, [0.95 * robot.limits.position_max[0]] * 4)
    assert checker.check_many(TIMES, *plan(robot, q=near_stop)) == []


def test_the_peak_velocity_usage_is_the_largest_speed_over_the_limit(robot):
    """Usage: peak |qd| / omega_max per joint over the samples checked (here 1.3 on J2, nothing elsewhere)."""
    vmax = robot.limits.velocity_max[1]
    checker = DynamicsChecker(robot)
    checker.check_many(TIMES, *plan(robot, qd=ramp(np.zeros(4), 1, [-1.1 * vmax, -1.3 * vmax, 1.2 * vmax, 0.0])))
    np.testing.assert_allclose(checker.usage.velocity, [0.0, 1.3, 0.0, 0.0], atol=1e-12)


# ---- torque: both signs, and the J2/J3 motors ---------------------------------------------------------------------

@pytest.mark.parametrize("joint", [0, 3])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_a_joint_torque_beyond_its_limit_either_way_is_a_torque_violation(robot, joint, sign):
    """tau_j = +-1.2 tau_max at rest from sample 2 on (J1 and J4: outside the J2/J3 motor coupling): one TORQUE
    violation of J(j+1) with the signed torque and tau_max; its refusal is TORQUE by 0.2 tau_max."""
    tmax = robot.limits.torque_max[joint]
    values = [sign * 1.2 * tmax, sign * 1.3 * tmax, sign * 1.25 * tmax, sign * 1.21 * tmax]
    v = the_one(DynamicsChecker(robot), TIMES, *plan(robot, tau=ramp(np.zeros(4), joint, values)))
    assert (v.kind, v.joint) == (ViolationKind.TORQUE, joint + 1)
    assert v.t == pytest.approx(OFFSET + TIMES[FIRST], abs=1e-12)
    assert v.value == pytest.approx(values[0], rel=1e-7) and v.limit == pytest.approx(tmax, rel=1e-12)
    refusal = Refusal.of_violation(v, 0.5)
    assert (refusal.kind, refusal.joint) == (RefusalKind.TORQUE, joint + 1)
    assert refusal.amount == pytest.approx(0.2 * tmax, rel=1e-6)
    within = ramp(np.zeros(4), joint, [0.95 * sign * tmax] * 4)
    assert DynamicsChecker(robot).check_many(TIMES, *plan(robot, tau=within)) == []


@pytest.mark.parametrize("joint", [1, 2])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_j2_or_j3_beyond_its_torque_also_overloads_the_motor_pair(robot, joint, sign):
    """tau_max of J2 (J3) is 56.5 (33.63) x the motors' 3.03 N m: beyond it, the joint's TORQUE violation (signed
    torque, its tau_max) and the pair's J23_MOTOR one (|tau2| / 56.5 + |tau3| / 33.63 by hand, limit 3.03)."""
    tmax = robot.limits.torque_max[joint]
    tau = ramp(np.zeros(4), joint, [sign * 1.1 * tmax] * 4)
    found = DynamicsChecker(robot).check_many(TIMES, *plan(robot, tau=tau), time_offset=OFFSET)
    by_kind = {v.kind: v for v in found}
    assert set(by_kind) == {ViolationKind.TORQUE, ViolationKind.J23_MOTOR} and len(found) == 2
    torque, motors = by_kind[ViolationKind.TORQUE], by_kind[ViolationKind.J23_MOTOR]
    assert (torque.joint, motors.joint) == (joint + 1, 0)
    assert torque.value == pytest.approx(sign * 1.1 * tmax, rel=1e-7) and torque.limit == pytest.approx(tmax)
    ratio = J2_MOTOR_RATIO if joint == 1 else J3_MOTOR_RATIO
    assert motors.value == pytest.approx(1.1 * tmax / ratio, rel=1e-7)
    assert motors.limit == pytest.approx(robot.limits.j23_motor_torque_max, rel=1e-12)


@pytest.mark.parametrize("signs", [(1.0, 1.0), (-1.0, 1.0), (1.0, -1.0), (-1.0, -1.0)])
def test_the_motor_pair_alone_is_overloaded_by_the_sum_of_both_shares(robot, signs):
    """tau2 = +-0.6 tau_max2, tau3 = +-0.6 tau_max3: each joint within its limit, but the motors carry
    |tau2| / 56.5 + |tau3| / 33.63 = 1.2 x 3.03 N m whatever the signs: one J23_MOTOR violation (joint 0), and a
    TORQUE refusal by 0.2 x 3.03 N m."""
    t2, t3 = (s * 0.6 * robot.limits.torque_max[j] for s, j in zip(signs, (1, 2), strict=True))
    tau = np.tile([0.0, t2, t3, 0.0], (6, 1))
    tau[:FIRST, 1:3] = 0.0
    v = the_one(DynamicsChecker(robot), TIMES, *plan(robot, tau=tau))
    assert (v.kind, v.joint) == (ViolationKind.J23_MOTOR, 0)
    assert v.t == pytest.approx(OFFSET + TIMES[FIRST], abs=1e-12)
    assert v.value == pytest.approx(abs(t2) / 56.5 + abs(t3) / 33.63, rel=1e-7)
    assert v.limit == pytest.approx(3.03, rel=1e-12)
    refusal = Refusal.of_violation(v, 0.5)
    assert (refusal.kind, refusal.joint) == (RefusalKind.TORQUE, 0)
    assert refusal.amount == pytest.approx(abs(t2) / 56.5 + abs(t3) / 33.63 - 3.03, rel=1e-6)
    assert "J2/J3 motors" in refusal.describe()


def test_the_peak_torque_usage_is_the_largest_torque_over_the_limit(robot):
    """Usage: peak |tau| / tau_max per joint and the peak |tau| in N m (J4 at -40 N m of 54.5 at most)."""
    tau = ramp(np.zeros(4), 3, [-20.0, -40.0, 30.0, 0.0])
    checker = DynamicsChecker(robot)
    assert checker.check_many(TIMES, *plan(robot, tau=tau)) == []
    usage = checker.usage
    np.testing.assert_allclose(usage.torque, [0.0, 0.0, 0.0, 40.0 / robot.limits.torque_max[3]], atol=1e-9)
    np.testing.assert_allclose(usage.peak_torque, [0.0, 0.0, 0.0, 40.0], atol=1e-7)


# ---- the command's step from the previous tick: both signs ---------------------------------------------------------

@pytest.mark.parametrize("joint", [0, 2])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_a_command_jump_either_way_is_a_command_step_violation(robot, joint, sign):
    """The first sample 1.5 omega_max x 1 ms away from the previous tick's command: COMMAND_STEP of J(j+1) at the
    first sample with the signed rate (q0 - q_prev) / dt and omega_max; its refusal is VELOCITY by 0.5 omega_max."""
    vmax = robot.limits.velocity_max[joint]
    q_prev = Q0.copy()
    q_prev[joint] -= sign * 1.5 * vmax * 0.001
    v = the_one(DynamicsChecker(robot), TIMES, *plan(robot), q_prev=q_prev, dt=0.001)
    assert (v.kind, v.joint) == (ViolationKind.COMMAND_STEP, joint + 1)
    assert v.t == pytest.approx(OFFSET + TIMES[0], abs=1e-12)
    assert v.value == pytest.approx(sign * 1.5 * vmax, rel=1e-9) and v.limit == pytest.approx(vmax, rel=1e-12)
    refusal = Refusal.of_violation(v, 0.5)
    assert (refusal.kind, refusal.joint) == (RefusalKind.VELOCITY, joint + 1)
    assert refusal.amount == pytest.approx(0.5 * vmax, rel=1e-6)
    small = Q0.copy()
    small[joint] -= sign * 0.9 * vmax * 0.001
    assert DynamicsChecker(robot).check_many(TIMES, *plan(robot), q_prev=small, dt=0.001) == []


def test_violations_are_in_time_order_first_per_joint_and_kind(robot):
    """J1 too fast from sample 3, J4 beyond its upper stop from sample 1: the J4 position first (t = 1 ms), then
    J1's velocity (t = 3 ms), though J1 comes before J4; each reported at its first sample only."""
    q = np.tile(Q0, (6, 1))
    q[1:, 3] = robot.limits.position_max[3] + 0.02
    qd = np.zeros((6, 4))
    qd[3:, 0] = -1.5 * robot.limits.velocity_max[0]
    found = DynamicsChecker(robot).check_many(TIMES, *plan(robot, q=q, qd=qd))
    assert [(v.kind, v.joint, v.t) for v in found] == [(ViolationKind.POSITION, 4, pytest.approx(0.001)),
                                                       (ViolationKind.VELOCITY, 1, pytest.approx(0.003))]


def test_a_plan_only_looked_at_is_not_recorded(robot):
    """record=False: the violations are returned, but neither kept nor counted in the peaks."""
    checker = DynamicsChecker(robot)
    found = checker.check_many(TIMES, *plan(robot, qd=ramp(np.zeros(4), 0, [9.0] * 4)), record=False)
    assert len(found) == 1 and checker.violations == [] and checker.usage.velocity.max() == 0.0
    checker.check_many(TIMES, *plan(robot, qd=ramp(np.zeros(4), 0, [9.0] * 4)))
    assert checker.violations == found and checker.usage.velocity[0] == pytest.approx(9.0 / 4.48)


# ---- refusals from l^-1's reach errors: the nearer end of the range -------------------------------------------------

@pytest.mark.parametrize(("value", "limit"), [(-2.2, -2.0), (2.3, 2.0)])
def test_a_reach_error_names_the_nearer_end_of_the_range(value, limit):
    """A posture needing q2 = -2.2 (2.3) rad of [-2.0, 2.0]: JOINT_RANGE of joint 2, the limit the end it is
    beyond, by 0.2 (0.3) rad."""
    exc = ReachError(ReachFailure.JOINT_RANGE, 2, value, -2.0, 2.0, np.zeros(3))
    r = Refusal.of_reach(exc, 0.1)
    assert (r.kind, r.joint, r.value, r.limit) == (RefusalKind.JOINT_RANGE, 2, value, limit)
    assert r.amount == pytest.approx(abs(value - limit), abs=1e-12)


@pytest.mark.parametrize(("value", "limit"), [(0.30, 0.375), (0.80, 0.725)])
def test_a_q5_reach_error_is_a_q5_refusal_by_the_distance_past_the_bat(value, limit):
    exc = ReachError(ReachFailure.Q5_RANGE, 5, value, 0.375, 0.725, np.zeros(3))
    r = Refusal.of_reach(exc, 0.1)
    assert (r.kind, r.joint, r.limit, r.kind.unit) == (RefusalKind.Q5_RANGE, 5, limit, "m")
    assert r.amount == pytest.approx(abs(value - limit), abs=1e-12) and " q5 " in r.describe()


def test_an_unreachable_point_is_out_of_zone_with_no_joint():
    exc = ReachError(ReachFailure.UNREACHABLE, 0, -0.9, 0.0, 0.8, np.zeros(3))
    r = Refusal.of_reach(exc, 0.1)
    assert (r.kind, r.joint, r.value, r.limit) == (RefusalKind.OUT_OF_ZONE, None, 0.9, 0.8)
    assert r.amount == pytest.approx(0.1, abs=1e-12)


def test_a_violation_describes_who_what_and_how_much(robot):
    """One line: the joint (or the J2/J3 motors), the kind, the signed value with the kind's unit, the limit and
    the time."""
    vmax = robot.limits.velocity_max[2]
    v = the_one(DynamicsChecker(robot), TIMES, *plan(robot, qd=ramp(np.zeros(4), 2, [-1.5 * vmax] * 4)))
    text = v.describe()
    assert text.startswith("J3 velocity ") and f"{-1.5 * vmax:+.3f} rad/s" in text
    assert f"limit {vmax:.3f}" in text and f"t = {OFFSET + TIMES[FIRST]:.3f} s" in text


def test_the_worst_usage_is_the_largest_of_speed_torque_and_motors(robot):
    """Usage.worst: the largest of the peak velocity, torque and J2/J3 motor usages (here the J1 speed, 1.2)."""
    vmax = robot.limits.velocity_max[0]
    checker = DynamicsChecker(robot)
    tau = np.tile([0.0, 0.0, 0.0, 0.5 * robot.limits.torque_max[3]], (6, 1))
    checker.check_many(TIMES, *plan(robot, qd=ramp(np.zeros(4), 0, [1.2 * vmax] * 4), tau=tau))
    assert checker.usage.worst() == pytest.approx(1.2, rel=1e-9)
    assert checker.usage.torque[3] == pytest.approx(0.5, rel=1e-7)
