"""results.parquet documents itself: every column carries its unit and description from the one row schema
(core/experiments/rows.py) as Arrow field metadata, the labels say what the code computes (the exit angles are
degrees), DuckDB reads the same, and `batbot schema` prints the schema, or a file's columns with their metadata.

The files are real: one `simulate` of 2 throws and one sweep trial, shared by the module."""

import json
import math
import subprocess
import tomllib
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest
from cli_env import BATBOT, cli_env

from batbot.core.config import load_config
from batbot.core.experiments import rows
from batbot.core.experiments.executor import SWEEP_LOGS
from batbot.core.experiments.grid import grid_fields
from batbot.core.experiments.runs import simulate, write_results
from batbot.core.experiments.sweep import run_task
from batbot.core.planning.refusal import RefusalKind
from batbot.core.reporting.reproduction import load_results
from batbot.core.throws.aiming import generate_throws

ROOT = Path(__file__).resolve().parents[1]
CONFIG = load_config()
SWEPT = {"planner.variant": "quintic", "planner.bat_speed": 6.0}  # a label and a field with a unit


def batbot(*args) -> subprocess.CompletedProcess:
    return subprocess.run([*BATBOT, *map(str, args)], capture_output=True, text=True, timeout=120, env=cli_env())


def declared(column: str) -> dict[bytes, bytes]:
    """The field metadata the row schema declares for `column`, spelled out here rather than by field_metadata."""
    spec = rows.ROW_SCHEMA.get(column) or rows.condition_spec(column.removeprefix(rows.CONDITION_PREFIX))
    return {b"unit": spec[1].encode(), b"description": spec[2].encode()}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """A `simulate` run of 2 throws (no logs): its folder, with results.parquet."""
    out = tmp_path_factory.mktemp("schema") / "run"
    out.mkdir()  # (as the CLI's writable_dir makes it)
    simulate(CONFIG, generate_throws(CONFIG.throws, CONFIG.ball, 2, 0), 0, out, log="none")
    return out


@pytest.fixture(scope="module")
def sweep_file(tmp_path_factory) -> Path:
    """results.parquet of one real sweep trial on the grid point SWEPT, written by the sweep's writer."""
    config = CONFIG.with_fields(SWEPT)
    throw = generate_throws(CONFIG.throws, CONFIG.ball, 1, 3).iloc[0].to_dict()
    row = run_task(config.model_dump_json(), SWEPT, throw, 3, SWEEP_LOGS["none"], "s", "all").row
    path = tmp_path_factory.mktemp("sweep") / "results.parquet"
    write_results(pd.DataFrame([row]), path, {"sweep": "s", "seed": 3})
    return path


def test_every_column_of_a_results_file_carries_its_declared_unit_and_description(run_dir, sweep_file):
    for path in (run_dir / "results.parquet", sweep_file):
        schema = pq.read_schema(path)
        for name in schema.names:
            assert schema.field(name).metadata == declared(name), (path.name, name)
    simulated = pq.read_schema(run_dir / "results.parquet")
    assert set(simulated.names) == set(rows.TRIAL_COLUMNS)
    swept = pq.read_schema(sweep_file).names
    assert set(swept) == {*rows.TRIAL_COLUMNS, *rows.SWEEP, *map(rows.condition_column, SWEPT)}
    # the schema-level keys stay for their readers: the run's metadata (core/reporting), the units (older readers)
    meta = simulated.metadata
    assert {b"pandas", b"batbot", b"batbot.units", b"batbot.columns"} <= set(meta)
    assert json.loads(meta[b"batbot"])["seed"] == 0 and "numpy" in json.loads(meta[b"batbot"])["versions"]
    assert json.loads(meta[b"batbot.units"]) == {c: rows.ROW_SCHEMA[c][1] for c in simulated.names}
    assert len(load_results(run_dir)) == 2  # the report's reader takes the file as before


def test_a_cond_column_names_its_config_field_and_its_unit_where_declared(sweep_file):
    schema = pq.read_schema(sweep_file)
    variant, bat_speed = (schema.field(rows.condition_column(f)).metadata for f in SWEPT)
    assert bat_speed[b"unit"] == b"m/s" and b"planner.bat_speed" in bat_speed[b"description"]
    assert variant[b"unit"] == b"-" and b"planner.variant" in variant[b"description"]
    _, unit, meaning = rows.condition_spec("ball.radius")  # a field the row schema gives no unit: it says so
    assert unit == "-" and "not declared" in meaning and "ball.radius" in meaning


def test_every_shipped_sweeps_grid_field_is_a_config_field_with_a_declared_unit():
    config = CONFIG.model_dump()
    for spec in sorted((ROOT / "data" / "sweeps").glob("*.toml")):
        for key in tomllib.loads(spec.read_text())["grid"]:
            for field in grid_fields(key):
                assert field in rows.CONDITION_UNITS, (spec.name, field)
    for field in rows.CONDITION_UNITS:
        section, name = field.split(".")
        assert name in config[section], field


def test_the_exit_angles_are_labelled_deg_and_hold_degrees(run_dir):
    schema = pq.read_schema(run_dir / "results.parquet")
    assert schema.field("exit_azimuth").metadata[b"unit"] == b"deg"
    assert schema.field("exit_elevation").metadata[b"unit"] == b"deg"
    frame = pd.read_parquet(run_dir / "results.parquet")
    touched = frame[frame.contact]
    assert len(touched) == 2
    for row in touched.itertuples():  # independently of outcome.py: the angles of the same row's exit velocity
        azimuth = math.degrees(math.atan2(row.exit_vy, row.exit_vx))
        elevation = math.degrees(math.atan2(row.exit_vz, math.hypot(row.exit_vx, row.exit_vy)))
        assert math.isclose(row.exit_azimuth, azimuth, rel_tol=1e-12, abs_tol=1e-12)
        assert math.isclose(row.exit_elevation, elevation, rel_tol=1e-12, abs_tol=1e-12)
    assert (touched.exit_elevation.abs() > math.pi).any()  # (radians could not be this large)


def test_duckdb_reads_the_values_and_every_columns_unit_and_description(run_dir):
    duckdb = pytest.importorskip("duckdb")
    path = str(run_dir / "results.parquet")
    con = duckdb.connect()
    values = [v for (v,) in con.execute("SELECT exit_azimuth FROM read_parquet(?)", [path]).fetchall()]
    assert values == pd.read_parquet(path).exit_azimuth.tolist()
    # DuckDB shows no Arrow field metadata; it reads the schema-level key-value pairs
    (unit,) = con.execute("SELECT json_extract_string(decode(value), '$.exit_azimuth.unit') FROM "
                          "parquet_kv_metadata(?) WHERE decode(key) = 'batbot.columns'", [path]).fetchone()
    assert unit == "deg"
    (text,) = con.execute("SELECT decode(value) FROM parquet_kv_metadata(?) WHERE decode(key) = 'batbot.columns'",
                          [path]).fetchone()
    columns = json.loads(text)
    assert list(columns) == pq.read_schema(path).names
    assert all({k.encode(): v.encode() for k, v in meta.items()} == declared(c) for c, meta in columns.items())


def test_a_column_the_schema_does_not_declare_is_refused_before_the_file_is_written(run_dir, tmp_path):
    frame = pd.read_parquet(run_dir / "results.parquet").assign(exit_spin=1.0)
    with pytest.raises(ValueError, match=r"\['exit_spin'\] are not declared"):
        write_results(frame, tmp_path / "results.parquet", {"seed": 0})
    assert not (tmp_path / "results.parquet").exists()


def test_every_declared_column_has_a_dtype_a_unit_and_a_meaning():
    for column, (dtype, unit, meaning) in rows.ROW_SCHEMA.items():
        assert dtype in ("string", "int64", "float64", "bool", "boolean"), column
        assert unit and meaning and "kind's unit" not in unit, column


def test_the_refusal_texts_name_every_kind_and_the_unit_of_its_amount():
    for column in ("refusal_amount", "cross_refusal_amount"):
        _, unit, amount = rows.ROW_SCHEMA[column]
        for kind in RefusalKind:
            assert kind.value in rows.ROW_SCHEMA["refusal_kind"][2], kind
            if kind is RefusalKind.NOT_CONFIDENT:  # a value without a limit (planner.py): its amount is always nan
                assert "not_confident: always nan" in amount
            else:
                assert f"{kind.value} {kind.unit} (" in amount, (column, kind)  # the unit refusal.py gives the kind
                assert kind.unit.split()[0] in unit, (column, kind)


def test_batbot_schema_prints_every_declared_column_with_dtype_unit_and_meaning():
    proc = batbot("schema")
    assert proc.returncode == 0, proc.stderr
    for group, columns in rows.GROUPS.items():
        for column, (dtype, _unit, _meaning) in columns.items():
            assert f"│ {group:<8} │ {column} " in proc.stdout and f" {dtype} " in proc.stdout, column
    lines = proc.stdout.splitlines()
    assert any(line.startswith("│ measured │ exit_azimuth ") and "│ deg " in line for line in lines)
    assert "cond.<section.field>" in proc.stdout

    listed = json.loads(batbot("schema", "--format", "json").stdout)
    assert [(r["column"], r["dtype"], r["unit"], r["meaning"]) for r in listed[:-1]] == [
        (c, *spec) for c, spec in rows.ROW_SCHEMA.items()]
    markdown = batbot("schema", "--format", "markdown").stdout.splitlines()
    assert markdown[0] == "| group | column | dtype | unit | meaning |"
    assert any(line.startswith("| measured | peak_tau_ratio_j1 | float64 | - | peak \\|tau\\|/tau_max") for line in
               markdown)  # the pipes of a meaning escaped: the table stays a table
    assert len(markdown) == 2 + len(listed)


def test_batbot_schema_prints_a_files_columns_with_their_field_metadata(run_dir):
    listed = json.loads(batbot("schema", run_dir, "--format", "json").stdout)
    schema = pq.read_schema(run_dir / "results.parquet")
    assert listed == [{"column": f.name, "type": str(f.type), "unit": f.metadata[b"unit"].decode(),
                       "description": f.metadata[b"description"].decode()} for f in schema]
    proc = batbot("schema", run_dir / "results.parquet")
    assert proc.returncode == 0, proc.stderr
    assert any(line.startswith("│ exit_elevation ") and "│ double " in line and "│ deg " in line
               for line in proc.stdout.splitlines())
    assert "parquet_kv_metadata" in proc.stdout


@pytest.mark.parametrize(("make", "fragment"), [
    (lambda p: p.write_bytes(b"PAR1 but not parquet at all" * 20), "is not a Parquet file"),
    (lambda p: p.write_text("trial_id,seed\nabc,0\n"), "is not a Parquet file"),
    (lambda p: None, "does not exist"),
])
def test_batbot_schema_refuses_a_path_that_is_no_parquet_file_in_one_line(tmp_path, make, fragment):
    path = tmp_path / "results.parquet"
    make(path)
    proc = batbot("schema", path)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert lines[0].startswith("batbot: error: PATH: ") and fragment in lines[0], lines[0]
