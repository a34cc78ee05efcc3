"""The benchmark's bookkeeping (not its speed: speed is measured by `make bench`, never asserted)."""

import numpy as np
import pytest

from batbot.bench.bench import (
    PHASES,
    TARGETS,
    StageClock,
    controller_loop,
    host_gaps,
    host_slowed_share,
    machine_jitter,
    reproduce_speedup,
    shared_frames_gain,
    target_rows,
    tick_phases,
)
from batbot.bench.native_profile import (
    CODE_GROUPS,
    EXECUTOR,
    LOOP_FRAMES,
    PYTHON_CODE,
    STAGE_OF_CALL,
    TRIAL_SETUP,
    classify_samples,
    frame_library,
    native_profile,
)
from batbot.core.config import load_config
from batbot.core.experiments.trial import CONTROLLER_STAGES, STAGES, Throw, run_trial
from batbot.core.throws.aiming import generate_throws
from batbot.core.world.robot import Robot
from batbot.core.world.simulation import BatWorld

CONFIG = load_config()


def test_the_clock_sees_every_stage_of_every_tick_and_changes_nothing(robot):
    throw = Throw.from_row(generate_throws(CONFIG.throws, CONFIG.ball, 1, 5).iloc[0].to_dict())
    with BatWorld(robot, CONFIG.sim, CONFIG.ball) as world:
        plain = run_trial(CONFIG, robot, throw, 5, world=world).row
        clock = StageClock()
        timed = run_trial(CONFIG, robot, throw, 5, world=world, clock=clock).row
    assert timed == plain  # the clock observes, the trial is the same
    stages = clock.stage_seconds()
    assert stages.shape == (round(plain["sim_time"] / 1e-3), len(STAGES))
    assert (stages >= 0.0).all()


def test_controller_loop_sums_the_controllers_stages():
    result = controller_loop(CONFIG, trials=1, repeats=2)
    assert set(result) == {f"{v}+{k}" for v in ("quintic", "septic", "ruckig") for k in ("rls", "kalman")}
    for r in result.values():
        assert set(r["stages"]) == set(STAGES)
        medians = [r["stages"][s]["median_us"] for s in CONTROLLER_STAGES]
        loop = r["controller loop"]
        # the median of a sum lies between the sum of the smallest and the sum of the largest parts
        assert max(medians) <= loop["median_us"] <= sum(r["stages"][s]["max_us"] for s in CONTROLLER_STAGES)
        assert loop["p99_us"] <= loop["max_us"]
        least = r["controller loop, least of the runs"]
        assert least["runs"] == 2 and least["samples"] == loop["samples"]
        # each tick's least of the runs is at most its first run's: so is every order statistic
        assert least["median_us"] <= loop["median_us"] and least["p99_us"] <= loop["p99_us"]
        assert r["p99 share of 1 ms"] == pytest.approx(loop["p99_us"] / 1000.0)
        assert len(r["runs"]) == 2 and r["runs"][0]["p99_us"] == pytest.approx(loop["p99_us"])
        assert all(0.0 <= run["host-slowed share"] <= 1.0 for run in r["runs"])
        assert min(run["p99_us"] for run in r["runs"]) >= least["p99_us"]  # each run's ticks are at least the least
        phases = r["by phase"]
        assert set(phases) == set(PHASES)
        assert sum(p["ticks per trial"] for p in phases.values()) == r["ticks"]  # one trial: every tick has a phase
        assert sum(p["share of time"] for p in phases.values()) == pytest.approx(1.0)
        assert phases["swing"]["ticks per trial"] > 0  # the paper config's first throw is swung at


@pytest.mark.parametrize(("seed", "swung", "policy"), [(7, True, "commit"), (2006, False, "wait")])
def test_tick_phases_follow_the_planners_events(seed, swung, policy):
    """A trial's phases from its events, against its per-tick records (the command's phase of each tick): a swung
    throw and one not swung at (under start_policy wait, which refuses it)."""
    config = CONFIG.with_fields({"planner.start_policy": policy})
    throw = Throw.from_row(generate_throws(config.throws, config.ball, 1, seed).to_dict("records")[0])
    outcome = run_trial(config, Robot(config.robot_profile), throw, seed, keep_ticks=True)
    assert outcome.row["swung"] is swung
    phases = [PHASES[k] for k in tick_phases(outcome.events, len(outcome.ticks))]
    command = {"waiting": None, "swing": "swing", "follow_through": "follow-through", "done": "follow-through",
               "no_swing": "not swung"}
    for tick, phase in zip(outcome.ticks, phases, strict=True):
        if command[tick.phase] is None:
            assert phase == ("tracking" if tick.t >= outcome.row["first_seen_t"] else "before first detection")
        else:
            assert phase == command[tick.phase], tick.t


def test_a_tick_is_host_slowed_only_beyond_the_factor_of_its_least_time():
    least = np.array([10.0, 10.0, 20.0, 40.0])
    assert host_slowed_share(least, least) == 0.0  # the run that was the least everywhere
    assert host_slowed_share(np.array([15.0, 15.1, 20.0, 90.0]), least) == 0.5  # 1.5x exactly is not slowed
    assert host_slowed_share(2 * least, least) == 1.0


def test_targets_are_judged_in_the_right_direction():
    loop = {"controller loop": {"p99_us": 80.0}, "controller loop, least of the runs": {"p99_us": 60.0}}
    results = {"controller_loop": {"quintic+rls": loop,
                                   "ruckig+kalman": {"controller loop": {"p99_us": 120.0},
                                                     "controller loop, least of the runs": {"p99_us": 95.0}}},
               "trial_throughput": {"log summary": {"realtime_factor": 25.0},
                                    "pybullet alone": {"realtime_factor": 100.0}},
               "sweep_scaling": {"speed-up 2 vs 1 (dask)": 1.9}}
    rows = {r["what"]: r for r in target_rows(results)}
    assert set(rows) == set(TARGETS) - {REPRO_TARGET}  # no reproduction timed against the baseline: not judged
    assert rows["controller loop p99 (us), quintic+rls"]["met"]
    assert not rows["controller loop p99 (us), worst variant+estimator"]["met"]
    least = rows["controller loop p99 (us), worst variant+estimator, each tick's least of the runs"]
    assert least["met"] and least["measured"] == 95.0  # the worst variant's least, not the first's
    assert rows["trial throughput, log summary (x real time)"]["met"]
    assert not rows["trial throughput, log summary / PyBullet alone"]["met"]  # 0.25 < 0.5
    assert rows["sweep speed-up, 2 vs 1 worker"]["met"]
    assert np.isclose(rows["trial throughput, log summary / PyBullet alone"]["measured"], 0.25)


REPRO_TARGET = "make reproduce speed-up vs the baseline, same session"


@pytest.mark.parametrize("baseline_end, judged", [
    ("2026-12-15T16:37:18Z", True),
    ("2026-12-15T09:05:00Z", True),  # 8 h before: the same session
    ("2026-12-14T09:05:00Z", False),  # the day before: not compared
])
def test_the_reproduction_is_compared_with_its_baseline_only_within_a_session(baseline_end, judged):
    now = {"wall_s": 1586.0, "finished_utc": "2026-12-15T17:05:33Z", "git_commit": "f84d68a", "cpu_count": 2}
    baseline = {"wall_s": 2864.0, "finished_utc": baseline_end, "git_commit": "6547a2f", "cpu_count": 2}
    speedup = 2864.0 / 1586.0  # 1.81: below the 3x target
    ratio = reproduce_speedup(now, baseline)
    assert ratio["speed-up"] == pytest.approx(speedup)
    assert ratio["same_session"] is judged
    assert reproduce_speedup(None, baseline) is None and reproduce_speedup(now, None) is None
    results = {"controller_loop": {"quintic+rls": {"controller loop": {"p99_us": 80.0},
                                                   "controller loop, least of the runs": {"p99_us": 60.0}}},
               "trial_throughput": {"log summary": {"realtime_factor": 25.0},
                                    "pybullet alone": {"realtime_factor": 100.0}},
               "sweep_scaling": {"speed-up 2 vs 1 (dask)": 1.9}, "reproduce_speedup": ratio}
    rows = {r["what"]: r for r in target_rows(results)}
    assert (REPRO_TARGET in rows) is judged
    if judged:
        assert rows[REPRO_TARGET]["met"] is False and rows[REPRO_TARGET]["measured"] == pytest.approx(speedup)
    results["reproduce_speedup"] = dict(ratio, **{"speed-up": 3.2})
    assert not judged or {r["what"]: r for r in target_rows(results)}[REPRO_TARGET]["met"]


def test_samples_are_classified_by_stage_and_by_the_code_the_cpu_was_in():
    run = (f"<module> (batbot:8);simulate (core/experiments/runs.py:50);{EXECUTOR} (core/experiments/executor.py:80);"
           "run_trial (core/experiments/trial.py:110)")
    raw = [
        f"{run};Trial.step (core/stepping.py:175);BatWorld.advance (core/simulation.py:167);"
        "pybullet_stepSimulation (pybullet.c);"
        "btDiscreteDynamicsWorld::stepSimulation (btDiscreteDynamicsWorld.cpp:412) 6",
        f"{run};Trial.step (core/stepping.py:150);Trial._sense_frame (core/stepping.py:220);"
        "StereoVision.expose (core/vision.py:850);"
        "render_stack (core/vision.py:530) 3",
        f"{run};Trial.step (core/stepping.py:159);HybridPlanner.tick (core/planner.py:170);"
        "ufunc_generic_fastcall (numpy/_core/_multiarray_umath.cpython-311-x86_64-linux-gnu.so) 2",
        f"{run};Trial.step (core/stepping.py:177);TrialStats.update (core/trial_stats.py:54);"
        "rnea (pinocchio_pywrap_default.so) 1",
        f"{run};Trial.step (core/stepping.py:153);Trial._sense_frame (core/stepping.py:224);"
        "StereoVision.process (core/vision.py:900);"
        "centroid (core/vision.py:610) 2",
        f"{run};Trial.step (core/stepping.py:156);Trial._sense_frame (core/stepping.py:229);"
        "GatedEstimator.update (core/estimation.py:300);"
        "DragKalman.update (core/estimation.py:200) 1",
        f"<module> (batbot:8);simulate (core/experiments/runs.py:50);{EXECUTOR} (core/experiments/executor.py:86);"
        "write_trial_log (core/trial_log.py:40);malloc (libc.so.6) 4",
        f"{run};Trial.reset (core/stepping.py:140);trial_rng (core/trial_inputs.py:60);malloc (libc.so.6) 2",  # setup
        "<module> (batbot:8);load_config (core/config.py:90) 50",  # outside the executor: not counted
    ]
    out = classify_samples(raw)
    assert out["samples"] == 21
    assert out["by_stage"] == pytest.approx({"physics": 6 / 21, "log and row": 4 / 21, "synthesis": 3 / 21,
                                             "planner": 2 / 21, "trial setup": 2 / 21, "vision": 2 / 21,
                                             "bookkeeping": 1 / 21, "estimator": 1 / 21})
    assert out["by_code"] == pytest.approx({"PyBullet / Bullet physics": 6 / 21, "libc, libm (malloc, math)": 6 / 21,
                                            PYTHON_CODE: 6 / 21, "numpy (call machinery and array work)": 2 / 21,
                                            "Pinocchio (with eigenpy, Boost.Python)": 1 / 21})
    assert out["by_stage_code"]["physics"] == pytest.approx({"PyBullet / Bullet physics": 6 / 21})
    assert classify_samples([])["samples"] == 0


@pytest.mark.parametrize(("frame", "column"), [
    ("PyArray_NewFromDescr_int (numpy/_core/_multiarray_umath.cpython-311-x86_64-linux-gnu.so)", "numpy"),
    ("random_standard_normal (numpy/random/_generator.cpython-311-x86_64-linux-gnu.so)", "numpy"),
    ("btSequentialImpulseConstraintSolver::solveGroup (btSequentialImpulseConstraintSolver.cpp:1420)",
     "PyBullet, Pinocchio, Ruckig, BLAS"),
    ("pinocchio::rnea (libpinocchio_default.so)", "PyBullet, Pinocchio, Ruckig, BLAS"),
    ("ruckig::Ruckig<2>::calculate (ruckig.cpython-311-x86_64-linux-gnu.so)", "PyBullet, Pinocchio, Ruckig, BLAS"),
    ("dgemv_t_SKYLAKEX (libscipy_openblas64_-32a4b2a6.so)", "PyBullet, Pinocchio, Ruckig, BLAS"),
    ("gc_collect_main (libpython3.11.so.1.0)", "Python"),
    ("RecursiveLeastSquares.update_basis (core/estimation.py:118)", "Python"),
    ("__init__ (<string>:3)", "Python"),
    ("malloc (libc.so.6)", "libc, libm, other"),
    ("_dopr (pyarrow/libarrow.so.2600)", "libc, libm, other"),
])
def test_each_library_s_frames_land_in_its_column(frame, column):
    assert frame_library(frame) in CODE_GROUPS[column]


def test_the_strike_zone_label_is_setup_and_a_recorded_trial_s_head_angles_are_synthesis():
    """The trial's calls outside the clock's stage calls go where the clock puts them: the zone label at reset,
    before the loop, is setup; the head angles of a recorded trial's cameras, read between marks 0 and 1, are
    synthesis; its log's ticks, after the physics, bookkeeping."""
    run = f"{EXECUTOR} (core/experiments/executor.py:80);run_trial (core/experiments/trial.py:110)"
    raw = [f"{run};Trial.reset (s.py:1);Trial._zone_verdict (s.py:2);HybridPlanner.zone_refusal (core/planner.py:223);"
           "HybridPlanner._start_swing (p.py:284) 3",
           f"{run};Trial.step (s.py:3);Trial._sense_frame (s.py:4);HeadAngles.expose (h.py:1);"
           "StereoVision.pan_tilt (core/sensing/vision/stereo.py:258);array_subscript (numpy/x.so) 1",
           f"{run};Trial.step (s.py:3);TickRecorder.after_tick (h.py:2);BatWorld.ball_state (w.py:1) 1"]
    assert classify_samples(raw)["by_stage"] == pytest.approx({"trial setup": 0.6, "synthesis": 0.2,
                                                               "bookkeeping": 0.2})


def test_py_spy_samples_a_real_simulate_run(tmp_path):
    out = native_profile(None, trials=12, tmp=tmp_path, rate_hz=50)  # native unwinding is slow on small machines
    if "Permission" in out.get("skipped", "") or "ptrace" in out.get("skipped", ""):
        pytest.skip(f"this machine does not let py-spy read a process: {out['skipped']}")
    assert "skipped" not in out, out.get("skipped")
    # py-spy's native unwinding stops the run for milliseconds a sample, and on a loaded or slowed host it gets
    # fewer: 34-53 samples of a 2-trial run here alone, 18 in a clean clone's suite, 8 of 4 trials on a faster host
    # in a loaded suite; 12 trials give three times those.
    assert out["samples"] >= 10
    assert sum(out["by_stage"].values()) == pytest.approx(1.0)
    assert sum(out["by_code"].values()) == pytest.approx(1.0)
    # Native unwinding works: some samples end in a library's compiled code. Which library is left to chance
    # (at ~60 samples the physics stage gets a handful, and Bullet's share of them may be none: CI once saw
    # Pinocchio and libc there and no Bullet), so the test asks for the libraries' columns together, which hold
    # a quarter or more of a trial's samples.
    native = [label for column, labels in CODE_GROUPS.items() if column != "Python" for label in labels]
    assert sum(out["by_code"].get(label, 0.0) for label in native) > 0.0, out["by_code"]
    # At a few dozen samples no single stage is sure to be sampled (a 2-trial run's planner got 1 of 46, CI once
    # saw no Bullet frame in its physics), but the loop's stages together are. Each frame's stage is checked on
    # made-up stacks in test_samples_are_classified_by_stage_and_by_the_code_the_cpu_was_in.
    assert set(out["by_stage"]) & (set(STAGES) - {"bookkeeping"}), out["by_stage"]
    assert set(out["by_stage"]) <= {*STAGES, "trial setup", "log and row"}


def test_the_stage_map_names_functions_that_exist():
    """A renamed function would silently move its samples to "bookkeeping": every name must resolve."""
    import importlib

    modules = [importlib.import_module(f"batbot.core.{m}") for m in (
        "sensing.vision.stereo", "sensing.estimation", "planning.planner", "world.simulation", "experiments.trial",
        "experiments.trial_hooks")]

    def exists(qualified: str) -> bool:
        head, *rest = qualified.split(".")
        for module in modules:
            obj = getattr(module, head, None)
            for part in rest:
                obj = getattr(obj, part, None)
            if obj is not None:
                return True
        return False

    assert set(STAGE_OF_CALL.values()) <= set(STAGES)
    missing = [name for name in (*LOOP_FRAMES, *STAGE_OF_CALL, *TRIAL_SETUP) if not exists(name)]
    assert not missing


def test_the_shared_frames_figure_runs_the_paper_grid_three_ways_and_compares_the_rows():
    out = shared_frames_gain(CONFIG, throws=1)
    assert out["trials"] == 6 and out["rows_identical"]
    assert out["recordings"] == 1 and out["frames_replayed"] > 5 * 200  # five trials replayed most of their frames
    assert out["alone_trials_per_s"] > 0 and out["shared_trials_per_s"] > 0
    assert out["speed-up"] == pytest.approx(out["shared_trials_per_s"] / out["alone_trials_per_s"])
    assert out["starts_saved"] == 2 and out["starts_taken_over"] == 4  # each estimator's quintic; the others took over
    assert out["ticks_skipped"] > 4 * 100 and out["starts_shared_trials_per_s"] > 0


def test_machine_jitter_reports_a_consistent_spread():
    out = machine_jitter(n=200, work=100)
    assert out["samples"] == 200
    assert 0.0 < out["median_us"] <= out["p99_us"] <= out["max_us"]
    assert out["p99 / median"] == pytest.approx(out["p99_us"] / out["median_us"])
    assert out["p99 / median"] >= 1.0
    assert 0.0 <= out["host-slowed share"] < 1.0  # the least timing itself is never slowed


def test_host_gaps_are_counted_and_measured_consistently():
    out = host_gaps(seconds=0.05, threshold_us=5.0)
    assert 0.05 <= out["seconds"] < 0.5 and out["threshold_us"] == 5.0
    assert out["gaps per s"] >= 0.0 and 0.0 <= out["share of time"] < 1.0
    if out["gaps per s"] > 0:  # (a machine may leave the core alone for 50 ms)
        assert 5.0 < out["median_us"] <= out["p99_us"]
        assert out["share of time"] >= out["gaps per s"] * 5e-6  # each gap is longer than the threshold


def test_the_baseline_is_the_named_commit_s_reproduction_timed_from_its_first_step(tmp_path):
    """A made-up repository whose older commit's reproduction sleeps 0.3 s after a 2 s install."""
    import json
    import subprocess

    from batbot.bench.reproduce_baseline import NotACommit, time_baseline

    repo = tmp_path / "repo"
    repo.mkdir()
    git = ["git", "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@t"]
    subprocess.run(["git", "init", "--quiet", str(repo)], check=True)
    (repo / "Makefile").write_text("install:\n\tsleep 2\nreproduce:\n\tsleep 0.3\n\ttouch reproduced\n")
    subprocess.run([*git, "add", "Makefile"], check=True)
    subprocess.run([*git, "commit", "--quiet", "-m", "old"], check=True)
    old = subprocess.run([*git, "rev-parse", "HEAD"], check=True, capture_output=True, text=True).stdout.strip()
    (repo / "Makefile").write_text("install:\n\ttrue\nreproduce:\n\tfalse\n")  # the newer commit fails
    subprocess.run([*git, "commit", "--quiet", "-am", "new"], check=True)
    out = tmp_path / "baseline.json"
    done = time_baseline(old[:7], out, repo)
    assert done["git_commit"] == old and json.loads(out.read_text()) == done
    assert 0.3 <= done["wall_s"] < 2.0  # the reproduction, not the install
    assert not (repo / "reproduced").exists()  # it ran in a clone
    with pytest.raises(subprocess.CalledProcessError):
        time_baseline("HEAD", tmp_path / "failed.json", repo)
    assert not (tmp_path / "failed.json").exists()
    with pytest.raises(NotACommit, match="BASELINE 'no-such' is not a commit"):
        time_baseline("no-such", tmp_path / "failed.json", repo)
