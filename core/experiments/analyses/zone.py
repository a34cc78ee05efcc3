"""Section 4.2 of the paper (Fig. 12): the strike zone, the hitting points the planner swings at within the limits.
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
from ...planning.planner import HybridPlanner
from ...world.robot import Robot
from .common import Resolution, Verdict, elbow_for_plane, planner_for

# ---------------------------------------------------------------------------------------------------
# 4.2 Strike zone (Fig. 12)
# ---------------------------------------------------------------------------------------------------


END_NAMES = {"vertical": ("lower", "upper"), "horizontal": ("−y", "+y"), "radial": ("inner", "outer")}


@dataclass
class StrikeZone:
    """Section 4.2 for one variant. `points`: one row per grid point (plane x, polar coordinates L, phi
    around the elbow point (ey, ez), world x, y, z) with the planner's decision `accepted` (it starts a
    swing; `refusal` is its text otherwise), `lateness` of its first plan, and `in_zone`: accepted, on time
    and within every limit on a 1 ms grid (see Verdict). For points outside the zone, `why` is "refused"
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
    nominal: np.ndarray | None = None  # the nominal hitting point on the hitting plane (its y, z; x = plane_x)
    lines: pd.DataFrame = field(default_factory=pd.DataFrame)  # the in-zone segments through it (`zone_lines`)

    def through_nominal(self) -> dict[str, dict]:
        """Per line through the nominal point ("vertical": the height, "horizontal": the width, "radial": from the
        elbow point through it), the contiguous in-zone segment containing it: length (m), both ends and what
        bounds each (the Verdict's bound of the first refused point beyond it)."""
        return {r["line"]: {k: (float(v) if isinstance(v, np.floating) else v) for k, v in r.items() if k != "line"}
                for r in self.lines.drop(columns="variant", errors="ignore").to_dict("records")}

    def line_bound(self, line: str) -> str:
        """What bounds the two ends of a line through the nominal point, e.g. "q5 range" (both ends) or
        "lower: q5 range, upper: joint range"."""
        r = self.through_nominal()[line]
        ends = END_NAMES[line]
        if r["bound_minus"] == r["bound_plus"]:
            return f"{r['bound_minus']} (both ends)"
        return f"{ends[0]}: {r['bound_minus']}, {ends[1]}: {r['bound_plus']}"

    def radial_extents(self) -> pd.DataFrame:
        """Per angle phi of the polar grid on the hitting plane with a zone point: the zone's radial extent
        (in-zone grid points x l_step, m) and its L range."""
        z = self._plane()
        g = z.groupby("k")
        return pd.DataFrame({"phi_deg": np.degrees(g.phi.first()), "extent": g.size() * self.l_step,
                             "L_min": g.L.min(), "L_max": g.L.max()}).reset_index(drop=True)

    def radial_width(self) -> dict[str, float]:
        """The band's radial width: the median over the grid's angles of the in-zone radial extent, and the
        angular span (deg) of the angles with a zone point."""
        r = self.radial_extents()
        if r.empty:
            return dict(median=0.0, min=0.0, max=0.0, span_deg=0.0, angles=0)
        return dict(median=float(r.extent.median()), min=float(r.extent.min()), max=float(r.extent.max()),
                    span_deg=float(len(r) * math.degrees(self.phi_step)), angles=len(r))

    def _plane(self, column: str = "in_zone") -> pd.DataFrame:
        p = self.points
        return p[p.on_plane & p[column]]

    def extent(self, column: str = "in_zone") -> dict[str, float]:
        """The bounding box of the zone's grid points on the hitting plane: its height (z) and width (y) in m,
        and the z/y range; and the area (m^2) of their polar cells. (Not the zone's height and width through
        the nominal point, `through_nominal`: the zone is a band around the elbow point.)"""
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
    return Verdict(planner)(np.asarray(point, float))


def _line_end(verdict: Verdict, origin: np.ndarray, unit: np.ndarray, s_max: float, step: float,
              tol: float) -> tuple[float, dict | None]:
    """How far along `unit` from `origin` (in the zone) the zone goes contiguously: sampled every `step` up to
    `s_max`, then the last in-zone and the first refused sample bisected to `tol`. (The middle of the final
    bracket, the Verdict of its refused end); (s_max, None) when no sample up to s_max is refused."""
    lo, hi, out = 0.0, None, None
    s = step
    while s <= s_max + 1e-12:
        v = verdict(origin + s * unit)
        if not v["in_zone"]:
            hi, out = s, v
            break
        lo = s
        s += step
    if hi is None:
        return s_max, None
    while hi - lo > tol:
        mid = (lo + hi) / 2
        v = verdict(origin + mid * unit)
        if v["in_zone"]:
            lo = mid
        else:
            hi, out = mid, v
    return (lo + hi) / 2, out


def zone_lines(robot: Robot, verdict: Verdict, point: np.ndarray, step: float, tol: float) -> pd.DataFrame:
    """The contiguous in-zone segments containing `point` (a zone point on a hitting plane) along the vertical
    (z), the horizontal (y) and the radial line from the elbow point through it: per line its ends (s along the
    unit, y, z) and length, and per end ("minus": down, toward -y, toward the elbow; "plus") the bound of the
    first refused point beyond it ("scan range" where none was refused up to where no zone can be)."""
    v = verdict(point)
    if not v["in_zone"]:
        raise DomainError(f"{point.round(3).tolist()} is not in the strike zone ({v['why']}: {v['bound']})")
    elbow = elbow_for_plane(robot, verdict.planner, float(point[0]))
    rel = point - elbow
    L0 = float(np.linalg.norm(rel))
    a = robot.elbow_offset
    reach = a + math.hypot(a, robot.limits.q5_max)  # beyond this distance from the elbow: out of the q5 range
    far = L0 + reach + 2 * step
    rows = []
    for line, unit, minus_max in (("vertical", np.array([0.0, 0.0, 1.0]), far),
                                  ("horizontal", np.array([0.0, 1.0, 0.0]), far),
                                  ("radial", rel / L0, L0 - 1e-6)):
        row = dict(line=line, dir_y=unit[1], dir_z=unit[2], origin_y=point[1], origin_z=point[2], L_origin=L0)
        for end, sign, s_max in (("minus", -1.0, minus_max), ("plus", 1.0, far)):
            s, out = _line_end(verdict, point, sign * unit, s_max, step, tol)
            p = point + sign * s * unit
            row.update({f"s_{end}": sign * s, f"y_{end}": p[1], f"z_{end}": p[2],
                        f"L_{end}": float(np.linalg.norm(p - elbow)),
                        f"bound_{end}": "scan range" if out is None else out["bound"],
                        f"detail_{end}": "" if out is None else out["detail"],
                        f"why_{end}": "" if out is None else out["why"]})
        row["length"] = row["s_plus"] - row["s_minus"]
        rows.append(row)
    return pd.DataFrame(rows)


def _zone_grid(robot: Robot, verdict: Verdict, x: float, l_step: float, phi_step: float,
               on_plane: bool) -> tuple[list[dict], np.ndarray, np.ndarray]:
    elbow = elbow_for_plane(robot, verdict.planner, x)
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
    at which the planner starts a swing that reaches them on time, with the reasons of every refusal; and the
    zone's segments through the nominal hitting point (on the hitting plane), `zone_lines`."""
    clock = time.perf_counter()
    res = resolution or Resolution()
    planner = planner_for(robot, planner_config, variant)
    x0 = float(planner.config.nominal_hit_point[0] if plane_x is None else plane_x)
    if slices is None:
        reach = robot.upper_arm_length * math.sin(planner.config.q2)
        slices = [x for x in np.linspace(0.05, 0.95 * reach, res.zone_slices) if abs(x - x0) > 0.02]
    verdict = Verdict(planner)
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
    nominal = np.array([x0, *planner.config.nominal_hit_point[1:]], float)
    lines = zone_lines(robot, verdict, nominal, res.zone_line_step, res.zone_line_tol)
    points = pd.DataFrame(rows)
    for table in (points, lines):
        table.insert(0, "variant", planner.variant)
    return StrikeZone(planner.variant, x0, elbow_for_plane(robot, planner, x0), points, res.zone_l_step,
                      math.radians(res.zone_phi_step), time.perf_counter() - clock, nominal, lines)
