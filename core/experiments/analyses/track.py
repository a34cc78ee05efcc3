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
    MODES,
    TIME_LIMIT,
    TRACK_SPEEDS,
    TRACK_TOLERANCE,
    Resolution,
    Verdict,
    bound_of,
    bound_of_violation,
    elbow_for_plane,
    planner_for,
    swing_start,
)

# ---------------------------------------------------------------------------------------------------
# 4.3 Trackable region (Fig. 13)
# ---------------------------------------------------------------------------------------------------


@dataclass
class TrackableRegion:
    """Section 4.3 for one variant. `rays`: per planner mode, speed, start point and direction theta (in the
    plane, from +y toward +z) the largest distance d (m) the hitting point can move at `speed` and still be hit,
    and the bound: TIME_LIMIT, "speed × t_b" (d reached speed * t_b: the point cannot move further in the swing at
    that speed; an analysis cut-off, `at_time_limit`), "q5 range"/"joint range" (the moved point leaves l_HT^-1's
    domain), "velocity"/"torque"/... (a limit violation), "tracking" (bat point > 1 mm off at t_b)."""

    variant: str
    elbow: np.ndarray  # r^SW(t_b): the elbow point on the plane (9)
    q_sw: np.ndarray  # (q1, q2) at t_b, rad
    starts: dict[str, np.ndarray]
    speeds: tuple[float, ...]  # m/s, the first is the paper's
    modes: tuple[str, ...]  # planner modes, the first is the paper's hybrid
    t_b: float  # s
    rays: pd.DataFrame
    elbow_branch: int = 1  # the swing's elbow branch (core/world/robot.py, Branch)
    elapsed: float = 0.0
    robot: Robot | None = field(default=None, repr=False)

    @property
    def speed(self) -> float:
        """The paper's speed (the first analysed)."""
        return self.speeds[0]

    @property
    def cap(self) -> float:
        """m, the paper's speed * t_b."""
        return self.speed * self.t_b

    def select(self, mode: str = "hybrid", speed: float | None = None, tangential: bool = False) -> pd.DataFrame:
        r = self.rays
        r = r[(r["mode"] == mode) & np.isclose(r.speed, self.speed if speed is None else speed)]
        return r[r.tangential] if tangential else r

    def along_circle(self, mode: str = "hybrid", speed: float | None = None) -> dict[str, float]:
        """Per start point, the mean distance of its two tangential rays (orthogonal to r_b(0) - r^SW)."""
        return {name: float(g.distance.mean()) for name, g in self.select(mode, speed, True).groupby("start")}

    def circle_at_time_limit(self, mode: str = "hybrid", speed: float | None = None) -> dict[str, bool]:
        """Per start point, whether one of its tangential rays reaches speed * t_b (its mean is then a lower bound)."""
        return {name: bool(g.at_time_limit.any()) for name, g in self.select(mode, speed, True).groupby("start")}

    def circle_bounds(self, mode: str = "hybrid", speed: float | None = None) -> dict[str, str]:
        """Per start point, what ends its two tangential rays ("q5 range", "speed × t_b", ... joined by " / ")."""
        return {name: " / ".join(dict.fromkeys(g.bound)) for name, g in self.select(mode, speed, True).groupby("start")}

    def bounds(self, mode: str = "hybrid", speed: float | None = None) -> dict[str, int]:
        """Rays per bound, of one mode and speed (default: hybrid at the paper's speed)."""
        return dict(Counter(self.select(mode, speed).bound).most_common())

    def table(self) -> list[dict]:
        """Per (mode, speed): along the circle (and whether at the time limit, what ends it) and the rays per bound."""
        per_start = max(len(self.starts), 1)
        return [dict(mode=m, speed=v, cap=v * self.t_b, directions=len(self.select(m, v)) // per_start,
                     along_circle=self.along_circle(m, v), at_time_limit=self.circle_at_time_limit(m, v),
                     circle_bounds=self.circle_bounds(m, v), bounds=self.bounds(m, v))
                for m in self.modes for v in self.speeds]

    def circle_text(self, mode: str = "hybrid", speed: float | None = None) -> str:
        """Along the circle per start point, "≥ " where a ray reaches speed * t_b (then a lower bound), and both
        rays where only one does, e.g. "high ≥ 46 cm, low ≥ 35 cm (24 cm / ≥ 46 cm)"."""
        out = []
        for name, g in self.select(mode, speed, True).groupby("start"):
            text = f"{name} {'≥ ' if g.at_time_limit.any() else ''}{length(g.distance.mean())}"
            if g.at_time_limit.any() and not g.at_time_limit.all():
                text += " (" + " / ".join(f"{'≥ ' if r.at_time_limit else ''}{length(r.distance)}"
                                          for r in g.itertuples()) + ")"
            out.append(text)
        return ", ".join(out)

    def circle_bound(self, mode: str = "hybrid", speed: float | None = None) -> tuple[str, bool]:
        """(what ends the tangential rays, whether the time limit speed * t_b ends one of them: a cut-off)."""
        per = self.circle_bounds(mode, speed)
        names = set(per.values())
        by = next(iter(names)) if len(names) == 1 else "; ".join(f"{k}: {b}" for k, b in per.items())
        return by, any(self.circle_at_time_limit(mode, speed).values())

    def mode_difference(self, a: str, b: str) -> float:
        """m: the largest |d_a - d_b| over the rays both modes ran (same speed, start and direction); nan if none."""
        key = ["speed", "start", "theta_deg"]
        ra, rb = (self.rays[self.rays["mode"] == m].assign(theta_deg=lambda r: r.theta_deg.round(6)) for m in (a, b))
        both = ra.merge(rb, on=key, suffixes=("_a", "_b"))
        return float((both.distance_a - both.distance_b).abs().max()) if len(both) else math.nan


def length(d: float) -> str:
    """A distance in cm, or in mm below 1 cm (a mode that follows ~nothing)."""
    return f"{1e3 * d:.1f} mm" if d < 0.01 else f"{100 * d:.0f} cm"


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
    """Largest d <= cap such that every scanned d' <= d is followed (scan, then bisection; below the first scan
    step, on to the tracking tolerance, so that a mode that follows ~nothing says how little)."""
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
        return cap, TIME_LIMIT, f"{speed:g} m/s × t_b"
    lo, (hi, bound, detail) = ok_d, fail
    while hi - lo > tol or (lo == 0.0 and hi > TRACK_TOLERANCE):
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
                     speeds: Sequence[float] = TRACK_SPEEDS, modes: Sequence[str] = MODES,
                     progress: Callable[[float], None] | None = None) -> TrackableRegion:
    """Section 4.3 / Fig. 13: per planner mode, speed, start point (default: `default_track_starts`) and direction
    in the plane x = r_b(0) . e_x, the largest distance the hitting point may move at that speed during the swing
    and still be hit without a limit violation, up to speed * t_b (where it cannot move further in the swing).
    The paper's hybrid mode runs `resolution.track_directions` rays per start point, the others
    `track_mode_directions` (a subset of them when it divides that number). Raises DomainError if a start point is
    outside the strike zone."""
    clock = time.perf_counter()
    res = resolution or Resolution()
    speeds, modes = tuple(float(v) for v in speeds), tuple(modes)
    planner = planner_for(robot, planner_config, variant)
    starts = {k: np.asarray(v, float) for k, v in (starts or default_track_starts(robot, planner)).items()}
    verdict = Verdict(planner)
    rows = []
    elbow = q_sw = None
    jobs = [(m, v) for m in modes for v in speeds]
    for j, (mode, speed) in enumerate(jobs):
        planner = planner_for(robot, planner_config, variant, mode)
        cap = speed * planner.t_b
        n_dir = res.track_directions if mode == "hybrid" else res.track_mode_directions
        for s_idx, (name, start) in enumerate(starts.items()):
            if j == 0:
                v = verdict(start)
                if not v["in_zone"]:
                    raise DomainError(f"track start {name} {start.round(3).tolist()} is outside the strike zone: "
                                      f"{v['why']}: {v['bound']} ({v['detail']})")
            swing_start(planner, start)
            q_b = planner.q_b_initial
            q_sw = q_b[:2].copy()
            elbow = robot.elbow_point(q_b[0], q_b[1])
            radial = (start - elbow)[1:] / np.linalg.norm((start - elbow)[1:])
            tangent = math.atan2(radial[0], -radial[1])  # radial turned by +90 deg in the (y, z) plane
            for k in range(n_dir):
                if progress:
                    progress((j + (s_idx + k / n_dir) / len(starts)) / len(jobs))
                theta = tangent + 2 * math.pi * k / n_dir
                unit = np.array([0.0, math.cos(theta), math.sin(theta)])
                d, bound, detail = _ray_distance(planner, start, unit, speed, cap, res.track_scan_step, res.track_tol)
                cos_radial = float(unit[1:] @ radial)
                end = start + unit * d
                rows.append(dict(mode=mode, speed=speed, cap=cap, start=name, start_x=start[0], start_y=start[1],
                                 start_z=start[2], theta_deg=math.degrees(theta) % 360.0, dir_y=unit[1],
                                 dir_z=unit[2], cos_radial=cos_radial, tangential=abs(cos_radial) < 1e-6, distance=d,
                                 at_time_limit=bound == TIME_LIMIT, end_y=end[1], end_z=end[2],
                                 end_r=float(np.linalg.norm(end - elbow)), bound=bound, detail=detail))
    rays = pd.DataFrame(rows)
    rays.insert(0, "variant", planner.variant)
    return TrackableRegion(planner.variant, elbow, q_sw, starts, speeds, modes, planner.t_b, rays,
                           planner.branch.elbow, time.perf_counter() - clock, robot)
