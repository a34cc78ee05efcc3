"""The timing tolerance measured on trials: each throw flown again with every estimate's time to the crossing off by
Δt (`estimator.arrival_delay`: the ball arrives Δt later than the planner is told, eq. 20's timing error), and the
range of Δt around 0 that still bats, throw by throw.

A throw's window is the contiguous run of batted grid levels that holds Δt = 0 (a throw not batted at 0 has none);
its edges are grid levels, so each is a bound to within the grid's step, and what ends each edge is the typed
outcome at the first level beyond it (a foul, a miss, ...) or the grid's own end, a cut-off of the sweep.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..experiments.rows import condition_column
from . import studies
from .breaking import success_figure
from .studies import Rate

ARRIVAL = condition_column("estimator.arrival_delay")
TITLE = "Timing tolerance on trials"
FIGURE = "timing_trials.png"
GRID_END = "the sweep's last level"  # what ends a window that reaches the grid's end (a cut-off of the sweep)


@dataclass(frozen=True)
class Spread:
    """A median with its quartiles (s)."""

    median: float
    q1: float
    q3: float

    @classmethod
    def of(cls, values) -> Spread:
        v = pd.to_numeric(pd.Series(values), errors="coerce").dropna()
        if v.empty:
            return cls(math.nan, math.nan, math.nan)
        return cls(float(v.median()), float(v.quantile(0.25)), float(v.quantile(0.75)))

    def text(self, signed: bool = True) -> str:
        if not math.isfinite(self.median):
            return "—"
        f = (lambda x: f"{1e3 * x:+.0f}") if signed else (lambda x: f"{1e3 * x:.0f}")
        return f"{f(self.median)} ms [{f(self.q1)}, {f(self.q3)}]"


@dataclass(frozen=True)
class TrialTiming:
    """One stratum's timing study: success per Δt level, and the throws' own windows."""

    stratum: dict
    levels: tuple[float, ...]  # s
    rates: tuple[Rate, ...]  # per level
    throws: int  # throws flown at every level
    windowed: int  # throws batted at Δt = 0 (the others have no window)
    dt_minus: Spread  # the earliest batted level of each window (s, <= 0: the ball early)
    dt_plus: Spread  # the latest (s, >= 0: the ball late)
    tolerance: Spread  # min(|dt_minus|, dt_plus) per throw
    width: Spread  # dt_plus - dt_minus per throw: the window's length, whatever the estimator's own timing bias
    ends_minus: dict[str, int]  # what ends the early edges: an outcome, or GRID_END
    ends_plus: dict[str, int]
    step: float  # s, the grid's largest step: each edge is within it

    @property
    def at_grid_end(self) -> int:
        """Windows that an end of the grid closes (a cut-off of the sweep, not the swing)."""
        return self.ends_minus.get(GRID_END, 0) + self.ends_plus.get(GRID_END, 0)

    def ends_text(self, side: str) -> str:
        ends = self.ends_minus if side == "minus" else self.ends_plus
        return ", ".join(f"{k} {n}" for k, n in ends.items()) or "—"

    def answer(self) -> str:
        n = self.at_grid_end
        cut = f"; {n} edge{'' if n == 1 else 's'} at the sweep's last level" if n else ""
        return (f"{studies.stratum_text(self.stratum)}: per throw Δt from {self.dt_minus.text()} to "
                f"{self.dt_plus.text()} (width {self.width.text(signed=False)}), tolerance "
                f"{self.tolerance.text(signed=False)} (median [quartiles] of "
                f"{self.windowed} throws; early edges ended by {_top(self.ends_minus)}, late by "
                f"{_top(self.ends_plus)}{cut})")


def _top(ends: dict[str, int]) -> str:
    return next(iter(ends), "—")


def _window(batted: dict[float, bool], outcome: dict[float, str], levels: list[float]):
    """(dt_minus, dt_plus, what ends the early edge, the late one) of one throw (None when not batted at 0)."""
    if not batted.get(0.0, False):
        return None
    i0 = levels.index(0.0)
    lo = i0
    while lo > 0 and batted.get(levels[lo - 1], False):
        lo -= 1
    hi = i0
    while hi + 1 < len(levels) and batted.get(levels[hi + 1], False):
        hi += 1
    end_minus = GRID_END if lo == 0 else outcome.get(levels[lo - 1], "")
    end_plus = GRID_END if hi == len(levels) - 1 else outcome.get(levels[hi + 1], "")
    return levels[lo], levels[hi], end_minus, end_plus


def trial_timing(results: pd.DataFrame) -> list[TrialTiming]:
    """The timing study per stratum (the estimator, and the generator where it varies): empty without an
    `estimator.arrival_delay` grid that holds 0."""
    rows = studies.present(results, ARRIVAL)
    if rows.empty:
        return []
    out = []
    by = ["estimator"] + (["variant"] if rows["variant"].astype(str).nunique() > 1 else [])
    for stratum, part in studies.strata(rows, by):
        levels = [float(x) for x in studies.levels(part[ARRIVAL])]
        if 0.0 not in levels:
            continue
        part = part.assign(_dt=pd.to_numeric(part[ARRIVAL]))
        per_throw = []
        for _key, throw in part.groupby(["throw_id", "seed"], sort=True):
            if len(throw) != len(levels):
                continue  # a throw not flown at every level has no comparable window
            batted = dict(zip(throw._dt, throw.hit.astype(bool), strict=True))
            outcome = dict(zip(throw._dt, throw.outcome.astype(str), strict=True))
            per_throw.append(_window(batted, outcome, levels))
        windows = [w for w in per_throw if w is not None]
        rates = tuple(studies.rate_of(part[part._dt == level]) for level in levels)
        out.append(TrialTiming(stratum, tuple(levels), rates, len(per_throw), len(windows),
                               Spread.of([w[0] for w in windows]), Spread.of([w[1] for w in windows]),
                               Spread.of([min(-w[0], w[1]) for w in windows]),
                               Spread.of([w[1] - w[0] for w in windows]),
                               dict(Counter(w[2] for w in windows).most_common()),
                               dict(Counter(w[3] for w in windows).most_common()),
                               float(np.diff(levels).max()) if len(levels) > 1 else math.nan))
    return out


def section(rep, found: list[TrialTiming], out_dir: Path) -> None:
    """The study's section: per stratum the throws' windows, and success against Δt (table and figure)."""
    rep.h(2, TITLE)
    step = max(t.step for t in found)
    rep.p("Each throw flown again with every estimate's time to the crossing off by Δt (estimator.arrival_delay: "
          "the ball arrives Δt later than the planner is told; the paper's eq. 20 timing error, here with the real "
          "estimator, physics and outcome rules). A throw's window is the run of batted Δt around 0; its edges are "
          f"grid levels (each within the grid's step, at most {1e3 * step:.0f} ms). What ends an edge is the "
          f"outcome at the next level (an exit outside the fair wedge is a foul); '{GRID_END}' marks a window the "
          "sweep's grid closes, not the swing. The estimator's own timing bias shifts the window off 0: the "
          "success rate per Δt shows where it lies.")
    rep.table(["Stratum", "Throws batted at Δt = 0", "Earliest batted Δt", "Latest batted Δt", "Width",
               "Tolerance min(|Δt−|, Δt+)", "Early edge ended by", "Late edge ended by"],
              [[studies.stratum_text(t.stratum), f"{t.windowed} of {t.throws}", t.dt_minus.text(), t.dt_plus.text(),
                t.width.text(signed=False), t.tolerance.text(signed=False), t.ends_text("minus"),
                t.ends_text("plus")] for t in found])
    rep.table(["Stratum", *(f"{1e3 * x:+.0f} ms" for x in found[0].levels)],
              [[studies.stratum_text(t.stratum), *(f"{100 * r.rate:.0f} %" for r in t.rates)] for t in found
               if t.levels == found[0].levels])
    rep.image(figure(found, out_dir / FIGURE), "Success against the timing error Δt of the estimate (the ball "
                                               "arrives Δt late), with Wilson 95 % intervals")


def figure(found: list[TrialTiming], path: Path) -> Path:
    curves = [(studies.stratum_text(t.stratum), 1e3 * np.array(t.levels), list(t.rates)) for t in found]
    return success_figure(curves, path, "Δt: the ball arrives this much later than the estimate says (ms)",
                          band=(-48, 48, "paper: ±48 ms"))
