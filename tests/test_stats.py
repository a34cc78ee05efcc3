"""Statistics of a sweep, checked against independent facts: the closed-form Wilson interval, exact
binomial tail sums by hand, the exact signed-rank null distribution, the textbook power formulas, and
a synthetic paired table whose differences are known."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import norm

from batbot.core.reporting.stats import (
    compare_variants,
    detectable_difference,
    holm,
    mcnemar_exact,
    metric_values,
    paired,
    rank_biserial,
    success_table,
    wilcoxon_paired,
    wilson_ci,
    with_strata,
)

Z95 = norm.ppf(0.975)


def wilson_closed_form(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson (1927): (p + z²/2n ± z sqrt(p(1-p)/n + z²/4n²)) / (1 + z²/n)."""
    p = k / n
    centre = (p + z**2 / (2 * n)) / (1 + z**2 / n)
    half = z / (1 + z**2 / n) * math.sqrt(p * (1 - p) / n + z**2 / (4 * n**2))
    return centre - half, centre + half


@pytest.mark.parametrize("k, n", [(0, 10), (10, 10), (3, 17), (95, 100), (1, 1), (191, 200)])
def test_wilson_matches_the_closed_form(k, n):
    lo, hi = wilson_ci(k, n)
    ref_lo, ref_hi = wilson_closed_form(k, n)
    assert lo == pytest.approx(max(ref_lo, 0.0), abs=1e-12)
    assert hi == pytest.approx(min(ref_hi, 1.0), abs=1e-12)
    if k == 0:
        assert lo == pytest.approx(0.0, abs=1e-12)
    if k == n:
        assert hi == pytest.approx(1.0, abs=1e-12)


def test_wilson_of_nothing_is_nan():
    assert all(math.isnan(v) for v in wilson_ci(0, 0))


def test_success_table_counts_and_intervals():
    df = pd.DataFrame({"variant": ["a"] * 10 + ["b"] * 4, "hit": [True] * 7 + [False] * 3 + [True, False, False, False],
                       "swung": [True] * 8 + [False] * 2 + [True] * 4})
    table = success_table(df, ["variant"]).set_index("variant")
    assert table.loc["a", ["n", "hits", "swung", "hits_swung"]].tolist() == [10, 7, 8, 7]
    assert table.loc["a", "rate"] == pytest.approx(0.7)
    assert table.loc["a", "rate_swung"] == pytest.approx(7 / 8)
    assert (table.loc["b", "ci_lo"], table.loc["b", "ci_hi"]) == pytest.approx(wilson_closed_form(1, 4))


def test_mcnemar_exact_p_value_by_hand():
    # b01 = 1 (a missed, b hit), b10 = 9 (a hit, b missed): two-sided 2 P(X <= 1), X ~ Bin(10, 1/2) = 22/1024.
    a = [True] * 9 + [False] + [True] * 5 + [False] * 3
    b = [False] * 9 + [True] + [True] * 5 + [False] * 3
    r = mcnemar_exact(a, b)
    assert (r["b01"], r["b10"], r["n"]) == (1, 9, 18)
    assert r["p_value"] == pytest.approx(0.021484375, abs=1e-15)
    assert r["odds_ratio"] == pytest.approx(1 / 9)
    assert r["diff"] == pytest.approx((1 - 9) / 18)
    assert r["ci_lo"] <= r["diff"] <= r["ci_hi"] < 0


def test_mcnemar_without_discordant_pairs_is_p_one():
    r = mcnemar_exact([True, True, False], [True, True, False])
    assert r["p_value"] == 1.0
    assert (r["b01"], r["b10"], r["diff"]) == (0, 0, 0.0)
    assert math.isnan(r["odds_ratio"])
    assert r["ci_lo"] <= 0 <= r["ci_hi"]


def test_mcnemar_drops_missing_pairs():
    r = mcnemar_exact([1, 0, np.nan, 1], [1, 1, 1, np.nan])
    assert (r["n"], r["b01"], r["b10"]) == (2, 1, 0)


def test_newcombe_interval_agrees_with_wald_for_many_pairs():
    # For large n the paired Wald interval diff ± z sqrt((ψ - diff²)/n) is accurate; Newcombe's must agree with it.
    n, b01, b10 = 4000, 240, 160
    a = np.array([True] * b10 + [False] * b01 + [True] * 3000 + [False] * (n - 3000 - b01 - b10))
    b = np.array([False] * b10 + [True] * b01 + [True] * 3000 + [False] * (n - 3000 - b01 - b10))
    r = mcnemar_exact(a, b)
    diff, psi = (b01 - b10) / n, (b01 + b10) / n
    half = Z95 * math.sqrt((psi - diff**2) / n)
    assert r["ci_lo"] == pytest.approx(diff - half, abs=1e-3)
    assert r["ci_hi"] == pytest.approx(diff + half, abs=1e-3)


def test_wilcoxon_of_identical_samples_finds_nothing():
    x = np.linspace(0, 1, 30)
    r = wilcoxon_paired(x, x.copy())
    assert r["p_value"] == 1.0
    assert r["median_diff"] == 0.0
    assert (r["ci_lo"], r["ci_hi"]) == (0.0, 0.0)
    assert r["rank_biserial"] == 0.0


def test_wilcoxon_exact_p_value_by_hand():
    # Five positive differences, no ties: the exact two-sided p is 2 / 2^5.
    r = wilcoxon_paired(np.zeros(5), np.array([1.0, 2.0, 3.0, 4.0, 5.0]))
    assert r["p_value"] == pytest.approx(2 / 32)
    assert r["rank_biserial"] == 1.0
    assert r["median_diff"] == 3.0


def test_wilcoxon_finds_a_shift_and_its_interval_covers_it(rng):
    x = rng.normal(10.0, 2.0, 80)
    noise = rng.normal(0.0, 0.2, 40)
    y = x + 0.5 + np.concatenate([noise, -noise])  # symmetric noise: the sample median difference is the shift
    x = np.concatenate([[np.nan, 1.0, np.nan], x])  # pairs with a NaN are dropped
    y = np.concatenate([[1.0, np.nan, np.nan], y])
    r = wilcoxon_paired(x, y)
    assert r["n"] == 80
    assert r["p_value"] < 1e-6
    assert r["median_diff"] == pytest.approx(0.5)
    assert r["ci_lo"] < 0.5 < r["ci_hi"]
    assert r["ci_hi"] - r["ci_lo"] < 0.2
    assert r["rank_biserial"] > 0.9
    assert wilcoxon_paired(x, y) == r  # seeded bootstrap: same data, same numbers


def test_rank_biserial_signs():
    assert rank_biserial([0.1, 2.0, 3.0]) == 1.0
    assert rank_biserial([-0.1, -2.0]) == -1.0
    assert rank_biserial([1.0, -1.0]) == 0.0
    assert rank_biserial([0.0, 0.0]) == 0.0


@settings(max_examples=40, deadline=None)
@given(n=st.integers(5, 3000), extra=st.integers(1, 3000), sd=st.floats(0.01, 100.0))
def test_detectable_shift_shrinks_with_n_and_grows_with_sd(n, extra, sd):
    d = detectable_difference(n, sd=sd)
    assert detectable_difference(n + extra, sd=sd) < d
    assert detectable_difference(n, sd=2 * sd) == pytest.approx(2 * d, rel=1e-6)


@settings(max_examples=40, deadline=None)
@given(n=st.integers(10, 3000), extra=st.integers(1, 3000), psi=st.floats(0.02, 0.5))
def test_detectable_rate_difference_shrinks_with_n(n, extra, psi):
    assert detectable_difference(n + extra, discordance=psi) <= detectable_difference(n, discordance=psi)


def test_detectable_shift_matches_the_textbook_formula_for_large_n():
    # delta = (z_{1-a/2} + z_power) sd / sqrt(n), on n 3/pi effective pairs (the Wilcoxon's ARE).
    n, sd = 2000, 3.0
    ref = (Z95 + norm.ppf(0.8)) * sd / math.sqrt(n * 3 / math.pi)
    assert detectable_difference(n, sd=sd) == pytest.approx(ref, rel=2e-3)


def test_detectable_rate_difference_solves_connors_formula():
    n, psi = 500, 0.1
    delta = detectable_difference(n, discordance=psi)
    n_back = (Z95 * math.sqrt(psi) + norm.ppf(0.8) * math.sqrt(psi - delta**2)) ** 2 / delta**2
    assert n_back == pytest.approx(n, rel=1e-6)
    assert math.isinf(detectable_difference(200, discordance=0.005))  # one discordant pair: hopeless
    with pytest.raises(ValueError):
        detectable_difference(10)


def test_holm_by_hand():
    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    out = holm([0.5, np.nan])
    assert out[0] == 0.5 and math.isnan(out[1])


def synthetic_pairs(n_throws: int = 100, seed: int = 7) -> pd.DataFrame:
    """n throws x 2 variants: ruckig 20 % lower jerk; hits flipped both ways in equal number."""
    rng = np.random.default_rng(seed)
    throw = np.arange(n_throws)
    hit_q = rng.random(n_throws) < 0.9
    hit_q[[3, 11, 27]], hit_q[[40, 52]] = True, False
    hit_r = hit_q.copy()
    hit_r[[3, 11, 27]], hit_r[[40, 52]] = False, True  # b10 = 3, b01 = 2
    jerk_q = rng.normal(1900, 150, n_throws)
    jerk_r = 0.8 * jerk_q + rng.normal(0, 20, n_throws)
    tau = rng.uniform(0.3, 0.6, (n_throws, 4))
    spin = np.where(rng.random(n_throws) < 0.5, 0.0, 30.0)
    rows = []
    for variant, hit, jerk, tau_scale in (("quintic", hit_q, jerk_q, 1.0), ("ruckig", hit_r, jerk_r, 0.99)):
        frame = pd.DataFrame({"throw_id": throw, "seed": 1, "condition": "paper", "variant": variant,
                              "estimator": "kalman", "hit": hit, "swung": True, "rms_jerk_qd": jerk,
                              "timing_error": rng.normal(-0.02, 0.003, n_throws), "spin": spin,
                              "speed": rng.uniform(6, 8, n_throws)})
        for j in range(4):
            frame[f"peak_tau_ratio_j{j + 1}"] = tau[:, j] * tau_scale
        rows.append(frame)
    return pd.concat(rows, ignore_index=True)


def test_compare_variants_finds_the_jerk_difference_and_not_the_hit_one():
    df = synthetic_pairs()
    table = compare_variants(df).set_index("metric")
    assert set(table.index) == {"hit", "peak_tau_ratio", "rms_jerk_qd", "timing_error"}  # absent metrics skipped
    jerk = table.loc["rms_jerk_qd"]
    assert jerk["n_pairs"] == 100
    assert jerk["p_value"] < 1e-10 and jerk["p_holm"] < 1e-9
    assert jerk["ci_hi"] < 0 and jerk["effect"] == pytest.approx(-1.0)
    assert jerk["value_b"] < jerk["value_a"]
    assert jerk["detectable"] < abs(jerk["diff"])
    hit = table.loc["hit"]
    assert (hit["b01"], hit["b10"]) == (2, 3)
    assert hit["p_value"] == 1.0
    assert hit["ci_lo"] < 0 < hit["ci_hi"]
    tau = table.loc["peak_tau_ratio"]
    assert tau["diff"] < 0 and tau["p_value"] < 1e-10  # the max over joints, 1 % lower
    assert compare_variants(df).equals(compare_variants(df))  # deterministic


def test_compare_variants_by_stratum():
    df = synthetic_pairs()
    table = compare_variants(df, metrics=["hit", "rms_jerk_qd"], strata="spin_class")
    assert list(table["stratum"].astype(str).unique()) == ["no spin", "spin"]
    per_stratum = table[table.metric == "rms_jerk_qd"].set_index("stratum")["n_pairs"]
    assert per_stratum.sum() == 100
    speed = compare_variants(df, metrics=["rms_jerk_qd"], strata="speed_bin")
    assert list(speed["stratum"].astype(str)) == ["<6.5 m/s", "6.5-7.5 m/s", ">7.5 m/s"]


def test_compare_variants_skips_pairs_that_did_not_swing():
    df = synthetic_pairs()
    df.loc[(df.variant == "ruckig") & (df.throw_id < 10), "swung"] = False
    assert compare_variants(df, metrics=["rms_jerk_qd"])["n_pairs"].iloc[0] == 90
    assert compare_variants(df, metrics=["rms_jerk_qd"], swung_only=False)["n_pairs"].iloc[0] == 100


def test_paired_matches_keys_and_refuses_ambiguous_pairs():
    df = synthetic_pairs()
    pairs = paired(df.iloc[:-1], "rms_jerk_qd")  # the last ruckig row has no partner any more
    assert len(pairs) == 99
    assert np.allclose(pairs["diff"], pairs["b"] - pairs["a"])
    assert np.allclose(metric_values(df, "peak_tau_ratio"), df.filter(like="peak_tau_ratio_j").max(axis=1))
    doubled = pd.concat([df, df[df.variant == "quintic"].assign(estimator="rls")], ignore_index=True)
    with pytest.raises(ValueError, match="share their keys"):
        paired(doubled, "hit")
    assert len(paired(doubled, "hit", pair_on=("throw_id", "seed", "condition", "estimator"))) == 100


def test_with_strata_bins():
    df = with_strata(pd.DataFrame({"speed": [6.0, 6.5, 7.49, 7.5, np.nan], "spin": [0.0, 1.0, 0.0, 3.0, np.nan]}))
    assert [str(v) for v in df.speed_bin] == ["<6.5 m/s", "6.5-7.5 m/s", "6.5-7.5 m/s", ">7.5 m/s", "nan"]
    assert [str(v) for v in df.spin_class] == ["no spin", "spin", "no spin", "spin", "nan"]
