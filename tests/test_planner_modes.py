"""The planner's modes (hybrid, sw, ht), its re-plan period and its two start policies (commit, wait), each against
a fact found independently of the planner: the first plan, the full inverse kinematics, Pinocchio's forward
kinematics, the strike zone's own test, the swing's tick index."""

import numpy as np
import pytest
from planner_reference import step_by_step
from pydantic import ValidationError

from batbot.core.config import load_config
from batbot.core.planning.config import PlannerConfig
from batbot.core.planning.generators import TICK
from batbot.core.planning.planner import CLAMP_RESOLUTION, EventKind, HitEstimate, HybridPlanner, Phase
from batbot.core.planning.refusal import RefusalKind
from batbot.core.world.robot import ReachError

DEFAULT = load_config().planner
T_B = DEFAULT.hit_time
NOMINAL = np.array(DEFAULT.nominal_hit_point)
SWING_TICKS = int(round(T_B / TICK))
MOVE = np.array([0.03, 0.05, 0.06])  # m over the swing: x too, so that the full l^-1 moves q1
FAR = NOMINAL + np.array([0.0, -0.5, 0.0])  # beyond the bat (Q5_RANGE)


def planner_for(robot, **changes) -> HybridPlanner:
    return HybridPlanner(robot, DEFAULT.model_copy(update=changes))


def moving(s: float) -> np.ndarray:
    return NOMINAL + MOVE * min(s, T_B) / T_B


def run(planner, point_at, start=0.0, confident=lambda s: True, until=T_B + 2 * TICK):
    """Feed estimates point_at(swing time) whose time to hit reaches t_b at trial time `start`; the commands
    (trial time, q, qd, qdd, q5, phase) up to trial time start + `until`."""
    log = []
    for k in range(int(round((start + until) / TICK)) + 1):
        t = k * TICK
        s = t - start
        cmd = planner.tick(t, HitEstimate(point_at(max(s, 0.0)), T_B - s, bool(confident(s))))
        log.append((t, cmd.q.copy(), cmd.qd.copy(), cmd.qdd.copy(), cmd.q5, cmd.phase))
        if cmd.phase in (Phase.DONE, Phase.NO_SWING):
            break
    return log


def at(log, t):
    return next(row for row in log if abs(row[0] - t) < TICK / 2)


def swing_rows(log, planner):
    """(swing time s, row) of the swing's ticks before impact, s computed as the planner computes it."""
    return [(row[0] - planner.swing_start, row) for row in log
            if planner.swing_start <= row[0] < planner.planned_impact - 1e-9]


def axis_miss(robot, q, point) -> float:
    """m from `point` to the bat's axis at posture q (Pinocchio's forward kinematics), with the q5 of the point's
    projection inside the bat's usable range (else inf): whether the bat can meet the point at all."""
    q5 = robot.q5_of_point(q, point)
    if not robot.limits.q5_min <= q5 <= robot.limits.q5_max:
        return float("inf")
    return float(np.linalg.norm(robot.bat_point(q, q5) - point))


# ---- config -------------------------------------------------------------------------------------------------------
def test_the_defaults_are_the_hybrid_committed_1_ms_planner():
    config = PlannerConfig()
    assert (config.mode, config.replan_period, config.start_policy, config.replan_ticks) == ("hybrid", 0.001,
                                                                                             "commit", 1)


@pytest.mark.parametrize("period", [0.0, 0.0005, 0.0015, 0.1005, 0.2, -0.001])
def test_a_re_plan_period_off_the_1_ms_grid_or_range_is_refused_by_name(period):
    with pytest.raises(ValidationError, match="replan_period"):
        PlannerConfig(replan_period=period)


@pytest.mark.parametrize(("period", "ticks"), [(0.001, 1), (0.005, 5), (0.1, 100), (0.003 + 5e-10, 3)])
def test_a_re_plan_period_on_the_grid_is_its_whole_ticks(period, ticks):
    assert PlannerConfig(replan_period=period).replan_ticks == ticks


# ---- modes --------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("variant", ["quintic", "ruckig"])
def test_sw_commands_exactly_the_first_plan_however_the_point_moves(robot, variant):
    """Prediction only: every command of the swing is the first plan's at that swing time, bit for bit, though the
    point moves every tick (and no re-plan is counted or recorded)."""
    planner = planner_for(robot, mode="sw", variant=variant)
    log = run(planner, moving, start=0.004)
    rows = swing_rows(log, planner)
    assert len(rows) == SWING_TICKS and planner.replans == 0 and len(planner.hit_points) == 1
    for s, (_, q, qd, qdd, _, _) in rows:
        for got, want in zip((q, qd, qdd), planner.first_plan.evaluate(min(s, planner.duration)), strict=True):
            np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(planner.q_b, planner.q_b_initial)
    assert planner.plan is planner.first_plan


@pytest.mark.parametrize("variant", ["quintic", "septic", "ruckig"])
def test_hybrid_keeps_q1_q2_on_the_first_plan_and_meets_the_point_by_eq_13(robot, variant):
    planner = planner_for(robot, mode="hybrid", variant=variant)
    log = run(planner, moving)
    for s, (_, q, *_rest) in swing_rows(log, planner):
        np.testing.assert_array_equal(q[:2], planner.first_plan.evaluate(s)[0][:2])
    assert planner.replans == SWING_TICKS
    q_tb = at(log, T_B)[1]
    if variant != "ruckig":  # eq. 11 ends exactly at the re-planned q_b; the hand posture's bat point is the point
        np.testing.assert_allclose(robot.bat_point(q_tb, planner.q_b[4]), moving(T_B), atol=1e-9)
        assert axis_miss(robot, q_tb, moving(T_B)) < 1e-9


@pytest.mark.parametrize("variant", ["quintic", "septic"])
def test_ht_moves_q1_to_the_full_inverse_kinematics_of_the_moved_point(robot, variant):
    """Every joint re-planned by l^-1 of the newest point: q1 ends at the final point's full-IK q1 (not the first
    plan's), q2 is held, and the bat (Pinocchio's FK) passes through the final point at impact."""
    planner = planner_for(robot, mode="ht", variant=variant)
    log = run(planner, moving)
    final = robot.hitting_posture(moving(T_B), DEFAULT.q2, planner.branch)
    q_tb = at(log, T_B)[1]
    first_q1 = planner.first_plan.evaluate(T_B)[0][0]
    assert abs(final.q[0] - first_q1) > 0.01  # the point's move does move the full-IK q1
    assert q_tb[0] == pytest.approx(final.q[0], abs=1e-9)
    np.testing.assert_allclose(q_tb, final.q, atol=1e-9)
    assert all(row[1][1] == DEFAULT.q2 for row in log)
    assert axis_miss(robot, q_tb, moving(T_B)) < 1e-9
    assert at(log, T_B / 2)[1][0] != planner.first_plan.evaluate(T_B / 2)[0][0]  # q1 left the first plan mid-swing


def test_ht_with_ruckig_follows_q1_and_reaches_a_point_that_stops_moving(robot):
    """Ruckig re-plans its SW segment too: a point that moves (x too) then holds still for the last 80 ms is met by
    the bat (Pinocchio's FK) within a millimetre, with q1 at the final point's full-IK q1. At full bounds: at the
    lowest on-time scale (the default) the first plan has no time to spare, and every re-plan that moves q1 is late
    (kept, and reported: the next test)."""
    planner = planner_for(robot, mode="ht", variant="ruckig", ruckig_bounds="full")
    stop = T_B - 0.08
    log = run(planner, lambda s: moving(min(s, stop) * T_B / stop))
    final = robot.hitting_posture(moving(T_B), DEFAULT.q2, planner.branch)
    q_tb = at(log, T_B)[1]
    assert q_tb[0] == pytest.approx(final.q[0], abs=1e-4)
    assert abs(final.q[0] - planner.first_plan.evaluate(T_B)[0][0]) > 0.01
    assert axis_miss(robot, q_tb, moving(T_B)) < 1e-3
    assert planner.plan.sw_start > 0.0  # the SW segment was re-planned
    assert not [e for e in planner.events if e.name is EventKind.HT_PLAN_LATE]


def test_ht_with_ruckig_at_the_lowest_scale_reports_its_late_re_plans_and_keeps_the_on_time_plan(robot):
    planner = planner_for(robot, mode="ht", variant="ruckig", ruckig_bounds="lowest")
    run(planner, moving)
    late = [e for e in planner.events if e.name is EventKind.HT_PLAN_LATE]
    assert late and len(late) == sum(r.kind is RefusalKind.NO_TRAJECTORY and r.value > TICK for r in planner.kept)
    assert planner.plan.lateness <= TICK  # the plan in force is on time


@pytest.mark.parametrize("variant", ["quintic", "septic", "ruckig"])
@pytest.mark.parametrize("mode", ["hybrid", "sw", "ht"])
def test_every_mode_with_every_generator_swings_through_impact_within_the_limits(robot, mode, variant):
    planner = planner_for(robot, mode=mode, variant=variant)
    log = run(planner, moving)
    names = [e.name for e in planner.events]
    assert EventKind.SWING_START in names and EventKind.PLANNED_IMPACT in names and log[-1][5] is Phase.FOLLOW_THROUGH
    assert planner.swing_start == 0.0 and planner.violations == []
    assert planner.replans == (0 if mode == "sw" else SWING_TICKS)
    miss = axis_miss(robot, at(log, T_B)[1], moving(T_B))
    if mode == "sw":
        assert miss > 0.02  # prediction only: the moved point is not followed
    elif variant == "ruckig":
        assert miss < 0.05  # (late re-plans near the end: reported, tests/test_planner.py)
    else:
        assert miss < 1e-9


# ---- the re-plan period -------------------------------------------------------------------------------------------
@pytest.mark.parametrize(("mode", "variant"), [("hybrid", "quintic"), ("hybrid", "ruckig"), ("ht", "quintic")])
def test_re_plans_happen_only_on_the_swing_ticks_of_the_period(robot, mode, variant):
    """Period 7 ms on a swing starting 3 ms into the trial (so that trial-time multiples are not swing-tick ones):
    re-plans only at swing ticks 7, 14, ... (the impact tick 230 is none), and a point that stops moving before the
    last of them is met at impact."""
    planner = planner_for(robot, mode=mode, variant=variant, replan_period=0.007)
    stop = 0.150
    log = run(planner, lambda s: moving(min(s, stop) * T_B / stop), start=0.003)
    assert planner.replans == SWING_TICKS // 7
    ticks = [int(round(s / TICK)) for s, _ in planner.hit_points]
    assert ticks == [0, *range(7, SWING_TICKS + 1, 7)]
    q_tb = at(log, 0.003 + T_B)[1]
    assert axis_miss(robot, q_tb, moving(T_B)) < (1e-3 if variant == "ruckig" else 1e-9)


def test_the_1_ms_period_re_plans_on_every_tick(robot):
    planner = planner_for(robot, replan_period=0.001)
    run(planner, moving, start=0.003)
    assert [int(round(s / TICK)) for s, _ in planner.hit_points] == list(range(SWING_TICKS + 1))


# ---- start policies -----------------------------------------------------------------------------------------------
def test_commit_starts_on_time_on_an_unconfident_estimate_where_wait_refuses(robot):
    commit, wait = planner_for(robot, start_policy="commit"), planner_for(robot, start_policy="wait")
    for planner in (commit, wait):
        run(planner, lambda s: NOMINAL, start=0.02, confident=lambda s: False, until=0.0)
    assert commit.phase is Phase.SWING and commit.swing_start == pytest.approx(0.02)
    assert commit.duration == pytest.approx(T_B) and commit.refusals == [] and commit.start_clamp is None
    assert wait.phase is Phase.WAITING and [r.kind for r in wait.refusals] == [RefusalKind.NOT_CONFIDENT]


def test_commit_follows_unconfident_estimates_during_the_swing_where_wait_ignores_them(robot):
    commit, wait = planner_for(robot, start_policy="commit"), planner_for(robot, start_policy="wait")
    logs = [run(p, moving, confident=lambda s: s == 0.0) for p in (commit, wait)]
    assert commit.replans == SWING_TICKS and wait.replans == 0
    assert axis_miss(robot, at(logs[0], T_B)[1], moving(T_B)) < 1e-9
    assert axis_miss(robot, at(logs[1], T_B)[1], moving(T_B)) > 0.01


def test_commit_is_too_late_when_the_first_due_estimate_leaves_less_than_the_shortest_swing(robot):
    planner = planner_for(robot, start_policy="commit")
    cmd = planner.tick(0.0, HitEstimate(FAR, T_B - DEFAULT.max_late_start - 0.01, False))
    assert cmd.phase is Phase.NO_SWING and planner.refusal.kind is RefusalKind.TOO_LATE and planner.clamps == []


@pytest.mark.parametrize("point", [FAR, np.array([1.5, -0.5, 0.0]), NOMINAL + np.array([0.0, 0.0, 1.0]),
                                   NOMINAL + np.array([0.0, 0.3, 0.0])],
                         ids=["beyond the bat", "beyond the elbow's reach", "high", "too near"])
def test_commit_clamps_a_point_with_no_plan_to_the_zone_s_edge_on_the_line_to_the_nominal_point(robot, point):
    """The swing starts on time toward the clamped point: on the line from the point to the nominal one, whose plan
    passes the strike zone's test while the point 1 cm farther out on the line does not (the bisection's boundary,
    within its resolution), with the clamp recorded and typed."""
    zone = planner_for(robot, start_policy="wait")
    assert zone.zone_refusal(point) is not None
    planner = planner_for(robot, start_policy="commit")
    planner.tick(0.0, HitEstimate(point, T_B, False))
    assert planner.phase is Phase.SWING and planner.swing_start == 0.0
    clamp = planner.start_clamp
    target = np.array(clamp.target)
    np.testing.assert_array_equal(clamp.point, point)
    np.testing.assert_array_equal(clamp.anchor, NOMINAL)
    out = (point - NOMINAL) / np.linalg.norm(point - NOMINAL)
    np.testing.assert_allclose(np.cross(target - NOMINAL, out), 0.0, atol=1e-12)  # on the line
    assert 0.0 < np.dot(target - NOMINAL, out) < np.linalg.norm(point - NOMINAL)  # between the two
    assert zone.zone_refusal(target) is None
    assert zone.zone_refusal(target + 0.01 * out) is not None
    assert zone.zone_refusal(target - CLAMP_RESOLUTION * out) is None  # (inside: the boundary is within reach)
    assert clamp.distance == pytest.approx(np.linalg.norm(target - point), abs=1e-12)
    assert clamp.refusal == zone._start_swing(0.0, HitEstimate(point, T_B), T_B) and clamp.at_start
    np.testing.assert_array_equal(planner.hit_points[0][1], target)
    assert planner.hit_plane_x == target[0]
    events = [e for e in planner.events if e.name is EventKind.SWING_START_CLAMPED]
    assert len(events) == 1 and events[0].clamp == clamp and events[0].t == 0.0
    assert planner.target_unreachable and planner.clamp_distance == clamp.distance


def test_a_clamped_swing_meets_its_clamped_target(robot):
    planner = planner_for(robot, start_policy="commit", mode="sw")
    log = run(planner, lambda s: FAR, confident=lambda s: False)
    assert axis_miss(robot, at(log, T_B)[1], np.array(planner.start_clamp.target)) < 1e-9
    assert planner.target_unreachable


def test_commit_refuses_as_wait_when_even_the_nominal_point_has_no_plan(robot):
    """Limits at a fifth: no plan anywhere, the nominal point's neither; the attempt is refused (not clamped) and
    retried through the window, as under "wait"."""
    planner = planner_for(robot, start_policy="commit", limit_fraction=0.2)
    log = run(planner, lambda s: FAR)
    assert log[-1][5] is Phase.NO_SWING and planner.clamps == [] and planner.start_clamp is None
    assert len(planner.refusals) == round(DEFAULT.max_late_start / TICK) + 1
    assert planner.refusal.kind in (RefusalKind.Q5_RANGE, RefusalKind.TORQUE, RefusalKind.VELOCITY)


@pytest.mark.parametrize("mode", ["hybrid", "ht"])
def test_commit_clamps_a_re_plan_s_unreachable_point_toward_the_last_reachable_target(robot, mode):
    """The point jumps beyond the bat at swing time 0.1 s and stays there: every re-plan after it aims at the
    farthest point on the line back to the last target with a posture (it has one, 1 cm farther out has none), the
    bat meets that point at impact, and the planner says the final target was unreachable; under "wait" the old
    target is kept instead."""
    def jump(s):
        return moving(s) if s < 0.1 - 1e-9 else FAR

    planner = planner_for(robot, start_policy="commit", mode=mode)
    log = run(planner, jump)
    clamps = [c for c in planner.clamps if not c.at_start]
    assert len(clamps) == SWING_TICKS - 100 + 1 and planner.replans == SWING_TICKS
    last = clamps[-1]
    target, anchor = np.array(last.target), np.array(last.anchor)
    out = (FAR - anchor) / np.linalg.norm(FAR - anchor)
    q1, q2 = planner.q_b[0], planner.q_b[1]

    def reachable(p) -> bool:
        try:
            if mode == "ht":
                robot.hitting_posture(p, DEFAULT.q2, planner.branch)
            else:
                robot.hand_posture(p, q1, q2, planner.branch.elbow)
        except ReachError:
            return False
        return True

    assert reachable(target) and not reachable(target + 0.01 * out)
    assert last.refusal.kind is RefusalKind.Q5_RANGE and np.array_equal(last.point, FAR)
    np.testing.assert_array_equal(planner.hit_points[-1][1], target)
    assert axis_miss(robot, at(log, T_B)[1], target) < 1e-9
    assert planner.target_unreachable and planner.clamp_distance == pytest.approx(np.linalg.norm(FAR - target))
    assert sum(e.name is EventKind.TARGET_CLAMPED for e in planner.events) == len(clamps)
    assert planner.kept == []

    waiting = planner_for(robot, start_policy="wait", mode=mode)
    run(waiting, jump)
    assert waiting.clamps == [] and waiting.replans == 100 - 1
    assert [e.name for e in waiting.events].count(EventKind.HT_TARGET_KEPT) == SWING_TICKS - 100 + 1
    assert waiting.target_unreachable and waiting.clamp_distance == 0.0


def test_the_unreachable_flag_clears_when_the_point_comes_back(robot):
    planner = planner_for(robot, start_policy="commit")
    run(planner, lambda s: FAR if 0.05 <= s < 0.1 else NOMINAL)
    assert planner.clamps and not planner.target_unreachable
    assert planner.clamp_distance == planner.clamps[-1].distance > 0.0


# ---- the compiled tick against the step-by-step path ---------------------------------------------------------------
@pytest.mark.parametrize("changes", [
    {"mode": "sw", "variant": "quintic"},
    {"mode": "hybrid", "variant": "quintic", "start_policy": "commit", "replan_period": 0.004},
    {"mode": "ht", "variant": "septic", "replan_period": 0.003},
    {"mode": "ht", "variant": "quintic", "start_policy": "commit"},
], ids=["sw quintic", "hybrid quintic commit 4 ms", "ht septic 3 ms", "ht quintic commit"])
def test_the_compiled_ticks_of_every_mode_are_the_step_by_step_ones(robot, changes):
    """On a point that moves, goes out of reach for 60 ms (clamped re-plans) and is unconfident on some ticks: the
    compiled planner's commands, events, clamps and checks are the step-by-step path's (tests/planner_reference.py),
    bit for bit, in every mode."""
    rng = np.random.default_rng(5)
    unconfident = rng.random(SWING_TICKS + 10) < 0.2

    def point(s):
        return FAR if 0.12 <= s < 0.18 else moving(s)

    fast, slow = planner_for(robot, **changes), step_by_step(planner_for(robot, **changes))
    assert fast._compiled_swing and not slow._compiled_swing
    for k in range(SWING_TICKS + 5):
        t = k * TICK
        estimate = HitEstimate(point(t), T_B - t, k == 0 or not unconfident[k])
        a, b = fast.tick(t, estimate), slow.tick(t, estimate)
        for x, y in ((a.q, b.q), (a.qd, b.qd), (a.qdd, b.qdd)):
            assert x.tobytes() == y.tobytes()
        assert (a.q5, a.phase) == (b.q5, b.phase)
    assert fast.replans == slow.replans and fast.events == slow.events and fast.clamps == slow.clamps
    assert fast.kept == slow.kept and fast.violations == slow.violations and fast.lateness == slow.lateness
    assert fast.target_unreachable == slow.target_unreachable
    assert [(s, p.tolist()) for s, p in fast.hit_points] == [(s, p.tolist()) for s, p in slow.hit_points]
    cu, ou = fast.checker.usage, slow.checker.usage
    for field in ("velocity", "torque", "peak_torque", "position_margin"):
        assert getattr(cu, field).tobytes() == getattr(ou, field).tobytes()
