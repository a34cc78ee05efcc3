"""The paper's section-4 analyses (Senoo, Namiki, Ishikawa 2006, Figs. 11-14), for every trajectory generator.

Each analysis drives the real HybridPlanner (core/planner.py) tick by tick, without physics, so what
it measures is what the simulated arm is commanded to do:

- 4.1 `swing_torques` (Fig. 11): the hitting point moves 10 cm up during the swing; joint velocities and
  torques (eq. 17, rotor inertia included) of the first plan (from r_b(0) alone) and of the corrected plan
  (what the planner commands), against the limits (eq. 15), with the peak use of each limit.
- 4.2 `strike_zone` (Fig. 12): grid points on the surface of eq. 18 at which the planner's own swing-start
  check accepts a swing. With q2 fixed and the forearm orthogonal to e_x (eq. 14), the elbow point of a
  hitting point at x is r^SW(q1(x)), q1 = -/+ acos(x / (L_u sin q2)), and the hitting point lies in the
  plane x around it: r = r^SW + L (0, cos phi, sin phi). The paper's L is its fixed forearm length L_f,
  which makes S a 2-D surface; batbot's virtual joint q5 (the contact point along the bat) makes L a
  range instead, and Barrett's elbow offset a = 45 mm makes it L = |r_HT| = sqrt(q5^2 + 2 a rho), not q5
  (core/robot.py), so the grid runs over L a little beyond [q5_min - a, q5_max + a] and lets l^-1 decide.
  The zone is therefore a region of each plane x; the one the estimator uses is the hitting plane
  x = 0.33 m, which is what the pitcher's view (height, width, area) is measured on. A point is in the zone
  when the planner accepts the swing AND its first plan ends on time AND stays within the limits on the
  1 ms servo grid: for Ruckig the planner also accepts plans that end late (up to ~0.4 s) and misses narrow
  torque peaks between its 5 ms swing-start samples; both are kept apart (`accepted`, `why`), not hidden.
- 4.3 `trackable_region` (Fig. 13): from a high and a low start point in the zone the hitting point moves
  at 2 m/s along a ray in plane (9) and stops after a distance d; the largest d the arm still follows
  (no limit violation, bat point at t_b within 1 mm of the moved point) per direction, and what bounds it.
- 4.4 `timing_tolerance` (Fig. 14): the swing is planned for a ball at r_b at t_b; the ball comes at t_b + dt
  on a straight line at 6 m/s from incidence angle alpha; contact when the bat's axis segment comes within
  Delta_1 + Delta_2 = 10 cm of the ball's centre (eq. 20). The range of dt with contact, per alpha, at any
  time of the swing and follow-through, and (`*_swing`) by the planned impact t_b. Each edge says whether
  the swing ends it or the analysed time window does (a ball so early that it passes the resting bat
  before the swing starts, or so late that it meets the bat at rest after the follow-through).

`paper_comparison` sets the paper's figures beside batbot's; `write_results` writes Parquet tables,
PNG figures (Agg) and a JSON summary, every file atomically (temp file + os.replace).
"""

from __future__ import annotations

import json
import math
import time
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from batbot.core import __version__
from batbot.core.atomic import write_atomic
from batbot.core.config import ExperimentConfig, PlannerConfig
from batbot.core.dynamics_check import J2_MOTOR_RATIO, J3_MOTOR_RATIO, DynamicsChecker, Usage, Violation
from batbot.core.errors import DomainError, InputError
from batbot.core.figures import pyplot, save
from batbot.core.outcome import OutcomeConfig
from batbot.core.plan_preview import moving_point, preview
from batbot.core.planner import TICK, HitEstimate, HybridPlanner, Phase, swing_duration_ticks
from batbot.core.refusal import Refusal, RefusalKind
from batbot.core.robot import Robot
from batbot.core.swing_generators import VARIANTS

ANALYSES = ("swing", "zone", "track", "timing")
PAPER_MOVE = (0.0, 0.0, 0.10)  # m: section 4.1, the hitting point moves 10 cm up during the swing
TRACK_SPEED = 2.0  # m/s: section 4.3, the fastest hitting-point movement seen in the experiments
TRACK_TOLERANCE = 1e-3  # m: the bat point at t_b must be this close to the moved hitting point
BALL_SPEED = 6.0  # m/s: section 4.4
DELTA_2 = 0.05  # m: section 4.4, the paper's ball radius in eq. 20 (the bat's Delta_1 comes from the model)
LATE = 1e-3  # s: a first plan later than this (Ruckig) does not reach the hitting point within t_b

# The limit families the analyses name, from the planner's typed refusals and the checker's violations.
BOUND_OF_REFUSAL = {RefusalKind.Q5_RANGE: "q5 range", RefusalKind.JOINT_RANGE: "joint range",
                    RefusalKind.VELOCITY: "velocity", RefusalKind.TORQUE: "torque", RefusalKind.OUT_OF_ZONE: "reach",
                    RefusalKind.NO_TRAJECTORY: "trajectory", RefusalKind.TOO_LATE: "late start",
                    RefusalKind.NOT_CONFIDENT: "not confident"}


# ---------------------------------------------------------------------------------------------------
# Resolution
# ---------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Resolution:
    """Grid sizes of the analyses. `Resolution()` is the default (each analysis well under a minute per
    variant on two cores); `Resolution.quick()` is for tests and a first look (seconds)."""

    zone_l_step: float = 0.01  # m, radial step on the hitting plane
    zone_phi_step: float = 2.0  # deg, angular step on the hitting plane
    zone_slices: int = 6  # further planes x for the 3-D view (coarser grid)
    zone_slice_l_step: float = 0.025  # m
    zone_slice_phi_step: float = 5.0  # deg
    track_directions: int = 24  # rays per start point (a multiple of 4 includes both tangents)
    track_scan_step: float = 0.04  # m, first scan along a ray, then bisection
    track_tol: float = 0.005  # m, bisection resolution of the trackable distance
    timing_alpha_step: float = 1.0  # deg
    timing_alpha_max: float = 60.0  # deg
    timing_dt_step: float = 0.001  # s, scan step outward from dt = 0, then bisection
    timing_dt_tol: float = 0.0001  # s, resolution of the tolerance edges
    timing_upsample: int = 10  # samples per 1 ms tick for the bat-ball distance (linear interpolation)

    @classmethod
    def quick(cls) -> Resolution:
        return cls(zone_l_step=0.04, zone_phi_step=10.0, zone_slices=2, zone_slice_l_step=0.06,
                   zone_slice_phi_step=20.0, track_directions=8, track_scan_step=0.1, track_tol=0.02,
                   timing_alpha_step=15.0, timing_dt_step=0.004, timing_dt_tol=0.0005, timing_upsample=4)


def _planner(robot: Robot, planner_config: PlannerConfig, variant: str | None) -> HybridPlanner:
    if variant is not None and variant not in VARIANTS:
        raise InputError("variant", f"{variant!r} is not allowed; use {' or '.join(VARIANTS)}")
    config = planner_config if variant is None else planner_config.model_copy(update={"variant": variant})
    return HybridPlanner(robot, config)


def _elbow_for_plane(robot: Robot, planner: HybridPlanner, x: float) -> np.ndarray:
    """r^SW of a hitting point at x: eq. 14 puts the elbow in the plane x; q1's sign is the branch of the
    planner's reference posture. (The other branch, the elbow on the far side of the robot, needs q1 to
    turn by about 2.3 rad within t_b from q_s: the quintic is refused there, and Ruckig plans it late.)"""
    q2 = planner.config.q2
    reach = robot.upper_arm_length * math.sin(q2)
    if abs(x) > abs(reach):
        raise DomainError(f"plane x = {x:.3f} m is beyond the elbow's reach |x| <= {abs(reach):.3f} m")
    q1 = planner.branch.shoulder * math.acos(x / reach)
    return robot.elbow_point(q1, q2)


# ---------------------------------------------------------------------------------------------------
# Refusals and violations -> the limit that bounds
# ---------------------------------------------------------------------------------------------------


def bound_of(refusal: Refusal | None) -> tuple[str, str]:
    """(bound, detail) of a typed refusal: bound is one of "q5 range", "joint range", "velocity", "torque",
    "torque (J2/J3 motors)", "reach", "trajectory", "late start", "not confident"; detail names the joint."""
    if refusal is None:
        return "", ""
    bound = BOUND_OF_REFUSAL[refusal.kind]
    if refusal.kind is RefusalKind.TORQUE and refusal.joint == 0:
        bound = "torque (J2/J3 motors)"
    joint = {None: "", 0: "J2/J3 motors", 5: "q5"}.get(refusal.joint, f"J{refusal.joint}")
    return bound, f"{joint} {refusal.kind}".strip()


def bound_of_violation(violation: Violation) -> tuple[str, str]:
    """(bound, detail) of the first limit a plan breaks (as the planner would refuse it)."""
    return bound_of(Refusal.of_violation(violation, violation.t))


def _swing_start(planner: HybridPlanner, point: np.ndarray) -> tuple[bool, Refusal | None, float]:
    """The planner's own swing-start decision for a ball predicted at `point` in exactly t_b:
    (accepted, its refusal, lateness of the first plan in s)."""
    planner.reset()
    planner.tick(0.0, HitEstimate(point, planner.t_b, True))
    if planner.phase is Phase.SWING:
        return True, None, planner.max_lateness
    return False, planner.refusals[-1], 0.0


class _Verdict:
    """Whether a hitting point is in the strike zone: the planner starts a swing (its own check), the first
    plan ends on time (Ruckig may plan longer than t_b; the planner does not refuse that) and stays within
    every limit on the 1 ms grid of the servo (the planner's swing-start check samples every `check_step`,
    5 ms, and can miss the narrow torque peaks of a jerk-limited plan)."""

    def __init__(self, planner: HybridPlanner):
        self.planner = planner
        self.checker = DynamicsChecker(planner.robot, planner.config.limit_fraction)
        self.times = np.arange(swing_duration_ticks(planner.t_b) + 1) * TICK

    def __call__(self, point: np.ndarray) -> dict:
        planner = self.planner
        ok, refusal, late = _swing_start(planner, point)
        bound, detail = bound_of(refusal)
        why = "" if ok else "refused"
        if ok and late > LATE:
            bound, detail, why = "time (late plan)", f"first plan {late * 1e3:.0f} ms late", "late"
        elif ok:
            self.checker.reset()
            found = self.checker.check_many(self.times, *planner.first_plan.evaluate(self.times), record=False)
            if found:
                bound, detail = bound_of_violation(found[0])
                why = "missed by planner"
        return dict(accepted=ok, lateness=late, in_zone=why == "", bound=bound, detail=detail, why=why,
                    refusal="" if refusal is None else str(refusal.kind))


# ---------------------------------------------------------------------------------------------------
# 4.1 Swing torques (Fig. 11)
# ---------------------------------------------------------------------------------------------------


@dataclass
class SwingTorques:
    """Section 4.1 for one variant. `series`: one row per 1 ms sample and plan ("first": planned at swing
    start from r_b(0), swing only; "corrected": what the planner commands, swing and follow-through) with
    q, qd, qdd, tau per joint (SI) and the J2/J3 motor use. `peaks`: per source, quantity and joint the peak
    value, its limit and the use = peak / limit; "planner" is the planner's own DynamicsChecker."""

    variant: str
    start: np.ndarray
    move: np.ndarray
    series: pd.DataFrame
    peaks: pd.DataFrame
    planner_usage: Usage
    violations: list[str]
    q_b_initial: np.ndarray
    q_b_final: np.ndarray
    bat_speed_peak: float  # m/s, during the swing
    elapsed: float = 0.0  # s

    @property
    def peak_torque_use(self) -> float:
        """Largest |tau| / tau_max (joints and J2/J3 motor coupling) of the commanded swing + follow-through."""
        p = self.peaks
        rows = p[(p.source != "first") & (p.source != "planner") & p.quantity.isin(["torque", "j23_motor"])]
        return float(rows.use.max())

    @property
    def peak_velocity_use(self) -> float:
        p = self.peaks
        return float(p[(p.source != "first") & (p.source != "planner") & (p.quantity == "velocity")].use.max())

    def peak_use(self, source: str, quantity: str) -> np.ndarray:
        """(4,) per-joint use of `quantity` ("velocity"/"torque") for `source`."""
        p = self.peaks
        rows = p[(p.source == source) & (p.quantity == quantity)].sort_values("joint")
        return rows.use.to_numpy()


def _peak_rows(robot: Robot, source: str, q, qd, tau) -> list[dict]:
    lim = robot.limits
    v_max, tau_max = np.asarray(lim.velocity_max), np.asarray(lim.torque_max)
    rows = []
    for j in range(4):
        peak_v, peak_t = float(np.abs(qd[:, j]).max()), float(np.abs(tau[:, j]).max())
        rows.append(dict(source=source, quantity="velocity", joint=j + 1, peak=peak_v, limit=v_max[j],
                         use=peak_v / v_max[j]))
        rows.append(dict(source=source, quantity="torque", joint=j + 1, peak=peak_t, limit=tau_max[j],
                         use=peak_t / tau_max[j]))
        margin = float(np.minimum(q[:, j] - robot.q_min[j], robot.q_max[j] - q[:, j]).min())
        rows.append(dict(source=source, quantity="position_margin", joint=j + 1, peak=margin, limit=np.nan,
                         use=np.nan))
    if lim.j23_motor_torque_max is not None:
        motor = float((np.abs(tau[:, 1]) / J2_MOTOR_RATIO + np.abs(tau[:, 2]) / J3_MOTOR_RATIO).max())
        rows.append(dict(source=source, quantity="j23_motor", joint=0, peak=motor, limit=lim.j23_motor_torque_max,
                         use=motor / lim.j23_motor_torque_max))
    return rows


def _series_frame(plan: str, t, q, qd, qdd, tau, robot: Robot, t_b: float) -> pd.DataFrame:
    data = {"plan": plan, "t": t, "phase": np.where(t <= t_b + 1e-12, "swing", "follow_through")}
    for name, arr in (("q", q), ("qd", qd), ("qdd", qdd), ("tau", tau)):
        for j in range(4):
            data[f"{name}{j + 1}"] = arr[:, j]
    j23 = robot.limits.j23_motor_torque_max
    data["j23_use"] = ((np.abs(tau[:, 1]) / J2_MOTOR_RATIO + np.abs(tau[:, 2]) / J3_MOTOR_RATIO) / j23
                       if j23 else np.nan)
    return pd.DataFrame(data)


def swing_torques(robot: Robot, planner_config: PlannerConfig, variant: str | None = None,
                  start: Sequence[float] | None = None, move: Sequence[float] = PAPER_MOVE) -> SwingTorques:
    """Section 4.1 / Fig. 11: the hitting point moves from `start` (default: the nominal hitting point) by
    `move` (default 10 cm up) linearly over the swing; velocities and torques of the first and the corrected
    plan against the limits. Raises DomainError if the planner refuses the swing."""
    clock = time.perf_counter()
    planner = _planner(robot, planner_config, variant)
    start = np.asarray(planner.config.nominal_hit_point if start is None else start, float)
    move = np.asarray(move, float)
    t_b = planner.t_b
    record = preview(planner, moving_point(start, move, t_b))
    if record is None:
        raise DomainError(f"{planner.variant}: no swing to {start.round(3).tolist()}: "
                          f"{planner.refusals[-1].describe()}")
    swing = record.t <= t_b + 1e-12
    ts = record.t[swing]
    fq, fqd, fqdd = planner.first_plan.evaluate(ts)
    ftau = np.array([robot.inverse_dynamics(*x) for x in zip(fq, fqd, fqdd, strict=True)])
    series = pd.concat([_series_frame("first", ts, fq, fqd, fqdd, ftau, robot, t_b),
                        _series_frame("corrected", record.t, record.q, record.qd, record.qdd, record.tau, robot, t_b)],
                       ignore_index=True)
    rows = _peak_rows(robot, "first", fq, fqd, ftau)
    rows += _peak_rows(robot, "corrected", record.q[swing], record.qd[swing], record.tau[swing])
    rows += _peak_rows(robot, "follow_through", record.q[~swing], record.qd[~swing], record.tau[~swing])
    usage = planner.checker.usage
    lim = robot.limits
    for j in range(4):
        rows.append(dict(source="planner", quantity="velocity", joint=j + 1,
                         peak=usage.velocity[j] * lim.velocity_max[j], limit=lim.velocity_max[j],
                         use=usage.velocity[j]))
        rows.append(dict(source="planner", quantity="torque", joint=j + 1, peak=usage.peak_torque[j],
                         limit=lim.torque_max[j], use=usage.torque[j]))
        rows.append(dict(source="planner", quantity="position_margin", joint=j + 1, peak=usage.position_margin[j],
                         limit=np.nan, use=np.nan))
    if lim.j23_motor_torque_max is not None:
        rows.append(dict(source="planner", quantity="j23_motor", joint=0,
                         peak=usage.j23_motor * lim.j23_motor_torque_max, limit=lim.j23_motor_torque_max,
                         use=usage.j23_motor))
    peaks = pd.DataFrame(rows)
    peaks.insert(0, "variant", planner.variant)
    series.insert(0, "variant", planner.variant)
    return SwingTorques(planner.variant, start, move, series, peaks, usage,
                        [v.describe() for v in planner.violations], planner.q_b_initial.copy(), planner.q_b.copy(),
                        float(record.bat_speed[swing].max()), time.perf_counter() - clock)


# ---------------------------------------------------------------------------------------------------
# 4.2 Strike zone (Fig. 12)
# ---------------------------------------------------------------------------------------------------


@dataclass
class StrikeZone:
    """Section 4.2 for one variant. `points`: one row per grid point (plane x, polar coordinates L, phi
    around the elbow point (ey, ez), world x, y, z) with the planner's decision `accepted` (it starts a
    swing; `refusal` is its text otherwise), `lateness` of its first plan, and `in_zone`: accepted, on time
    and within every limit on a 1 ms grid (see _Verdict). For points outside the zone, `why` is "refused"
    (by the planner), "late" (accepted, but the first plan ends after t_b) or "missed by planner"
    (accepted, but the first plan breaks a limit between the planner's 5 ms samples); `bound`/`detail`
    name the limit. `edge`: refused points next to the zone on the hitting plane (outer, inner, upper,
    lower). For the quintic, accepted and in_zone coincide."""

    variant: str
    plane_x: float
    elbow: np.ndarray  # r^SW on the hitting plane
    points: pd.DataFrame
    l_step: float
    phi_step: float  # rad
    elapsed: float = 0.0

    def _plane(self, column: str = "in_zone") -> pd.DataFrame:
        p = self.points
        return p[p.on_plane & p[column]]

    def extent(self, column: str = "in_zone") -> dict[str, float]:
        """Height (z) and width (y) in m of the zone's grid points on the hitting plane, the area (m^2)
        of their polar cells, and the z/y range."""
        z = self._plane(column)
        if z.empty:
            return dict(height=0.0, width=0.0, area=0.0, z_min=np.nan, z_max=np.nan, y_min=np.nan, y_max=np.nan,
                        points=0)
        area = float((z.L * self.l_step * self.phi_step).sum())
        return dict(height=float(z.z.max() - z.z.min()), width=float(z.y.max() - z.y.min()), area=area,
                    z_min=float(z.z.min()), z_max=float(z.z.max()), y_min=float(z.y.min()), y_max=float(z.y.max()),
                    points=len(z))

    def projected_extent(self) -> dict[str, float]:
        """Height and width of every plane's zone points seen along x (the 3-D zone's silhouette)."""
        z = self.points[self.points.in_zone]
        return dict(height=float(z.z.max() - z.z.min()) if len(z) else 0.0,
                    width=float(z.y.max() - z.y.min()) if len(z) else 0.0)

    def edge_bounds(self) -> dict[str, dict[str, int]]:
        """Per edge of the zone on the hitting plane, how many boundary points each limit refuses."""
        p = self.points
        p = p[p.on_plane & (p.edge != "")]
        return {edge: dict(Counter(g.bound).most_common()) for edge, g in p.groupby("edge")}

    def refusals(self) -> dict[str, int]:
        p = self.points
        return dict(Counter(p[p.on_plane & ~p.in_zone].bound).most_common())


def in_strike_zone(planner: HybridPlanner, point: Sequence[float]) -> dict:
    """The zone's criterion for any point: {accepted (the planner swings), in_zone (and on time and within
    the limits on a 1 ms grid), bound, detail, why, lateness, refusal}."""
    return _Verdict(planner)(np.asarray(point, float))


def _zone_grid(robot: Robot, verdict: _Verdict, x: float, l_step: float, phi_step: float,
               on_plane: bool) -> tuple[list[dict], np.ndarray, np.ndarray]:
    elbow = _elbow_for_plane(robot, verdict.planner, x)
    a = robot.elbow_offset
    lim = robot.limits
    ls = np.arange(max(lim.q5_min - a - 2 * l_step, l_step), lim.q5_max + a + 2 * l_step + 1e-9, l_step)
    phis = np.arange(0.0, 2 * math.pi - 1e-9, phi_step)
    rows = []
    for i, L in enumerate(ls):
        for k, phi in enumerate(phis):
            p = elbow + L * np.array([0.0, math.cos(phi), math.sin(phi)])
            rows.append(dict(plane_x=x, on_plane=on_plane, i=i, k=k, L=L, phi=phi, ey=L * math.cos(phi),
                             ez=L * math.sin(phi), x=p[0], y=p[1], z=p[2], **verdict(p)))
    return rows, ls, phis


def _mark_edges(rows: list[dict], n_l: int, n_phi: int) -> None:
    """Refused plane points with a zone point as 4-neighbour in (L, phi): which edge they are on."""
    inside = np.zeros((n_l, n_phi), bool)
    for r in rows:
        inside[r["i"], r["k"]] = r["in_zone"]
    for r in rows:
        r["edge"] = ""
        if r["in_zone"]:
            continue
        i, k = r["i"], r["k"]
        if i > 0 and inside[i - 1, k]:
            r["edge"] = "outer"
        elif i + 1 < n_l and inside[i + 1, k]:
            r["edge"] = "inner"
        elif inside[i, (k - 1) % n_phi] or inside[i, (k + 1) % n_phi]:
            # angular neighbour: above or below the zone (the neighbour's z against this point's z)
            dz = [math.sin(r["phi"]) - math.sin(r["phi"] + d) for d in (-1, 1)
                  if inside[i, (k + d) % n_phi]]
            r["edge"] = "upper" if max(dz) > 0 else "lower"


def strike_zone(robot: Robot, planner_config: PlannerConfig, variant: str | None = None,
                resolution: Resolution | None = None, plane_x: float | None = None,
                slices: Sequence[float] | None = None,
                progress: Callable[[float], None] | None = None) -> StrikeZone:
    """Section 4.2 / Fig. 12: the grid points of the hitting plane x = `plane_x` (default: the nominal
    hitting point's x) and of `slices` further planes (default: evenly between 0.05 m and the elbow's reach)
    at which the planner starts a swing that reaches them on time, with the reasons of every refusal."""
    clock = time.perf_counter()
    res = resolution or Resolution()
    planner = _planner(robot, planner_config, variant)
    x0 = float(planner.config.nominal_hit_point[0] if plane_x is None else plane_x)
    if slices is None:
        reach = robot.upper_arm_length * math.sin(planner.config.q2)
        slices = [x for x in np.linspace(0.05, 0.95 * reach, res.zone_slices) if abs(x - x0) > 0.02]
    verdict = _Verdict(planner)
    rows, ls, phis = _zone_grid(robot, verdict, x0, res.zone_l_step, math.radians(res.zone_phi_step), True)
    _mark_edges(rows, len(ls), len(phis))
    for n, x in enumerate(slices):
        if progress:
            progress((n + 1) / (len(slices) + 1))
        more, _, _ = _zone_grid(robot, verdict, float(x), res.zone_slice_l_step,
                                math.radians(res.zone_slice_phi_step), False)
        for r in more:
            r["edge"] = ""
        rows += more
    points = pd.DataFrame(rows)
    points.insert(0, "variant", planner.variant)
    return StrikeZone(planner.variant, x0, _elbow_for_plane(robot, planner, x0), points, res.zone_l_step,
                      math.radians(res.zone_phi_step), time.perf_counter() - clock)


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
    elbow_branch: int = 1  # the swing's elbow branch (core/robot.py, Branch)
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
    elbow = _elbow_for_plane(robot, planner, nominal[0])
    rel = nominal - elbow
    L, phi = math.hypot(rel[1], rel[2]), math.atan2(rel[2], rel[1])
    verdict = _Verdict(planner)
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
    planner = _planner(robot, planner_config, variant)
    starts = {k: np.asarray(v, float) for k, v in (starts or default_track_starts(robot, planner)).items()}
    cap = speed * planner.t_b
    rows = []
    n_dir = res.track_directions
    elbow = None
    verdict = _Verdict(planner)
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
    planner = _planner(robot, planner_config, variant)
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


# ---------------------------------------------------------------------------------------------------
# All of them, the comparison with the paper, and the outputs
# ---------------------------------------------------------------------------------------------------


@dataclass
class AnalysisResults:
    """Results per analysis and variant (absent analyses are empty dicts)."""

    config_name: str = ""
    robot_profile: str = ""
    quick: bool = False
    swing: dict[str, SwingTorques] = field(default_factory=dict)
    zone: dict[str, StrikeZone] = field(default_factory=dict)
    track: dict[str, TrackableRegion] = field(default_factory=dict)
    timing: dict[str, TimingTolerance] = field(default_factory=dict)
    robot: Robot | None = field(default=None, repr=False)

    def runtimes(self) -> dict[str, dict[str, float]]:
        return {name: {v: r.elapsed for v, r in getattr(self, name).items()} for name in ANALYSES}


def parse_selection(which: str, variant: str) -> tuple[list[str], list[str]]:
    """`which` (all or a comma list of swing, zone, track, timing) and `variant` (all, or one of VARIANTS)."""
    names = list(ANALYSES) if which == "all" else [w.strip() for w in which.split(",") if w.strip()]
    bad = [w for w in names if w not in ANALYSES]
    if bad or not names:
        raise InputError("--which", f"{which!r} is not allowed; use all or a comma list of {', '.join(ANALYSES)}")
    if variant == "all":
        return names, list(VARIANTS)
    if variant in VARIANTS:
        return names, [variant]
    raise InputError("--variant", f"{variant!r} is not allowed; use all or one of {', '.join(VARIANTS)}")


def run_analyses(config: ExperimentConfig, which: str = "all", variant: str = "all", quick: bool = False,
                 progress: Callable[[str, float], None] | None = None) -> AnalysisResults:
    """Run the selected analyses for the selected variants on `config`'s robot and planner."""
    names, variants = parse_selection(which, variant)
    res = Resolution.quick() if quick else Resolution()
    robot = Robot(config.robot_profile)
    pc = config.planner
    out = AnalysisResults(config.name, robot.limits.name, quick, robot=robot)

    def tell(label: str) -> Callable[[float], None] | None:
        if progress is None:
            return None
        progress(label, 0.0)
        return lambda f: progress(label, f)

    for v in variants:
        if "swing" in names:
            tell(f"swing {v}")
            out.swing[v] = swing_torques(robot, pc, v)
        if "zone" in names:
            out.zone[v] = strike_zone(robot, pc, v, res, progress=tell(f"zone {v}"))
        if "track" in names:
            out.track[v] = trackable_region(robot, pc, v, res, progress=tell(f"track {v}"))
        if "timing" in names:
            tell(f"timing {v}")
            out.timing[v] = timing_tolerance(robot, pc, v, res, margin=config.outcome.window_after)
    return out


def _cm(x: float) -> str:
    return f"{100 * x:.0f} cm"


def _ms(x: float) -> str:
    return f"{1e3 * x:.0f} ms"


def _edge(w: pd.Series, side: str) -> str:
    value = w[f"dt_{side}"]
    limit = w[f"limit_{side}"]
    text = f"{'−' if side == 'minus' else '+'}{_ms(abs(value))}"
    return text if limit == "swing" else f"{text} ({limit})"


def paper_comparison(results: AnalysisResults) -> list[dict]:
    """Rows {quantity, paper, batbot_<variant> for each variant analysed, note}: the paper's section-4 figures
    beside batbot's, formatted with units ("—" where an analysis was not run for a variant)."""
    rows: list[dict] = []
    variants = [v for v in VARIANTS if any(v in getattr(results, a) for a in ANALYSES)]

    def row(quantity: str, paper: str, values: dict[str, str], note: str) -> None:
        rows.append(dict(quantity=quantity, paper=paper, **{f"batbot_{v}": values.get(v, "—") for v in variants},
                         note=note))

    zone = results.zone
    if zone:
        ext = {v: z.extent() for v, z in zone.items()}
        plane_x = next(iter(zone.values())).plane_x
        row("strike zone height (seen from the pitcher)", "about 100 cm",
            {v: _cm(e["height"]) for v, e in ext.items()},
            f"z extent of the zone's grid points on the hitting plane x = {plane_x:.2f} m")
        row("strike zone width (seen from the pitcher)", "about 60 cm", {v: _cm(e["width"]) for v, e in ext.items()},
            "y extent on the same plane")
        row("strike zone area", "(≤ 0.6 m², the 100 × 60 cm box)", {v: f"{e['area']:.2f} m²" for v, e in ext.items()},
            "sum of the zone's polar grid cells on the plane")
        edges = {v: "; ".join(f"{edge}: {max(c, key=c.get)}" for edge, c in sorted(z.edge_bounds().items()))
                 for v, z in zone.items()}
        row("what bounds the strike zone", "the limits of eq. 15 (not itemised)", edges,
            "most frequent limit among the refused grid points next to the zone, per edge")
        extra = {v: z.points[z.points.on_plane & z.points.accepted & ~z.points.in_zone] for v, z in zone.items()}
        if any(len(e) for e in extra.values()):
            acc = {v: z.extent("accepted") for v, z in zone.items()}
            row("zone as the planner accepts it (height × width)", "—",
                {v: f"{_cm(a['height'])} × {_cm(a['width'])}; {len(extra[v])} points late or beyond a limit"
                 for v, a in acc.items()},
                "planner.py accepts late Ruckig plans and checks the plan every 5 ms only; "
                "such points are not in the zone above")
    track = results.track
    if track:
        cap = next(iter(track.values())).cap
        row("trackable distance along the circle (2 m/s)", "about 40 cm",
            {v: ", ".join(f"{k} {_cm(d)}" for k, d in t.along_circle().items()) for v, t in track.items()},
            f"mean of the two tangential rays per start point; cap 2 m/s × t_b = {_cm(cap)}")
        row("what bounds the trackable region", "range limits (q5) or the time limit, not velocity/torque",
            {v: ", ".join(f"{b} {n}" for b, n in t.bounds().items()) for v, t in track.items()},
            "rays per bound (time = the 2 m/s × t_b cap)")
    timing = results.timing
    if timing:
        margin = next(iter(timing.values())).margin
        for alpha, paper in ((0, "48 ms (≈ 20 % of t_b)"), (10, "48 ms"), (23, "48 ms (saturation)"), (45, "less")):
            row(f"timing tolerance at α = {alpha}° (ball early / late)", paper,
                {v: f"{_ms(t.at(alpha).tolerance)} ({_edge(t.at(alpha), 'minus')} / {_edge(t.at(alpha), 'plus')})"
                 for v, t in timing.items()},
                f"eq. 20: min(|Δt−|, Δt+), contact during the swing (to t_b + {margin * 1e3:.0f} ms) with the ball on "
                "its approach; in brackets both edges and, when it is not the swing, what ends them")
        row("tolerance flat up to (saturation angle)", "23°",
            {v: f"{t.plateau_end():.0f}°" for v, t in timing.items()},
            "largest α up to which the tolerance stays within 5 % of its value at α = 0")
        row("bat speed at the planned impact", "about 6 m/s near the hitting point",
            {v: f"{t.bat_speed_at_impact:.2f} m/s" for v, t in timing.items()}, "of the planned contact point")
    swing = results.swing
    if swing:
        row("peak torque use in the 10 cm swing", "below the limits, with a margin",
            {v: f"{100 * s.peak_torque_use:.0f} % (planner's checker: "
                f"{100 * max(s.planner_usage.torque.max(), s.planner_usage.j23_motor):.0f} %)"
             for v, s in swing.items()},
            "max |τ|/τ_max over joints and the J2/J3 motor coupling, commanded swing + follow-through; the "
            "checker's peaks also cover the look-ahead samples of each re-plan")
        row("peak velocity use in the 10 cm swing", "—",
            {v: f"{100 * s.peak_velocity_use:.0f} %" for v, s in swing.items()}, "max |q̇|/ω_max")
    return rows


# ---- outputs -------------------------------------------------------------------------------------


def _parquet(df: pd.DataFrame, path: Path) -> Path:
    return write_atomic(path, lambda p: df.to_parquet(p, index=False))


COLORS = ["tab:blue", "tab:orange", "tab:green", "tab:red"]
BOUND_COLORS = {"time": "tab:green", "q5 range": "tab:blue", "joint range": "tab:purple", "velocity": "tab:orange",
                "torque": "tab:red", "torque (J2/J3 motors)": "darkred", "tracking": "tab:gray",
                "time (late plan)": "gold", "trajectory": "black", "reach": "tab:brown", "other": "k"}


def plot_swing_torque_overlay(swings: dict[str, SwingTorques], path: Path) -> Path:
    """Fig. 11 with the variants overlaid: per joint the commanded velocity and the torque of eq. 17 over the
    swing and the start of the follow-through, with the limits; where the torque's slope jumps (swing start,
    impact) the variants differ most."""
    plt = pyplot()
    fig, axes = plt.subplots(2, 4, figsize=(16, 6.4), sharex=True)
    variant_colors = {"quintic": "tab:blue", "septic": "tab:green", "ruckig": "tab:red"}
    t_b = 0.0
    for v, s in swings.items():
        d = s.series[s.series.plan == "corrected"]
        t_b = float(d[d.phase == "swing"].t.max())
        d = d[d.t <= t_b + 0.15]
        for j in range(4):
            for row, name in ((0, "qd"), (1, "tau")):
                axes[row, j].plot(d.t, d[f"{name}{j + 1}"], color=variant_colors.get(v, "k"), linewidth=1.1,
                                  label=f"{v} (peak |τ|/τ_max {100 * s.peak_torque_use:.0f} %)")
    lim = next(iter(swings.values())).peaks
    for j in range(4):
        for row, name, quantity, unit in ((0, "q̇", "velocity", "rad/s"), (1, "τ", "torque", "N m")):
            ax = axes[row, j]
            pick = (lim.source == "planner") & (lim.quantity == quantity) & (lim.joint == j + 1)
            for sign in (1, -1):
                ax.axhline(sign * float(lim[pick].limit.iloc[0]), color="k", linestyle=":", linewidth=0.8)
            for instant in (0.0, t_b):
                ax.axvline(instant, color="gray", linewidth=0.6)
            ax.set_title(f"J{j + 1} {name}", fontsize=9)
            ax.set_ylabel(unit)
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time from swing start (s)")
    axes[1, 0].legend(fontsize=7)
    move = next(iter(swings.values())).move
    fig.suptitle(f"Fig. 11, the variants overlaid: hitting point moving {np.round(100 * move, 1).tolist()} cm "
                 "during the swing; joint velocity and torque (eq. 17) against the limits (dotted); grey: swing start "
                 "and planned impact", fontsize=10)
    fig.tight_layout()
    return save(fig, path)


def plot_swing_torques(swings: dict[str, SwingTorques], path: Path) -> Path:
    """Fig. 11: per variant, joint velocity and torque over time (solid: corrected, dashed: first plan)."""
    plt = pyplot()
    fig, axes = plt.subplots(2 * len(swings), 4, figsize=(15, 3.2 * 2 * len(swings)), sharex=True, squeeze=False)
    for r, (v, s) in enumerate(swings.items()):
        lim = s.peaks
        for j in range(4):
            for row, name, unit in ((2 * r, "qd", "rad/s"), (2 * r + 1, "tau", "N m")):
                ax = axes[row, j]
                for plan, style in (("corrected", "-"), ("first", "--")):
                    d = s.series[s.series.plan == plan]
                    ax.plot(d.t, d[f"{name}{j + 1}"], style, color=COLORS[j], linewidth=1.2 if style == "-" else 0.9,
                            label=plan)
                quantity = "velocity" if name == "qd" else "torque"
                pick = (lim.source == "planner") & (lim.quantity == quantity) & (lim.joint == j + 1)
                limit = float(lim[pick].limit.iloc[0])
                for sign in (1, -1):
                    ax.axhline(sign * limit, color="k", linestyle=":", linewidth=0.8)
                t_b = float(s.series[s.series.phase == "swing"].t.max())
                ax.axvline(t_b, color="k", linewidth=0.6)
                use = s.peak_use("corrected", quantity)[j]
                ax.set_title(f"{v}: J{j + 1} {'q̇' if name == 'qd' else 'τ'} (swing peak {100 * use:.0f} % of limit)",
                             fontsize=9)
                ax.set_ylabel(unit)
                ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("time from swing start (s)")
    move = next(iter(swings.values())).move
    fig.suptitle(f"Swing with the hitting point moving {np.round(move * 100, 1).tolist()} cm (paper Fig. 11); "
                 "dotted: limits, vertical: impact")
    fig.tight_layout()
    return save(fig, path)


def plot_strike_zone(zones: dict[str, StrikeZone], path: Path) -> Path:
    """Fig. 12: per variant the zone in 3-D (every plane x) and seen from the pitcher (the hitting plane),
    refused points coloured by the limit that refuses them."""
    plt = pyplot()
    fig = plt.figure(figsize=(13, 6 * len(zones)))
    for r, (v, z) in enumerate(zones.items()):
        p = z.points
        ax = fig.add_subplot(len(zones), 2, 2 * r + 1, projection="3d")
        inz = p[p.in_zone]
        sc = ax.scatter(inz.x, inz.y, inz.z, c=inz.x, cmap="viridis", s=3)
        ax.scatter([0], [0], [0], color="k", s=30)
        ax.set_xlabel("x (m, toward pitcher)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m)")
        ax.set_title(f"{v}: strike zone in 3-D (planes x, colour = x)")
        fig.colorbar(sc, ax=ax, shrink=0.6, label="x (m)")
        ax2 = fig.add_subplot(len(zones), 2, 2 * r + 2)
        plane = p[p.on_plane]
        for (why, bound), g in plane[~plane.in_zone].groupby(["why", "bound"]):
            label = {"refused": f"refused: {bound}", "late": "accepted, first plan late",
                     "missed by planner": f"accepted, {bound} between the 5 ms checks"}.get(why, bound)
            ax2.scatter(g.y, g.z, s=4, color=BOUND_COLORS.get(bound, "k"), alpha=0.35 if why == "refused" else 0.6,
                        marker="o" if why == "refused" else "x", label=label)
        zp = plane[plane.in_zone]
        ax2.scatter(zp.y, zp.z, s=6, color="tab:cyan", label="strike zone")
        ax2.plot(*z.elbow[1:], "k+", markersize=10, label="elbow r^SW")
        e = z.extent()
        if e["points"]:
            ax2.add_patch(plt.Rectangle((e["y_min"], e["z_min"]), e["width"], e["height"], fill=False, linestyle="--"))
        ax2.set_aspect("equal")
        ax2.set_xlabel("y (m)")
        ax2.set_ylabel("z (m)")
        ax2.invert_xaxis()  # seen from the pitcher (looking along -x): +y is to the left
        ax2.set_title(f"{v}: seen from the pitcher, x = {z.plane_x:.2f} m: {_cm(e['height'])} high, "
                      f"{_cm(e['width'])} wide, {e['area']:.2f} m²", fontsize=10)
        ax2.legend(fontsize=7, loc="lower left", markerscale=2)
        ax2.grid(alpha=0.3)
    fig.suptitle("Strike zone (paper Fig. 12): points where the planner starts an on-time swing within the limits")
    fig.tight_layout()
    return save(fig, path)


def _ik_domain(robot: Robot, elbow: np.ndarray, q_b: np.ndarray, elbow_branch: int, step: float = 0.015):
    """Grid over the plane around the elbow: 1 where l_HT^-1 has a solution inside the limits on the swing's
    elbow branch."""
    span = robot.limits.q5_max + robot.elbow_offset + 0.05
    ys = np.arange(elbow[1] - span, elbow[1] + span, step)
    zs = np.arange(elbow[2] - span, elbow[2] + span, step)
    ok = np.zeros((len(zs), len(ys)))
    for i, zz in enumerate(zs):
        for k, yy in enumerate(ys):
            try:
                robot.hand_posture(np.array([elbow[0], yy, zz]), q_b[0], q_b[1], elbow_branch)
                ok[i, k] = 1.0
            except DomainError:
                pass
    return ys, zs, ok


def plot_trackable_region(tracks: dict[str, TrackableRegion], robot: Robot | None, path: Path) -> Path:
    """Fig. 13: rays of trackable movement from each start point, coloured by what bounds them, with the
    annulus W of eq. 19 (q5_min <= |r - r^SW| <= q5_max) and the true domain of l_HT^-1 (shaded)."""
    plt = pyplot()
    fig, axes = plt.subplots(1, len(tracks), figsize=(7.5 * len(tracks), 7), squeeze=False)
    for ax, (v, tr) in zip(axes[0], tracks.items(), strict=True):
        robot = tr.robot or robot
        lim = robot.limits
        e = tr.elbow
        ys, zs, ok = _ik_domain(robot, e, np.array([*tr.q_sw, 0.0, 0.0]), tr.elbow_branch)
        ax.contourf(ys, zs, ok, levels=[0.5, 1.5], colors=["#e8e8e8"])
        phi = np.linspace(0, 2 * math.pi, 300)
        for radius in (lim.q5_min, lim.q5_max):
            ax.plot(e[1] + radius * np.cos(phi), e[2] + radius * np.sin(phi), "k--", linewidth=0.8)
        ax.plot(e[1], e[2], "k+", markersize=10)
        seen = set()
        for r in tr.rays.itertuples():
            label = r.bound if r.bound not in seen else None
            seen.add(r.bound)
            ax.plot([r.start_y, r.end_y], [r.start_z, r.end_z], color=BOUND_COLORS.get(r.bound, "k"), linewidth=1.4,
                    label=label)
        for name, s in tr.starts.items():
            ax.plot(s[1], s[2], "ko", markersize=5)
            ax.annotate(name, (s[1], s[2]), textcoords="offset points", xytext=(6, 6), fontsize=8)
        ax.set_aspect("equal")
        ax.invert_xaxis()
        ax.set_xlabel("y (m)")
        ax.set_ylabel("z (m)")
        circ = ", ".join(f"{k} {_cm(d)}" for k, d in tr.along_circle().items())
        ax.set_title(f"{v}: trackable movement at {tr.speed:g} m/s (along the circle: {circ})\n"
                     "dashed: W of eq. 19; grey: domain of l_HT⁻¹", fontsize=10)
        ax.legend(fontsize=8, loc="lower left", title="bounded by", title_fontsize=8)
        ax.grid(alpha=0.3)
    fig.suptitle(f"Trackable region (paper Fig. 13), seen from the pitcher, plane x = {tr.elbow[0]:.2f} m")
    fig.tight_layout()
    return save(fig, path)


def plot_timing_tolerance(timings: dict[str, TimingTolerance], path: Path) -> Path:
    """Fig. 14: the tolerated timing error against the incidence angle per variant, both edges (ball early,
    ball late) and the tolerance, beside the paper's 48 ms and its saturation at 23°. Open markers: an edge set
    by the approach rule or the contact window rather than by the swing."""
    plt = pyplot()
    fig, axes = plt.subplots(1, len(timings), figsize=(5.5 * len(timings), 4.6), squeeze=False, sharey=True)
    for ax, (v, t) in zip(axes[0], timings.items(), strict=True):
        d = t.table
        ax.plot(d.alpha_deg, 1e3 * d.tolerance, "-", color="k", linewidth=2, label="tolerance min(|Δt−|, Δt+)")
        for side, color, sign, name in (("plus", "tab:red", 1, "Δt+ (ball late)"),
                                        ("minus", "tab:blue", -1, "|Δt−| (ball early)")):
            ax.plot(d.alpha_deg, sign * 1e3 * d[f"dt_{side}"], "-", color=color, linewidth=1, label=name)
            odd = d[d[f"limit_{side}"] != "swing"]
            ax.plot(odd.alpha_deg, sign * 1e3 * odd[f"dt_{side}"], "o", mfc="none", color=color, markersize=4)
        ax.axhline(48, color="gray", linestyle=":", label="paper: 48 ms")
        ax.axvline(23, color="gray", linestyle="-.", linewidth=0.8, label="paper: saturates at 23°")
        ax.set_title(f"{v}: bat {t.bat_speed_at_impact:.1f} m/s at t_b", fontsize=10)
        ax.set_xlabel("incidence angle α (deg, ball coming down)")
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("tolerated timing error (ms)")
    axes[0, 0].legend(fontsize=7)
    margin = next(iter(timings.values())).margin
    fig.suptitle("Timing tolerance (paper Fig. 14, eq. 20): bat axis to ball centre ≤ Δ1 + Δ2 = 10 cm, during the "
                 f"swing (to t_b + {margin * 1e3:.0f} ms), ball on its approach; open: edge not set by the swing",
                 fontsize=9)
    fig.tight_layout()
    return save(fig, path)


def summary(results: AnalysisResults) -> dict:
    """The headline numbers and runtimes as plain JSON-able data."""
    out: dict = {"batbot": __version__, "config": results.config_name, "robot_profile": results.robot_profile,
                 "quick": results.quick, "runtime_s": results.runtimes()}
    for v, z in results.zone.items():
        out.setdefault("zone", {})[v] = {**z.extent(), "accepted_by_planner": z.extent("accepted"),
                                         "projected_all_planes": z.projected_extent(), "edge_bounds": z.edge_bounds(),
                                         "refusals_on_plane": z.refusals()}
    for v, t in results.track.items():
        out.setdefault("track", {})[v] = {"along_circle": t.along_circle(), "bounds": t.bounds(), "cap": t.cap,
                                          "starts": {k: s.tolist() for k, s in t.starts.items()}}
    for v, t in results.timing.items():
        a0 = t.at(0.0)
        out.setdefault("timing", {})[v] = {"tolerance_at_0": float(a0.tolerance), "dt_minus_at_0": float(a0.dt_minus),
                                           "dt_plus_at_0": float(a0.dt_plus), "plateau_end_deg": t.plateau_end(),
                                           "point": t.point.tolist()}
    for v, s in results.swing.items():
        out.setdefault("swing", {})[v] = {"peak_torque_use": s.peak_torque_use,
                                          "peak_velocity_use": s.peak_velocity_use,
                                          "planner_torque_use": s.planner_usage.torque.tolist(),
                                          "planner_j23_use": s.planner_usage.j23_motor, "violations": s.violations,
                                          "bat_speed_peak": s.bat_speed_peak}
    return out


def write_results(results: AnalysisResults, out: Path, robot: Robot | None = None) -> list[Path]:
    """Per analysis a Parquet table (all variants, a `variant` column) and a PNG; plus comparison.csv and
    summary.json. Every file is written atomically."""
    out = Path(out)
    paths = []
    if results.swing:
        paths.append(_parquet(pd.concat([s.series for s in results.swing.values()]), out / "swing_series.parquet"))
        paths.append(_parquet(pd.concat([s.peaks for s in results.swing.values()]), out / "swing_peaks.parquet"))
        paths.append(plot_swing_torques(results.swing, out / "swing_torques.png"))
        paths.append(plot_swing_torque_overlay(results.swing, out / "swing_torques_overlay.png"))
    if results.zone:
        paths.append(_parquet(pd.concat([z.points for z in results.zone.values()]), out / "strike_zone.parquet"))
        paths.append(plot_strike_zone(results.zone, out / "strike_zone.png"))
    if results.track:
        paths.append(_parquet(pd.concat([t.rays for t in results.track.values()]), out / "trackable_region.parquet"))
        paths.append(plot_trackable_region(results.track, robot or results.robot, out / "trackable_region.png"))
    if results.timing:
        paths.append(_parquet(pd.concat([t.table for t in results.timing.values()]), out / "timing_tolerance.parquet"))
        paths.append(plot_timing_tolerance(results.timing, out / "timing_tolerance.png"))
    comparison = pd.DataFrame(paper_comparison(results))
    paths.append(write_atomic(out / "comparison.csv", lambda p: comparison.to_csv(p, index=False)))
    text = json.dumps(summary(results), indent=2, default=float)
    paths.append(write_atomic(out / "summary.json", lambda p: p.write_text(text)))
    return paths
