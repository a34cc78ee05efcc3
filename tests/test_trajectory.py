"""Tests of core/planning/polynomials.py and jerk_limited.py against independent facts: boundary conditions, a
linear solve of the same boundary-value problem, finite differences, exact known cases, and the kinematic limits."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from batbot.core.errors import TrajectoryError
from batbot.core.planning.jerk_limited import JerkLimited, plan_jerk_limited
from batbot.core.planning.polynomials import Quintic, quintic_coefficients

EPS = np.finfo(float).eps
TINY = 1e-280  # absolute floor for error bounds that would underflow with tiny inputs
FAST = settings(max_examples=60, deadline=None)


def _floats(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False, allow_subnormal=False)


def _vec(n: int, lo: float, hi: float) -> st.SearchStrategy[np.ndarray]:
    return st.lists(_floats(lo, hi), min_size=n, max_size=n).map(np.array)


@st.composite
def quintic_inputs(draw):
    n = draw(st.integers(1, 5))
    return dict(
        q0=draw(_vec(n, -3.0, 3.0)),  # rad
        v0=draw(_vec(n, -10.0, 10.0)),  # rad/s
        a0=draw(_vec(n, -100.0, 100.0)),  # rad/s^2
        qb=draw(_vec(n, -3.0, 3.0)),
        cv=draw(_vec(n, -10.0, 10.0)),
        ca=draw(_vec(n, -100.0, 100.0)),
        tb=draw(_floats(0.05, 1.0)),  # s
    )


def _abs_poly(c: np.ndarray, t: float) -> np.ndarray:
    """sum_i |c_i| t^i per joint: the scale of Horner's rounding error at 0 <= t."""
    return (np.abs(c) * t ** np.arange(c.shape[0])[:, None]).sum(axis=0)


def _derivative(c: np.ndarray) -> np.ndarray:
    return c[1:] * np.arange(1.0, c.shape[0])[:, None]


# ----------------------------------------------------------------------------------------------------
# Quintic
# ----------------------------------------------------------------------------------------------------


@FAST
@given(quintic_inputs())
def test_quintic_meets_all_six_boundary_conditions(inp):
    traj = Quintic.from_boundary(**inp)
    tb = inp["tb"]
    q, qd, qdd = traj.evaluate(0.0)
    np.testing.assert_allclose(q, inp["q0"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(qd, inp["v0"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(qdd, inp["a0"], rtol=0, atol=1e-12)
    # At tb the terms k_i tb^i are large for small tb and cancel; the tolerance is 1e-9 plus Horner's
    # rounding bound (a few eps times sum_i |k_i| tb^i), which only matters for the acceleration.
    c0 = traj.coeffs
    c1 = _derivative(c0)
    c2 = _derivative(c1)
    q, qd, qdd = traj.evaluate(tb)
    for got, want, c in ((q, inp["qb"], c0), (qd, inp["cv"], c1), (qdd, inp["ca"], c2)):
        tol = 1e-9 + 32 * EPS * _abs_poly(c, tb)
        assert np.all(np.abs(got - want) <= tol), (got, want, tol)


@FAST
@given(quintic_inputs())
def test_quintic_coefficients_match_a_linear_solve_of_the_boundary_problem(inp):
    """Independent of eq. 11: solve the 6x6 system A k = b for each joint."""
    tb = inp["tb"]
    k = quintic_coefficients(**inp)
    p = np.arange(6)
    row_q = tb**p
    row_v = np.r_[0.0, p[1:] * tb ** (p[1:] - 1)]
    row_a = np.r_[0.0, 0.0, p[2:] * (p[2:] - 1) * tb ** (p[2:] - 2)]
    a = np.array([[1, 0, 0, 0, 0, 0], [0, 1, 0, 0, 0, 0], [0, 0, 2, 0, 0, 0], row_q, row_v, row_a], float)
    b = np.stack([inp["q0"], inp["v0"], inp["a0"], inp["qb"], inp["cv"], inp["ca"]])
    k_ref = np.linalg.solve(a, b)
    scale = np.abs(k_ref).max(axis=0) + 1.0
    assert np.all(np.abs(k - k_ref) <= 1e-9 * scale), (k, k_ref)


@FAST
@given(quintic_inputs())
def test_quintic_derivatives_match_central_differences_of_q(inp):
    traj = Quintic.from_boundary(**inp)
    tb = inp["tb"]
    c0 = traj.coeffs
    c3 = _derivative(_derivative(_derivative(c0)))
    c4 = _derivative(c3)
    s0 = _abs_poly(c0, tb)  # bounds |q| and its rounding scale on [0, tb]
    s3 = _abs_poly(c3, tb)  # bounds |q'''| on [0, tb]
    s4 = _abs_poly(c4, tb)  # bounds |q''''| on [0, tb]
    t = np.linspace(0.1 * tb, 0.9 * tb, 9)

    h = 1e-4 * tb
    qd_fd = (traj.evaluate(t + h)[0] - traj.evaluate(t - h)[0]) / (2 * h)
    tol1 = TINY + 10 * (h**2 / 6 * s3 + 8 * EPS * s0 / h)  # truncation + rounding, x10 margin
    assert np.all(np.abs(qd_fd - traj.evaluate(t)[1]) <= tol1)

    h = 1e-3 * tb
    q_m, q_0, q_p = traj.evaluate(t - h)[0], traj.evaluate(t)[0], traj.evaluate(t + h)[0]
    qdd_fd = (q_p - 2 * q_0 + q_m) / h**2
    tol2 = TINY + 10 * (h**2 / 12 * s4 + 16 * EPS * s0 / h**2)
    assert np.all(np.abs(qdd_fd - traj.evaluate(t)[2]) <= tol2)

    h = 1e-4 * tb
    jerk_fd = (traj.evaluate(t + h)[2] - traj.evaluate(t - h)[2]) / (2 * h)
    s2 = _abs_poly(_derivative(_derivative(c0)), tb)
    s5 = _abs_poly(_derivative(c4), tb)
    tol3 = TINY + 10 * (h**2 / 6 * s5 + 8 * EPS * s2 / h)
    assert np.all(np.abs(jerk_fd - traj.jerk(t)) <= tol3)


@FAST
@given(n=st.integers(1, 5), c=_floats(-20.0, 20.0), tb=_floats(0.05, 1.0))
def test_quintic_constant_velocity_is_a_straight_line(n, c, tb):
    cs = np.full(n, c)
    traj = Quintic.from_boundary(0.0, cs, 0.0, cs * tb, cs, 0.0, tb)
    t = np.linspace(0.0, tb, 11)
    q, qd, qdd = traj.evaluate(t)
    tol = 1e-12 * (abs(c) + 1.0)
    np.testing.assert_allclose(q, np.outer(t, cs), rtol=0, atol=tol)
    np.testing.assert_allclose(qd, np.broadcast_to(cs, qd.shape), rtol=0, atol=tol / tb)
    np.testing.assert_allclose(qdd, 0.0, rtol=0, atol=tol / tb**2)


def test_quintic_constant_velocity_is_exact_with_dyadic_numbers():
    c, tb = 1.5, 0.25  # every product and quotient below is exact in binary floating point
    k = quintic_coefficients(0.0, c, 0.0, c * tb, c, 0.0, tb)
    np.testing.assert_array_equal(k[:, 0], [0.0, c, 0.0, 0.0, 0.0, 0.0])
    q, qd, qdd = Quintic(k, tb).evaluate(np.array([0.0, 0.125, 0.25]))
    np.testing.assert_array_equal(q[:, 0], [0.0, 0.1875, 0.375])
    np.testing.assert_array_equal(qd[:, 0], c)
    np.testing.assert_array_equal(qdd[:, 0], 0.0)


def test_quintic_shapes_broadcasting_and_scalar_path():
    traj = Quintic.from_boundary([0.0, 1.0, 2.0], 0.5, 0.0, 1.0, [0.0, 0.1, 0.2], 0.0, 0.4)
    assert traj.coeffs.shape == (6, 3) and traj.n == 3 and traj.duration == 0.4
    for out in traj.evaluate(0.1):
        assert out.shape == (3,)
    assert traj.jerk(0.1).shape == (3,)
    t = np.array([0.0, 0.1, 0.3])
    arrays = traj.evaluate(t)
    for i, ti in enumerate(t):
        for whole, one in zip(arrays, traj.evaluate(ti), strict=True):
            np.testing.assert_allclose(whole[i], one, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(traj.jerk(t)[1], traj.jerk(0.1), rtol=1e-14, atol=1e-12)
    assert traj.evaluate([0.2])[0].shape == (1, 3)
    assert Quintic.from_boundary(0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0).coeffs.shape == (6, 1)
    with pytest.raises(ValueError):
        traj.coeffs[0, 0] = 5.0  # read-only


@pytest.mark.parametrize("tb", [0.0, -0.1, float("nan"), float("inf")])
def test_quintic_rejects_a_non_positive_duration(tb):
    with pytest.raises(ValueError, match="tb"):
        quintic_coefficients(0.0, 0.0, 0.0, 1.0, 0.0, 0.0, tb)


def test_quintic_rejects_shapes_that_do_not_broadcast():
    with pytest.raises(ValueError, match="broadcast"):
        quintic_coefficients([0.0, 1.0], 0.0, 0.0, [1.0, 2.0, 3.0], 0.0, 0.0, 0.5)
    with pytest.raises(ValueError, match="shape"):
        Quintic(np.zeros((5, 2)), 0.5)


# ----------------------------------------------------------------------------------------------------
# Ruckig
# ----------------------------------------------------------------------------------------------------


def _feasible_velocity(frac: float, acc: float, j_max: float, v_max: float) -> float:
    """A velocity v with |v| <= v_max and |v + acc |acc| / (2 j_max)| <= v_max, from frac in [-1, 1]."""
    s = acc * abs(acc) / (2.0 * j_max)  # rad/s still gained while the acceleration is ramped to zero
    return -s / 2.0 + frac * (v_max - abs(s) / 2.0)


@st.composite
def ruckig_inputs(draw):
    """Feasible inputs: current state not bound to cross the limits, target inside what ruckig accepts."""
    n = draw(st.integers(1, 5))
    v_max = draw(_vec(n, 0.5, 10.0))  # rad/s
    j_max = draw(_vec(n, 20.0, 5000.0))  # rad/s^3
    # a_max <= sqrt(j_max v_max) keeps a_max^2 / (2 j_max) <= v_max / 2, so a feasible state exists
    a_max = draw(_vec(n, 0.1, 1.0)) * np.sqrt(j_max * v_max)  # rad/s^2
    a0 = draw(_vec(n, -0.95, 0.95)) * a_max
    ab = draw(_vec(n, -0.95, 0.95)) * a_max
    fv0 = draw(_vec(n, -0.95, 0.95))
    fvb = draw(_vec(n, -0.95, 0.95))
    v0 = np.array([_feasible_velocity(f, a, j, v) for f, a, j, v in zip(fv0, a0, j_max, v_max, strict=True)])
    # ruckig checks the velocity the target was arrived from, vb - ab |ab| / (2 j_max): flip the sign
    vb = np.array([_feasible_velocity(f, -a, j, v) for f, a, j, v in zip(fvb, ab, j_max, v_max, strict=True)])
    q0 = draw(_vec(n, -2.0, 2.0))
    qb = draw(_vec(n, -2.0, 2.0))
    # Hypothesis finds the constant-acceleration arc (qb = q0, ab = a0, vb = -v0) on which ruckig 0.19
    # crashes; plan_jerk_limited refuses it (tested below), so it is no feasible input here.
    assume(not _is_mirror_arc(q0, v0, a0, qb, vb, ab))
    return dict(
        q0=q0,
        v0=v0,
        a0=a0,
        qb=qb,
        vb=vb,
        ab=ab,
        v_max=v_max,
        a_max=a_max,
        j_max=j_max,
        min_duration=draw(_floats(0.0, 1.0)),
    )


def _is_mirror_arc(q0, v0, a0, qb, vb, ab) -> bool:
    """Some joint is one constant-acceleration arc: back to q0 with the velocity reversed, a unchanged."""
    q0, v0, a0, qb, vb, ab = (np.asarray(x, dtype=float) for x in (q0, v0, a0, qb, vb, ab))
    tol = 1e-12  # looser than the module's 1e-13, so no example lands in between
    arc = (np.abs(qb - q0) <= tol * np.maximum(np.abs(q0), 1.0)) & (np.abs(ab - a0) <= tol * np.abs(a0))
    arc &= (np.abs(vb + v0) <= tol * np.abs(v0)) & (a0 * v0 < 0)
    return bool(np.any(arc))


def _samples_1khz(seg: JerkLimited) -> np.ndarray:
    return np.r_[np.arange(0.0, seg.duration, 1e-3), seg.duration]


def _assert_within_limits(seg: JerkLimited, inp: dict) -> None:
    t = _samples_1khz(seg)
    _, qd, qdd = seg.evaluate(t)
    assert np.all(np.abs(qd) <= inp["v_max"] + 1e-9)
    assert np.all(np.abs(qdd) <= inp["a_max"] + 1e-9)
    assert np.all(np.abs(seg.jerk(t)) <= inp["j_max"] * (1 + 1e-12))


def _assert_ends_at_target(seg: JerkLimited, inp: dict) -> None:
    q, qd, qdd = seg.evaluate(seg.duration)
    np.testing.assert_allclose(q, np.broadcast_to(inp["qb"], q.shape), rtol=0, atol=1e-8)
    np.testing.assert_allclose(qd, np.broadcast_to(inp["vb"], q.shape), rtol=0, atol=1e-8)
    np.testing.assert_allclose(qdd, np.broadcast_to(inp["ab"], q.shape), rtol=0, atol=1e-8)


@FAST
@given(ruckig_inputs())
def test_ruckig_respects_limits_reaches_the_target_and_reports_lateness(inp):
    seg = plan_jerk_limited(**inp)
    assert seg.n == len(inp["q0"])
    assert seg.requested_duration == inp["min_duration"]
    assert seg.duration >= inp["min_duration"] - 1e-9
    assert seg.duration >= max(seg.independent_min_durations) - 1e-9
    assert seg.lateness >= 0.0
    assert seg.lateness == pytest.approx(max(seg.duration - inp["min_duration"], 0.0), abs=1e-15)
    _assert_within_limits(seg, inp)
    _assert_ends_at_target(seg, inp)
    q, _, _ = seg.evaluate(0.0)
    np.testing.assert_allclose(q, inp["q0"], rtol=0, atol=1e-12)


@FAST
@given(ruckig_inputs())
def test_ruckig_jerk_is_the_derivative_of_its_acceleration(inp):
    """The exact jerk read from the profile agrees with d(qdd)/dt away from jerk switches."""
    seg = plan_jerk_limited(**inp)
    h = 1e-6
    t = np.linspace(0.0, seg.duration, 200)[1:-1]
    j_m, j_0, j_p = seg.jerk(t - h), seg.jerk(t), seg.jerk(t + h)
    smooth = (j_m == j_0) & (j_p == j_0)  # no switch within [t - h, t + h]: qdd is linear there
    fd = (seg.evaluate(t + h)[2] - seg.evaluate(t - h)[2]) / (2 * h)
    # only rounding remains: qdd = a_k + j (t - t_k), so its error is a few eps (a_max + j_max t)
    tol = 16 * EPS * (inp["a_max"] + inp["j_max"] * (seg.duration + 1.0)) / h
    assert np.all((np.abs(fd - j_0) <= tol)[smooth])
    if seg.duration > 0.01:  # shorter ones have every sample near a switch
        assert smooth.mean() > 0.5


@FAST
@given(ruckig_inputs())
def test_ruckig_uses_a_generous_minimum_duration_exactly(inp):
    """With the target at rest (vb = ab = 0) ruckig has no blocked interval: it meets any duration
    above the time-optimal one."""
    inp = dict(inp, vb=0.0, ab=0.0, min_duration=0.0)
    fastest = plan_jerk_limited(**inp)
    generous = 1.5 * fastest.duration + 0.1
    seg = plan_jerk_limited(**dict(inp, min_duration=generous))
    assert seg.duration == pytest.approx(generous, abs=1e-9)
    assert seg.lateness == pytest.approx(0.0, abs=1e-9)
    _assert_within_limits(seg, inp)
    _assert_ends_at_target(seg, inp)


def test_ruckig_too_short_a_duration_with_tight_limits_is_late():
    inp = dict(
        q0=[0.0, 0.0], v0=0.0, a0=0.0, qb=[1.0, -0.5], vb=0.0, ab=0.0, v_max=1.0, a_max=2.0, j_max=10.0
    )
    seg = plan_jerk_limited(**inp, min_duration=0.2)
    assert seg.requested_duration == 0.2
    assert seg.duration > 1.0  # 1 rad at <= 1 rad/s takes more than 1 s
    assert seg.lateness == pytest.approx(seg.duration - 0.2)
    assert seg.duration == pytest.approx(max(seg.independent_min_durations))
    _assert_within_limits(seg, inp)
    _assert_ends_at_target(seg, inp)


def test_ruckig_blocked_interval_is_late():
    """1 rad/s in and out over 0.1 rad takes 0.097 s time-optimally, but 0.25 s is blocked: ruckig
    returns the end of the blocked interval."""
    inp = dict(q0=0.0, v0=1.0, a0=0.0, qb=0.1, vb=1.0, ab=0.0, v_max=2.0, a_max=10.0, j_max=100.0)
    seg = plan_jerk_limited(**inp, min_duration=0.25)
    assert max(seg.independent_min_durations) < 0.25
    assert seg.lateness > 0.2
    _assert_within_limits(seg, inp)
    _assert_ends_at_target(seg, inp)


def test_ruckig_clamps_time_and_holds_the_final_state():
    inp = dict(q0=0.0, v0=0.0, a0=0.0, qb=1.0, vb=0.5, ab=0.0, v_max=2.0, a_max=5.0, j_max=50.0)
    seg = plan_jerk_limited(**inp, min_duration=1.0)
    for got, want in zip(seg.evaluate(seg.duration + 1.0), seg.evaluate(seg.duration), strict=True):
        np.testing.assert_array_equal(got, want)
    for got, want in zip(seg.evaluate(-1.0), seg.evaluate(0.0), strict=True):
        np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(seg.jerk(seg.duration + 1.0), seg.jerk(seg.duration))
    assert seg.jerk(seg.duration).tolist() == [0.0]
    t = np.array([-1.0, 0.3, seg.duration + 1.0])
    q, qd, qdd = seg.evaluate(t)
    assert q.shape == qd.shape == qdd.shape == seg.jerk(t).shape == (3, 1)
    np.testing.assert_array_equal(q[1], seg.evaluate(0.3)[0])


def test_ruckig_brake_segment_when_starting_above_the_velocity_limit():
    """A current velocity above v_max is accepted: ruckig brakes at full jerk first (exact jerk shown)."""
    seg = plan_jerk_limited(0.0, 3.0, 0.0, 1.0, 0.0, 0.0, 2.0, 5.0, 50.0, 0.0)
    assert seg.jerk(0.0).tolist() == [-50.0]
    _, qd, _ = seg.evaluate(_samples_1khz(seg))
    assert qd[0, 0] == 3.0 and np.all(np.abs(qd[qd[:, 0] <= 2.0]) <= 2.0 + 1e-9)


@pytest.mark.parametrize(
    ("change", "match"),
    [
        (dict(vb=2.5), r"target velocity vb\[0\] = 2.5 rad/s exceeds v_max\[0\] = 2.0"),
        (dict(vb=[0.0, -2.5]), r"vb\[1\] = -2.5"),
        (dict(ab=6.0), r"target acceleration ab\[0\] = 6.0 rad/s\^2 exceeds a_max\[0\] = 5.0"),
        (dict(vb=1.9, ab=-4.9), r"ruckig rejected the input: .*inevitably .*velocity 2.14"),
        (dict(j_max=0.0), r"j_max\[0\] must be > 0"),
        (dict(q0=float("nan")), r"q0\[0\] must be finite"),
        (dict(min_duration=-1.0), r"min_duration must be finite and >= 0"),
        (dict(qb=[1.0, 2.0, 3.0], vb=[0.0, 0.0]), r"broadcast"),
    ],
)
def test_ruckig_infeasible_input_raises_trajectory_error(change, match):
    inp = dict(
        q0=0.0, v0=0.0, a0=0.0, qb=1.0, vb=0.0, ab=0.0, v_max=2.0, a_max=5.0, j_max=50.0, min_duration=1.0
    )
    with pytest.raises(TrajectoryError, match=match) as err:
        plan_jerk_limited(**dict(inp, **change))
    assert isinstance(err.value, ValueError)
    assert "\n" not in str(err.value)


# Found by hypothesis and a random search: ruckig 0.19.4 segfaults (first three) or fails in step 1
# (last) on these 1-joint constant-acceleration arcs. Calling ruckig on them would kill the test run.
MIRROR_ARCS = [
    dict(q0=0.0, v0=0.05, a0=-20.0, qb=0.0, vb=-0.05, ab=-20.0, v_max=10.0, a_max=100.0, j_max=20.0),
    dict(
        q0=0.0,
        v0=0.014823284369019588,
        a0=-14.279187684999826,
        qb=0.0,
        vb=-0.014823284369019588,
        ab=-14.279187684999826,
        v_max=0.5,
        a_max=41.437829636071456,
        j_max=3438.765591139643,
    ),
    dict(
        q0=0.0,
        v0=-0.6076015689557032,
        a0=76.53192140271217,
        qb=0.0,
        vb=0.6076015689557032,
        ab=76.53192140271217,
        v_max=8.963153567421857,
        a_max=84.34611339850325,
        j_max=2409.940696687834,
    ),
    dict(
        q0=0.0,
        v0=0.0013482862657887757,
        a0=-0.32842487917802765,
        qb=0.0,
        vb=-0.0013482862657887757,
        ab=-0.32842487917802765,
        v_max=7.565320802193205,
        a_max=1.7752955378597688,
        j_max=20.0,
    ),
]


@pytest.mark.parametrize("arc", MIRROR_ARCS)
def test_ruckig_crashing_arc_is_refused_with_a_trajectory_error(arc):
    with pytest.raises(TrajectoryError, match=r"joint 0: .*constant-acceleration arc"):
        plan_jerk_limited(**arc, min_duration=0.0)
    # the same arc on joint 2 of three, the others ordinary
    three = {k: [0.5 * v, v * 0.9, v] if k != "qb" else [1.0, -1.0, v] for k, v in arc.items()}
    with pytest.raises(TrajectoryError, match=r"joint 2: "):
        plan_jerk_limited(**three, min_duration=0.0)


@pytest.mark.parametrize("arc", MIRROR_ARCS)
def test_ruckig_plans_the_arc_once_perturbed(arc):
    """The refusal is narrow: a 1e-12 relative change of the target velocity plans normally."""
    inp = dict(arc, vb=arc["vb"] * (1 + 1e-12))
    seg = plan_jerk_limited(**inp, min_duration=0.0)
    _assert_within_limits(seg, inp)
    _assert_ends_at_target(seg, inp)


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(1, 5),
    tb=st.floats(0.05, 1.0),
    data=st.data(),
)
def test_retarget_equals_planning_afresh(n, tb, data):
    """Eq. 11 is linear in qb: shifting the end position of a plan equals planning with the new qb."""
    vec = st.lists(st.floats(-3, 3), min_size=n, max_size=n).map(np.array)
    q0, v0, a0, qb, cv, ca, shift = (data.draw(vec) for _ in range(7))
    moved = Quintic.from_boundary(q0, v0, a0, qb, cv, ca, tb).retarget(shift)
    fresh = Quintic.from_boundary(q0, v0, a0, qb + shift, cv, ca, tb)
    t = np.linspace(0.0, tb, 9)
    for a, b in zip(moved.evaluate(t), fresh.evaluate(t), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9 * (1 + np.abs(b).max()) / tb**2)
    np.testing.assert_allclose(moved.coeffs, fresh.coeffs, rtol=1e-9, atol=1e-9 / tb**5)


def test_ruckig_array_evaluation_is_the_scalar_one_at_every_time_and_joint():
    """`evaluate` over an array (the segments' states flattened in one pass) gives each time's scalar evaluation,
    joint by joint, clamped times included."""
    seg = plan_jerk_limited(q0=[0.0, 1.0, -0.5], v0=[0.0, 0.5, 0.0], a0=0.0, qb=[1.0, 0.2, 0.4], vb=[0.5, 0.0, -1.0],
                            ab=0.0, v_max=3.0, a_max=[5.0, 8.0, 6.0], j_max=60.0, min_duration=0.7)
    t = np.array([-0.2, 0.0, 0.013, 0.35, 0.6999, seg.duration, seg.duration + 0.5])
    arrays = seg.evaluate(t)
    for i, ti in enumerate(t):
        for got, want in zip((a[i] for a in arrays), seg.evaluate(float(ti)), strict=True):
            np.testing.assert_array_equal(got, want)
    assert [a.shape for a in arrays] == [(7, 3)] * 3


@FAST
@given(ruckig_inputs(), ruckig_inputs(), st.floats(-0.5, 1.0), st.lists(st.floats(-1.0, 3.0), max_size=8))
def test_two_segments_side_by_side_are_each_segment_s_scalar_evaluation(first, second, start, times):
    """`side_by_side` (the Ruckig plan's 1 kHz evaluation: SW and HT joined) gives, at every time, the first segment's
    scalar evaluation and the second's at the time less its start, bit for bit, each clamped to its own span."""
    a, b = plan_jerk_limited(**first), plan_jerk_limited(**second)
    t = np.array(times + [a.duration, start + b.duration, start], float)
    out = a.side_by_side(b, start, t)
    assert out.shape == (len(t), 3, a.n + b.n)
    for i, ti in enumerate(t):
        want = [np.concatenate((x, y)) for x, y in zip(a.evaluate(float(ti)), b.evaluate(float(ti) - start),
                                                        strict=True)]
        np.testing.assert_array_equal(out[i], np.array(want))
    assert a.side_by_side(b, start, np.empty(0)).shape == (0, 3, a.n + b.n)


def _replanned(planner, segment: JerkLimited, t: float, qb, vb, ab, min_duration: float):
    """`replan_from`'s segment, or its TrajectoryError's message."""
    try:
        return planner.replan_from(segment, t, qb, vb, ab, min_duration)
    except TrajectoryError as exc:
        return str(exc)


@settings(max_examples=150, deadline=None)
@given(ruckig_inputs(), st.floats(-0.5, 2.0), st.floats(-1.2, 1.2), st.floats(-1.2, 1.2), st.floats(-2.0, 2.0),
       st.floats(-0.1, 1.0), st.data())
def test_a_replan_starts_where_the_segment_is_and_ends_on_its_target(inputs, t, v_frac, a_frac, dq, min_duration,
                                                                      data):
    """`replan_from` (the 1 kHz re-plan) at any time of a segment (clamped beyond it), with targets inside and beyond
    the bounds and negative minimum durations: a plan starts in the segment's state there (Ruckig's own evaluation of
    it, -0.0 as 0.0) and ends on the target at its duration, no shorter than asked; a target beyond the bounds, a
    non-finite one or a negative minimum duration is refused, naming it."""
    from batbot.core.planning.jerk_limited import JerkLimitedPlanner

    segment = plan_jerk_limited(**inputs)
    n = segment.n
    planner = JerkLimitedPlanner(inputs["v_max"], inputs["a_max"], inputs["j_max"])
    qb = (np.asarray(inputs["qb"], float) + dq).tolist()
    vb = (np.asarray(inputs["v_max"], float) * v_frac * np.ones(n)).tolist()  # beyond the bound when |frac| > 1
    ab = (np.asarray(inputs["a_max"], float) * a_frac * np.ones(n)).tolist()
    finite = data.draw(st.booleans())
    if not finite:
        qb[0] = data.draw(st.sampled_from([math.nan, math.inf]))  # a non-finite target: the detailed checks
    got = _replanned(planner, segment, t, qb, vb, ab, min_duration)
    if not finite or min_duration < 0.0 or abs(v_frac) > 1.0:
        assert isinstance(got, str) and ("qb" in got or "min_duration" in got or "vb" in got), got
        return
    if isinstance(got, str):  # Ruckig found no profile (e.g. a target acceleration reachable only beyond v_max)
        assert "ruckig" in got or "ab" in got, got
        return
    start = [np.asarray(x) + 0.0 for x in segment.state_lists(t)]
    for ours, theirs in zip(got.state_lists(0.0), start, strict=True):
        assert np.asarray(ours).tobytes() == theirs.tobytes()
    assert got.duration >= min_duration - 1e-12
    for ours, want in zip(got.state_lists(got.duration), (qb, vb, ab), strict=True):
        np.testing.assert_allclose(ours, want, rtol=1e-9, atol=1e-9)


def test_a_replan_refuses_the_mirror_arc():
    """A re-plan from a segment's end state (q, v, a) = (0.2, 0.5, -2) back to q = 0.2 with the velocity reversed and
    the acceleration kept is the constant-acceleration arc ruckig 0.19 crashes on: refused, with plan_lists' words."""
    from batbot.core.planning.jerk_limited import JerkLimitedPlanner

    limits = dict(v_max=10.0, a_max=50.0, j_max=100.0)
    segment = plan_jerk_limited(q0=0.5, v0=0.0, a0=0.0, qb=0.2, vb=0.5, ab=-2.0, min_duration=0.5, **limits)
    planner = JerkLimitedPlanner(**limits)
    end = segment.duration + 1.0  # clamped: the segment's final state, where the arc starts
    got = _replanned(planner, segment, end, [0.2], [-0.5], [-2.0], 0.0)
    assert isinstance(got, str) and "constant-acceleration arc" in got


def test_rebound_plans_as_a_planner_built_with_the_new_bounds_and_refuses_bad_ones():
    from batbot.core.planning.jerk_limited import JerkLimitedPlanner

    args = ([0.0, 0.5], [0.0, 0.0], [0.0, 0.0], [1.0, 1.2], [2.0, 1.0], [0.0, 0.0], 0.25)
    reused = JerkLimitedPlanner([4.0, 4.0], [40.0, 40.0], [900.0, 900.0])
    reused.rebound(np.array([25.0, 30.0]), np.array([500.0, 700.0]))
    fresh = JerkLimitedPlanner([4.0, 4.0], [25.0, 30.0], [500.0, 700.0])
    a, b = reused.plan(*args), fresh.plan(*args)
    assert a.duration == b.duration
    times = np.linspace(0.0, a.duration, 11)
    for got, want in zip(a.evaluate(times), b.evaluate(times), strict=True):
        np.testing.assert_array_equal(got, want)
    for bad in ([0.0, 30.0], [-1.0, 30.0], [np.nan, 30.0], [np.inf, 30.0], [25.0, 30.0, 1.0], [[25.0, 30.0]]):
        with pytest.raises(TrajectoryError, match="finite values > 0"):
            reused.rebound(np.array(bad), np.array([500.0, 700.0]))
