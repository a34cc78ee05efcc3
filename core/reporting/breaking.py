"""The report's sections of the breaking-ball study and its companions (start policy, re-plan period, the
estimator's model mismatch) and of the paper's swing on throws in the strike zone, from the typed answers of
reporting/studies.py; figures are matplotlib (Agg) PNGs written atomically."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..plotting import pyplot, save
from . import studies
from .paper_setup import ZoneRate
from .studies import (
    FAIL_RATE,
    SHIFT_EDGES,
    SHIFT_LIMIT,
    Breaking,
    LevelStudy,
    PairedTest,
    Rate,
    ShiftBin,
)

SHIFT_FIGURE = "breaking_shift.png"
REPLAN_FIGURE = "replan_period.png"

BREAKING_TITLE = "Breaking balls: success against the true shift"
START_TITLE = "Start policy"
REPLAN_TITLE = "Re-plan period"
MISMATCH_TITLE = "Estimator model mismatch"
ZONE_TITLE = "Human-like throws in the strike zone"


def _pct(value: float) -> str:
    return "—" if not math.isfinite(value) else f"{100 * value:.1f} %"


def tests_table(rep, tests: list[PairedTest], a_name: str, b_name: str, level: str | None = None) -> None:
    """Paired tests, one row each; with `level` (a field's name) each row names the level it compares."""
    rows = [[studies.stratum_text(t.stratum), *([t.b] if level else []), t.n, _pct(t.rate_a), _pct(t.rate_b), t.b01,
             t.b10, f"{100 * t.diff:+.1f} [{100 * t.ci_lo:+.1f}, {100 * t.ci_hi:+.1f}]" if t.n else "—",
             "<0.001" if t.p_value < 0.001 else f"{t.p_value:.3f}"] for t in tests]
    rep.table(["Stratum", *([level] if level else []), "Pairs", a_name, b_name, f"{b_name} batted, {a_name} not",
               f"{a_name} batted, {b_name} not", f"{b_name} − {a_name} (pp) [95 % CI]", "McNemar p (exact)"], rows)


def _bin_cell(b: ShiftBin) -> str:
    return f"{100 * b.rate.rate:.0f} [{100 * b.rate.lo:.0f}, {100 * b.rate.hi:.0f}] n={b.rate.n}"


def section_breaking(rep, study: Breaking, out_dir: Path) -> Path:
    """Success against the true shift per mode and generator (table and figure, the paper's Fig. 13 measured on
    trials), hybrid against sw on the same throws, the targets, where sw fails, and each mode's torque cost."""
    rep.h(2, BREAKING_TITLE)
    rep.p("Throws whose true hitting point moves during the swing (true_shift: how far, in cm below). Per swing "
          "mode (hybrid: the paper's SW start with HT re-planning; sw: the swing fixed at its start; ht: re-planned "
          "throughout) and generator, success = batted / trials in each bin of the true shift, with Wilson 95 % "
          f"intervals (cells: % [interval] n). The bins' edges ({', '.join(f'{100 * e:g}' for e in SHIFT_EDGES)} "
          "cm, the last bin open) are this analysis' choice and set the numbers of each cell.")
    bins = study.bins
    labels = list(dict.fromkeys(b.label for b in sorted(bins, key=lambda b: b.lo)))
    rows = []
    for key in dict.fromkeys((b.estimator, b.mode, b.variant) for b in bins):
        mine = {b.label: b for b in bins if (b.estimator, b.mode, b.variant) == key}
        rows.append([*key, *(_bin_cell(mine[label]) if label in mine else "—" for label in labels)])
    rep.table(["Estimator", "Mode", "Generator", *(f"shift {label} cm" for label in labels)], rows)
    path = shift_figure(bins, out_dir / SHIFT_FIGURE)
    rep.image(path, "Success against the true shift of the hitting point during the swing (Fig. 13 measured on "
                    "trials): one panel per estimator, a colour per mode, a line style per generator; bars: Wilson "
                    "95 % intervals")
    if study.targets:
        rep.p(f"Targets (issue 39, batbot's own): the paper's swing ({studies.PAPER_MODE} + {studies.PAPER_VARIANT}) "
              f"on true shifts up to {100 * SHIFT_LIMIT:g} cm (this cut-off sets the measured rate).")
        rep.bullets([t.text() for t in study.targets])
    if study.sw_failures:
        rep.p(f"Where the swing fixed at its start fails: the first shift bin whose success is below "
              f"{100 * FAIL_RATE:g} % (that threshold and the bins set the shift given).")
        rep.bullets([f.text() for f in study.sw_failures])
        if study.estimate_moves:
            rep.p("What the swing fixed at its start cannot follow is the estimate's move during the swing, not only "
                  "the ball's: the paper's swing's hitting point moved a median " + "; ".join(
                      f"{100 * moved:.1f} cm with {e} (true shift {100 * shift:.1f} cm)"
                      for e, (moved, shift) in study.estimate_moves.items()) + " from swing start to its last re-plan "
                  "(hit_point_moved): an estimate still converging at swing start is off even for a ball that does "
                  "not break.")
    if study.hybrid_vs_sw:
        rep.h(3, "Hybrid against sw, same throws")
        rep.p("Each throw was swung at in both modes (same throw, seed, generator and estimator): exact McNemar test "
              "on the discordant throws, the difference with Newcombe's paired interval.")
        tests_table(rep, study.hybrid_vs_sw, "sw", "hybrid")
    if study.same_as_hybrid:
        rep.h(3, "ht against hybrid")
        rep.p("Re-planning q1 as well (ht) against the paper's split (hybrid), on the same throws. The estimate's "
              "point always lies on the hitting plane fixed at swing start, x = r_b(0) · e_x, and l^-1's q1 puts the "
              "elbow in that plane (eq. 14): a new point on it leaves q1 where it was, so ht re-plans q1 to the value "
              "it has, and where its rows equal hybrid's, that is why (Ruckig's differ: it re-plans its SW segment "
              "from the previous tick's state).")
        rep.bullets([s.text() for s in study.same_as_hybrid])
    if study.torque:
        rep.h(3, "Torque cost per mode")
        rep.p("Peak |τ|/τ_max over the joints (the largest of the peak_tau_ratio_j* columns) of every swing: median "
              "and 95th percentile, per mode and generator.")
        rep.table(["Mode", "Generator", "Swings", "Median", "95th percentile"],
                  [[t.mode, t.variant, t.swings, f"{t.median:.3f}" if math.isfinite(t.median) else "—",
                    f"{t.p95:.3f}" if math.isfinite(t.p95) else "—"] for t in study.torque])
    return path


def shift_figure(bins: list[ShiftBin], path: Path) -> Path:
    plt = pyplot()
    estimators = list(dict.fromkeys(b.estimator for b in bins)) or [""]
    fig, axes = plt.subplots(1, len(estimators), figsize=(5.2 * len(estimators), 4), sharey=True, squeeze=False)
    modes = list(dict.fromkeys(b.mode for b in bins))
    variants = list(dict.fromkeys(b.variant for b in bins))
    styles = ("-", "--", ":", "-.")
    for ax, estimator in zip(axes[0], estimators, strict=True):
        for m_i, mode in enumerate(modes):
            for v_i, variant in enumerate(variants):
                mine = sorted((b for b in bins if (b.estimator, b.mode, b.variant) == (estimator, mode, variant)),
                              key=lambda b: b.lo)
                if not mine:
                    continue
                x = np.array([100 * (b.lo + (b.hi if math.isfinite(b.hi) else b.lo + 0.1)) / 2 for b in mine])
                y = np.array([100 * b.rate.rate for b in mine])
                err = np.array([[100 * (b.rate.rate - b.rate.lo) for b in mine],
                                [100 * (b.rate.hi - b.rate.rate) for b in mine]])
                # (side by side within a bin, by mode then generator: modes with equal rates stay visible)
                dx = 1.2 * (m_i - (len(modes) - 1) / 2) + 0.35 * (v_i - (len(variants) - 1) / 2)
                ax.errorbar(x + dx, y, yerr=err, color=f"C{m_i}",
                            linestyle=styles[v_i % len(styles)], marker="o", markersize=3, capsize=2,
                            label=f"{mode} / {variant}")
        ax.set_title(f"estimator: {estimator}")
        ax.set_xlabel("true shift of the hitting point during the swing (cm, bin centres)")
        ax.set_ylim(0, 102)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("success (batted / trials), %")
    axes[0][-1].legend(fontsize=7, loc="lower left")
    fig.text(0.5, 0.01, "points of one bin side by side: hybrid, sw, ht from left to right", ha="center", fontsize=7)
    fig.tight_layout()
    return save(fig, path)


def section_levels(rep, study: LevelStudy, title: str, text: str, out_dir: Path | None = None) -> Path | None:
    """A grid field's levels: success per level (Wilson), each level against the first on the same throws, and,
    for a numeric field, a line of success against the level."""
    rep.h(2, title)
    field = study.column.removeprefix(studies.condition_column(""))
    rep.p(text)
    rep.table(["Stratum", field, "Success [95 % CI]", "Trials"],
              [[studies.stratum_text(r.stratum), r.level, r.rate.text(with_n=False), r.rate.n] for r in study.rates])
    if study.tests:
        tests_table(rep, study.tests, f"at {study.tests[0].a}", "at the level", field)
    if study.target is not None:
        rep.bullets([study.target.text()])
    if out_dir is None:
        return None
    return level_figure(study, out_dir / REPLAN_FIGURE, field)


def level_figure(study: LevelStudy, path: Path, field: str) -> Path:
    curves = []
    for key in dict.fromkeys(studies.stratum_text(r.stratum) for r in study.rates):
        mine = [r for r in study.rates if studies.stratum_text(r.stratum) == key]
        curves.append((key, np.array([float(r.level) for r in mine]) * 1e3, [r.rate for r in mine]))
    return success_figure(curves, path, f"{field} (ms)", log_x=True)


def success_figure(curves: list[tuple[str, np.ndarray, list[Rate]]], path: Path, xlabel: str, log_x: bool = False,
                   band: tuple[float, float, str] | None = None) -> Path:
    """Success (%) with its Wilson 95 % interval against a level (ms), one curve per (label, x, rates); `band`
    (lo, hi, label) shades a range of the level."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    for label, x, rates in curves:
        y = np.array([100 * r.rate for r in rates])
        err = np.array([[100 * (r.rate - r.lo) for r in rates], [100 * (r.hi - r.rate) for r in rates]])
        ax.errorbar(x, y, yerr=err, marker="o", capsize=2, label=label)
    if band is not None:
        ax.axvspan(band[0], band[1], color="gray", alpha=0.08, label=band[2])
    if log_x:
        ax.set_xscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("success (batted / trials), %")
    ax.set_ylim(0, 102)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return save(fig, path)


def section_zone(rep, zone: list[ZoneRate], judged: bool = True) -> None:
    """Success on the throws in the strike zone beside every throw's; `judged`: with the target (the main run is the
    paper's setup, not a study of faults)."""
    rep.h(2, ZONE_TITLE)
    rep.p("The paper's swing on the human-like throws: success among the throws whose true crossing of the hitting "
          "plane is in the strike zone (cross_in_zone), beside the rate over every throw. Only a batted ball counts "
          "(a contact off the bat's usable length, a swing toward a point it could not reach, a foul: failures)."
          + (f" Target (issue 39, batbot's own): ≥ {100 * studies.IN_ZONE_TARGET:g} % in the zone, both estimators."
             if judged else ""))
    rep.table(["Condition", "In the zone [95 % CI]", "Throws in the zone", "Every throw [95 % CI]", "Throws",
               *(["Target"] if judged else [])],
              [[z.condition, z.in_zone.text(with_n=False), z.in_zone.n, z.overall.text(with_n=False), z.overall.n,
                *(["met" if z.target.met else "not met"] if judged else [])] for z in zone])

