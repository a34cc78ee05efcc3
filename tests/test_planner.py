"""The hybrid planner: SW fixed at swing start, HT re-planned every tick, checks, retried and typed decisions."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from planner_reference import step_by_step

from batbot.core.config import load_config
from batbot.core.planning.generators import TICK
from batbot.core.planning.planner import EventKind, HitEstimate, HybridPlanner, Phase
from batbot.core.planning.polynomials import Quintic
from batbot.core.planning.refusal import RefusalKind

CONFIG = load_config()
PAPER = CONFIG.planner.model_copy(update={"start_policy": "wait"})  # today's policy, the oracle of these tests
T_B = PAPER.hit_time
NOMINAL = np.array(PAPER.nominal_hit_point)


def planner_for(robot, **changes) -> HybridPlanner:
    return HybridPlanner(robot, PAPER.model_copy(update=changes))


def run_swing(planner, point_at, t_end=T_B + 0.7, start=0.0, confident=True):
    """Feed estimates point_at(swing time) with a time to hit that reaches t_b at `start`."""
    log = []
    for k in range(int(round(t_end / TICK)) + 1):
        t = k * TICK
        s = t - start
        cmd = planner.tick(t, HitEstimate(point_at(max(s, 0.0)), T_B - s, confident))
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
    names = [e.name for e in planner.events if e.name is not EventKind.RUCKIG_LIMITS_SCALED]
    assert names == [EventKind.SWING_START, EventKind.PLANNED_IMPACT, EventKind.DONE]
    assert planner.swing_start == pytest.approx(0.05)
    assert planner.duration == pytest.approx(T_B)
    assert phases[-1] is Phase.DONE
    _, q_end, qd_end, _, _, _ = log[-1]
    np.testing.assert_allclose(qd_end, 0.0, atol=1e-6)  # at rest after the follow-through
    assert log[-1][0] == pytest.approx(0.05 + T_B + PAPER.follow_through_time, abs=2 * TICK)
    for row in (row for row in log if row[5] is Phase.WAITING):
        np.testing.assert_array_equal(row[1], planner.q_s)


def test_constant_hitting_point_gives_the_single_quintic_plan(robot):
    """Eq. 11 from (q_s, 0, 0) to (q_b, c_v, c_a), with c_v designed at q_b(0) and c_a = 0."""
    planner = planner_for(robot)
    log = run_swing(planner, lambda s: NOMINAL)
    q_b = robot.hitting_posture(NOMINAL, PAPER.q2, planner.branch).q
    single = Quintic.from_boundary(planner.q_s, 0.0, 0.0, q_b, planner.end_velocity, 0.0, T_B)
    for t, q, qd, qdd, _, _ in log:
        if t > T_B + 1e-9:
            break
        eq, eqd, eqdd = single.evaluate(t)
        np.testing.assert_allclose(q, eq, atol=1e-9)
        np.testing.assert_allclose(qd, eqd, atol=1e-8)
        np.testing.assert_allclose(qdd, eqdd, atol=1e-6)
    np.testing.assert_allclose(robot.bat_point(at(log, T_B)[1], planner.q_b[4]), NOMINAL, atol=1e-9)
    np.testing.assert_allclose(at(log, T_B)[2], planner.end_velocity, atol=1e-8)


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
    """Ruckig at full bounds re-plans HT toward a point moving 10 cm up: each re-plan's lateness is kept and
    every late one is an event; the late re-plans (a fixed-duration profile through a blocked interval near
    the end) leave the bat centimetres off at t_b, which is a property of the variant, reported, not hidden."""
    planner = planner_for(robot, variant="ruckig")
    target = lambda s: NOMINAL + np.array([0.0, 0.0, 0.10]) * s / T_B  # noqa: E731
    log = run_swing(planner, target)
    assert len(planner.lateness) > 100  # one per re-plan, never dropped
    assert all(late >= 0.0 for late in planner.lateness)
    late_events = [e for e in planner.events if e.name is EventKind.HT_PLAN_LATE]
    assert len(late_events) == sum(late > 0.0 for late in planner.lateness[2:])  # the 2 first plans are on time
    miss = np.linalg.norm(robot.bat_point(at(log, T_B)[1], planner.q_b[4]) - target(T_B))
    assert miss < 0.1
    if planner.max_lateness == 0.0:
        assert miss < 1e-6


def test_ruckig_constant_point_reaches_the_target_state(robot):
    planner = planner_for(robot, variant="ruckig")
    log = run_swing(planner, lambda s: NOMINAL)
    _, q, qd, qdd, _, _ = at(log, T_B)
    q_b = robot.hitting_posture(NOMINAL, PAPER.q2, planner.branch).q
    assert planner.max_lateness < 1e-9
    np.testing.assert_allclose(q, q_b, atol=1e-6)
    np.testing.assert_allclose(qd, planner.end_velocity, atol=1e-6)
    np.testing.assert_allclose(qdd, 0.0, atol=1e-5)


def test_designed_swing_stays_inside_the_paper_limits_with_a_margin(robot):
    planner = planner_for(robot)
    run_swing(planner, lambda s: NOMINAL)
    assert planner.violations == []
    usage = planner.checker.usage
    assert usage.torque.max() < 0.8 and usage.velocity.max() < 0.8 and usage.j23_motor < 0.8
    assert usage.velocity.max() > 0.4  # a real swing, not a crawl


def test_too_fast_plan_is_refused_by_the_torque_check(robot):
    q_s = planner_for(robot).q_s.tolist()  # the same swing in a third of the time
    planner = planner_for(robot, hit_time=0.08, max_late_start=0.0, start_posture=q_s)
    log = run_swing(planner, lambda s: NOMINAL, start=0.0)
    assert log[-1][5] is Phase.NO_SWING
    assert planner.refusal.kind in (RefusalKind.TORQUE, RefusalKind.VELOCITY)
    assert planner.refusal.amount > 0 and planner.refusal.joint in (0, 1, 2, 3, 4)
    assert planner.violations == []  # a refused plan is never executed


def test_point_beyond_the_elbows_reach_is_out_of_zone(robot):
    planner = planner_for(robot)
    log = run_swing(planner, lambda s: np.array([1.5, -0.5, 0.0]))
    assert log[-1][5] is Phase.NO_SWING
    assert planner.refusal.kind is RefusalKind.OUT_OF_ZONE and planner.refusal.joint is None
    assert planner.refusal.amount == pytest.approx(1.5 - robot.upper_arm_length * math.sin(PAPER.q2))


def test_point_beyond_the_bat_is_a_q5_refusal_with_its_amount(robot):
    planner = planner_for(robot)
    far = NOMINAL + np.array([0.0, -0.5, 0.0])
    run_swing(planner, lambda s: far)
    refusal = planner.refusal
    assert refusal.kind is RefusalKind.Q5_RANGE and refusal.joint == 5
    assert refusal.value > robot.limits.q5_max and refusal.amount == pytest.approx(refusal.value - refusal.limit)


def test_late_first_estimate_is_too_late(robot):
    planner = planner_for(robot)
    cmd = planner.tick(0.0, HitEstimate(NOMINAL, T_B - PAPER.max_late_start - 0.01))
    assert cmd.phase is Phase.NO_SWING and planner.refusal.kind is RefusalKind.TOO_LATE
    assert planner.refusal.amount == pytest.approx(0.01)


def test_unconfident_estimates_are_retried_then_refused_as_not_confident(robot):
    planner = planner_for(robot)
    log = run_swing(planner, lambda s: NOMINAL, confident=False)
    assert log[-1][5] is Phase.NO_SWING
    assert planner.refusal.kind is RefusalKind.NOT_CONFIDENT
    assert len(planner.refusals) == round(PAPER.max_late_start / TICK) + 1  # every tick of the window


def test_a_refused_start_is_retried_and_a_late_swing_ends_on_the_predicted_arrival(robot):
    """Out of the zone at first (beyond the bat), in it 5 ms later: the swing starts then, in t_b - 5 ms."""
    planner = planner_for(robot)
    far = NOMINAL + np.array([0.0, -0.5, 0.0])
    log = run_swing(planner, lambda s: far if s < 0.005 - 1e-9 else NOMINAL, start=0.0)
    assert [r.kind for r in planner.refusals] == [RefusalKind.Q5_RANGE] * 5
    assert planner.swing_start == pytest.approx(0.005)
    assert planner.duration == pytest.approx(T_B - 0.005)
    assert planner.planned_impact == pytest.approx(T_B)  # the ball's predicted arrival
    np.testing.assert_allclose(robot.bat_point(at(log, T_B)[1], planner.q_b[4]), NOMINAL, atol=1e-9)
    assert log[-1][5] is Phase.DONE and planner.refusal is None


def test_a_ball_that_never_gets_a_confident_estimate_is_not_confident(robot):
    planner = planner_for(robot)
    planner.finish(0.5)
    assert planner.phase is Phase.NO_SWING and planner.refusal.kind is RefusalKind.NOT_CONFIDENT


def test_tight_limits_refuse_the_swing_naming_joint_kind_and_size(robot):
    planner = planner_for(robot, limit_fraction=0.2)
    log = run_swing(planner, lambda s: NOMINAL)
    assert log[-1][5] is Phase.NO_SWING
    r = planner.refusal
    assert r.kind in (RefusalKind.TORQUE, RefusalKind.VELOCITY) and r.joint in (1, 2, 3, 4)
    assert abs(r.value) > r.limit > 0


@settings(max_examples=60, deadline=None)
@given(dy=st.floats(-0.3, 0.3), dz=st.floats(-0.3, 0.3))
def test_a_swing_always_starts_on_the_nominal_branch(robot, dy, dz):
    """Whatever the point, a swing the planner starts ends on the branch of its nominal hitting posture (computed
    from the posture itself), or it is refused: l^-1 never switches elbow branch to make a point reachable."""
    planner = planner_for(robot)
    point = NOMINAL + np.array([0.0, dy, dz])
    planner.tick(0.0, HitEstimate(point, T_B))
    if planner.phase is Phase.SWING:
        q_b = planner.q_b_initial
        assert robot.branch_of(q_b[:4], q_b[4]) == planner.branch
        np.testing.assert_allclose(robot.bat_point(q_b[:4], q_b[4]), point, atol=1e-9)
    else:
        assert planner.refusals[-1].kind is not RefusalKind.NOT_CONFIDENT


@pytest.mark.parametrize("start", [0.0, 0.1])
def test_violations_during_the_swing_are_recorded_with_time_joint_and_size(robot, start):
    """A hitting point that jumps 20 cm late in the swing: the quintic's q_d, a direct function of
    the estimate, jumps by more than omega_max allows in one tick (a recorded command step), at its trial time
    (the swing's start plus its swing time)."""
    planner = planner_for(robot)
    jump = lambda s: NOMINAL + (np.array([0.0, 0.0, 0.2]) if s >= 0.2 else 0.0)  # noqa: E731
    run_swing(planner, jump, start=start)
    assert planner.swing_start == pytest.approx(start)
    assert planner.violations, "expected recorded violations"
    v = planner.violations[0]
    assert start + 0.2 - 1e-9 <= v.t <= start + T_B + 1e-9 and abs(v.value) > v.limit > 0
    assert v.kind == "command_step" and v.joint in (3, 4)


def test_ruckig_answers_a_late_jump_with_recorded_lateness_not_a_violation(robot):
    """Ruckig keeps its limits when the point jumps late: it needs more time than is left, and says so."""
    planner = planner_for(robot, variant="ruckig")
    jump = lambda s: NOMINAL + (np.array([0.0, 0.0, 0.2]) if s >= 0.2 else 0.0)  # noqa: E731
    run_swing(planner, jump)
    late = [e for e in planner.events if e.name is EventKind.HT_PLAN_LATE]
    assert late and planner.max_lateness > 0.005
    assert all(v.kind != "command_step" for v in planner.violations)


def test_unreachable_new_target_keeps_the_last_good_one(robot):
    planner = planner_for(robot)
    jump = lambda s: NOMINAL if s < 0.1 else NOMINAL + np.array([0.0, -0.5, 0.0])  # noqa: E731
    log = run_swing(planner, jump)
    assert planner.kept and planner.kept[0].kind is RefusalKind.Q5_RANGE
    np.testing.assert_allclose(robot.bat_point(at(log, T_B)[1], planner.q_b[4]), NOMINAL, atol=1e-9)


def _plan_state(plan) -> tuple:
    """What a plan is, as bytes and floats: a polynomial's stack, or Ruckig's segments' durations and HT start."""
    if hasattr(plan, "polynomial"):
        return (plan.polynomial.stack.tobytes(), plan.polynomial.end_stack.tobytes(), plan.duration)
    segments = tuple((s.duration, s.requested_duration, s.independent_min_durations) for s in (plan.sw, plan.ht))
    return (*segments, plan.ht_start, plan.duration, plan.scale)


@pytest.mark.parametrize("variant", ["quintic", "septic", "ruckig"])
def test_the_plan_built_from_the_compiled_ticks_live_state_is_the_step_by_step_one(robot, variant):
    """A compiled re-plan builds no plan object; `plan` builds it from the live state when read. Read after every
    tick, it is the plan the step-by-step path built on that tick (same numbers, same evaluation); and reading it
    changes nothing: a compiled planner whose plan (and events and kept targets: a late re-plan's are built when
    read) is read every tick and one whose plan is never read mid-swing command the same swing, bit for bit, and
    record the same events and refusals, in time order."""
    reader, blind, oracle = (planner_for(robot, variant=variant) for _ in range(3))
    if variant != "ruckig":  # (Ruckig has no compiled tick: its three planners run the one path)
        oracle = step_by_step(oracle)
    point = lambda s: NOMINAL + np.array([0.0, 0.03 * s, 0.08 * s])  # noqa: E731
    grid = np.linspace(0.0, T_B, 9)
    read = 0
    for k in range(int(round((T_B + 0.1) / TICK))):
        t = k * TICK
        estimate = HitEstimate(point(t), T_B - t)
        commands = [p.tick(t, estimate) for p in (reader, blind, oracle)]
        for field in ("q", "qd", "qdd"):
            a, b, c = (getattr(cmd, field).tobytes() for cmd in commands)
            assert a == b == c
        assert reader.events is not None and reader.kept is not None  # (read: the late re-plans' built now)
        if reader.phase is Phase.SWING:
            ours, theirs = reader.plan, oracle.plan
            assert _plan_state(ours) == _plan_state(theirs)
            assert all(x.tobytes() == y.tobytes() for x, y in zip(ours.evaluate(grid), theirs.evaluate(grid),
                                                                    strict=True))
            read += 1
    assert read > 100 and reader.replans == blind.replans == oracle.replans > 100
    assert reader.events == blind.events == oracle.events and reader.lateness == blind.lateness == oracle.lateness
    assert reader.kept == blind.kept == oracle.kept
    times = [e.t for e in blind.events]
    assert times == sorted(times) and [r.t for r in blind.kept] == sorted(r.t for r in blind.kept)
    if variant == "ruckig":  # late re-plans, and the impact after them
        late = [e for e in blind.events if e.name is EventKind.HT_PLAN_LATE]
        assert late and len(late) == len(blind.kept) and blind.events[-1].name is EventKind.PLANNED_IMPACT


def test_ruckig_plans_kept_by_a_caller_stay_as_they_were_planned(robot):
    """A caller that keeps every plan of a Ruckig swing finds each as it was planned: a re-plan never writes into a
    trajectory a kept plan holds."""
    keeper, other = planner_for(robot, variant="ruckig"), planner_for(robot, variant="ruckig")
    point = lambda s: NOMINAL + np.array([0.0, 0.02 * s, 0.05 * s])  # noqa: E731
    grid = np.linspace(0.0, T_B, 7)
    kept = []
    for k in range(int(round(T_B / TICK))):
        t = k * TICK
        estimate = HitEstimate(point(t), T_B - t)
        keeper.tick(t, estimate)
        other.tick(t, estimate)
        if not kept or kept[-1][0] is not keeper.plan:
            kept.append((keeper.plan, keeper.plan.evaluate(grid)))
    assert len(kept) > 20 and other.replans == keeper.replans
    for plan, states in kept:
        assert all(a.tobytes() == b.tobytes() for a, b in zip(plan.evaluate(grid), states, strict=True))


def test_a_ruckig_re_plan_beyond_the_velocity_bound_keeps_the_plan(robot):
    """A re-plan whose target velocity is beyond the bound (the swing's c_v raised after its start) is refused: the
    plan is kept with the checks' words (HT_PLAN_KEPT), and the swing goes on to its planned impact."""
    planner = planner_for(robot, variant="ruckig")
    point = lambda s: NOMINAL + np.array([0.0, 0.0, 0.03 * s])  # noqa: E731
    planner.tick(0.0, HitEstimate(point(0.0), T_B))
    planner._request.c_v[2] = 1e3  # rad/s, far beyond J3's bound
    run_swing(planner, point, start=0.0)
    kept = [e for e in planner.events if e.name is EventKind.HT_PLAN_KEPT]
    assert kept and "exceeds" in kept[0].detail
    assert planner.events[-1].name in (EventKind.PLANNED_IMPACT, EventKind.DONE)


@pytest.mark.parametrize("variant", ["quintic", "septic"])
def test_the_compiled_swing_ticks_check_as_many_samples_as_allowed(robot, variant):
    """With the most samples a tick may check (64 of the remaining plan and the command: more rows than the check's
    first scratch), the compiled swing tick gives the Python path's commands, peaks and violations."""
    compiled = planner_for(robot, variant=variant, check_samples_per_tick=64)
    oracle = step_by_step(planner_for(robot, variant=variant, check_samples_per_tick=64))
    jump = lambda s: NOMINAL + (np.array([0.0, 0.02, 0.05]) if s >= 0.1 else 0.0)  # noqa: E731
    logs = [run_swing(p, jump) for p in (compiled, oracle)]
    assert compiled.checker.scratch.shape[0] >= 65
    for a, b in zip(*logs, strict=True):
        assert a[0] == b[0] and all(x.tobytes() == y.tobytes() for x, y in zip(a[1:4], b[1:4], strict=True))
        assert a[4:] == b[4:]
    assert compiled.violations == oracle.violations and compiled.events == oracle.events
    cu, ou = compiled.checker.usage, oracle.checker.usage
    assert cu.torque.tobytes() == ou.torque.tobytes() and cu.velocity.tobytes() == ou.velocity.tobytes()


@settings(max_examples=15, deadline=None)
@given(variant=st.sampled_from(["quintic", "septic"]), seed=st.integers(0, 2**32 - 1),
       step=st.floats(0.0, 0.01), jump_at=st.floats(0.05, 0.25), unreachable=st.booleans(),
       unconfident=st.floats(0.0, 0.3))
def test_a_polynomial_swing_s_compiled_tick_is_the_step_by_step_one(robot, variant, seed, step, jump_at, unreachable,
                                                                    unconfident):
    """The compiled polynomial tick against the step-by-step path on the same estimates: a hitting point that
    wanders (`step` m per tick), jumps out of reach (`unreachable`: a re-plan is refused, and recorded, on the
    step-by-step path) or by 20 cm (a command-step violation), and is not confident on a share `unconfident` of the
    ticks: every command, the plans, the checks' peaks and violations, the events and the refusals, bit for bit."""
    rng = np.random.default_rng(seed)
    ticks = int(round((T_B + 0.7) / TICK)) + 1
    walk = NOMINAL + np.cumsum(rng.normal(0.0, step, (ticks, 3)) * [0.0, 1.0, 1.0], axis=0)
    jump = np.array([0.0, -0.5, 0.0]) if unreachable else np.array([0.0, 0.0, 0.2])
    confident = rng.random(ticks) >= unconfident
    confident[0] = True
    compiled, oracle = planner_for(robot, variant=variant), step_by_step(planner_for(robot, variant=variant))
    assert compiled._compiled_swing
    for k in range(ticks):
        t = k * TICK
        point = walk[k] + (jump if t >= jump_at else 0.0)
        estimate = HitEstimate(point, T_B - t, bool(confident[k]))
        a, b = compiled.tick(t, estimate), oracle.tick(t, estimate)
        for x, y in ((a.q, b.q), (a.qd, b.qd), (a.qdd, b.qdd)):
            np.testing.assert_array_equal(x, y)
        assert (a.q5, a.phase) == (b.q5, b.phase)
        if a.phase is Phase.DONE:
            break
    assert compiled.replans == oracle.replans and compiled.events == oracle.events
    assert compiled.kept == oracle.kept and compiled.violations == oracle.violations
    assert [(s, p.tolist()) for s, p in compiled.hit_points] == [(s, p.tolist()) for s, p in oracle.hit_points]
    np.testing.assert_array_equal(compiled.plan.polynomial.stack, oracle.plan.polynomial.stack)
    np.testing.assert_array_equal(compiled.q_b, oracle.q_b)
    cu, ou = compiled.checker.usage, oracle.checker.usage
    for field in ("velocity", "torque", "peak_torque", "position_margin"):
        np.testing.assert_array_equal(getattr(cu, field), getattr(ou, field))
    assert cu.j23_motor == ou.j23_motor
    swing_ticks = np.arange(ticks) * TICK
    replanned_after_jump = confident & (swing_ticks >= jump_at) & (swing_ticks > 0.0) & (swing_ticks < T_B - 1e-9)
    if unreachable and replanned_after_jump.any():  # a confident estimate out of reach before the impact
        assert oracle.kept  # the refused re-plans took the step-by-step path, and were recorded there


def test_a_generator_that_does_not_declare_its_compiled_tick_is_refused(robot, monkeypatch):
    """The generator seam: a generator says whether it has a compiled tick ('polynomial') or none (None: the
    step-by-step path); one that says nothing is refused when the planner is built, naming the attribute, rather
    than silently taking a path."""
    from batbot.core.planning import planner as planner_module

    class Undeclared:
        name = "new"
        lateness: list = []

    monkeypatch.setattr(planner_module, "make_generator", lambda *args: Undeclared())
    with pytest.raises(TypeError, match="Undeclared must declare its compiled tick as `compiled_tick`"):
        planner_for(robot)
    monkeypatch.setattr(Undeclared, "compiled_tick", "fast", raising=False)
    with pytest.raises(TypeError, match="got 'fast'"):
        planner_for(robot)


@pytest.mark.parametrize("mode", ["hybrid", "ht"])
def test_a_re_plan_whose_shift_is_not_finite_is_refused_as_the_step_by_step_path_refuses_it(robot, mode):
    """A confident estimate whose point is not finite has a posture of NaNs (l^-1 compares nothing), so its shift is
    not finite: the compiled tick refuses the re-plan and keeps the plan (NO_TRAJECTORY, HT_PLAN_KEPT, in
    Polynomial.retarget's words), as the step-by-step oracle does, and the swing goes on bit for bit."""
    nan_at = 0.1  # s of swing time: one tick's point is NaN
    point = lambda s: np.full(3, np.nan) if abs(s - nan_at) < TICK / 2 else NOMINAL + [0.0, 0.02 * s, 0.03 * s]  # noqa: E731
    compiled = planner_for(robot, mode=mode)
    oracle = step_by_step(planner_for(robot, mode=mode))
    logs = [run_swing(p, point) for p in (compiled, oracle)]
    for a, b in zip(*logs, strict=True):
        assert a[0] == b[0] and all(x.tobytes() == y.tobytes() for x, y in zip(a[1:4], b[1:4], strict=True))
    kept = [e for e in compiled.events if e.name is EventKind.HT_PLAN_KEPT]
    assert len(kept) == 1 and kept[0].detail.startswith("shift must be 4 finite values")
    assert abs(kept[0].t - nan_at) < TICK / 2
    assert compiled.events == oracle.events and compiled.kept == oracle.kept
    assert [r.kind for r in compiled.kept] == [RefusalKind.NO_TRAJECTORY]
