"""Section 4.4's rows beside the paper's: each reading of eq. 20 with both edges and what sets the tolerance, the
allowance rule with what its allowance does, whether any reading reproduces the paper's 48 ms and 23°, and the
tolerance for the throws the simulation sends. Each value carries its `Bound` (run.py); a number an edge of a window
or a rule of the analysis sets is marked as a cut-off's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .timing import ALLOWANCE_RULE, EdgeLimit, TimingTolerance, edge_text

PAPER_TOLERANCE = 0.048  # s: section 4.4, the tolerance for 0-23° balls
PAPER_SATURATION = 23.0  # deg: where the paper's tolerance saturates
REPRODUCES = 0.10  # a reading "reproduces" the paper when within 10 % of 48 ms ...
REPRODUCES_DEG = 5.0  # ... and its plateau ends within 5° of 23°


@dataclass(frozen=True)
class TimingRow:
    """One 4.4 quantity: per variant its value, what sets it (`by`) and whether a cut-off does."""

    quantity: str
    paper: str
    values: dict[str, str]
    by: dict[str, tuple[str, bool]]  # variant -> (what sets the value, set by a cut-off)
    note: str
    headline: bool = False  # one of the rows the report's summary gives as section 4's answer


def _ms(seconds: float) -> str:
    return f"{1e3 * seconds:.0f} ms"


def _setter(limit: EdgeLimit) -> tuple[str, bool]:
    if limit.bounded:
        return "the swing (the ball passes clear of the bat)", False
    if limit is EdgeLimit.PAST_PLANE:
        return "the allowance past the plane", True
    return f"the {limit.value}", True


def readings(timing: TimingTolerance) -> list[str]:
    """The four readings of eq. 20 (not the allowance rule), in their order."""
    return [d.name for d in timing.definitions if not d.cutoff]


def reading_value(t: TimingTolerance, name: str) -> str:
    row = t.at(0.0, name)
    return (f"{_ms(row.tolerance)} ({edge_text(row.dt_minus, row.limit_minus)} / "
            f"{edge_text(row.dt_plus, row.limit_plus)}); within 5 % of it up to {t.plateau_end(name):.0f}°")


def reproducing(t: TimingTolerance) -> str:
    """Which reading gives 48 ms at α = 0 and a plateau to 23° (within REPRODUCES, REPRODUCES_DEG), or the
    nearest one and by how much none does."""
    found = [(name, float(t.at(0.0, name).tolerance), t.plateau_end(name)) for name in readings(t)]
    ok = [f for f in found if abs(f[1] - PAPER_TOLERANCE) <= REPRODUCES * PAPER_TOLERANCE
          and abs(f[2] - PAPER_SATURATION) <= REPRODUCES_DEG]
    if ok:
        return "; ".join(f"{n}: {_ms(tol)}, flat to {end:.0f}°" for n, tol, end in ok)
    name, tol, end = min(found, key=lambda f: abs(f[1] - PAPER_TOLERANCE))
    p = t.allowance_for(PAPER_TOLERANCE)
    allowance = (f"; the allowance rule gives 48 ms only with an allowance of {100 * p:.1f} cm past the plane, "
                 "a number chosen to fit" if math.isfinite(p) else "")
    return f"none: the nearest at α = 0 is {name}, {_ms(tol)}, flat to {end:.0f}°{allowance}"


def throws_value(t: TimingTolerance) -> str:
    th = t.throws
    if th.empty:
        return "—"
    one = th[th.definition == th.definition.iloc[0]]
    lo, hi = np.percentile(one.alpha_deg, [5, 95])
    parts = [f"{name}: median {_ms(float(th[th.definition == name].tolerance.median()))}" for name in readings(t)]
    return (f"{len(one)} throws at {one.speed.median():.2f} m/s, descending {one.alpha_deg.median():.0f}° "
            f"[{lo:.0f}–{hi:.0f}]; " + "; ".join(parts))


def throws_setter(t: TimingTolerance) -> tuple[str, bool]:
    """What sets most of the throws' tolerances: the nearer edge's limit, over every reading and throw."""
    th = t.throws
    if th.empty:
        return "—", False
    nearer = np.where(-th.dt_minus <= th.dt_plus, th.limit_minus, th.limit_plus)
    share = float(np.mean([EdgeLimit(x).bounded for x in nearer]))
    if share == 1.0:
        return _setter(EdgeLimit.SWING)
    return f"the swing for {100 * share:.0f} % of throw × reading pairs, a window's end for the rest", True


def timing_rows(timing: dict[str, TimingTolerance]) -> list[TimingRow]:
    """The 4.4 rows for every variant analysed."""
    if not timing:
        return []
    first = next(iter(timing.values()))
    rows = []
    paper = "48 ms (≈ 20 % of t_b), flat from 0 to 23°"
    for name in readings(first):
        rows.append(TimingRow(f"timing tolerance at α = 0°, eq. 20 as {name}", paper,
                              {v: reading_value(t, name) for v, t in timing.items()},
                              {v: _setter(t.binding(0.0, name)) for v, t in timing.items()},
                              "min(|Δt−|, Δt+) of a straight-line ball at 6 m/s; ball early / late edges: unbounded "
                              "where no collision geometry closes the edge, with what closes it"))
    rule = {v: t.at(0.0, ALLOWANCE_RULE) for v, t in timing.items()}
    rows.append(TimingRow(
        "timing tolerance at α = 0°, the previous report's allowance rule", "48 ms",
        {v: f"{_ms(r.tolerance)} ({edge_text(r.dt_minus, r.limit_minus)} / {edge_text(r.dt_plus, r.limit_plus)}); "
            "allowance P = " + ", ".join(f"{100 * a.allowance:.0f}" for a in timing[v].allowances.itertuples())
            + " cm → " + ", ".join(_ms(a.tolerance) for a in timing[v].allowances.itertuples())
         for v, r in rule.items()},
        {v: ("the allowance P = Δ1 + Δ2 past the plane and the window's end at t_b + 48 ms", True) for v in timing},
        "the ball counted only until P past the hitting plane, contact until t_b + 48 ms (the paper's own answer)"))
    rows.append(TimingRow("a reading of eq. 20 that gives the paper's 48 ms and 23°", "48 ms, 23°",
                          {v: reproducing(t) for v, t in timing.items()},
                          {v: ("the four readings above", False) for v in timing},
                          f"within {100 * REPRODUCES:.0f} % of 48 ms at α = 0 and a plateau ending within "
                          f"{REPRODUCES_DEG:.0f}° of 23°", headline=True))
    if not first.throws.empty:
        rows.append(TimingRow("timing tolerance for the simulated throws (eq. 20 at each throw's speed and angle)",
                              "premise of eq. 20: 6 m/s, 0–23°", {v: throws_value(t) for v, t in timing.items()},
                              {v: throws_setter(t) for v, t in timing.items()},
                              "each throw's true velocity at the hitting plane, through the nominal hitting point "
                              "(the designed swing); the paper's premise differs from these throws"))
    rows.append(TimingRow("bat speed at the planned impact", "about 6 m/s near the hitting point",
                          {v: f"{t.bat_speed_at_impact:.2f} m/s" for v, t in timing.items()},
                          {v: ("the designed swing", False) for v in timing}, "of the planned contact point"))
    return rows
