"""The ball's force law (numba, cached once per machine): gravity, quadratic drag and Magnus, and a late break's
extra acceleration, run by the throws' flight and by the simulated ball alike.
"""

from __future__ import annotations

import math

from ..compile_cache import njit  # numba's, its cache once per machine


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
