"""Section 4.4 of the paper (Fig. 14) by eq. 20: the timing error the swing tolerates, against the incidence angle.

Eq. 20 asks for the Δt for which a straight-line ball r_o(t) = r_b + v_o (t - t_b - Δt) comes within Δ1 + Δ2 of the
bat at some time t. The paper leaves two things open, so the analysis computes every combination (`DEFINITIONS`):
- what the ball must come near: the bat's axis segment, or the point r_e on it that the swing aims at r_b;
- when: during the swing alone, [0, t_b], or the swing and its follow-through to rest, [0, t_b + follow_through].
An edge of the Δt interval that the collision geometry closes (the ball passes clear of the bat) is a measured limit
(`EdgeLimit.SWING`). An edge whose last contact falls on the first or last instant of the window is open: the window,
not the swing, ends it, and it is reported as unbounded (closed by that window end). The previous report's rule (the
ball counted only until Δ1 + Δ2 past the hitting plane, contact until t_b + 48 ms) is kept as `ALLOWANCE_RULE`, its
edges marked as set by those cut-offs, with the allowance P swept (`allowance_sweep`) to show what sets its number.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
import pandas as pd

from ...config import ExperimentConfig
from ...errors import DomainError
from ...experiments.outcome_config import OutcomeConfig
from ...experiments.plan_preview import preview
from ...planning.config import PlannerConfig
from ...throws.aiming import generate_throws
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


class EdgeLimit(StrEnum):
    """What ends one edge of a contact window."""

    SWING = "swing"  # the ball passes clear of the moving bat: the swing's geometry closes the edge
    WINDOW_START = "window start"  # the last contact is at the window's first instant (the bat at rest before it)
    WINDOW_END = "window end"  # the last contact is at the window's last instant
    SCAN_BOUND = "scan bound"  # contact up to the largest |Δt| scanned
    PAST_PLANE = "ball past the plane"  # the allowance rule: the ball no longer counts once this far past the plane

    @property
    def bounded(self) -> bool:
        """True when the swing, not a window or a rule of the analysis, closes the edge."""
        return self is EdgeLimit.SWING


@dataclass(frozen=True)
class ContactWindow:
    """The dt interval around 0 with contact: dt_minus <= 0 <= dt_plus (s); `contact_at_zero` False if even
    a ball on time misses. Per edge: `t_*` the sample time of the closest approach at the edge dt (a graze),
    `speed_*` the speed (m/s) of the bat's closest point then, `limit_*` what ends the interval (EdgeLimit)."""

    dt_minus: float
    dt_plus: float
    contact_at_zero: bool
    t_minus: float = math.nan
    t_plus: float = math.nan
    speed_minus: float = math.nan
    speed_plus: float = math.nan
    limit_minus: EdgeLimit | str = ""
    limit_plus: EdgeLimit | str = ""

    @property
    def tolerance(self) -> float:
        """min(|dt_minus|, dt_plus): every |dt| up to it is hit."""
        return min(-self.dt_minus, self.dt_plus)

    @property
    def half_width(self) -> float:
        return (self.dt_plus - self.dt_minus) / 2


def _line_sphere(p0: np.ndarray, w: np.ndarray, c: np.ndarray, r: float) -> tuple[np.ndarray, np.ndarray]:
    """Per row, the interval of s with |p0 + s w - c| <= r (lo > hi: none); rows of (N, 3), w one (3,) vector."""
    d = p0 - c
    ww = float(w @ w)
    half_b = d @ w
    disc = half_b**2 - ww * (np.einsum("ij,ij->i", d, d) - r * r)
    root = np.sqrt(np.maximum(disc, 0.0))
    lo, hi = (-half_b - root) / ww, (-half_b + root) / ww
    return np.where(disc >= 0, lo, np.inf), np.where(disc >= 0, hi, -np.inf)


def _line_capsule(p0: np.ndarray, w: np.ndarray, a: np.ndarray, b: np.ndarray,
                  r: float) -> tuple[np.ndarray, np.ndarray]:
    """Per row, the interval of s for which p0 + s w lies within r of the segment [a, b] (lo > hi: none). The
    capsule is convex, so the set is one interval: the hull of the line's intervals in the two end spheres and in
    the cylinder between the end planes."""
    lo, hi = _line_sphere(p0, w, a, r)
    lo_b, hi_b = _line_sphere(p0, w, b, r)
    lo, hi = np.minimum(lo, lo_b), np.maximum(hi, hi_b)
    axis = b - a
    length = np.sqrt(np.einsum("ij,ij->i", axis, axis))
    long = length > 1e-12
    e = axis / np.where(long, length, 1.0)[:, None]
    d = p0 - a
    d_perp = d - np.einsum("ij,ij->i", d, e)[:, None] * e
    w_perp = w[None, :] - (e @ w)[:, None] * e
    aa = np.einsum("ij,ij->i", w_perp, w_perp)
    half_b = np.einsum("ij,ij->i", d_perp, w_perp)
    disc = half_b**2 - aa * (np.einsum("ij,ij->i", d_perp, d_perp) - r * r)
    moving = aa > 1e-24
    root = np.sqrt(np.maximum(disc, 0.0))
    safe = np.where(moving, aa, 1.0)
    c_lo = np.where(moving, (-half_b - root) / safe, -np.inf)  # a line parallel to the axis: inside or not at all
    c_hi = np.where(moving, (-half_b + root) / safe, np.inf)
    inside = np.where(moving, disc >= 0, np.einsum("ij,ij->i", d_perp, d_perp) <= r * r)
    # ... and between the end planes: 0 <= (d + s w) . e <= length
    we, de = e @ w, np.einsum("ij,ij->i", d, e)
    slanted = np.abs(we) > 1e-15
    we_safe = np.where(slanted, we, 1.0)
    s0, s1 = -de / we_safe, (length - de) / we_safe
    p_lo = np.where(slanted, np.minimum(s0, s1), np.where((de >= 0) & (de <= length), -np.inf, np.inf))
    p_hi = np.where(slanted, np.maximum(s0, s1), np.where((de >= 0) & (de <= length), np.inf, -np.inf))
    c_lo, c_hi = np.maximum(c_lo, p_lo), np.minimum(c_hi, p_hi)
    cylinder = long & inside & (c_lo <= c_hi)
    return np.where(cylinder, np.minimum(lo, c_lo), lo), np.where(cylinder, np.maximum(hi, c_hi), hi)


def contact_window(times: np.ndarray, seg_a: np.ndarray, seg_b: np.ndarray, point: Sequence[float], t_b: float,
                   velocity: np.ndarray, contact_distance: float, dt_max: float = 0.5, upsample: int = 10,
                   past_plane: float | None = None, hold: float = 1.0) -> ContactWindow:
    """The range of dt around 0 for which a ball r_o(t) = point + velocity (t - t_b - dt) comes within
    `contact_distance` of the segment [seg_a(t), seg_b(t)] at some sample time (eq. 20).

    The bat samples (times (N,), endpoints (N, 3)) are interpolated linearly `upsample` times per interval
    (the chord of a 6 m/s bat point over 1 ms differs from its arc by microns). At each sample the ball's positions
    over dt lie on a line, so the dt with contact there are one interval (the line through the bat's capsule,
    solved in closed form); the window is the union's connected part that holds dt = 0, clipped to |dt| <= dt_max.
    With `past_plane` (m), the ball counts only on its approach: not once it is past the hitting plane x = point[0]
    by more than that. An edge is the window's (EdgeLimit.WINDOW_START/END) when just beyond it the ball would still
    touch the bat held still at the window's first pose before the window, or at its last pose after it (for `hold`
    s): the window, not the swing, then ends the contact.
    """
    times = np.asarray(times, float)
    fine = np.linspace(times[0], times[-1], (len(times) - 1) * max(int(upsample), 1) + 1)
    a = np.column_stack([np.interp(fine, times, seg_a[:, i]) for i in range(3)])
    b = np.column_stack([np.interp(fine, times, seg_b[:, i]) for i in range(3)])
    va, vb = np.gradient(a, fine, axis=0), np.gradient(b, fine, axis=0)
    point, velocity = np.asarray(point, float), np.asarray(velocity, float)
    base = point + np.outer(fine - t_b, velocity)  # the ball with dt = 0; dt moves it by -velocity dt
    lo, hi = _line_capsule(base, -velocity, a, b, contact_distance)
    floor_lo = floor_hi = np.zeros(len(fine), bool)  # the ball's floor, not the capsule, sets this end
    floor = -math.inf
    if past_plane is not None:  # the ball counts while x = base_x - v_x dt >= point_x - past_plane
        floor = point[0] - past_plane
        if velocity[0] != 0.0:
            edge = (base[:, 0] - floor) / velocity[0]  # the dt at which sample i's ball is at the floor
            if velocity[0] < 0:  # (an earlier ball, dt < edge, is past the floor)
                floor_lo, lo = edge > lo, np.maximum(lo, edge)
            else:
                floor_hi, hi = edge < hi, np.minimum(hi, edge)
        elif base[0, 0] < floor:
            lo, hi = np.full_like(lo, np.inf), np.full_like(hi, -np.inf)
    some = lo <= hi
    if not (some & (lo <= 0.0) & (hi >= 0.0)).any():
        return ContactWindow(0.0, 0.0, False)
    # Between two samples a contact's dt moves by up to h (1 + v_bat / v_ball): a gap narrower than that between the
    # samples' intervals is the sampling's, not the swing's (near an edge the intervals shrink to points).
    h = (fine[-1] - fine[0]) / max(len(fine) - 1, 1)
    v_bat = float(max(np.linalg.norm(va, axis=1).max(), np.linalg.norm(vb, axis=1).max()))
    dt_minus, dt_plus = _component(lo[some], hi[some], 2 * h * (1 + v_bat / float(np.linalg.norm(velocity))))
    keys = np.flatnonzero(some)
    held = _Hold(point, velocity, t_b, fine, a, b, contact_distance, floor, hold)
    edges = {}
    for sign, edge, ends, by_floor in ((-1.0, dt_minus, lo, floor_lo), (1.0, dt_plus, hi, floor_hi)):
        i = int(keys[np.argmin(np.abs(ends[keys] - edge))])  # the sample whose interval ends the window
        clipped = abs(edge) > dt_max
        edge = sign * min(abs(edge), dt_max)
        ball = base[i] - velocity * edge
        ab = b[i] - a[i]
        u = float(np.clip((ball - a[i]) @ ab / max(ab @ ab, 1e-300), 0.0, 1.0))
        speed = float(np.linalg.norm((1 - u) * va[i] + u * vb[i]))
        if clipped:
            limit = EdgeLimit.SCAN_BOUND
        elif by_floor[i]:
            limit = EdgeLimit.PAST_PLANE
        else:
            limit = held(edge + sign * 1e-6) or EdgeLimit.SWING
        edges[sign] = (edge, float(fine[i]), speed, limit)
    (dm, tm, sm, lm), (dp, tp, sp, lp) = edges[-1.0], edges[1.0]
    return ContactWindow(dm, dp, True, tm, tp, sm, sp, lm, lp)


def _component(lo: np.ndarray, hi: np.ndarray, gap: float = 0.0) -> tuple[float, float]:
    """The connected part holding 0 of the union of the intervals [lo_i, hi_i] (one of them holds 0), joining
    intervals less than `gap` apart."""
    order = np.argsort(lo, kind="stable")
    lo, hi = lo[order], hi[order]
    reach = np.maximum.accumulate(hi)  # the union's right end so far
    gaps = np.flatnonzero(lo[1:] > reach[:-1] + gap)  # a new component starts at k + 1
    starts = np.concatenate([[0], gaps + 1])
    ends = np.concatenate([gaps, [len(lo) - 1]])
    for s, e in zip(starts, ends, strict=True):
        if lo[s] <= 0.0 <= reach[e]:
            return float(lo[s]), float(reach[e])
    raise AssertionError("no interval holds dt = 0")


class _Hold:
    """Whether a ball at dt would touch the bat held still at the window's first pose before the window, or at its
    last pose after it: the window end that closes an edge (None: neither, the swing closes it)."""

    def __init__(self, point, velocity, t_b, fine, a, b, contact, floor, hold):
        step = (fine[-1] - fine[0]) / max(len(fine) - 1, 1) or 1e-4
        n = int(hold / step)
        self.parts = [(point + np.outer(fine[0] - np.arange(1, n + 1) * step - t_b, velocity), a[0], b[0],
                       EdgeLimit.WINDOW_START),
                      (point + np.outer(fine[-1] + np.arange(1, n + 1) * step - t_b, velocity), a[-1], b[-1],
                       EdgeLimit.WINDOW_END)]
        self.velocity, self.contact, self.floor = velocity, contact, floor

    def __call__(self, dt: float) -> EdgeLimit | None:
        for ball, a, b, limit in self.parts:
            ball = ball - self.velocity * dt
            d = segment_distance(ball, np.broadcast_to(a, ball.shape), np.broadcast_to(b, ball.shape))
            if (np.where(ball[:, 0] >= self.floor, d, np.inf) <= self.contact).any():
                return limit
        return None


def edge_text(dt: float, limit: EdgeLimit | str) -> str:
    """One edge for a reader: "−185 ms" when the swing closes it, else "unbounded (closed by the window end at
    +16 ms)" (a window's end or the scan bound) or "−51 ms (ball past the plane)" (a rule of the analysis)."""
    value = f"{'−' if dt < 0 else '+'}{1e3 * abs(dt):.0f} ms"
    limit = EdgeLimit(limit)
    if limit.bounded:
        return value
    if limit is EdgeLimit.PAST_PLANE:
        return f"{value} (ball past the plane)"
    return f"unbounded (closed by the {limit.value} at {value})"


@dataclass(frozen=True)
class TimingDefinition:
    """One reading of eq. 20: the ball must come within Δ1 + Δ2 of the bat's axis segment (`body` "segment") or of
    the point r_e the swing aims at r_b ("point"), during the swing from its start to t_b + `window_after` (s); with
    `past_plane` it counts only until it is Δ1 + Δ2 past the hitting plane (the allowance rule). `cutoff`: its
    window or allowance is a choice of the analysis (the previous report's rule), not the swing's own span."""

    name: str
    body: str  # "segment" or "point"
    window_after: float  # s after t_b
    past_plane: bool = False
    cutoff: bool = False


def definitions(planner_config: PlannerConfig, outcome: OutcomeConfig | None = None) -> tuple[TimingDefinition, ...]:
    """The four readings of eq. 20 (segment or point r_e; swing alone or with its follow-through) and the
    previous report's allowance rule (segment, to t_b + the outcome's window, the ball counted on its approach)."""
    follow, outcome = planner_config.follow_through_time, outcome or OutcomeConfig()
    return (TimingDefinition("bat segment, swing", "segment", 0.0),
            TimingDefinition("bat segment, swing + follow-through", "segment", follow),
            TimingDefinition("point r_e, swing", "point", 0.0),
            TimingDefinition("point r_e, swing + follow-through", "point", follow),
            TimingDefinition(ALLOWANCE_RULE, "segment", outcome.window_after, past_plane=True, cutoff=True))


ALLOWANCE_RULE = "allowance rule (previous report)"
ALLOWANCES = (0.0, 0.05, 0.10, 0.20)  # m: the allowance P past the plane swept for the allowance rule at α = 0


@dataclass
class TimingTolerance:
    """Section 4.4 for one variant, by eq. 20: per definition (`definitions`) and incidence angle alpha (deg) the
    contact window dt_minus..dt_plus (s) of a straight-line ball at `ball_speed`, its tolerance
    min(|dt_minus|, dt_plus), the half-width, and per edge the graze time (s from swing start), the bat speed there
    and what ends it (EdgeLimit). `allowances`: the allowance rule at α = 0 for each allowance P (m). `throws`: per
    throw of the config's distribution and definition, the window for the throw's own velocity at the plane."""

    variant: str
    point: np.ndarray
    contact_distance: float
    bat_speed_at_impact: float  # m/s, of the planned contact point at t_b
    definitions: tuple[TimingDefinition, ...]
    table: pd.DataFrame
    allowances: pd.DataFrame
    throws: pd.DataFrame
    ball_speed: float = BALL_SPEED
    elapsed: float = 0.0

    def definition(self, name: str) -> TimingDefinition:
        return next(d for d in self.definitions if d.name == name)

    def rows(self, definition: str) -> pd.DataFrame:
        return self.table[self.table.definition == definition]

    def at(self, alpha_deg: float, definition: str) -> pd.Series:
        t = self.rows(definition)
        return t.iloc[int(np.argmin(np.abs(t.alpha_deg.to_numpy() - alpha_deg)))]

    def plateau_end(self, definition: str, share: float = 0.05, column: str = "tolerance") -> float:
        """The largest alpha (deg) up to which `column` stays within `share` of its value at alpha = 0."""
        t = self.rows(definition).sort_values("alpha_deg")
        ref = float(t[column].iloc[0])
        keep = (t[column] >= (1 - share) * ref).to_numpy()
        last = len(keep) if keep.all() else int(np.argmin(keep))
        return float(t.alpha_deg.iloc[max(last - 1, 0)])

    def binding(self, alpha_deg: float, definition: str) -> EdgeLimit:
        """What ends the nearer edge at alpha, the one the tolerance min(|dt_minus|, dt_plus) is: a measurement of
        the swing when EdgeLimit.SWING, else a window's or a rule's number."""
        row = self.at(alpha_deg, definition)
        return EdgeLimit(row.limit_minus if -row.dt_minus <= row.dt_plus else row.limit_plus)

    def allowance_for(self, tolerance: float) -> float:
        """The allowance P (m) past the plane for which the allowance rule gives `tolerance` (s) at alpha = 0, by
        linear interpolation in `allowances` (nan outside their range)."""
        a = self.allowances.sort_values("allowance")
        tol = a.tolerance.to_numpy()
        if len(a) < 2 or not tol.min() <= tolerance <= tol.max():
            return math.nan
        return float(np.interp(tolerance, tol, a.allowance.to_numpy()))


THROW_SEED = 2006  # the reproduction's seed: the first throws of its sweeps (throw i does not depend on how many)


def timing_throws(config: ExperimentConfig, n: int, seed: int = THROW_SEED) -> pd.DataFrame:
    """The true velocities at the hitting plane (columns throw_id, vx, vy, vz; m/s) of the first `n` throws the
    config's distribution draws with `seed`: the throws the simulation sends."""
    if n <= 0:
        return pd.DataFrame(columns=["throw_id", "vx", "vy", "vz"])
    df = generate_throws(config.throws, config.ball, n, seed, workers=1)
    df = df[df.cross_vx.notna()]
    return pd.DataFrame({"throw_id": df.throw_id.astype(int), "vx": df.cross_vx, "vy": df.cross_vy,
                         "vz": df.cross_vz}).reset_index(drop=True)


def bat_segments(robot: Robot, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World endpoints (N, 3) of the bat's axis: from the flange (q5 = tool d) to the bat's far end."""
    near = np.array([robot.bat_point(qi, robot.tool_d) for qi in q])
    far = np.array([robot.bat_point(qi, robot.tool_d + robot.bat_length) for qi in q])
    return near, far


def _window_row(w: ContactWindow, **keys) -> dict:
    return dict(**keys, dt_minus=w.dt_minus, dt_plus=w.dt_plus, tolerance=w.tolerance, half_width=w.half_width,
                contact_at_zero=w.contact_at_zero, t_graze_minus=w.t_minus, t_graze_plus=w.t_plus,
                bat_speed_minus=w.speed_minus, bat_speed_plus=w.speed_plus, limit_minus=str(w.limit_minus),
                limit_plus=str(w.limit_plus))


class _Swing:
    """The designed swing's bat, sampled at 1 ms, ready for contact windows of any definition."""

    def __init__(self, robot: Robot, record, t_b: float, q5: float):
        self.record, self.t_b = record, t_b
        self.near, self.far = bat_segments(robot, record.q)
        self.r_e = np.array([robot.bat_point(qi, q5) for qi in record.q])

    def window(self, d: TimingDefinition, point: np.ndarray, velocity: np.ndarray, contact: float,
               res: Resolution, dt_max: float, past_plane: float | None = None) -> ContactWindow:
        keep = self.record.t <= self.t_b + d.window_after + 1e-12
        a, b = (self.near, self.far) if d.body == "segment" else (self.r_e, self.r_e)
        allowance = (contact if past_plane is None else past_plane) if d.past_plane else None
        return contact_window(self.record.t[keep], a[keep], b[keep], point, self.t_b, velocity, contact, dt_max,
                              res.timing_upsample, allowance)


def timing_tolerance(robot: Robot, planner_config: PlannerConfig, variant: str | None = None,
                     resolution: Resolution | None = None, point: Sequence[float] | None = None,
                     alphas_deg: Iterable[float] | None = None, ball_speed: float = BALL_SPEED,
                     delta_2: float = DELTA_2, outcome: OutcomeConfig | None = None, dt_max: float = 0.5,
                     throw_velocities: pd.DataFrame | None = None) -> TimingTolerance:
    """Section 4.4 / Fig. 14 by eq. 20: the commanded swing for a ball predicted exactly at `point` (default: the
    nominal hitting point) at t_b, never re-planned (eq. 20 shifts the ball in time along its path, so every estimate
    is the same point); the ball really arrives at t_b + dt on a straight line at `ball_speed` from incidence angle
    alpha. Contact: ball centre within the bat's radius (Delta_1) + `delta_2` of the bat (`definitions`).
    `throw_velocities` (columns throw_id, vx, vy, vz: m/s at the plane) adds each throw's window for its own
    velocity, through the same point."""
    clock = time.perf_counter()
    res = resolution or Resolution()
    planner = planner_for(robot, planner_config, variant)
    point = np.asarray(planner.config.nominal_hit_point if point is None else point, float)
    record = preview(planner, lambda s: point)
    if record is None:
        raise DomainError(f"{planner.variant}: no swing to {point.round(3).tolist()}: "
                          f"{planner.refusals[-1].describe()}")
    swing = _Swing(robot, record, planner.t_b, float(planner.q_b_initial[4]))  # r_e: the point aimed at r_b
    contact = robot.bat_radius + delta_2
    found = definitions(planner.config, outcome)
    if alphas_deg is None:
        alphas_deg = np.arange(0.0, res.timing_alpha_max + 1e-9, res.timing_alpha_step)
    rows = [_window_row(swing.window(d, point, ball_velocity(math.radians(alpha), ball_speed), contact, res, dt_max),
                        variant=planner.variant, definition=d.name, alpha_deg=float(alpha))
            for d in found for alpha in alphas_deg]
    rule = next(d for d in found if d.past_plane)
    allowances = [_window_row(swing.window(rule, point, ball_velocity(0.0, ball_speed), contact, res, dt_max, p),
                              variant=planner.variant, allowance=p) for p in ALLOWANCES]
    throws = []
    for r in (throw_velocities.itertuples(index=False) if throw_velocities is not None else ()):
        v = np.array([r.vx, r.vy, r.vz], float)
        speed, descent = float(np.linalg.norm(v)), math.degrees(math.atan2(-v[2], math.hypot(v[0], v[1])))
        throws += [_window_row(swing.window(d, point, v, contact, res, dt_max), variant=planner.variant,
                               definition=d.name, throw_id=int(r.throw_id), speed=speed, alpha_deg=descent)
                   for d in found if not d.cutoff]
    i_b = int(np.argmin(np.abs(record.t - planner.t_b)))
    return TimingTolerance(planner.variant, point, contact, float(record.bat_speed[i_b]), found, pd.DataFrame(rows),
                           pd.DataFrame(allowances), pd.DataFrame(throws), ball_speed, time.perf_counter() - clock)
