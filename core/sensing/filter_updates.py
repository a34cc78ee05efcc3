"""The compiled 1 kHz estimator kernels (numba, cached once per machine): the paper's RLS and the drag EKF, each
one call per measurement and one per crossing prediction, on state arrays the estimator allocates once.

RLS: the same float operations in the same order as the plain-Python reference (tests/estimation_reference.py:
sums from the left, Sherman-Morrison as written there), so the fits and predicted points are the same bit for bit;
the prediction's sigmas square by x * x where the reference's x ** 2 is libm's pow(x, 2.0), which rounds apart
from it by one ulp now and then. Kalman: filterpy's
predict (P = F P F^T + Q) and the position-only update, written as loops; the matrix products are summed in
another order than BLAS's, so they agree with the reference to float rounding (~1e-16 relative per step).
"""

from __future__ import annotations

import math

from ..compile_cache import njit  # numba's, its cache once per machine
from ..world.ball import GRAVITY

# ---- RLS ------------------------------------------------------------------------------------------------------
# counts: [samples of the linear fit (x, y), samples of the quadratic (z)]


@njit(cache=True)
def rls_update(p, theta, sum_sq, count, phi, n, y0, y1, lam, scratch):
    """One Sherman-Morrison update of an n-parameter RLS with 1 or 2 outputs (theta rows) sharing P at the
    regressors phi[:n]; ys = (y0, y1). Returns the new sample count. `scratch` (>= 2n) holds P phi and the gain."""
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += p[i, j] * phi[j]
        scratch[i] = acc
    quad = 0.0
    for i in range(n):
        quad += phi[i] * scratch[i]
    den = lam + quad
    for i in range(n):
        scratch[n + i] = scratch[i] / den
    count += 1
    for o in range(theta.shape[0]):
        fit = 0.0
        for i in range(n):
            fit += phi[i] * theta[o, i]
        err = (y0 if o == 0 else y1) - fit
        for i in range(n):
            theta[o, i] = theta[o, i] + scratch[n + i] * err
        if count > n:
            sum_sq[o] += err * err / (1.0 + quad)
    for i in range(n):
        for j in range(n):
            p[i, j] = (p[i, j] - scratch[n + i] * scratch[j]) / lam
    return count


@njit(cache=True)
def _noise_variance(sum_sq, o, count, n):
    dof = count - n
    return sum_sq[o] / dof if dof > 0 else math.inf


@njit(cache=True)
def _fit(theta, o, phi, n):
    acc = 0.0
    for i in range(n):
        acc += phi[i] * theta[o, i]
    return acc


@njit(cache=True)
def _gate_fails(theta, sum_sq, o, count, n, phi, value, floor_sq, gate_sigma):
    noise = _noise_variance(sum_sq, o, count, n)
    sigma = math.sqrt((noise if math.isfinite(noise) else 0.0) + floor_sq)
    return abs(value - _fit(theta, o, phi, n)) > gate_sigma * sigma


@njit(cache=True)
def paper_update(lin_p, lin_theta, lin_ss, quad_p, quad_theta, quad_ss, counts, tau, scale, x, y, z, armed, lam,
                 floor_sq, gate_sigma, phi, scratch):
    """One measurement (x, y, z) m at tau s since first sight through the residual gate (if `armed`), then into
    the x-y linear and the z quadratic fits. False: gated out (nothing changed)."""
    xs = tau / scale
    phi[0], phi[1], phi[2] = 1.0, xs, xs * xs
    if armed:
        if (_gate_fails(lin_theta, lin_ss, 0, counts[0], 2, phi, x, floor_sq, gate_sigma)
                or _gate_fails(lin_theta, lin_ss, 1, counts[0], 2, phi, y, floor_sq, gate_sigma)
                or _gate_fails(quad_theta, quad_ss, 0, counts[1], 3, phi, z, floor_sq, gate_sigma)):
            return False
    counts[0] = rls_update(lin_p, lin_theta, lin_ss, counts[0], phi, 2, x, y, lam, scratch)
    counts[1] = rls_update(quad_p, quad_theta, quad_ss, counts[1], phi, 3, z, 0.0, lam, scratch)
    return True


@njit(cache=True)
def _value_variance(p, sum_sq, o, count, n, phi):
    quad = 0.0
    for i in range(n):
        row = 0.0
        for j in range(n):
            row += p[i, j] * phi[j]
        quad += phi[i] * row
    return quad * max(_noise_variance(sum_sq, o, count, n), 0.0)


@njit(cache=True)
def _slope(theta, o, n, xs, scale):
    acc = 0.0
    for k in range(1, n):
        acc += k * theta[o, k] * xs ** (k - 1)
    return acc / scale


@njit(cache=True)
def paper_predict(lin_p, lin_theta, lin_ss, quad_p, quad_theta, quad_ss, counts, t0, t_now, plane_x, scale,
                  phi, out):
    """Where the fitted path crosses x = plane_x: fills out = (y, z, time to hit from t_now, sigma_y, sigma_z,
    sigma_t, vx, vy, vz: the fitted velocity there, m/s); False when the fitted x does not approach the plane."""
    a0, a1 = lin_theta[0, 0], lin_theta[0, 1]
    if a1 >= 0.0:
        return False
    tau = (plane_x - a0) / a1 * scale
    t_hit = t0 + tau
    xs = tau / scale
    phi[0], phi[1], phi[2] = 1.0, xs, xs * xs
    py, pz = _fit(lin_theta, 1, phi, 2), _fit(quad_theta, 0, phi, 3)
    vx = _slope(lin_theta, 0, 2, xs, scale)
    sigma_t = math.sqrt(_value_variance(lin_p, lin_ss, 0, counts[0], 2, phi)) / abs(vx)
    sy = math.sqrt(_value_variance(lin_p, lin_ss, 1, counts[0], 2, phi)
                   + (_slope(lin_theta, 1, 2, xs, scale) * sigma_t) ** 2)
    sz = math.sqrt(_value_variance(quad_p, quad_ss, 0, counts[1], 3, phi)
                   + (_slope(quad_theta, 0, 3, xs, scale) * sigma_t) ** 2)
    out[0], out[1], out[2], out[3], out[4], out[5] = py, pz, t_hit - t_now, sy, sz, sigma_t
    out[6], out[7], out[8] = vx, _slope(lin_theta, 1, 2, xs, scale), _slope(quad_theta, 0, 3, xs, scale)
    return True


# ---- the drag EKF on (p, v, b) --------------------------------------------------------------------------------

@njit(cache=True)
def _accel(k_drag, vx, vy, vz):
    """ForceModel.accel without spin (the filter does not see it): gravity and quadratic drag, m/s²."""
    speed = math.sqrt(vx * vx + vy * vy + vz * vz)
    d = k_drag * speed
    return -d * vx, -d * vy, -d * vz - GRAVITY


@njit(cache=True)
def rk4(k_drag, x, dt, out):
    """One RK4 step of the 9-state (p, v, b) under drag + gravity + the constant b, from x into out (may alias)."""
    px, py, pz, vx, vy, vz, bx, by, bz = x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8]
    a1x, a1y, a1z = _accel(k_drag, vx, vy, vz)
    a1x, a1y, a1z = a1x + bx, a1y + by, a1z + bz
    h = 0.5 * dt
    v2x, v2y, v2z = vx + h * a1x, vy + h * a1y, vz + h * a1z
    a2x, a2y, a2z = _accel(k_drag, v2x, v2y, v2z)
    a2x, a2y, a2z = a2x + bx, a2y + by, a2z + bz
    v3x, v3y, v3z = vx + h * a2x, vy + h * a2y, vz + h * a2z
    a3x, a3y, a3z = _accel(k_drag, v3x, v3y, v3z)
    a3x, a3y, a3z = a3x + bx, a3y + by, a3z + bz
    v4x, v4y, v4z = vx + dt * a3x, vy + dt * a3y, vz + dt * a3z
    a4x, a4y, a4z = _accel(k_drag, v4x, v4y, v4z)
    a4x, a4y, a4z = a4x + bx, a4y + by, a4z + bz
    s = dt / 6.0
    out[0] = px + s * (vx + 2 * v2x + 2 * v3x + v4x)
    out[1] = py + s * (vy + 2 * v2y + 2 * v3y + v4y)
    out[2] = pz + s * (vz + 2 * v2z + 2 * v3z + v4z)
    out[3] = vx + s * (a1x + 2 * a2x + 2 * a3x + a4x)
    out[4] = vy + s * (a1y + 2 * a2y + 2 * a3y + a4y)
    out[5] = vz + s * (a1z + 2 * a2z + 2 * a3z + a4z)
    out[6], out[7], out[8] = bx, by, bz


@njit(cache=True)
def _set_jacobian(k_drag, x, dt, f):
    """The state-transition Jacobian of one step of dt s at x (DragEKF.set_jacobian), all of it, into f (9, 9)."""
    for i in range(9):
        for j in range(9):
            f[i, j] = 1.0 if i == j else 0.0
    h = 0.5 * dt * dt
    for i in range(3):
        f[i, 6 + i] = 0.5 * dt * dt
        f[3 + i, 6 + i] = dt
    vx, vy, vz = x[3], x[4], x[5]
    speed = math.sqrt(vx * vx + vy * vy + vz * vz)
    inv = -k_drag / speed if speed > 1e-9 else 0.0
    diag = -k_drag * speed
    d = ((diag + inv * vx * vx, inv * vx * vy, inv * vx * vz),
         (inv * vx * vy, diag + inv * vy * vy, inv * vy * vz),
         (inv * vx * vz, inv * vy * vz, diag + inv * vz * vz))
    for i in range(3):
        for j in range(3):
            f[i, 3 + j] = (dt if i == j else 0.0) + h * d[i][j]
            f[3 + i, 3 + j] = (1.0 if i == j else 0.0) + dt * d[i][j]


@njit(cache=True)
def ekf_start(x, p, position, p0, dt, r, velocity_var, bias_var):
    """The filter's first state from its first two measurements (m, `dt` s apart): x = (position, the finite
    difference velocity, no bias), P diagonal (r, velocity_var, bias_var per axis). The reference's numpy build,
    entry for entry."""
    p[:, :] = 0.0
    for i in range(3):
        x[i] = position[i]
        x[3 + i] = (position[i] - p0[i]) / dt
        x[6 + i] = 0.0
        p[i, i] = r
        p[3 + i, 3 + i] = velocity_var
        p[6 + i, 6 + i] = bias_var


@njit(cache=True)
def ekf_process_noise(dt, accel_var, bias_var, q):
    """Q of one step of dt s into q (9, 9): white acceleration (variance accel_var, m^2/s^4) on (p, v) per axis,
    coupling p_i with v_i only, and a random walk of b (bias_var m^2/s^5). The same products as the reference's
    np.outer(g, g) * accel_var with g = (dt^2 / 2, dt), so the same floats."""
    half_dt_sq = 0.5 * dt * dt
    q[:, :] = 0.0
    for i in range(3):
        q[i, i] = half_dt_sq * half_dt_sq * accel_var
        q[i, 3 + i] = half_dt_sq * dt * accel_var
        q[3 + i, i] = dt * half_dt_sq * accel_var
        q[3 + i, 3 + i] = dt * dt * accel_var
        q[6 + i, 6 + i] = bias_var * dt


@njit(cache=True)
def ekf_propagate(k_drag, x, p, q, dt, f, tmp):
    """filterpy's predict with the nonlinear flight: F at the state before the step, x by RK4, P = F P F^T + Q."""
    _set_jacobian(k_drag, x, dt, f)
    rk4(k_drag, x, dt, x)
    for i in range(9):
        for j in range(9):
            acc = 0.0
            for k in range(9):
                acc += f[i, k] * p[k, j]
            tmp[i, j] = acc
    for i in range(9):
        for j in range(9):
            acc = 0.0
            for k in range(9):
                acc += tmp[i, k] * f[j, k]
            p[i, j] = acc + q[i, j]


@njit(cache=True)
def ekf_correct(x, p, r, z0, z1, z2, gated, gate_chi2, gain, tmp):
    """The position-only update through the innovation gate (if `gated`): False (x, P unchanged) when the
    Mahalanobis distance of the innovation is beyond gate_chi2. gain (9, 3), tmp (9, 9) are scratch."""
    y0, y1, y2 = z0 - x[0], z1 - x[1], z2 - x[2]
    a, b, c = p[0, 0] + r[0, 0], p[0, 1] + r[0, 1], p[0, 2] + r[0, 2]
    d, e, ff = p[1, 0] + r[1, 0], p[1, 1] + r[1, 1], p[1, 2] + r[1, 2]
    g, h, i = p[2, 0] + r[2, 0], p[2, 1] + r[2, 1], p[2, 2] + r[2, 2]
    co0, co1, co2 = e * i - ff * h, ff * g - d * i, d * h - e * g
    rr = 1.0 / (a * co0 + b * co1 + c * co2)
    s = ((co0 * rr, (c * h - b * i) * rr, (b * ff - c * e) * rr),
         (co1 * rr, (a * i - c * g) * rr, (c * d - a * ff) * rr),
         (co2 * rr, (b * g - a * h) * rr, (a * e - b * d) * rr))
    if gated:
        m = 0.0
        for k in range(3):
            yk = y0 if k == 0 else y1 if k == 1 else y2
            m += yk * (s[k][0] * y0 + s[k][1] * y1 + s[k][2] * y2)
        if m > gate_chi2:
            return False
    for row in range(9):
        for col in range(3):
            gain[row, col] = p[row, 0] * s[0][col] + p[row, 1] * s[1][col] + p[row, 2] * s[2][col]
    for row in range(9):
        x[row] = x[row] + (gain[row, 0] * y0 + gain[row, 1] * y1 + gain[row, 2] * y2)
    for row in range(9):
        for col in range(9):
            tmp[row, col] = p[row, col] - (gain[row, 0] * p[0, col] + gain[row, 1] * p[1, col]
                                           + gain[row, 2] * p[2, col])
    for row in range(9):
        for col in range(9):
            p[row, col] = 0.5 * (tmp[row, col] + tmp[col, row])
    return True


@njit(cache=True)
def flight_to_plane(k_drag, x, plane_x, max_step, guess, horizon, end):
    """The time (s) at which the state x first reaches x = plane_x moving toward -x, the state there in `end`;
    -1.0 if it does not within `horizon` s. Newton on the arrival time from `guess` (<= 0: the straight-line
    time), as the reference's flight_to_plane (see there)."""
    if x[3] >= 0.0 or x[0] < plane_x:
        return -1.0
    big_t = guess if guess > 0.0 else (x[0] - plane_x) / -x[3]
    for _ in range(8):
        if not 0.0 < big_t <= horizon:
            return -1.0
        steps = max(1, math.ceil(big_t / max_step - 1e-9))
        h = big_t / steps
        for k in range(9):
            end[k] = x[k]
        for _ in range(steps):
            rk4(k_drag, end, h, end)
        px, py, pz, vx, vy, vz, bx, by, bz = end[0], end[1], end[2], end[3], end[4], end[5], end[6], end[7], end[8]
        if vx >= 0.0:
            return -1.0
        dt = (plane_x - px) / vx
        if abs(dt) <= 5e-3:
            ax, ay, az = _accel(k_drag, vx, vy, vz)
            ax, ay, az = ax + bx, ay + by, az + bz
            dt = (plane_x - px - 0.5 * ax * dt * dt) / vx
            end[0], end[1], end[2] = plane_x, py + vy * dt + 0.5 * ay * dt * dt, pz + vz * dt + 0.5 * az * dt * dt
            end[3], end[4], end[5] = vx + ax * dt, vy + ay * dt, vz + az * dt
            return big_t + dt
        big_t += dt
    return -1.0


@njit(cache=True)
def crossing_sigma(p, x, horizon, out):
    """Linearised (constant-velocity) spread of the crossing point over `horizon` s: out = (sigma_y, sigma_z,
    sigma_t)."""
    h = horizon
    var = [0.0, 0.0, 0.0]
    for i in range(3):
        var[i] = max(p[i, i] + h**2 * p[i + 3, i + 3] + h**4.0 / 4 * p[i + 6, i + 6] + 2 * h * p[i, i + 3]
                     + h**2 * p[i, i + 6] + h**3.0 * p[i + 3, i + 6], 0.0)  # h**4.0, h**3.0: libm pow, as CPython
    sigma_t = math.sqrt(var[0]) / max(abs(x[3]), 1e-6)
    out[0] = math.sqrt(var[1] + (x[4] * sigma_t) ** 2)
    out[1] = math.sqrt(var[2] + (x[5] * sigma_t) ** 2)
    out[2] = sigma_t


@njit(cache=True)
def ekf_step(k_drag, x, p, q, r, dt, accel_var, bias_var, z0, z1, z2, gated, gate_chi2, f, tmp, gain):
    """One measurement (z0, z1, z2) m of the EKF in one call: unless dt <= 0 s, the step's Q (ekf_process_noise)
    and the predict over dt (ekf_propagate); then the update through the gate (ekf_correct, its result)."""
    if not dt <= 0.0:
        ekf_process_noise(dt, accel_var, bias_var, q)
        ekf_propagate(k_drag, x, p, q, dt, f, tmp)
    return ekf_correct(x, p, r, z0, z1, z2, gated, gate_chi2, gain, tmp)


@njit(cache=True)
def ekf_crossing(k_drag, x, p, plane_x, max_step, guess, horizon, end, sigma):
    """The crossing of x = plane_x in one call: flight_to_plane's time (s, or -1.0) and state in `end`, and, unless it
    does not cross (-1.0), crossing_sigma's spread in sigma (3,) (NaN from a diverged filter's NaN time too)."""
    elapsed = flight_to_plane(k_drag, x, plane_x, max_step, guess, horizon, end)
    if not elapsed < 0.0:
        crossing_sigma(p, x, elapsed, sigma)
    return elapsed
