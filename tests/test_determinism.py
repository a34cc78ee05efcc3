"""The determinism contract (README "Reliability"), checked in real subprocesses of the CLI.

- The same code, host and library versions give bit-identical rows.
- Another BLAS kernel (OPENBLAS_CORETYPE flipped: unset where the host sets it, set where it does not) gives rows with
  the same ids, outcomes and every other non-float column, and floats within the stated tolerance
  (CROSS_ENVIRONMENT_RTOL, _ATOL); the rows say which environment computed them (env_hash, and the fingerprints in
  the results' metadata).
- A resume in the other environment refuses, naming what changed, and with --recompute-stale recomputes: a results
  table never holds rows of two environments.

CI runs this file under both settings of OPENBLAS_CORETYPE (.ci/run).
"""

import json
import platform
import subprocess

import dask_cluster
import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from cli_env import BATBOT, cli_env

from batbot.core.provenance import CROSS_ENVIRONMENT_ATOL, CROSS_ENVIRONMENT_RTOL

KERNEL = "OPENBLAS_CORETYPE"
SIMULATE = ["simulate", "--n", "3", "--seed", "2006", "--log", "none"]
SPEC = """name = "determinism"
config = "paper"
seed = 5
log = "none"
[throws]
{throws}
[grid]
"planner.variant" = ["quintic"]
"estimator.kind" = ["rls", "kalman"]
"""


def other_kernel_env() -> dict[str, str]:
    """This run's environment with the OpenBLAS core type flipped: unset if set; else set to an older x86 core (every
    x86-64 CPU runs Nehalem's kernels), or to the generic ARMv8 core."""
    env = cli_env()
    if env.get(KERNEL):
        del env[KERNEL]
    else:
        env[KERNEL] = "Nehalem" if platform.machine() in ("x86_64", "AMD64") else "ARMV8"
    return env


def run(args: list[str], env: dict, cwd, check: bool = True) -> subprocess.CompletedProcess:
    done = subprocess.run([*BATBOT, *args], capture_output=True, text=True, env=env, cwd=cwd, timeout=600)
    if check:
        assert done.returncode == 0, done.stderr
    return done


def blas_of(path) -> dict:
    """The environment fingerprints a results file says computed its rows ({env hash: fingerprint})."""
    return json.loads(pq.read_schema(path).metadata[b"batbot"])["environments"]


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    """The same three trials: twice in this environment, once with the other BLAS kernel."""
    tmp = tmp_path_factory.mktemp("determinism")
    frames, metas = {}, {}
    for name, env in (("a", cli_env()), ("a again", cli_env()), ("b", other_kernel_env())):
        out = tmp / name.replace(" ", "-")
        run([*SIMULATE, "--out", str(out)], env, tmp)
        frames[name], metas[name] = pd.read_parquet(out / "results.parquet"), blas_of(out / "results.parquet")
    return frames, metas


def test_the_same_environment_gives_bit_identical_rows(simulated):
    frames, _ = simulated
    pd.testing.assert_frame_equal(frames["a"], frames["a again"], check_exact=True)


def test_another_blas_kernel_keeps_ids_and_outcomes_and_floats_within_the_tolerance(simulated):
    frames, metas = simulated
    a, b = frames["a"], frames["b"]
    assert list(a.columns) == list(b.columns) and len(a) == len(b) == 3
    floats = [c for c in a.columns if pd.api.types.is_float_dtype(a[c])]
    exact = [c for c in a.columns if c not in floats and c != "env_hash"]
    assert {"trial_id", "throw_set", "outcome", "hit", "contact", "swung", "code_hash"} <= set(exact)
    pd.testing.assert_frame_equal(a[exact], b[exact], check_exact=True)
    x, y = a[floats].to_numpy(float), b[floats].to_numpy(float)
    assert (np.isnan(x) == np.isnan(y)).all()
    both = ~np.isnan(x)
    assert (np.abs(x - y)[both] <= CROSS_ENVIRONMENT_ATOL + CROSS_ENVIRONMENT_RTOL * np.abs(y)[both]).all()
    # the rows name their environment: one fingerprint per run, which tells the two kernels apart when they differ
    (ha, fa), = metas["a"].items()
    (hb, fb), = metas["b"].items()
    assert set(a.env_hash) == {ha} and set(b.env_hash) == {hb} and ha != hb  # (the core type asked for differs)
    assert fa["openblas_coretype"] != fb["openblas_coretype"] and fa["cpu"] == fb["cpu"]
    if fa["blas"] == fb["blas"]:  # the kernel did not change after all: then nothing may differ but the env hash
        pd.testing.assert_frame_equal(a.drop(columns="env_hash"), b.drop(columns="env_hash"), check_exact=True)


@pytest.mark.parametrize("source", ["drawn", "file"])
def test_a_resume_in_another_environment_refuses_then_recomputes_and_never_mixes(tmp_path, source):
    """The issue's two cases: drawn throws (ids once changed with the kernel, so everything was recomputed and orphans
    left) and a throws file (rows of both kernels were mixed)."""
    throws = "n = 2"
    if source == "file":
        run(["throws", "--n", "2", "--seed", "8", "--out", str(tmp_path / "throws.csv")], cli_env(), tmp_path)
        throws = f'file = "{tmp_path / "throws.csv"}"'
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC.format(throws=throws))
    sweep = ["sweep", str(spec), "--out", str(tmp_path / "run"), "--workers", "0"]
    run(sweep, cli_env(), tmp_path)
    first = pd.read_parquet(tmp_path / "run" / "results.parquet")
    trial = tmp_path / "run" / "trials" / f"{first.trial_id[0]}.json"
    trial.unlink()  # an interrupted sweep: one trial to go
    refused = run(sweep, other_kernel_env(), tmp_path, check=False)
    lines = refused.stderr.strip().splitlines()
    assert refused.returncode == 2 and len(lines) == 1 and "Traceback" not in refused.stderr
    assert "3 of the 3 finished trials" in lines[0] and "another environment" in lines[0], lines[0]
    assert "openblas_coretype" in lines[0] and "--recompute-stale" in lines[0]
    assert not trial.exists() and len(list((tmp_path / "run" / "trials").glob("*.json"))) == 3  # nothing touched
    run([*sweep, "--recompute-stale"], other_kernel_env(), tmp_path)
    second = pd.read_parquet(tmp_path / "run" / "results.parquet")
    assert len(set(second.env_hash)) == 1 and set(second.env_hash) != set(first.env_hash)
    assert list(second.trial_id) == list(first.trial_id) and list(second.outcome) == list(first.outcome)
    assert len(list((tmp_path / "run" / "trials").glob("*.json"))) == 4  # no orphans: the ids did not move
    assert set(blas_of(tmp_path / "run" / "results.parquet")) == set(second.env_hash)


def test_rows_of_this_process_are_foreign_to_a_cluster_whose_worker_computes_otherwise(tmp_path):
    """The environment compared is the executors', not the client's: a sweep begun in this process and resumed on an
    external cluster whose worker runs the other BLAS kernel refuses, naming the change (the worker is asked)."""
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC.format(throws="n = 1"))
    sweep = ["sweep", str(spec), "--out", str(tmp_path / "run")]
    run([*sweep, "--workers", "0"], cli_env(), tmp_path)
    first = pd.read_parquet(tmp_path / "run" / "results.parquet")
    (tmp_path / "run" / "trials" / f"{first.trial_id[0]}.json").unlink()
    (tmp_path / "cluster").mkdir()
    with dask_cluster.external_cluster(tmp_path / "cluster", other_kernel_env()) as (address, _):
        refused = run([*sweep, "--scheduler", address], cli_env(), tmp_path, check=False)
    lines = refused.stderr.strip().splitlines()
    assert refused.returncode == 2 and len(lines) == 1, refused.stderr
    assert "1 of the 1 finished trials" in lines[0] and "openblas_coretype" in lines[0], lines[0]

