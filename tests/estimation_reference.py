"""The estimators as they were before the compiled path (pure Python, numpy and filterpy's ExtendedKalmanFilter),
kept here as the tests' oracles: batbot.core.sensing.estimation's PaperRLS and DragKalman (compiled kernels,
core/sensing/filter_updates.py) must reproduce them (RLS bit for bit; the Kalman to float rounding, its matrix
products summed in another order than BLAS's). The outlier gate's reacquisition (GatedEstimator) is the core's."""

from __future__ import annotations

import math
from operator import mul

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from batbot.core.sensing import estimation as core
from batbot.core.sensing.estimation import GatedEstimator, HitPrediction
from batbot.core.sensing.estimator_config import EstimatorConfig
from batbot.core.world.ball import ForceModel
from batbot.core.world.ball_config import BallConfig


class RecursiveLeastSquares:
    """RLS for `outputs` scalar signals y_o(tau) = theta_o . [1, tau, tau², ...] that share one basis
    (tau in s, scaled by `scale`). Signals sampled at the same times share the covariance P (it depends
    on the regressors only), so x and y of the paper's model cost one update. Plain float math: with
    2-3 parameters a numpy call costs more than the arithmetic, and this runs every 1 ms."""

    def __init__(self, order: int, scale: float = 0.1, prior: float = 1e6, forgetting: float = 1.0,
                 outputs: int = 1):
        self.n = order + 1
        self.outputs = outputs
        self.scale = scale  # s: tau / scale ~ 1 over a throw, for conditioning
        self.prior = prior
        self.forgetting = forgetting  # lambda: 1 = plain least squares; < 1 fades old samples
        self.reset()

    def reset(self) -> None:
        n = self.n
        self._theta = [[0.0] * n for _ in range(self.outputs)]  # per output
        self._p = [[self.prior if i == j else 0.0 for j in range(n)] for i in range(n)]
        self.count = 0
        self.sum_sq = [0.0] * self.outputs  # sums of squared standardised a-priori residuals (noise estimate)

    @property
    def theta(self) -> np.ndarray:
        """Parameters, (n,) for one output, (outputs, n) otherwise."""
        out = np.array(self._theta)
        return out[0] if self.outputs == 1 else out

    def basis(self, tau: float) -> list[float]:
        x = tau / self.scale
        return [1.0, x, x * x, x * x * x][:self.n] if self.n <= 4 else [x**k for k in range(self.n)]

    def update(self, tau: float, ys) -> None:
        """Add one sample of every output at tau (s): `ys` one value per output."""
        self.update_basis(self.basis(tau), ys)

    def update_basis(self, phi: list[float], ys) -> None:
        """`update` with the regressors phi = basis(tau) already computed (the caller shares them)."""
        p, n, lam = self._p, self.n, self.forgetting
        p_phi = [sum(map(mul, row, phi)) for row in p]
        quad = sum(map(mul, phi, p_phi))
        gain = [v / (lam + quad) for v in p_phi]
        self.count += 1
        for o, y in enumerate(ys):
            theta = self._theta[o]
            err = float(y) - sum(map(mul, phi, theta))
            self._theta[o] = [th + g * err for th, g in zip(theta, gain, strict=True)]
            if self.count > n:
                self.sum_sq[o] += err * err / (1.0 + quad)  # standardised innovation (RLS identity)
        self._p = [[(pij - g * pj) / lam for pij, pj in zip(row, p_phi, strict=True)]
                   for row, g in zip(p, gain, strict=True)]

    def value_basis(self, phi: list[float], output: int = 0) -> float:
        """The fit at the regressors phi = basis(tau)."""
        return sum(map(mul, phi, self._theta[output]))

    def noise_variance(self, output: int = 0) -> float:
        """Estimated variance of the output's noise (inf until there are more samples than parameters)."""
        dof = self.count - self.n
        return self.sum_sq[output] / dof if dof > 0 else math.inf

    def value(self, tau: float, output: int = 0) -> float:
        return self.value_basis(self.basis(tau), output)

    def slope(self, tau: float, output: int = 0) -> float:
        """d value / d tau (per s)."""
        x, theta = tau / self.scale, self._theta[output]
        return sum(k * theta[k] * x ** (k - 1) for k in range(1, self.n)) / self.scale

    def value_variance(self, tau: float, output: int = 0) -> float:
        phi = self.basis(tau)
        quad = sum(map(mul, phi, [sum(map(mul, row, phi)) for row in self._p]))
        return quad * max(self.noise_variance(output), 0.0)


class PaperRLS(GatedEstimator):
    """The paper's estimator: x, y linear and z quadratic in time (section 3.2). x and y share one
    2-parameter RLS (same regressors, same covariance), z has its own 3-parameter one."""

    def __init__(self, config: EstimatorConfig):
        self.config = config
        lam = config.forgetting
        self.linear = RecursiveLeastSquares(1, forgetting=lam, outputs=2)  # x, y
        self.quadratic = RecursiveLeastSquares(2, forgetting=lam)  # z
        self.reset()

    def reset(self) -> None:
        self.linear.reset()
        self.quadratic.reset()
        self.t0: float | None = None
        self.rejected = 0
        self._init_gate()

    @property
    def samples(self) -> int:
        return self.linear.count

    def _update(self, t: float, position: np.ndarray) -> bool:
        """One measurement through the residual gate (armed after gate_after samples)."""
        if self.t0 is None:
            self.t0 = t
        phi = self.quadratic.basis(t - self.t0)  # [1, tau, tau²] (scaled); the linear fits use [1, tau]
        x, y, z = position.tolist()
        if self.samples >= self.config.gate_after and self._outlier(phi, x, y, z):
            self.rejected += 1
            return False
        self.linear.update_basis(phi[:2], (x, y))
        self.quadratic.update_basis(phi, (z,))
        return True

    def _outlier(self, phi: list[float], x: float, y: float, z: float) -> bool:
        """A residual beyond gate_sigma times the fit's noise (with the measurement sigma as a floor)."""
        floor_sq = self.config.measurement_sigma ** 2
        lin = phi[:2]
        for rls, output, value, basis in ((self.linear, 0, x, lin), (self.linear, 1, y, lin),
                                          (self.quadratic, 0, z, phi)):
            noise = rls.noise_variance(output)
            sigma = math.sqrt((noise if math.isfinite(noise) else 0.0) + floor_sq)
            if abs(value - rls.value_basis(basis, output)) > self.config.gate_sigma * sigma:
                return True
        return False

    def predict_crossing(self, t_now: float, plane_x: float) -> HitPrediction | None:
        """Where the fitted path crosses x = plane_x, and when (from t_now). None if it never does."""
        if self.samples < 3:
            return None
        lin, quad = self.linear, self.quadratic
        # x(tau) = a0 + a1 tau/scale: one linear equation.
        a0, a1 = lin._theta[0]
        if a1 >= 0.0:  # not approaching the robot
            return None
        tau = (plane_x - a0) / a1 * lin.scale
        t_hit = self.t0 + tau
        point = np.array([plane_x, lin.value(tau, 1), quad.value(tau)])
        vx = lin.slope(tau, 0)
        sigma_t = math.sqrt(lin.value_variance(tau, 0)) / abs(vx)
        sy = math.sqrt(lin.value_variance(tau, 1) + (lin.slope(tau, 1) * sigma_t) ** 2)
        sz = math.sqrt(quad.value_variance(tau) + (quad.slope(tau) * sigma_t) ** 2)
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
        self._jacobian_dt: float | None = None

    def predict_x(self, u=0) -> None:
        self.x = rk4_step(self.forces, self.x, self.dt)

    def set_jacobian(self, dt: float) -> None:
        """F = the state-transition Jacobian of one step of dt s at the current state, in place: with
        D = d a / d v = -k (|v| I + v v^T / |v|) (drag linearised about v), d p/d v = I dt + D dt²/2 and
        d v/d v = I + D dt; the bias enters as dt²/2 (position) and dt (velocity); the rest is I."""
        f = self.F
        if dt != self._jacobian_dt:  # the constant blocks, rewritten only when the step changes
            f[:] = np.eye(9)
            f[:3, 6:] = np.eye(3) * 0.5 * dt * dt
            f[3:6, 6:] = np.eye(3) * dt
            self._jacobian_dt = dt
        vx, vy, vz = self.x[3:6].tolist()
        speed = math.sqrt(vx * vx + vy * vy + vz * vz)
        inv = -self.forces.k_drag / speed if speed > 1e-9 else 0.0
        diag = -self.forces.k_drag * speed
        dxx, dyy, dzz = diag + inv * vx * vx, diag + inv * vy * vy, diag + inv * vz * vz
        dxy, dxz, dyz = inv * vx * vy, inv * vx * vz, inv * vy * vz
        h = 0.5 * dt * dt
        f[_VELOCITY_BLOCKS] = (dt + h * dxx, h * dxy, h * dxz, h * dxy, dt + h * dyy, h * dyz, h * dxz, h * dyz,
                               dt + h * dzz, 1.0 + dt * dxx, dt * dxy, dt * dxz, dt * dxy, 1.0 + dt * dyy, dt * dyz,
                               dt * dxz, dt * dyz, 1.0 + dt * dzz)


# Rows and columns of the velocity-dependent entries of F: d p/d v (rows 0-2), d v/d v (rows 3-5), v columns.
_VELOCITY_BLOCKS = (np.repeat(np.arange(6), 3), np.tile(np.arange(3, 6), 6))


def _quadratic_form(m: list[list[float]], y: list[float]) -> float:
    """y^T m y for a 3x3 m."""
    return sum(y[i] * (m[i][0] * y[0] + m[i][1] * y[1] + m[i][2] * y[2]) for i in range(3))


def _inverse_3x3(m: list[list[float]]) -> list[list[float]]:
    """Inverse of a 3x3 matrix by cofactors (a numpy.linalg call costs ~5 us on this size)."""
    (a, b, c), (d, e, f), (g, h, i) = m
    co = (e * i - f * h, f * g - d * i, d * h - e * g)
    det = a * co[0] + b * co[1] + c * co[2]
    r = 1.0 / det
    return [[co[0] * r, (c * h - b * i) * r, (b * f - c * e) * r],
            [co[1] * r, (a * i - c * g) * r, (c * d - a * f) * r],
            [co[2] * r, (b * g - a * h) * r, (a * e - b * d) * r]]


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
    return np.array(rk4_tuple(forces, tuple(x.tolist()), dt))


def flight_to_plane(forces: ForceModel, x: tuple, plane_x: float, max_step: float, guess: float | None = None,
                    horizon: float = 1.0) -> tuple[float, tuple] | None:
    """(time s, state) at which the (p, v, b) state x first reaches the plane x = plane_x moving toward -x,
    or None beyond `horizon` s.

    Newton on the arrival time T: integrate RK4 to T in equal steps of at most `max_step`; when the miss is
    within 5 ms of flight, finish along the end state's velocity and acceleration (off by jerk * dt³/6,
    < 1 um), otherwise correct T and integrate again (from a warm `guess`, the previous tick's answer,
    one pass is the rule). The flight is smooth (drag's time constant ~0.7 s), so a few long RK4 steps are
    accurate to well under 0.1 mm (tested against a fine reference)."""
    if x[3] >= 0.0 or x[0] < plane_x:
        return None
    T = guess if guess is not None and guess > 0.0 else (x[0] - plane_x) / -x[3]
    for _ in range(8):
        if not 0.0 < T <= horizon:
            return None
        steps = max(1, math.ceil(T / max_step - 1e-9))
        h, end = T / steps, x
        for _ in range(steps):
            end = rk4_tuple(forces, end, h)
        px, py, pz, vx, vy, vz, bx, by, bz = end
        if vx >= 0.0:
            return None
        dt = (plane_x - px) / vx  # s still to fly (negative: past the plane)
        if abs(dt) <= 5e-3:
            ax, ay, az = forces.accel(vx, vy, vz)
            ax, ay, az = ax + bx, ay + by, az + bz
            dt = (plane_x - px - 0.5 * ax * dt * dt) / vx  # the quadratic's root near the linear one
            return T + dt, (plane_x, py + vy * dt + 0.5 * ay * dt * dt, pz + vz * dt + 0.5 * az * dt * dt,
                            vx + ax * dt, vy + ay * dt, vz + az * dt, bx, by, bz)
        T += dt
    return None


PER_AXIS = np.kron(np.ones((2, 2)), np.eye(3))  # couples p_i with v_i only


def process_noise(dt: float, config: EstimatorConfig) -> np.ndarray:
    """Q of one step of dt s, built with numpy (what filter_updates.ekf_process_noise replaces): white
    acceleration on (p, v) per axis, a random walk of b."""
    g = np.concatenate((np.full(3, 0.5 * dt * dt), np.full(3, dt)))
    q = np.zeros((9, 9))
    q[:6, :6] = np.outer(g, g) * config.process_accel_sigma ** 2 * PER_AXIS
    q[6:, 6:] = np.eye(3) * config.bias_accel_sigma**2 * dt
    return q


def start_state(t0: float, p0: np.ndarray, t: float, position: np.ndarray,
                config: EstimatorConfig) -> tuple[np.ndarray, np.ndarray]:
    """The filter's first (x, P) from its first two measurements, built with numpy (what
    filter_updates.ekf_start replaces): finite-difference velocity, no bias."""
    dt = max(t - t0, 1e-3)
    r = config.measurement_sigma ** 2
    x = np.concatenate((position, (position - p0) / dt, np.zeros(3)))
    p = np.diag([r] * 3 + [4 * r / dt**2] * 3 + [core.START_BIAS_VAR] * 3)
    return x, p


class DragKalman(core.DragKalman):
    """The drag-aware EKF with filterpy doing its predict (and numpy its start, process noise, update and crossing),
    on the core filter's bookkeeping: what the compiled kernels replace, and nothing else."""

    def __init__(self, config: EstimatorConfig, ball: BallConfig):
        super().__init__(config, ball)
        self.ekf = DragEKF(self.forces)

    def _start(self, t: float, position: np.ndarray) -> None:
        x, p = start_state(*self.first, t, position, self.config)
        self.x[:], self.P[:] = x, p
        self.t_last, self.started = t, True
        self.ekf.x, self.ekf.P, self.ekf.R = x.copy(), p.copy(), self.R.copy()

    def _propagate(self, t: float) -> None:
        dt = t - self.t_last
        if dt <= 0.0:
            return
        ekf = self.ekf
        ekf.dt = dt
        ekf.set_jacobian(dt)
        ekf.Q = process_noise(dt, self.config)
        ekf.predict()  # filterpy: x by predict_x (the force law), P = F P F^T + Q
        self.t_last = t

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
        self._propagate(t)
        ekf = self.ekf
        innovation = position - ekf.x[:3]
        s_inv = _inverse_3x3((ekf.P[:3, :3] + ekf.R).tolist())
        gated = self.count >= self.config.gate_after
        if gated and _quadratic_form(s_inv, innovation.tolist()) > self.config.gate_chi2:
            self.rejected += 1
            return False
        s_inv = np.array(s_inv)
        # The Kalman update for a measurement of the position alone (H = [I 0 0]): K = P H^T S^-1 is
        # P's first three columns times S^-1, already inverted for the gate; filterpy's general update
        # would form H products and copy its inputs, three times the cost of these lines.
        gain = ekf.P[:, :3] @ s_inv
        ekf.x = ekf.x + gain @ innovation
        p = ekf.P - gain @ ekf.P[:3, :]
        ekf.P = 0.5 * (p + p.T)  # symmetric to rounding
        self.count += 1
        return True

    def predict_crossing(self, t_now: float, plane_x: float) -> HitPrediction | None:
        """Fly the filter's state forward to x = plane_x; None if it never gets there (1 s)."""
        if not self.started:
            return None
        warm = self._arrival
        guess = warm[1] - (self.t_last - warm[0]) if warm is not None and warm[2] == plane_x else None
        found = flight_to_plane(self.forces, tuple(self.ekf.x.tolist()), plane_x, self.config.predict_step, guess)
        if found is None:
            self._arrival = None
            return None
        elapsed, end = found
        self._arrival = (self.t_last, elapsed, plane_x)
        sigma, sigma_t = self._crossing_sigma(elapsed)
        confident = self.count >= self.config.min_samples and max(sigma[1:]) <= self.config.max_sigma
        return HitPrediction(np.array((plane_x, end[1], end[2])), self.t_last + elapsed - t_now, sigma, sigma_t,
                             self.count, confident)

    def _crossing_sigma(self, horizon: float) -> tuple[np.ndarray, float]:
        """Linearised (constant-velocity) spread of the crossing point over `horizon` s."""
        p = self.ekf.P.tolist()
        v = self.ekf.x[3:6].tolist()
        h = horizon
        var = [max(p[i][i] + h**2 * p[i + 3][i + 3] + h**4 / 4 * p[i + 6][i + 6] + 2 * h * p[i][i + 3]
                   + h**2 * p[i][i + 6] + h**3 * p[i + 3][i + 6], 0.0) for i in range(3)]
        sigma_t = math.sqrt(var[0]) / max(abs(v[0]), 1e-6)
        sy = math.sqrt(var[1] + (v[1] * sigma_t) ** 2)
        sz = math.sqrt(var[2] + (v[2] * sigma_t) ** 2)
        return np.array([0.0, sy, sz]), sigma_t
