"""The compiled part of the planner's per-tick dynamics check (numba, cached once per machine): the usage rows of
the samples, the peaks and the common-case verdict, around Pinocchio's RNEA (called from Python).

The same float operations as the numpy code they replaced (elementwise), so the check's figures are the same bit for
bit, but for the J2/J3 motor share: numpy's matrix product of the row with the share's weights fuses the
multiply-add, this loop rounds the product first (1 ulp at most; the share is a verdict against a limit).
"""

from __future__ import annotations

from ..compile_cache import njit  # numba's, its cache once per machine


@njit(cache=True)
def usage_rows(q, qd, tau, scale, j23_weights, q_min, q_max, fraction, q_prev, v_step, dt, record, rows, margin,
               peak_rows, min_margin):
    """Usage per sample into rows (k, 9): |qd| / omega_max (4), |tau| / tau_max (4), the J2/J3 motor share (1); the
    margin to the nearest stop into margin (k, 4) rad; with `record`, the running peaks (peak_rows) and smallest
    margins (min_margin). True when nothing breaks a limit: every usage <= fraction, every margin >= 0, and the
    first sample's step from q_prev within v_step * dt (pass q_prev = q[0] for no step check)."""
    k = q.shape[0]
    fine = True
    for i in range(k):
        for j in range(4):
            rows[i, j] = abs(qd[i, j]) * scale[j]
            rows[i, 4 + j] = abs(tau[i, j]) * scale[4 + j]
        share = 0.0
        for j in range(8):
            share += rows[i, j] * j23_weights[j]
        rows[i, 8] = share
        for j in range(4):
            margin[i, j] = min(q[i, j] - q_min[j], q_max[j] - q[i, j])
            fine = fine and margin[i, j] >= 0.0
        for j in range(9):
            fine = fine and rows[i, j] <= fraction
            if record:
                peak_rows[j] = max(peak_rows[j], rows[i, j])
        if record:
            for j in range(4):
                min_margin[j] = min(min_margin[j], margin[i, j])
    for j in range(4):
        fine = fine and abs(q[0, j] - q_prev[j]) <= v_step[j] * dt
    return fine
