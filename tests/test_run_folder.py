"""A run folder belongs to one run; a failed write is a failure; a scheduler is checked before it is waited for."""

import json
import os
import shutil
import socket
import subprocess
import threading
import time

import pandas as pd
import pytest
from cli_env import BATBOT, cli_env

from batbot.core.errors import InputError
from batbot.core.experiments.run_folder import claim

SPEC = """name = "{name}"
config = "paper"
seed = 3
log = "none"
[throws]
n = {n}
[grid]
"planner.variant" = ["quintic"]
"""


def batbot(args, cwd, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([*BATBOT, *args], capture_output=True, text=True, env=cli_env(), cwd=cwd, timeout=600, **kw)


def one_line(done: subprocess.CompletedProcess) -> str:
    """The single stderr line of a refused command (exit 2, no traceback)."""
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    return lines[0]


def test_claim_is_exclusive_and_names_the_run_it_holds(tmp_path):
    mine = {"command": "sweep", "name": "a", "spec": {"throws": {"n": 2}}}
    claim(tmp_path, mine)
    claim(tmp_path, json.loads(json.dumps(mine)))  # the same run again: its own folder
    with pytest.raises(InputError, match=r"holds another run \(sweep 'a'; spec.throws.n 2 there, 3 here\)"):
        claim(tmp_path, {**mine, "spec": {"throws": {"n": 3}}})
    (tmp_path / "trials").mkdir()
    (tmp_path / "notes.txt").write_text("mine")
    claim(tmp_path, {"command": "simulate", "n": 1}, overwrite=True)  # replaces the run, keeps what is not batbot's
    assert not (tmp_path / "trials").exists() and (tmp_path / "notes.txt").read_text() == "mine"
    assert json.loads((tmp_path / "run.json").read_text()) == {"command": "simulate", "n": 1}


def test_outputs_of_a_run_that_named_none_are_not_taken_over(tmp_path):
    (tmp_path / "results.parquet").write_bytes(b"rows of older code")
    with pytest.raises(InputError, match="results.parquet.*--overwrite"):
        claim(tmp_path, {"command": "simulate"})
    assert (tmp_path / "results.parquet").read_bytes() == b"rows of older code"


def test_another_spec_into_a_sweeps_folder_refuses_and_loses_nothing_unless_overwrite(tmp_path):
    (tmp_path / "a.toml").write_text(SPEC.format(name="first", n=2))
    (tmp_path / "b.toml").write_text(SPEC.format(name="second", n=1))
    out = tmp_path / "run"
    assert batbot(["sweep", "a.toml", "--out", str(out), "--workers", "0"], tmp_path).returncode == 0
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    line = one_line(batbot(["sweep", "b.toml", "--out", str(out), "--workers", "0"], tmp_path))
    assert str(out) in line and "sweep 'first'" in line and "--overwrite" in line, line
    assert {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
    done = batbot(["sweep", "b.toml", "--out", str(out), "--workers", "0", "--overwrite"], tmp_path)
    assert done.returncode == 0, done.stderr
    got = pd.read_parquet(out / "results.parquet")
    assert len(got) == 1 and set(got.sweep) == {"second"} and len(list((out / "trials").glob("*.json"))) == 1


def test_two_specs_started_into_one_folder_at_once_one_wins_the_other_refuses(tmp_path):
    (tmp_path / "a.toml").write_text(SPEC.format(name="first", n=2))
    (tmp_path / "b.toml").write_text(SPEC.format(name="second", n=2))
    out = tmp_path / "run"
    procs = [subprocess.Popen([*BATBOT, "sweep", spec, "--out", str(out), "--workers", "0"], cwd=tmp_path,
                              env=cli_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
             for spec in ("a.toml", "b.toml")]
    codes = [(p.wait(timeout=600), p.stderr.read()) for p in procs]
    assert sorted(c for c, _ in codes) == [0, 2], codes
    winner = ("first", "second")[[c for c, _ in codes].index(0)]
    got = pd.read_parquet(out / "results.parquet")
    assert set(got.sweep) == {winner} and len(got) == 2
    assert "holds another run" in [e for c, e in codes if c == 2][0]


def test_simulate_into_another_runs_folder_refuses(tmp_path):
    out = str(tmp_path / "sim")
    assert batbot(["simulate", "--n", "1", "--log", "none", "--out", out], tmp_path).returncode == 0
    again = batbot(["simulate", "--n", "1", "--log", "none", "--out", out], tmp_path)  # the same run: its folder
    assert again.returncode == 0, again.stderr
    line = one_line(batbot(["simulate", "--n", "2", "--log", "none", "--out", out], tmp_path))
    assert "simulate of 1 throws" in line and "n 1 there, 2 here" in line, line


@pytest.fixture
def tiny_disk(tmp_path):
    """A 400 kB file system (tmpfs; root only): a full disk a few log chunks in."""
    mount = tmp_path / "disk"
    mount.mkdir()
    if shutil.which("mount") is None or subprocess.run(["mount", "-t", "tmpfs", "-o", "size=400k", "tmpfs",
                                                         str(mount)], capture_output=True).returncode != 0:
        pytest.skip("cannot mount a small tmpfs here (needs root)")
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], check=False)


def test_simulate_on_a_full_disk_stops_with_one_line_and_resumes_exactly(tmp_path, tiny_disk):
    """The issue's case: every log failed, the run went on, exit 0, and the trials were recorded as errors. Now the
    first failed write stops it (exit 2, one line naming the file and the free space); the logs written before it are
    whole; no results table claims a success rate; the same command with room gives the rows of a run that never
    failed."""
    args = ["simulate", "--n", "3", "--seed", "2006", "--log", "all", "--image-rate", "0"]
    line = one_line(batbot([*args, "--out", str(tiny_disk / "sim")], tmp_path))
    assert ".mcap: cannot be written" in line and "bytes free" in line, line
    assert not (tiny_disk / "sim" / "results.parquet").exists()
    assert not [p for p in (tiny_disk / "sim").rglob("*") if p.name.endswith(".tmp")]
    shutil.copytree(tiny_disk / "sim", tmp_path / "sim")  # room to write: the same folder, elsewhere
    assert batbot([*args, "--out", str(tmp_path / "sim")], tmp_path).returncode == 0
    assert batbot([*args, "--out", str(tmp_path / "clean")], tmp_path).returncode == 0
    got, want = (pd.read_parquet(tmp_path / d / "results.parquet") for d in ("sim", "clean"))
    pd.testing.assert_frame_equal(got, want, check_exact=True)
    assert (got.outcome != "error").all()


@pytest.mark.parametrize(("address", "fragment"), [
    ("", "is empty"),
    ("http://127.0.0.1:8786", "scheme 'http'"),
    ("tcp://127.0.0.1", "not host:port"),
    ("tcp://127.0.0.1:99999", "port in 1-65535"),
    ("tcp://127.0.0.1:eight", "not host:port"),
    ("tcp://:8786", "not host:port"),
])
def test_a_malformed_scheduler_address_is_one_line(tmp_path, address, fragment):
    (tmp_path / "a.toml").write_text(SPEC.format(name="a", n=1))
    line = one_line(batbot(["sweep", "a.toml", "--out", "run", "--scheduler", address], tmp_path))
    assert "--scheduler" in line and repr(address) in line and fragment in line, line
    assert not (tmp_path / "run").exists()  # refused before anything was written


@pytest.fixture
def silent_server():
    """A loopback port that accepts connections and never answers (a scheduler that hangs)."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    held, stop = [], threading.Event()

    def accept():
        server.settimeout(0.2)
        while not stop.is_set():
            try:
                held.append(server.accept()[0])
            except OSError:
                continue

    thread = threading.Thread(target=accept, daemon=True)
    thread.start()
    try:
        yield server.getsockname()[1]
    finally:
        stop.set()
        thread.join(timeout=5)
        for conn in held:
            conn.close()
        server.close()


def test_a_scheduler_that_does_not_answer_is_one_line_within_the_timeout(tmp_path, silent_server):
    (tmp_path / "a.toml").write_text(SPEC.format(name="a", n=1))
    closed = socket.socket()
    closed.bind(("127.0.0.1", 0))
    refused_port = closed.getsockname()[1]
    closed.close()  # nothing listens there now
    for port in (silent_server, refused_port):
        address = f"tcp://127.0.0.1:{port}"
        t0 = time.monotonic()
        line = one_line(batbot(["sweep", "a.toml", "--out", f"run{port}", "--scheduler", address,
                                "--connect-timeout", "2"], tmp_path))
        assert time.monotonic() - t0 < 60  # (the process's start included; the wait itself is bounded by 2 s)
        assert f"'{address}' did not answer within 2 s" in line, line
    assert os.path.isdir(tmp_path / f"run{silent_server}")  # the folder was claimed, nothing else written
    assert not list((tmp_path / f"run{silent_server}").glob("trials/*.json"))


def test_a_claim_creates_the_folder_it_names(tmp_path):
    """A library caller (the bench calls runs.simulate directly) may name a folder that does not exist: the claim
    creates it, parents too, and writes the run's name into it; a folder that cannot be created is one OutputError."""
    from batbot.core.errors import OutputError
    from batbot.core.experiments.run_folder import CLAIM, claim

    out = tmp_path / "new" / "deeper"
    claim(out, {"command": "simulate", "seed": 1})
    assert json.loads((out / CLAIM).read_text()) == {"command": "simulate", "seed": 1}
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError, match="cannot be created"):
        claim(tmp_path / "file" / "run", {"command": "simulate"})
