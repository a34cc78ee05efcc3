"""The compiled part of the planner's 1 kHz path (numba, cached once per machine): the times the dynamics check
samples; a polynomial plan's evaluation and its HT re-plan's shift; and a polynomial swing's whole tick
(polynomial_tick: the hand posture, the re-plan, the check's times and the plan's values there, the command, and the
dynamics check of dynamics_check.check_samples), one call. Its state is one record (TICK_STATE), which the planner's
command, hitting posture and previous command are views of.

The same float operations as the numpy code they replaced (elementwise), so their figures are the same bit for bit,
but for a polynomial's value: numpy's product of the powers of t with the coefficients adds in BLAS's order, this
loop in ascending powers (within the sum's rounding bound, tests/test_kernels.py).
"""

from __future__ import annotations

import math

import numpy as np

from ..compile_cache import njit  # numba's, its cache once per machine
from ..world.arm_kinematics import WITHIN_LIMITS, hand_solution, hitting_solution
from .dynamics_check import check_samples

SHIFT_NOT_FINITE = -3  # polynomial_tick: the re-plan's shift is not finite (hand_solution's statuses are -2 to 4)

# A polynomial swing tick's state, one record: the hitting posture q_b (q1..q4 rad, q5 m), the new posture's scratch
# (5), the re-plan's shift (4, rad), the previous command (4, rad) and the command (q, qd, qdd of 4 joints: rad,
# rad/s, rad/s^2); the arm's constants of l^-1 (the upper arm's length and the elbow offset, m; the elbow and
# shoulder branches' signs; the ranges of q1..q4 rad, q5 m; the held q2, rad); whether a re-plan solves the full
# l^-1 (the planner's mode "ht", q1 moving too) or l_HT^-1 (1, 0); the swing's end (s, swing time) and the tick (s);
# the number of samples of the remaining plan a tick checks; which of the two stacks is in force (0 or 1).
TICK_STATE = np.dtype([("q_b", np.float64, 5), ("hand", np.float64, 5), ("shift", np.float64, 4),
                       ("q_prev", np.float64, 4), ("command_q", np.float64, 4), ("command_qd", np.float64, 4),
                       ("command_qdd", np.float64, 4), ("upper_arm", np.float64), ("elbow_offset", np.float64),
                       ("sign", np.float64), ("shoulder", np.float64), ("lo5", np.float64, 5),
                       ("hi5", np.float64, 5), ("q2", np.float64), ("replan_all", np.int64), ("end", np.float64),
                       ("tick", np.float64), ("samples", np.int64), ("live", np.int64)], align=True)


@njit(cache=True)
def power_values(stack, times, out):
    """out[a] = sum_i times[a]^i stack[i] for each time (s): a polynomial's q, qd, qdd and jerk blocks at once from its
    power-basis stack (m, 4n), summed in ascending powers with t^i built by repeated products (numpy's product of the
    powers with the stack runs in BLAS's order: equal to rounding). out is (len(times), 4n)."""
    m, width = stack.shape
    for a in range(times.shape[0]):
        t = times[a]
        for c in range(width):
            out[a, c] = stack[0, c]
        power = 1.0
        for i in range(1, m):
            power *= t
            for c in range(width):
                out[a, c] += power * stack[i, c]


@njit(cache=True)
def shifted_stack(stack, end_stack, shift, out):
    """out = stack + end_stack's column d times shift, block by block: the stack of the same boundary problem with the
    end position moved by shift (n,) rad, for stack (m, 4n) and end_stack (m, 4) (elementwise, as the numpy line it
    replaced: the same numbers bit for bit). True when every shift is finite."""
    m, width = stack.shape
    n = shift.shape[0]
    finite = True
    for j in range(n):
        finite = finite and math.isfinite(shift[j])
    for i in range(m):
        for d in range(width // n):
            for j in range(n):
                out[i, d * n + j] = stack[i, d * n + j] + end_stack[i, d] * shift[j]
    return finite


@njit(cache=True)
def check_times(s, end, tick, offset, stride, n, out):
    """The swing times (s) one tick's dynamics check samples, into out: s itself, then up to n of the remaining plan,
    s + tick (1 + offset + stride k) for k = 0..n-1 while <= end (the grid that rotates by one tick per tick, as the
    Python generator it replaced: the same floats). Returns how many."""
    out[0] = s
    count = 1
    for k in range(n):
        t = s + tick * (1 + offset + stride * float(k))
        if t > end:
            break
        out[count] = t
        count += 1
    return count


@njit(cache=True)
def polynomial_tick(state, point, replan, command, s, offset, stride, stacks, end_stack, times, values, joints,
                    limits, scratch, work):
    """One tick of a polynomial swing at swing time s (s), on `state` (a one-record TICK_STATE array) and the two
    power-basis stacks (2, m, 16) of which state's `live` is in force (end_stack (m, 4): the end position's column).

    With `replan`, the posture of the estimate's `point` (3, m) into the state's hand: l_HT^-1 with the shoulder at
    q_b's q1, q2 (hand_solution), or in state's `replan_all` the full l^-1 with q2 held (hitting_solution); limits
    checked, on the swing's branch. The re-planned stack (shifted_stack: q_b's HT joints, and with replan_all q1,
    moved to the new posture's) goes into the other stack, then in force, and q_b's moved joints and q5 become the
    posture's. With `command`, then the check's times into times (check_times, with the grid's `offset` and
    `stride` in ticks), the values of the stack in force there into values (power_values), the command, and the
    check of the values' rows (command_and_check, by the check's joints and limits, into its scratch and work).

    Returns (WITHIN_LIMITS, the number of times, whether nothing broke a limit), or, with nothing but the scratch
    changed, the posture's status (hand_solution's or hitting_solution's: no re-plan possible) or SHIFT_NOT_FINITE.
    HT is joints 3 and 4 (columns 2, 3)."""
    st = state[0]
    q_b, hand, shift = st.q_b, st.hand, st.shift
    live = st.live
    if replan:
        if st.replan_all:
            status = hitting_solution(point, st.q2, st.shoulder, st.upper_arm, st.elbow_offset, st.sign, st.lo5,
                                      st.hi5, True, hand)
        else:
            status = hand_solution(point, q_b[0], q_b[1], st.upper_arm, st.elbow_offset, st.sign, st.lo5, st.hi5,
                                   True, hand)
        if status != WITHIN_LIMITS:
            return status, 0, False
        for j in range(shift.shape[0]):
            shift[j] = 0.0
        if st.replan_all:
            shift[0] = hand[0] - q_b[0]
        shift[2] = hand[2] - q_b[2]
        shift[3] = hand[3] - q_b[3]
        if not shifted_stack(stacks[live], end_stack, shift, stacks[1 - live]):
            return SHIFT_NOT_FINITE, 0, False
        live = 1 - live
        st.live = live
        if st.replan_all:
            q_b[0] = hand[0]
        q_b[2], q_b[3], q_b[4] = hand[2], hand[3], hand[4]
    if not command:
        return WITHIN_LIMITS, 0, True
    k = check_times(s, st.end, st.tick, offset, stride, st.samples, times)
    power_values(stacks[live], times[:k], values[:k])
    return WITHIN_LIMITS, k, command_and_check(state, values, k, joints, limits, scratch, work)


@njit(cache=True)
def command_and_check(state, values, k, joints, limits, scratch, work):
    """The previous command (the state's command_q) into its q_prev, values' row 0 (q, qd, qdd in columns [0, nv),
    [nv, 2 nv), [2 nv, 3 nv): rad, rad/s, rad/s^2) into the command, and the dynamics check of values' k rows,
    recorded, with the command's step from q_prev over one tick (dynamics_check.check_samples). True when nothing
    broke a limit."""
    st = state[0]
    nv = joints.shape[0]
    for j in range(nv):
        st.q_prev[j] = st.command_q[j]
        st.command_q[j], st.command_qd[j], st.command_qdd[j] = values[0, j], values[0, nv + j], values[0, 2 * nv + j]
    return check_samples(joints, limits, values, k, st.q_prev, st.tick, True, scratch, work)
