"""Camera frames shared by the trials of one throw, and cameras stopped once nothing reads them: the rows are the
ones every trial gives alone, bit for bit, and the work skipped is really skipped."""

import pytest
from trial_rows import CAMERA_FAULTS, same_row

from batbot.core.experiments import cluster, sweep
from batbot.core.experiments.executor import SWEEP_LOGS
from batbot.core.experiments.trial import TICK, Throw, run_trial
from batbot.core.sensing.vision.replay import SharedFrames
from batbot.core.sensing.vision.stereo import StereoVision
from batbot.core.throws.aiming import generate_throws
from batbot.core.world.robot import Robot
from batbot.core.world.simulation import BatWorld

SEED = 2006


@pytest.fixture(scope="module")
def throw_rows(paper):
    return generate_throws(paper.throws, paper.ball, 4, SEED).to_dict("records")


@pytest.fixture(scope="module")
def throws(throw_rows):
    return [Throw.from_row(r) for r in throw_rows]


def test_trials_of_a_throw_sharing_their_frames_give_the_rows_they_give_alone(paper, throws):
    """Two generators x two estimators with every camera fault on, throw by throw: the first trial records, the
    others replay it until their ball leaves the recording's path (a contact) and then compute their own frames
    from the recorded state. Every row is the row of the trial run alone, and both sharing and going on alone
    happened (so the comparison covers them)."""
    configs = [paper.with_fields({"planner.variant": v, "estimator.kind": e, **CAMERA_FAULTS})
               for v in ("quintic", "ruckig") for e in ("rls", "kalman")]
    robot = Robot(paper.robot_profile)
    shared = SharedFrames()
    with BatWorld(robot, paper.sim, paper.ball) as world:
        for throw in throws:
            for config in configs:
                alone = run_trial(config, robot, throw, SEED, world=world).row
                with_shared = run_trial(config, robot, throw, SEED, world=world, frames=shared).row
                assert same_row(alone, with_shared), (throw.throw_id, config.planner.variant, config.estimator.kind)
    counts = shared.counts
    assert counts.recorded == len(throws)
    assert counts.replayed > 3 * len(throws) * 200  # most of the other three trials' frames came from the recording
    assert counts.forked >= len(throws)  # and some trials went on with their own cameras after a contact


def test_replays_that_outlive_the_recording_record_the_frames_after_it_for_the_next(paper, throws):
    """A recording that stops sensing early (its estimator never confident, its planner waiting for it: no swing, its
    cameras stop when the window closes): the first replay goes on from the recording's last frame and records the
    frames after it, and the next replay takes those too, up to its own contact. Every row is the row of the trial run
    alone."""
    blind = paper.with_fields({"estimator.min_samples": 1000, "planner.start_policy": "wait", **CAMERA_FAULTS})
    swinging = [paper.with_fields({"planner.variant": v, **CAMERA_FAULTS}) for v in ("quintic", "ruckig")]
    robot = Robot(paper.robot_profile)
    with BatWorld(robot, paper.sim, paper.ball) as world:
        for throw in throws[1:3]:  # (the two of the four the paper's robot swings at)
            shared = SharedFrames()
            row = run_trial(blind, robot, throw, SEED, world=world, frames=shared).row
            assert not row["swung"]
            replayed = []
            for config in swinging:
                before = shared.counts.replayed
                row = run_trial(config, robot, throw, SEED, world=world, frames=shared).row
                assert row["swung"] and same_row(row, run_trial(config, robot, throw, SEED, world=world).row)
                replayed.append(shared.counts.replayed - before)
            extended = shared.counts.extended
            assert extended > 50  # the first replay recorded the frames of its swing after the recording's end
            assert replayed[1] > replayed[0] + extended // 2  # and the second took them (up to its contact)


def test_a_trial_of_other_cameras_records_its_own_frames(paper, throws):
    """Another vision config on the same throw is not replayed from the first one's recording (its frames differ);
    it records, and its row is its own."""
    robot = Robot(paper.robot_profile)
    shared = SharedFrames()
    other = paper.with_fields({"vision.pixel_noise_sd": 6.0})
    with BatWorld(robot, paper.sim, paper.ball) as world:
        run_trial(paper, robot, throws[0], SEED, world=world, frames=shared)
        row = run_trial(other, robot, throws[0], SEED, world=world, frames=shared).row
        assert same_row(row, run_trial(other, robot, throws[0], SEED, world=world).row)
    assert shared.counts.recorded == 2 and shared.counts.replayed == 0


def _counting_exposures(monkeypatch) -> list:
    calls = []
    expose = StereoVision.expose

    def counted(self, t, world_p_ball):
        calls.append(t)
        return expose(self, t, world_p_ball)

    monkeypatch.setattr(StereoVision, "expose", counted)
    return calls


def test_an_unrecorded_trial_stops_its_cameras_once_the_planner_no_longer_reads_estimates(paper, throws,
                                                                                          monkeypatch):
    """The cameras run up to the tick of the planned impact and not after it (the follow-through reads no estimate);
    a recorded trial runs them to its end for its log; both give the same row."""
    robot = Robot(paper.robot_profile)
    calls = _counting_exposures(monkeypatch)
    with BatWorld(robot, paper.sim, paper.ball) as world:
        unrecorded = run_trial(paper, robot, throws[1], SEED, world=world).row
        exposed_unrecorded = len(calls)
        calls.clear()
        recorded = run_trial(paper, robot, throws[1], SEED, world=world, keep_ticks=True).row
    assert unrecorded["swung"] and same_row(unrecorded, recorded)
    ticks = round(unrecorded["sim_time"] / TICK)
    impact_tick = round((unrecorded["swing_start_t"] + unrecorded["swing_time"]) / TICK)
    assert exposed_unrecorded == impact_tick + 1 < ticks
    assert len(calls) == ticks


def _args(paper, throw_rows, variants):
    """run_task's arguments, grid-major (as a sweep plans them)."""
    policy = SWEEP_LOGS["none"]
    return [(paper.with_fields({"planner.variant": v}).model_dump_json(), {"planner.variant": v}, row, SEED, policy,
             "s", "all") for v in variants for row in throw_rows]


def test_tasks_run_throw_by_throw_in_the_grids_order(paper, throw_rows):
    tasks = [(f"id{i}", a[1], None, a[2]) for i, a in enumerate(_args(paper, throw_rows, ("quintic", "septic")))]
    ordered = sweep.throw_major(tasks)
    assert [(t[3]["throw_id"], t[1]["planner.variant"]) for t in ordered] == [
        (row["throw_id"], v) for row in throw_rows for v in ("quintic", "septic")]


@pytest.mark.parametrize(("variants", "size", "sizes"), [
    (("quintic", "septic", "ruckig"), 7, [6, 6]),  # two throws (3 trials each) per batch, never a throw cut
    (("quintic", "septic", "ruckig"), 3, [3, 3, 3, 3]),
    (("quintic", "septic", "ruckig"), 2, [2, 1, 2, 1, 2, 1, 2, 1]),  # a throw larger than a batch: cut by size
    (("quintic",), 16, [4]),
])
def test_batches_keep_a_throws_trials_together(paper, throw_rows, variants, size, sizes):
    args = _args(paper, throw_rows, variants)
    ordered = sorted(args, key=lambda a: a[2]["throw_id"])
    batches = cluster.batches_of(ordered, size)
    assert [len(b) for b in batches] == sizes
    assert [a for b in batches for a in b] == ordered  # every trial once, in order
    if size >= len(variants):
        assert all(len({a[2]["throw_id"] for a in b}) * len(variants) == len(b) for b in batches)


def test_a_batch_shares_the_frames_of_its_throws(paper, throw_rows, monkeypatch):
    """`batch_results` hands one SharedFrames to the trials of a batch (throw-major): every throw records once."""
    made = []

    class Counted(SharedFrames):
        def __init__(self):
            super().__init__()
            made.append(self)

    monkeypatch.setattr(sweep, "SharedFrames", Counted)
    args = sorted(_args(paper, throw_rows[:2], ("quintic", "septic")), key=lambda a: a[2]["throw_id"])
    results = list(sweep.batch_results(args))
    assert len(results) == 4 and len(made) == 1
    assert made[0].counts.recorded == 2 and made[0].counts.replayed > 200
    assert all(r.row["error"] == "" for r in results)


def _messages(path) -> list[tuple]:
    """(topic, log time ns, bytes) of every message of an MCAP, in file order."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return [(c.topic, m.log_time, m.data) for _, c, m in make_reader(f).iter_messages(log_time_order=False)]


def test_a_recorded_trial_replaying_the_frames_of_its_throw_writes_the_log_it_writes_alone(paper, throws, tmp_path):
    """A recorded trial (a failure's rerun for its log) replays the frames its throw's first trial recorded, and takes
    each replayed frame's head angles from the recording: its MCAP is the one it writes with its own cameras, message
    for message, byte for byte (heads in /tf, measurements in /vision/stereo, estimates, arm and ball)."""
    from batbot.core.experiments.trial_log import write_trial_log

    configs = [paper.with_fields({"planner.variant": v, **CAMERA_FAULTS}) for v in ("quintic", "ruckig")]
    robot = Robot(paper.robot_profile)
    with BatWorld(robot, paper.sim, paper.ball) as world:
        for throw in throws[:2]:
            shared = SharedFrames()
            run_trial(configs[0], robot, throw, SEED, world=world, frames=shared)  # the recording (unrecorded trial)
            for config in configs:
                logs = []
                for frames in (None, shared):
                    outcome = run_trial(config, robot, throw, SEED, world=world, keep_ticks=True, frames=frames)
                    logs.append(write_trial_log(tmp_path / f"{len(logs)}.mcap", outcome, config, robot, {}))
                alone, replayed = (_messages(p) for p in logs)
                assert len(alone) > 2000 and alone == replayed, (throw.throw_id, config.planner.variant)
            assert shared.counts.replayed > 300  # the two recorded trials took most of their frames from the recording


def test_only_a_trial_that_keeps_camera_images_runs_its_own_cameras(paper, throws):
    """Images are its own exposures' pixels, which a replay does not have: a recorded trial with images runs its own
    cameras (and logs images); one without images, or an unrecorded one whatever its image rate, replays."""
    robot = Robot(paper.robot_profile)
    shared = SharedFrames()
    with BatWorld(robot, paper.sim, paper.ball) as world:
        run_trial(paper, robot, throws[0], SEED, world=world, frames=shared)  # the recording
        replayed = shared.counts.replayed
        imaged = run_trial(paper, robot, throws[0], SEED, world=world, keep_ticks=True, image_every=10, frames=shared)
        assert shared.counts.replayed == replayed and any(t.images is not None for t in imaged.ticks)
        run_trial(paper, robot, throws[0], SEED, world=world, image_every=10, frames=shared)
        assert shared.counts.replayed > replayed + 150  # (the recording spans the first trial's sensing, ~180 frames)
