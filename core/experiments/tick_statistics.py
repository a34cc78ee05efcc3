"""The compiled per-tick bookkeeping of a trial (numba, cached once per machine): the running statistics of the
row and the state's sanity check, on arrays a trial allocates once.

The same float operations in the same order as the plain-Python statistics they replaced (tests/test_kernels.py
keeps that version as the oracle), but for squares: x * x here, libm's pow(x, 2.0) for the reference's x ** 2, one
ulp apart now and then in the jerk and tracking sums (equal on the test's real trials). The bat speed they are
handed comes from Robot.bat_point_speed, equal to the numpy Jacobian product to rounding.
"""

from __future__ import annotations

import math

from ..compile_cache import njit  # numba's, its cache once per machine

# Slots of the accumulator array
MIN_GAP, PEAK_TAU_RATE, JERK_SQ, TRACK_SQ, SWING_TICKS, PEAK_BAT_SPEED, BAT_SPEED_AT_IMPACT, HAS_PREV_TAU, \
    HAS_PREV_QDD, COMMANDS = range(10)
ACCUMULATORS = 10
# sanity codes: OK, a non-finite value, or STOP + j (joint j beyond its stop)
SANE, NOT_FINITE, STOP = 0, 1, 2


@njit(cache=True)
def new_accumulators(acc):
    """The accumulators of a trial before its first tick."""
    acc[:] = 0.0
    acc[MIN_GAP] = math.inf
    acc[BAT_SPEED_AT_IMPACT] = math.nan


@njit(cache=True)
def tick_statistics(acc, peak_ratio, prev_tau, prev_qdd, tau_max, ring, ring_t, t, dt, gap, q_d, qd_d, qdd_d, q,
                    tau, keep_command, touched, swing, at_impact, bat_speed):
    """One tick's figures: the smallest gap (m), the command kept in the ring of the last three (t, q_d, qd_d,
    qdd_d) while `keep_command`, peak |tau| / tau_max per joint, the peak torque rate (N m/s, until `touched`),
    and during the swing the bat speed's peak (m/s, measured `bat_speed`), the jerk and tracking sums; at the
    first tick after the planned impact (`at_impact`) its bat speed instead."""
    acc[MIN_GAP] = min(acc[MIN_GAP], gap)
    if keep_command:
        n = int(acc[COMMANDS])
        if n == 3:  # the ring is full: drop the oldest
            for k in range(2):
                ring_t[k] = ring_t[k + 1]
                ring[k, :, :] = ring[k + 1, :, :]
            n = 2
        ring_t[n] = t
        for j in range(4):
            ring[n, 0, j], ring[n, 1, j], ring[n, 2, j] = q_d[j], qd_d[j], qdd_d[j]
        acc[COMMANDS] = n + 1
    for j in range(4):
        peak_ratio[j] = max(peak_ratio[j], abs(tau[j]) / tau_max[j])
    if acc[HAS_PREV_TAU] != 0.0 and not touched:
        rate = abs(tau[0] - prev_tau[0])
        for j in range(1, 4):
            rate = max(rate, abs(tau[j] - prev_tau[j]))
        acc[PEAK_TAU_RATE] = max(acc[PEAK_TAU_RATE], rate / dt)
    for j in range(4):
        prev_tau[j] = tau[j]
    acc[HAS_PREV_TAU] = 1.0
    if at_impact:
        acc[BAT_SPEED_AT_IMPACT] = bat_speed
        return
    if swing:
        acc[PEAK_BAT_SPEED] = max(acc[PEAK_BAT_SPEED], bat_speed)
        if acc[HAS_PREV_QDD] != 0.0:
            s = 0.0
            for j in range(4):
                s += ((qdd_d[j] - prev_qdd[j]) / dt) ** 2
            acc[JERK_SQ] += s
        for j in range(4):
            prev_qdd[j] = qdd_d[j]
        acc[HAS_PREV_QDD] = 1.0
        s = 0.0
        for j in range(4):
            s += (q_d[j] - q[j]) ** 2
        acc[TRACK_SQ] += s
        acc[SWING_TICKS] += 1.0


@njit(cache=True)
def sanity(q, qd, ball_p, q_min, q_max, slack):
    """SANE, NOT_FINITE (a joint angle, rate or the ball's position, 3 floats), or STOP + j for the first joint j
    more than `slack` rad beyond a stop."""
    for a in (q, qd):
        for i in range(a.shape[0]):
            if not math.isfinite(a[i]):
                return NOT_FINITE
    for i in range(3):
        if not math.isfinite(ball_p[i]):
            return NOT_FINITE
    for j in range(q.shape[0]):
        if q[j] < q_min[j] - slack or q[j] > q_max[j] + slack:
            return STOP + j
    return SANE

