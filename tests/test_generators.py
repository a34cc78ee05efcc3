"""The trajectory generators on equal terms: the septic's jerk continuity, Ruckig at its lowest feasible bounds."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from batbot.core.config import load_config
from batbot.core.errors import TrajectoryError
from batbot.core.planning.generators import HT, TICK, JerkLimitedGenerator, SwingRequest
from batbot.core.planning.planner import HitEstimate, HybridPlanner, Phase
from batbot.core.planning.polynomials import _END_SOLVE, Septic, septic_coefficients

PAPER = load_config().planner
NOMINAL = np.array(PAPER.nominal_hit_point)
T_B = PAPER.hit_time
values = st.floats(-3.0, 3.0, allow_nan=False)


@settings(max_examples=150, deadline=None)
@given(st.lists(values, min_size=8, max_size=8), st.floats(0.05, 1.0))
def test_the_septic_meets_its_eight_boundary_values_and_a_linear_solve(b, tb):
    q0, v0, a0, j0, qb, vb, ab, jb = b
    k = septic_coefficients(q0, v0, a0, j0, qb, vb, ab, jb, tb)[:, 0]
    p = np.arange(8)
    rows = []
    for t in (0.0, tb):
        for d in range(4):
            rows.append([np.prod(np.arange(i - d + 1, i + 1)) * t ** (i - d) if i >= d else 0.0 for i in p])
    k_ref = np.linalg.solve(np.array(rows, float), np.array([q0, v0, a0, j0, qb, vb, ab, jb]))
    np.testing.assert_allclose(k, k_ref, rtol=1e-9, atol=1e-9 * (np.abs(k_ref).max() + 1))
    septic = Septic(k[:, None], tb)
    for t, (q, v, a, j) in ((0.0, (q0, v0, a0, j0)), (tb, (qb, vb, ab, jb))):
        got_q, got_v, got_a = septic.evaluate(t)
        scale = 1e-8 * (1 + np.abs(k).max() * max(1.0, tb) ** 7 / tb**3)
        np.testing.assert_allclose([got_q[0], got_v[0], got_a[0], septic.jerk(t)[0]], [q, v, a, j], atol=scale)


def test_the_septic_end_basis_is_the_septic_smooth_step():
    np.testing.assert_allclose(_END_SOLVE[:, 0], [35.0, -84.0, 70.0, -20.0], atol=1e-9)


def test_moving_the_septics_end_is_a_rank_one_update():
    a = Septic.from_boundary([0.0, 1.0], 0.0, 0.0, 0.0, [1.0, 2.0], [3.0, -2.0], 0.0, 0.0, 0.23)
    b = Septic.from_boundary([0.0, 1.0], 0.0, 0.0, 0.0, [1.05, 1.9], [3.0, -2.0], 0.0, 0.0, 0.23)
    moved = a.retarget(np.array([0.05, -0.1]))
    np.testing.assert_allclose(moved.coeffs, b.coeffs, rtol=1e-12, atol=1e-12)


LEAD = 10  # ticks of waiting before the swing starts


def swing(robot, variant, move=(0.0, 0.0, 0.0), **changes):
    """A swing that starts at tick LEAD toward NOMINAL (moving by `move` during it); the commands of every tick."""
    planner = HybridPlanner(robot, PAPER.model_copy(update={"variant": variant, **changes}))
    log = []
    for k in range(LEAD + int(round((T_B + 0.05) / TICK)) + 1):
        s = (k - LEAD) * TICK
        point = NOMINAL + np.array(move) * min(max(s, 0.0), T_B) / T_B
        cmd = planner.tick(k * TICK, HitEstimate(point, T_B - s))
        log.append((k * TICK, cmd.q.copy(), cmd.qd.copy(), cmd.qdd.copy()))
    return planner, log


def torque_rate_jump(robot, log, k):
    """max_j |tau(k+1) - 2 tau(k) + tau(k-1)| / dt of eq. 17 on the command, the trial's metric."""
    tau = [robot.inverse_dynamics(*log[i][1:]) for i in (k - 1, k, k + 1)]
    return float(np.max(np.abs(tau[2] - 2 * tau[1] + tau[0]))) / TICK


def test_the_septic_swing_has_no_jerk_step_at_swing_start_and_impact(robot):
    """The paper's section 4.1: the quintic's torque is not smooth at swing start and at impact; the septic's is.
    The command's jerk is zero at both instants (the follow-through starts with the swing's end jerk), and the
    torque-rate step across each is a small fraction of the quintic's."""
    septic, s_log = swing(robot, "septic")
    quintic, q_log = swing(robot, "quintic")
    np.testing.assert_allclose(septic.first_plan.jerk(0.0), 0.0, atol=1e-9)
    np.testing.assert_allclose(septic.plan.jerk(T_B), 0.0, atol=1e-6)
    assert septic._follow.jerk(0.0) == pytest.approx(septic.plan.jerk(T_B), abs=1e-6)
    for k in (LEAD, LEAD + int(round(T_B / TICK))):  # swing start, planned impact
        assert torque_rate_jump(robot, q_log, k) > 200.0  # N m/s: the quintic's step is real
        assert torque_rate_jump(robot, s_log, k) < 0.1 * torque_rate_jump(robot, q_log, k)
    assert septic.phase is Phase.FOLLOW_THROUGH and septic.violations == []


def test_ruckig_aims_at_the_same_terminal_state_at_its_lowest_on_time_bounds(robot):
    planner, log = swing(robot, "ruckig")
    q, qd, qdd = log[LEAD + int(round(T_B / TICK))][1:]
    np.testing.assert_allclose(q, planner.q_b[:4], atol=1e-6)
    np.testing.assert_allclose(qd, planner.end_velocity, atol=1e-6)  # the polynomials' c_v
    np.testing.assert_allclose(qdd, 0.0, atol=1e-5)
    scale = planner.first_plan.scale
    assert 0.0 < scale < 1.0
    # independently of the bisection: on time at the scale found, late just below it
    gen = JerkLimitedGenerator(robot.limits)
    request = SwingRequest(planner.q_s, planner.q_b_initial[:4], planner.end_velocity, planner.end_acceleration, T_B)
    assert gen._on_time(scale, request)
    assert not gen._on_time(scale * (1 - 3 * JerkLimitedGenerator.SCALE_TOLERANCE), request)


def test_full_bounds_stay_available_and_are_jerkier(robot):
    lowest, low_log = swing(robot, "ruckig")
    full, full_log = swing(robot, "ruckig", ruckig_bounds="full")
    assert full.first_plan.scale == 1.0
    jerk = [np.sqrt(np.mean(np.diff([r[3] for r in log[LEAD: LEAD + int(T_B / TICK)]], axis=0) ** 2)) / TICK
            for log in (low_log, full_log)]
    assert jerk[0] < 0.5 * jerk[1]


def test_a_late_ruckig_re_plan_is_not_taken(robot):
    """Near the end of a swing at the lowest bounds a moved target has no on-time plan: the planner keeps the
    on-time plan to the previous target (recorded), instead of a plan that ends far after the impact."""
    planner, log = swing(robot, "ruckig", move=(0.0, 0.0, 0.02))
    assert planner.kept and all(k.kind == "no_trajectory" for k in planner.kept)
    assert planner.max_lateness > 0.01  # the lateness of the plans not taken is kept, not hidden
    assert planner.plan.lateness <= TICK
    q_tb = log[LEAD + int(round(T_B / TICK))][1]
    assert np.linalg.norm(robot.bat_point(q_tb, planner.q_b[4]) - (NOMINAL + [0.0, 0.0, 0.02])) < 0.02


def _bisected_with_whole_plans(gen: JerkLimitedGenerator, r: SwingRequest) -> float | None:
    """`lowest_scale`'s bisection on `_on_time` (the whole SW and HT plans at every step): the reference."""
    if not gen._on_time(1.0, r):
        return None
    lo, hi = gen.SCALE_MIN, 1.0
    if gen._on_time(lo, r):
        return lo
    while hi - lo > gen.SCALE_TOLERANCE * hi:
        mid = np.sqrt(lo * hi)
        lo, hi = (lo, mid) if gen._on_time(mid, r) else (mid, hi)
    return hi


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=16, max_size=16), st.floats(0.1, 0.6),
       st.lists(st.floats(-3.0, 0.0), min_size=4, max_size=4))
def test_the_bisection_probe_decides_as_the_whole_plans_do(robot, u, duration, log_scales):
    """The bisection's probe (inputs checked once, Ruckig's duration only) says on time exactly when the whole plans
    do, at any scale, for any request (targets beyond a bound or Ruckig failures included), so the lowest scale is
    the one the whole plans bisect to."""
    lim = robot.limits
    q_min, q_max = np.asarray(lim.position_min), np.asarray(lim.position_max)
    x = np.asarray(u).reshape(4, 4)
    q_s = q_min + (q_max - q_min) * (x[0] + 1) / 2
    q_b = np.clip(q_s + 0.4 * x[1], q_min, q_max)  # rad: near enough to be on time at some scales
    c_v = 1.2 * x[2] * np.asarray(lim.velocity_max)  # beyond the bound for |x| > 1 / 1.2: refused at every scale
    c_a = 0.05 * x[3] * np.asarray(lim.acceleration_max)  # beyond the lower scales' bound: refused there
    r = SwingRequest(q_s, q_b, c_v, c_a, duration)
    gen = JerkLimitedGenerator(lim)
    probe = gen._probe_inputs(r)
    for scale in (1.0, *(10.0 ** s for s in log_scales)):
        expected = gen._on_time(scale, r)
        assert (probe is not None and gen._probe_on_time(scale, *probe)) == expected
    assert gen.lowest_scale(r) == _bisected_with_whole_plans(JerkLimitedGenerator(lim), r)


def _ht_from_arrays(gen: JerkLimitedGenerator, plan, s: float, new_ht: np.ndarray, r: SwingRequest):
    """A re-planned HT segment as `_segment` plans it from the evaluated start state (arrays): the reference of
    `retarget`'s path through float lists."""
    start = max(s - TICK, 0.0)
    q0, v0, a0 = plan.ht.evaluate(start - plan.ht_start)
    return gen._segment(plan.planners["ht"], q0, v0, a0, new_ht, r.c_v[HT], r.c_a[HT], plan.duration - start,
                        keep=False)


@settings(max_examples=60, deadline=None)
@given(st.floats(0.0, T_B), st.lists(st.floats(-0.2, 0.2), min_size=2, max_size=2), st.floats(-8.0, 8.0))
def test_the_ruckig_re_plan_from_lists_is_the_plan_from_arrays(robot, s, offset, speed):
    """`retarget` passes the start state to Ruckig as the lists Ruckig gave it: the same HT segment, bit for bit, as
    the arrays' path plans (or the same refusal, for a target velocity beyond the bound)."""
    planner, _ = swing(robot, "ruckig")
    gen, plan, request = planner.generator, planner.first_plan, planner._request
    request = SwingRequest(request.q_s, request.q_b, request.c_v + np.array([0.0, 0.0, speed, 0.0]), request.c_a,
                           request.duration)
    new_ht = plan.evaluate(plan.duration)[0][HT] + np.asarray(offset)
    try:
        want = _ht_from_arrays(gen, plan, s, new_ht, request)
    except TrajectoryError as exc:
        with pytest.raises(TrajectoryError) as got:
            gen.retarget(plan, s, request.q_b, new_ht, request)
        assert str(got.value) == str(exc)
        return
    got = gen.retarget(plan, s, request.q_b, new_ht, request).ht
    assert (got.duration, got.requested_duration, got.independent_min_durations) == (
        want.duration, want.requested_duration, want.independent_min_durations)
    times = np.linspace(-0.01, got.duration + 0.01, 23)
    for a, b in zip(got.evaluate(times), want.evaluate(times), strict=True):
        np.testing.assert_array_equal(a, b)
    assert gen.retarget(plan, s, request.q_b, request.q_b[HT].copy(), request) is plan  # the same target: kept


@pytest.mark.parametrize("variant", ["quintic", "septic"])
def test_a_polynomial_retarget_of_every_joint_is_the_plan_built_from_scratch(variant):
    """Mode "ht": eq. 11 (and the septic's) is linear in q_b, so moving q1, q3, q4 is a rank-one update: the plan
    equals the one built from scratch to the moved q_b, and q2 stays where it was asked to be held."""
    from planner_reference import SteppedPolynomialGenerator

    generator = SteppedPolynomialGenerator(variant)  # (the compiled tick's oracle: its re-plan as plan objects)
    q_s, q_b = np.array([-1.2, 1.35, -1.3, 1.6]), np.array([-0.9, 1.35, -0.9, 0.9])
    c_v, c_a = np.array([1.5, 0.0, -1.0, 1.5]), np.array([1.5, 0.0, -2.0, 2.5])
    request = SwingRequest(q_s, q_b, c_v, c_a, T_B)
    plan, refusal = generator.start(request, lambda plan: [], 0.0)
    new_q = q_b + np.array([0.07, 0.3, -0.04, 0.05])  # (a q2 shift is ignored: q2 is held)
    moved = generator.retarget_all(plan, 0.1, q_b, new_q, request)
    held = new_q.copy()
    held[1] = q_b[1]
    fresh, _ = generator.start(SwingRequest(q_s, held, c_v, c_a, T_B), lambda plan: [], 0.0)
    np.testing.assert_allclose(moved.polynomial.coeffs, fresh.polynomial.coeffs, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(moved.evaluate(T_B)[0], held, atol=1e-12)
    assert refusal is None


def test_a_ruckig_retarget_of_every_joint_re_plans_both_segments_from_the_previous_tick(robot):
    """Mode "ht": new SW and HT segments from the plan's state a tick before, both starting then, to the moved q_b
    with the swing's c_v, c_a, on time; the plan before them is continuous with them at their start."""
    planner = HybridPlanner(robot, PAPER.model_copy(update={"variant": "ruckig", "ruckig_bounds": "full"}))
    planner.tick(0.0, HitEstimate(NOMINAL, T_B))
    plan, request, q_b = planner.plan, planner._request, planner.q_b[:4].copy()
    generator = planner.generator
    new_q = q_b + np.array([0.03, 0.0, -0.02, 0.02])
    s = 0.05
    moved = generator.retarget_all(plan, s, q_b, new_q, request)
    assert moved.sw_start == moved.ht_start == pytest.approx(s - TICK)
    assert moved.lateness <= 1e-6 and generator.lateness[-2:] == [moved.sw.lateness, moved.ht.lateness]
    for a, b in zip(moved.evaluate(s - TICK), plan.evaluate(s - TICK), strict=True):
        np.testing.assert_allclose(a, b, atol=1e-9)
    q, qd, qdd = moved.evaluate(T_B)
    np.testing.assert_allclose(q, new_q, atol=1e-8)
    np.testing.assert_allclose(qd, request.c_v, atol=1e-8)
    np.testing.assert_allclose(qdd, request.c_a, atol=1e-6)
    times = np.linspace(0.0, T_B, 11)
    side = moved.evaluate(times)
    for k, t in enumerate(times):  # the array path (the check's) is the scalar one
        for a, b in zip(side, moved.evaluate(float(t)), strict=True):
            np.testing.assert_allclose(a[k], b, atol=1e-12)
    assert generator.retarget_all(plan, s, q_b, q_b.copy(), request) is plan  # the same target: the plan kept
