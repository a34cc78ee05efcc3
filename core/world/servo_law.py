"""The servo's per-tick arithmetic (numba, cached once per machine): the PD law and the torque handed to PyBullet
after the rotors' share, on 4-vectors, between Pinocchio's calls from Python (elementwise, in the order of the numpy
lines they replaced: the same torques bit for bit).
"""

from __future__ import annotations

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
