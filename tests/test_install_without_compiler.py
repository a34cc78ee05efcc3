"""batbot installs and runs without a C++ compiler: its wheel is built with the compilers made unusable (CC and CXX
pointing at `false`), holds no compiled file, installs into a folder of its own, and a small sweep run from that
install gives the rows the working tree's code gives (the same code, nothing compiled at install: numba compiles the
kernels on first use). The subprocesses inherit the environment (OPENBLAS_CORETYPE, the caches) with only the
compilers and the import path changed."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[1]
# the row columns that name the code's place or the run's time, not what the trial computed
PLACE_COLUMNS = ("git_commit", "code_hash")
SWEEP = """name = "no-compiler"
config = "paper"
seed = 3
log = "none"

[throws]
n = 3

[grid]
"planner.variant" = ["quintic", "ruckig"]
"""


def _no_compiler_env(**extra: str) -> dict[str, str]:
    """The test's environment with every compiler a build could call replaced by `false` (fails at once)."""
    env = dict(os.environ, CC="false", CXX="false", LDSHARED="false", **extra)
    return env


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """batbot's wheel built with no usable compiler, installed (without its dependencies: they are this
    environment's) into a folder of its own; that folder."""
    tmp = tmp_path_factory.mktemp("no-compiler")
    wheels, target, source = tmp / "wheels", tmp / "site", tmp / "source"
    # a copy of the project's files (the build writes its build/ and egg-info beside them, not in the tree)
    shutil.copytree(ROOT, source, ignore=shutil.ignore_patterns(".*", "build", "*.egg-info", "__pycache__", "runs",
                                                                 "reports", "benchmarks"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation",
                    "--wheel-dir", str(wheels), str(source)], check=True, env=_no_compiler_env(), cwd=tmp)
    (wheel,) = wheels.glob("batbot-*.whl")
    assert wheel.name.endswith("-py3-none-any.whl")  # pure Python: no platform, no ABI
    with zipfile.ZipFile(wheel) as archive:
        compiled = [n for n in archive.namelist() if n.endswith((".so", ".pyd", ".dll", ".dylib", ".cpp", ".hpp"))]
    assert compiled == []
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--target", str(target),
                    str(wheel)], check=True, env=_no_compiler_env(), cwd=tmp)
    return target


def _sweep(tmp: Path, pythonpath: str | None) -> pd.DataFrame:
    """The small sweep's rows, run in a subprocess on one worker from the batbot at `pythonpath` (None: this
    environment's, the working tree)."""
    spec = tmp / "spec.toml"
    spec.write_text(SWEEP)
    out = tmp / "run"
    env = _no_compiler_env() if pythonpath is None else _no_compiler_env(PYTHONPATH=pythonpath)
    code = ("import sys, batbot.core; print(batbot.core.__file__, file=sys.stderr); from batbot.cli.main import app; "
            "app(sys.argv[1:])")
    done = subprocess.run([sys.executable, "-c", code, "sweep", str(spec), "--out", str(out), "--workers", "0"],
                          env=env, cwd=tmp, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-3000:]
    where = done.stderr.splitlines()[0]
    assert (pythonpath is None) != where.startswith(str(pythonpath)), where  # the batbot meant was the one run
    return pd.read_parquet(out / "results.parquet")


def test_an_install_without_a_compiler_runs_a_sweep_with_the_trees_rows(installed, tmp_path):
    (tmp_path / "wheel").mkdir()
    (tmp_path / "tree").mkdir()
    rows = _sweep(tmp_path / "wheel", str(installed))
    tree = _sweep(tmp_path / "tree", None)
    assert len(rows) == 6 and set(rows["variant"]) == {"quintic", "ruckig"}
    keep = [c for c in tree.columns if c not in PLACE_COLUMNS]
    assert list(rows.columns) == list(tree.columns)
    a, b = rows.sort_values("trial_id")[keep].reset_index(drop=True), tree.sort_values("trial_id")[keep]
    pd.testing.assert_frame_equal(a, b.reset_index(drop=True), check_exact=True)
