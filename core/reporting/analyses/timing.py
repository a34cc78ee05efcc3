"""Section 4.4 of the paper (Fig. 14) by eq. 20: the timing error the swing tolerates, against the incidence angle.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from ...errors import DomainError
from ...experiments.outcome import OutcomeConfig
from ...experiments.plan_preview import preview
from ...planning.config import PlannerConfig
from ...world.robot import Robot
from .common import BALL_SPEED, DELTA_2, Resolution, planner_for

# ---------------------------------------------------------------------------------------------------
# 4.4 Timing tolerance (Fig. 14)
# ---------------------------------------------------------------------------------------------------


def segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points p to segments [a, b], row by row (all (N, 3))."""
    ab = b - a
    u = np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
    closest = a + np.clip(u, 0.0, 1.0)[:, None] * ab
    return np.linalg.norm(p - closest, axis=1)


def ball_velocity(alpha: float, speed: float = BALL_SPEED) -> np.ndarray:
    """Velocity (m/s) of a ball arriving along -x at incidence angle alpha (rad) to the horizontal plane,
    coming down from above for alpha > 0."""
    return speed * np.array([-math.cos(alpha), 0.0, -math.sin(alpha)])


@dataclass(frozen=True)
class ContactWindow:
    """The dt interval around 0 with contact: dt_minus <= 0 <= dt_plus (s); `contact_at_zero` False if even
    a ball on time misses. Per edge: `t_*` the sample time of the closest approach at the edge dt (a graze),
    `speed_*` the speed (m/s) of the bat's closest point then, `limit_*` what ends the interval: "swing"
    (the bat's motion), "ball past the plane" (the ball's last counted position, Delta_1 + Delta_2 past the
    hitting plane), "window start"/"window end" (the graze falls on the first/last sample: the swing's start
    at rest, or the end of the contact window) or "scan bound" (contact up to |dt| = dt_max)."""

    dt_minus: float
    dt_plus: float
    contact_at_zero: bool
    t_minus: float = math.nan
    t_plus: float = math.nan
    speed_minus: float = math.nan
    speed_plus: float = math.nan
    limit_minus: str = ""
    limit_plus: str = ""

    @property
    def tolerance(self) -> float:
        """min(|dt_minus|, dt_plus): every |dt| up to it is hit."""
        return min(-self.dt_minus, self.dt_plus)

    @property
    def half_width(self) -> float:
        return (self.dt_plus - self.dt_minus) / 2


def contact_window(times: np.ndarray, seg_a: np.ndarray, seg_b: np.ndarray, point: Sequence[float], t_b: float,
                   velocity: np.ndarray, contact_distance: float, dt_step: float = 0.001, dt_tol: float = 1e-4,
                   dt_max: float = 0.5, upsample: int = 10, past_plane: float | None = None) -> ContactWindow:
    """The range of dt for which a ball r_o(t) = point + velocity (t - t_b - dt) comes within
    `contact_distance` of the segment [seg_a(t), seg_b(t)] at some sample time (eq. 20).

    The bat samples (times (N,), endpoints (N, 3)) are interpolated linearly `upsample` times per interval
    (the chord of a 6 m/s bat point over 1 ms differs from its arc by microns). With `past_plane` (m), the ball
    counts only on its approach: not once it is past the hitting plane x = point[0] by more than that (a ball
    already behind the robot is not a hit). From dt = 0 the scan steps outward by `dt_step` until contact is
    lost, then bisects to `dt_tol`; |dt| <= dt_max.
    """
    times = np.asarray(times, float)
    fine = np.linspace(times[0], times[-1], (len(times) - 1) * max(int(upsample), 1) + 1)
    a = np.column_stack([np.interp(fine, times, seg_a[:, i]) for i in range(3)])
    b = np.column_stack([np.interp(fine, times, seg_b[:, i]) for i in range(3)])
    va, vb = np.gradient(a, fine, axis=0), np.gradient(b, fine, axis=0)
    point, velocity = np.asarray(point, float), np.asarray(velocity, float)
    base = point + np.outer(fine - t_b, velocity)  # the ball with dt = 0; dt shifts it by -velocity dt
    floor = -math.inf if past_plane is None else point[0] - past_plane  # m: the ball counts while x >= floor

    def distances(dt: float) -> tuple[np.ndarray, np.ndarray]:
        ball = base - velocity * dt
        d = segment_distance(ball, a, b)
        counts = ball[:, 0] >= floor
        return np.where(counts, d, np.inf), counts

    def hit(dt: float) -> bool:
        return bool(distances(dt)[0].min() <= contact_distance)

    if not hit(0.0):
        return ContactWindow(0.0, 0.0, False)
    edges = {}
    for sign in (-1.0, 1.0):
        inside, outside, k = 0.0, None, 1
        while outside is None:
            dt = min(k * dt_step, dt_max)
            if not hit(sign * dt):
                outside = dt
            else:
                inside = dt
                if dt >= dt_max:
                    break
            k += 1
        if outside is not None:
            while outside - inside > dt_tol:
                mid = (inside + outside) / 2
                if hit(sign * mid):
                    inside = mid
                else:
                    outside = mid
        d, counts = distances(sign * inside)
        i = int(np.argmin(d))
        ball = base[i] - velocity * sign * inside
        ab = b[i] - a[i]
        u = float(np.clip((ball - a[i]) @ ab / (ab @ ab), 0.0, 1.0))
        speed = float(np.linalg.norm((1 - u) * va[i] + u * vb[i]))
        edges[sign] = (sign * inside, float(fine[i]), speed, _edge_limit(outside, i, len(fine), counts))
    (dm, tm, sm, lm), (dp, tp, sp, lp) = edges[-1.0], edges[1.0]
    return ContactWindow(dm, dp, True, tm, tp, sm, sp, lm, lp)


def _edge_limit(outside: float | None, i: int, n: int, counts: np.ndarray) -> str:
    """What ends a contact window's edge whose last graze is at fine sample i (see ContactWindow)."""
    if outside is None:
        return "scan bound"
    if i + 1 < n and not counts[i + 1]:
        return "ball past the plane"
    if i == 0:
        return "window start"
    if i == n - 1:
        return "window end"
    return "swing"


@dataclass
class TimingTolerance:
    """Section 4.4 for one variant, by eq. 20: per incidence angle alpha (deg) the contact window
    dt_minus..dt_plus (s) of a straight-line ball during the swing (0 to t_b + `margin`), counted only on its
    approach (not once past the hitting plane by more than Delta_1 + Delta_2); the tolerance
    min(|dt_minus|, dt_plus), the half-width, and per edge the graze time (s from swing start), the bat
    speed there and what ends it (see ContactWindow)."""

    variant: str
    point: np.ndarray
    contact_distance: float
    margin: float  # s after t_b in which contact still counts
    bat_speed_at_impact: float  # m/s, of the planned contact point at t_b
    table: pd.DataFrame
    elapsed: float = 0.0

    def at(self, alpha_deg: float) -> pd.Series:
        t = self.table
        return t.iloc[int(np.argmin(np.abs(t.alpha_deg - alpha_deg)))]

    def plateau_end(self, share: float = 0.05, column: str = "tolerance") -> float:
        """The largest alpha (deg) up to which `column` stays within `share` of its value at alpha = 0."""
        t = self.table.sort_values("alpha_deg")
        ref = float(t[column].iloc[0])
        keep = (t[column] >= (1 - share) * ref).to_numpy()
        last = len(keep) if keep.all() else int(np.argmin(keep))
        return float(t.alpha_deg.iloc[max(last - 1, 0)])


def bat_segments(robot: Robot, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World endpoints (N, 3) of the bat's axis: from the flange (q5 = tool d) to the bat's far end."""
    near = np.array([robot.bat_point(qi, robot.tool_d) for qi in q])
    far = np.array([robot.bat_point(qi, robot.tool_d + robot.bat_length) for qi in q])
    return near, far


def timing_tolerance(robot: Robot, planner_config: PlannerConfig, variant: str | None = None,
                     resolution: Resolution | None = None, point: Sequence[float] | None = None,
                     alphas_deg: Iterable[float] | None = None, ball_speed: float = BALL_SPEED,
                     delta_2: float = DELTA_2, margin: float = OutcomeConfig().window_after,
                     dt_max: float = 0.5) -> TimingTolerance:
    """Section 4.4 / Fig. 14 by eq. 20: the commanded swing for a ball predicted exactly at `point` (default:
    the nominal hitting point) at t_b, never re-planned; the ball really arrives at t_b + dt on a straight line
    at `ball_speed` from incidence angle alpha. Contact: bat axis to ball centre <= bat radius (Delta_1) +
    `delta_2`, during the swing (swing start to t_b + `margin`, by default the outcome's window after the
    planned impact), while the ball is on its approach (not past the hitting plane by more than the contact
    distance)."""
    clock = time.perf_counter()
    res = resolution or Resolution()
    planner = planner_for(robot, planner_config, variant)
    point = np.asarray(planner.config.nominal_hit_point if point is None else point, float)
    record = preview(planner, lambda s: point)
    if record is None:
        raise DomainError(f"{planner.variant}: no swing to {point.round(3).tolist()}: "
                          f"{planner.refusals[-1].describe()}")
    window = record.t <= planner.t_b + margin + 1e-12
    near, far = bat_segments(robot, record.q[window])
    contact = robot.bat_radius + delta_2
    if alphas_deg is None:
        alphas_deg = np.arange(0.0, res.timing_alpha_max + 1e-9, res.timing_alpha_step)
    rows = []
    for alpha in alphas_deg:
        v = ball_velocity(math.radians(alpha), ball_speed)
        w = contact_window(record.t[window], near, far, point, planner.t_b, v, contact, res.timing_dt_step,
                           res.timing_dt_tol, dt_max, res.timing_upsample, past_plane=contact)
        rows.append(dict(variant=planner.variant, alpha_deg=float(alpha), dt_minus=w.dt_minus, dt_plus=w.dt_plus,
                         tolerance=w.tolerance, half_width=w.half_width, contact_at_zero=w.contact_at_zero,
                         t_graze_minus=w.t_minus, t_graze_plus=w.t_plus, bat_speed_minus=w.speed_minus,
                         bat_speed_plus=w.speed_plus, limit_minus=w.limit_minus, limit_plus=w.limit_plus))
    i_b = int(np.argmin(np.abs(record.t - planner.t_b)))
    return TimingTolerance(planner.variant, point, contact, margin, float(record.bat_speed[i_b]), pd.DataFrame(rows),
                           time.perf_counter() - clock)
