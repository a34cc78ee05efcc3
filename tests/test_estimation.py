"""Estimators: the paper's RLS and the drag-aware Kalman filter, against exact data and each other."""

import numpy as np
import pytest
from estimation_reference import RecursiveLeastSquares
from hypothesis import given, settings
from hypothesis import strategies as st

from batbot.core.sensing.estimation import make_estimator
from batbot.core.sensing.estimator_config import EstimatorConfig
from batbot.core.world.ball import ForceModel, fly, plane_crossing
from batbot.core.world.ball_config import BallConfig

BALL = BallConfig()
VACUUM = BALL.model_copy(update={"drag": False, "magnus": False})


@settings(max_examples=40, deadline=None)
@given(order=st.integers(1, 2), n=st.integers(5, 60), seed=st.integers(0, 2**31))
def test_rls_equals_the_batch_least_squares_fit(order, n, seed):
    """RLS from theta = 0, P = prior I is exactly the batch fit with the ridge term I / prior."""
    rng = np.random.default_rng(seed)
    tau = np.sort(rng.uniform(0.0, 0.3, n))
    y = rng.normal(0.0, 1.0, n)
    rls = RecursiveLeastSquares(order, prior=1e4)
    for ti, yi in zip(tau, y, strict=True):
        rls.update(ti, (yi,))
    design = (tau[:, None] / rls.scale) ** np.arange(order + 1)
    batch = np.linalg.solve(design.T @ design + np.eye(order + 1) / rls.prior, design.T @ y)
    np.testing.assert_allclose(rls.theta, batch, rtol=1e-8, atol=1e-9)


def observe(flight, t_end, noise=0.0, seed=0, x_start=2.1):
    """(t, position) at 1 kHz from when the ball passes x_start."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, t_end, 0.001)
    p = flight.position(t)
    seen = p[:, 0] <= x_start
    return t[seen], p[seen] + rng.normal(0.0, noise, (int(seen.sum()), 3)) if noise else p[seen]


def test_rls_is_exact_on_parabola_data():
    """On exact parabola data the fit is the path: its crossing, its time and its velocity there are the flight's
    (gravity only)."""
    flight = fly([2.5, -0.85, 0.35], [-7.0, 0.1, 1.3], [0, 0, 0], ForceModel.of(VACUUM))
    t_cross, p_cross, v_cross = plane_crossing(flight, 0.33)
    est = make_estimator(EstimatorConfig(kind="rls"), VACUUM)
    times, points = observe(flight, 0.2)
    for t, p in zip(times, points, strict=True):
        est.update(t, p)
    pred = est.predict_crossing(times[-1], 0.33)
    np.testing.assert_allclose(pred.point, p_cross, atol=1e-7)
    assert pred.time_to_hit == pytest.approx(t_cross - times[-1], abs=1e-6)
    np.testing.assert_allclose(pred.velocity, v_cross, atol=1e-6)
    assert v_cross[2] < -1.0  # (descending there: a wrong sign or a missing 2 c t term would show)


def prediction_errors(kind, flight, truth, noise=0.002, **settings_):
    est = make_estimator(EstimatorConfig(kind=kind, **settings_), BALL)
    times, points = observe(flight, truth[0], noise)
    errors = []
    for t, p in zip(times, points, strict=True):
        est.update(t, p)
        pred = est.predict_crossing(t, 0.33)
        errors.append(np.inf if pred is None else np.linalg.norm(pred.point - truth[1]))
    return np.array(errors), est


def test_kalman_error_falls_as_samples_arrive():
    flight = fly([2.5, -0.85, 0.35], [-7.0, 0.0, 1.3], [0, -40, 0], ForceModel.of(BALL))
    truth = plane_crossing(flight, 0.33)
    errors, _ = prediction_errors("kalman", flight, truth)
    early, middle, late = errors[20:40].mean(), errors[120:140].mean(), errors[-20:].mean()
    assert early > middle > late and late < 0.005


def swing_start_and_final(kind, flight, truth):
    """The paper's protocol: hitting point at swing start (time to hit = t_b) and at impact."""
    est = make_estimator(EstimatorConfig(kind=kind), BALL)
    times, points = observe(flight, truth[0], noise=0.001)
    start = None
    for t, p in zip(times, points, strict=True):
        est.update(t, p)
        pred = est.predict_crossing(t, 0.33)
        if start is None and pred is not None and pred.confident and pred.time_to_hit <= 0.23:
            start = (t, pred)
    return start, pred


def test_paper_observation_rls_hitting_point_moves_kalman_moves_less():
    """A drag-heavy breaking ball: the paper's RLS prediction at swing start moves by several cm by
    impact (the paper saw ~15 cm) and misjudges the arrival time; the drag-aware Kalman moves less."""
    flight = fly([2.5, -0.85, 0.35], [-7.0, 0.0, 1.3], [0, 0, 40], ForceModel.of(BALL))
    truth = plane_crossing(flight, 0.33)
    moved = {}
    for kind in ("rls", "kalman"):
        (t0, first), last = swing_start_and_final(kind, flight, truth)
        moved[kind] = np.linalg.norm(last.point - first.point)
        if kind == "rls":
            assert abs(t0 + first.time_to_hit - truth[0]) > 0.02  # the linear-x fit arrives early
    assert moved["rls"] > 0.05
    assert moved["kalman"] < 0.5 * moved["rls"]


@pytest.mark.parametrize("kind", ["rls", "kalman"])
def test_outliers_are_gated(kind):
    flight = fly([2.5, -0.85, 0.35], [-7.0, 0.0, 1.3], [0, 0, 0], ForceModel.of(BALL))
    truth = plane_crossing(flight, 0.33)
    est = make_estimator(EstimatorConfig(kind=kind), BALL)
    times, points = observe(flight, truth[0] - 0.03, noise=0.001)
    for i, (t, p) in enumerate(zip(times, points, strict=True)):
        accepted = est.update(t, p + (np.array([0.0, 0.5, 0.0]) if i == 150 else 0.0))
        if i == 150:
            assert not accepted
    assert est.rejected == 1
    assert np.linalg.norm(est.predict_crossing(times[-1], 0.33).point - truth[1]) < 0.05


@settings(max_examples=60, deadline=None)
@given(x=st.floats(0.5, 2.4), y=st.floats(-1.2, -0.6), z=st.floats(-0.4, 0.7), vx=st.floats(-9.0, -4.0),
       vy=st.floats(-0.6, 0.6), vz=st.floats(-1.5, 2.5), b=st.tuples(*[st.floats(-4.0, 4.0)] * 3),
       guess_error=st.one_of(st.none(), st.floats(-0.05, 0.05)))
def test_flight_to_plane_matches_a_fine_reference(x, y, z, vx, vy, vz, b, guess_error):
    """The Kalman's crossing (a few long RK4 steps, Newton on the arrival time, warm or cold; the compiled kernel)
    against 0.1 ms RK4 steps to the plane: within 0.05 mm and 10 us; and equal to the reference's to rounding."""
    from estimation_reference import flight_to_plane as reference_flight
    from estimation_reference import rk4_tuple

    from batbot.core.sensing.filter_updates import flight_to_plane

    forces = ForceModel.of(BALL.model_copy(update={"magnus": False}))
    state = (x, y, z, vx, vy, vz, *b)
    h, t, ref = 1e-4, 0.0, state
    while t < 1.0:  # the prediction's horizon: a ball slowed to a stop never arrives
        nxt = rk4_tuple(forces, ref, h)
        if nxt[0] <= 0.33:
            frac = (ref[0] - 0.33) / (ref[0] - nxt[0])
            t_ref, ref = t + frac * h, tuple(a + frac * (c - a) for a, c in zip(ref, nxt, strict=True))
            break
        ref, t = nxt, t + h
    else:
        assert flight_to_plane(forces.k_drag, np.array(state), 0.33, EstimatorConfig().predict_step, -1.0, 1.0,
                               np.zeros(9)) < 0.0
        assert reference_flight(forces, state, 0.33, EstimatorConfig().predict_step) is None
        return
    guess = None if guess_error is None else max(t_ref + guess_error, 1e-3)
    end = np.zeros(9)
    t_hit = flight_to_plane(forces.k_drag, np.array(state), 0.33, EstimatorConfig().predict_step,
                            -1.0 if guess is None else guess, 1.0, end)
    assert abs(t_hit - t_ref) < 1e-5
    assert np.hypot(end[1] - ref[1], end[2] - ref[2]) < 5e-5
    t_py, end_py = reference_flight(forces, state, 0.33, EstimatorConfig().predict_step, guess)
    assert t_hit == pytest.approx(t_py, rel=1e-12) and end == pytest.approx(np.array(end_py), rel=1e-12, abs=1e-15)


def test_kalman_update_equals_filterpys_general_update():
    """The position-only update (K from P's first columns) is filterpy's EKF update with H = [I 0 0]."""
    from filterpy.kalman import ExtendedKalmanFilter

    from batbot.core.sensing.estimation import DragKalman
    from batbot.core.sensing.filter_updates import ekf_process_noise, ekf_propagate

    rng = np.random.default_rng(3)
    est = DragKalman(EstimatorConfig(gate_chi2=1e6), BALL)
    est.update(0.0, np.array([2.0, -0.9, 0.3]))
    est.update(0.001, np.array([1.993, -0.9, 0.301]))
    a = rng.normal(size=(9, 9))
    est.P[:] = a @ a.T * 1e-4 + np.eye(9) * 1e-6
    reference = ExtendedKalmanFilter(dim_x=9, dim_z=3)
    dt = 0.002 - est.t_last  # the predict to t = 0.002 s on the filter's own arrays, as its update runs it
    ekf_process_noise(dt, est._accel_var, est._bias_var, est._q)
    ekf_propagate(est.forces.k_drag, est.x, est.P, est._q, dt, est._f, est._tmp)
    reference.x, reference.P, reference.R = est.x.copy(), est.P.copy(), est.R.copy()
    est.t_last = 0.002  # already propagated: the update below only corrects
    z = est.x[:3] + rng.normal(0.0, 0.003, 3)
    assert est._update(0.002, z)
    h = np.hstack((np.eye(3), np.zeros((3, 6))))
    reference.update(z, HJacobian=lambda _x: h, Hx=lambda x: x[:3])
    np.testing.assert_allclose(est.x, reference.x, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(est.P, reference.P, rtol=1e-7, atol=1e-12)


def test_kalman_velocity_at_the_crossing_converges_to_the_flights():
    flight = fly([2.5, -0.85, 0.35], [-7.0, 0.0, 1.3], [0, 0, 0], ForceModel.of(BALL))
    truth = plane_crossing(flight, 0.33)
    _, est = prediction_errors("kalman", flight, truth, noise=0.0005)
    pred = est.predict_crossing(est.t_last, 0.33)
    np.testing.assert_allclose(pred.velocity, truth[2], atol=0.05)


@pytest.mark.parametrize("error", [0.2, -0.2, 0.5])
def test_the_mismatched_model_scales_the_drag_by_its_coefficient_over_its_mass(error):
    """k_drag = rho A C_d / (2 m): with C_d x (1 + e) and m x (1 - e) the Kalman's drag is (1 + e) / (1 - e) x the
    true one, computed here from the formula, not from the config."""
    from batbot.core.sensing.estimation import model_ball

    est = make_estimator(EstimatorConfig(kind="kalman", model_error=error), BALL)
    true_k = 0.5 * BALL.air_density * np.pi * BALL.radius**2 * BALL.drag_coefficient / BALL.mass
    assert est.forces.k_drag == pytest.approx(true_k * (1 + error) / (1 - error), rel=1e-12)
    assert est.forces.k_lift == 0.0  # the spin stays unknown to it
    assert model_ball(EstimatorConfig(kind="kalman"), BALL) is BALL
