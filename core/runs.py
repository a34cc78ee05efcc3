"""Runs of many trials (`batbot simulate`): rows to Parquet, one MCAP per trial, strobe pictures.

Every output is written atomically (temporary name, then rename). The run's metadata (seed,
config hash, batbot and package versions) goes into the Parquet file's key-value metadata, and every row
names the code that computed it (core/provenance.py).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from batbot.core.atomic import write_atomic
from batbot.core.config import ExperimentConfig
from batbot.core.outcome import Outcome
from batbot.core.provenance import versions
from batbot.core.robot import Robot
from batbot.core.simulation import BatWorld
from batbot.core.stats import wilson_ci
from batbot.core.trial import Throw, TrialError, config_hash, row_header, run_trial
from batbot.core.trial_log import write_trial_log


def error_row(config: ExperimentConfig, throw: Throw, seed: int, message: str) -> dict:
    """The row of a trial that failed: its identity, outcome "error" and the message, every figure missing."""
    return {**row_header(config, throw, seed), "outcome": str(Outcome.ERROR), "hit": False, "contact": False,
            "swung": False, "error": message}


def run_one(config: ExperimentConfig, robot: Robot, world: BatWorld, throw: Throw, seed: int, out: Path | None,
            log: str, strobe: bool) -> dict:
    """One trial with its log and strobe; a TrialError becomes an error row."""
    try:
        outcome = run_trial(config, robot, throw, seed, keep_ticks=log != "none", world=world,
                            strobe_every=0.03 if strobe else None)
    except TrialError as exc:
        return error_row(config, throw, seed, str(exc))
    if out is not None and log != "none":
        meta = {"seed": seed, "throw_id": throw.throw_id, "trial_id": outcome.row["trial_id"],
                "versions": json.dumps(versions(), sort_keys=True)}
        write_trial_log(out / "logs" / f"{outcome.row['trial_id']}.mcap", outcome, config, robot, meta, log)
    if out is not None and strobe and outcome.strobe:
        from batbot.core.figures import strobe_sheet

        strobe_sheet(outcome.strobe, outcome.row, out / "strobe" / f"{outcome.row['trial_id']}.png")
    return outcome.row


def simulate(config: ExperimentConfig, throws: pd.DataFrame, seed: int, out: Path | None, log: str = "summary",
             strobe: bool = False, progress: Callable[[int], None] | None = None) -> pd.DataFrame:
    """Every throw once with `config`; returns the result rows (and writes them to out/results.parquet)."""
    robot = Robot(config.robot_profile)
    rows = []
    with BatWorld(robot, config.sim, config.ball) as world:
        for k, row in enumerate(throws.to_dict("records"), start=1):
            rows.append(run_one(config, robot, world, Throw.from_row(row), seed, out, log, strobe))
            if progress:
                progress(k)
    frame = pd.DataFrame(rows)
    if out is not None:
        write_results(frame, out / "results.parquet", {"seed": seed, "config_hash": config_hash(config),
                                                       "config": json.dumps(config.model_dump(mode="json"))})
    return frame


def write_results(frame: pd.DataFrame, path: Path, run_metadata: dict) -> Path:
    """Parquet with the run's metadata and the versions, atomically."""
    path.parent.mkdir(parents=True, exist_ok=True)
    table = pa.Table.from_pandas(frame, preserve_index=False)
    meta = dict(table.schema.metadata or {})
    meta[b"batbot"] = json.dumps({**run_metadata, "versions": versions()}, sort_keys=True).encode()
    table = table.replace_schema_metadata(meta)
    return write_atomic(path, lambda tmp: pq.write_table(table, tmp))


def summarize(frame: pd.DataFrame) -> dict:
    """The figures `batbot simulate` prints: success (batted balls) with its 95 % interval, the outcomes,
    the bat at contact, timing, torque."""
    n = len(frame)
    hits = int(frame.hit.sum())
    swung = int(frame.swung.sum())
    lo, hi = wilson_ci(hits, n)
    outcomes = frame["outcome"].value_counts()
    contact = frame[frame.contact.astype(bool)] if "contact" in frame else frame.iloc[:0]
    batted = frame[frame.hit]
    tau_cols = [c for c in frame.columns if c.startswith("peak_tau_ratio_")]
    median = (lambda part, col: float(part[col].median()) if len(part) and col in part else math.nan)  # noqa: E731
    return {
        "trials": n, "hits": hits, "success": hits / n if n else math.nan, "success_ci": (lo, hi),
        "swung": swung, "hits_of_swung": hits / swung if swung else math.nan,
        "outcomes": {str(o): int(outcomes.get(str(o), 0)) for o in Outcome},
        "bat_speed_at_contact": median(contact, "bat_speed_at_contact"),
        "bat_normal_speed": median(contact, "bat_normal_speed"),
        "exit_speed": median(batted, "exit_speed"),
        "peak_bat_speed": median(frame[frame.swung], "peak_bat_speed"),
        "timing_error": median(contact, "timing_error"),
        "abs_timing_error": float(contact.timing_error.abs().median()) if len(contact) else math.nan,
        "swing_start_delay": median(frame[frame.swung], "swing_start_delay"),
        "contact_cor": median(contact, "contact_cor"),
        "peak_tau_ratio": float(np.nanmedian(frame[frame.swung][tau_cols].max(axis=1))) if swung else math.nan,
    }
