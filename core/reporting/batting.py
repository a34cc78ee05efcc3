"""The report's batting sections: what the contacts were, the bat and the ball at contact, why throws were
not swung at, and how much of the throws' spread the strike zone holds.

Each section reads only the result rows (core/experiments/trial.py's columns) and writes into a `report.Report`, so the
Markdown and the HTML say the same thing. Figures are matplotlib (Agg) PNGs written atomically.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from ..experiments.outcome import Outcome
from ..experiments.rows import TAU_RATIO_COLUMNS, condition_column
from ..planning.refusal import RefusalKind
from ..plotting import pyplot, save

EXIT_FIGURE = "exit_velocity.png"
TIMING_FIGURE = "timing_error.png"


def group_columns(results: pd.DataFrame) -> list[str]:
    """The columns a result table is grouped by: condition, variant, estimator (those present)."""
    return [c for c in ("condition", "variant", "estimator") if c in results.columns]


def _groups(results: pd.DataFrame):
    by = group_columns(results)
    if not by:
        yield "all trials", results
        return
    for key, part in results.groupby(by, sort=False):
        key = key if isinstance(key, tuple) else (key,)
        yield " / ".join(str(k) for k in key), part


def _med(series: pd.Series, scale: float = 1.0, digits: int = 2) -> str:
    values = pd.to_numeric(series, errors="coerce").dropna()
    return "—" if values.empty else f"{scale * float(values.median()):.{digits}f}"


def _range(series: pd.Series, scale: float = 1.0, digits: int = 2, lo: float = 0.05, hi: float = 0.95) -> str:
    values = pd.to_numeric(series, errors="coerce").dropna()
    if values.empty:
        return "—"
    return f"{scale * float(values.quantile(lo)):.{digits}f}–{scale * float(values.quantile(hi)):.{digits}f}"


def section_outcomes(rep, results: pd.DataFrame) -> None:
    """Every trial's typed outcome per group: batted, the touches (foul, graze, parked bat, off the window, off the
    bat), unreachable, miss, no swing, error."""
    if "outcome" not in results:
        return
    rep.h(2, "Outcomes")
    rep.p("Every trial has one outcome (core/experiments/outcome.py). Batted: the success. Foul: batted out of the "
          "fair wedge "
          "(|azimuth| > 45°, or elevation outside −30°…60°). Graze: normal impulse below 0.02 N s. Parked bat: the bat "
          "moved toward the ball at less than 2 m/s along the contact normal. Off window: contact more than 48 ms "
          "from the planned impact (the paper's timing tolerance). Off bat: contact off the bat's usable length "
          "(q5 outside [q5_min, q5_max]: the flange, the upper arm, the bat's end), however hard. Unreachable: a swing "
          "that did not bat the ball and ended toward a target it could not reach (the newest estimate's point had no "
          "plan within the limits), whatever touched the ball. Miss: no contact that pushed on the ball (a fly-by "
          "within PyBullet's contact margin is no contact). The first contact decides.")
    kinds = list(Outcome)
    rows = []
    for label, part in _groups(results):
        counts = part["outcome"].astype(str).value_counts()
        rows.append([label, len(part), *(int(counts.get(str(k), 0)) for k in kinds)])
    rep.table(["Group", "Trials", *(str(k).replace("_", " ") for k in kinds)], rows)


def section_contact(rep, results: pd.DataFrame, out_dir: Path) -> list[Path]:
    """The bat and the ball at contact per group, the measured restitution against the configured one, and the
    exit and timing figures. Returns the figures written."""
    if "contact" not in results:
        return []
    rep.h(2, "At contact")
    rep.p("Medians over the trials with a contact (5–95 % range in brackets where given). The bat's speed is that "
          "of its surface at the contact point just before contact (Pinocchio's kinematics at the simulated state); "
          "along the normal is its speed toward the ball. The timing error is contact time − planned impact: with "
          "a perfect estimate about −7 ms, as the 9.5 cm bat–ball contact distance closes at ~13 m/s. The contact's "
          "q5 offset is where the ball met the bat less where the plan put it (contact_q5 − planned_q5, along the "
          "bat). The restitution is measured at each contact from the states just before and after, beside the "
          f"configured one, both ways: {RESTITUTION_NOTE}")
    rows = []
    for label, part in _groups(results):
        hit = part[part["contact"].astype(bool)]
        batted = part[part["hit"].astype(bool)]
        configured = (f"{float(part['ball_restitution'].dropna().iloc[0]):.2f}"
                      if "ball_restitution" in part and part["ball_restitution"].notna().any() else "—")
        q5_offset = _column(hit, "contact_q5") - _column(hit, "planned_q5")
        rows.append([label, len(hit), _med(hit.bat_speed_at_contact), _med(hit.bat_normal_speed),
                     f"{_med(hit.timing_error, 1e3, 1)} [{_range(hit.timing_error, 1e3, 0)}]",
                     _med(hit.timing_error.abs(), 1e3, 1), f"{_med(q5_offset, 1e3, 1)} [{_range(q5_offset, 1e3, 0)}]",
                     f"{_med(batted.exit_speed)} [{_range(batted.exit_speed)}]",
                     _med(batted.exit_azimuth, 1, 1), _med(batted.exit_elevation, 1, 1),
                     *(f"{_med(_column(hit, c), 1, 3)} [{_range(_column(hit, c), 1, 3)}]" for c in RESTITUTION_COLUMNS),
                     configured])
    rep.table(["Group", "Contacts", "Bat speed (m/s)", "Along normal (m/s)", "Timing error (ms)", "|Timing error| (ms)",
               "Contact q5 − planned (mm)", "Exit speed, batted (m/s)", "Exit azimuth (°)", "Exit elevation (°)",
               *RESTITUTION_COLUMNS.values(), "configured"], rows)
    figures = [exit_figure(results, out_dir / EXIT_FIGURE), timing_figure(results, out_dir / TIMING_FIGURE)]
    rep.image(figures[0], "Exit velocity of every contact: direction (azimuth from +x toward +y, elevation) coloured "
                          "by exit speed, with the fair wedge; and exit-speed distributions of batted balls per group")
    rep.image(figures[1], "Timing error (contact − planned impact) of every contact, per group; the paper's ±48 ms "
                          "tolerance dashed")
    return figures


# The measured restitution's two definitions (row column -> table header) and the note that tells them apart.
RESTITUTION_COLUMNS = {"contact_cor": "Restitution measured (bat after)",
                       "contact_cor_bat_before": "Restitution (bat before)"}
RESTITUTION_NOTE = ("−separating / approach speed along the normal, bat and ball at the contact point, with the bat's "
                    "velocity after contact in the separating speed (Newton's definition, and Bullet's: it equals "
                    "the configured coefficient), or with the bat's velocity before contact (lower by the bat's loss "
                    "of normal speed, the arm's recoil).")


def _column(part: pd.DataFrame, column: str) -> pd.Series:
    """A numeric column of `part`, all NaN when absent (results written before the column existed)."""
    if column not in part:
        return pd.Series(np.nan, index=part.index)
    return pd.to_numeric(part[column], errors="coerce")


def section_no_swing(rep, results: pd.DataFrame) -> None:
    """Why throws were not swung at, by estimator (and condition): the final typed refusal of each."""
    if "refusal_kind" not in results or "estimator" not in results:
        return
    rep.h(2, "Why no swing")
    refused = results[results["outcome"].astype(str) == str(Outcome.NO_SWING)]
    rep.p("The reason of every throw not swung at: the last refused swing-start attempt (core/planning/refusal.py). "
          "A refused "
          "attempt is retried on every tick while a swing of at least t_b − 30 ms can still start; the hitting "
          "posture never changes elbow branch. Not confident: the estimate's spread was too large; q5 range: the "
          "point is beyond the bat's usable length on the start posture's branch; joint range, velocity, torque: the "
          "plan needs more than the arm has; out of zone: beyond the elbow's reach; too late: the first estimate came "
          "with less than the shortest swing left; no trajectory: Ruckig has no plan in the time.")
    if refused.empty:
        rep.p("Every throw was swung at.")
        return
    kinds = [k for k in RefusalKind if (refused["refusal_kind"] == str(k)).any()]
    by = [c for c in ("condition", "estimator") if c in results.columns]
    rows = []
    for key, part in results.groupby(by, sort=False):
        key = key if isinstance(key, tuple) else (key,)
        mine = part[part["outcome"].astype(str) == str(Outcome.NO_SWING)]
        counts = mine["refusal_kind"].astype(str).value_counts()
        rows.append([*(str(k) for k in key), len(part), len(mine), *(int(counts.get(str(k), 0)) for k in kinds)])
    rep.table([c.capitalize() for c in by] + ["Trials", "No swing", *(str(k).replace("_", " ") for k in kinds)], rows)


def section_zone(rep, results: pd.DataFrame) -> None:
    """The share of the throws' true crossings outside the strike zone, and what happened to those throws."""
    if "cross_in_zone" not in results or results["cross_in_zone"].isna().all():
        return
    rep.h(2, "Throws and the strike zone")
    rep.p("For every throw, the planner's own swing-start test (l⁻¹ on the start posture's branch, the designed "
          "terminal state, the whole-plan dynamics check) is applied to the ball's true crossing of the hitting plane, "
          "as if the estimate were perfect: the strike zone of section 4.2 for that throw. A throw outside it cannot "
          "be batted by this swing whatever the estimator does.")
    rows = []
    for label, part in _groups(results):
        known = part[part["cross_in_zone"].notna()]
        outside = known[~known["cross_in_zone"].astype(bool)]
        inside = known[known["cross_in_zone"].astype(bool)]
        reasons = outside["cross_refusal_kind"].astype(str).value_counts()
        share = len(outside) / len(known) if len(known) else math.nan
        rows.append([label, len(known), f"{len(outside)} ({100 * share:.1f} %)",
                     ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in reasons.items()) or "—",
                     f"{100 * inside['hit'].astype(bool).mean():.1f} %" if len(inside) else "—",
                     f"{int(outside['hit'].astype(bool).sum())}"])
    rep.table(["Group", "Throws", "True crossing outside the zone", "Why outside", "Success of throws inside",
               "Batted although outside"], rows)


def exit_figure(results: pd.DataFrame, path: Path) -> Path:
    """Exit directions coloured by speed with the fair wedge, and exit-speed histograms of batted balls."""
    plt = pyplot()
    contact = results[results["contact"].astype(bool)] if "contact" in results else results.iloc[:0]
    fig, (ax, hist) = plt.subplots(1, 2, figsize=(11, 4.4))
    if len(contact):
        sc = ax.scatter(contact.exit_azimuth, contact.exit_elevation, c=contact.exit_speed, s=6, cmap="viridis",
                        vmin=0.0, vmax=max(float(np.nanmax(contact.exit_speed)), 1.0))
        fig.colorbar(sc, ax=ax, label="exit speed (m/s)")
    ax.add_patch(plt.Rectangle((-45, -30), 90, 90, fill=False, linestyle="--", color="k", label="fair wedge"))
    ax.set_xlabel("exit azimuth (°, 0 = toward the pitcher)")
    ax.set_ylabel("exit elevation (°)")
    ax.set_xlim(-180, 180)
    ax.set_ylim(-90, 90)
    ax.legend(loc="lower left", fontsize=8)
    ax.grid(alpha=0.3)
    bins = np.linspace(0.0, 20.0, 41)
    for label, part in _groups(results):
        batted = pd.to_numeric(part[part["hit"].astype(bool)].exit_speed, errors="coerce").dropna()
        if len(batted):
            hist.hist(batted, bins=bins, histtype="step", label=f"{label} (median {batted.median():.1f})")
    hist.set_xlabel("exit speed of batted balls (m/s)")
    hist.set_ylabel("trials")
    hist.legend(fontsize=6)
    hist.grid(alpha=0.3)
    fig.tight_layout()
    return save(fig, path)


def timing_figure(results: pd.DataFrame, path: Path) -> Path:
    """Histograms of contact time − planned impact per group (ms), with the paper's ±48 ms."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(9, 4))
    bins = np.arange(-60.5, 61.5, 1.0)
    for label, part in _groups(results):
        values = pd.to_numeric(part[part["contact"].astype(bool)].timing_error, errors="coerce").dropna() * 1e3
        if len(values):
            ax.hist(values.clip(-60, 60), bins=bins, histtype="step", label=f"{label} (median {values.median():+.0f})")
    for edge in (-48, 48):
        ax.axvline(edge, color="k", linestyle="--", linewidth=0.8)
    ax.set_xlabel("contact time − planned impact (ms; clipped at ±60)")
    ax.set_ylabel("trials")
    ax.legend(fontsize=6)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return save(fig, path)


def section_levels(rep, results: pd.DataFrame, field: str) -> None:
    """Success across the levels of a swept field (e.g. the frame-loss rate) per estimator, each level paired
    with the first on the same throws (exact McNemar on the discordant throws)."""
    from .stats import mcnemar_exact, wilson_ci

    column = condition_column(field)
    if column not in results:
        return
    rep.h(2, f"Success against {field}")
    rep.p(f"Every level of {field} saw the same throws and the same noise draws (the seed and the throw decide "
          "them), so each level is compared with the first throw by throw: ↑ = batted at this level and not at the "
          "first, ↓ = the reverse; exact McNemar p-value on those discordant throws.")
    by = [c for c in ("estimator", "variant") if c in results.columns and results[c].nunique() > 1]
    rows = []
    for key, part in results.groupby(by, sort=False) if by else [((), results)]:
        key = key if isinstance(key, tuple) else (key,)
        levels = list(pd.unique(part[column]))
        first = part[part[column] == levels[0]].set_index("throw_id")["hit"].astype(float)
        for level in levels:
            mine = part[part[column] == level].set_index("throw_id")["hit"].astype(float)
            lo, hi = wilson_ci(int(mine.sum()), len(mine))
            paired = first.index.intersection(mine.index)
            test = mcnemar_exact(first.loc[paired], mine.loc[paired])
            versus = ("—" if level == levels[0] else
                      f"{100 * test['diff']:+.1f} pp ({test['b01']}↑ {test['b10']}↓), p {_p(test['p_value'])}")
            rows.append([*(str(k) for k in key), str(level), len(mine), int(mine.sum()),
                         f"{100 * mine.mean():.1f} %", f"[{100 * lo:.1f}, {100 * hi:.1f}]", versus])
    rep.table([c.capitalize() for c in by] + [field, "Trials", "Batted", "Success", "95 % CI (%)",
                                              f"vs {field} = first level, same throws"], rows)


def _p(p: float) -> str:
    return "<0.001" if p < 0.001 else f"{p:.3f}"


def section_bound_scale(rep, results: pd.DataFrame) -> None:
    """Ruckig's acceleration/jerk bound scale per group: the lowest on time, found at each swing start."""
    if "bound_scale" not in results or "variant" not in results:
        return
    ruckig = results[(results["variant"].astype(str) == "ruckig") & results["swung"].astype(bool)]
    if ruckig.empty:
        return
    rep.h(2, "Ruckig's bounds")
    rep.p("The jerk-limited swing targets the same terminal state (q_b, c_v, c_a) as the polynomials. Its "
          "acceleration and jerk bounds are the limits profile's scaled uniformly to the lowest scale that still "
          "reaches that state within the swing time, found at each swing start by bisection: a fixed-duration "
          "Ruckig profile uses its bounds fully, so the lowest feasible bounds give the gentlest jerk-limited swing "
          "that arrives on time. A re-plan that would end late is not taken (the on-time plan is kept).")
    rows = [[label, len(part), _med(part.bound_scale, 1, 3), _range(part.bound_scale, 1, 3)]
            for label, part in _groups(ruckig)]
    rep.table(["Group", "Swings", "Bound scale (median)", "5–95 %"], rows)


PARETO_FIGURE = "pareto_bat_speed_torque.png"


def section_pareto(rep, results: pd.DataFrame, out_dir: Path) -> list[Path]:
    """Bat speed at contact against peak torque use per variant over the swept desired bat speed."""
    column = condition_column("planner.bat_speed")
    if column not in results or results[column].nunique() < 2 or "variant" not in results:
        return []
    rep.h(2, "Bat speed against torque use")
    rep.p("The terminal state designed for 3 to 8 m/s at the hitting point, per trajectory generator, on the same "
          "throws: the median bat speed at contact (of the contacts) against the median peak |τ|/τ_max over the "
          "joints (of the swings), with the success rate. Further right costs more torque for the same speed.")
    sweep = results[results[column].notna()]
    rows, points = [], {}
    for (variant, speed), part in sweep.groupby(["variant", column], sort=True):
        swung = part[part.swung.astype(bool)]
        contact = part[part.contact.astype(bool)]
        tau = swung[[c for c in TAU_RATIO_COLUMNS if c in part.columns]].max(axis=1)
        bat = pd.to_numeric(contact.bat_speed_at_contact, errors="coerce")
        points.setdefault(variant, []).append((float(tau.median()), float(bat.median()), float(speed)))
        rows.append([variant, f"{speed:g}", len(part), f"{100 * part.hit.astype(bool).mean():.1f} %",
                     _med(bat), _med(tau, 1, 3), _med(swung.torque_rate_jump_start, 1, 0),
                     _med(swung.rms_jerk_qd, 1, 0)])
    rep.table(["Variant", "Designed bat speed (m/s)", "Trials", "Success", "Bat speed at contact (m/s)",
               "Peak |τ|/τ_max", "Torque-rate jump at start (N m/s)", "RMS jerk (rad/s³)"], rows)
    path = pareto_figure(points, out_dir / PARETO_FIGURE)
    rep.image(path, "Bat speed at contact against peak torque use, per trajectory generator, over the designed bat "
                    "speed (labels, m/s)")
    return [path]


def pareto_figure(points: dict[str, list[tuple[float, float, float]]], path: Path) -> Path:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 5))
    for variant, pts in points.items():
        pts = sorted(pts, key=lambda p: p[2])
        ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", label=variant)
        for tau, bat, speed in pts:
            ax.annotate(f"{speed:g}", (tau, bat), textcoords="offset points", xytext=(4, -10), fontsize=7)
    ax.set_xlabel("peak |τ|/τ_max over the joints (median of the swings)")
    ax.set_ylabel("bat speed at contact (m/s, median of the contacts)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    return save(fig, path)
