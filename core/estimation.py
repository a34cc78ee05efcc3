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
- Kalman: filterpy's ExtendedKalmanFilter on the state (p, v), propagated with batbot's own force law
  (ball.ForceModel: gravity + quadratic drag; spin is unknown to it, so Magnus enters as process
  noise); the measurement is the position. An innovation (Mahalanobis) gate rejects outliers. The
  crossing is predicted by integrating the same force law forward (RK4, 5 ms steps).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter
from pydantic import BaseModel, ConfigDict, Field

from batbot.core.ball import BallConfig, ForceModel

CHI2_3DOF_999 = 16.27  # the 99.9 % quantile of chi-square with 3 degrees of freedom


class EstimatorConfig(BaseModel):
    """Settings of the hitting-point estimators (SI units)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    kind: Literal["rls", "kalman"] = "rls"
    zone_x: float = 0.33  # m: the strike-zone plane the pre-swing hitting point lies on
    min_samples: int = Field(20, ge=3, le=1000)  # measurements before an estimate counts as confident
    max_sigma: float = Field(0.05, gt=0.0, le=10.0)  # m: predicted-point 1-sigma above which not confident
    measurement_sigma: float = Field(0.003, gt=0.0, le=1.0)  # m, per axis, the filter's R
    process_accel_sigma: float = Field(2.0, ge=0.0, le=100.0)  # m/s² white acceleration (Kalman Q)
    gate_sigma: float = Field(6.0, gt=1.0, le=100.0)  # RLS: residual gate in units of the fit's sigma
    gate_chi2: float = Field(CHI2_3DOF_999, gt=1.0, le=1e6)  # Kalman: innovation gate
    reacquire_after: int = Field(5, ge=2, le=1000)  # this many gated out in a row: start again from them
    gate_after: int = Field(5, ge=3, le=1000)  # measurements before the outlier gate is armed (an
    # outlier let in early would inflate the fit's noise estimate and the estimator's doubt for long)
    predict_step: float = Field(0.01, gt=0.0, le=0.05)  # s, RK4 step of the Kalman crossing prediction
    # (10 ms: 0.04 mm from a 0.5 ms reference, far below the vision's millimetres)
    forgetting: float = Field(1.0, gt=0.9, le=1.0)  # RLS forgetting factor per sample (1: the paper's plain RLS)
    bias_accel_sigma: float = Field(0.5, ge=0.0, le=100.0)  # m/s² per sqrt(s): random walk of the Kalman's
    # unknown-acceleration states (Magnus from unobserved spin, drag-model error)


@dataclass(frozen=True)
class HitPrediction:
    """Where and when the ball is predicted to cross the plane x = point[0]."""

    point: np.ndarray  # (3,) m
    time_to_hit: float  # s from the time of the query
    sigma: np.ndarray  # (3,) m, 1-sigma of point (x is the plane: 0)
    sigma_time: float  # s
    samples: int  # measurements used
    confident: bool


class RecursiveLeastSquares:
    """RLS for one scalar signal y(tau) = theta . [1, tau, tau², ...] (tau in s, scaled by `scale`)."""

    def __init__(self, order: int, scale: float = 0.1, prior: float = 1e6, forgetting: float = 1.0):
        self.n = order + 1
        self.scale = scale  # s: tau / scale ~ 1 over a throw, for conditioning
        self.prior = prior
        self.forgetting = forgetting  # lambda: 1 = plain least squares; < 1 fades old samples
        self.reset()

    def reset(self) -> None:
        self.theta = np.zeros(self.n)
        self.P = np.eye(self.n) * self.prior
        self.count = 0
        self.sum_sq = 0.0  # sum of squared a-priori residuals (for the noise estimate)

    def basis(self, tau: float) -> np.ndarray:
        return (tau / self.scale) ** np.arange(self.n)

    def residual(self, tau: float, y: float) -> float:
        """y minus the current fit at tau (the a-priori residual)."""
        return y - self.basis(tau) @ self.theta

    def update(self, tau: float, y: float) -> None:
        phi = self.basis(tau)
        p_phi = self.P @ phi
        lam = self.forgetting
        gain = p_phi / (lam + phi @ p_phi)
        err = y - phi @ self.theta
        self.theta = self.theta + gain * err
        self.P = (self.P - np.outer(gain, p_phi)) / lam
        self.count += 1
        if self.count > self.n:
            self.sum_sq += err * err / (1.0 + phi @ p_phi)  # standardised innovation (RLS identity)

    @property
    def noise_variance(self) -> float:
        dof = self.count - self.n
        return self.sum_sq / dof if dof > 0 else float("inf")

    def value(self, tau: float) -> float:
        return float(self.basis(tau) @ self.theta)

    def slope(self, tau: float) -> float:
        k = np.arange(self.n)
        return float(np.sum(k[1:] * self.theta[1:] * (tau / self.scale) ** (k[1:] - 1)) / self.scale)

    def value_variance(self, tau: float) -> float:
        phi = self.basis(tau)
        return float(phi @ self.P @ phi) * max(self.noise_variance, 0.0)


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
    """The paper's estimator: x, y linear and z quadratic in time (section 3.2)."""

    def __init__(self, config: EstimatorConfig):
        self.config = config
        lam = config.forgetting
        self.axes = (RecursiveLeastSquares(1, forgetting=lam), RecursiveLeastSquares(1, forgetting=lam),
                     RecursiveLeastSquares(2, forgetting=lam))
        self.reset()

    def reset(self) -> None:
        for axis in self.axes:
            axis.reset()
        self.t0: float | None = None
        self.rejected = 0
        self._init_gate()

    @property
    def samples(self) -> int:
        return self.axes[0].count

    def _update(self, t: float, position: np.ndarray) -> bool:
        """One measurement through the residual gate (armed after min_samples)."""
        if self.t0 is None:
            self.t0 = t
        tau = t - self.t0
        if self.samples >= self.config.gate_after and self._outlier(tau, position):
            self.rejected += 1
            return False
        for axis, y in zip(self.axes, position, strict=True):
            axis.update(tau, float(y))
        return True

    def _outlier(self, tau: float, position: np.ndarray) -> bool:
        floor = self.config.measurement_sigma
        for axis, y in zip(self.axes, position, strict=True):
            noise = axis.noise_variance
            sigma = math.sqrt((noise if math.isfinite(noise) else 0.0) + floor * floor)
            if abs(axis.residual(tau, float(y))) > self.config.gate_sigma * sigma:
                return True
        return False

    def predict_crossing(self, t_now: float, plane_x: float) -> HitPrediction | None:
        """Where the fitted path crosses x = plane_x, and when (from t_now). None if it never does."""
        if self.samples < 3:
            return None
        ax, ay, az = self.axes
        # x(tau) = a0 + a1 tau/scale: one linear equation.
        a0, a1 = ax.theta
        if a1 >= 0.0:  # not approaching the robot
            return None
        tau = (plane_x - a0) / a1 * ax.scale
        t_hit = self.t0 + tau
        point = np.array([plane_x, ay.value(tau), az.value(tau)])
        vx = ax.slope(tau)
        sigma_t = math.sqrt(ax.value_variance(tau)) / abs(vx)
        sy = math.sqrt(ay.value_variance(tau) + (ay.slope(tau) * sigma_t) ** 2)
        sz = math.sqrt(az.value_variance(tau) + (az.slope(tau) * sigma_t) ** 2)
        sigma = np.array([0.0, sy, sz])
        confident = self.samples >= self.config.min_samples and max(sy, sz) <= self.config.max_sigma
        return HitPrediction(point, t_hit - t_now, sigma, sigma_t, self.samples, confident)


class DragEKF(ExtendedKalmanFilter):
    """filterpy's EKF on (p, v, b), with the prediction step replaced by the ball's nonlinear flight:
    v' = a_drag+gravity(v) + b, p' = v, and b (an unknown, slowly varying acceleration: Magnus from
    the spin it cannot see, drag-model error) a random walk."""

    def __init__(self, forces: ForceModel):
        super().__init__(dim_x=9, dim_z=3)
        self.forces = forces
        self.dt = 0.001

    def predict_x(self, u=0) -> None:
        self.x = rk4_step(self.forces, self.x, self.dt)

    def jacobian(self, x: np.ndarray, dt: float) -> np.ndarray:
        """State-transition Jacobian of one step (drag linearised about v, exact for the rest)."""
        v = x[3:6]
        speed = float(np.linalg.norm(v))
        k = self.forces.k_drag
        dadv = -k * (speed * np.eye(3) + (np.outer(v, v) / speed if speed > 1e-9 else 0.0))
        f = np.eye(9)
        f[:3, 3:6] = np.eye(3) * dt + 0.5 * dadv * dt * dt
        f[3:6, 3:6] += dadv * dt
        f[:3, 6:] = np.eye(3) * 0.5 * dt * dt
        f[3:6, 6:] = np.eye(3) * dt
        return f


def rk4_tuple(forces: ForceModel, x: tuple, dt: float) -> tuple:
    """One RK4 step of (p, v, b) as 9 plain floats under the force law (zero spin) plus the constant
    acceleration b: the inner loop of the crossing prediction, kept free of numpy calls."""
    px, py, pz, vx, vy, vz, bx, by, bz = x
    accel = forces.accel
    a1x, a1y, a1z = accel(vx, vy, vz)
    a1x, a1y, a1z = a1x + bx, a1y + by, a1z + bz
    h = 0.5 * dt
    v2x, v2y, v2z = vx + h * a1x, vy + h * a1y, vz + h * a1z
    a2x, a2y, a2z = accel(v2x, v2y, v2z)
    a2x, a2y, a2z = a2x + bx, a2y + by, a2z + bz
    v3x, v3y, v3z = vx + h * a2x, vy + h * a2y, vz + h * a2z
    a3x, a3y, a3z = accel(v3x, v3y, v3z)
    a3x, a3y, a3z = a3x + bx, a3y + by, a3z + bz
    v4x, v4y, v4z = vx + dt * a3x, vy + dt * a3y, vz + dt * a3z
    a4x, a4y, a4z = accel(v4x, v4y, v4z)
    a4x, a4y, a4z = a4x + bx, a4y + by, a4z + bz
    s = dt / 6.0
    return (px + s * (vx + 2 * v2x + 2 * v3x + v4x), py + s * (vy + 2 * v2y + 2 * v3y + v4y),
            pz + s * (vz + 2 * v2z + 2 * v3z + v4z), vx + s * (a1x + 2 * a2x + 2 * a3x + a4x),
            vy + s * (a1y + 2 * a2y + 2 * a3y + a4y), vz + s * (a1z + 2 * a2z + 2 * a3z + a4z), bx, by, bz)


def rk4_step(forces: ForceModel, x: np.ndarray, dt: float) -> np.ndarray:
    """rk4_tuple on a (9,) state array."""
    return np.array(rk4_tuple(forces, tuple(map(float, x)), dt))


PER_AXIS = np.kron(np.ones((2, 2)), np.eye(3))  # couples p_i with v_i only
H_POSITION = np.hstack((np.eye(3), np.zeros((3, 6))))


class DragKalman(GatedEstimator):
    """Drag-aware EKF estimator (filterpy), same interface as PaperRLS."""

    def __init__(self, config: EstimatorConfig, ball: BallConfig):
        self.config = config
        self.forces = ForceModel.of(ball.model_copy(update={"magnus": False}))  # spin is not observed
        self.ekf = DragEKF(self.forces)
        self.reset()

    def reset(self) -> None:
        self.t_last: float | None = None
        self.first: tuple[float, np.ndarray] | None = None
        self.count = 0
        self.rejected = 0
        self.started = False
        self._init_gate()

    @property
    def samples(self) -> int:
        return self.count

    def _start(self, t: float, position: np.ndarray) -> None:
        """Initialise from the first two measurements (finite-difference velocity)."""
        t0, p0 = self.first
        dt = max(t - t0, 1e-3)
        ekf = self.ekf
        ekf.x = np.concatenate((position, (position - p0) / dt, np.zeros(3)))
        r = self.config.measurement_sigma ** 2
        bias0 = 3.0**2  # m/s^4: Magnus of a 25 rad/s ball at 7 m/s is ~3 m/s² (C_L ~ 0.16)
        ekf.P = np.diag([r] * 3 + [4 * r / dt**2] * 3 + [bias0] * 3)
        ekf.R = np.eye(3) * r
        self.t_last = t
        self.started = True

    def _propagate(self, t: float) -> None:
        dt = t - self.t_last
        if dt <= 0.0:
            return
        ekf = self.ekf
        ekf.dt = dt
        ekf.F = ekf.jacobian(ekf.x, dt)
        q = self.config.process_accel_sigma ** 2
        g = np.concatenate((np.full(3, 0.5 * dt * dt), np.full(3, dt)))
        ekf.Q = np.zeros((9, 9))
        ekf.Q[:6, :6] = np.outer(g, g) * q * PER_AXIS  # white acceleration, each axis on its own
        ekf.Q[6:, 6:] = np.eye(3) * self.config.bias_accel_sigma**2 * dt
        ekf.predict()
        self.t_last = t

    def _update(self, t: float, position: np.ndarray) -> bool:
        """One measurement through the innovation gate (armed after min_samples)."""
        if self.first is None:
            self.first = (t, position)
            self.count = 1
            return True
        if not self.started:
            self._start(t, position)
            self.count += 1
            return True
        self._propagate(t)
        ekf = self.ekf
        innovation = position - ekf.x[:3]
        s = ekf.P[:3, :3] + ekf.R
        d2 = float(innovation @ np.linalg.solve(s, innovation))
        if self.count >= self.config.gate_after and d2 > self.config.gate_chi2:
            self.rejected += 1
            return False
        ekf.update(position, HJacobian=lambda _x: H_POSITION, Hx=lambda x: x[:3])
        self.count += 1
        return True

    def predict_crossing(self, t_now: float, plane_x: float) -> HitPrediction | None:
        """Integrate the filter's state forward to x = plane_x; None if it never gets there (1 s)."""
        if not self.started:
            return None
        x = tuple(map(float, self.ekf.x))
        if x[3] >= 0.0 or x[0] < plane_x:
            return None
        step = self.config.predict_step
        elapsed = 0.0
        while elapsed < 1.0:
            nxt = rk4_tuple(self.forces, x, step)
            if nxt[0] <= plane_x:
                frac = (x[0] - plane_x) / (x[0] - nxt[0])  # linear within one short step
                x = tuple(a + frac * (b - a) for a, b in zip(x, nxt, strict=True))
                elapsed += frac * step
                break
            x, elapsed = nxt, elapsed + step
        else:
            return None
        t_hit = self.t_last + elapsed
        sigma, sigma_t = self._crossing_sigma(elapsed)
        confident = self.count >= self.config.min_samples and max(sigma[1:]) <= self.config.max_sigma
        return HitPrediction(np.array((plane_x, x[1], x[2])), t_hit - t_now, sigma, sigma_t, self.count, confident)

    def _crossing_sigma(self, horizon: float) -> tuple[np.ndarray, float]:
        """Linearised (constant-velocity) spread of the crossing point over `horizon` s."""
        p = self.ekf.P
        v = self.ekf.x[3:6]
        h = horizon
        var = (np.diag(p[:3, :3]) + h**2 * np.diag(p[3:6, 3:6]) + h**4 / 4 * np.diag(p[6:, 6:])
               + 2 * h * np.diag(p[:3, 3:6]) + h**2 * np.diag(p[:3, 6:]) + h**3 * np.diag(p[3:6, 6:]))
        var = np.maximum(var, 0.0)
        sigma_t = math.sqrt(var[0]) / max(abs(v[0]), 1e-6)
        sy = math.sqrt(var[1] + (v[1] * sigma_t) ** 2)
        sz = math.sqrt(var[2] + (v[2] * sigma_t) ** 2)
        return np.array([0.0, sy, sz]), sigma_t


def make_estimator(config: EstimatorConfig, ball: BallConfig) -> PaperRLS | DragKalman:
    """The estimator `config.kind` names."""
    return PaperRLS(config) if config.kind == "rls" else DragKalman(config, ball)
