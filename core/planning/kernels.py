"""The compiled part of the planner's 1 kHz path (numba, cached once per machine): the times the dynamics check
samples; a polynomial plan's evaluation and its HT re-plan's shift; a polynomial swing's whole tick (the hand
posture, the re-plan, the check's times and the plan's values there, the command, and the check: polynomial_tick)
and a Ruckig swing's (the hand posture and the re-plan by Ruckig's calculate: jerk_limited_replan_tick; the check's
times, the plan's values there, the command and the check: jerk_limited_tick), each one call of those kernels and of
batbot's C++: the check's (dynamics_glue.cpp: Pinocchio's RNEA and the usage of the limits), the Ruckig re-plan's and
the Ruckig plan's evaluation (ruckig_glue.cpp), which the kernels call by the names their addresses are registered
under.

The same float operations as the numpy code they replaced (elementwise), so their figures are the same bit for bit,
but for a polynomial's value: numpy's product of the powers of t with the coefficients adds in BLAS's order, this
loop in ascending powers (within the sum's rounding bound, tests/test_kernels.py).
"""

from __future__ import annotations

import math

import llvmlite.binding as llvm
from numba import types

from ..compile_cache import njit  # numba's, its cache once per machine
from ..world.kernels import WITHIN_LIMITS, hand_solution
from ._dynamics_glue import CHECK_FAILED, CHECK_FINE, sample_check_entry
from ._ruckig_glue import REPLAN_OK, SIDE_BY_SIDE_OK, replan_entry, side_by_side_entry

SHIFT_NOT_FINITE = -3  # polynomial_tick: the re-plan's shift is not finite (hand_solution's statuses are -2 to 4)
# jerk_limited_replan_tick's outcomes besides hand_solution's statuses other than WITHIN_LIMITS (no hand posture):
REPLANNED = 10  # the new HT segment is taken
SAME_TARGET = 11  # the hand posture's HT joints are the plan's target: the plan is kept as it is
REPLAN_LATE = 12  # the new segment would end more than a tick late: the plan is kept
REPLAN_STEP_BY_STEP = 13  # not the common case, or Ruckig did not plan: the step-by-step path takes the tick

# The dynamics check's C++ (dynamics_glue.cpp, batbot_sample_check) for the kernels: its address registered under its
# name for the machine code numba compiles (and loads from its cache: the code refers to the name, not the address).
# (check address, values, k, values' row stride, q, qd and qdd columns, q_prev, dt, record, tau, rows, margin) ->
# CHECK_FINE when nothing breaks a limit, CHECK_BROKEN when something does, CHECK_FAILED when the C++ failed.
llvm.add_symbol("batbot_sample_check", sample_check_entry())
sample_check = types.ExternalFunction("batbot_sample_check", types.int64(
    types.uintp, types.voidptr, types.int64, types.int64, types.int64, types.int64, types.int64, types.voidptr,
    types.float64, types.int64, types.voidptr, types.voidptr, types.voidptr))
# The Ruckig plan's evaluation over both segments in C++ (ruckig_glue.cpp, batbot_side_by_side), the same way:
# (SW trajectory address, HT trajectory address, HT start s, times, k, out (k, 3, 4), out's size) -> SIDE_BY_SIDE_OK,
# or SIDE_BY_SIDE_FAILED (out too small, or the C++ failed).
llvm.add_symbol("batbot_side_by_side", side_by_side_entry())
side_by_side = types.ExternalFunction("batbot_side_by_side", types.int64(
    types.uintp, types.uintp, types.float64, types.voidptr, types.int64, types.voidptr, types.int64))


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
def polynomial_tick(replan, point, q1, q2, upper_arm, a, sign, lo5, hi5, hand, q_b, stack, end_stack, shift,
                    new_stack, s, end, tick, offset, stride, n, times, values, check, q_prev, command_q, command_qd,
                    command_qdd, tau, rows, margin):
    """One tick of a polynomial swing at swing time s (s): with `replan`, l_HT^-1 of the estimate `point` (m) into
    hand (5,) (hand_solution, limits checked, the shoulder at q1, q2 rad on the branch `sign`) and the re-planned
    stack into new_stack (shifted_stack: q_b's HT joints, q_b (5,) rad, moved to the hand posture's); then the
    check's times into times (check_times) and the values of new_stack there into values (power_values). Without
    `replan`, the plan's own stack is evaluated and new_stack (scratch) is left alone. With `replan`, q_b's HT joints
    and q5 then become the hand posture's. Then the command and the check of the values' rows (command_and_check: the
    SampleCheck at address `check`, into its scratch tau, rows, margin).

    Returns (hand_solution's status or SHIFT_NOT_FINITE, the number of times, whether nothing broke a limit): a status
    other than WITHIN_LIMITS (no re-plan possible) leaves everything else untouched. The same kernels and check as the
    planner's step-by-step path, in its order, so the same numbers bit for bit. HT is joints 3 and 4 (columns 2, 3)."""
    status = WITHIN_LIMITS
    if replan:
        status = hand_solution(point, q1, q2, upper_arm, a, sign, lo5, hi5, True, hand)
        if status != WITHIN_LIMITS:
            return status, 0, False
        for j in range(4):
            shift[j] = 0.0
        shift[2] = hand[2] - q_b[2]
        shift[3] = hand[3] - q_b[3]
        if not shifted_stack(stack, end_stack, shift, new_stack):
            return SHIFT_NOT_FINITE, 0, False
    k = check_times(s, end, tick, offset, stride, n, times)
    if replan:
        power_values(new_stack, times[:k], values[:k])
    else:  # (the plan's stack is read-only: a call of its own, typed for it)
        power_values(stack, times[:k], values[:k])
    if replan:  # the re-plan taken: q_b's HT joints and q5 are the hand posture's
        q_b[2], q_b[3], q_b[4] = hand[2], hand[3], hand[4]
    fine = command_and_check(values, k, tick, check, q_prev, command_q, command_qd, command_qdd, tau, rows, margin)
    return status, k, fine


@njit(cache=True)
def jerk_limited_tick(sw, ht, ht_start, s, end, tick, offset, stride, n, times, values, check, q_prev, command_q,
                      command_qd, command_qdd, tau, rows, margin):
    """The command and check of a Ruckig swing's tick at swing time s (s), as polynomial_tick's: the check's times
    into times (check_times), the plan's (q, qd, qdd) there into values (k, 12) (side_by_side, on the SW and HT
    trajectories at addresses sw and ht, HT starting at ht_start s: per row q, qd, qdd of the four joints), then the
    command and the check (command_and_check). Returns (the number of times, whether nothing broke a limit)."""
    k = check_times(s, end, tick, offset, stride, n, times)
    if side_by_side(sw, ht, ht_start, times.ctypes, k, values.ctypes, values.size) != SIDE_BY_SIDE_OK:
        raise RuntimeError("the Ruckig glue's side_by_side failed (its output too small for the check's times)")
    return k, command_and_check(values, k, tick, check, q_prev, command_q, command_qd, command_qdd, tau, rows, margin)

# The 1 kHz Ruckig re-plan in C++ (ruckig_glue.cpp, batbot_ruckig_replan), the same way: (calculator address, input
# address, from-trajectory address, t s, qb, vb, ab, minimum duration s, out-trajectory address, durations (n + 1))
# -> REPLAN_OK, or REPLAN_IN_PYTHON (not the common case, or Ruckig did not plan).
llvm.add_symbol("batbot_ruckig_replan", replan_entry())
ruckig_replan = types.ExternalFunction("batbot_ruckig_replan", types.int64(
    types.uintp, types.uintp, types.uintp, types.float64, types.voidptr, types.voidptr, types.voidptr, types.float64,
    types.uintp, types.voidptr))


@njit(cache=True)
def jerk_limited_replan_tick(point, upper_arm, a, sign, lo5, hi5, hand, q_b, calculator, ruckig_input, sw, ht,
                             ht_start, spare, duration, c_v, c_a, target, durations, s, end, tick, offset, stride, n,
                             times, values, check, q_prev, command_q, command_qd, command_qdd, tau, rows, margin):
    """One tick of a Ruckig swing at swing time s (s) with a confident estimate's `point` (m), as the step-by-step
    path runs it (HybridPlanner._replan_ht, JerkLimitedGenerator.retarget, then jerk_limited_tick): l_HT^-1 of the
    point into hand (5,) (hand_solution, limits checked, the shoulder at q_b's q1, q2 rad, on the branch `sign`); when
    its HT joints differ from q_b's, the HT segment re-planned from the plan's state a tick ago, (max(s - tick, 0) -
    ht_start) s into the trajectory at address ht, to (the hand's q3, q4; c_v, c_a's HT joints) in >= duration -
    max(s - tick, 0) s (the plan's duration, s), by Ruckig's calculate in C++ (ruckig_replan, into the trajectory at
    address `spare`; its duration and independent durations into durations (3,), the targets via target (2,)). A
    re-plan more than a tick late is not taken. Unless so, q_b's HT joints and q5 become the hand's. Then the command
    and the check of the plan as it now is (jerk_limited_tick's, on the SW trajectory at sw and the HT one taken).

    Returns (outcome, the number of times, whether nothing broke a limit, the re-plan's lateness s): the outcome is
    REPLANNED, SAME_TARGET or REPLAN_LATE after a tick taken, or hand_solution's status (no hand posture) or
    REPLAN_STEP_BY_STEP with nothing changed but the scratch (hand, target, durations, the input, the spare)."""
    status = hand_solution(point, q_b[0], q_b[1], upper_arm, a, sign, lo5, hi5, True, hand)
    if status != WITHIN_LIMITS:
        return status, 0, False, 0.0
    outcome, lateness = SAME_TARGET, 0.0
    if not (hand[2] == q_b[2] and hand[3] == q_b[3]):  # (the retarget's comparison of the float lists)
        start = max(s - tick, 0.0)
        min_duration = max(duration - start, 0.0)
        target[0], target[1] = hand[2], hand[3]
        if ruckig_replan(calculator, ruckig_input, ht, start - ht_start, target.ctypes, c_v[2:].ctypes,
                         c_a[2:].ctypes, min_duration, spare, durations.ctypes) != REPLAN_OK:
            return REPLAN_STEP_BY_STEP, 0, False, 0.0
        lateness = max(durations[0] - min_duration, 0.0)
        if lateness > tick:
            outcome = REPLAN_LATE
        else:
            outcome, ht, ht_start = REPLANNED, spare, start
    if outcome != REPLAN_LATE:
        q_b[2], q_b[3], q_b[4] = hand[2], hand[3], hand[4]
    k, fine = jerk_limited_tick(sw, ht, ht_start, s, end, tick, offset, stride, n, times, values, check, q_prev,
                                command_q, command_qd, command_qdd, tau, rows, margin)
    return outcome, k, fine, lateness


@njit(cache=True)
def command_and_check(values, k, tick, check, q_prev, command_q, command_qd, command_qdd, tau, rows, margin):
    """The previous command (command_q) into q_prev, values' row 0 (q, qd, qdd in columns 0, 4, 8: rad, rad/s,
    rad/s^2) into the command, and the dynamics check of values' k rows, recorded, with the command's step from
    q_prev over one tick (s), by the SampleCheck at address `check` into its scratch tau, rows and margin
    (sample_check). True when nothing broke a limit."""
    # the C function trusts these shapes (the arrays are C-contiguous: their numba type says so)
    if values.shape[1] < 12 or tau.shape[0] < k or rows.shape[0] < k or margin.shape[0] < k or tau.shape[1] != 4 \
            or rows.shape[1] != 9 or margin.shape[1] != 4 or q_prev.shape[0] != 4:
        raise ValueError("command_and_check: values need q, qd, qdd columns and the scratch room for every sample")
    for j in range(4):
        q_prev[j] = command_q[j]
        command_q[j], command_qd[j], command_qdd[j] = values[0, j], values[0, 4 + j], values[0, 8 + j]
    status = sample_check(check, values.ctypes, k, values.shape[1], 0, 4, 8, q_prev.ctypes, tick, 1, tau.ctypes,
                          rows.ctypes, margin.ctypes)
    if status == CHECK_FAILED:
        raise RuntimeError("the dynamics check's C++ failed")
    return status == CHECK_FINE
