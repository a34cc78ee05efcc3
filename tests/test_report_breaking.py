"""The breaking-ball study and its companions in the report, on synthetic result frames shaped like the sweep's
rows (cond.planner.mode, true_shift, ...), each statistic checked against an independent computation: the
closed-form Wilson interval, scipy's binomial test on hand-counted discordant pairs, numpy's quantiles."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy.stats import binomtest, norm

from batbot.core.reporting import paper_setup, studies
from batbot.core.reporting.report import write_report

MODE, START, REPLAN, ERR = studies.MODE, studies.START_POLICY, studies.REPLAN_PERIOD, studies.MODEL_ERROR


def wilson(k: int, n: int) -> tuple[float, float]:
    z = norm.ppf(0.975)
    p = k / n
    centre = (p + z**2 / (2 * n)) / (1 + z**2 / n)
    half = z / (1 + z**2 / n) * math.sqrt(p * (1 - p) / n + z**2 / (4 * n**2))
    return max(centre - half, 0.0), min(centre + half, 1.0)


def breaking_rows(n: int = 240, seed: int = 7) -> pd.DataFrame:
    """Modes x generators x estimators on the same n throws: hybrid bats nearly all, sw fails with the shift."""
    rng = np.random.default_rng(seed)
    shift = rng.uniform(0.0, 0.45, n)
    u = rng.random(n)
    parts = []
    for mode in ("hybrid", "sw", "ht"):
        for variant in ("quintic", "septic"):
            for estimator in ("rls", "kalman"):
                if mode == "hybrid":
                    p = np.where(shift <= 0.3, 0.985 if estimator == "kalman" else 0.95, 0.7)
                elif mode == "sw":
                    p = np.clip(1.0 - 2.6 * shift, 0.0, 1.0)
                else:
                    p = np.full(n, 0.9)
                hit = u < p if variant == "quintic" else rng.random(n) < p
                tau = rng.uniform(0.2, 0.9 if mode == "ht" else 0.6, (n, 4))
                parts.append(pd.DataFrame({
                    "trial_id": [f"{mode}{variant}{estimator}{i}" for i in range(n)], "seed": 5,
                    "throw_id": np.arange(n), "variant": variant, "estimator": estimator, MODE: mode,
                    "cond.planner.variant": variant, "cond.estimator.kind": estimator, "true_shift": shift,
                    "hit": hit, "swung": True, "contact": hit, "outcome": np.where(hit, "batted", "off_bat"),
                    "cross_in_zone": True, **{f"peak_tau_ratio_j{j + 1}": tau[:, j] for j in range(4)},
                    "condition": f"planner.mode={mode}, estimator.kind={estimator}"}))
    return pd.concat(parts, ignore_index=True)


def level_rows(column: str, values, rates, n: int = 150, seed: int = 3) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    u = rng.random(n)
    parts = []
    for estimator in ("rls", "kalman"):
        for value, rate in zip(values, rates, strict=True):
            hit = u < rate
            parts.append(pd.DataFrame({
                "trial_id": [f"{column}{value}{estimator}{i}" for i in range(n)], "seed": 5, "throw_id": np.arange(n),
                "variant": "quintic", "estimator": estimator, column: value, "hit": hit, "swung": True,
                "contact": hit, "outcome": np.where(hit, "batted", "miss"), "condition": f"{column}={value}"}))
    return pd.concat(parts, ignore_index=True)


def complete(df: pd.DataFrame) -> pd.DataFrame:
    """Every MEASURED column the frame lacks, missing, as load_results gives them for rows of older code."""
    from batbot.core.experiments.rows import MEASURED

    for column, (dtype, _, _) in MEASURED.items():
        if column not in df:
            df[column] = pd.NA if dtype in ("string", "boolean") else math.nan
    return df


def test_shift_bins_are_the_rates_with_their_wilson_intervals():
    df = breaking_rows()
    bins = studies.shift_bins(df)
    one = next(b for b in bins if (b.estimator, b.mode, b.variant, b.lo) == ("rls", "sw", "quintic", 0.10))
    mine = df[(df.estimator == "rls") & (df[MODE] == "sw") & (df.variant == "quintic")
              & (df.true_shift >= 0.10) & (df.true_shift < 0.20)]
    assert one.rate.n == len(mine) and one.rate.hits == int(mine.hit.sum())
    assert (one.rate.lo, one.rate.hi) == pytest.approx(wilson(int(mine.hit.sum()), len(mine)), abs=1e-12)
    # every row with a shift lands in exactly one bin of its group (the last bin is open)
    assert sum(b.rate.n for b in bins) == len(df)
    assert any(not math.isfinite(b.hi) for b in bins)


def test_hybrid_against_sw_is_the_exact_mcnemar_on_the_same_throws():
    df = breaking_rows()
    study = studies.breaking_study(df)
    test = next(t for t in study.hybrid_vs_sw if t.stratum == {"variant": "quintic", "estimator": "kalman"})
    part = df[(df.variant == "quintic") & (df.estimator == "kalman")]
    sw = part[part[MODE] == "sw"].set_index("throw_id").hit
    hy = part[part[MODE] == "hybrid"].set_index("throw_id").hit
    b01, b10 = int((hy & ~sw).sum()), int((~hy & sw).sum())
    assert (test.n, test.b01, test.b10) == (len(sw), b01, b10) and b01 > 0
    assert test.p_value == pytest.approx(binomtest(b01, b01 + b10, 0.5).pvalue, rel=1e-12)
    assert test.diff == pytest.approx(hy.mean() - sw.mean())
    assert len(study.hybrid_vs_sw) == 4  # per generator and estimator


def test_torque_cost_targets_and_where_sw_fails():
    df = breaking_rows()
    study = studies.breaking_study(df)
    cost = next(t for t in study.torque if (t.mode, t.variant) == ("ht", "septic"))
    peak = df[(df[MODE] == "ht") & (df.variant == "septic")][[f"peak_tau_ratio_j{j}" for j in range(1, 5)]].max(axis=1)
    assert cost.median == pytest.approx(np.median(peak)) and cost.p95 == pytest.approx(np.quantile(peak, 0.95))
    targets = {t.what.split(", ")[1]: t for t in study.targets}
    for estimator, goal in studies.SHIFT_TARGETS.items():
        mine = df[(df[MODE] == "hybrid") & (df.variant == "quintic") & (df.estimator == estimator)
                  & (df.true_shift <= 0.30)]
        assert targets[estimator].measured == pytest.approx(mine.hit.mean())
        assert targets[estimator].met == (mine.hit.mean() >= goal)
    # sw: the first bin below 50 %, by hand
    for failure in study.sw_failures:
        mine = df[(df[MODE] == "sw") & (df.variant == failure.variant) & (df.estimator == failure.estimator)]
        edges = [*studies.SHIFT_EDGES, math.inf]
        first = next(lo for lo, hi in zip(edges[:-1], edges[1:], strict=True)
                     if mine[(mine.true_shift >= lo) & (mine.true_shift < hi)].hit.mean() < 0.5)
        assert failure.from_shift == first


def test_start_policy_gain_against_its_target_and_the_other_level_studies():
    df = level_rows(START, ["commit", "wait"], [0.9, 0.6])
    study = studies.start_policy_study(df)
    rls = df[df.estimator == "rls"]
    gain = rls[rls[START] == "commit"].hit.mean() - rls[rls[START] == "wait"].hit.mean()  # the new over the old
    assert study.target.measured == pytest.approx(gain) and study.target.met == (gain >= 0.20)
    commit, wait = (rls[rls[START] == v].set_index("throw_id").hit for v in ("commit", "wait"))
    b01, b10 = int((commit & ~wait).sum()), int((~commit & wait).sum())
    t = next(t for t in study.tests if t.stratum == {"estimator": "rls"})
    assert (t.b01, t.b10) == (b01, b10)
    assert t.p_value == pytest.approx(binomtest(b01, b01 + b10, 0.5).pvalue if b01 + b10 else 1.0)

    replan = studies.level_study(level_rows(REPLAN, [0.033, 0.001, 0.005], [0.5, 0.95, 0.9]), REPLAN)
    assert [r.level for r in replan.rates[:3]] == ["0.001", "0.005", "0.033"]  # ascending, baseline the shortest
    assert all(t.a == "0.001" for t in replan.tests)
    mismatch = studies.level_study(level_rows(ERR, [0.0, 0.2], [0.95, 0.8]), ERR)
    assert {t.b for t in mismatch.tests} == {"0.2"} and len(mismatch.tests) == 2  # per estimator
    assert studies.breaking_study(df) is None  # no mode column: the breaking-ball study is absent


def test_zone_rate_counts_only_batted_among_throws_in_the_zone():
    assert paper_setup.zone_rates(breaking_rows()) == []  # breaking-ball throws are not the human-like ones
    df = breaking_rows().drop(columns="true_shift")  # the paper sweep's throws: no true shift
    df = df[df[MODE] == "hybrid"].copy()
    df["cross_in_zone"] = df["throw_id"] % 4 != 0
    zone = {z.condition: z for z in paper_setup.zone_rates(df)}
    rls = df[(df.estimator == "rls") & (df.variant == "quintic")]
    inside = rls[rls.cross_in_zone]
    assert zone["RLS (the paper's setup)"].in_zone.hits == int((inside.outcome == "batted").sum())
    assert zone["RLS (the paper's setup)"].in_zone.n == len(inside)
    assert zone["RLS (the paper's setup)"].overall.n == len(rls)


def test_the_report_holds_the_studies_it_finds_and_only_those(tmp_path):
    df = pd.concat([breaking_rows(), level_rows(START, ["commit", "wait"], [0.6, 0.9]),
                    level_rows(REPLAN, [0.001, 0.01], [0.95, 0.9])], ignore_index=True)
    text = write_report(complete(df), tmp_path, "Breaking")[0].read_text()
    summary = text[text.index("## Summary"):text.index("## Run summary")]
    for study in ("Breaking balls", "Start policy", "Re-plan period"):
        assert study in summary
    assert "## Estimator model mismatch" not in text and "## Restitution" not in text and "Mismatch" not in summary
    headings = ("## Summary", "## Run summary", "## Breaking balls: success against the true shift",
                "## Start policy", "## Re-plan period", "## Appendix: success rate of every group")
    order = [text.index(h) for h in headings]
    assert order == sorted(order)
    assert "target ≥ 97 %" in text and "McNemar" in text
    assert (tmp_path / "breaking_shift.png").is_file() and (tmp_path / "replan_period.png").is_file()


def test_a_field_zipped_with_the_level_does_not_break_the_pairing():
    """The re-plan period's frame rate varies with it (one zipped grid key): the pairs are the same throws at two
    periods, not none (the frame-rate column would split every pair if it were a key)."""
    df = level_rows(REPLAN, [0.001, 0.005], [0.9, 0.6])
    df["cond.vision.frame_rate_hz"] = np.where(df[REPLAN] == 0.001, 1000.0, 200.0)
    assert studies.moves_with(df, REPLAN, "cond.vision.frame_rate_hz")
    assert "cond.vision.frame_rate_hz" not in studies.pair_keys(df, REPLAN)
    study = studies.level_study(df, REPLAN)
    rls = df[df.estimator == "rls"]
    slow, fast = (rls[rls[REPLAN] == v].set_index("throw_id").hit for v in (0.005, 0.001))
    t = next(t for t in study.tests if t.stratum == {"estimator": "rls"})
    assert t.n == 150 and (t.b01, t.b10) == (int((slow & ~fast).sum()), int((~slow & fast).sum()))
    df["cond.other"] = np.arange(len(df)) % 2  # a field that varies within a level is a key
    assert not studies.moves_with(df, REPLAN, "cond.other")


def test_ht_rows_equal_to_hybrids_are_counted_column_for_column():
    df = breaking_rows(n=40)
    df["hit_point_moved"] = 0.01
    hybrid = df[df[MODE] == "hybrid"]
    ht = df.index[df[MODE] == "ht"]
    df.loc[ht, ["hit", "outcome", "peak_tau_ratio_j1"]] = hybrid[["hit", "outcome", "peak_tau_ratio_j1"]].to_numpy()
    others = [f"peak_tau_ratio_j{j}" for j in (2, 3, 4)]
    df.loc[ht, others] = hybrid[others].to_numpy()
    changed = df.index[(df[MODE] == "ht") & (df.variant == "septic") & (df.throw_id < 5)]
    df.loc[changed, "peak_tau_ratio_j2"] += 1e-12  # one float apart, the outcome the same
    same = {s.variant: s for s in studies.same_as_hybrid(df, "ht")}
    assert (same["quintic"].pairs, same["quintic"].identical, same["quintic"].same_outcome) == (80, 80, 80)
    assert (same["septic"].identical, same["septic"].same_outcome) == (80 - 2 * 5, 80)


def test_a_target_not_met_says_what_bounds_it():
    df = level_rows(START, ["commit", "wait"], [0.9, 0.8])
    target = studies.start_policy_study(df).target
    rls = df[df.estimator == "rls"]
    wait = rls[rls[START] == "wait"].hit.mean()
    assert not target.met and f"no policy can gain more than {100 * (1 - wait):.1f} pp" in target.text()


def test_the_zone_target_is_judged_only_in_a_report_of_the_papers_setup(tmp_path):
    """A report with the paper's table judges the main run against the strike-zone target; another (a study of
    faults) gives the rates without a verdict."""
    from batbot.core.reporting.report import PaperTable

    df = level_rows(START, ["commit"], [0.9])
    df["cross_in_zone"] = True
    plain = write_report(complete(df), tmp_path / "plain", "Faults")[0].read_text()
    zone = plain[plain.index("## Human-like throws in the strike zone"):]
    assert "Target" not in zone.split("\n## ")[0] and "(met)" not in plain and "(not met)" not in plain
    paper = write_report(complete(df), tmp_path / "paper", "Paper", paper_table=PaperTable([], []))[0].read_text()
    assert "(not met)" in paper[paper.index("## Summary"):paper.index("## Run summary")]
