"""The paper's setup among a report's rows: the first run's paper swing on human-like throws (its main conditions,
one per estimator) and its success on the throws whose true hitting point lies in the strike zone."""

from __future__ import annotations

from dataclasses import dataclass

import pandas as pd

from ..experiments.rows import condition_columns
from .studies import (
    IN_ZONE_TARGET,
    MODE,
    PAPER_MODE,
    REPEATS,
    SHIFT,
    Rate,
    Target,
    levels,
    paper_swing,
    rate_of,
    rate_target,
)


def first_run(frame: pd.DataFrame) -> pd.DataFrame:
    """The rows of the report's first run (load_runs' `run` column; the main study: `make reproduce`'s paper sweep),
    or every row when the frame names no runs."""
    if "run" not in frame or frame.empty:
        return frame
    return frame[frame["run"] == frame["run"].iloc[0]]


def human_like(frame: pd.DataFrame) -> pd.DataFrame:
    """The rows on the first run's throws (its throw sets: the paper sweep's human-like throws, which the printed
    c_v, restitution and Pareto runs share); without throw sets, the rows that are not the breaking-ball study's (a
    swept planner.mode with a true shift)."""
    if "throw_set" in frame and "run" in frame and not frame.empty:
        return frame[frame["throw_set"].isin(set(first_run(frame)["throw_set"]))]
    if MODE not in frame or SHIFT not in frame:
        return frame
    return frame[~(frame[MODE].notna() & pd.to_numeric(frame[SHIFT], errors="coerce").notna())]


def main_frame(frame: pd.DataFrame, every_variant: bool = False) -> pd.DataFrame:
    """The rows of the paper's swing on human-like throws: the first run's (hybrid where a mode is swept; quintic where
    present, unless `every_variant`) at the first level of every other field it sweeps but the estimator."""
    frame = first_run(human_like(frame))
    if every_variant:
        if MODE in frame and frame[MODE].notna().any():
            frame = frame[frame[MODE].astype(str) == PAPER_MODE]
    else:
        frame = paper_swing(frame)
    for col in condition_columns(frame.columns):
        if col in REPEATS or col == MODE or frame[col].isna().all():
            continue
        frame = frame[frame[col] == levels(frame[col])[0]]
    return frame


def main_conditions(frame: pd.DataFrame) -> list[tuple[str, pd.DataFrame]]:
    """The report's main conditions: main_frame's rows, one per estimator, the paper's RLS first."""
    frame = main_frame(frame)
    if "estimator" not in frame:
        return [("all trials", frame)] if len(frame) else []
    names = sorted(pd.unique(frame["estimator"].astype(str)), key=lambda e: (e != "rls", e != "kalman", e))
    label = {"rls": "RLS (the paper's setup)", "kalman": "Kalman filter"}
    return [(label.get(e, e), frame[frame["estimator"].astype(str) == e]) for e in names]


@dataclass(frozen=True)
class ZoneRate:
    """The paper's swing on human-like throws: success among the throws whose true crossing is in the strike
    zone, beside the overall rate."""

    condition: str
    in_zone: Rate
    overall: Rate
    target: Target


def zone_rates(frame: pd.DataFrame) -> list[ZoneRate]:
    if "cross_in_zone" not in frame or frame["cross_in_zone"].isna().all():
        return []
    out = []
    for label, part in main_conditions(frame):
        inside = part[part["cross_in_zone"].fillna(False).astype(bool)]
        rate = rate_of(inside)
        out.append(ZoneRate(label, rate, rate_of(part),
                            rate_target(f"{label}, throws in the zone", IN_ZONE_TARGET, rate)))
    return out
