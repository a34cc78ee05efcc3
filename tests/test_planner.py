"""The hybrid planner: SW fixed at swing start, HT re-planned every tick, checks, both variants."""

import numpy as np
import pytest

from batbot.core.config import load_config
from batbot.core.planner import TICK, HitEstimate, HybridPlanner, Phase
from batbot.core.trajectory import Quintic

CONFIG = load_config()
PAPER = CONFIG.planner
T_B = PAPER.hit_time
NOMINAL = np.array(PAPER.nominal_hit_point)


def planner_for(robot, **changes) -> HybridPlanner:
    return HybridPlanner(robot, PAPER.model_copy(update=changes))


def run_swing(planner, point_at, t_end=T_B + 0.7, start=0.0):
    """Feed estimates point_at(swing time) with a time to hit that reaches t_b at `start`."""
    log = []
    for k in range(int(round(t_end / TICK)) + 1):
        t = k * TICK
        s = t - start
        cmd = planner.tick(t, HitEstimate(point_at(max(s, 0.0)), T_B - s))
        log.append((t, cmd.q.copy(), cmd.qd.copy(), cmd.qdd.copy(), cmd.q5, cmd.phase))
        if cmd.phase in (Phase.DONE, Phase.NO_SWING):
            break
    return log


def at(log, t):
    return next(row for row in log if abs(row[0] - t) < TICK / 2)


@pytest.mark.parametrize("variant", ["quintic", "ruckig"])
def test_state_machine_walks_waiting_swing_follow_through_done(robot, variant):
    planner = planner_for(robot, variant=variant)
    log = run_swing(planner, lambda s: NOMINAL, start=0.05)
    phases = [row[5] for row in log]
    assert phases[0] is Phase.WAITING
    names = [e.name for e in planner.events if e.name != "ruckig_limits_scaled"]
    assert names == ["swing_start", "planned_impact", "done"]
    assert planner.swing_start == pytest.approx(0.05)
    assert phases[-1] is Phase.DONE
    _, q_end, qd_end, _, _, _ = log[-1]
    np.testing.assert_allclose(qd_end, 0.0, atol=1e-6)  # at rest after the follow-through
    assert log[-1][0] == pytest.approx(0.05 + T_B + PAPER.follow_through_time, abs=2 * TICK)
    while_waiting = [row for row in log if row[5] is Phase.WAITING]
    for row in while_waiting:
        np.testing.assert_array_equal(row[1], PAPER.start_posture)


def test_constant_hitting_point_gives_the_single_quintic_plan(robot):
    planner = planner_for(robot)
    log = run_swing(planner, lambda s: NOMINAL)
    q_b = robot.hitting_posture(NOMINAL, PAPER.q2, q_ref=planner.q_ref).q
    single = Quintic.from_boundary(PAPER.start_posture, 0.0, 0.0, q_b, PAPER.end_velocity,
                                   PAPER.end_acceleration, T_B)
    for t, q, qd, qdd, _, _ in log:
        if t > T_B + 1e-9:
            break
        eq, eqd, eqdd = single.evaluate(t)
        np.testing.assert_allclose(q, eq, atol=1e-9)
        np.testing.assert_allclose(qd, eqd, atol=1e-8)
        np.testing.assert_allclose(qdd, eqdd, atol=1e-6)
    np.testing.assert_allclose(robot.bat_point(at(log, T_B)[1], planner.q_b[4]), NOMINAL, atol=1e-9)


def test_sw_joints_never_react_and_q2_is_held(robot):
    moving = run_swing(planner_for(robot), lambda s: NOMINAL + np.array([0.0, 0.1, 0.1]) * s / T_B)
    fixed = run_swing(planner_for(robot), lambda s: NOMINAL)
    for a, b in zip(moving, fixed, strict=True):
        if a[0] > T_B:
            break
        np.testing.assert_allclose(a[1][:2], b[1][:2], atol=1e-12)  # q1, q2 identical
        assert a[1][1] == pytest.approx(PAPER.q2, abs=1e-12)


@pytest.mark.parametrize("move", [[0.0, 0.0, 0.10], [0.0, 0.08, -0.06], [0.0, -0.05, 0.05]])
def test_moving_hitting_point_is_met_at_t_b(robot, move):
    """The bat point at t_b lands on the final estimate r_b(t_b) (quintic: exact by eq. 11)."""
    planner = planner_for(robot)
    target = lambda s: NOMINAL + np.array(move) * s / T_B  # noqa: E731
    log = run_swing(planner, target)
    q_tb = at(log, T_B)[1]
    np.testing.assert_allclose(robot.bat_point(q_tb, planner.q_b[4]), target(T_B), atol=1e-6)
    assert planner.replans == int(round(T_B / TICK))


def test_ruckig_variant_tracks_a_moving_point_and_reports_lateness(robot):
    planner = planner_for(robot, variant="ruckig")
    target = lambda s: NOMINAL + np.array([0.0, 0.0, 0.10]) * s / T_B  # noqa: E731
    log = run_swing(planner, target)
    assert len(planner.lateness) > 100  # one per re-plan, never dropped
    assert all(late >= 0.0 for late in planner.lateness)
    miss = np.linalg.norm(robot.bat_point(at(log, T_B)[1], planner.q_b[4]) - target(T_B))
    assert miss < 0.02  # close, not exact: the end-of-swing re-plans need more time than is left
    if planner.max_lateness == 0.0:
        assert miss < 1e-6


def test_ruckig_constant_point_reaches_the_target_state(robot):
    planner = planner_for(robot, variant="ruckig")
    log = run_swing(planner, lambda s: NOMINAL)
    _, q, qd, qdd, _, _ = at(log, T_B)
    q_b = robot.hitting_posture(NOMINAL, PAPER.q2, q_ref=planner.q_ref).q
    assert planner.max_lateness < 1e-9
    np.testing.assert_allclose(q, q_b, atol=1e-6)
    np.testing.assert_allclose(qd, PAPER.end_velocity, atol=1e-6)
    np.testing.assert_allclose(qdd, PAPER.end_acceleration, atol=1e-5)


def test_paper_quintic_swing_stays_inside_the_paper_limits(robot):
    planner = planner_for(robot)
    run_swing(planner, lambda s: NOMINAL)
    assert planner.violations == []
    usage = planner.checker.usage
    assert usage.torque.max() < 1.0 and usage.velocity.max() < 1.0 and usage.j23_motor < 1.0
    assert usage.torque.max() > 0.2  # a real swing, not a crawl


def test_too_fast_plan_is_refused_by_the_torque_check(robot):
    planner = planner_for(robot, hit_time=0.08)  # the same swing in a third of the time
    log = run_swing(planner, lambda s: NOMINAL, start=0.0)
    assert log[-1][5] is Phase.NO_SWING
    assert planner.refusal.startswith("plan beyond a limit")
    assert "torque" in planner.refusal or "velocity" in planner.refusal
    assert planner.violations == []  # a refused plan is never executed


def test_point_outside_the_zone_is_not_swung_at(robot):
    planner = planner_for(robot)
    log = run_swing(planner, lambda s: np.array([1.5, -0.5, 0.0]))
    assert log[-1][5] is Phase.NO_SWING
    assert planner.refusal.startswith("out of the strike zone")


def test_late_first_estimate_is_not_swung_at(robot):
    planner = planner_for(robot)
    cmd = planner.tick(0.0, HitEstimate(NOMINAL, T_B - 0.05))
    assert cmd.phase is Phase.NO_SWING and planner.refusal.startswith("too late")


def test_unconfident_estimates_do_not_start_a_swing(robot):
    planner = planner_for(robot)
    for k in range(50):
        cmd = planner.tick(k * TICK, HitEstimate(NOMINAL, T_B - k * TICK, confident=False))
    assert cmd.phase is Phase.WAITING


def test_tight_limits_refuse_the_swing_naming_joint_kind_and_time(robot):
    planner = planner_for(robot, limit_fraction=0.3)
    log = run_swing(planner, lambda s: NOMINAL)
    assert log[-1][5] is Phase.NO_SWING
    assert "J1 torque" in planner.refusal and "at t =" in planner.refusal


def test_violations_during_the_swing_are_recorded_with_time_joint_and_size(robot):
    """A hitting point that jumps 20 cm late in the swing: the quintic's q_d, a direct function of
    the estimate, jumps by more than omega_max allows in one tick (a recorded command step)."""
    planner = planner_for(robot)
    jump = lambda s: NOMINAL + (np.array([0.0, 0.0, 0.2]) if s >= 0.2 else 0.0)  # noqa: E731
    run_swing(planner, jump)
    assert planner.violations, "expected recorded violations"
    v = planner.violations[0]
    assert 0.2 <= v.t <= T_B + 1e-9 and abs(v.value) > v.limit > 0
    assert v.kind == "command_step" and v.joint in (3, 4)


def test_ruckig_answers_a_late_jump_with_recorded_lateness_not_a_violation(robot):
    """Ruckig keeps its limits when the point jumps late: it needs more time than is left, and says so."""
    planner = planner_for(robot, variant="ruckig")
    jump = lambda s: NOMINAL + (np.array([0.0, 0.0, 0.2]) if s >= 0.2 else 0.0)  # noqa: E731
    run_swing(planner, jump)
    late = [e for e in planner.events if e.name == "ht_plan_late"]
    assert late and planner.max_lateness > 0.005
    assert all(v.kind != "command_step" for v in planner.violations)


def test_unreachable_new_target_keeps_the_last_good_one(robot):
    planner = planner_for(robot)
    jump = lambda s: NOMINAL if s < 0.1 else NOMINAL + np.array([0.0, -0.5, 0.0])  # noqa: E731
    log = run_swing(planner, jump)
    kept = [e for e in planner.events if e.name == "ht_target_kept"]
    assert kept and "q5" in kept[0].detail
    np.testing.assert_allclose(robot.bat_point(at(log, T_B)[1], planner.q_b[4]), NOMINAL, atol=1e-9)
