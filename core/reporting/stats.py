"""Statistics of a sweep's results table: success rates, paired variant comparisons, power.

The sweep is a paired design: every planner variant sees the same throws, seeds and noise, so the
variants are compared throw by throw.

- Success rates: Wilson score intervals (`scipy.stats.binomtest(...).proportion_ci`).
- Hits, variant a against b: exact McNemar test (a binomial test on the discordant pairs), the
  difference in hit rates with Newcombe's hybrid-score interval for paired proportions (1998, method 10).
- Continuous figures (torque ratio, jerk, timing...): Wilcoxon signed-rank test on the paired
  differences, the matched-pairs rank-biserial correlation as effect size, the median paired
  difference with a paired percentile-bootstrap interval (seeded: same data, same numbers).
- Power: the smallest difference each comparison would detect at alpha = 0.05 with 80 % power, so
  that a large p-value is read together with what the sample could have seen.

Every difference is "b minus a" (by default ruckig minus quintic), in the metric's own SI unit
(hit-rate differences as a fraction of trials).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pandas as pd
from scipy import optimize, stats

from ..experiments.rows import TAU_RATIO_COLUMNS

VARIANT_A = "quintic"
VARIANT_B = "ruckig"
PAIR_ON = ("throw_id", "seed", "condition")
# Pairs must never cross estimators, even when the condition label does not name the estimator.
COMPARE_PAIR_ON = (*PAIR_ON, "estimator")
BOOTSTRAP_SEED = 20060101
BOOTSTRAP_RESAMPLES = 2000
DEFAULT_METRICS = ("hit", "timing_error", "bat_speed_at_contact", "exit_speed", "peak_tau_ratio", "peak_tau_rate",
                   "torque_rate_jump_start", "torque_rate_jump_impact", "rms_jerk_qd", "rms_tracking_error",
                   "peak_bat_speed")
BINARY_METRICS = ("hit", "swung")
SPEED_EDGES = (6.5, 7.5)  # m/s: the paper's throws are 6-8 m/s


# ---------------------------------------------------------------------------------------------- proportions


def wilson_ci(successes: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Wilson score interval (fractions in [0, 1]) of `successes` out of `n`; (nan, nan) when n = 0."""
    if n <= 0:
        return math.nan, math.nan
    ci = stats.binomtest(int(successes), int(n)).proportion_ci(confidence_level=level, method="wilson")
    return float(ci.low), float(ci.high)


def success_table(df: pd.DataFrame, by: Sequence[str]) -> pd.DataFrame:
    """Per group of `by`: trials n, hits, rate, Wilson 95 % lo/hi, swung, hits among swung and that rate.

    Rates are fractions. Groups keep the order of first appearance; missing group values form their own group.
    """
    by = list(by)
    missing = [c for c in by if c not in df.columns]
    if missing:
        raise KeyError(f"success_table: no column {missing} in the results (have {list(df.columns)})")
    rows = []
    groups = df.groupby(by, sort=False, dropna=False) if by else [((), df)]
    for key, group in groups:
        key = key if isinstance(key, tuple) else (key,)
        n = len(group)
        hits = int(group["hit"].astype(bool).sum())
        swung = int(group["swung"].astype(bool).sum()) if "swung" in group else n
        hits_swung = int((group["hit"].astype(bool) & group["swung"].astype(bool)).sum()) if "swung" in group else hits
        lo, hi = wilson_ci(hits, n)
        rows.append({**dict(zip(by, key, strict=True)), "n": n, "hits": hits, "rate": hits / n if n else math.nan,
                     "ci_lo": lo, "ci_hi": hi, "swung": swung, "hits_swung": hits_swung,
                     "rate_swung": hits_swung / swung if swung else math.nan})
    return pd.DataFrame(rows, columns=[*by, "n", "hits", "rate", "ci_lo", "ci_hi", "swung", "hits_swung", "rate_swung"])


# ---------------------------------------------------------------------------------------------- pairing


def metric_values(df: pd.DataFrame, metric: str) -> pd.Series:
    """The column `metric`, or a derived one: "peak_tau_ratio" = max over joints of peak_tau_ratio_j* (|τ|/τ_max)."""
    if metric in df.columns:
        values = df[metric]
        return values.astype(float) if metric in BINARY_METRICS else pd.to_numeric(values, errors="coerce")
    if metric == "peak_tau_ratio":
        cols = [c for c in TAU_RATIO_COLUMNS if c in df.columns]
        if cols:
            return df[cols].apply(pd.to_numeric, errors="coerce").max(axis=1, skipna=True)
    raise KeyError(f"metric {metric!r}: no such column in the results")


def paired_wide(df: pd.DataFrame, metrics: Sequence[str], a: str = VARIANT_A, b: str = VARIANT_B,
                pair_on: Sequence[str] = PAIR_ON) -> pd.DataFrame:
    """Rows of variant `a` and `b` matched on the same `pair_on` keys, for several metrics at once.

    Keys missing from `df` are skipped (a single-condition table has no `condition` column). Returns
    one row per pair: the keys, then "<metric>:a" and "<metric>:b" for every metric; rows without a
    partner are dropped, NaN values kept. Raises ValueError when a key matches more than one row of a
    variant, since the pairing would then be ambiguous.
    """
    keys = [k for k in pair_on if k in df.columns]
    if not keys:
        raise ValueError(f"paired: none of the pairing columns {list(pair_on)} is in the results")
    sides = []
    for name, tag in ((a, "a"), (b, "b")):
        rows = df[df["variant"] == name]
        side = rows[keys].copy()
        for metric in metrics:
            side[f"{metric}:{tag}"] = metric_values(rows, metric)
        dup = side.duplicated(keys, keep=False)
        if dup.any():
            example = side.loc[dup, keys].iloc[0].to_dict()
            raise ValueError(f"paired: {int(dup.sum())} rows of variant {name!r} share their keys {keys} "
                             f"(e.g. {example}); add the column that tells them apart to pair_on")
        sides.append(side)
    out = sides[0].merge(sides[1], on=keys, how="inner")
    out.attrs.update({"a": a, "b": b, "pair_on": keys})
    return out


def paired(df: pd.DataFrame, metric: str, a: str = VARIANT_A, b: str = VARIANT_B,
           pair_on: Sequence[str] = PAIR_ON) -> pd.DataFrame:
    """Rows of variant `a` and `b` matched on the same `pair_on` keys (throw, seed, condition), one metric.

    Returns one row per pair: the keys, `a` and `b` (the metric's values) and `diff` = b - a; see
    paired_wide for missing keys, unpaired rows and ambiguous keys.
    """
    out = paired_wide(df, [metric], a, b, pair_on).rename(columns={f"{metric}:a": "a", f"{metric}:b": "b"})
    out["diff"] = out["b"] - out["a"]
    out.attrs["metric"] = metric
    return out


# ---------------------------------------------------------------------------------------------- paired binary


def newcombe_paired_ci(n11: int, n10: int, n01: int, n00: int, level: float = 0.95) -> tuple[float, float]:
    """Newcombe's (1998, method 10) hybrid-score interval for p_b - p_a from paired binary outcomes.

    n10 = a hit and b missed, n01 = a missed and b hit (n11 both hit, n00 both missed). Combines the
    Wilson intervals of both rates with the phi correlation of the pairs. (nan, nan) when n = 0.
    """
    n = n11 + n10 + n01 + n00
    if n == 0:
        return math.nan, math.nan
    p_a, p_b = (n11 + n10) / n, (n11 + n01) / n
    lo_a, hi_a = wilson_ci(n11 + n10, n, level)
    lo_b, hi_b = wilson_ci(n11 + n01, n, level)
    denom = (n11 + n10) * (n01 + n00) * (n11 + n01) * (n10 + n00)
    phi = (n11 * n00 - n10 * n01) / math.sqrt(denom) if denom > 0 else 0.0
    delta = math.sqrt(max((p_b - lo_b) ** 2 - 2 * phi * (p_b - lo_b) * (hi_a - p_a) + (hi_a - p_a) ** 2, 0.0))
    eps = math.sqrt(max((hi_b - p_b) ** 2 - 2 * phi * (hi_b - p_b) * (p_a - lo_a) + (p_a - lo_a) ** 2, 0.0))
    theta = p_b - p_a
    return max(theta - delta, -1.0), min(theta + eps, 1.0)


def mcnemar_exact(hit_a, hit_b, level: float = 0.95) -> dict:
    """Exact McNemar test of paired binary outcomes (e.g. hit with variant a and with variant b).

    b01 = pairs where a missed and b hit, b10 = a hit and b missed. The p-value is the two-sided
    binomial test of b01 among the b01 + b10 discordant pairs at 1/2 (1 when there are none).
    Returns n pairs, both rates, b01, b10, p_value, odds_ratio = b01 / b10 (the conditional odds that
    a discordant pair favours b; > 1 means b hits more, inf when b10 = 0, nan when both are 0),
    diff = rate_b - rate_a with Newcombe's interval (ci_lo, ci_hi) and the discordance rate.
    Pairs where either outcome is missing (NaN) are dropped.
    """
    a = np.asarray(hit_a, dtype=float)
    b = np.asarray(hit_b, dtype=float)
    keep = ~(np.isnan(a) | np.isnan(b))
    a, b = a[keep].astype(bool), b[keep].astype(bool)
    n = int(a.size)
    n11, n00 = int(np.sum(a & b)), int(np.sum(~a & ~b))
    b10, b01 = int(np.sum(a & ~b)), int(np.sum(~a & b))
    discordant = b01 + b10
    p_value = float(stats.binomtest(b01, discordant, 0.5).pvalue) if discordant else 1.0
    if b10:
        odds = b01 / b10
    else:
        odds = math.inf if b01 else math.nan
    lo, hi = newcombe_paired_ci(n11, b10, b01, n00, level)
    return {"n": n, "rate_a": float(a.mean()) if n else math.nan, "rate_b": float(b.mean()) if n else math.nan,
            "b01": b01, "b10": b10, "p_value": p_value, "odds_ratio": odds,
            "diff": (b01 - b10) / n if n else math.nan, "ci_lo": lo, "ci_hi": hi,
            "discordance": discordant / n if n else math.nan}


# ---------------------------------------------------------------------------------------------- paired continuous


def rank_biserial(d) -> float:
    """Matched-pairs rank-biserial correlation (Kerby 2014) of paired differences `d`.

    (R+ - R-) / (R+ + R-) with average ranks of |d| over the non-zero differences: +1 when every
    difference is positive, -1 when every one is negative, 0 when there are none.
    """
    d = np.asarray(d, dtype=float)
    d = d[d != 0]
    if d.size == 0:
        return 0.0
    ranks = stats.rankdata(np.abs(d))
    return float((ranks[d > 0].sum() - ranks[d < 0].sum()) / ranks.sum())


def _median_diff(x, y, axis=-1):
    return np.median(y - x, axis=axis)


def bootstrap_median_diff(x, y, level: float = 0.95, n_resamples: int = BOOTSTRAP_RESAMPLES,
                          seed: int = BOOTSTRAP_SEED) -> tuple[float, float]:
    """Percentile-bootstrap interval of the median of y - x, resampling pair indices (`paired=True`).

    The percentile method rather than BCa: the median's bootstrap distribution is lumpy (quantised
    figures, such as ms timing, tie a lot) and BCa's jackknife acceleration is unstable there.
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x.size == 0:
        return math.nan, math.nan
    d = y - x
    if x.size == 1 or np.ptp(d) == 0:
        return float(d[0]), float(d[0])
    res = stats.bootstrap((x, y), _median_diff, paired=True, vectorized=True, n_resamples=n_resamples,
                          confidence_level=level, method="percentile", rng=np.random.default_rng(seed))
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def wilcoxon_paired(x, y, level: float = 0.95, n_resamples: int = BOOTSTRAP_RESAMPLES,
                    seed: int = BOOTSTRAP_SEED) -> dict:
    """Wilcoxon signed-rank test of paired samples x (variant a) and y (variant b), on d = y - x.

    Pairs with a NaN are dropped; zero differences are discarded (zero_method="wilcox"), and scipy's
    method="auto" picks the exact null distribution for <= 50 pairs without ties, else the
    tie-corrected normal approximation (exhaustive permutations for <= 13 tied pairs). When every
    difference is zero the test is not defined; the result is then p = 1 and no effect.
    Returns n (pairs), n_nonzero, statistic, p_value, rank_biserial, median_a, median_b,
    median_diff (median of y - x) with its paired bootstrap interval (ci_lo, ci_hi), sd_diff.
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    keep = ~(np.isnan(x) | np.isnan(y))
    x, y = x[keep], y[keep]
    d = y - x
    n, nonzero = int(d.size), int(np.count_nonzero(d))
    out = {"n": n, "n_nonzero": nonzero, "statistic": math.nan, "p_value": math.nan, "rank_biserial": math.nan,
           "median_a": math.nan, "median_b": math.nan, "median_diff": math.nan, "ci_lo": math.nan,
           "ci_hi": math.nan, "sd_diff": math.nan}
    if n == 0:
        return out
    out.update(median_a=float(np.median(x)), median_b=float(np.median(y)), median_diff=float(np.median(d)),
               sd_diff=float(np.std(d, ddof=1)) if n > 1 else math.nan, rank_biserial=rank_biserial(d))
    out["ci_lo"], out["ci_hi"] = bootstrap_median_diff(x, y, level, n_resamples, seed)
    if nonzero == 0:
        out.update(statistic=0.0, p_value=1.0)
        return out
    res = stats.wilcoxon(d, zero_method="wilcox", method="auto")
    out.update(statistic=float(res.statistic), p_value=float(res.pvalue))
    return out


# ---------------------------------------------------------------------------------------------- power


def _mcnemar_detectable(n: int, discordance: float, z_a: float, z_b: float) -> float:
    """Connor's (1987) normal approximation solved for the difference: sqrt(n) δ = z_a sqrt(ψ) + z_b sqrt(ψ - δ²)."""
    psi = discordance

    def gap(delta: float) -> float:
        return math.sqrt(n) * delta - z_a * math.sqrt(psi) - z_b * math.sqrt(max(psi - delta**2, 0.0))

    if psi <= 0 or gap(psi) < 0:  # |p_b - p_a| <= ψ: no difference this discordance allows is detectable
        return math.inf
    return float(optimize.brentq(gap, 0.0, psi, xtol=1e-12))


def _shift_detectable(n: float, sd: float, alpha: float, power: float) -> float:
    """Smallest mean shift a two-sided paired t-test on n pairs detects with `power` (noncentral t)."""
    if sd == 0:
        return 0.0
    df = n - 1
    t_crit = stats.t.ppf(1 - alpha / 2, df)

    def shortfall(effect: float) -> float:  # effect = shift / sd
        nc = effect * math.sqrt(n)
        lower = stats.nct.cdf(-t_crit, df, nc)  # the wrong-sign tail: negligible, and NaN far out in scipy
        return stats.nct.sf(t_crit, df, nc) + (0.0 if np.isnan(lower) else lower) - power

    hi = 1.0
    while shortfall(hi) < 0:
        hi *= 2
    return float(optimize.brentq(shortfall, 0.0, hi, xtol=1e-10)) * sd


def detectable_difference(n: int, *, sd: float | None = None, discordance: float | None = None,
                          alpha: float = 0.05, power: float = 0.80) -> float:
    """The smallest true difference a paired comparison of `n` pairs detects at `alpha` with `power`.

    Give exactly one of:
    - `discordance` (fraction of pairs whose outcomes differ) for the McNemar test of hits: the
      difference in hit rates (fraction), from Connor's (1987) normal approximation of McNemar's test
      (an approximation of the exact test, slightly optimistic with few discordant pairs). Since the
      rate difference cannot exceed the discordance, inf means none is detectable (too few discordant
      pairs: the exact test needs at least 6 of them to reach p < 0.05).
    - `sd` (standard deviation of the paired differences, in the metric's unit) for the Wilcoxon
      signed-rank test: the shift detected by a paired t-test (noncentral t) on n·3/π pairs, i.e. with
      the Wilcoxon's asymptotic relative efficiency 3/π for normal differences (Lehmann). For heavy-tailed
      differences the Wilcoxon does better than this, so the figure is then conservative.
    nan when n < 2 (or n < 1 for McNemar) or the sd / discordance is nan.
    """
    if (sd is None) == (discordance is None):
        raise ValueError("detectable_difference: give exactly one of sd (Wilcoxon) or discordance (McNemar)")
    if discordance is not None:
        if n < 1 or not np.isfinite(discordance):
            return math.nan
        return _mcnemar_detectable(int(n), float(discordance), stats.norm.ppf(1 - alpha / 2), stats.norm.ppf(power))
    if n < 2 or not np.isfinite(sd):
        return math.nan
    return _shift_detectable(n * 3 / math.pi, float(sd), alpha, power)


# ---------------------------------------------------------------------------------------------- comparison


def holm(p_values) -> np.ndarray:
    """Holm's step-down adjustment of a family of p-values (NaN stay NaN)."""
    p = np.asarray(p_values, dtype=float)
    out = np.full(p.shape, math.nan)
    ok = np.flatnonzero(~np.isnan(p))
    order = ok[np.argsort(p[ok], kind="stable")]
    m = order.size
    running = 0.0
    for i, idx in enumerate(order):
        running = max(running, min(1.0, (m - i) * p[idx]))
        out[idx] = running
    return out


def speed_bin(speed: float, edges: Sequence[float] = SPEED_EDGES) -> str | None:
    """Label of a throw speed (m/s) bin, e.g. "<6.5 m/s", "6.5-7.5 m/s", ">7.5 m/s"."""
    if speed is None or np.isnan(speed):
        return None
    if speed < edges[0]:
        return f"<{edges[0]:g} m/s"
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        if speed < hi:
            return f"{lo:g}-{hi:g} m/s"
    return f">{edges[-1]:g} m/s"


def with_strata(df: pd.DataFrame, speed_edges: Sequence[float] = SPEED_EDGES) -> pd.DataFrame:
    """A copy with `speed_bin` (from `speed`, m/s) and `spin_class` ("spin" if spin > 0 rad/s, else "no spin")."""
    out = df.copy()
    if "speed" in out.columns:
        labels = [speed_bin(lo, speed_edges) for lo in (-math.inf, *speed_edges)]
        values = [speed_bin(float(s), speed_edges) for s in pd.to_numeric(out["speed"], errors="coerce")]
        out["speed_bin"] = pd.Categorical(values, categories=labels, ordered=True)
    if "spin" in out.columns:
        spin = pd.to_numeric(out["spin"], errors="coerce")
        values = np.where(spin.isna(), None, np.where(spin > 0, "spin", "no spin"))
        out["spin_class"] = pd.Categorical(values, categories=["no spin", "spin"], ordered=True)
    return out


def _compare_one(pairs: pd.DataFrame, metric: str, swung_only: bool, alpha: float, power: float, seed: int) -> dict:
    """One row of compare_variants, from the wide paired frame of one stratum."""
    x, y = pairs[f"{metric}:a"].to_numpy(float), pairs[f"{metric}:b"].to_numpy(float)
    if metric in BINARY_METRICS:
        r = mcnemar_exact(x, y)
        return {"metric": metric, "test": "McNemar exact", "n_pairs": r["n"], "value_a": r["rate_a"],
                "value_b": r["rate_b"], "diff": r["diff"], "ci_lo": r["ci_lo"], "ci_hi": r["ci_hi"],
                "p_value": r["p_value"], "effect": r["odds_ratio"], "effect_name": "odds ratio b01/b10",
                "detectable": detectable_difference(r["n"], discordance=r["discordance"], alpha=alpha, power=power),
                "b01": r["b01"], "b10": r["b10"], "sd_diff": math.nan}
    if swung_only and "swung:a" in pairs:
        # A trial that did not swing holds still (jerk 0): comparing it with a swing says nothing of smoothness.
        both = (pairs["swung:a"].to_numpy(float) > 0) & (pairs["swung:b"].to_numpy(float) > 0)
        x, y = x[both], y[both]
    r = wilcoxon_paired(x, y, seed=seed)
    return {"metric": metric, "test": "Wilcoxon signed-rank", "n_pairs": r["n"], "value_a": r["median_a"],
            "value_b": r["median_b"], "diff": r["median_diff"], "ci_lo": r["ci_lo"], "ci_hi": r["ci_hi"],
            "p_value": r["p_value"], "effect": r["rank_biserial"], "effect_name": "rank-biserial r",
            "detectable": detectable_difference(r["n"], sd=r["sd_diff"], alpha=alpha, power=power),
            "b01": math.nan, "b10": math.nan, "sd_diff": r["sd_diff"]}


def compare_variants(df: pd.DataFrame, metrics: Sequence[str] = DEFAULT_METRICS, a: str = VARIANT_A,
                     b: str = VARIANT_B, strata: str | None = None, pair_on: Sequence[str] = COMPARE_PAIR_ON,
                     swung_only: bool = True, alpha: float = 0.05, power: float = 0.80,
                     seed: int = BOOTSTRAP_SEED) -> pd.DataFrame:
    """Variant b against variant a, one row per metric (per stratum when `strata` names a column).

    "hit" (and "swung") by the exact McNemar test, every other metric by the Wilcoxon signed-rank test
    on pairs where both variants have a value (and, with `swung_only`, both swung). "peak_tau_ratio" is
    the max over joints of peak |τ|/τ_max. Columns: [stratum,] metric, test, n_pairs, value_a, value_b
    (hit rates, or medians), diff (rate difference, or median paired difference, b - a) with its 95 %
    interval ci_lo/ci_hi, p_value, p_holm (Holm-adjusted over the metrics of one stratum), effect
    (McNemar odds ratio b01/b10, or matched-pairs rank-biserial r), effect_name, detectable (difference
    detectable at `alpha` with `power`, see detectable_difference), b01, b10, sd_diff. `strata`
    "speed_bin" and "spin_class" are derived from `speed`/`spin` when absent (with_strata). Missing
    metrics are skipped. Deterministic: bootstraps use `seed`.
    """
    if strata is not None and strata not in df.columns:
        df = with_strata(df)
        if strata not in df.columns:
            raise KeyError(f"compare_variants: no stratum column {strata!r} in the results")
    metrics = [m for m in metrics if _has_metric(df, m)]
    groups = [(None, df)] if strata is None else list(df.groupby(strata, sort=True, dropna=True, observed=True))
    rows = []
    needed = [*metrics, "swung"] if swung_only and "swung" in df.columns and "swung" not in metrics else metrics
    for value, group in groups:
        pairs = paired_wide(group, needed, a, b, pair_on)
        block = [_compare_one(pairs, m, swung_only, alpha, power, seed) for m in metrics]
        for row, p_adj in zip(block, holm([r["p_value"] for r in block]), strict=True):
            row["p_holm"] = p_adj
            rows.append(row if strata is None else {"stratum": value, **row})
    columns = ([] if strata is None else ["stratum"]) + [
        "metric", "test", "n_pairs", "value_a", "value_b", "diff", "ci_lo", "ci_hi", "p_value", "p_holm", "effect",
        "effect_name", "detectable", "b01", "b10", "sd_diff"]
    out = pd.DataFrame(rows, columns=columns)
    out.attrs.update({"a": a, "b": b, "strata": strata, "alpha": alpha, "power": power})
    return out


def _has_metric(df: pd.DataFrame, metric: str) -> bool:
    try:
        metric_values(df.iloc[:0], metric)
    except KeyError:
        return False
    return True
