"""The statistical report of a sweep: Markdown and a self-contained HTML page, written atomically.

The report is built once as a list of blocks (headings, paragraphs, tables, images, lists) and
rendered twice, so the Markdown and the HTML always say the same thing. The HTML embeds every PNG
as base64 and carries its own small stylesheet: one file to mail or archive. Nothing in it depends
on the clock, so the same results give the same bytes.
"""

from __future__ import annotations

import base64
import html
import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from batbot.core import report_batting as batting
from batbot.core import stats
from batbot.core.atomic import write_atomic, write_text

SUCCESS_CHART = "success_rate.png"


# ---------------------------------------------------------------------------------------------- number formats


@dataclass(frozen=True)
class Unit:
    """How a metric is shown: label, unit shown, factor from SI, decimals."""

    label: str
    unit: str
    scale: float = 1.0
    digits: int = 2


UNITS = {
    "hit": Unit("success (batted)", "%", 100.0, 1),
    "swung": Unit("swing rate", "%", 100.0, 1),
    "peak_tau_ratio": Unit("peak |τ|/τ_max (max over joints)", "", 1.0, 3),
    "peak_tau_rate": Unit("peak torque rate before contact", "N m/s", 1.0, 0),
    "rms_jerk_qd": Unit("RMS joint jerk", "rad/s³", 1.0, 0),
    "rms_tracking_error": Unit("RMS tracking error", "mrad", 1e3, 2),
    "timing_error": Unit("timing error (contact − planned)", "ms", 1e3, 1),
    "swing_start_delay": Unit("swing start after first detection", "ms", 1e3, 1),
    "bat_speed_at_contact": Unit("bat speed at contact", "m/s", 1.0, 2),
    "peak_bat_speed": Unit("peak bat speed", "m/s", 1.0, 2),
    "bat_normal_speed": Unit("bat speed along the contact normal", "m/s", 1.0, 2),
    "exit_speed": Unit("exit speed", "m/s", 1.0, 2),
    "normal_impulse": Unit("normal impulse", "N s", 1.0, 3),
    "contact_cor": Unit("restitution measured at contact", "", 1.0, 3),
    "torque_rate_jump_start": Unit("torque-rate jump at swing start", "N m/s", 1.0, 0),
    "torque_rate_jump_impact": Unit("torque-rate jump at impact", "N m/s", 1.0, 0),
    "bound_scale": Unit("Ruckig bound scale", "", 1.0, 3),
    "hit_point_moved": Unit("hitting point moved", "mm", 1e3, 1),
    "min_bat_ball_gap": Unit("min bat–ball gap", "mm", 1e3, 1),
    "max_lateness": Unit("max lateness", "ms", 1e3, 2),
}

STRATUM_TITLES = {"estimator": "by estimator", "speed_bin": "by throw speed", "spin_class": "by spin (spin > 0)"}


def unit_of(metric: str) -> Unit:
    """The display unit of a metric; unknown metrics keep their SI values with 4 significant digits."""
    if metric.startswith("peak_tau_ratio_"):
        return Unit(f"peak |τ|/τ_max {metric.removeprefix('peak_tau_ratio_').upper()}", "", 1.0, 3)
    return UNITS.get(metric, Unit(metric, "", 1.0, -1))


def _finite(value) -> bool:
    try:
        return value is not None and math.isfinite(float(value))
    except (TypeError, ValueError):
        return False


def fmt_value(value, unit: Unit) -> str:
    """A metric value in its display unit (no unit suffix); "—" when missing."""
    if not _finite(value):
        return "—"
    v = float(value) * unit.scale
    if unit.digits < 0:
        return f"{v:.4g}"
    return f"{v:,.{unit.digits}f}" if abs(v) >= 10_000 else f"{v:.{unit.digits}f}"


def fmt_pct(fraction, digits: int = 1) -> str:
    """0.955 -> "95.5 %"."""
    return "—" if not _finite(fraction) else f"{100 * float(fraction):.{digits}f} %"


def fmt_ci_pct(lo, hi) -> str:
    """Wilson interval as percent: "[91.7, 97.6]"."""
    if not (_finite(lo) and _finite(hi)):
        return "—"
    return f"[{100 * lo:.1f}, {100 * hi:.1f}]"


def fmt_p(p) -> str:
    """p-value: three decimals, "<0.001" below."""
    if not _finite(p):
        return "—"
    return "<0.001" if p < 0.001 else f"{p:.3f}"


def fmt_effect(value, name: str) -> str:
    """Odds ratio or rank-biserial r."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "—"
    if math.isinf(value):
        return f"{name} ∞"
    return f"{name} {value:.2f}"


# ---------------------------------------------------------------------------------------------- blocks


@dataclass
class Table:
    header: list[str]
    rows: list[list[str]]


@dataclass
class Image:
    path: Path
    caption: str


@dataclass
class Report:
    """An ordered list of blocks: ("h1"|"h2"|"h3"|"p"|"warn", text), Table, Image, list[str] (bullets)."""

    blocks: list = field(default_factory=list)

    def h(self, level: int, text: str) -> None:
        self.blocks.append((f"h{level}", text))

    def p(self, text: str) -> None:
        self.blocks.append(("p", text))

    def warn(self, text: str) -> None:
        self.blocks.append(("warn", text))

    def table(self, header: Sequence[str], rows: Sequence[Sequence[str]]) -> None:
        self.blocks.append(Table(list(header), [[str(c) for c in r] for r in rows]))

    def image(self, path: Path, caption: str) -> None:
        self.blocks.append(Image(Path(path), caption))

    def bullets(self, items: Sequence[str]) -> None:
        self.blocks.append([str(i) for i in items])


def _md_cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def render_markdown(report: Report, out_dir: Path) -> str:
    """Markdown (GitHub flavour); images by path relative to the report."""
    parts = []
    for block in report.blocks:
        if isinstance(block, Table):
            lines = ["| " + " | ".join(_md_cell(h) for h in block.header) + " |",
                     "|" + "|".join("---" for _ in block.header) + "|"]
            lines += ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in block.rows]
            parts.append("\n".join(lines))
        elif isinstance(block, Image):
            if block.path.is_file():
                parts.append(f"![{block.caption}]({_relative(block.path, out_dir)})\n\n*{block.caption}*")
            else:
                parts.append(f"*{block.caption}: figure file missing ({block.path})*")
        elif isinstance(block, list):
            parts.append("\n".join(f"- {item}" for item in block))
        else:
            kind, text = block
            if kind.startswith("h"):
                parts.append("#" * int(kind[1]) + " " + text)
            elif kind == "warn":
                parts.append(f"> **Warning:** {text}")
            else:
                parts.append(text)
    return "\n\n".join(parts) + "\n"


def _relative(path: Path, out_dir: Path) -> str:
    try:
        return Path(os.path.relpath(path.resolve(), out_dir.resolve())).as_posix()
    except ValueError:  # another drive on Windows
        return path.resolve().as_posix()


CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",sans-serif;max-width:72em;margin:2em auto;padding:0 1em;
color:#222;line-height:1.45}
h1{border-bottom:2px solid #ccc;padding-bottom:.2em}h2{margin-top:1.8em;border-bottom:1px solid #ddd}
table{border-collapse:collapse;margin:.8em 0;font-size:.92em}
th,td{border:1px solid #ccc;padding:.25em .6em;text-align:right}th{background:#f2f2f2}
td:first-child,th:first-child{text-align:left}tr:nth-child(even) td{background:#fafafa}
figure{margin:1em 0}figure img{max-width:100%;border:1px solid #eee}figcaption{font-style:italic;color:#555}
.warn{background:#fff4e5;border-left:4px solid #f0a020;padding:.5em .8em}
"""


def render_html(report: Report, title: str) -> str:
    """One self-contained page: inline CSS, PNGs as base64 data URIs."""
    esc = html.escape
    body = []
    for block in report.blocks:
        if isinstance(block, Table):
            head = "".join(f"<th>{esc(h)}</th>" for h in block.header)
            rows = "".join("<tr>" + "".join(f"<td>{esc(c)}</td>" for c in r) + "</tr>" for r in block.rows)
            body.append(f"<table><thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>")
        elif isinstance(block, Image):
            if block.path.is_file():
                data = base64.b64encode(block.path.read_bytes()).decode("ascii")
                body.append(f'<figure><img src="data:image/png;base64,{data}" alt="{esc(block.caption)}">'
                            f"<figcaption>{esc(block.caption)}</figcaption></figure>")
            else:
                body.append(f"<p><em>{esc(block.caption)}: figure file missing ({esc(str(block.path))})</em></p>")
        elif isinstance(block, list):
            body.append("<ul>" + "".join(f"<li>{esc(i)}</li>" for i in block) + "</ul>")
        else:
            kind, text = block
            if kind.startswith("h"):
                body.append(f"<{kind}>{esc(text)}</{kind}>")
            elif kind == "warn":
                body.append(f'<p class="warn"><strong>Warning:</strong> {esc(text)}</p>')
            else:
                body.append(f"<p>{esc(text)}</p>")
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{esc(title)}</title><style>{CSS}</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n")


# ---------------------------------------------------------------------------------------------- atomic writes


def write_text_atomic(path: Path, text: str) -> Path:
    """UTF-8 text, atomically."""
    return write_text(path, text)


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
    cond = [c for c in results.columns if c.startswith("cond.")]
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
              if k not in ("batbot", "git_commit", "code_hash")]
    if others:
        items.append("packages: " + ", ".join(others))
    rep.bullets(items)
    if len(batbot) > 1:
        rep.warn(f"these results mix batbot versions ({', '.join(batbot)}): differences between conditions may "
                 "come from the code, not the experiment.")
    if len({code for _, code in codes}) > 1:
        rep.warn(f"these rows were computed by {len({c for _, c in codes})} versions of the code (code hashes "
                 "above): differences between conditions may come from the code, not the experiment.")
    if errors:
        rep.warn(f"{errors} trial(s) ended in an error; they count as misses below.")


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


def section_success(rep: Report, results: pd.DataFrame, out_dir: Path) -> pd.DataFrame:
    """2. Success rate per condition, variant and estimator, with Wilson 95 % intervals, and its chart."""
    rep.h(2, "Success rate")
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
    rep.p("Success = batted balls / trials: contact during the swing near the planned impact, with a positive normal "
          "impulse, from a swinging bat, the ball leaving into the fair wedge (core/outcome.py); a throw not swung at, "
          "a graze, a foul or a touch of a near-parked bat counts as a failure. Interval: Wilson score, 95 %.")
    rows = [[*(str(r[c]) for c in by), r["n"], r["hits"], fmt_pct(r["rate"]), fmt_ci_pct(r["ci_lo"], r["ci_hi"]),
             r["swung"], fmt_pct(r["rate_swung"])] for _, r in table.iterrows()]
    rep.table([c.capitalize() for c in by] + ["Trials", "Batted", "Success", "95 % CI (%)", "Swung", "Batted / swung"],
              rows)
    chart = success_chart(table, by, out_dir / SUCCESS_CHART)
    rep.image(chart, "Success rate per group, with Wilson 95 % intervals")
    return table


def _detectable_cell(r: pd.Series, unit: Unit, binary: bool) -> str:
    """The detectable difference, or why there is none."""
    if not r["n_pairs"]:
        return "—"
    if binary:
        if _finite(r["detectable"]):
            return f"{fmt_value(r['detectable'], unit)} pp"
        return f"none ({int(r['b01'] + r['b10'])} discordant)" if _finite(r["b01"]) else "—"
    if _finite(r["sd_diff"]) and r["sd_diff"] == 0:
        return "— (every difference equal)"
    suffix = f" {unit.unit}" if unit.unit else ""
    return f"{fmt_value(r['detectable'], unit)}{suffix}" if _finite(r["detectable"]) else "—"


def _comparison_row(r: pd.Series) -> list[str]:
    """One formatted row of a compare_variants table (without the stratum)."""
    unit = unit_of(r["metric"])
    binary = r["test"].startswith("McNemar")
    if binary:
        diff_unit, value_unit, label = " pp", " %", unit.label
        extra = f" ({int(r['b01'])}↑ {int(r['b10'])}↓)" if _finite(r["b01"]) else ""
        effect = fmt_effect(r["effect"], "OR")
    else:
        diff_unit, value_unit, extra = (f" {unit.unit}" if unit.unit else ""), "", ""
        label = unit.label + (f" ({unit.unit})" if unit.unit else "")
        effect = fmt_effect(r["effect"], "r")
    ci = f" [{fmt_value(r['ci_lo'], unit)}, {fmt_value(r['ci_hi'], unit)}]" if _finite(r["ci_lo"]) else ""
    diff = f"{fmt_value(r['diff'], unit)}{diff_unit if _finite(r['diff']) else ''}{ci}{extra}"
    value_a, value_b = (fmt_value(r[k], unit) + (value_unit if _finite(r[k]) else "") for k in ("value_a", "value_b"))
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
    repeats = {"cond.planner.variant", "cond.estimator.kind"}
    cols += [c for c in results.columns
             if c.startswith("cond.") and c not in repeats and results[c].astype(str).nunique() > 1]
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
        title = STRATUM_TITLES.get(col, "by " + col.removeprefix("cond."))
        rep.h(3, f"{b} vs {a}, {title[0].lower()}{title[1:]}")
        rep.table(["Stratum", *header], _comparison_rows(table, with_stratum=True))


def section_paper(rep: Report, paper_rows: list[dict]) -> None:
    """4. Paper vs batbot."""
    rep.h(2, "Paper vs batbot")
    rows = [[_cell(r.get("quantity")), _cell(r.get("paper")), _cell(r.get("batbot")), _cell(r.get("note"))]
            for r in paper_rows]
    rep.table(["Quantity", "Paper", "batbot", "Note"], rows)


def _cell(value) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


# ---------------------------------------------------------------------------------------------- entry point


def write_report(results: pd.DataFrame, out_dir: Path, title: str, figures: dict[str, Path] | None = None,
                 paper_rows: list[dict] | None = None, notes: list[str] | None = None, *,
                 question: str | None = None, levels: str | None = None,
                 comparisons: list[tuple[str, str]] | None = None,
                 paired: pd.DataFrame | None = None) -> tuple[Path, Path]:
    """Write out_dir/report.md and a self-contained out_dir/report.html (plus its figures).

    Sections: the study's `question`; with `levels` (a swept field), success across its levels paired on the
    same throws; run summary (with the code behind the rows); success rate per condition/variant/estimator
    with Wilson intervals and a chart; the outcomes, the bat and ball at contact (with the exit and timing
    figures), the no-swing reasons and the strike zone's share of the throws (core/report_batting.py); the
    Ruckig bound scale; bat speed against torque use over a swept bat speed; the paired comparison of each pair
    in `comparisons` (default: every pair of the variants present; none with one variant) overall and by
    stratum, on the rows `paired` (default: all of them); "Paper vs batbot"
    from `paper_rows` (dicts with quantity, paper, batbot, note); the `figures` (caption -> PNG path); the
    `notes`. Every file is written atomically. Returns (markdown path, html path).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rep = Report()
    rep.h(1, title)
    if question:
        rep.p(question)
    if levels:
        batting.section_levels(rep, results, levels)
    section_summary(rep, results)
    section_success(rep, results, out_dir)
    batting.section_outcomes(rep, results)
    batting.section_contact(rep, results, out_dir)
    batting.section_no_swing(rep, results)
    batting.section_zone(rep, results)
    batting.section_bound_scale(rep, results)
    batting.section_pareto(rep, results, out_dir)
    paired = results if paired is None else paired
    for a, b in comparison_pairs(paired) if comparisons is None else comparisons:
        section_comparison(rep, paired, a, b)
    if paper_rows:
        section_paper(rep, paper_rows)
    if figures:
        rep.h(2, "Figures")
        for name, path in figures.items():
            rep.image(Path(path), name)
    if notes:
        rep.h(2, "Notes")
        rep.bullets(notes)
    md = write_text_atomic(out_dir / "report.md", render_markdown(rep, out_dir))
    page = write_text_atomic(out_dir / "report.html", render_html(rep, title))
    return md, page
