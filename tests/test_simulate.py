"""Closed-loop trials: result rows, MCAP logs read back, determinism, and the CLI."""

import math
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from mcap.reader import make_reader

from batbot.core.config import load_config
from batbot.core.experiments.outcome import Outcome
from batbot.core.experiments.runs import simulate
from batbot.core.experiments.trial_log import TICK_TOPICS, read_log
from batbot.core.throws.aiming import generate_throws

CONFIG = load_config()


@pytest.fixture(scope="module")
def throws():
    return generate_throws(CONFIG.throws, CONFIG.ball, 2, seed=4)


@pytest.fixture(scope="module")
def run(tmp_path_factory, throws):
    out = tmp_path_factory.mktemp("sim")
    frame = simulate(CONFIG, throws, seed=4, out=out, log="all")
    return out, frame


def test_rows_have_the_promised_fields(run):
    _, frame = run
    for column in ("trial_id", "outcome", "hit", "contact", "timing_error", "contact_q5", "planned_q5",
                   "min_bat_ball_gap", "bat_speed_at_contact", "bat_normal_speed", "normal_impulse", "contact_cor",
                   "peak_bat_speed", "exit_speed", "exit_azimuth", "exit_elevation", "hit_point_moved",
                   "swing_start_delay", "peak_tau_ratio_j1", "peak_tau_rate", "rms_jerk_qd", "rms_tracking_error",
                   "limit_violations", "refusal_kind", "refusal_joint", "refusal_amount", "cross_in_zone",
                   "batbot_version", "git_commit", "code_hash"):
        assert column in frame.columns, column
    assert frame.trial_id.is_unique
    assert set(frame.outcome) <= {str(o) for o in Outcome}
    assert (frame.hit == (frame.outcome == str(Outcome.BATTED))).all()


def test_log_has_every_topic_at_1_khz_and_matches_the_row(run):
    out, frame = run
    for row in frame.to_dict("records"):
        log = read_log(out / "logs" / f"{row['trial_id']}.mcap")
        for topic in TICK_TOPICS:
            times = np.array([t for t, _ in log[topic]])
            np.testing.assert_allclose(np.diff(times), 1e-3, atol=1e-9)
        assert log["/result"][0][1]["trial_id"] == row["trial_id"]
        assert log["/result"][0][1]["hit"] == row["hit"]
        if row["contact"]:
            gaps = [(t, s["bat_ball_gap"]) for t, s in log["/arm/state"]]
            # the tick after which the bodies first (nearly) overlap: PyBullet pushes in the next tick's step (the
            # gap here is the analytic axis distance; Bullet's cylinder differs from it by < 1 mm)
            first_touch = next(t for t, g in gaps if g <= 0.001)
            assert row["contact_t"] - first_touch == pytest.approx(0.001, abs=1e-9)
            impact = [t for t, e in log["/events"] if e["name"] == "planned_impact"]
            assert impact and abs(row["contact_t"] - impact[0] - row["timing_error"]) < 1e-9


def test_log_is_a_valid_mcap_with_schemas(run):
    out, frame = run
    with open(out / "logs" / f"{frame.trial_id[0]}.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    encodings = {s.name: s.encoding for s in summary.schemas.values()}
    for name in ("foxglove.FrameTransforms", "foxglove.SceneUpdate", "foxglove.JointStates", "foxglove.RawImage",
                 "foxglove.CameraCalibration"):
        assert encodings[name] == "protobuf", name  # Foxglove's well-known types in the encoding viewers read best
    assert all(e == "jsonschema" for n, e in encodings.items() if n.startswith("batbot."))  # batbot's own records


def test_same_seed_same_rows_and_same_messages(run, throws, tmp_path):
    out, frame = run
    again = simulate(CONFIG, throws, seed=4, out=tmp_path, log="all")
    pd.testing.assert_frame_equal(frame, again)
    assert (tmp_path / "results.parquet").read_bytes() == (out / "results.parquet").read_bytes()
    for trial in frame.trial_id:
        a, b = read_log(out / "logs" / f"{trial}.mcap"), read_log(tmp_path / "logs" / f"{trial}.mcap")
        assert a == b


def test_cli_simulate_and_its_bad_options(tmp_path):
    base = [sys.executable, "-c", "from batbot.cli.main import app; app()", "simulate"]
    env = {"COLUMNS": "200", "PATH": "/usr/bin:/bin", "MPLBACKEND": "Agg"}
    proc = subprocess.run([*base, "--n", "1", "--out", str(tmp_path), "--log", "none", "--estimator", "kalman"],
                          capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr
    assert "success (batted balls / throws)" in proc.stdout and "about 6 m/s" in proc.stdout
    assert (tmp_path / "results.parquet").exists() and not (tmp_path / "logs").exists()
    for args, fragment in ((["--log", "verbose"], "--log"), (["--variant", "cubic"], "--variant"),
                           (["--estimator", "oracle"], "--estimator")):
        proc = subprocess.run([*base, *args, "--out", str(tmp_path / "x")], capture_output=True, text=True,
                              timeout=300, env=env)
        assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1 and fragment in proc.stderr


def test_export_is_one_tidy_row_per_tick(run, tmp_path):
    from batbot.core.experiments.export import export_run

    out, frame = run
    path, trials = export_run(out, tmp_path / "ds.parquet")
    table = pd.read_parquet(path)
    assert trials == len(frame)
    for trial in frame.trial_id:
        part = table[table.trial_id == trial]
        np.testing.assert_allclose(np.diff(part.t), 1e-3, atol=1e-9)
        assert {"ball_x", "stereo_x", "est_x", "q_d1", "q1", "tau4", "event"} <= set(table.columns)
        assert "swing_start" in set(part.event) or not frame.set_index("trial_id").loc[trial, "swung"]


def test_truncated_log_is_read_up_to_the_damage_with_a_warning(run, tmp_path):
    out, frame = run
    whole = (out / "logs" / f"{frame.trial_id[0]}.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(whole[: len(whole) // 2])
    with pytest.warns(UserWarning, match="truncated or corrupt"):
        partial = read_log(cut)
    complete = read_log(out / "logs" / f"{frame.trial_id[0]}.mcap")
    assert 0 < len(partial.get("/ball/truth", [])) < len(complete["/ball/truth"])
    assert partial["/ball/truth"] == complete["/ball/truth"][: len(partial["/ball/truth"])]


def test_a_json_record_keeps_every_float_and_writes_non_finite_as_null(tmp_path):
    """The writer's JSON (orjson) against the standard library's reading: finite floats come back the same float64
    (shortest round-trip text), NaN and inf as null (JSON has neither), numpy arrays and scalars as numbers."""
    from batbot.core.experiments.trial_log import TrialLogWriter

    rng = np.random.default_rng(3)
    values = (rng.standard_normal(200) * 10.0 ** rng.integers(-12, 12, 200)).tolist()
    payload = {"t": 0.001, "position": np.array([1.5, np.nan, -np.inf]), "velocity": values,
               "scalar": np.float64(2.0) / 3.0, "count": np.int64(7), "flag": np.bool_(True), "gap": math.inf}
    writer = TrialLogWriter(tmp_path / "x.mcap")
    writer.write("/ball/truth", 0.001, payload)
    writer.close()
    (t, got), = read_log(tmp_path / "x.mcap")["/ball/truth"]
    assert t == 0.001
    assert got == {"count": 7, "flag": True, "gap": None, "position": [1.5, None, None], "scalar": 2.0 / 3.0,
                   "t": 0.001, "velocity": values}
    assert all(a == b for a, b in zip(got["velocity"], values, strict=True))  # bit for bit, not approximately


def _nan_equal(a, b) -> bool:
    """Two decoded log payloads equal, NaN equal to NaN (a JSON record writes non-finite floats as null)."""
    return a == b or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b))


def test_a_summary_log_recorded_at_100_hz_is_the_one_recorded_at_1_khz(throws, tmp_path):
    """A summary log's trial keeps only the ticks its log writes (every 10th, and the last) and stops its cameras
    when the planner stops reading them: the row and every message of the log are those of a trial that recorded
    every tick with everything, and the recording keeps about a tenth of the ticks."""
    from batbot.core.experiments.executor import SIMULATE_LOGS
    from batbot.core.experiments.records import ALL_TICKS
    from batbot.core.experiments.trial import Throw, run_trial
    from batbot.core.experiments.trial_log import write_trial_log
    from batbot.core.world.robot import Robot

    robot = Robot(CONFIG.robot_profile)
    summary = SIMULATE_LOGS["summary"].recording
    assert summary.every == 10 and not summary.sensing
    for row in throws.to_dict("records"):
        throw = Throw.from_row(row)
        full = run_trial(CONFIG, robot, throw, 4, keep_ticks=True, recording=ALL_TICKS)
        part = run_trial(CONFIG, robot, throw, 4, keep_ticks=True, recording=summary)
        bare = run_trial(CONFIG, robot, throw, 4)
        assert all(_nan_equal(full.row[k], part.row[k]) and _nan_equal(full.row[k], bare.row[k]) for k in full.row)
        assert part.ticks[-1].t == full.ticks[-1].t and len(part.ticks) <= len(full.ticks) // 10 + 2
        # its cameras and estimator stop with the planner's reading (from the planned impact on), a full one's do not
        impact = next(e.t for e in full.events if e.name == "planned_impact")
        assert any(tick.measurement is not None for tick in full.ticks if tick.t > impact + 0.02)
        assert all(tick.measurement is None and tick.prediction is None and tick.heads is None
                   for tick in part.ticks if tick.t > impact + 0.02)
        logs = []
        for name, outcome in (("full", full), ("part", part)):
            path = write_trial_log(tmp_path / f"{name}-{throw.throw_id}.mcap", outcome, CONFIG, robot, {"seed": 4},
                                   "summary")
            logs.append({topic: messages for topic, messages in read_log(path).items() if topic != "@metadata"})
        assert logs[0].keys() == logs[1].keys() and len(logs[0]["/arm/state"]) > 30
        for topic, messages in logs[0].items():
            assert len(messages) == len(logs[1][topic]), topic
            for (t0, m0), (t1, m1) in zip(messages, logs[1][topic], strict=True):
                assert t0 == t1 and m0.keys() == m1.keys() and all(_nan_equal(m0[k], m1[k]) for k in m0), topic


def test_slower_cameras_expose_on_every_nth_tick_only(throws):
    """At 200 Hz the cameras expose every 5th tick of the 1 kHz loop: every measurement the trial receives was
    captured on a multiple of 5 ms and arrives one frame (5 ms) later, and none arrives in between."""
    from batbot.core.experiments.trial import Throw, run_trial
    from batbot.core.world.robot import Robot

    config = CONFIG.with_fields({"vision.frame_rate_hz": 200.0, "vision.latency_ms": 5})
    assert config.vision_frame_ticks == 5
    throw = Throw.from_row(throws.to_dict("records")[0])
    outcome = run_trial(config, Robot(config.robot_profile), throw, 4, keep_ticks=True)
    arrivals = [(tick.t, tick.measurement) for tick in outcome.ticks if tick.measurement is not None]
    assert len(arrivals) > 20
    for t, m in arrivals:
        assert round(t * 1000) % 5 == 0 and abs(t - round(t * 200) / 200) < 1e-9
        assert abs(m.t_capture - round(m.t_capture * 200) / 200) < 1e-9 and m.t_available - m.t_capture == \
            pytest.approx(0.005, abs=1e-9)
    assert outcome.row["swung"]
