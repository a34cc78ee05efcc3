"""Runs of many trials (`batbot simulate`): rows to Parquet, one MCAP per trial, strobe pictures.

Every output is written atomically (temporary name, then rename). The run's metadata (seed,
config hash, batbot and package versions) goes into the Parquet file's key-value metadata, and every row
names the code that computed it (core/provenance.py).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from ..atomic import write_atomic
from ..config import ExperimentConfig
from ..provenance import versions
from ..world.robot import Robot
from ..world.simulation import BatWorld
from .executor import DEFAULT_IMAGE_RATE_HZ, SIMULATE_LOGS, execute_trial, log_policy
from .rows import units
from .trial import Throw, config_hash


def simulate(config: ExperimentConfig, throws: pd.DataFrame, seed: int, out: Path | None, log: str = "summary",
             strobe: bool = False, progress: Callable[[int], None] | None = None,
             image_rate_hz: float = DEFAULT_IMAGE_RATE_HZ) -> pd.DataFrame:
    """Every throw once with `config`; returns the result rows (and writes them to out/results.parquet).
    `log`: which MCAPs (SIMULATE_LOGS: all, summary, none), with both cameras' images at `image_rate_hz`
    (0: none); a trial that fails is an error row."""
    policy = log_policy(log, SIMULATE_LOGS).with_images(image_rate_hz)
    robot = Robot(config.robot_profile)
    rows = []
    with BatWorld(robot, config.sim, config.ball) as world:
        for k, row in enumerate(throws.to_dict("records"), start=1):
            rows.append(execute_trial(config, robot, world, Throw.from_row(row), seed, out, policy, strobe))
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
    meta[b"batbot.units"] = json.dumps({c: u for c, u in units().items() if c in frame.columns}).encode()
    table = table.replace_schema_metadata(meta)
    return write_atomic(path, lambda tmp: pq.write_table(table, tmp))
