"""The report's opening summary: for each study the rows hold, its question, its answer in one line (numbers with
intervals, from the typed answers of reporting/studies.py) and the section that shows it; and the short
sections of the side studies (restitution, another configuration on the same throws)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import pandas as pd

from . import batting, breaking, studies, timing_trials
from .paper_setup import ZoneRate, main_conditions, zone_rates
from .render import Link
from .studies import BAT_SPEED, RESTITUTION, Breaking, LevelStudy, PairedTest, Rate
from .timing_trials import TrialTiming, trial_timing

SUMMARY_TITLE = "Summary"
SUCCESS_TITLE = "Success rate"
RESTITUTION_TITLE = "Restitution"
PARETO_TITLE = "Bat speed against torque use"  # batting.section_pareto's heading
PAPER_TITLE = "Paper vs batbot"


@dataclass(frozen=True)
class RunInfo:
    """A run of the report: its name (the rows' `run`), the configuration its sweep ran, and its report's question."""

    name: str
    config: str | None = None
    question: str | None = None


@dataclass(frozen=True)
class Answer:
    """One line of the summary."""

    study: str
    question: str
    answer: str
    see: str  # the heading of the section that shows it


@dataclass(frozen=True)
class GeneratorTest:
    """Success of generator b against a on the same throws (stats.compare_variants' exact McNemar)."""

    a: str
    b: str
    test: PairedTest


@dataclass(frozen=True)
class RestitutionLevel:
    level: str
    rate: Rate
    exit_speed: float  # m/s, median of the batted balls
    measured: float  # median restitution measured at contact (Newton's: the bat's velocity after contact)
    measured_bat_before: float = math.nan  # the same with the bat's velocity before contact


@dataclass(frozen=True)
class ConfigVariant:
    """Another configuration's run on the throws of the main run, paired throw by throw."""

    run: str
    config: str
    question: str | None
    rates: list[tuple[str, Rate]]
    tests: list[PairedTest]


@dataclass
class Studies:
    """Everything the summary and the study sections read, computed once."""

    main: list[tuple[str, pd.DataFrame]]
    generators: list[GeneratorTest] = field(default_factory=list)
    zone: list[ZoneRate] = field(default_factory=list)
    breaking: Breaking | None = None
    start: LevelStudy | None = None
    replan: LevelStudy | None = None
    mismatch: LevelStudy | None = None
    levels: LevelStudy | None = None
    levels_field: str | None = None
    pareto: pd.DataFrame | None = None
    restitution: list[RestitutionLevel] = field(default_factory=list)
    configs: list[ConfigVariant] = field(default_factory=list)
    timing: list[TrialTiming] = field(default_factory=list)  # the timing tolerance on trials (timing_trials.py)
    section4: list[str] = field(default_factory=list)  # the section-4 analyses' headline figures, with their bounds
    judged: bool = True  # the zone target is judged (the paper's setup is the main run: not a study of faults)


def generator_tests(paired: pd.DataFrame, pairs: list[tuple[str, str]]) -> list[GeneratorTest]:
    from .stats import compare_variants

    out = []
    first = pairs[0][0] if pairs else None
    for a, b in pairs:
        if a != first:
            continue
        try:
            t = compare_variants(paired[paired["variant"].astype(str).isin([a, b])], metrics=("hit",), a=a, b=b)
        except ValueError:
            continue
        if t.empty:
            continue
        r = t.iloc[0]
        out.append(GeneratorTest(a, b, PairedTest("variant", {}, a, b, int(r["n_pairs"]), int(r["b01"]),
                                                  int(r["b10"]), float(r["p_value"]), float(r["value_a"]),
                                                  float(r["value_b"]), float(r["diff"]), float(r["ci_lo"]),
                                                  float(r["ci_hi"]))))
    return out


def restitution_levels(results: pd.DataFrame) -> list[RestitutionLevel]:
    rows = studies.present(results, RESTITUTION)
    out = []
    for level in studies.levels(rows[RESTITUTION]) if len(rows) else []:
        part = rows[rows[RESTITUTION] == level]
        batted = part[part["hit"].astype(bool)]
        exit_speed = pd.to_numeric(batted.get("exit_speed", pd.Series(dtype=float)), errors="coerce").median()
        contact = part[part["contact"].astype(bool)] if "contact" in part else part.iloc[:0]
        cor, cor_before = (pd.to_numeric(contact.get(c, pd.Series(dtype=float)), errors="coerce").median()
                           for c in batting.RESTITUTION_COLUMNS)
        out.append(RestitutionLevel(studies.level_text(level), studies.rate_of(part), float(exit_speed),
                                    float(cor), float(cor_before)))
    return out


def config_variants(results: pd.DataFrame, main: pd.DataFrame, runs: list[RunInfo]) -> list[ConfigVariant]:
    """The runs whose configuration differs from the main run's and whose grid is the estimator and the
    generator only: the same throws under another configuration (e.g. the paper's printed terminal vectors)."""
    if len(runs) < 2 or "run" not in results:
        return []
    base = runs[0]
    out = []
    for info in runs[1:]:
        if info.config is None or info.config == base.config:
            continue
        rows = results[results["run"] == info.name]
        swept = [c for c in studies.condition_columns(rows.columns) if c not in studies.REPEATS
                 and rows[c].notna().any()]
        if rows.empty or swept:
            continue
        mine = rows.assign(config=info.config)
        theirs = main[main["variant"].astype(str).isin(set(rows["variant"].astype(str)))].assign(config=base.config)
        both = pd.concat([theirs, mine], ignore_index=True).drop(columns=["run", "condition"], errors="ignore")
        both = both[[c for c in both.columns if not c.startswith(studies.condition_column(""))]]
        tests = studies.paired_tests(both, "config", base.config, info.config, ("estimator", "variant"))
        rates = [(studies.stratum_text(s), studies.rate_of(p)) for s, p in studies.strata(mine, ("estimator",
                                                                                                   "variant"))]
        out.append(ConfigVariant(info.name, info.config, info.question, rates, tests))
    return out


def collect(results: pd.DataFrame, paired: pd.DataFrame, pairs: list[tuple[str, str]], runs: list[RunInfo],
            levels_field: str | None = None, judged: bool = True, section4: list[str] | None = None) -> Studies:
    """Every study the rows hold, by their columns (reporting/studies.py); `judged`: the main run is the paper's
    setup, so the strike-zone target applies to it."""
    main = main_conditions(paired)
    found = Studies(main=main, generators=generator_tests(paired, pairs), zone=zone_rates(paired),
                    breaking=studies.breaking_study(results), start=studies.start_policy_study(results),
                    replan=studies.level_study(results, studies.REPLAN_PERIOD),
                    mismatch=studies.level_study(results, studies.MODEL_ERROR),
                    restitution=restitution_levels(results), configs=config_variants(results, paired, runs),
                    timing=trial_timing(results), judged=judged, section4=list(section4 or []))
    if levels_field:
        found.levels = studies.level_study(results, studies.condition_column(levels_field))
        found.levels_field = levels_field
    pareto = studies.present(results, BAT_SPEED)
    found.pareto = pareto if len(pareto) and pareto[BAT_SPEED].nunique() > 1 else None
    return found


# ---------------------------------------------------------------------------------------------- answers


def _join(parts: list[str]) -> str:
    return "; ".join(p for p in parts if p) or "—"


def _level_answer(study: LevelStudy) -> str:
    parts = []
    for key in dict.fromkeys(studies.stratum_text(r.stratum) for r in study.rates):
        mine = [r for r in study.rates if studies.stratum_text(r.stratum) == key]
        parts.append(f"{key}: " + ", ".join(f"{r.level} → {r.rate.text(with_n=False)}" for r in mine))
    return _join(parts)


def _tests_answer(tests: list[PairedTest]) -> str:
    return _join([f"{studies.stratum_text(t.stratum)}: {t.b} − {t.a} {t.text()}" for t in tests])


def answers(found: Studies) -> list[Answer]:
    out = []
    if found.main:
        out.append(Answer("Paper reproduction",
                          "Does the paper's swing bat human-like throws as the paper's robot did (paper: over 90 %)?",
                          _join([f"{label}: {studies.rate_of(rows).text()}" for label, rows in found.main])
                          + " (batted / throws, Wilson 95 %)", SUCCESS_TITLE))
    if found.zone:
        target = f" (target ≥ {100 * studies.IN_ZONE_TARGET:g} %)" if found.judged else ""
        out.append(Answer("Throws in the strike zone",
                          f"Does the paper's swing bat the throws it can reach{target}?",
                          _join([f"{z.condition}: {z.in_zone.text()} in the zone"
                                 + (f" ({'met' if z.target.met else 'not met'})" if found.judged else "")
                                 + f", {z.overall.text(with_n=False)} overall" for z in found.zone]),
                          breaking.ZONE_TITLE))
    if found.generators:
        g = found.generators
        out.append(Answer("Trajectory generators (paired)",
                          f"Do the other generators bat as often as the {g[0].a} on the same throws?",
                          _join([f"{t.b} − {t.a}: {t.test.text()}" for t in g]),
                          f"Paired comparison: {g[0].b} vs {g[0].a}"))
    if found.breaking is not None:
        b = found.breaking
        parts = [t.text() for t in b.targets] + [_failures_answer(b.sw_failures)]
        if b.hybrid_vs_sw:
            parts.append(_range_answer(b.hybrid_vs_sw))
        out.append(Answer("Breaking balls",
                          "How far may the hitting point move during the swing and still be batted, per mode?",
                          _join(parts), breaking.BREAKING_TITLE))
    if found.start is not None:
        s = found.start
        out.append(Answer("Start policy", "How much does the swing-start policy gain on the same throws?",
                          s.target.text() if s.target is not None else _tests_answer(s.tests), breaking.START_TITLE))
    if found.replan is not None:
        out.append(Answer("Re-plan period", "How does success depend on the period of the HT re-planning (s)?",
                          _level_answer(found.replan), breaking.REPLAN_TITLE))
    if found.mismatch is not None:
        out.append(Answer("Estimator model mismatch",
                          "How much does a wrong drag/lift/mass model in the estimator cost, on the same throws?",
                          _tests_answer(found.mismatch.tests) or _level_answer(found.mismatch),
                          breaking.MISMATCH_TITLE))
    if found.section4:
        out.append(Answer("Section 4 (model analyses)",
                          "What do the paper's section-4 analyses give, and what sets each number (†: a cut-off of "
                          "the analysis, not the swing)?", _join(found.section4), PAPER_TITLE))
    if found.timing:
        out.append(Answer("Timing tolerance on trials",
                          "How large a timing error of the estimate does the swing tolerate, throw by throw?",
                          _join([t.answer() for t in found.timing]), timing_trials.TITLE))
    if found.levels is not None:
        out.append(Answer(f"Success against {found.levels_field}",
                          f"How does success fall with {found.levels_field}?", _level_answer(found.levels),
                          f"Success against {found.levels_field}"))
    if found.pareto is not None:
        out.append(Answer("Pareto: bat speed against torque", "What does a faster designed bat cost in torque?",
                          pareto_answer(found.pareto), PARETO_TITLE))
    if found.restitution:
        out.append(Answer("Restitution", "What does the bat-ball restitution change?",
                          _join([f"e = {r.level}: success {r.rate.text(with_n=False)}, exit speed "
                                 f"{_num(r.exit_speed)} m/s" for r in found.restitution]), RESTITUTION_TITLE))
    for c in found.configs:
        out.append(Answer(f"Configuration {c.config}", c.question or f"How does {c.config} do on the same throws?",
                          _join([f"{k}: {r.text()}" for k, r in c.rates]) + " — " + _tests_answer(c.tests),
                          config_title(c)))
    return out


def _failures_answer(failures) -> str:
    """sw's failing shifts, those alike together."""
    by_shift: dict = {}
    for f in failures:
        by_shift.setdefault(f.from_shift, []).append(f"{f.variant}/{f.estimator}")
    return _join([f"sw below {100 * studies.FAIL_RATE:g} % "
                  + (f"from {100 * shift:g} cm" if shift is not None else "nowhere in the bins")
                  + f" ({', '.join(who)})" for shift, who in by_shift.items()])


def _range_answer(tests: list[PairedTest]) -> str:
    """Paired tests of several strata in one phrase: the range of the differences and the largest p."""
    t = tests[0]
    diffs = [100 * x.diff for x in tests if x.n]
    if not diffs:
        return f"{t.b} vs {t.a}: no paired throws"
    worst = max(x.p_value for x in tests if x.n)
    p = "<0.001" if worst < 0.001 else f"≤ {worst:.3f}"
    return (f"{t.b} − {t.a} {min(diffs):+.1f} to {max(diffs):+.1f} pp on the same throws, McNemar p {p} "
            f"({len(diffs)} generator/estimator strata)")


def _num(value: float, digits: int = 2) -> str:
    return "—" if not math.isfinite(value) else f"{value:.{digits}f}"


def pareto_answer(rows: pd.DataFrame) -> str:
    from ..experiments.rows import TAU_RATIO_COLUMNS

    parts = []
    cols = [c for c in TAU_RATIO_COLUMNS if c in rows.columns]
    for variant, part in rows.groupby("variant", sort=False) if "variant" in rows else [("all", rows)]:
        ends = []
        for level in (min(part[BAT_SPEED]), max(part[BAT_SPEED])):
            mine = part[part[BAT_SPEED] == level]
            contact = mine[mine["contact"].astype(bool)] if "contact" in mine else mine
            swung = mine[mine["swung"].astype(bool)] if "swung" in mine else mine
            bat = pd.to_numeric(contact.get("bat_speed_at_contact", pd.Series(dtype=float)), errors="coerce")
            tau = swung[cols].max(axis=1) if cols else pd.Series(dtype=float)
            ends.append(f"{level:g} m/s designed → {_num(float(bat.median()))} m/s at contact, peak |τ|/τ_max "
                        f"{_num(float(tau.median()), 3)}")
        parts.append(f"{variant}: " + " … ".join(ends))
    return _join(parts[:1]) + (" (every generator in the section)" if len(parts) > 1 else "")


def config_title(c: ConfigVariant) -> str:
    return f"Configuration {c.config} on the same throws"


def section_summary(rep, found: Studies) -> None:
    rep.h(2, SUMMARY_TITLE)
    rows = answers(found)
    if not rows:
        rep.p("No study's rows were found.")
        return
    rep.p("Each study these runs hold, its question and its answer, computed from the result rows (rates: batted / "
          "trials with Wilson 95 % intervals; paired: exact McNemar on the same throws). The last column links to the "
          "section that shows it; targets marked as batbot's own are issue 39's, the paper's numbers are labelled.")
    rep.table(["Study", "Question", "Answer", "See"], [[a.study, a.question, a.answer, Link(a.see, a.see)]
                                                        for a in rows], prose=True)


def section_restitution(rep, levels: list[RestitutionLevel]) -> None:
    rep.h(2, RESTITUTION_TITLE)
    rep.p("The bat-ball restitution (ball.restitution) on the same throws: success, the median exit speed of the "
          "batted balls and the median restitution measured at contact, both ways: " + batting.RESTITUTION_NOTE)
    rep.table(["ball.restitution", "Success [95 % CI]", "Trials", "Exit speed (m/s)",
               *batting.RESTITUTION_COLUMNS.values()],
              [[r.level, r.rate.text(with_n=False), r.rate.n, _num(r.exit_speed), _num(r.measured, 3),
                _num(r.measured_bat_before, 3)] for r in levels])


def section_config(rep, c: ConfigVariant) -> None:
    rep.h(2, config_title(c))
    rep.p((c.question + " " if c.question else "") + f"The run {c.run} used configuration {c.config} on the main "
          "run's throws and seed; each of its trials is paired with the main run's on the same throw, generator and "
          "estimator (exact McNemar).")
    rep.table(["Stratum", "Success [95 % CI]", "Trials"], [[k, r.text(with_n=False), r.n] for k, r in c.rates])
    if c.tests:
        breaking.tests_table(rep, c.tests, c.tests[0].a, c.tests[0].b)
