"""The studies a report's rows hold, found by their columns, and the typed answers the summary and the study
sections both read (so the summary's one line and its section always give the same numbers).

A study is found by the `cond.<section.field>` column its sweep put on the grid (rows.py CONDITION_PREFIX): the
breaking-ball sweep by `cond.planner.mode` (with the throws' `true_shift`), the start policy by
`cond.planner.start_policy`, the re-plan period by `cond.planner.replan_period`, the estimator's model mismatch by
`cond.estimator.model_error`, the Pareto sweep by `cond.planner.bat_speed`, the restitution sweep by
`cond.ball.restitution`. A study whose column is absent (or empty) is absent. Every rate is batted / trials (`hit`:
outcome == batted, so a contact off the bat's usable length or a swing toward an unreachable point is a failure),
with its Wilson 95 % interval; every paired test is the exact McNemar test on the throws (throw_id, seed) both
conditions saw.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ..experiments.rows import TAU_RATIO_COLUMNS, condition_column, condition_columns
from .stats import mcnemar_exact, wilson_ci

SHIFT = "true_shift"  # m: the true hitting point's shift during the swing (the breaking-ball throws)
MODE = condition_column("planner.mode")
START_POLICY = condition_column("planner.start_policy")
REPLAN_PERIOD = condition_column("planner.replan_period")
MODEL_ERROR = condition_column("estimator.model_error")
BAT_SPEED = condition_column("planner.bat_speed")
RESTITUTION = condition_column("ball.restitution")
# Columns that repeat the identity columns `variant` and `estimator` (not a condition of their own when pairing).
REPEATS = (condition_column("planner.variant"), condition_column("estimator.kind"))

# The analysis' cut-offs (each sets a number the report states, and the text says so).
SHIFT_EDGES = (0.0, 0.05, 0.10, 0.20, 0.30, 0.40)  # m: the bins of the true shift; a last bin holds what is beyond
SHIFT_LIMIT = 0.30  # m: the shifts the success targets cover
FAIL_RATE = 0.5  # a mode "fails" from the first shift bin whose success is below this
PAPER_MODE, PAPER_VARIANT = "hybrid", "quintic"  # the paper's swing: HT re-planning from an SW start, quintic
# Issue 39's targets (batbot's own, not the paper's): success on shifts up to SHIFT_LIMIT per estimator, the start
# policy's gain with RLS, and the hybrid swing's success on human-like throws whose true crossing is in the zone.
SHIFT_TARGETS = {"kalman": 0.97, "rls": 0.92}
START_GAIN_TARGET = 0.20
IN_ZONE_TARGET = 0.98
BASELINE_START_POLICY = "wait"  # the policy before: the gain is commit's success minus wait's


@dataclass(frozen=True)
class Rate:
    """Batted out of n, with the Wilson 95 % interval (fractions)."""

    n: int
    hits: int
    rate: float
    lo: float
    hi: float

    def text(self, with_n: bool = True) -> str:
        if not self.n:
            return "— (no trials)"
        ci = f" [{100 * self.lo:.1f}, {100 * self.hi:.1f}]"
        return f"{100 * self.rate:.1f} %{ci}" + (f" of {self.n}" if with_n else "")


def rate_of(frame: pd.DataFrame) -> Rate:
    n = len(frame)
    hits = int(frame["hit"].astype(bool).sum()) if n else 0
    lo, hi = wilson_ci(hits, n)
    return Rate(n, hits, hits / n if n else math.nan, lo, hi)


def present(results: pd.DataFrame, column: str) -> pd.DataFrame:
    """The rows of the study whose grid column is `column` (empty when it is absent)."""
    if column not in results:
        return results.iloc[:0]
    return results[results[column].notna()]


def levels(series: pd.Series) -> list:
    """A grid column's levels: numbers ascending, labels in their order of first appearance."""
    values = list(pd.unique(series.dropna()))
    numeric = pd.to_numeric(pd.Series(values), errors="coerce")
    return sorted(values, key=float) if len(values) and numeric.notna().all() else values


def level_text(value) -> str:
    return f"{value:g}" if isinstance(value, int | float | np.number) else str(value)


def strata(frame: pd.DataFrame, by: Sequence[str]):
    """(dict of the stratum's values, rows) for each group of the columns `by` present in `frame`."""
    by = [c for c in by if c in frame.columns and frame[c].notna().any()]
    if not by:
        yield {}, frame
        return
    for key, part in frame.groupby(by, sort=False):
        key = key if isinstance(key, tuple) else (key,)
        yield dict(zip(by, key, strict=True)), part


def stratum_text(stratum: dict) -> str:
    return ", ".join(level_text(v) for v in stratum.values()) or "all"


# ---------------------------------------------------------------------------------------------- paired


@dataclass(frozen=True)
class PairedTest:
    """Success of level `b` against level `a` of `column` on the same throws: exact McNemar."""

    column: str
    stratum: dict
    a: str
    b: str
    n: int  # pairs
    b01: int  # b batted, a not
    b10: int  # a batted, b not
    p_value: float
    rate_a: float
    rate_b: float
    diff: float  # rate_b - rate_a
    ci_lo: float  # Newcombe's paired interval of diff
    ci_hi: float

    def text(self) -> str:
        if not self.n:
            return "no paired throws"
        p = "<0.001" if self.p_value < 0.001 else f"{self.p_value:.3f}"
        return (f"{100 * self.diff:+.1f} pp [{100 * self.ci_lo:+.1f}, {100 * self.ci_hi:+.1f}] "
                f"({self.b01}↑ {self.b10}↓ of {self.n} pairs, McNemar p {p})")


def moves_with(frame: pd.DataFrame, column: str, other: str) -> bool:
    """Whether grid column `other` varies together with `column`, one value for each of its levels and back (a
    zipped grid key's fields: the re-plan period with the cameras' frame rate)."""
    pairs = frame[[column, other]].astype(str).drop_duplicates()
    return len(pairs) == pairs[column].nunique() == pairs[other].nunique()


def pair_keys(frame: pd.DataFrame, column: str) -> list[str]:
    """What makes two rows the same trial but for `column`: the throw and seed, the identity's variant and
    estimator, the run, and every other grid column that varies (but those that vary together with `column`)."""
    keys = [k for k in ("throw_id", "seed", "run", "variant", "estimator") if k in frame.columns]
    keys += [c for c in condition_columns(frame.columns)
             if c != column and c not in REPEATS and frame[c].astype(str).nunique() > 1
             and not moves_with(frame, column, c)]
    return keys


def paired_test(frame: pd.DataFrame, column: str, a, b, stratum: dict | None = None) -> PairedTest:
    """Exact McNemar of level b against level a of `column`, paired on pair_keys. ValueError when a key
    matches more than one row of a level (the pairing would be ambiguous)."""
    keys = pair_keys(frame, column)
    sides = []
    for level in (a, b):
        side = frame[frame[column] == level]
        dup = side.duplicated(keys, keep=False)
        if dup.any():
            raise ValueError(f"{int(dup.sum())} rows with {column} = {level} share their keys {keys}")
        sides.append(side.set_index(keys)["hit"].astype(float))
    joined = pd.concat(sides, axis=1, keys=["a", "b"], join="inner")
    t = mcnemar_exact(joined["a"], joined["b"])
    return PairedTest(column, dict(stratum or {}), level_text(a), level_text(b), t["n"], t["b01"], t["b10"],
                      t["p_value"], t["rate_a"], t["rate_b"], t["diff"], t["ci_lo"], t["ci_hi"])


def paired_tests(frame: pd.DataFrame, column: str, a, b, by: Sequence[str]) -> list[PairedTest]:
    return [paired_test(part, column, a, b, stratum) for stratum, part in strata(frame, by)
            if (part[column] == a).any() and (part[column] == b).any()]


# ---------------------------------------------------------------------------------------------- breaking balls


@dataclass(frozen=True)
class ShiftBin:
    """Success of one (estimator, mode, variant) among the throws whose true shift is in [lo, hi) m."""

    estimator: str
    mode: str
    variant: str
    lo: float
    hi: float  # inf: the last, open bin
    rate: Rate

    @property
    def label(self) -> str:
        return f"{100 * self.lo:g}–{100 * self.hi:g}" if math.isfinite(self.hi) else f"≥ {100 * self.lo:g}"


def shift_bins(frame: pd.DataFrame, edges: Sequence[float] = SHIFT_EDGES) -> list[ShiftBin]:
    """Success per true-shift bin for every estimator, mode and variant (empty bins left out); rows without a
    true shift are not counted."""
    frame = frame[pd.to_numeric(frame[SHIFT], errors="coerce").notna()] if SHIFT in frame else frame.iloc[:0]
    shift = pd.to_numeric(frame[SHIFT], errors="coerce")
    bounds = [*zip(edges[:-1], edges[1:], strict=True), (edges[-1], math.inf)]
    out = []
    for stratum, part in strata(frame, ("estimator", MODE, "variant")):
        s = shift.loc[part.index]
        for lo, hi in bounds:
            mine = part[(s >= lo) & (s < hi)]
            if len(mine):
                out.append(ShiftBin(str(stratum.get("estimator", "")), str(stratum.get(MODE, "")),
                                    str(stratum.get("variant", "")), lo, hi, rate_of(mine)))
    return out


@dataclass(frozen=True)
class TorqueCost:
    """Peak |τ|/τ_max over the joints (the max of the peak_tau_ratio columns) of the swings of one mode and
    generator: median and 95th percentile."""

    mode: str
    variant: str
    swings: int
    median: float
    p95: float


def torque_costs(frame: pd.DataFrame) -> list[TorqueCost]:
    cols = [c for c in TAU_RATIO_COLUMNS if c in frame.columns]
    if not cols:
        return []
    out = []
    for stratum, part in strata(frame, (MODE, "variant")):
        swung = part[part["swung"].astype(bool)] if "swung" in part else part
        peak = swung[cols].apply(pd.to_numeric, errors="coerce").max(axis=1, skipna=True).dropna()
        out.append(TorqueCost(str(stratum.get(MODE, "")), str(stratum.get("variant", "")), len(peak),
                              float(peak.median()) if len(peak) else math.nan,
                              float(peak.quantile(0.95)) if len(peak) else math.nan))
    return out


@dataclass(frozen=True)
class Target:
    """A success target against its measured value: met when the rate (point estimate) reaches it; `sure` when
    the Wilson interval's lower end does too."""

    what: str
    target: float
    measured: float
    detail: str
    met: bool
    sure: bool
    unit: str = "%"  # of the target: "%" (a rate) or "pp" (a gain)
    bound: str = ""  # what bounds the measured value, measured (said when the target is not met)

    def text(self) -> str:
        verdict = ("met" + (", the 95 % interval too" if self.sure else "; the 95 % interval reaches below it")
                   if self.met else "not met" + (f": {self.bound}" if self.bound else ""))
        return f"{self.what}: target ≥ {100 * self.target:g} {self.unit}, measured {self.detail}: {verdict}"


def rate_target(what: str, target: float, rate: Rate) -> Target:
    return Target(what, target, rate.rate, rate.text(), bool(rate.n and rate.rate >= target),
                  bool(rate.n and rate.lo >= target))


def paper_swing(frame: pd.DataFrame) -> pd.DataFrame:
    """The rows of the paper's swing (hybrid mode, quintic) where those columns exist."""
    if MODE in frame and frame[MODE].notna().any():
        frame = frame[frame[MODE].astype(str) == PAPER_MODE]
    if "variant" in frame and (frame["variant"].astype(str) == PAPER_VARIANT).any():
        frame = frame[frame["variant"].astype(str) == PAPER_VARIANT]
    return frame


def shift_targets(breaking: pd.DataFrame) -> list[Target]:
    """Hybrid + quintic success on true shifts up to SHIFT_LIMIT, per estimator, against SHIFT_TARGETS."""
    rows = paper_swing(breaking)
    if SHIFT not in rows:
        return []
    rows = rows[pd.to_numeric(rows[SHIFT], errors="coerce") <= SHIFT_LIMIT]
    out = []
    for estimator, target in SHIFT_TARGETS.items():
        mine = rows[rows["estimator"].astype(str) == estimator]
        if len(mine):
            out.append(rate_target(f"{PAPER_MODE} + {PAPER_VARIANT}, {estimator}, shift ≤ {100 * SHIFT_LIMIT:g} cm",
                                    target, rate_of(mine)))
    return out


@dataclass(frozen=True)
class Failure:
    """Where a mode's success falls below FAIL_RATE in the shift bins (None: not within them)."""

    estimator: str
    mode: str
    variant: str
    from_shift: float | None  # m: the lower edge of the first bin below FAIL_RATE

    def text(self) -> str:
        where = (f"from {100 * self.from_shift:g} cm" if self.from_shift is not None
                 else "not within the binned shifts")
        return f"{self.mode} ({self.variant}, {self.estimator}) below {100 * FAIL_RATE:g} % {where}"


def failures(bins: list[ShiftBin], mode: str = "sw") -> list[Failure]:
    out = []
    for key in dict.fromkeys((b.estimator, b.mode, b.variant) for b in bins if b.mode == mode):
        mine = [b for b in bins if (b.estimator, b.mode, b.variant) == key]
        first = next((b.lo for b in mine if b.rate.rate < FAIL_RATE), None)
        out.append(Failure(*key, first))
    return out


@dataclass(frozen=True)
class Breaking:
    """The breaking-ball study's answers."""

    rows: int
    bins: list[ShiftBin]
    hybrid_vs_sw: list[PairedTest]
    torque: list[TorqueCost]
    targets: list[Target]
    sw_failures: list[Failure]
    same_as_hybrid: list[SameRows] = ()
    estimate_moves: dict = field(default_factory=dict)  # estimator -> (median hit_point_moved, median true_shift), m,
    # of the paper's swing: how far its estimate moved during the swing against how far the ball truly did


@dataclass(frozen=True)
class SameRows:
    """How many trials of a mode are, column for column, the paper's hybrid swing's on the same throw (same seed,
    generator and estimator): every measured float equal, the outcome too."""

    mode: str
    variant: str
    pairs: int
    same_outcome: int
    identical: int  # every float column of the row equal as well

    def text(self) -> str:
        return (f"{self.mode} ({self.variant}): {self.identical} of {self.pairs} trials identical to hybrid's, column "
                f"for column ({self.same_outcome} with the same outcome)")


def same_as_hybrid(rows: pd.DataFrame, mode: str) -> list[SameRows]:
    """Per generator, how many of `mode`'s trials equal the hybrid's on the same throw, estimator and seed."""
    keys = [k for k in ("throw_id", "seed", "estimator") if k in rows]
    floats = [c for c in rows.columns if rows[c].dtype.kind == "f" and not c.startswith("cond.")
              and c not in (SHIFT,)]
    out = []
    for variant, part in rows.groupby("variant", sort=False):
        a = part[part[MODE].astype(str) == PAPER_MODE].set_index(keys)
        b = part[part[MODE].astype(str) == mode].set_index(keys)
        common = a.index.intersection(b.index)
        if not len(common):
            continue
        a, b = a.loc[common], b.loc[common]
        same_outcome = a["outcome"].astype(str).to_numpy() == b["outcome"].astype(str).to_numpy()
        fa, fb = a[floats].to_numpy(float), b[floats].to_numpy(float)
        equal = ((fa == fb) | (np.isnan(fa) & np.isnan(fb))).all(axis=1) & same_outcome
        out.append(SameRows(mode, str(variant), len(common), int(same_outcome.sum()), int(equal.sum())))
    return out


def breaking_study(results: pd.DataFrame) -> Breaking | None:
    """The breaking-ball study, when rows with a planner.mode grid column and a true shift are present."""
    rows = present(results, MODE)
    if rows.empty or SHIFT not in rows or pd.to_numeric(rows[SHIFT], errors="coerce").isna().all():
        return None
    modes = set(rows[MODE].astype(str))
    tests = paired_tests(rows, MODE, "sw", PAPER_MODE, ("variant", "estimator")) if {"sw", PAPER_MODE} <= modes \
        else []
    bins = shift_bins(rows)
    same = same_as_hybrid(rows, "ht") if {"ht", PAPER_MODE} <= modes else []
    return Breaking(len(rows), bins, tests, torque_costs(rows), shift_targets(rows), failures(bins), same,
                    estimate_moves(rows))


def estimate_moves(rows: pd.DataFrame) -> dict[str, tuple[float, float]]:
    """Per estimator, the paper's swing's median hit_point_moved (its estimate's move from swing start to the last
    re-plan, m) beside the median true shift (m): what a swing fixed at its start cannot follow."""
    paper = paper_swing(rows)
    if "hit_point_moved" not in paper or "estimator" not in paper:
        return {}
    return {str(e): (float(part["hit_point_moved"].median()), float(pd.to_numeric(part[SHIFT]).median()))
            for e, part in paper.groupby("estimator", sort=False)}


# ---------------------------------------------------------------------------------------------- other grid studies


@dataclass(frozen=True)
class LevelRate:
    """Success at one level of a grid column, within one stratum."""

    stratum: dict
    level: str
    rate: Rate


def level_rates(frame: pd.DataFrame, column: str, by: Sequence[str]) -> list[LevelRate]:
    return [LevelRate(stratum, level_text(level), rate_of(part[part[column] == level]))
            for stratum, part in strata(frame, by) for level in levels(part[column])]


@dataclass(frozen=True)
class LevelStudy:
    """A grid column's levels compared on the same throws: success per level, and each level against the first
    (the baseline) by exact McNemar; `target` when the study has one."""

    column: str
    rows: int
    rates: list[LevelRate]
    tests: list[PairedTest]
    target: Target | None = None


def _by(frame: pd.DataFrame, column: str) -> list[str]:
    """The strata of a level study: the estimator, and the mode and variant where they vary."""
    out = ["estimator"] if "estimator" in frame and column != "estimator" else []
    return out + [c for c in (MODE, "variant") if c in frame and c != column and frame[c].astype(str).nunique() > 1]


def level_study(results: pd.DataFrame, column: str, baseline=None) -> LevelStudy | None:
    rows = present(results, column)
    if rows.empty:
        return None
    found = levels(rows[column])
    base = baseline if baseline is not None and baseline in found else found[0]
    by = _by(rows, column)
    tests = [t for other in found if other != base for t in paired_tests(rows, column, base, other, by)]
    return LevelStudy(column, len(rows), level_rates(rows, column, by), tests)


def start_policy_study(results: pd.DataFrame) -> LevelStudy | None:
    study = level_study(results, START_POLICY, BASELINE_START_POLICY)
    if study is None:
        return None
    rls = [t for t in study.tests if str(t.stratum.get("estimator")) == "rls"
           and str(t.stratum.get(MODE, PAPER_MODE)) == PAPER_MODE
           and str(t.stratum.get("variant", PAPER_VARIANT)) == PAPER_VARIANT]
    target = None
    if rls:
        t = rls[0]
        bound = (f"{t.a} already bats {100 * t.rate_a:.1f} % of these throws, so no policy can gain more than "
                 f"{100 * (1 - t.rate_a):.1f} pp over it; {t.b} leaves {100 * (1 - t.rate_b):.1f} % unbatted")
        target = Target(f"start policy {t.b} over {t.a} with rls", START_GAIN_TARGET, t.diff,
                        t.text(), t.diff >= START_GAIN_TARGET, t.ci_lo >= START_GAIN_TARGET, "pp", bound)
    return LevelStudy(study.column, study.rows, study.rates, study.tests, target)
