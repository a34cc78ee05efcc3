"""The arm's per-tick kinematics (numba, cached once per machine): the speed of a bat point from Pinocchio's frame
Jacobian (summed in loop order, not BLAS's: equal to rounding), and the hand's inverse kinematics l_HT^-1 of every
swing tick (libm's hypot and x * x where the plain Python it replaced has CPython's hypot and pow: a few ulp).
"""

from __future__ import annotations

import math

from ..compile_cache import njit  # numba's, its cache once per machine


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


OUT_OF_REACH = -4  # hitting_solution: the point's x is beyond the elbow's reach (no q1)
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
def shoulder_yaw(x, q2, upper_arm):
    """|q1| of a hitting point at x (m) with the shoulder pitch q2 (eq. 14 puts the elbow at the point's x):
    acos(x / (L_u sin q2)) rad, in [0, pi], for the upper arm's length L_u = upper_arm (m); -1 when |x| is beyond
    the elbow's reach L_u |sin q2| (or sin q2 is about 0). A NaN x gives NaN (not out of reach: its posture is NaN,
    which the re-plan refuses as a shift that is not finite)."""
    reach = upper_arm * math.sin(q2)
    if abs(reach) < 1e-12 or abs(x / reach) > 1.0:
        return -1.0
    return math.acos(x / reach)


@njit(cache=True)
def hitting_solution(point, q2, shoulder, upper_arm, a, elbow, lo5, hi5, check, out):
    """l^-1 (eqs. 12, 14) on the branch (shoulder, elbow) (signs, +1 or -1): q1 = shoulder * shoulder_yaw, then
    l_HT^-1 (hand_solution) into out (5,) with q2 fixed. Returns OUT_OF_REACH when the point's x is beyond the
    elbow's reach, else hand_solution's status."""
    base = shoulder_yaw(point[0], q2, upper_arm)
    if base == -1.0:
        return OUT_OF_REACH
    return hand_solution(point, shoulder * base, q2, upper_arm, a, elbow, lo5, hi5, check, out)
