"""The compiled per-tick arithmetic of the world (numba, cached once per machine): the PD law and the torque
handed to PyBullet after the rotors' share, on 4-vectors, between Pinocchio's calls from Python (elementwise, in the
order of the numpy lines they replaced: the same torques bit for bit); the speed of a bat point from Pinocchio's
frame Jacobian (summed in loop order, not BLAS's: equal to rounding); the hand's inverse kinematics l_HT^-1 of every
swing tick (libm's hypot and x * x where the plain Python it replaced has CPython's hypot and pow: a few ulp).
"""

from __future__ import annotations

import math

from ..compile_cache import njit  # numba's, its cache once per machine


@njit(cache=True)
def pd_law(q, qd, q_d, qd_d, kp, kd, gravity, tau_min, tau_max, tau):
    """tau = clip(kp (q_d - q) + kd (qd_d - qd) + gravity, tau_min, tau_max) (N m), into tau."""
    for j in range(q.shape[0]):
        t = (q_d[j] - q[j]) * kp[j] + (qd_d[j] - qd[j]) * kd[j] + gravity[j]
        tau[j] = min(max(t, tau_min[j]), tau_max[j])


@njit(cache=True)
def minus_rotor_share(tau, armature, qdd, applied):
    """applied = tau - armature qdd (N m): the joint torque less what the rotors absorb."""
    for j in range(tau.shape[0]):
        applied[j] = tau[j] - armature[j] * qdd[j]


@njit(cache=True)
def bat_point_speed(j6, offset, qd):
    """|v| (m/s) of the bat point at `offset` (m) from the bat frame's origin: v = (J_v - [offset]x J_w) qd, with the
    frame's 6 x 4 Jacobian j6 (linear rows first) and `offset` in the same axes (LOCAL_WORLD_ALIGNED: the world's;
    LOCAL: the frame's own), as Robot.bat_jacobian's first four columns times qd."""
    ox, oy, oz = offset[0], offset[1], offset[2]
    sq = 0.0
    for r in range(3):
        v = 0.0
        for j in range(4):
            wx, wy, wz = j6[3, j], j6[4, j], j6[5, j]
            cross = (-oz * wy + oy * wz, oz * wx - ox * wz, -oy * wx + ox * wy)[r]  # [offset]x J_w
            v += (j6[r, j] - cross) * qd[j]
        sq += v * v
    return math.sqrt(sq)


NO_SOLUTION = -2  # hand_solution: the elbow branch has no solution (the point is inside the elbow offset)
WITHIN_LIMITS = -1  # hand_solution: a solution, inside every range checked


@njit(cache=True)
def _wrap_angle(x):
    """math.remainder(x, 2 pi) for |x| <= 2 pi, exactly (Sterbenz: x -+ 2 pi is exact there); numba has no
    math.remainder. A tie (|x| = pi) stays, as the remainder's round-half-even quotient 0 leaves it."""
    two_pi = 2.0 * math.pi
    if x > math.pi:
        return x - two_pi
    if x < -math.pi:
        return x + two_pi
    return x


@njit(cache=True)
def hand_solution(point, q1, q2, upper_arm, a, sign, lo5, hi5, check, out):
    """l_HT^-1 (the paper's eq. 13) on one elbow branch: (q1, q2, q3, q4, q5) (rad, rad, rad, rad, m) into out (5,)
    that put the bat point at `point` (3,) (m, world) with the shoulder at (q1, q2), the upper arm `upper_arm` m long
    and the elbow offset `a` m, on the branch whose rho has the sign `sign` (+1 or -1).

    Returns NO_SOLUTION, WITHIN_LIMITS, or (with `check`) the index 0-4 of the coordinate furthest beyond its range
    [lo5, hi5] (by more than 1e-12)."""
    x, y, z = point[0], point[1], point[2]
    c1, s1, c2, s2 = math.cos(q1), math.sin(q1), math.cos(q2), math.sin(q2)
    # v = T^T (r_b - r_SW), with T's columns x2, y2, z2 (the upper arm's rotation) and r_SW = L_u z2.
    vx = c1 * c2 * x + s1 * c2 * y - s2 * z
    vy = -s1 * x + c1 * y
    vz = c1 * s2 * x + s1 * s2 * y + c2 * z - upper_arm
    rho_abs = math.hypot(vx, vy)
    rho = sign * rho_abs
    q3 = math.atan2(sign * vy, sign * vx) if rho_abs > 1e-12 else 0.0
    w_sq = (rho - a) * (rho - a) + vz * vz
    if w_sq < a * a:
        return NO_SOLUTION
    q5 = math.sqrt(w_sq - a * a)
    q4 = _wrap_angle(math.atan2(rho - a, vz) + math.atan2(a, q5))
    out[0], out[1], out[2], out[3], out[4] = q1, q2, q3, q4, q5
    worst, excess = WITHIN_LIMITS, 0.0
    if check:
        for j in range(5):
            e = max(lo5[j] - out[j], out[j] - hi5[j])
            if e > excess + 1e-12:
                worst, excess = j, e
    return worst


@njit(cache=True)
def ball_acceleration(k_drag, k_lift, radius, lift_slope, lift_max, gravity, vx, vy, vz, wx, wy, wz):
    """THE force law (ball.ForceModel.accel's body, compiled: the throws' flight and the simulated ball both run it):
    the acceleration (m/s^2) at velocity (vx, vy, vz) m/s and spin (wx, wy, wz) rad/s from gravity (m/s^2), quadratic
    drag (a = -k_drag |v| v, 1/m) and Magnus (a = k_lift C_L |v|^2 along w x v, C_L = min(lift_slope r |w| / |v|,
    lift_max) for the radius r m)."""
    speed = math.sqrt(vx * vx + vy * vy + vz * vz)
    d = k_drag * speed
    ax, ay, az = -d * vx, -d * vy, -d * vz - gravity
    if k_lift != 0.0 and speed > 1e-9:
        cx, cy, cz = wy * vz - wz * vy, wz * vx - wx * vz, wx * vy - wy * vx  # w x v
        cross = math.sqrt(cx * cx + cy * cy + cz * cz)
        if cross > 1e-12:
            spin = math.sqrt(wx * wx + wy * wy + wz * wz)
            c_lift = min(lift_slope * radius * spin / speed, lift_max)
            f = k_lift * c_lift * speed * speed / cross
            ax, ay, az = ax + f * cx, ay + f * cy, az + f * cz
    return ax, ay, az


@njit(cache=True)
def air_force(k_drag, k_lift, radius, lift_slope, lift_max, mass, gravity, vx, vy, vz, wx, wy, wz):
    """The aerodynamic force (N, world) on the ball: its mass (kg) times the force law's acceleration
    (ball_acceleration), less gravity (m/s^2, which PyBullet applies itself)."""
    ax, ay, az = ball_acceleration(k_drag, k_lift, radius, lift_slope, lift_max, gravity, vx, vy, vz, wx, wy, wz)
    return mass * ax, mass * ay, mass * (az + gravity)


@njit(cache=True)
def late_break_acceleration(onset, bx, by, bz, t0, t1):
    """THE late break's term of the force law (ball.LateBreak; the throws' flight and the simulated ball both run
    it): the extra constant acceleration (bx, by, bz) m/s^2 switched on at `onset` s after release, averaged over the
    interval [t0, t1] s (t1 = t0: its value at t0, on from t0 >= onset). The mean over a physics step is the share of
    the step after the onset times the acceleration, so a step that straddles the onset gets the exact impulse."""
    if t1 <= t0:
        share = 1.0 if t0 >= onset else 0.0
    else:
        share = min(max((t1 - onset) / (t1 - t0), 0.0), 1.0)
    return share * bx, share * by, share * bz


@njit(cache=True)
def air_force_with_break(k_drag, k_lift, radius, lift_slope, lift_max, mass, gravity, vx, vy, vz, wx, wy, wz,
                         onset, bx, by, bz, t0, t1):
    """air_force plus the mass times the late break's mean acceleration over the step [t0, t1] s
    (late_break_acceleration): the force (N, world) on a ball whose throw breaks late."""
    fx, fy, fz = air_force(k_drag, k_lift, radius, lift_slope, lift_max, mass, gravity, vx, vy, vz, wx, wy, wz)
    ex, ey, ez = late_break_acceleration(onset, bx, by, bz, t0, t1)
    return fx + mass * ex, fy + mass * ey, fz + mass * ez
