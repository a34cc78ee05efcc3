"""Sweeps: paired grid, resume after a kill with no loss and no duplicates, Dask = in-process, bad specs."""

import os
import signal
import subprocess
import time

import dask_cluster
import pandas as pd
import pytest
from cli_env import BATBOT, cli_env

from batbot.core.errors import InputError
from batbot.core.experiments.sweep import load_spec, run_sweep
from batbot.core.throws.aiming import generate_throws

SPEC = """name = "tiny"
config = "paper"
seed = 3
log = "none"
[throws]
n = {n}
[grid]
"planner.variant" = ["quintic", "ruckig"]
"""
ENV = cli_env()


def write_spec(tmp_path, n=3, text=None):
    path = tmp_path / "spec.toml"
    path.write_text(text if text is not None else SPEC.format(n=n))
    return path


def throws_for(spec):
    from batbot.core.experiments.sweep import base_config

    cfg = base_config(spec)
    return generate_throws(cfg.throws, cfg.ball, spec.throws.n, spec.seed)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted in-process run of 6 throws x 2 variants."""
    tmp = tmp_path_factory.mktemp("ref")
    spec = load_spec(write_spec(tmp, n=6))
    return spec, run_sweep(spec, throws_for(spec), tmp / "run", workers=0)


def test_variants_are_paired_on_the_same_throws_and_seed(reference):
    _, frame = reference
    assert len(frame) == 12 and frame.trial_id.is_unique
    q, r = (frame[frame["cond.planner.variant"] == v].set_index("throw_id") for v in ("quintic", "ruckig"))
    assert list(q.index) == list(r.index) and (q.seed == r.seed).all() and (q.condition == r.condition).all()
    assert (q.variant == "quintic").all() and (r.variant == "ruckig").all()


@pytest.mark.parametrize("how", [signal.SIGKILL, signal.SIGINT])
def test_killed_sweep_resumes_to_exactly_the_uninterrupted_rows(reference, tmp_path, how):
    """Killed outright, or interrupted as by Ctrl-C (one line, exit 130, no Dask noise): the rerun gives exactly the
    rows of a sweep that never stopped."""
    spec, expected = reference
    spec_path = write_spec(tmp_path, n=6)
    out = tmp_path / "run"
    proc = subprocess.Popen([*BATBOT, "sweep", str(spec_path), "--out", str(out), "--workers", "0"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=ENV,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))  # (a shell's job)
    deadline = time.time() + 120
    while time.time() < deadline and len(list((out / "trials").glob("*.json"))) < 4 if (out / "trials").exists() \
            else time.time() < deadline:
        time.sleep(0.05)
    os.kill(proc.pid, how)
    stderr = proc.communicate(timeout=120)[1]
    if how == signal.SIGINT:
        assert proc.returncode == 130 and stderr.strip().splitlines() == [
            "batbot: interrupted; the outputs finished so far are kept (a sweep run again resumes where it stopped)"]
    done_before = len(list((out / "trials").glob("*.json")))
    assert 0 < done_before < 12
    assert not (out / "results.parquet").exists()
    rerun = subprocess.run([*BATBOT, "sweep", str(spec_path), "--out", str(out), "--workers", "0"],
                           capture_output=True, text=True, timeout=300, env=ENV)
    assert rerun.returncode == 0, rerun.stderr
    got = pd.read_parquet(out / "results.parquet")
    pd.testing.assert_frame_equal(got, expected)
    assert not list(out.rglob("*.tmp"))


def test_local_dask_cluster_gives_the_same_rows(reference, tmp_path):
    spec, expected = reference
    frame = run_sweep(spec, throws_for(spec), tmp_path / "dask", workers=2)
    pd.testing.assert_frame_equal(frame, expected)


@pytest.mark.parametrize(("text", "fragments"), [
    ("colour = 'red'\n" + SPEC.format(n=3), ["colour", "Extra inputs"]),
    (SPEC.format(n=3).replace('"planner.variant" = ["quintic", "ruckig"]', '"planner.variant" = []'),
     ["grid", "empty"]),
    (SPEC.format(n=3).replace("seed = 3", "seed = 'three'"), ["seed", "three"]),
    (SPEC.format(n=3).replace('"planner.variant"', '"planner.wobble"'), ["grid.planner.wobble", "wobble"]),
    (SPEC.format(n=3).replace('["quintic", "ruckig"]', '["quintic", "cubic"]'), ["planner.variant", "cubic"]),
    (SPEC.format(n=3).replace("n = 3", "n = 0"), ["throws.n"]),
])
def test_malformed_spec_is_one_line_exit_2(tmp_path, text, fragments):
    path = write_spec(tmp_path, text=text)
    with pytest.raises(InputError):
        load_spec(path)
    proc = subprocess.run([*BATBOT, "sweep", str(path), "--out", str(tmp_path / "x")], capture_output=True,
                          text=True, timeout=120, env=ENV)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]


def test_a_dying_worker_takes_only_its_trial_with_it(reference, tmp_path, monkeypatch):
    """A worker killed outright (as by a segfault) on one throw: that trial becomes a transient error row, every
    other trial is as in the uninterrupted run; a rerun computes the lost trials again, to the uninterrupted rows."""
    from batbot.core.experiments import sweep
    from batbot.core.experiments.sweep import CRASH_ENV

    spec, expected = reference
    monkeypatch.setenv(CRASH_ENV, "2")
    frame = run_sweep(spec, throws_for(spec), tmp_path / "crash", workers=2)
    dead = frame[frame.throw_id == 2]
    assert len(dead) == 2 and (dead.outcome == "error").all() and dead.error.str.startswith("worker lost").all()
    assert (dead.error_kind == "transient").all() and not dead.hit.any()
    alive = frame[frame.throw_id != 2].reset_index(drop=True)
    want = expected[expected.throw_id != 2].reset_index(drop=True)
    pd.testing.assert_frame_equal(alive[want.columns], want, check_dtype=False)  # NaN rows widen ints
    # a lost worker is the run's failure, not the trial's: the next run computes those trials, and only those
    monkeypatch.delenv(CRASH_ENV)
    ran = []
    one_trial = sweep._one_trial
    monkeypatch.setattr(sweep, "_one_trial", lambda config, overrides, throw_row, *a, **k: ran.append(
        throw_row["throw_id"]) or one_trial(config, overrides, throw_row, *a, **k))
    again = run_sweep(spec, throws_for(spec), tmp_path / "crash", workers=0)
    assert ran == [2, 2]
    pd.testing.assert_frame_equal(again, expected, check_exact=True)


def test_a_dying_worker_in_a_batch_of_trials_takes_only_its_trial_with_it(reference, tmp_path, monkeypatch):
    """Trials batched six per task: the batch whose worker dies on one throw is run again trial by trial, so only
    that throw's trials are error rows and every other trial, of that batch too, is as in the uninterrupted run."""
    from batbot.core.experiments import cluster
    from batbot.core.experiments.sweep import CRASH_ENV

    spec, expected = reference
    monkeypatch.setattr(cluster, "BATCHES_PER_WORKER", 1)
    assert cluster.batch_size(len(expected), 2) == 6  # two batches of six trials, one per worker
    monkeypatch.setenv(CRASH_ENV, "2")
    frame = run_sweep(spec, throws_for(spec), tmp_path / "crash", workers=2)
    dead = frame[frame.throw_id == 2]
    assert len(dead) == 2 and (dead.outcome == "error").all() and dead.error.str.startswith("worker lost").all()
    alive = frame[frame.throw_id != 2].reset_index(drop=True)
    want = expected[expected.throw_id != 2].reset_index(drop=True)
    pd.testing.assert_frame_equal(alive[want.columns], want, check_dtype=False)


def test_batch_sizes_keep_the_tail_short():
    from batbot.core.experiments.cluster import BATCHES_PER_WORKER, MAX_BATCH, batch_size

    assert batch_size(12, 2) == 1 and batch_size(0, 2) == 1
    assert batch_size(6000, 2) == MAX_BATCH
    for trials in (40, 200, 1000):
        size = batch_size(trials, 2)
        assert trials / size >= BATCHES_PER_WORKER * 2 or size == 1  # at least 8 tasks per worker


def test_resuming_over_rows_of_other_code_refuses_then_recomputes_them(reference, tmp_path):
    """A finished trial whose row names another code hash is never mixed in silently: the sweep refuses with one
    line naming how many and which code; with recompute_stale it recomputes exactly those rows."""
    import json

    spec, expected = reference
    out = tmp_path / "stale"
    run_sweep(spec, throws_for(spec), out, workers=0)
    files = sorted((out / "trials").glob("*.json"))
    old = json.loads(files[0].read_text())
    tampered = {**old, "code_hash": "0123456789ab", "hit": not old["hit"]}  # "other code" with another answer
    files[0].write_text(json.dumps(tampered))
    with pytest.raises(InputError, match=r"1 of the 12 finished trials .* other code \(code hash 0123456789ab"):
        run_sweep(spec, throws_for(spec), out, workers=0)
    assert json.loads(files[0].read_text()) == tampered  # nothing already written is lost by the refusal
    frame = run_sweep(spec, throws_for(spec), out, workers=0, recompute_stale=True)
    assert json.loads(files[0].read_text())["code_hash"] == old["code_hash"]
    pd.testing.assert_frame_equal(frame, expected)


def test_cli_sweep_over_stale_rows_is_one_line_exit_2(reference, tmp_path):
    import json

    spec_path = write_spec(tmp_path, n=1)
    out = tmp_path / "run"
    subprocess.run([*BATBOT, "sweep", str(spec_path), "--out", str(out), "--workers", "0"], check=True,
                   capture_output=True, env=ENV, timeout=600)
    path = next((out / "trials").glob("*.json"))
    path.write_text(json.dumps({**json.loads(path.read_text()), "code_hash": "feedfacecafe"}))
    proc = subprocess.run([*BATBOT, "sweep", str(spec_path), "--out", str(out), "--workers", "0"],
                          capture_output=True, text=True, env=ENV, timeout=600)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1
    assert "--recompute-stale" in proc.stderr and "feedfacecafe" in proc.stderr


@pytest.fixture
def external_cluster(tmp_path):
    """A real scheduler and worker (tests/dask_cluster.py) in this run's environment."""
    with dask_cluster.external_cluster(tmp_path, dict(os.environ)) as cluster:
        yield cluster


def test_a_sweep_on_an_external_cluster_gives_the_in_process_rows_and_resumes_exactly(reference, tmp_path,
                                                                                        external_cluster):
    """Rows and logs come back through Dask: the worker, started elsewhere, writes nothing; a relative --out is
    the client's; a client killed mid-sweep resumes to exactly the uninterrupted rows."""
    address, worker_dir = external_cluster
    _, expected = reference
    client_dir = tmp_path / "client"
    client_dir.mkdir()
    spec_path = write_spec(tmp_path, n=6)
    command = [*BATBOT, "sweep", str(spec_path), "--out", "rel", "--scheduler", address]
    proc = subprocess.Popen([*command, "--log", "failures"], cwd=client_dir, env=ENV, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    trials = client_dir / "rel" / "trials"
    deadline = time.time() + 300
    while time.time() < deadline and len(list(trials.glob("*.json")) if trials.exists() else []) < 3:
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert 0 < len(list(trials.glob("*.json"))) < 12
    done = subprocess.run([*command, "--log", "failures"], cwd=client_dir, env=ENV, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr
    got = pd.read_parquet(client_dir / "rel" / "results.parquet")
    pd.testing.assert_frame_equal(got, expected)
    misses = set(got.trial_id[~got.hit.astype(bool)])
    logs = {p.stem for p in (client_dir / "rel" / "logs").glob("*.mcap")}
    assert misses <= logs and logs <= set(got.trial_id)  # the failures' MCAPs came back (and only trials')
    assert not [p for p in worker_dir.rglob("*") if p.is_file() and p.suffix in (".json", ".mcap", ".parquet")]


def test_several_specs_on_one_cluster_give_each_its_own_rows_and_throws(reference, tmp_path):
    """`batbot sweep A B --out a --out b`: one local cluster for both; each folder gets the rows and the throws file
    its spec gets alone."""
    from batbot.core.throws.files import read_throws, write_throws

    spec, expected = reference
    (tmp_path / "six").mkdir()
    (tmp_path / "three").mkdir()
    six, three = write_spec(tmp_path / "six", n=6), write_spec(tmp_path / "three", n=3)
    outs = [tmp_path / "a", tmp_path / "b"]
    proc = subprocess.run([*BATBOT, "sweep", str(six), str(three), "--out", str(outs[0]), "--out", str(outs[1]),
                           "--workers", "2"], capture_output=True, text=True, env=ENV, timeout=600)
    assert proc.returncode == 0, proc.stderr
    pd.testing.assert_frame_equal(pd.read_parquet(outs[0] / "results.parquet"), expected)
    first_three = expected[expected.throw_id < 3].reset_index(drop=True)
    pd.testing.assert_frame_equal(pd.read_parquet(outs[1] / "results.parquet"), first_three)
    alone = tmp_path / "alone.parquet"
    write_throws(throws_for(load_spec(three)), alone)
    pd.testing.assert_frame_equal(read_throws(outs[1] / "throws.parquet"), read_throws(alone))


@pytest.mark.parametrize(("outs", "fragment"), [
    ([], "none given for 2 specs"),
    (["a"], "1 given for 2 specs"),
    (["a", "a"], "'a' is given twice"),
])
def test_several_specs_need_one_distinct_out_each(tmp_path, outs, fragment):
    spec_path = write_spec(tmp_path, n=1)
    args = [a for out in outs for a in ("--out", out)]
    proc = subprocess.run([*BATBOT, "sweep", str(spec_path), str(spec_path), *args, "--workers", "0"],
                          capture_output=True, text=True, env=ENV, timeout=120, cwd=tmp_path)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and "Traceback" not in proc.stderr
    assert "--out" in lines[0] and fragment in lines[0], lines[0]
    assert not (tmp_path / "a").exists()  # refused before anything was written


def test_a_spec_whose_throws_were_drawn_takes_the_first_n_of_them(tmp_path, monkeypatch):
    """Throw i does not depend on n, so the second spec of a command (same throw config, ball and seed, fewer throws)
    takes the first n of the set already drawn, with its attributes, instead of aiming them again."""
    from batbot.cli import cmd_runs
    from batbot.core.experiments.sweep import base_config

    calls = []
    draw = cmd_runs.throw_set
    monkeypatch.setattr(cmd_runs, "throw_set", lambda *a: calls.append(a[2]) or draw(*a))
    sets = cmd_runs._ThrowSets()
    for name in ("six", "three"):
        (tmp_path / name).mkdir()
    six, three = load_spec(write_spec(tmp_path / "six", n=6)), load_spec(write_spec(tmp_path / "three", n=3))
    sets.of(six, base_config(six))
    got = sets.of(three, base_config(three))
    assert calls == [6]
    alone = throws_for(three)
    pd.testing.assert_frame_equal(got, alone)
    assert got.attrs == alone.attrs


OTHER = """name = "other"
config = "paper"
seed = 3
log = "{log}"
[throws]
n = 2
[grid]
"planner.variant" = ["quintic"]
"estimator.kind" = ["rls", "kalman"]
"""


def test_a_later_spec_takes_over_the_trials_an_earlier_one_ran(tmp_path, monkeypatch):
    """A trial of a later spec of the command with the id of one an earlier spec ran (the same config, throw and seed)
    is not run again: its row is taken over with this spec's columns (name, grid values, condition), and the rows are
    those of the spec run alone, column for column. A spec that keeps every trial's log takes none over."""
    from batbot.core.experiments import sweep

    (tmp_path / "a").mkdir()
    first = load_spec(write_spec(tmp_path / "a", n=2))  # quintic and ruckig with the paper's estimator (rls)
    earlier = run_sweep(first, throws_for(first), tmp_path / "run-a", workers=0)
    later = load_spec(write_spec(tmp_path, text=OTHER.format(log="none")))
    alone = run_sweep(later, throws_for(later), tmp_path / "alone", workers=0)
    ran = []
    one_trial = sweep._one_trial
    monkeypatch.setattr(sweep, "_one_trial", lambda config, *a, **k: ran.append(config.estimator.kind)
                        or one_trial(config, *a, **k))
    reuse = sweep.reusable_trials(earlier, tmp_path / "run-a")
    taken = run_sweep(later, throws_for(later), tmp_path / "run-b", workers=0, reuse=reuse)
    assert ran == ["kalman", "kalman"]  # the two quintic + rls trials came from the earlier spec
    pd.testing.assert_frame_equal(taken, alone)
    everything = load_spec(write_spec(tmp_path, text=OTHER.format(log="all")))
    tasks = sweep.plan_tasks(everything, throws_for(everything))
    policy = sweep.log_policy("all", sweep.SWEEP_LOGS)
    assert sweep.take_over(tasks, reuse, policy, everything, tmp_path / "run-c") == set()


@pytest.mark.parametrize(("damage", "why"), [
    (lambda row: {**row, "hit": "yes"}, "a value of the wrong type"),
    (lambda row: {k: v for k, v in row.items() if k != "outcome"}, "a column missing"),
    (lambda row: {**row, "outcome": "homerun"}, "an unknown outcome"),
    (lambda row: [row], "not an object"),
    (lambda row: {**row, "trial_id": "0" * 16}, "another trial's row"),
])
def test_a_resume_computes_again_a_trial_file_that_holds_no_valid_row(reference, tmp_path, damage, why):
    import json

    spec, expected = reference
    out = tmp_path / "run"
    run_sweep(spec, throws_for(spec), out, workers=0)
    path = out / "trials" / f"{expected.trial_id[3]}.json"
    path.write_text(json.dumps(damage(json.loads(path.read_text()))))
    pd.testing.assert_frame_equal(run_sweep(spec, throws_for(spec), out, workers=0), expected, check_exact=True)


def test_a_physics_error_row_is_kept_by_a_resume(reference, tmp_path, monkeypatch):
    """A TrialError is the trial's own (the same every run): the resume keeps its row rather than computing it
    again."""
    import json

    from batbot.core.experiments import sweep

    spec, expected = reference
    out = tmp_path / "run"
    run_sweep(spec, throws_for(spec), out, workers=0)
    path = out / "trials" / f"{expected.trial_id[0]}.json"
    row = json.loads(path.read_text())
    from batbot.core.experiments.rows import IDENTITY, SWEEP

    kept = {k: row[k] for k in (*IDENTITY, *SWEEP, "cond.planner.variant")}
    kept |= {"outcome": "error", "hit": False, "contact": False, "swung": False, "error": "TrialError: ball passed "
             "through the bat", "error_kind": "physics"}
    path.write_text(json.dumps(kept))
    monkeypatch.setattr(sweep, "_one_trial", lambda *a, **k: pytest.fail("a kept trial was computed again"))
    frame = run_sweep(spec, throws_for(spec), out, workers=0)
    assert frame.outcome[0] == "error" and frame.error_kind[0] == "physics"


def test_a_grid_value_given_twice_is_refused():
    from batbot.core.experiments.sweep import SweepSpec

    with pytest.raises(ValueError, match="grid.planner.variant gives 'quintic' twice"):
        SweepSpec(name="x", throws={"n": 1}, grid={"planner.variant": ["quintic", "ruckig", "quintic"]})



def test_a_zipped_grid_key_varies_its_fields_together_not_crossed(tmp_path):
    from batbot.core.experiments.sweep import SweepSpec, condition_label, conditions

    spec = SweepSpec(name="x", throws={"n": 1}, grid={
        "planner.replan_period+vision.frame_rate_hz+vision.latency_ms": [[0.001, 1000.0, 1], [0.005, 200.0, 5]],
        "estimator.kind": ["rls", "kalman"]})
    points = conditions(spec)
    assert len(points) == 4  # 2 zipped values x 2 estimators, not 2 x 2 x 2 x 2
    seen = {(o["planner.replan_period"], o["vision.frame_rate_hz"], o["vision.latency_ms"]) for o, _ in points}
    assert seen == {(0.001, 1000.0, 1), (0.005, 200.0, 5)}
    for overrides, config in points:
        assert config.planner.replan_period == overrides["planner.replan_period"]
        assert config.vision_frame_ticks == round(1000 * overrides["planner.replan_period"])
        assert "vision.frame_rate_hz=" in condition_label(overrides, spec)


@pytest.mark.parametrize(("grid", "fragment"), [
    ({"planner.replan_period+vision.frame_rate_hz": [[0.001, 1000.0, 1]]}, "must be a list of 2 values"),
    ({"planner.replan_period+vision.frame_rate_hz": [0.001]}, "must be a list of 2 values"),
    ({"planner.replan_period+frame_rate_hz": [[0.001, 1000.0]]}, "must name a config field"),
])
def test_a_zipped_grid_key_with_values_of_another_length_is_refused(grid, fragment):
    from batbot.core.experiments.sweep import SweepSpec

    with pytest.raises(ValueError, match=fragment):
        SweepSpec(name="x", throws={"n": 1}, grid=grid)


@pytest.mark.parametrize("rate", [1500.0, 300.0, 2000.0])
def test_cameras_off_the_trial_loops_ticks_are_refused_naming_the_field(rate):
    from batbot.core.config import load_config

    with pytest.raises(InputError, match="vision.frame_rate_hz"):
        load_config().with_fields({"vision.frame_rate_hz": rate, "vision.latency_ms": 0})
