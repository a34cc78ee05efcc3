"""The ticks before the first swing attempt, shared by the trials of one throw under the three trajectory
generators: every row is the one the trial gives alone, bit for bit, and the ticks are really skipped."""

import numpy as np
import pytest
from trial_rows import CAMERA_FAULTS, same_row

from batbot.core.experiments.shared_start import SharedStarts
from batbot.core.experiments.trial import TICK, Throw, run_trial, trial_rng
from batbot.core.planning.generators import VARIANTS
from batbot.core.planning.planner import HybridPlanner
from batbot.core.sensing.vision.replay import SharedFrames
from batbot.core.sensing.vision.stereo import StereoVision
from batbot.core.throws.aiming import generate_throws
from batbot.core.world.robot import Robot
from batbot.core.world.simulation import BatWorld

SEED = 2006


@pytest.fixture(scope="module")
def throws(paper):
    return [Throw.from_row(r) for r in generate_throws(paper.throws, paper.ball, 3, SEED).to_dict("records")]


@pytest.mark.parametrize("faults", [{}, CAMERA_FAULTS], ids=["clean cameras", "every camera fault"])
def test_trials_taking_over_the_start_of_their_throw_give_the_rows_they_give_alone(paper, throws, faults):
    """The three generators x both estimators, throw by throw: each estimator's quintic saves its state at its
    first swing attempt, the septic and Ruckig take it over there. Every row is the row of the trial run alone (in
    the same world, between the shared ones), and each saved start was taken over twice, skipping its ticks."""
    configs = [paper.with_fields({"planner.variant": v, "estimator.kind": e, **faults})
               for v in VARIANTS for e in ("rls", "kalman")]
    robot = Robot(paper.robot_profile)
    frames, starts = SharedFrames(), SharedStarts()
    with BatWorld(robot, paper.sim, paper.ball) as world:
        for throw in throws:
            for config in configs:
                alone = run_trial(config, robot, throw, SEED, world=world).row
                shared = run_trial(config, robot, throw, SEED, world=world, frames=frames, starts=starts).row
                assert same_row(alone, shared), (throw.throw_id, config.planner.variant, config.estimator.kind)
        starts.release()
    counts = starts.counts
    assert counts.saved == 2 * len(throws) and counts.forked == 2 * counts.saved
    assert counts.ticks_skipped > counts.forked * 100  # the ball is seen ~65 ms after release, t_b = 230 ms later


def test_a_start_is_taken_over_only_by_the_same_configuration_but_for_the_generator(paper, throws):
    """Another estimator, other cameras or another t_b on the same throw start on their own."""
    robot = Robot(paper.robot_profile)
    frames, starts = SharedFrames(), SharedStarts()
    others = [paper.with_fields(f) for f in ({"estimator.kind": "kalman"}, {"vision.pixel_noise_sd": 6.0},
                                              {"planner.hit_time": 0.25})]
    with BatWorld(robot, paper.sim, paper.ball) as world:
        run_trial(paper, robot, throws[0], SEED, world=world, frames=frames, starts=starts)
        for config in others:
            shared = run_trial(config, robot, throws[0], SEED, world=world, frames=frames, starts=starts).row
            assert same_row(shared, run_trial(config, robot, throws[0], SEED, world=world).row)
        starts.release()
    assert starts.counts.forked == 0 and starts.counts.saved == 1 + len(others)


def test_a_recorded_or_clocked_trial_runs_every_tick_itself(paper, throws):
    """A trial that keeps its ticks (a log) or whose stages are timed (the benchmark) needs every tick of its own."""
    robot = Robot(paper.robot_profile)
    frames, starts = SharedFrames(), SharedStarts()
    septic = paper.with_fields({"planner.variant": "septic"})
    with BatWorld(robot, paper.sim, paper.ball) as world:
        run_trial(paper, robot, throws[0], SEED, world=world, frames=frames, starts=starts)
        logged = run_trial(septic, robot, throws[0], SEED, keep_ticks=True, world=world, frames=frames, starts=starts)
        assert logged.ticks[0].t == 0.0 and len(logged.ticks) > 300
        marks = []
        run_trial(septic, robot, throws[0], SEED, world=world, frames=frames, starts=starts, clock=marks.append)
        assert marks[:8] == list(range(8))  # tick 0 timed, stage by stage
        starts.release()
    assert starts.counts.forked == 0


def test_a_restored_world_steps_as_the_saved_one_would_have_through_the_contact(paper, throws):
    """Bullet's saved state, restored after other steps, goes on bit for bit as the uninterrupted world, the bat's
    contact with the ball included."""
    robot = Robot(paper.robot_profile)
    planner = HybridPlanner(robot, paper.planner)
    with BatWorld(robot, paper.sim, paper.ball) as world:
        batted = next(t for t in throws if run_trial(paper, robot, t, SEED, world=world).row["contact"])
        commands, servo = [], world.servo  # the batted trial's commands, tick by tick
        world.servo = lambda q_d, qd_d: commands.append((q_d.copy(), qd_d.copy())) or servo(q_d, qd_d)
        run_trial(paper, robot, batted, SEED, world=world)
        world.servo = servo

        def states(start: int, stop: int) -> np.ndarray:
            out = []
            for q_d, qd_d in commands[start:stop]:
                world.servo(q_d, qd_d)
                s = world.advance()
                out.append(np.concatenate([s.q, s.qd, *world.ball_state()]))
            return np.array(out)

        world.reset(planner.q_s, batted.position, batted.velocity, batted.spin)
        through = states(0, len(commands))
        assert world.contacts  # the comparison covers the contact
        k = len(commands) // 2
        world.reset(planner.q_s, batted.position, batted.velocity, batted.spin)
        states(0, k)
        saved = world.save_state()
        states(k, k + 40)  # elsewhere meanwhile
        world.restore_state(saved)
        world.drop_state(saved)
        np.testing.assert_array_equal(states(k, len(commands)), through[k:])
        assert world.contacts


def test_cameras_taken_over_from_a_replay_gone_on_alone_deliver_what_it_delivers(paper, throws):
    """A fork point of a replay that left the recording's ball (and computes its own frames) carries the cameras'
    whole state: the cameras that take it over deliver the same measurements from there on."""
    throw = throws[0]
    key, vision_key = (SEED, throw.throw_id, 0.0), paper.vision.model_dump_json()

    def cameras(shared):
        vision = StereoVision(paper.vision, trial_rng(SEED, throw.throw_id))
        vision.reset(throw.position)
        return shared.cameras(vision, key, vision_key)

    def ball(k: int, moved: bool) -> np.ndarray:
        t = k * TICK
        return throw.position + throw.velocity * t + np.array([0.0, 0.02 if moved else 0.0, -4.9 * t * t])

    shared = SharedFrames()
    recording = cameras(shared)
    for k in range(150):
        recording.expose(k * TICK, ball(k, False))
        recording.process(k * TICK)
    replay, delivered = cameras(shared), []
    for k in range(150):
        replay.expose(k * TICK, ball(k, k >= 60))  # leaves the recording's ball at tick 60
        delivered.append(replay.process(k * TICK))
        if k == 100:
            point = replay.fork_point()
    assert point.state is not None and point.frames == 101
    taken = cameras(shared)
    taken.resume_at(point)
    for k in range(101, 150):
        taken.expose(k * TICK, ball(k, True))
        m, expected = taken.process(k * TICK), delivered[k]
        assert (m is None) == (expected is None)
        if m is not None:
            assert m.t_capture == expected.t_capture and np.array_equal(m.position, expected.position)
    assert sum(m is not None for m in delivered[101:]) > 20


def test_the_strike_zones_verdict_is_computed_once_per_throw_and_planner_config(paper, throws, monkeypatch):
    """The trials of both estimators share their planner's verdict on the throw's crossing (`zone_refusal`); another
    generator or another limit fraction gets its own, and each row's is the one of the trial run alone."""
    calls = []
    zone_refusal = HybridPlanner.zone_refusal

    def counted(self, point):
        calls.append(self.variant)
        return zone_refusal(self, point)

    monkeypatch.setattr(HybridPlanner, "zone_refusal", counted)
    planners = [{"planner.variant": "quintic"}, {"planner.variant": "ruckig"},
                {"planner.variant": "quintic", "planner.limit_fraction": 0.5}]
    configs = [paper.with_fields({**planner, "estimator.kind": e}) for planner in planners for e in ("rls", "kalman")]
    robot = Robot(paper.robot_profile)
    frames, starts = SharedFrames(), SharedStarts()
    columns = ("cross_in_zone", "cross_refusal_kind", "cross_refusal_joint", "cross_refusal_amount")
    with BatWorld(robot, paper.sim, paper.ball) as world:
        for throw in throws[:2]:
            for config in configs:
                calls.clear()
                alone = run_trial(config, robot, throw, SEED, world=world).row
                assert calls == [config.planner.variant]
                calls.clear()
                shared = run_trial(config, robot, throw, SEED, world=world, frames=frames, starts=starts).row
                assert len(calls) == (config.estimator.kind == "rls")  # the kalman trial takes the rls trial's
                assert same_row({c: alone[c] for c in columns}, {c: shared[c] for c in columns})
        starts.release()
