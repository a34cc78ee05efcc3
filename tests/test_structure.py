"""The layering the package promises: the row schema holds for real rows, the planner imports light, imports
inside the package are relative, and no module grows past ~500 lines."""

import ast
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from batbot.core.config import load_config
from batbot.core.experiments import rows
from batbot.core.experiments.executor import SWEEP_LOGS, error_row, execute_trial
from batbot.core.experiments.outcome import ErrorKind
from batbot.core.experiments.sweep import run_task
from batbot.core.experiments.trial import Throw
from batbot.core.throws.aiming import generate_throws
from batbot.core.world.simulation import BatWorld

ROOT = Path(__file__).resolve().parents[1]
CONFIG = load_config()
PYTHON_TYPES = {"string": (str,), "bool": (bool, np.bool_), "boolean": (bool, np.bool_, type(None)),
                "int64": (int, np.integer), "float64": (float, np.floating)}


def _throw_row(seed: int = 3) -> dict:
    return generate_throws(CONFIG.throws, CONFIG.ball, 1, seed).iloc[0].to_dict()


def _assert_types(row: dict) -> None:
    for column, value in row.items():
        dtype = rows.ROW_SCHEMA[column][0] if column in rows.ROW_SCHEMA else None
        if dtype is not None:
            assert isinstance(value, PYTHON_TYPES[dtype]) and not (dtype == "int64" and isinstance(value, bool)), \
                (column, dtype, value)


@pytest.fixture(scope="module")
def trial_row(robot):
    with BatWorld(robot, CONFIG.sim, CONFIG.ball) as world:
        return execute_trial(CONFIG, robot, world, Throw.from_row(_throw_row()), 3, None, SWEEP_LOGS["none"])


def test_a_trial_row_has_exactly_the_declared_columns_with_their_types(trial_row):
    assert trial_row["error"] == ""  # a real trial, not an error row
    assert set(trial_row) == set(rows.TRIAL_COLUMNS)
    _assert_types(trial_row)
    assert set(rows.TAU_RATIO_COLUMNS) <= set(trial_row)
    assert all(0.0 <= trial_row[c] < 2.0 for c in rows.TAU_RATIO_COLUMNS)


def test_an_error_row_and_a_sweep_row_are_declared_too(tmp_path):
    throw = Throw.from_row(_throw_row())
    failed = error_row(CONFIG, throw, 3, "ValueError: nope", ErrorKind.TRANSIENT)
    assert set(failed) == set(rows.ERROR_COLUMNS)
    _assert_types(failed)
    assert rows.row_problem(failed, sweep=False) is None
    overrides = {"planner.variant": "septic"}
    config = CONFIG.with_overrides(planner={"variant": "septic"})
    result = run_task(config.model_dump_json(), overrides, _throw_row(), 3, SWEEP_LOGS["all"].with_images(100.0), "s",
                      "septic")
    row = result.row
    assert set(row) == set(rows.TRIAL_COLUMNS) | set(rows.SWEEP) | {rows.condition_column("planner.variant")}
    assert rows.row_problem(row) is None
    assert row[rows.condition_column("planner.variant")] == "septic" and math.isfinite(row["spin"])
    assert list(result.files) == [f"logs/{row['trial_id']}.mcap"]  # the log comes back as bytes
    assert result.files[f"logs/{row['trial_id']}.mcap"][:8] == b"\x89MCAP0\r\n"
    assert not list(tmp_path.iterdir())  # the worker wrote nothing


def test_importing_the_planner_imports_neither_pandas_nor_the_vision_package():
    code = ("import sys, batbot.core.planning.planner as p; p.HybridPlanner; "
            "print(sorted(m for m in sys.modules if m == 'pandas' or m.startswith(('pandas.', "
            "'batbot.core.sensing', 'batbot.core.throws', 'pybullet')))); ")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]", done.stdout


def test_a_trials_process_loads_neither_the_ode_solver_nor_scipy_spatial():
    """A sweep's worker runs trials and never integrates a flight (the throws come aimed) nor writes the URDF: it
    does not pay for importing scipy.integrate and scipy.spatial (~0.35 s of each process's start)."""
    code = ("import sys, batbot.core.experiments.sweep; "
            "print(sorted(m for m in sys.modules if m.startswith(('scipy.integrate', 'scipy.spatial'))))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]", done.stdout


def _sources(*folders: str) -> list[Path]:
    return sorted(p for folder in folders for p in (ROOT / folder).rglob("*.py"))


def test_imports_inside_the_core_package_are_relative():
    absolute = []
    for path in _sources("core"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").startswith("batbot.core"):
                if node.module != "batbot.core":  # the package's own version, from its __init__
                    absolute.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.module}")
            elif isinstance(node, ast.Import) and any(a.name.startswith("batbot.core") for a in node.names):
                absolute.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert absolute == []


def test_no_module_of_core_or_cli_is_over_500_lines():
    long = {str(p.relative_to(ROOT)): n for p in _sources("core", "cli")
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > 500}
    assert long == {}
