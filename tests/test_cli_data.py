"""`batbot throws` and `batbot estimate` end to end; bad throw files give one line and exit code 2."""

import subprocess

import pandas as pd
import pytest
from cli_env import BATBOT, cli_env


def run(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([*BATBOT, *args], capture_output=True, text=True, timeout=300, cwd=cwd,
                          env=cli_env(COLUMNS="200"))


@pytest.fixture(scope="module")
def throws_csv(tmp_path_factory):
    path = tmp_path_factory.mktemp("throws") / "t.csv"
    proc = run("throws", "--n", "4", "--seed", "7", "--out", str(path))
    assert proc.returncode == 0, proc.stderr
    assert "4 throws, seed 7" in proc.stdout
    return path


def test_same_seed_same_bytes(throws_csv, tmp_path):
    again = tmp_path / "again.csv"
    assert run("throws", "--n", "4", "--seed", "7", "--out", str(again)).returncode == 0
    assert again.read_bytes() == throws_csv.read_bytes()


def test_estimate_runs_on_a_throw_file(throws_csv, tmp_path):
    proc = run("estimate", "--throws", str(throws_csv), "--out", str(tmp_path / "est"))
    assert proc.returncode == 0, proc.stderr
    assert "kalman" in proc.stdout and "rls" in proc.stdout
    summary = pd.read_parquet(tmp_path / "est" / "estimator_eval.parquet")
    assert len(summary) == 4 * 2 * 2  # throws x estimators x conditions
    assert (tmp_path / "est" / "estimator_eval.png").stat().st_size > 10_000


@pytest.mark.parametrize(("change", "fragments"), [
    (lambda df: df.drop(columns=["release_vz"]), ["release_vz", "missing"]),
    (lambda df: df.assign(release_y=[float("nan")] + list(df.release_y[1:])), ["row 1", "release_y"]),
    (lambda df: df.assign(speed=[500.0] + list(df.speed[1:])), ["row 1", "speed", "500"]),
])
def test_bad_throw_file_is_one_line_exit_2(throws_csv, tmp_path, change, fragments):
    bad = tmp_path / "bad.csv"
    change(pd.read_csv(throws_csv)).to_csv(bad, index=False)
    proc = run("estimate", "--throws", str(bad), "--out", str(tmp_path / "x"))
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr
    for fragment in fragments:
        assert fragment in lines[0]
