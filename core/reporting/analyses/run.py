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
from .common import ANALYSES, Resolution, cm, ms
from .plots import (
    plot_strike_zone,
    plot_swing_torque_overlay,
    plot_swing_torques,
    plot_timing_tolerance,
    plot_trackable_region,
)
from .swing import SwingTorques, swing_torques
from .timing import TimingTolerance, timing_tolerance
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
    return timing_tolerance(robot, pc, variant, res, margin=config.outcome.window_after)


def _expected_cost(job: tuple[str, str]) -> tuple[int, int]:
    """Rough order of the analyses' cost (the strike zone and the trackable region dominate; Ruckig's most)."""
    name, variant = job
    return {"zone": 3, "track": 2, "timing": 1, "swing": 0}[name], int(variant == "ruckig")


def _edge(w: pd.Series, side: str) -> str:
    value = w[f"dt_{side}"]
    limit = w[f"limit_{side}"]
    text = f"{'−' if side == 'minus' else '+'}{ms(abs(value))}"
    return text if limit == "swing" else f"{text} ({limit})"


COMPARISON_FILE = "comparison.json"  # the typed rows, read back by `batbot report --include`


@dataclass(frozen=True)
class ComparisonRow:
    """One section-4 figure of the paper beside batbot's, one formatted value per variant analysed."""

    quantity: str
    paper: str
    values: dict[str, str]  # variant -> value with its unit ("—" where the analysis did not run)
    note: str


def paper_comparison(results: AnalysisResults) -> list[ComparisonRow]:
    """The paper's section-4 figures beside batbot's, formatted with units, for every variant analysed."""
    rows: list[ComparisonRow] = []
    variants = [v for v in VARIANTS if any(v in getattr(results, a) for a in ANALYSES)]

    def row(quantity: str, paper: str, values: dict[str, str], note: str) -> None:
        rows.append(ComparisonRow(quantity, paper, {v: values.get(v, "—") for v in variants}, note))

    zone = results.zone
    if zone:
        ext = {v: z.extent() for v, z in zone.items()}
        plane_x = next(iter(zone.values())).plane_x
        row("strike zone height (seen from the pitcher)", "about 100 cm",
            {v: cm(e["height"]) for v, e in ext.items()},
            f"z extent of the zone's grid points on the hitting plane x = {plane_x:.2f} m")
        row("strike zone width (seen from the pitcher)", "about 60 cm", {v: cm(e["width"]) for v, e in ext.items()},
            "y extent on the same plane")
        row("strike zone area", "(≤ 0.6 m², the 100 × 60 cm box)", {v: f"{e['area']:.2f} m²" for v, e in ext.items()},
            "sum of the zone's polar grid cells on the plane")
        edges = {v: "; ".join(f"{edge}: {max(c, key=c.get)}" for edge, c in sorted(z.edge_bounds().items()))
                 for v, z in zone.items()}
        row("what bounds the strike zone", "the limits of eq. 15 (not itemised)", edges,
            "most frequent limit among the refused grid points next to the zone, per edge")
        extra = {v: z.points[z.points.on_plane & z.points.accepted & ~z.points.in_zone] for v, z in zone.items()}
        if any(len(e) for e in extra.values()):
            acc = {v: z.extent("accepted") for v, z in zone.items()}
            row("zone as the planner accepts it (height × width)", "—",
                {v: f"{cm(a['height'])} × {cm(a['width'])}; {len(extra[v])} points late or beyond a limit"
                 for v, a in acc.items()},
                "planner.py accepts late Ruckig plans and checks the plan every 5 ms only; "
                "such points are not in the zone above")
    track = results.track
    if track:
        cap = next(iter(track.values())).cap
        row("trackable distance along the circle (2 m/s)", "about 40 cm",
            {v: ", ".join(f"{k} {cm(d)}" for k, d in t.along_circle().items()) for v, t in track.items()},
            f"mean of the two tangential rays per start point; cap 2 m/s × t_b = {cm(cap)}")
        row("what bounds the trackable region", "range limits (q5) or the time limit, not velocity/torque",
            {v: ", ".join(f"{b} {n}" for b, n in t.bounds().items()) for v, t in track.items()},
            "rays per bound (time = the 2 m/s × t_b cap)")
    timing = results.timing
    if timing:
        margin = next(iter(timing.values())).margin
        for alpha, paper in ((0, "48 ms (≈ 20 % of t_b)"), (10, "48 ms"), (23, "48 ms (saturation)"), (45, "less")):
            row(f"timing tolerance at α = {alpha}° (ball early / late)", paper,
                {v: f"{ms(t.at(alpha).tolerance)} ({_edge(t.at(alpha), 'minus')} / {_edge(t.at(alpha), 'plus')})"
                 for v, t in timing.items()},
                f"eq. 20: min(|Δt−|, Δt+), contact during the swing (to t_b + {margin * 1e3:.0f} ms) with the ball on "
                "its approach; in brackets both edges and, when it is not the swing, what ends them")
        row("tolerance flat up to (saturation angle)", "23°",
            {v: f"{t.plateau_end():.0f}°" for v, t in timing.items()},
            "largest α up to which the tolerance stays within 5 % of its value at α = 0")
        row("bat speed at the planned impact", "about 6 m/s near the hitting point",
            {v: f"{t.bat_speed_at_impact:.2f} m/s" for v, t in timing.items()}, "of the planned contact point")
    swing = results.swing
    if swing:
        row("peak torque use in the 10 cm swing", "below the limits, with a margin",
            {v: f"{100 * s.peak_torque_use:.0f} % (planner's checker: "
                f"{100 * max(s.planner_usage.torque.max(), s.planner_usage.j23_motor):.0f} %)"
             for v, s in swing.items()},
            "max |τ|/τ_max over joints and the J2/J3 motor coupling, commanded swing + follow-through; the "
            "checker's peaks also cover the look-ahead samples of each re-plan")
        row("peak velocity use in the 10 cm swing", "—",
            {v: f"{100 * s.peak_velocity_use:.0f} %" for v, s in swing.items()}, "max |q̇|/ω_max")
    return rows


# ---- outputs -------------------------------------------------------------------------------------


def _parquet(df: pd.DataFrame, path: Path) -> Path:
    return write_atomic(path, lambda p: df.to_parquet(p, index=False))

def summary(results: AnalysisResults) -> dict:
    """The headline numbers and runtimes as plain JSON-able data."""
    out: dict = {"batbot": __version__, "config": results.config_name, "robot_profile": results.robot_profile,
                 "quick": results.quick, "runtime_s": results.runtimes()}
    for v, z in results.zone.items():
        out.setdefault("zone", {})[v] = {**z.extent(), "accepted_by_planner": z.extent("accepted"),
                                         "projected_all_planes": z.projected_extent(), "edge_bounds": z.edge_bounds(),
                                         "refusals_on_plane": z.refusals()}
    for v, t in results.track.items():
        out.setdefault("track", {})[v] = {"along_circle": t.along_circle(), "bounds": t.bounds(), "cap": t.cap,
                                          "starts": {k: s.tolist() for k, s in t.starts.items()}}
    for v, t in results.timing.items():
        a0 = t.at(0.0)
        out.setdefault("timing", {})[v] = {"tolerance_at_0": float(a0.tolerance), "dt_minus_at_0": float(a0.dt_minus),
                                           "dt_plus_at_0": float(a0.dt_plus), "plateau_end_deg": t.plateau_end(),
                                           "point": t.point.tolist()}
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
        paths.append(plot_strike_zone(results.zone, out / "strike_zone.png"))
    if results.track:
        paths.append(_parquet(pd.concat([t.rays for t in results.track.values()]), out / "trackable_region.parquet"))
        paths.append(plot_trackable_region(results.track, robot or results.robot, out / "trackable_region.png"))
    if results.timing:
        paths.append(_parquet(pd.concat([t.table for t in results.timing.values()]), out / "timing_tolerance.parquet"))
        paths.append(plot_timing_tolerance(results.timing, out / "timing_tolerance.png"))
    comparison = paper_comparison(results)
    paths.append(write_atomic(out / COMPARISON_FILE, lambda p: p.write_text(
        json.dumps([asdict(r) for r in comparison], indent=2, ensure_ascii=False), encoding="utf-8")))
    wide = pd.DataFrame([{"quantity": r.quantity, "paper": r.paper, **r.values, "note": r.note} for r in comparison])
    paths.append(write_atomic(out / "comparison.csv", lambda p: wide.to_csv(p, index=False)))
    text = json.dumps(summary(results), indent=2, default=float)
    paths.append(write_atomic(out / "summary.json", lambda p: p.write_text(text)))
    return paths


def read_comparison(path: Path) -> list[ComparisonRow]:
    """The rows `write_results` wrote to comparison.json; InputError when the file is not such a list."""
    try:
        records = json.loads(Path(path).read_text(encoding="utf-8"))
        return [ComparisonRow(str(r["quantity"]), str(r["paper"]), {str(k): str(v) for k, v in r["values"].items()},
                              str(r["note"])) for r in records]
    except (OSError, ValueError, TypeError, KeyError, AttributeError) as exc:
        raise InputError(str(path), f"not a comparison written by batbot analyze ({type(exc).__name__}: {exc})") \
            from None
