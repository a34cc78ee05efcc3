"""The sweep report: both files written atomically, the HTML self-contained, the Markdown tables
well formed, and the figures it states (Wilson intervals) the ones the statistics give."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from batbot.core.reporting.report import PaperRow, write_report
from batbot.core.reporting.stats import success_table

REAL = Path("/tmp/explore/big/kal/results.parquet")  # a developer's sweep; absent on a fresh clone


def synthetic_results(n: int = 120, seed: int = 3) -> pd.DataFrame:
    """One quintic/kalman run shaped like a real results table (no swing ~5 %, NaN where a figure does not apply)."""
    rng = np.random.default_rng(seed)
    swung = rng.random(n) > 0.05
    hit = swung & (rng.random(n) > 0.02)
    contact = np.where(hit, 1.0, np.nan)
    frame = pd.DataFrame({
        "trial_id": [f"{i:016x}" for i in range(n)], "seed": 1, "config_hash": "920ffdf9dfcd",
        "throw_id": np.arange(n), "variant": "quintic", "estimator": "kalman",
        "status": np.where(swung, "ok", "no swing: out of the strike zone"), "hit": hit, "swung": swung,
        "timing_error": np.round(rng.normal(-0.02, 0.004, n), 3) * contact,
        "bat_speed_at_contact": rng.normal(1.1, 0.2, n) * contact,
        "peak_bat_speed": np.where(swung, rng.normal(6.7, 0.4, n), np.nan),
        "peak_tau_rate": rng.normal(7800, 1500, n), "rms_jerk_qd": np.where(swung, rng.normal(1900, 150, n), 0.0),
        "rms_tracking_error": np.where(swung, rng.normal(0.0123, 0.0005, n), 0.0),
        "min_bat_ball_gap": rng.normal(0.0, 0.002, n), "limit_violations": 0, "max_lateness": 0.0,
    })
    for j in range(1, 5):
        frame[f"peak_tau_ratio_j{j}"] = rng.uniform(0.1, 0.6, n)
    return frame


def paired_sweep(base: pd.DataFrame, seed: int = 5) -> pd.DataFrame:
    """base (quintic) plus a ruckig copy with perturbed figures, two conditions, throw descriptors."""
    rng = np.random.default_rng(seed)
    ruckig = base.copy()
    ruckig["variant"] = "ruckig"
    for col in ("rms_jerk_qd", "peak_tau_rate"):
        ruckig[col] = ruckig[col] * rng.normal(0.8, 0.03, len(ruckig))
    ruckig["peak_bat_speed"] = ruckig["peak_bat_speed"] + rng.normal(0, 0.05, len(ruckig))
    flip = rng.random(len(ruckig)) < 0.03
    ruckig.loc[flip, "hit"] = ~ruckig.loc[flip, "hit"]
    df = pd.concat([base, ruckig], ignore_index=True)
    n_throws = df["throw_id"].nunique()
    df["speed"] = df["throw_id"].map(dict(enumerate(rng.uniform(6.0, 8.0, n_throws))))
    df["spin"] = df["throw_id"].map(dict(enumerate(np.where(rng.random(n_throws) < 0.5, 0.0, 25.0))))
    df["cond.vision.latency_ms"] = np.where(df["throw_id"] % 2 == 0, 1.0, 3.0)
    df["condition"] = "vision.latency_ms=" + df["cond.vision.latency_ms"].map("{:g}".format)
    return df


@pytest.fixture(params=["real", "synthetic"])
def sweep(request) -> pd.DataFrame:
    if request.param == "real":
        if not REAL.is_file():
            pytest.skip(f"{REAL} is not here (a developer's sweep); the synthetic table stands in")
        return paired_sweep(pd.read_parquet(REAL))
    return paired_sweep(synthetic_results())


def small_png(path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(2, 1.5))
    ax.plot([0, 1], [0, 1])
    fig.savefig(path)
    plt.close(fig)
    return path


def check_markdown_tables(text: str) -> int:
    """Every table: pipes at both ends, a separator after the header, the same column count throughout."""
    lines = text.splitlines()
    tables = 0
    i = 0
    while i < len(lines):
        if lines[i].startswith("|"):
            block = []
            while i < len(lines) and lines[i].startswith("|"):
                block.append(lines[i])
                i += 1
            assert all(line.endswith("|") for line in block)
            assert re.fullmatch(r"\|(---\|)+", block[1]), block[1]
            widths = {len(re.split(r"(?<!\\)\|", line)) for line in block}
            assert len(widths) == 1, block
            assert len(block) >= 3  # header, separator, at least one row
            tables += 1
        i += 1
    return tables


def test_write_report_writes_both_files(sweep, tmp_path):
    figure = small_png(tmp_path / "fig11.png")
    paper = [PaperRow("success", "over 90 %", "95.5 %", "200 throws | seed 1")]
    md, page = write_report(sweep, tmp_path / "out", "Batting sweep", figures={"Fig. 11 torque": figure},
                            paper_rows=paper, notes=["synthetic ruckig copy"])
    assert md == tmp_path / "out" / "report.md" and page == tmp_path / "out" / "report.html"
    text, html = md.read_text(), page.read_text()

    # The Wilson interval of the first condition (and variant) as the statistics give it.
    first = success_table(sweep, ["condition", "variant", "estimator"]).iloc[0]
    assert f"[{100 * first.ci_lo:.1f}, {100 * first.ci_hi:.1f}]" in text
    assert f"{100 * first.rate:.1f} %" in text

    sections = ("## Run summary", "## Success rate", "## Paired comparison: ruckig vs quintic",
                "### ruckig vs quintic, by throw speed", "### ruckig vs quintic, by spin (spin > 0)",
                "### ruckig vs quintic, by vision.latency_ms", "## Paper vs batbot", "## Figures", "## Notes")
    for section in sections:
        assert section in text
    assert "80 % power" in text
    assert "200 throws \\| seed 1" in text  # a pipe inside a cell is escaped
    assert check_markdown_tables(text) >= 6

    assert html.count('<img src="data:image/png;base64,') == 2  # the success chart and Fig. 11
    assert not re.search(r"<link|<script|href=(?!\"#)|src=\"(?!data:)|url\(", html)  # no external assets
    ids = set(re.findall(r' id="([^"]+)"', html))
    links = re.findall(r'href="#([^"]+)"', html)
    assert links and set(links) <= ids  # the summary's links land on headings of the page
    assert (tmp_path / "out" / "success_rate.png").is_file()
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["report.html", "report.md", "success_rate.png"]


def test_report_is_deterministic(tmp_path):
    df = paired_sweep(synthetic_results())
    md1, html1 = write_report(df, tmp_path / "a", "Same")
    md2, html2 = write_report(df, tmp_path / "b", "Same")
    assert md1.read_bytes() == md2.read_bytes()
    assert html1.read_bytes() == html2.read_bytes()


def test_single_variant_report_and_missing_figure(tmp_path):
    df = synthetic_results(60)
    md, page = write_report(df, tmp_path, "One variant", figures={"gone": tmp_path / "nope.png"})
    text = md.read_text()
    assert "Paired comparison" not in text  # one variant: nothing to pair, no empty section
    assert "figure file missing" in text
    assert "## Paper vs batbot" not in text
    assert page.read_text().count("data:image/png;base64,") == 1


@pytest.mark.parametrize("how", ["column", "attrs"])
def test_mixed_batbot_versions_are_flagged(tmp_path, how):
    df = synthetic_results(40)
    if how == "column":
        df["versions"] = np.where(df["throw_id"] < 20, '{"batbot": "0.1.0", "numpy": "2.4.6"}', '{"batbot": "0.2.0"}')
    else:
        df.attrs["versions"] = [{"batbot": "0.1.0"}, {"batbot": "0.2.0"}]
    text = write_report(df, tmp_path, "Mixed")[0].read_text()
    assert "mix batbot versions (0.1.0, 0.2.0)" in text
    single = synthetic_results(40)
    single.attrs["versions"] = {"batbot": "0.1.0", "scipy": "1.17.1"}
    text = write_report(single, tmp_path / "one", "One")[0].read_text()
    assert "batbot version: 0.1.0" in text and "Warning" not in text


def test_a_study_leads_with_its_question_and_its_levels_paired_on_the_throws(tmp_path):
    """The faults study's report: its own title and question first, then success across the frame-loss levels,
    each level against the first on the same throws (McNemar on the discordant throws), and no paired-variant
    section with one variant."""
    from batbot.core.reporting.stats import mcnemar_exact

    levels = []
    for k, loss in enumerate((0.0, 0.3)):
        part = synthetic_results(80, seed=11)
        if loss:
            part["hit"] = part["hit"] & (np.arange(80) % 5 != 0)  # every fifth throw lost at 30 % frame loss
        part["cond.vision.frame_drop_probability"] = loss
        part["condition"] = f"vision.frame_drop_probability={loss}"
        part["trial_id"] = [f"{k}{i:015x}" for i in range(80)]
        levels.append(part)
    df = pd.concat(levels, ignore_index=True)
    md, _ = write_report(df, tmp_path, "batbot: batting under sensor faults", question="How does it fall?",
                         levels="vision.frame_drop_probability")
    text = md.read_text()
    assert text.index("How does it fall?") < text.index("## Success against") < text.index("## Run summary")
    expected = mcnemar_exact(levels[0].hit.astype(float), levels[1].hit.astype(float))
    assert f"({expected['b01']}↑ {expected['b10']}↓)" in text and expected["b10"] > 0
    assert "Paired comparison" not in text


def test_condition_labels_name_only_what_varies(tmp_path):
    from batbot.core.experiments.sweep import SweepSpec, condition_label

    spec = SweepSpec(name="f", throws={"n": 1}, grid={"estimator.kind": ["rls", "kalman"],
                                                       "vision.outlier_probability": [0.01],
                                                       "planner.variant": ["quintic", "septic"]})
    label = condition_label({"estimator.kind": "rls", "vision.outlier_probability": 0.01,
                             "planner.variant": "septic"}, spec)
    assert label == "estimator.kind=rls"
    with pytest.raises(ValueError, match="report.levels"):
        SweepSpec(name="f", throws={"n": 1}, grid={"estimator.kind": ["rls"]}, report={"levels": "ball.mass"})


def test_the_report_counts_error_rows_by_kind_and_flags_rows_of_several_environments(tmp_path):
    df = synthetic_results(40)
    df["outcome"] = np.where(df.hit, "batted", "no_swing")
    df.loc[:2, "outcome"], df.loc[:2, "hit"] = "error", False
    df["error_kind"] = ""
    df.loc[:1, "error_kind"], df.loc[2, "error_kind"] = "transient", "physics"
    df["env_hash"] = np.where(df.throw_id < 30, "aaaaaaaaaaaa", "bbbbbbbbbbbb")
    text = write_report(df, tmp_path, "Errors")[0].read_text()
    assert "3 trial(s) ended in an error (2 transient, 1 physics;" in text
    assert "environments behind the rows: aaaaaaaaaaaa (30 rows), bbbbbbbbbbbb (10 rows)" in text
    assert "computed in 2 environments" in text
    one = df.assign(env_hash="aaaaaaaaaaaa")
    assert "computed in 2 environments" not in write_report(one, tmp_path / "one", "One")[0].read_text()
