"""`batbot report`: the statistical report of a run, with the paper's numbers beside batbot's.

Inputs: a run folder (`batbot sweep` or `batbot simulate`: results.parquet), optionally a run with
full logs for the paper's figures (Figs. 7, 8, 9, 11, and Fig. 10's strobe), the estimator evaluation
(`batbot estimate`) and the section-4 analyses (`batbot analyze`: comparison.json).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd

from ..atomic import write_atomic
from ..errors import InputError
from ..experiments.analyses.run import COMPARISON_FILE, ComparisonRow, read_comparison
from . import studies
from .report import PaperQuantity, PaperRow, PaperTable
from .summary import RunInfo
from .timing_trials import TrialTiming, trial_timing


def load_results(run_dir: Path) -> pd.DataFrame:
    """results.parquet of a run, checked against the declared row schema (check_results); InputError if missing,
    not Parquet, of another schema or without rows. MEASURED columns the file lacks (results of older code, or a
    run whose every trial failed) come back all missing, so the report shows "—" for them."""
    import pyarrow.parquet as pq

    from ..experiments.rows import MEASURED

    path = Path(run_dir) / "results.parquet"
    if not path.is_file():
        raise InputError("RUN_DIR", f"{str(run_dir)!r} has no results.parquet (run batbot sweep or simulate)")
    try:
        parquet = pq.ParquetFile(path)
        check_results(str(path), parquet.schema_arrow, parquet.metadata.num_rows)
        frame = parquet.read().to_pandas()
    except InputError:
        raise
    except Exception as exc:  # noqa: BLE001 - a damaged file is bad input, whatever pyarrow raised
        text = " ".join(str(exc).split())[:200]  # one line: pyarrow's messages may span several
        raise InputError(str(path), f"not a readable Parquet file ({type(exc).__name__}: {text})") from None
    for column, (dtype, _, _) in MEASURED.items():
        if column not in frame:
            frame[column] = pd.Series(pd.NA if dtype in ("string", "boolean") else math.nan, index=frame.index,
                                      dtype="object" if dtype in ("string", "boolean") else "float64")
    meta = parquet.schema_arrow.metadata or {}
    if b"batbot" in meta:
        frame.attrs["versions"] = json.loads(meta[b"batbot"]).get("versions", {})
    return frame


def _allowed_types(dtype: str, required: bool) -> tuple[tuple, str]:
    """The arrow types a results column of row-schema `dtype` may have, as the writer produces them, and their
    description: pandas' strings are large_string; an integer column outside the identity and outcome reads back
    as float, and any column there as all-null, when an error row leaves it missing."""
    import pyarrow as pa

    t = pa.types
    allowed = {"string": ((t.is_string, t.is_large_string), "string"), "int64": ((t.is_integer,), "integer"),
               "float64": ((t.is_floating, t.is_integer), "number"), "bool": ((t.is_boolean,), "bool"),
               "boolean": ((t.is_boolean,), "bool")}[dtype]
    if required:
        return allowed
    tests, what = allowed
    widened = (t.is_floating,) if dtype == "int64" else ()
    return (*tests, *widened, t.is_null), what + (" (or float, NaN where a trial failed)" if widened else "")


def check_results(name: str, schema, rows: int) -> None:
    """A results table's arrow `schema` and row count against the row schema of core/experiments/rows.py (read
    here, not copied: columns added there are checked too). Every IDENTITY and OUTCOME column must be present with
    its dtype; a MEASURED or SWEEP column, if present, must have a compatible one; `cond.*` and other columns pass.
    InputError naming `name`, the column, its type and the allowed one; and on 0 rows."""
    from ..experiments.rows import IDENTITY, OUTCOME, ROW_SCHEMA

    required = (*IDENTITY, *OUTCOME)
    missing = [c for c in required if c not in schema.names]
    if missing:
        also = f" (so are {', '.join(missing[1:])})" if missing[1:] else ""
        raise InputError(f"{name}: column {missing[0]}", f"is missing{also}; a results file of batbot simulate or "
                         f"sweep has every identity and outcome column: {', '.join(required)} (results of an older "
                         "batbot may lack newer ones: rerun it)")
    for column in schema.names:
        if column not in ROW_SCHEMA:
            continue
        dtype, _, meaning = ROW_SCHEMA[column]
        tests, what = _allowed_types(dtype, column in required)
        found = schema.field(column).type
        if not any(test(found) for test in tests):
            raise InputError(f"{name}: column {column}", f"has type {found}; allowed: {what} ({meaning})")
    if rows == 0:
        raise InputError(name, "holds 0 trials; a report needs at least one result row")


def load_runs(run_dirs: list[Path]) -> pd.DataFrame:
    """The rows of one or several runs. With several, each run's condition labels are prefixed with its
    sweep's name (or its folder's), which also goes into a `run` column, so the runs' conditions stay apart."""
    frames = [load_results(d) for d in run_dirs]
    if len(frames) == 1:
        return frames[0]
    parts = []
    for run_dir, frame in zip(run_dirs, frames, strict=True):
        name = (str(frame["sweep"].dropna().iloc[0]) if "sweep" in frame and frame["sweep"].notna().any()
                else Path(run_dir).name)
        frame = frame.copy()
        label = frame["condition"].astype(str) if "condition" in frame else pd.Series("all", index=frame.index)
        frame["condition"] = name + ": " + label
        frame["run"] = name
        parts.append(frame)
    out = pd.concat(parts, ignore_index=True)
    out.attrs["versions"] = [f.attrs.get("versions", {}) for f in frames]
    return out


def _median(series: pd.Series, scale: float = 1.0, digits: int = 2) -> str:
    value = float(series.median()) if len(series.dropna()) else math.nan
    return "—" if not math.isfinite(value) else f"{value * scale:.{digits}f}"


def _paper_quantities(part: pd.DataFrame) -> list[tuple[str, str, str, str]]:
    """(quantity, the paper's figure, batbot's, note) of the paper's trial-level numbers (section 3.3) in `part`."""
    swung, batted = part[part.swung.astype(bool)], part[part.hit.astype(bool)]
    contact = part[part.contact.astype(bool)] if "contact" in part else part.iloc[:0]
    return [
        ("success rate", "over 90 %",
         f"{100 * part.hit.mean():.1f} % of {len(part)} throws batted "
         f"({100 * len(batted) / max(len(swung), 1):.1f} % of swings)",
         "a batted ball: contact near the planned impact, positive impulse, swinging bat, fair exit"),
        ("bat speed near the hitting point", "about 6 m/s",
         f"at contact {_median(contact.bat_speed_at_contact)} m/s (along the normal "
         f"{_median(contact.bat_normal_speed)}), peak in the swing {_median(swung.peak_bat_speed)} m/s",
         "medians; at contact = the bat's surface at the contact point just before it"),
        ("exit speed of batted balls", "—", f"{_median(batted.exit_speed)} m/s" if len(batted) else "—", "median"),
        ("swing start after first detection", "about 0.1 s", f"{_median(swung.swing_start_delay, 1000, 0)} ms",
         "median"),
        ("time from throw to hit", "0.3–0.4 s",
         f"{_median(batted.contact_t, 1, 3)} s (median; 5–95 %: "
         f"{batted.contact_t.quantile(0.05):.3f}–{batted.contact_t.quantile(0.95):.3f} s)" if len(batted) else "—",
         ""),
        ("hitting point movement during one swing", "about 15 cm (one throw)",
         f"median {_median(swung.hit_point_moved, 100, 1)} cm, max {100 * swung.hit_point_moved.max():.1f} cm"
         if len(swung) else "—", "the drag-heavy ball leaves the fitted parabola"),
    ]


def paper_rows_from_results(results: pd.DataFrame) -> list[PaperRow]:
    """The paper's trial-level numbers (section 3.3) beside each group's (condition, variant, estimator)."""
    from .batting import _groups

    return [PaperRow(f"{quantity} ({label})", paper, value, note)
            for label, part in _groups(results) for quantity, paper, value, note in _paper_quantities(part)]


ANALYSIS_VARIANT = "quintic"  # the paper's generator: its figures of the section-4 analyses go in the one table


def paper_table(main: pd.DataFrame, comparison: list[ComparisonRow] = (),
                timing: list[TrialTiming] = ()) -> PaperTable | None:
    """The one "Paper vs batbot" table: the trial-level quantities in each main condition (reporting/studies.py
    main_conditions: the paper's swing per estimator) and the section-4 analyses (`batbot analyze`: a model of the
    arm, the same for every estimator; the paper's quintic's value, every generator's in the appendix)."""
    from .paper_setup import main_conditions

    conditions = main_conditions(main)
    if not conditions:
        return None
    columns = tuple(label for label, _ in conditions)
    per = [_paper_quantities(part) for _, part in conditions]
    rows = [PaperQuantity(q[0], q[1], tuple(p[i][2] for p in per), q[3]) for i, q in enumerate(per[0])]
    rows += _trials_timing_rows(conditions, timing)
    rows += [analysis_quantity(r, len(columns)) for r in comparison]
    return PaperTable(columns, tuple(rows))


def analysis_quantity(r: ComparisonRow, columns: int) -> PaperQuantity:
    """A section-4 row in the one table: the paper's generator's value (the same in each of `columns`: a model of the
    arm), with what bounds it, marked † when an analysis cut-off does."""
    variant = ANALYSIS_VARIANT if ANALYSIS_VARIANT in r.values else next(iter(r.values), None)
    value = r.value(variant) if variant is not None else ""
    note = "; ".join(x for x in (r.note, f"model analysis ({variant}), the same for every estimator") if x)
    bound = r.bounds.get(variant)
    bound_text = "" if bound is None else bound.by + (" (analysis cut-off) †" if bound.cutoff else "")
    return PaperQuantity(r.quantity, r.paper, tuple(value for _ in range(columns)), note, bound_text)


def _trials_timing_rows(conditions: list[tuple[str, pd.DataFrame]], timing: list[TrialTiming]) -> list[PaperQuantity]:
    """The timing tolerance on trials, per main condition's estimator (the paper's generator's stratum)."""
    if not timing:
        return []
    by_estimator = {str(t.stratum.get("estimator")): t for t in timing
                    if str(t.stratum.get("variant", ANALYSIS_VARIANT)) == ANALYSIS_VARIANT}
    values = []
    for _label, part in conditions:
        t = by_estimator.get(str(part["estimator"].iloc[0])) if len(part) else None
        values.append("—" if t is None else f"{t.tolerance.text(signed=False)}: Δt {t.dt_minus.text()} … "
                                            f"{t.dt_plus.text()}" + (" †" if t.at_grid_end else ""))
    ends = "; ".join(f"{studies.stratum_text(t.stratum)}: {t.ends_text('minus')} / {t.ends_text('plus')}"
                     for t in timing)
    return [PaperQuantity("timing tolerance on trials (the estimate's time off by Δt)", "48 ms", tuple(values),
                          "per throw the run of batted Δt around 0 (median [quartiles]); the sweep's timing study",
                          f"the outcome beyond each edge (early / late): {ends}")]


def section4_answers(comparison: list[ComparisonRow]) -> list[str]:
    """The headline section-4 rows, the paper's generator's value with what bounds it, for the report's summary."""
    out = []
    for r in comparison:
        variant = ANALYSIS_VARIANT if ANALYSIS_VARIANT in r.values else next(iter(r.values), None)
        if not r.headline or variant is None:
            continue
        bound = r.bounds.get(variant)
        by = f", bounded by {bound.by}" if bound is not None else ""
        paper = "" if r.paper.startswith(("—", "(")) else f" (paper: {r.paper})"  # (no figure of the paper's own)
        out.append(f"{r.quantity}: {r.value(variant)}{by}{paper}")
    return out


def analysis_rows(comparison: list[ComparisonRow]) -> list[PaperRow]:
    """The section-4 comparison (one value per variant) as report rows."""
    return [PaperRow(r.quantity, r.paper, "; ".join(f"{v}: {r.value(v)}" for v, value in r.values.items() if value),
                     r.note) for r in comparison]


def pick_figure_trial(run_dir: Path) -> Path | None:
    """The logged hit with the largest hitting-point movement (the paper's Fig. 8 situation)."""
    logs = Path(run_dir) / "logs"
    if not logs.is_dir():
        return None
    frame = load_results(run_dir)
    hits = frame[frame.hit.astype(bool) & frame.trial_id.map(lambda t: (logs / f"{t}.mcap").is_file())]
    if hits.empty:
        return None
    best = hits.sort_values(["hit_point_moved", "trial_id"], ascending=[False, True]).trial_id.iloc[0]
    return logs / f"{best}.mcap"


# Captions of the figures `batbot analyze` and `batbot estimate` write, by file name.
CAPTIONS = {
    "swing_torques.png": "Fig. 11 — joint velocity and torque (eq. 17) against the limits while the hitting point "
                         "moves 10 cm up during the swing; dashed: the first plan from r_b(0) alone",
    "swing_torques_overlay.png": "Fig. 11 with the variants overlaid: where the torque's slope steps (swing start, "
                                 "impact) the generators differ",
    "strike_zone.png": "Fig. 12 — the strike zone: the points of the hitting plane the planner swings at within the "
                       "limits, per variant, coloured by what bounds it",
    "trackable_region.png": "Fig. 13 — the trackable region: how far the hitting point may move at 2 m/s during the "
                            "swing in each direction and still be hit, what stops it, and (open markers) where "
                            "the rays end at 4 and 6 m/s, when the time limit no longer does",
    "timing_tolerance.png": "Fig. 14 — the timing tolerance by eq. 20 against the incidence angle for each reading "
                            "(bat segment or point r_e, swing alone or with the follow-through) and the previous "
                            "report's allowance rule (dashed), with the paper's 48 ms and its saturation at 23°; "
                            "open markers: set by a window's end or a rule, not the swing",
    "estimator_eval.png": "The estimators against the truth: hitting-point and arrival-time error before impact, "
                          "with and without drag and spin",
}
REPRODUCTION_TITLE = "batbot: reproduction of Senoo, Namiki, Ishikawa (2006)"


def run_spec(run_dir: Path):
    """The sweep spec a run folder was made with (its spec.json), or None (a `batbot simulate` run)."""
    from ..experiments.sweep import SweepSpec

    path = Path(run_dir) / "spec.json"
    if not path.is_file():
        return None
    try:
        return SweepSpec.model_validate_json(path.read_text())
    except ValueError as exc:
        raise InputError(str(path), f"not a sweep spec batbot can read ({type(exc).__name__})") from None


def build_report(run_dirs: Path | list[Path], out: Path, figures_run: Path | None = None,
                 extra_dirs: tuple[Path, ...] = ()) -> tuple[Path, Path]:
    """Write out/report.md and out/report.html for one run or several (their rows side by side). The first
    run's sweep spec gives the title, the question and the levels the report leads with; the paper's table
    and figures come with a spec that asks for them (the reproduction) or a run without a spec."""
    from ..config import load_config
    from ..world.robot import Robot
    from .figures import paper_figures
    from .report import write_report

    run_dirs = [Path(run_dirs)] if isinstance(run_dirs, str | Path) else [Path(d) for d in run_dirs]
    if figures_run is not None:  # the folders named on the command line, before any work
        _check_folder("--figures-from", Path(figures_run), needs_outputs=False)
    for extra in extra_dirs:
        _check_folder("--include", Path(extra), needs_outputs=True)
    results = load_runs(run_dirs)
    spec = run_spec(run_dirs[0])
    lead = spec.report if spec is not None else None
    with_paper = lead is None or lead.paper
    out.mkdir(parents=True, exist_ok=True)
    figures: dict[str, Path] = {}
    notes: list[str] = []
    source = figures_run or run_dirs[0]
    log = pick_figure_trial(source) if with_paper else None
    if log is not None:
        drawn = paper_figures(log, out / "figures", Robot(load_config().robot_profile))
        figures |= drawn
        strobe = Path(source) / "strobe" / f"{log.stem}.png"
        if strobe.is_file():
            figures["Fig. 10 — the swing, 30 ms apart (TinyRenderer)"] = _copy(strobe, out / "figures" / "fig10.png")
        notes.append(f"Figures 7–11 are drawn from trial {log.stem} ({log})." if drawn else
                     f"The paper's figures 7–9 and 11 need a trial logged with --log all; {log} is a summary log.")
    elif figures_run is not None:
        notes.append(f"No logged hit was found in {figures_run} for the paper's figures (run with --log all).")
    paper_rows = paper_rows_from_results(results) if with_paper else []
    comparisons: list[ComparisonRow] = []
    for extra in extra_dirs:
        comparison = Path(extra) / COMPARISON_FILE  # batbot analyze
        if comparison.is_file():
            comparisons += read_comparison(comparison)
        for png in sorted(Path(extra).glob("*.png")):
            figures[CAPTIONS.get(png.name, png.stem.replace("_", " "))] = _copy(png, out / "figures" / png.name)
    paper_rows += analysis_rows(comparisons)
    title = (lead.title if lead is not None and lead.title else
             REPRODUCTION_TITLE if with_paper else f"batbot: {spec.name}")
    own = results[results["run"] == results["run"].iloc[0]] if "run" in results else results
    return write_report(results, out, title, figures=figures, paper_rows=paper_rows, notes=notes,
                        question=lead.question if lead is not None else None,
                        levels=lead.levels if lead is not None else None, paired=own,
                        paper_table=paper_table(own, comparisons, trial_timing(results)) if with_paper else None,
                        runs=run_infos(run_dirs, results), section4=section4_answers(comparisons))


def run_infos(run_dirs: list[Path], results: pd.DataFrame) -> list[RunInfo]:
    """Each run's name (as load_runs put it in the `run` column), the configuration its sweep ran and its
    report's question (its spec.json; none for a `batbot simulate` run)."""
    names = list(pd.unique(results["run"])) if "run" in results else [Path(run_dirs[0]).name]
    out = []
    for name, run_dir in zip(names, run_dirs, strict=False):
        spec = run_spec(run_dir)
        out.append(RunInfo(str(name), spec.config if spec is not None else None,
                           spec.report.question if spec is not None else None))
    return out


def _check_folder(field: str, folder: Path, needs_outputs: bool) -> None:
    """InputError unless `folder` is an existing folder; an --include one must hold what the report takes from it
    (batbot analyze's comparison.json, or figures: *.png), else it would add nothing without a word."""
    what = "a file, not a folder" if folder.exists() and not folder.is_dir() else "not an existing folder"
    if not folder.is_dir():
        raise InputError(field, f"{str(folder)!r} is {what}; give a folder of batbot "
                                + ("estimate or analyze outputs" if needs_outputs else "simulate or sweep outputs"))
    if needs_outputs and not (folder / COMPARISON_FILE).is_file() and not any(folder.glob("*.png")):
        raise InputError(field, f"{str(folder)!r} holds neither {COMPARISON_FILE} nor any .png figure; give a folder "
                                "of batbot estimate or analyze outputs")


def _copy(source: Path, target: Path) -> Path:
    """Into the report's folder (atomically), so the report stands on its own."""
    data = Path(source).read_bytes()
    return write_atomic(target, lambda tmp: tmp.write_bytes(data))
