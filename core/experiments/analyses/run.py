"""All the section-4 analyses for the chosen variants, the paper's numbers beside batbot's, and the outputs.
"""

from __future__ import annotations

import json
import multiprocessing
import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path

import pandas as pd

from batbot.core import __version__

from ...atomic import write_atomic
from ...config import ExperimentConfig
from ...errors import InputError
from ...planning.generators import VARIANTS
from ...world.robot import Robot
from .common import ANALYSES, Resolution, cm
from .plots import (
    plot_strike_zone,
    plot_swing_torque_overlay,
    plot_swing_torques,
    plot_timing_tolerance,
    plot_trackable_region,
)
from .swing import SwingTorques, swing_torques
from .timing import TimingTolerance, timing_throws, timing_tolerance
from .timing_rows import timing_rows
from .track import TrackableRegion, trackable_region
from .zone import StrikeZone, strike_zone

# ---------------------------------------------------------------------------------------------------
# All of them, the comparison with the paper, and the outputs
# ---------------------------------------------------------------------------------------------------


@dataclass
class AnalysisResults:
    """Results per analysis and variant (absent analyses are empty dicts)."""

    config_name: str = ""
    robot_profile: str = ""
    quick: bool = False
    swing: dict[str, SwingTorques] = field(default_factory=dict)
    zone: dict[str, StrikeZone] = field(default_factory=dict)
    track: dict[str, TrackableRegion] = field(default_factory=dict)
    timing: dict[str, TimingTolerance] = field(default_factory=dict)
    robot: Robot | None = field(default=None, repr=False)

    def runtimes(self) -> dict[str, dict[str, float]]:
        return {name: {v: r.elapsed for v, r in getattr(self, name).items()} for name in ANALYSES}


def parse_selection(which: str, variant: str) -> tuple[list[str], list[str]]:
    """`which` (all or a comma list of swing, zone, track, timing) and `variant` (all, or one of VARIANTS)."""
    allowed = f"use all or a comma list of {', '.join(ANALYSES)}"
    names = list(ANALYSES) if which == "all" else [w.strip() for w in which.split(",")]
    if "" in names:  # "swing,,zone", "swing,": a slip, not a shorter list
        raise InputError("--which", f"{which!r} has an empty item (item {names.index('') + 1}); {allowed}")
    bad = [w for w in names if w not in ANALYSES]
    if bad:
        raise InputError("--which", f"{which!r} is not allowed ({bad[0]!r} is not an analysis); {allowed}")
    twice = [w for w in names if names.count(w) > 1]
    if twice:
        raise InputError("--which", f"{which!r} names {twice[0]!r} twice; {allowed}")
    if variant == "all":
        return names, list(VARIANTS)
    if variant in VARIANTS:
        return names, [variant]
    raise InputError("--variant", f"{variant!r} is not allowed; use all or one of {', '.join(VARIANTS)}")


def run_analyses(config: ExperimentConfig, which: str = "all", variant: str = "all", quick: bool = False,
                 progress: Callable[[str, float], None] | None = None, workers: int | None = None) -> AnalysisResults:
    """Run the selected analyses for the selected variants on `config`'s robot and planner: each (analysis, variant)
    is independent, so they run side by side on `workers` processes (default: one per core; 1: in this process),
    the longest first. The results are the same either way (each is a function of the config alone)."""
    names, variants = parse_selection(which, variant)
    robot = Robot(config.robot_profile)
    out = AnalysisResults(config.name, robot.limits.name, quick, robot=robot)
    jobs = [(name, v) for v in variants for name in names]  # the results' order, whatever order they finish in
    workers = min(len(jobs), workers or os.cpu_count() or 1)
    config_json = config.model_dump_json()
    done: dict[tuple[str, str], object] = {}
    if workers <= 1:
        for k, (name, v) in enumerate(jobs):
            if progress:
                progress(f"{name} {v}", k / len(jobs))
            done[(name, v)] = run_analysis(config_json, name, v, quick, robot)
    else:
        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            futures = {pool.submit(run_analysis, config_json, name, v, quick): (name, v)
                       for name, v in sorted(jobs, key=_expected_cost, reverse=True)}
            for k, future in enumerate(as_completed(futures)):
                done[futures[future]] = future.result()
                if progress:
                    progress(f"{' '.join(futures[future])} done", (k + 1) / len(jobs))
    for name, v in jobs:
        getattr(out, name)[v] = done[(name, v)]
    return out


def run_analysis(config_json: str, name: str, variant: str, quick: bool, robot: Robot | None = None):
    """One analysis (swing, zone, track or timing) of one variant, for `config_json` (a process pool's job)."""
    config = ExperimentConfig.model_validate_json(config_json)
    robot = robot or Robot(config.robot_profile)
    res = Resolution.quick() if quick else Resolution()
    pc = config.planner
    if name == "swing":
        return swing_torques(robot, pc, variant)
    if name == "zone":
        return strike_zone(robot, pc, variant, res)
    if name == "track":
        return trackable_region(robot, pc, variant, res)
    return timing_tolerance(robot, pc, variant, res, outcome=config.outcome,
                            throw_velocities=timing_throws(config, res.timing_throws))


def _expected_cost(job: tuple[str, str]) -> tuple[int, int]:
    """Rough order of the analyses' cost (the strike zone and the trackable region dominate; Ruckig's most)."""
    name, variant = job
    return {"zone": 3, "track": 2, "timing": 1, "swing": 0}[name], int(variant == "ruckig")


COMPARISON_FILE = "comparison.json"  # the typed rows, read back by `batbot report --include`


@dataclass(frozen=True)
class Bound:
    """What sets one section-4 number: `by` names it (a limit of the swing, e.g. "q5 range", or the cut-off), and
    `cutoff` is True when a rule of the analysis (a cap, a window, an allowance it chose) sets the number rather
    than the swing: the number is then a bound on the swing's own value, not a measurement of it."""

    by: str
    cutoff: bool = False

    def mark(self) -> str:
        """"†" for a number an analysis cut-off sets, "" otherwise (the reports' mark)."""
        return "†" if self.cutoff else ""


@dataclass(frozen=True)
class ComparisonRow:
    """One section-4 figure of the paper beside batbot's, one formatted value per variant analysed, and per variant
    what bounds it."""

    quantity: str
    paper: str
    values: dict[str, str]  # variant -> value with its unit ("—" where the analysis did not run)
    note: str
    bounds: dict[str, Bound] = field(default_factory=dict)  # variant -> what sets its value (absent: not stated)
    headline: bool = False  # one of the few rows the report's summary gives as section 4's answer

    def value(self, variant: str) -> str:
        """The value of `variant` with the cut-off mark "†" when an analysis cut-off sets it."""
        bound = self.bounds.get(variant)
        return self.values[variant] + (f" {bound.mark()}" if bound is not None and bound.cutoff else "")


def paper_comparison(results: AnalysisResults) -> list[ComparisonRow]:
    """The paper's section-4 figures beside batbot's, formatted with units, for every variant analysed."""
    rows: list[ComparisonRow] = []
    variants = [v for v in VARIANTS if any(v in getattr(results, a) for a in ANALYSES)]

    def row(quantity: str, paper: str, values: dict[str, str], note: str,
            bounds: dict[str, Bound] | None = None, headline: bool = False) -> None:
        bounds = bounds or {}
        rows.append(ComparisonRow(quantity, paper, {v: values.get(v, "—") for v in variants}, note,
                                  {v: bounds[v] for v in variants if v in bounds}, headline))

    zone = results.zone
    if zone:
        ext = {v: z.extent() for v, z in zone.items()}
        lines = {v: z.through_nominal() for v, z in zone.items()}
        plane_x = next(iter(zone.values())).plane_x
        for line, quantity, paper, axis in (("vertical", "height", "about 100 cm", "vertical (y"),
                                            ("horizontal", "width", "about 60 cm", "horizontal (z")):
            row(f"strike zone {quantity} through the nominal point", paper,
                {v: cm(ls[line]["length"]) for v, ls in lines.items()},
                f"the contiguous in-zone segment of the {axis} = nominal) line through the nominal hitting point on "
                f"the plane x = {plane_x:.2f} m, each end bisected to 1 mm by the zone's verdict; bounded by: the "
                "verdict of the first refused point beyond each end",
                {v: Bound(z.line_bound(line)) for v, z in zone.items()}, headline=True)
        radial = {v: z.radial_width() for v, z in zone.items()}
        row("strike zone radial width (the band around the elbow)", "— (the paper's zone is a box)",
            {v: f"{cm(lines[v]['radial']['length'])} through the nominal point; median {cm(r['median'])} over "
                f"{r['span_deg']:.0f}° of angles" for v, r in radial.items()},
            "contiguous in L on the ray from the elbow point through the nominal point (bisected to 1 mm); and the "
            "median over the polar grid's angles of the zone's radial extent",
            {v: Bound(z.line_bound("radial")) for v, z in zone.items()})
        edges = {v: "; ".join(f"{edge}: {max(c, key=c.get)}" for edge, c in sorted(z.edge_bounds().items()))
                 for v, z in zone.items()}
        row("strike zone bounding box (height × width)", "(100 × 60 cm is the paper's zone itself)",
            {v: f"{cm(e['height'])} × {cm(e['width'])}" for v, e in ext.items()},
            "z and y extent of the zone's grid points on the plane: the box around a C-shaped band, not the "
            "zone's size", {v: Bound(edges[v]) for v in zone})
        row("strike zone area", "(≤ 0.6 m², the 100 × 60 cm box)", {v: f"{e['area']:.2f} m²" for v, e in ext.items()},
            "sum of the zone's polar grid cells on the plane", {v: Bound(edges[v]) for v in zone})
        row("what bounds the strike zone", "the limits of eq. 15 (not itemised)", edges,
            "most frequent limit among the refused grid points next to the zone, per edge",
            {v: Bound(edges[v]) for v in zone})
        extra = {v: z.points[z.points.on_plane & z.points.accepted & ~z.points.in_zone] for v, z in zone.items()}
        if any(len(e) for e in extra.values()):
            acc = {v: z.extent("accepted") for v, z in zone.items()}
            row("zone as the planner accepts it (height × width)", "—",
                {v: f"{cm(a['height'])} × {cm(a['width'])}; {len(extra[v])} points late or beyond a limit"
                 for v, a in acc.items()},
                "bounding box; planner.py accepts late Ruckig plans and checks the plan every 5 ms only; "
                "such points are not in the zone above", {v: Bound(edges[v]) for v in zone})
    track = results.track
    if track:
        first = next(iter(track.values()))
        for speed in first.speeds:
            bounds = {v: Bound(*t.circle_bound("hybrid", speed)) for v, t in track.items()}
            row(f"trackable distance along the circle ({speed:g} m/s)",
                "about 40 cm" if speed == first.speed else "— (the paper: 2 m/s only)",
                {v: t.circle_text("hybrid", speed) for v, t in track.items()},
                f"hybrid; mean of the two tangential rays per start point; ≥ (†): a ray reaches {speed:g} m/s × t_b "
                f"= {cm(speed * first.t_b)}, the farthest the point moves in the swing at that speed", bounds,
                headline=speed in (first.speed, first.speeds[-1]))
        top = first.speeds[-1]
        row("what bounds the trackable region", "range limits (q5) or the time limit, not velocity/torque",
            {v: "; ".join(f"{speed:g} m/s: " + ", ".join(f"{b} {n}" for b, n in t.bounds("hybrid", speed).items())
                          for speed in t.speeds) for v, t in track.items()},
            f"hybrid, rays per bound at each speed; bounded by: the limits at {top:g} m/s",
            {v: Bound(", ".join(t.bounds("hybrid", top)), any(t.select("hybrid", top).at_time_limit))
             for v, t in track.items()})
        if {"sw", "ht"} <= set(first.modes):
            n_dir = {m: len(first.select(m)) // len(first.starts) for m in first.modes}
            row(f"trackable distance along the circle by mode (sw at {first.speed:g}, ht at {top:g} m/s)",
                "— (the paper: SW alone follows no change; the hybrid is its answer)",
                {v: f"sw: {t.circle_text('sw')}; ht: {t.circle_text('ht', top)}; ht − hybrid ≤ "
                    f"{1e3 * t.mode_difference('ht', 'hybrid'):.1f} mm on every ray" for v, t in track.items()},
                f"sw: every joint fixed at swing start (1 mm tracking tolerance); ht: every joint re-planned; "
                f"{n_dir['sw']} and {n_dir['ht']} directions per start point (hybrid {n_dir['hybrid']}), "
                f"speeds {', '.join(f'{x:g}' for x in first.speeds)} m/s",
                {v: Bound(f"sw: {t.circle_bound('sw')[0]}; ht: {t.circle_bound('ht', top)[0]}",
                          t.circle_bound("ht", top)[1]) for v, t in track.items()})
    for r in timing_rows(results.timing):
        row(r.quantity, r.paper, r.values, r.note, {v: Bound(*by) for v, by in r.by.items()}, r.headline)
    swing = results.swing
    if swing:
        row("peak torque use in the 10 cm swing", "below the limits, with a margin",
            {v: f"{100 * s.peak_torque_use:.0f} % (planner's checker: "
                f"{100 * max(s.planner_usage.torque.max(), s.planner_usage.j23_motor):.0f} %)"
             for v, s in swing.items()},
            "max |τ|/τ_max over joints and the J2/J3 motor coupling, commanded swing + follow-through; the "
            "checker's peaks also cover the look-ahead samples of each re-plan",
            {v: Bound("the commanded swing (eq. 17)") for v in swing})
        row("peak velocity use in the 10 cm swing", "—",
            {v: f"{100 * s.peak_velocity_use:.0f} %" for v, s in swing.items()}, "max |q̇|/ω_max",
            {v: Bound("the commanded swing") for v in swing})
    return rows


# ---- outputs -------------------------------------------------------------------------------------


def _parquet(df: pd.DataFrame, path: Path) -> Path:
    return write_atomic(path, lambda p: df.to_parquet(p, index=False))

def summary(results: AnalysisResults) -> dict:
    """The headline numbers and runtimes as plain JSON-able data."""
    out: dict = {"batbot": __version__, "config": results.config_name, "robot_profile": results.robot_profile,
                 "quick": results.quick, "runtime_s": results.runtimes()}
    for v, z in results.zone.items():
        out.setdefault("zone", {})[v] = {"through_nominal": z.through_nominal(), "radial_width": z.radial_width(),
                                         "bounding_box": z.extent(), **z.extent(),
                                         "accepted_by_planner": z.extent("accepted"),
                                         "projected_all_planes": z.projected_extent(), "edge_bounds": z.edge_bounds(),
                                         "refusals_on_plane": z.refusals()}
    for v, t in results.track.items():
        out.setdefault("track", {})[v] = {"along_circle": t.along_circle(), "bounds": t.bounds(), "cap": t.cap,
                                          "per_mode_speed": t.table(), "speeds": list(t.speeds), "modes": list(t.modes),
                                          "ht_minus_hybrid_max": t.mode_difference("ht", "hybrid"),
                                          "starts": {k: s.tolist() for k, s in t.starts.items()}}
    for v, t in results.timing.items():
        out.setdefault("timing", {})[v] = {"point": t.point.tolist(), "readings": {
            d.name: {**{k: (str(x) if k.startswith("limit") else float(x)) for k, x in
                        t.at(0.0, d.name)[["tolerance", "dt_minus", "dt_plus", "limit_minus", "limit_plus"]].items()},
                     "plateau_end_deg": t.plateau_end(d.name), "cutoff": d.cutoff} for d in t.definitions},
            "allowance_for_48_ms": t.allowance_for(0.048)}
    for v, s in results.swing.items():
        out.setdefault("swing", {})[v] = {"peak_torque_use": s.peak_torque_use,
                                          "peak_velocity_use": s.peak_velocity_use,
                                          "planner_torque_use": s.planner_usage.torque.tolist(),
                                          "planner_j23_use": s.planner_usage.j23_motor, "violations": s.violations,
                                          "bat_speed_peak": s.bat_speed_peak}
    return out


def write_results(results: AnalysisResults, out: Path, robot: Robot | None = None) -> list[Path]:
    """Per analysis a Parquet table (all variants, a `variant` column) and a PNG; plus comparison.csv and
    summary.json. Every file is written atomically."""
    out = Path(out)
    paths = []
    if results.swing:
        paths.append(_parquet(pd.concat([s.series for s in results.swing.values()]), out / "swing_series.parquet"))
        paths.append(_parquet(pd.concat([s.peaks for s in results.swing.values()]), out / "swing_peaks.parquet"))
        paths.append(plot_swing_torques(results.swing, out / "swing_torques.png"))
        paths.append(plot_swing_torque_overlay(results.swing, out / "swing_torques_overlay.png"))
    if results.zone:
        paths.append(_parquet(pd.concat([z.points for z in results.zone.values()]), out / "strike_zone.parquet"))
        paths.append(_parquet(pd.concat([z.lines for z in results.zone.values()]), out / "strike_zone_lines.parquet"))
        paths.append(_parquet(pd.concat([z.radial_extents().assign(variant=v) for v, z in results.zone.items()]),
                              out / "strike_zone_radial.parquet"))
        paths.append(plot_strike_zone(results.zone, out / "strike_zone.png"))
    if results.track:
        paths.append(_parquet(pd.concat([t.rays for t in results.track.values()]), out / "trackable_region.parquet"))
        paths.append(plot_trackable_region(results.track, robot or results.robot, out / "trackable_region.png"))
    if results.timing:
        paths.append(_parquet(pd.concat([t.table for t in results.timing.values()]), out / "timing_tolerance.parquet"))
        paths.append(_parquet(pd.concat([t.allowances for t in results.timing.values()]),
                              out / "timing_allowances.parquet"))
        if any(len(t.throws) for t in results.timing.values()):
            paths.append(_parquet(pd.concat([t.throws for t in results.timing.values()]),
                                  out / "timing_throws.parquet"))
        paths.append(plot_timing_tolerance(results.timing, out / "timing_tolerance.png"))
    comparison = paper_comparison(results)
    paths.append(write_atomic(out / COMPARISON_FILE, lambda p: p.write_text(
        json.dumps([asdict(r) for r in comparison], indent=2, ensure_ascii=False), encoding="utf-8")))
    wide = pd.DataFrame([{"quantity": r.quantity, "paper": r.paper, **{v: r.value(v) for v in r.values},
                          **{f"{v} bounded by": b.by for v, b in r.bounds.items()}, "note": r.note}
                         for r in comparison])
    paths.append(write_atomic(out / "comparison.csv", lambda p: wide.to_csv(p, index=False)))
    text = json.dumps(summary(results), indent=2, default=float)
    paths.append(write_atomic(out / "summary.json", lambda p: p.write_text(text)))
    return paths


def read_comparison(path: Path) -> list[ComparisonRow]:
    """The rows `write_results` wrote to comparison.json; InputError when the file is not such a list."""
    try:
        records = json.loads(Path(path).read_text(encoding="utf-8"))
        return [ComparisonRow(str(r["quantity"]), str(r["paper"]), {str(k): str(v) for k, v in r["values"].items()},
                              str(r["note"]), {str(k): Bound(str(b["by"]), bool(b["cutoff"]))
                                               for k, b in r.get("bounds", {}).items()}, bool(r.get("headline", False)))
                for r in records]
    except (OSError, ValueError, TypeError, KeyError, AttributeError) as exc:
        raise InputError(str(path), f"not a comparison written by batbot analyze ({type(exc).__name__}: {exc})") \
            from None
