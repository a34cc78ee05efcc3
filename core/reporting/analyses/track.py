"""Section 4.3 of the paper (Fig. 13): the trackable region, how far the hitting point may move during the swing.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ...errors import DomainError
from ...planning.config import PlannerConfig
from ...planning.generators import TICK
from ...planning.planner import HitEstimate, HybridPlanner, Phase
from ...world.robot import Robot
from .common import (
    LATE,
    TRACK_SPEED,
    TRACK_TOLERANCE,
    Resolution,
    Verdict,
    bound_of,
    bound_of_violation,
    elbow_for_plane,
    planner_for,
)

# ---------------------------------------------------------------------------------------------------
# 4.3 Trackable region (Fig. 13)
# ---------------------------------------------------------------------------------------------------


@dataclass
class TrackableRegion:
    """Section 4.3 for one variant. `rays`: per start point and direction theta (in the plane, from +y
    toward +z) the largest distance d (m) the hitting point can move at `speed` and still be hit, and
    the bound: "time" (d reached speed * t_b), "q5 range"/"joint range" (the moved point leaves l_HT^-1's
    domain), "velocity"/"torque"/... (a limit violation), "tracking" (bat point > 1 mm off at t_b)."""

    variant: str
    elbow: np.ndarray  # r^SW(t_b): the elbow point on the plane (9)
    q_sw: np.ndarray  # (q1, q2) at t_b, rad
    starts: dict[str, np.ndarray]
    speed: float
    cap: float  # m, speed * t_b
    rays: pd.DataFrame
    elbow_branch: int = 1  # the swing's elbow branch (core/world/robot.py, Branch)
    elapsed: float = 0.0
    robot: Robot | None = field(default=None, repr=False)

    def along_circle(self) -> dict[str, float]:
        """Per start point, the mean distance of its two tangential rays (orthogonal to r_b(0) - r^SW)."""
        r = self.rays[self.rays.tangential]
        return {name: float(g.distance.mean()) for name, g in r.groupby("start")}

    def bounds(self) -> dict[str, int]:
        return dict(Counter(self.rays.bound).most_common())


def _track_once(planner: HybridPlanner, start: np.ndarray, unit: np.ndarray, d: float,
                speed: float) -> tuple[bool, str, str, float]:
    """One swing whose hitting point moves from `start` along `unit` at `speed` for a distance d:
    (followed, bound, detail, bat-point error at t_b in m)."""
    robot, t_b = planner.robot, planner.t_b
    target = start + unit * d
    planner.reset()
    n = int(round(t_b / TICK))
    for k in range(n + 1):
        s = k * TICK
        point = start + unit * min(speed * s, d)
        cmd = planner.tick(s, HitEstimate(point, t_b - s, True))
        if k == 0 and planner.phase is not Phase.SWING:
            bound, detail = bound_of(planner.refusals[-1])
            return False, "start refused: " + bound, detail, math.inf
    error = float(np.linalg.norm(robot.bat_point(cmd.q, cmd.q5) - target))
    if planner.kept:  # the moved point left l_HT^-1's domain (or Ruckig found no plan): the target was kept
        bound, detail = bound_of(planner.kept[-1])
        return False, bound, detail, error
    if planner.violations:
        bound, detail = bound_of_violation(planner.violations[0])
        return False, bound, detail, error
    if error > TRACK_TOLERANCE:
        late = planner.max_lateness
        return False, "tracking", f"bat point {error * 1e3:.1f} mm off" + (
            f", Ruckig {late * 1e3:.0f} ms late" if late > LATE else ""), error
    return True, "", "", error


def _ray_distance(planner, start, unit, speed, cap, scan_step, tol) -> tuple[float, str, str]:
    """Largest d <= cap such that every scanned d' <= d is followed (scan, then bisection)."""
    ok_d, fail = 0.0, None
    d = scan_step
    while ok_d < cap - 1e-12:
        d = min(d, cap)
        ok, bound, detail, _ = _track_once(planner, start, unit, d, speed)
        if not ok:
            fail = (d, bound, detail)
            break
        ok_d = d
        d += scan_step
    if fail is None:
        return cap, "time", f"{speed:g} m/s x t_b"
    lo, (hi, bound, detail) = ok_d, fail
    while hi - lo > tol:
        mid = (lo + hi) / 2
        ok, b, det, _ = _track_once(planner, start, unit, mid, speed)
        if ok:
            lo = mid
        else:
            hi, bound, detail = mid, b, det
    return lo, bound, detail


def default_track_starts(robot: Robot, planner: HybridPlanner, turn_deg: float = 30.0,
                         step_deg: float = 5.0) -> dict[str, np.ndarray]:
    """A high and a low start point: the nominal hitting point turned about the elbow point in its plane,
    up and down, by `turn_deg` (same distance from the elbow), or by less, in steps of `step_deg`, until
    the point is in the strike zone."""
    nominal = np.asarray(planner.config.nominal_hit_point, float)
    elbow = elbow_for_plane(robot, planner, nominal[0])
    rel = nominal - elbow
    L, phi = math.hypot(rel[1], rel[2]), math.atan2(rel[2], rel[1])
    verdict = Verdict(planner)
    out = {}
    for name, sign in (("high", 1.0), ("low", -1.0)):
        for turn in np.radians(np.arange(turn_deg, -1e-9, -step_deg)):
            # the turn that raises (high) or lowers (low) the point, whichever side of the elbow it is on
            angle = max((phi + turn, phi - turn), key=lambda a: sign * math.sin(a))
            point = elbow + L * np.array([0.0, math.cos(angle), math.sin(angle)])
            if verdict(point)["in_zone"]:
                break
        out[name] = point
    return out


def trackable_region(robot: Robot, planner_config: PlannerConfig, variant: str | None = None,
                     resolution: Resolution | None = None, starts: dict[str, Sequence[float]] | None = None,
                     speed: float = TRACK_SPEED, progress: Callable[[float], None] | None = None) -> TrackableRegion:
    """Section 4.3 / Fig. 13: per start point (default: `default_track_starts`) and direction in the plane
    x = r_b(0) . e_x, the largest distance the hitting point may move at `speed` during the swing and still
    be hit without a limit violation. Raises DomainError if a start point is outside the strike zone."""
    clock = time.perf_counter()
    res = resolution or Resolution()
    planner = planner_for(robot, planner_config, variant)
    starts = {k: np.asarray(v, float) for k, v in (starts or default_track_starts(robot, planner)).items()}
    cap = speed * planner.t_b
    rows = []
    n_dir = res.track_directions
    elbow = None
    verdict = Verdict(planner)
    for s_idx, (name, start) in enumerate(starts.items()):
        v = verdict(start)
        if not v["in_zone"]:
            raise DomainError(f"track start {name} {start.round(3).tolist()} is outside the strike zone: "
                              f"{v['why']}: {v['bound']} ({v['detail']})")
        q_b = planner.q_b_initial
        q_sw = q_b[:2].copy()
        elbow = robot.elbow_point(q_b[0], q_b[1])
        radial = (start - elbow)[1:] / np.linalg.norm((start - elbow)[1:])
        tangent = math.atan2(radial[0], -radial[1])  # radial turned by +90 deg in the (y, z) plane
        for k in range(n_dir):
            if progress:
                progress((s_idx * n_dir + k) / (len(starts) * n_dir))
            theta = tangent + 2 * math.pi * k / n_dir
            unit = np.array([0.0, math.cos(theta), math.sin(theta)])
            d, bound, detail = _ray_distance(planner, start, unit, speed, cap, res.track_scan_step, res.track_tol)
            cos_radial = float(unit[1:] @ radial)
            end = start + unit * d
            rows.append(dict(start=name, start_x=start[0], start_y=start[1], start_z=start[2],
                             theta_deg=math.degrees(theta) % 360.0, dir_y=unit[1], dir_z=unit[2],
                             cos_radial=cos_radial, tangential=abs(cos_radial) < 1e-6, distance=d,
                             end_y=end[1], end_z=end[2], end_r=float(np.linalg.norm(end - elbow)), bound=bound,
                             detail=detail))
    rays = pd.DataFrame(rows)
    rays.insert(0, "variant", planner.variant)
    return TrackableRegion(planner.variant, elbow, q_sw, starts, speed, cap, rays, planner.branch.elbow,
                           time.perf_counter() - clock, robot)
