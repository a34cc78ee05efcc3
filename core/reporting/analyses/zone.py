"""Section 4.2 of the paper (Fig. 12): the strike zone, the hitting points the planner swings at within the limits.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from ...planning.config import PlannerConfig
from ...planning.planner import HybridPlanner
from ...world.robot import Robot
from .common import Resolution, Verdict, elbow_for_plane, planner_for

# ---------------------------------------------------------------------------------------------------
# 4.2 Strike zone (Fig. 12)
# ---------------------------------------------------------------------------------------------------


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
    return Verdict(planner)(np.asarray(point, float))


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
    at which the planner starts a swing that reaches them on time, with the reasons of every refusal."""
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
    points = pd.DataFrame(rows)
    points.insert(0, "variant", planner.variant)
    return StrikeZone(planner.variant, x0, elbow_for_plane(robot, planner, x0), points, res.zone_l_step,
                      math.radians(res.zone_phi_step), time.perf_counter() - clock)
