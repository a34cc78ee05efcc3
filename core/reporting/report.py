"""The statistical report of a sweep (or several): its sections, and `write_report`, which writes the Markdown
and the self-contained HTML page atomically (the blocks and their rendering: reporting/render.py).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..atomic import write_atomic, write_text
from ..experiments.rows import CONDITION_PREFIX, condition_column, condition_columns
from . import batting, breaking, paper_setup, stats, studies, summary, timing_trials
from .render import (
    STRATUM_TITLES,
    Report,
    Unit,
    finite,
    fmt_ci_pct,
    fmt_effect,
    fmt_p,
    fmt_pct,
    fmt_value,
    render_html,
    render_markdown,
    unit_of,
)

SUCCESS_CHART = "success_rate.png"

# ---------------------------------------------------------------------------------------------- sections


def _listing(values: Sequence, limit: int = 8, sep: str = ", ") -> str:
    values = [str(v) for v in values]
    shown = sep.join(values[:limit])
    return shown + (f", … ({len(values) - limit} more)" if len(values) > limit else "")


def _version_sets(obj) -> list[dict | str]:
    """Every version record in obj: dicts of package versions, or bare version strings (lenient)."""
    if obj is None or (isinstance(obj, float) and math.isnan(obj)):
        return []
    if isinstance(obj, bytes):
        obj = obj.decode("utf-8", "replace")
    if isinstance(obj, str):
        try:
            parsed = json.loads(obj)
        except ValueError:
            return [obj.strip()] if obj.strip() else []
        return _version_sets(parsed) if not isinstance(parsed, str | int | float) else [str(parsed)]
    if isinstance(obj, dict):
        nested = [v for v in obj.values() if isinstance(v, dict | list | tuple)]
        return [s for v in nested for s in _version_sets(v)] if nested and "batbot" not in obj else [obj]
    if isinstance(obj, list | tuple | set | np.ndarray | pd.Series):
        return [s for v in obj for s in _version_sets(v)]
    return [str(obj)]


def batbot_versions(results: pd.DataFrame) -> tuple[list[str], dict[str, set[str]]]:
    """The distinct batbot versions recorded (a `versions` column or results.attrs["versions"]) and
    every package's distinct versions."""
    records, seen = [], set()
    if "versions" in results.columns:
        for value in results["versions"].dropna():
            key = value if _hashable(value) else repr(value)
            if key not in seen:
                seen.add(key)
                records += _version_sets(value)
    if "versions" in results.attrs:
        records += _version_sets(results.attrs["versions"])
    batbot, packages = set(), {}
    for rec in records:
        if isinstance(rec, dict):
            for name, ver in rec.items():
                packages.setdefault(str(name), set()).add(str(ver))
            if "batbot" in rec:
                batbot.add(str(rec["batbot"]))
        else:
            batbot.add(rec)
    return sorted(batbot), packages


def _hashable(value) -> bool:
    try:
        hash(value)
    except TypeError:
        return False
    return True


def _conditions(results: pd.DataFrame) -> list[str]:
    if "condition" in results.columns:
        return [str(c) for c in pd.unique(results["condition"].astype(str))]
    cond = condition_columns(results.columns)
    if cond:
        labels = results[cond].astype(str).agg(lambda r: ", ".join(f"{k}={v}" for k, v in r.items()), axis=1)
        return list(pd.unique(labels))
    return []


def section_summary(rep: Report, results: pd.DataFrame) -> None:
    """1. Run summary: trials, outcomes, conditions, variants, seeds, config hashes, versions."""
    rep.h(2, "Run summary")
    n = len(results)
    items = [f"trials: {n}"]
    if "outcome" in results:
        counts = results["outcome"].astype(str).value_counts()
        items = [f"trials: {n} (" + ", ".join(f"{k} {v}" for k, v in counts.items()) + ")"]
    errors = int((results["outcome"].astype(str) == "error").sum()) if "outcome" in results else 0
    conditions = _conditions(results)
    items.append(f"conditions: {len(conditions)} ({_listing(conditions, 6, '; ')})" if conditions else "conditions: 1")
    for col, name in (("variant", "variants"), ("estimator", "estimators")):
        if col in results:
            items.append(f"{name}: {_listing(pd.unique(results[col].astype(str)))}")
    if "throw_id" in results:
        items.append(f"throws: {results['throw_id'].nunique()}")
    if "seed" in results:
        seeds = sorted(pd.unique(results["seed"].dropna()))
        items.append(f"seeds: {len(seeds)} ({_listing(seeds)})")
    if "config_hash" in results:
        hashes = list(pd.unique(results["config_hash"].dropna().astype(str)))
        items.append(f"config hashes: {len(hashes)} ({_listing(hashes)})")
    batbot, packages = batbot_versions(results)
    items.append(f"batbot version: {', '.join(batbot)}" if batbot else "batbot version: not recorded")
    codes = code_sets(results)
    if codes:
        items.append("code behind the rows: " + "; ".join(f"commit {commit}, code hash {code} ({count} rows)"
                                                           for (commit, code), count in codes.items()))
    others = [f"{k} {'/'.join(sorted(v))}" for k, v in sorted(packages.items())
              if k not in ("batbot", "git_commit", "code_hash", "env_hash")]
    if others:
        items.append("packages: " + ", ".join(others))
    if "env_hash" in results:
        envs = results["env_hash"].astype(str).value_counts()
        items.append("environments behind the rows: " + ", ".join(f"{h} ({v} rows)" for h, v in envs.items()))
    rep.bullets(items)
    if len(batbot) > 1:
        rep.warn(f"these results mix batbot versions ({', '.join(batbot)}): differences between conditions may "
                 "come from the code, not the experiment.")
    if "env_hash" in results and results["env_hash"].nunique() > 1:
        rep.warn(f"these rows were computed in {results['env_hash'].nunique()} environments (CPU, BLAS kernel or "
                 "library versions: README \"Reliability\"): they agree within its stated tolerance, not bit for bit.")
    if len({code for _, code in codes}) > 1:
        rep.warn(f"these rows were computed by {len({c for _, c in codes})} versions of the code (code hashes "
                 "above): differences between conditions may come from the code, not the experiment.")
    if errors:
        kinds = results.loc[results["outcome"].astype(str) == "error", "error_kind"].astype(str).value_counts() \
            if "error_kind" in results else pd.Series(dtype=int)
        by_kind = ", ".join(f"{v} {k or 'unknown'}" for k, v in kinds.items())
        rep.warn(f"{errors} trial(s) ended in an error ({by_kind or 'kind not recorded'}; physics: the simulated "
                 "physics failed, the same on every run; transient: a lost worker or another failure of the run, "
                 "which the next run of the sweep computes again); they count as misses below.")


def code_sets(results: pd.DataFrame) -> dict[tuple[str, str], int]:
    """{(git commit, code hash): rows} of the code that computed the rows (core/provenance.py)."""
    if "code_hash" not in results or "git_commit" not in results:
        return {}
    keys = results[["git_commit", "code_hash"]].fillna("unknown").astype(str)
    return {(c, h): int(n) for (c, h), n in keys.value_counts(sort=False).sort_index().items()}


def _group_columns(results: pd.DataFrame) -> list[str]:
    return [c for c in ("condition", "variant", "estimator") if c in results.columns]


def success_chart(table: pd.DataFrame, by: list[str], path: Path) -> Path:
    """Horizontal bars of the success rate per group with Wilson 95 % error bars (matplotlib Agg), atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [" / ".join(str(row[c]) for c in by) or "all trials" for _, row in table.iterrows()]
    rate = table["rate"].to_numpy(float) * 100
    err = np.vstack([rate - table["ci_lo"].to_numpy(float) * 100, table["ci_hi"].to_numpy(float) * 100 - rate])
    colours, palette = None, {}
    if "variant" in table:
        palette = {v: f"C{i}" for i, v in enumerate(pd.unique(table["variant"]))}
        colours = [palette[v] for v in table["variant"]]
    fig, ax = plt.subplots(figsize=(8, 1.2 + 0.38 * len(table)))
    y = np.arange(len(table))[::-1]
    ax.barh(y, rate, xerr=np.nan_to_num(err), color=colours, capsize=3, height=0.7)
    ax.set_yticks(y, labels, fontsize=8)
    ax.set_xlim(0, 100)
    ax.set_xlabel("success rate (hits / trials), % — bars: Wilson 95 % interval")
    for yi, r in zip(y, rate, strict=True):
        if np.isfinite(r):
            ax.text(1, yi, f"{r:.1f} %", va="center", fontsize=7, color="white")
    ax.grid(axis="x", alpha=0.3)
    if len(palette) > 1:
        from matplotlib.patches import Patch

        ax.legend(handles=[Patch(color=c, label=v) for v, c in palette.items()], loc="lower left", fontsize=8)
    fig.tight_layout()
    try:
        return write_atomic(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110, metadata={"Software": None}))
    finally:
        plt.close(fig)


def section_success(rep: Report, results: pd.DataFrame, out_dir: Path, title: str = "Success rate") -> pd.DataFrame:
    """Success rate per condition, variant and estimator, with Wilson 95 % intervals, and its chart."""
    rep.h(2, title)
    by = _group_columns(results)
    table = stats.success_table(results, by)
    if table.empty:
        rep.p("No trials.")
        return table
    # Variants side by side within a condition; each key in its order of first appearance (the sweep's order).
    order = [c for c in ("condition", "estimator", "variant") if c in by]
    if order:
        ranks = pd.DataFrame({c: table[c].map({v: i for i, v in enumerate(pd.unique(table[c]))}) for c in order})
        table = table.loc[ranks.sort_values(order, kind="stable").index].reset_index(drop=True)
    rep.p(SUCCESS_DEFINITION)
    rows = [[*(str(r[c]) for c in by), r["n"], r["hits"], fmt_pct(r["rate"]), fmt_ci_pct(r["ci_lo"], r["ci_hi"]),
             r["swung"], fmt_pct(r["rate_swung"])] for _, r in table.iterrows()]
    rep.table([c.capitalize() for c in by] + ["Trials", "Batted", "Success", "95 % CI (%)", "Swung", "Batted / swung"],
              rows)
    chart = success_chart(table, by, out_dir / SUCCESS_CHART)
    rep.image(chart, "Success rate per group, with Wilson 95 % intervals")
    return table


SUCCESS_DEFINITION = ("Success = batted balls / trials: contact during the swing near the planned impact, with a "
                      "positive normal impulse, from a swinging bat, on the bat's usable length, the ball leaving into "
                      "the fair wedge (core/experiments/outcome.py); a throw not swung at, a graze, a foul, a contact "
                      "off the bat, a swing toward a point it could not reach or a touch of a near-parked bat counts "
                      "as a failure. Interval: Wilson score, 95 %.")


def section_main_success(rep: Report, main: pd.DataFrame, n_groups: int) -> None:
    """The success of the main run's paper swing per estimator and generator (the long per-group table is in
    the appendix)."""
    rep.h(2, "Success rate")
    by = [c for c in ("estimator", "variant") if c in main.columns]
    table = stats.success_table(main, by)
    rep.p(SUCCESS_DEFINITION + f" The main run's paper swing here; every one of the {n_groups} groups in the "
          "appendix (Success rate of every group).")
    rep.table([c.capitalize() for c in by] + ["Trials", "Batted", "Success", "95 % CI (%)", "Swung",
                                              "Batted / swung"],
              [[*(str(r[c]) for c in by), r["n"], r["hits"], fmt_pct(r["rate"]), fmt_ci_pct(r["ci_lo"], r["ci_hi"]),
                r["swung"], fmt_pct(r["rate_swung"])] for _, r in table.iterrows()])


def _detectable_cell(r: pd.Series, unit: Unit, binary: bool) -> str:
    """The detectable difference, or why there is none."""
    if not r["n_pairs"]:
        return "—"
    if binary:
        if finite(r["detectable"]):
            return f"{fmt_value(r['detectable'], unit)} pp"
        return f"none ({int(r['b01'] + r['b10'])} discordant)" if finite(r["b01"]) else "—"
    if finite(r["sd_diff"]) and r["sd_diff"] == 0:
        return "— (every difference equal)"
    suffix = f" {unit.unit}" if unit.unit else ""
    return f"{fmt_value(r['detectable'], unit)}{suffix}" if finite(r["detectable"]) else "—"


def _comparison_row(r: pd.Series) -> list[str]:
    """One formatted row of a compare_variants table (without the stratum)."""
    unit = unit_of(r["metric"])
    binary = r["metric"] in stats.BINARY_METRICS
    if binary:
        diff_unit, value_unit, label = " pp", " %", unit.label
        extra = f" ({int(r['b01'])}↑ {int(r['b10'])}↓)" if finite(r["b01"]) else ""
        effect = fmt_effect(r["effect"], "OR")
    else:
        diff_unit, value_unit, extra = (f" {unit.unit}" if unit.unit else ""), "", ""
        label = unit.label + (f" ({unit.unit})" if unit.unit else "")
        effect = fmt_effect(r["effect"], "r")
    ci = f" [{fmt_value(r['ci_lo'], unit)}, {fmt_value(r['ci_hi'], unit)}]" if finite(r["ci_lo"]) else ""
    diff = f"{fmt_value(r['diff'], unit)}{diff_unit if finite(r['diff']) else ''}{ci}{extra}"
    value_a, value_b = (fmt_value(r[k], unit) + (value_unit if finite(r[k]) else "") for k in ("value_a", "value_b"))
    return [label, str(int(r["n_pairs"])), value_a, value_b, diff, fmt_p(r["p_value"]), fmt_p(r["p_holm"]), effect,
            _detectable_cell(r, unit, binary)]


def _comparison_rows(table: pd.DataFrame, with_stratum: bool) -> list[list[str]]:
    return [([str(r["stratum"])] if with_stratum else []) + _comparison_row(r) for _, r in table.iterrows()]


def _strata_columns(results: pd.DataFrame) -> list[str]:
    """The strata of a comparison: estimator, throw speed, spin, and every swept field that varies, except the
    compared factor itself (planner.variant) and a field that repeats a stratum already there (estimator.kind)."""
    cols = []
    if "estimator" in results and results["estimator"].nunique() > 1:
        cols.append("estimator")
    if "speed" in results and pd.to_numeric(results["speed"], errors="coerce").notna().any():
        cols.append("speed_bin")
    if "spin" in results and pd.to_numeric(results["spin"], errors="coerce").notna().any():
        cols.append("spin_class")
    repeats = {condition_column("planner.variant"), condition_column("estimator.kind")}
    cols += [c for c in condition_columns(results.columns)
             if c not in repeats and results[c].astype(str).nunique() > 1]
    return cols


def comparison_pairs(results: pd.DataFrame) -> list[tuple[str, str]]:
    """(a, b) for every pair of the variants in the results, in the order they first appear (the sweep's: the
    paper's quintic first); none when fewer than two variants are present."""
    present = list(pd.unique(results["variant"].astype(str))) if "variant" in results else []
    return [(a, b) for i, a in enumerate(present) for b in present[i + 1:]]


def section_comparison(rep: Report, results: pd.DataFrame, a: str, b: str) -> None:
    """Paired comparison of two variants, overall and per stratum, each p-value with its power."""
    rep.h(2, f"Paired comparison: {b} vs {a}")
    rep.p(f"Both variants saw the same throws, seeds and noise, and aim at the same terminal state, so each throw is a "
          f"pair. Success: exact McNemar test on the discordant pairs (↑ = {b} batted where {a} did not, ↓ = the "
          f"reverse), difference in success rates with Newcombe's paired score interval, effect = odds ratio ↑/↓. "
          f"Other figures: Wilcoxon signed-rank test on pairs where both variants swung (and, for contact figures, "
          f"both made contact), median paired difference ({b} − {a}) with a paired bootstrap 95 % interval, effect = "
          "matched-pairs rank-biserial r (±1: every pair moves the same way). Holm's p-value adjusts for the metrics "
          "of one table.")
    rep.p("A p-value above 0.05 does not show that the variants are the same: the last column gives the "
          "difference this sample would detect with 80 % power at α = 0.05 (McNemar: normal approximation from the "
          "number of pairs and the discordance rate; Wilcoxon: paired t power on n·3/π pairs, the Wilcoxon's "
          "efficiency for normal differences), so a true difference smaller than that could easily go unseen.")
    stratum_cols = _strata_columns(results)
    frame = stats.with_strata(results[results["variant"].astype(str).isin([a, b])])
    try:
        overall = stats.compare_variants(frame, a=a, b=b)
    except ValueError as exc:
        rep.warn(f"the variants could not be paired: {exc}")
        return
    header = ["Metric", "Pairs", a, b, f"{b} − {a} [95 % CI]", "p", "p (Holm)", "Effect", "Detectable (80 %)"]
    rep.table(header, _comparison_rows(overall, with_stratum=False))
    for col in stratum_cols:
        table = stats.compare_variants(frame, a=a, b=b, strata=col)
        if table.empty:
            continue
        title = STRATUM_TITLES.get(col, "by " + col.removeprefix(CONDITION_PREFIX))
        rep.h(3, f"{b} vs {a}, {title[0].lower()}{title[1:]}")
        rep.table(["Stratum", *header], _comparison_rows(table, with_stratum=True))


@dataclass(frozen=True)
class PaperRow:
    """One line of "Paper vs batbot": a quantity, the paper's figure, batbot's, and a note."""

    quantity: str
    paper: str
    batbot: str
    note: str = ""


@dataclass(frozen=True)
class PaperQuantity:
    """One paper quantity: the paper's figure, batbot's in each main condition (PaperTable.columns), a note."""

    quantity: str
    paper: str
    values: tuple[str, ...]
    note: str = ""
    bound: str = "trials"  # what sets the values: the trials' rows, or (section 4) a limit of the swing or a cut-off


@dataclass(frozen=True)
class PaperTable:
    """The one "Paper vs batbot" table: a row per paper quantity, a column per main condition."""

    columns: tuple[str, ...]
    rows: tuple[PaperQuantity, ...]


def section_paper(rep: Report, paper_rows: list[PaperRow], table: PaperTable | None = None) -> None:
    """Paper vs batbot: the one table per paper quantity (or, without it, the rows as given)."""
    rep.h(2, "Paper vs batbot")
    if table is not None:
        rep.p("The paper's numbers beside batbot's, one row per quantity, one column per main condition (the paper's "
              "swing of the main run). \"Bounded by\" says what sets each number: the trials, a limit of the swing, "
              "or, marked †, a cut-off of the analysis (a cap, a window or an allowance it chose), which makes the "
              "number a bound on the swing's own value rather than a measurement of it. Every condition's figures: "
              "appendix (Paper vs batbot, every condition).")
        rep.table(["Quantity", "Paper", *(f"batbot: {c}" for c in table.columns), "Bounded by", "Note"],
                  [[_cell(r.quantity), _cell(r.paper), *(_cell(v) for v in r.values), _cell(r.bound), _cell(r.note)]
                   for r in table.rows])
        return
    _paper_rows_table(rep, paper_rows)


def _paper_rows_table(rep: Report, paper_rows: list[PaperRow]) -> None:
    rows = [[_cell(r.quantity), _cell(r.paper), _cell(r.batbot), _cell(r.note)] for r in paper_rows]
    rep.table(["Quantity", "Paper", "batbot", "Note"], rows)


def _cell(value) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


# ---------------------------------------------------------------------------------------------- entry point


def write_report(results: pd.DataFrame, out_dir: Path, title: str, figures: dict[str, Path] | None = None,
                 paper_rows: list[PaperRow] | None = None, notes: list[str] | None = None, *,
                 question: str | None = None, levels: str | None = None,
                 comparisons: list[tuple[str, str]] | None = None,
                 paired: pd.DataFrame | None = None, paper_table: PaperTable | None = None,
                 runs: list[summary.RunInfo] | None = None, section4: list[str] | None = None) -> tuple[Path, Path]:
    """Write out_dir/report.md and a self-contained out_dir/report.html (plus its figures).

    Sections, in order: the summary (each study the rows hold, its question, its one-line answer and the section
    that shows it: reporting/summary.py); the study's `question`; with `levels` (a swept field), success across
    its levels paired on the same throws; the run summary (with the code behind the rows); "Paper vs batbot"
    (`paper_table`, one row per quantity, or `paper_rows` as given); the main run's success (the rows `paired`,
    default all); the studies found by their grid columns (breaking balls, start policy, re-plan period, model
    mismatch: reporting/breaking.py), the paper's swing in the strike zone, the side studies (bat speed against
    torque, restitution, another configuration of `runs` on the same throws); the paired comparison of each pair in
    `comparisons` (default: every pair of the variants present) overall and by stratum; the outcomes, the bat and
    ball at contact, the no-swing reasons, the strike zone's share of the throws, the Ruckig bound scale
    (reporting/batting.py); the `figures` (caption -> PNG path); the `notes`; and the appendix: the success of
    every group with its chart, and with a `paper_table` the `paper_rows` of every condition (collapsed). Every
    file is written atomically. Returns (markdown path, html path).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paired = results if paired is None else paired
    pairs = comparison_pairs(paired) if comparisons is None else comparisons
    found = summary.collect(results, paired, pairs, runs or [], levels,
                            judged=paper_table is not None or bool(paper_rows), section4=section4)
    rep = Report()
    rep.h(1, title)
    summary.section_summary(rep, found)
    if question:
        rep.p(question)
    if levels:
        batting.section_levels(rep, results, levels)
    section_summary(rep, results)
    if paper_table is not None or paper_rows:
        section_paper(rep, paper_rows or [], paper_table)
    main = paper_setup.main_frame(paired, every_variant=True)
    if len(main):
        section_main_success(rep, main, len(stats.success_table(results, _group_columns(results))))
    if found.breaking is not None:
        breaking.section_breaking(rep, found.breaking, out_dir)
    if found.zone:
        breaking.section_zone(rep, found.zone, found.judged)
    if found.start is not None:
        breaking.section_levels(rep, found.start, breaking.START_TITLE,
                                "Success per swing-start policy on the same throws, each policy against "
                                f"{found.start.tests[0].a if found.start.tests else 'the first'} (exact McNemar). "
                                f"Target (issue 39, batbot's own): a gain of ≥ {100 * studies.START_GAIN_TARGET:g} "
                                "points with RLS.")
    if found.replan is not None:
        path = breaking.section_levels(rep, found.replan, breaking.REPLAN_TITLE,
                                       "Success against the period of the HT re-planning (s), each period against "
                                       "the shortest on the same throws (exact McNemar).", out_dir)
        rep.image(path, "Success against the re-plan period, with Wilson 95 % intervals")
    if found.mismatch is not None:
        breaking.section_levels(rep, found.mismatch, breaking.MISMATCH_TITLE,
                                "The estimator's model of drag, lift and mass off by the given fraction (spin "
                                "unknown to it), against the exact model on the same throws (exact McNemar).")
    if found.timing:
        timing_trials.section(rep, found.timing, out_dir)
    batting.section_pareto(rep, results, out_dir)
    if found.restitution:
        summary.section_restitution(rep, found.restitution)
    for config in found.configs:
        summary.section_config(rep, config)
    for a, b in pairs:
        section_comparison(rep, paired, a, b)
    batting.section_outcomes(rep, results)
    batting.section_contact(rep, results, out_dir)
    batting.section_no_swing(rep, results)
    batting.section_zone(rep, results)
    batting.section_bound_scale(rep, results)
    if figures:
        rep.h(2, "Figures")
        for name, path in figures.items():
            rep.image(Path(path), name)
    if notes:
        rep.h(2, "Notes")
        rep.bullets(notes)
    section_success(rep, results, out_dir, title="Appendix: success rate of every group")
    if paper_table is not None and paper_rows:
        inner = Report()
        inner.h(2, "Appendix: paper vs batbot, every condition")
        _paper_rows_table(inner, paper_rows)
        rep.collapsed(f"Paper vs batbot, every condition ({len(paper_rows)} rows)", inner)
    md = write_text(out_dir / "report.md", render_markdown(rep, out_dir))
    page = write_text(out_dir / "report.html", render_html(rep, title))
    return md, page
