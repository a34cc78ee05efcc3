"""The plain-Python l_HT^-1 (the paper's eq. 13) that Robot.hand_posture ran before it was compiled
(core/world/arm_kinematics.py, hand_solution): the oracle of the compiled kernel."""

from __future__ import annotations

import math


def hand_candidates(robot, r_b, q1: float, q2: float) -> list[tuple[int, tuple]]:
    """(elbow sign, (q1, q2, q3, q4, q5)) for every solution of eq. 13 with the shoulder at (q1, q2)."""
    x, y, z = float(r_b[0]), float(r_b[1]), float(r_b[2])
    c1, s1, c2, s2 = math.cos(q1), math.sin(q1), math.cos(q2), math.sin(q2)
    # v = T^T (r_b - r_SW), with T's columns x2, y2, z2 (upper_arm_rotation) and r_SW = L_u z2.
    vx = c1 * c2 * x + s1 * c2 * y - s2 * z
    vy = -s1 * x + c1 * y
    vz = c1 * s2 * x + s1 * s2 * y + c2 * z - robot.upper_arm_length
    a = robot.elbow_offset
    rho_abs = math.hypot(vx, vy)
    candidates = []
    for sign in (1, -1):
        rho = sign * rho_abs
        q3 = math.atan2(sign * vy, sign * vx) if rho_abs > 1e-12 else 0.0
        w_sq = (rho - a) ** 2 + vz * vz
        if w_sq < a * a:
            continue
        q5 = math.sqrt(w_sq - a * a)
        q4 = math.remainder(math.atan2(rho - a, vz) + math.atan2(a, q5), 2 * math.pi)
        candidates.append((sign, (q1, q2, q3, q4, q5)))
    return candidates


def worst_coordinate(robot, c: tuple) -> int | None:
    """The coordinate (0-4, 4 = q5) furthest beyond its range by more than 1e-12, or None."""
    lo = [*map(float, robot.q_min), float(robot.limits.q5_min)]
    hi = [*map(float, robot.q_max), float(robot.limits.q5_max)]
    excess, joint = 0.0, None
    for j in range(5):
        e = max(lo[j] - c[j], c[j] - hi[j])
        if e > excess + 1e-12:
            excess, joint = e, j
    return joint
