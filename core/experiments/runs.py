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
from ..provenance import environment, environment_hash, versions
from ..throws.files import throw_records
from ..world.robot import Robot
from ..world.simulation import BatWorld
from .executor import DEFAULT_IMAGE_RATE_HZ, SIMULATE_LOGS, execute_trial, log_policy
from .rows import field_metadata, undeclared_columns, units
from .run_folder import claim
from .trial import Throw, config_hash


def simulate(config: ExperimentConfig, throws: pd.DataFrame, seed: int, out: Path | None, log: str = "summary",
             strobe: bool = False, progress: Callable[[int], None] | None = None,
             image_rate_hz: float = DEFAULT_IMAGE_RATE_HZ, overwrite: bool = False) -> pd.DataFrame:
    """Every throw once with `config`; returns the result rows (and writes them to out/results.parquet).
    `log`: which MCAPs (SIMULATE_LOGS: all, summary, none), with both cameras' images at `image_rate_hz`
    (0: none); a trial that fails is an error row. `out` must be free or this run's (run_folder.claim; `overwrite`
    replaces another run's). A file that cannot be written stops the run with an OutputError: the logs written
    before it stay whole, no results table is written, and the same command again gives the same rows."""
    policy = log_policy(log, SIMULATE_LOGS).with_images(image_rate_hz)
    records = throw_records(throws)
    if out is not None:
        claim(out, {"command": "simulate", "config_hash": config_hash(config), "seed": int(seed), "n": len(records),
                    "throw_set": throws.attrs.get("throw_set", ""), "log": log, "image_rate_hz": float(image_rate_hz),
                    "strobe": bool(strobe)}, overwrite)
    robot = Robot(config.robot_profile)
    rows = []
    with BatWorld(robot, config.sim, config.ball) as world:
        for k, row in enumerate(records, start=1):
            rows.append(execute_trial(config, robot, world, Throw.from_row(row), seed, out, policy, strobe))
            if progress:
                progress(k)
    frame = pd.DataFrame(rows)
    if out is not None:
        write_results(frame, out / "results.parquet", {"seed": seed, "config_hash": config_hash(config),
                                                       "config": json.dumps(config.model_dump(mode="json")),
                                                       "environments": {environment_hash(): environment()}})
    return frame


def write_results(frame: pd.DataFrame, path: Path, run_metadata: dict) -> Path:
    """Parquet with the run's metadata (the environments that computed its rows among it) and the versions,
    atomically.

    Every column carries its unit and description from the row schema as Arrow field metadata
    (`rows.field_metadata`), which pandas' and pyarrow's schemas and `batbot schema` show; the same pairs go, as JSON,
    into the schema-level key `batbot.columns` too, since DuckDB shows no field metadata but reads key-value metadata
    (parquet_kv_metadata), and the units alone stay in `batbot.units` for older readers. A column the row schema
    does not declare is a caller's bug (every caller writes rows of run_trial, error_row and the sweep's columns, all
    declared): ValueError naming it, before the file is written, rather than a column nobody can look up."""
    unknown = undeclared_columns(frame.columns)
    if unknown:
        raise ValueError(f"results columns {unknown} are not declared in core/experiments/rows.py: declare each "
                         "(dtype, unit, meaning) there before a run writes it")
    path.parent.mkdir(parents=True, exist_ok=True)
    table = pa.Table.from_pandas(frame, preserve_index=False)
    fields = {name: field_metadata(name) for name in table.column_names}
    meta = dict(table.schema.metadata or {})
    meta[b"batbot"] = json.dumps({**run_metadata, "versions": versions()}, sort_keys=True).encode()
    meta[b"batbot.units"] = json.dumps({c: u for c, u in units().items() if c in frame.columns}).encode()
    meta[b"batbot.columns"] = json.dumps({name: {k.decode(): v.decode() for k, v in field.items()}
                                          for name, field in fields.items()}).encode()
    schema = pa.schema([f.with_metadata(fields[f.name]) for f in table.schema], metadata=meta)
    table = pa.Table.from_arrays(table.columns, schema=schema)
    return write_atomic(path, lambda tmp: pq.write_table(table, tmp))
