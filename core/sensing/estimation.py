"""Ball-path estimators behind one interface: the paper's recursive least squares, and a drag-aware
extended Kalman filter (filterpy). Each takes triangulated positions r_o (world, m) as they arrive and
predicts, on demand, where and when the ball crosses a plane x = const: the hitting point r_b and the
time to reach it, with an uncertainty.

Before the swing the planner asks for the crossing of the strike-zone plane x = `zone_x` (the zone's
cross-section: its surface, eq. 18, meets the arm at the hitting x); after swing start, of plane (9),
x = r_b(0) . e_x.

- RLS (paper section 3.2): x(t), y(t) linear in t and z(t) quadratic, fitted by recursive least
  squares (Sherman-Morrison updates of a 2- and a 3-parameter model on the time since first sight,
  scaled to about 1 for conditioning). filterpy's LeastSquaresFilter assumes equally spaced samples,
  which dropped frames break, so the few lines are written here; a test checks them against a batch
  numpy.linalg.lstsq fit. A residual gate rejects outliers.
- Kalman: filterpy's ExtendedKalmanFilter's predict and update on the state (p, v, b), propagated with batbot's
  own force law (ball.ForceModel: gravity + quadratic drag; spin is unknown to it, so Magnus enters as process
  noise and the b states); the measurement is the position. An innovation (Mahalanobis) gate rejects outliers.
  The crossing is predicted by integrating the same force law forward (RK4, steps of at most predict_step).

Both run every 1 ms, so their arithmetic is compiled (filter_updates.py, numba) on arrays allocated once per
estimator; the plain-Python and filterpy versions they reproduce are the tests' oracles
(tests/estimation_reference.py).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..world.ball import ForceModel
from ..world.ball_config import BallConfig
from .estimator_config import EstimatorConfig
from .filter_updates import (
    ekf_crossing,
    ekf_start,
    ekf_step,
    paper_predict,
    paper_update,
)


class HitPrediction(NamedTuple):
    """Where and when the ball is predicted to cross the plane x = point[0] (immutable; a named tuple: one a tick,
    where a frozen dataclass's construction costs 1 us more)."""

    point: np.ndarray  # (3,) m
    time_to_hit: float  # s from the time of the query
    sigma: np.ndarray  # (3,) m, 1-sigma of point (x is the plane: 0)
    sigma_time: float  # s
    samples: int  # measurements used
    confident: bool
    velocity: np.ndarray | None = None  # (3,) m/s, the ball's predicted velocity at the crossing


class GatedEstimator:
    """Outlier gating that cannot lock itself out: when `reacquire_after` measurements in a row fail
    the gate, it is the estimate that is wrong (an outlier slipped in before the gate was armed, or
    the ball changed course), so the estimator starts again from those measurements."""

    config: EstimatorConfig

    def _init_gate(self) -> None:
        self._streak: list[tuple[float, np.ndarray]] = []
        self.reacquired = 0

    def update(self, t: float, position: np.ndarray) -> bool:
        """Add the position (m) captured at time t (s); False if the gate rejected it."""
        position = np.asarray(position, float)
        if self._update(t, position):
            self._streak.clear()
            return True
        self._streak.append((t, position))
        if len(self._streak) >= self.config.reacquire_after:
            streak, rejected, reacquired = self._streak, self.rejected, self.reacquired + 1
            self.reset()
            self.rejected, self.reacquired = rejected, reacquired
            for ts, ps in streak:
                self._update(ts, ps)
        return False


class PaperRLS(GatedEstimator):
    """The paper's estimator: x, y linear and z quadratic in time (section 3.2), by recursive least squares
    (Sherman-Morrison updates on the time since first sight, scaled by SCALE for conditioning). x and y share one
    2-parameter fit (same regressors, same covariance), z has its own 3-parameter one. The arithmetic is compiled
    (filter_updates.paper_update / paper_predict) on arrays allocated here once; tests/estimation_reference.py
    holds the plain-Python RecursiveLeastSquares it reproduces bit for bit (and a test checks that against a batch
    numpy.linalg.lstsq fit)."""

    SCALE = 0.1  # s: tau / SCALE ~ 1 over a throw
    PRIOR = 1e6  # the initial P = PRIOR I (theta = 0)

    def __init__(self, config: EstimatorConfig):
        self.config = config
        self._lin_p, self._lin_theta, self._lin_ss = np.zeros((2, 2)), np.zeros((2, 2)), np.zeros(2)
        self._quad_p, self._quad_theta, self._quad_ss = np.zeros((3, 3)), np.zeros((1, 3)), np.zeros(1)
        self._counts = np.zeros(2, np.int64)
        self._phi, self._scratch, self._out = np.zeros(3), np.zeros(6), np.zeros(9)
        self._floor_sq = config.measurement_sigma ** 2
        self.reset()

    def reset(self) -> None:
        for p in (self._lin_p, self._quad_p):
            p[:] = 0.0
            np.fill_diagonal(p, self.PRIOR)
        for a in (self._lin_theta, self._lin_ss, self._quad_theta, self._quad_ss, self._counts):
            a[:] = 0
        self.t0: float | None = None
        self.rejected = 0
        self._init_gate()

    @property
    def samples(self) -> int:
        return int(self._counts[0])

    def _update(self, t: float, position: np.ndarray) -> bool:
        """One measurement through the residual gate (armed after gate_after samples)."""
        if self.t0 is None:
            self.t0 = t
        x, y, z = position.tolist()
        cfg = self.config
        accepted = paper_update(self._lin_p, self._lin_theta, self._lin_ss, self._quad_p, self._quad_theta,
                                self._quad_ss, self._counts, t - self.t0, self.SCALE, x, y, z,
                                self.samples >= cfg.gate_after, cfg.forgetting, self._floor_sq, cfg.gate_sigma,
                                self._phi, self._scratch)
        if not accepted:
            self.rejected += 1
        return accepted

    def predict_crossing(self, t_now: float, plane_x: float) -> HitPrediction | None:
        """Where the fitted path crosses x = plane_x, and when (from t_now). None if it never does."""
        samples = self.samples
        if samples < 3:
            return None
        out = self._out
        if not paper_predict(self._lin_p, self._lin_theta, self._lin_ss, self._quad_p, self._quad_theta,
                             self._quad_ss, self._counts, self.t0, t_now, plane_x, self.SCALE, self._phi, out):
            return None  # not approaching the robot
        py, pz, time_to_hit, sy, sz, sigma_t = out[:6].tolist()
        confident = samples >= self.config.min_samples and max(sy, sz) <= self.config.max_sigma
        return HitPrediction(np.array([plane_x, py, pz]), time_to_hit, np.array([0.0, sy, sz]), sigma_t, samples,
                             confident, out[6:9].copy())


START_BIAS_VAR = 3.0**2  # m^2/s^4, the first P of b: Magnus of a 25 rad/s ball at 7 m/s is ~3 m/s² (C_L ~ 0.16)


class DragKalman(GatedEstimator):
    """Drag-aware EKF on the state (p, v, b), b an unknown slowly varying acceleration (Magnus from the spin it
    cannot see, drag-model error) as a random walk: filterpy's ExtendedKalmanFilter predict (P = F P F^T + Q, x
    by the ball's nonlinear flight) and the position-only update, compiled (filter_updates) on arrays allocated
    here once. tests/estimation_reference.py keeps the filterpy-based filter it reproduces to float rounding."""

    def __init__(self, config: EstimatorConfig, ball: BallConfig):
        self.config = config
        self.forces = ForceModel.of(ball.model_copy(update={"magnus": False}))  # spin is not observed
        self._r = config.measurement_sigma ** 2  # m², the measurement variance per axis
        self.x, self.P, self.R = np.zeros(9), np.eye(9), np.eye(3) * self._r
        self._f, self._tmp, self._gain, self._end, self._sigma = (np.zeros((9, 9)), np.zeros((9, 9)),
                                                                  np.zeros((9, 3)), np.zeros(9), np.zeros(3))
        self._q = np.zeros((9, 9))  # the step's process noise, rebuilt in place for each step's length
        self._accel_var = config.process_accel_sigma ** 2  # m^2/s^4
        self._bias_var = config.bias_accel_sigma ** 2  # m^2/s^5
        self.reset()

    def reset(self) -> None:
        self.t_last: float | None = None
        self.first: tuple[float, np.ndarray] | None = None
        self.count = 0
        self.rejected = 0
        self.started = False
        self._arrival: tuple[float, float, float] | None = None  # (t_last, T, plane_x): Newton's warm start
        self._init_gate()

    @property
    def samples(self) -> int:
        return self.count

    def _start(self, t: float, position: np.ndarray) -> None:
        """Initialise from the first two measurements (finite-difference velocity), in place (ekf_start)."""
        t0, p0 = self.first
        dt = max(t - t0, 1e-3)
        r = self._r
        ekf_start(self.x, self.P, position, p0, dt, r, 4 * r / dt**2, START_BIAS_VAR)
        self.t_last = t
        self.started = True

    def _update(self, t: float, position: np.ndarray) -> bool:
        """One measurement through the innovation gate (armed after gate_after samples)."""
        if self.first is None:
            self.first = (t, position)
            self.count = 1
            return True
        if not self.started:
            self._start(t, position)
            self.count += 1
            return True
        dt = t - self.t_last
        x, y, z = position.tolist()
        cfg = self.config
        accepted = ekf_step(self.forces.k_drag, self.x, self.P, self._q, self.R, dt, self._accel_var, self._bias_var,
                            x, y, z, self.count >= cfg.gate_after, cfg.gate_chi2, self._f, self._tmp, self._gain)
        if not dt <= 0.0:  # (the predict ran: the state is at t)
            self.t_last = t
        if not accepted:
            self.rejected += 1
            return False
        self.count += 1
        return True

    def predict_crossing(self, t_now: float, plane_x: float) -> HitPrediction | None:
        """Fly the filter's state forward to x = plane_x; None if it never gets there (1 s)."""
        if not self.started:
            return None
        warm = self._arrival
        guess = warm[1] - (self.t_last - warm[0]) if warm is not None and warm[2] == plane_x else -1.0
        elapsed = ekf_crossing(self.forces.k_drag, self.x, self.P, plane_x, self.config.predict_step, guess, 1.0,
                               self._end, self._sigma)
        if elapsed < 0.0:
            self._arrival = None
            return None
        self._arrival = (self.t_last, elapsed, plane_x)
        sy, sz, sigma_t = self._sigma.tolist()
        confident = self.count >= self.config.min_samples and max(sy, sz) <= self.config.max_sigma
        return HitPrediction(np.array((plane_x, self._end[1], self._end[2])), self.t_last + elapsed - t_now,
                             np.array([0.0, sy, sz]), sigma_t, self.count, confident, self._end[3:6].copy())


def model_ball(config: EstimatorConfig, ball: BallConfig) -> BallConfig:
    """The ball as the estimator models it: the simulated ball with its drag and lift coefficients x (1 + e) and its
    mass x (1 - e), e = config.model_error (a mismatched model: at e = 0.2 the modelled drag deceleration is 1.5 x the
    true one). The spin is never known to an estimator, whatever e, so the lift coefficient enters none: the Kalman
    models gravity and drag only."""
    e = config.model_error
    if e == 0.0:
        return ball
    return ball.model_copy(update={"drag_coefficient": ball.drag_coefficient * (1.0 + e),
                                   "lift_slope": ball.lift_slope * (1.0 + e), "mass": ball.mass * (1.0 - e)})


def make_estimator(config: EstimatorConfig, ball: BallConfig) -> PaperRLS | DragKalman:
    """The estimator `config.kind` names, with the ball as it models it (`model_ball`; the paper's RLS has no ball
    model: a parabola fit)."""
    return PaperRLS(config) if config.kind == "rls" else DragKalman(config, model_ball(config, ball))
