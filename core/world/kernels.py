"""The compiled per-tick arithmetic of the world (numba, cached once per machine): the PD law and the torque
handed to PyBullet after the rotors' share, on 4-vectors, between Pinocchio's calls from Python (elementwise, in the
order of the numpy lines they replaced: the same torques bit for bit); the speed of a bat point from Pinocchio's
frame Jacobian (summed in loop order, not BLAS's: equal to rounding).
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
    """|v| (m/s) of the bat point at `offset` (m, world) from the bat frame's origin: v = (J_v - [offset]x J_w) qd,
    with the frame's 6 x 4 Jacobian j6 (LOCAL_WORLD_ALIGNED: linear rows first), as Robot.bat_jacobian's first
    four columns times qd."""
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
