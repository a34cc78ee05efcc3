"""Every command that writes refuses an --out it cannot create or write: one line naming --out and the path, exit 2,
no traceback, before any work."""

import subprocess
import sys

import pytest
from cli_env import cli_env

from batbot.core.config import load_config
from batbot.core.experiments.runs import simulate
from batbot.core.throws.aiming import generate_throws

BAD = "/dev/null/x"  # under a file: no folder can be made there
ENV = cli_env()


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    cfg = load_config()
    simulate(cfg, generate_throws(cfg.throws, cfg.ball, 1, seed=2), seed=2, out=out, log="all")
    return str(out)


COMMANDS = {
    "plan": ["plan", "--out", f"{BAD}/plan.png"],
    "throws": ["throws", "--n", "2", "--out", f"{BAD}/throws.parquet"],
    "estimate": ["estimate", "--n", "2", "--out", BAD],
    "simulate": ["simulate", "--n", "1", "--out", BAD],
    "sweep": ["sweep", "smoke", "--out", BAD, "--workers", "0"],
    "export": ["export", "{run}", "--out", f"{BAD}/ds.parquet"],
    "export-lerobot": ["export", "{run}", "--format", "lerobot", "--out", BAD],
    "report": ["report", "{run}", "--out", BAD],
    "analyze": ["analyze", "--out", BAD],
    "bench": ["bench", "--out", f"{BAD}/bench.json"],
}


@pytest.mark.parametrize("name", list(COMMANDS))
def test_an_unwritable_out_is_one_line_and_exit_2(name, run_dir):
    args = [a.format(run=run_dir) for a in COMMANDS[name]]
    proc = subprocess.run([sys.executable, "-c", "from batbot.cli.main import app; app()", *args],
                          capture_output=True, text=True, timeout=300, env=ENV)
    assert proc.returncode == 2, (name, proc.stdout[-500:], proc.stderr[-2000:])
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "--out" in lines[0] and BAD in lines[0], (name, proc.stderr)
    assert "Traceback" not in proc.stderr + proc.stdout
