"""The contact record with Bullet substeps (core/world/simulation.py, `sim.substeps` > 1): the normal impulse of an
episode is the sum of force x substep over its substeps, so it equals the ball's momentum change along the normal
(less gravity's share over the same time), measured here from the ball's velocity at whole 1 ms ticks around the
contact, whatever the substeps; the world's clock counts 1 ms per tick."""

import numpy as np
import pytest

from batbot.core.config import load_config
from batbot.core.planning.swing_design import design_swing
from batbot.core.world.ball_config import BallConfig
from batbot.core.world.sim_config import SimConfig
from batbot.core.world.simulation import BatWorld

CONFIG = load_config()
NO_AIR = dict(drag=False, magnus=False)  # no drag, no Magnus: gravity and the bat are the only forces
G = np.array([0.0, 0.0, -9.81])  # m/s^2, the world's gravity (BatWorld sets it)
TICK = 0.001  # s


@pytest.fixture(scope="module")
def posture(robot):
    """The nominal hitting posture (the bat's normal toward the pitcher is about +x)."""
    return design_swing(robot, CONFIG.planner).nominal


def bracket(world: BatWorld, q: np.ndarray, ticks: int) -> tuple[np.ndarray, np.ndarray, float]:
    """Step `ticks` ticks holding q; the ball's velocity (m/s) at the tick before the first tick with contact and
    now, and the time between (s)."""
    v_before, t_before = world.ball_state()[1].copy(), world.time
    for _ in range(ticks):
        if not world.contacts:
            v_before, t_before = world.ball_state()[1].copy(), world.time
        world.step(q, np.zeros(4))
    return v_before, world.ball_state()[1].copy(), world.time - t_before


def momentum_along_normal(world: BatWorld, v0: np.ndarray, v1: np.ndarray, duration: float) -> float:
    """N s: m (v1 - v0 - g T) . n, the momentum the bat gave the ball along the episode's normal; friction pushes
    across the normal, gravity is taken out."""
    (episode,) = world.contacts
    return world.ball_config.mass * float((v1 - v0 - G * duration) @ episode.normal)


def head_on(robot, posture, substeps: int, restitution: float, ticks: int = 60):
    """A 7 m/s ball along -x at the held bat's point, 0.2 m in front of it."""
    world = BatWorld(robot, SimConfig(substeps=substeps), BallConfig(restitution=restitution, **NO_AIR))
    target = robot.bat_point(posture.q, posture.q5)
    world.reset(posture.q, target + np.array([0.2, 0.0, 0.0]), [-7.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    return world, bracket(world, posture.q, ticks)


@pytest.mark.parametrize("substeps", [1, 2, 4])
def test_a_rebound_impulse_is_the_balls_momentum_change(robot, posture, substeps):
    """e = 0.6: one substep of force; impulse = m dv . n (about 0.103 N s for 7 m/s in, ~4 m/s out), and the
    normal is a unit vector pointing from the bat toward the pitcher."""
    world, (v0, v1, duration) = head_on(robot, posture, substeps, 0.6)
    try:
        (episode,) = world.contacts
        assert episode.steps == 1
        assert np.linalg.norm(episode.normal) == pytest.approx(1.0, abs=1e-12) and episode.normal[0] > 0.99
        assert episode.impulse == pytest.approx(momentum_along_normal(world, v0, v1, duration), rel=1e-3)
        # the episode's own states just before and after its substep say the same over that substep alone
        v_in, v_out = np.asarray(episode.before[3]), np.asarray(episode.after[3])
        sub = TICK / substeps
        assert episode.impulse == pytest.approx(momentum_along_normal(world, v_in, v_out, sub), rel=1e-4)
        # at most (1 + e) m 7 m/s (an immovable bat); the held arm's finite effective mass at the point gives a
        # few per cent less
        assert 0.9 < episode.impulse / (world.ball_config.mass * 7.0 * 1.6) < 1.0
    finally:
        world.close()


@pytest.mark.parametrize("substeps", [2, 4])
def test_a_dead_ball_impulse_sums_the_force_over_many_substeps(robot, posture, substeps):
    """e = 0: the bat pushes on the ball for tens of substeps (its force keeps the ball from sinking in); the
    impulse over all of them is still m (dv - g T) . n."""
    world, (v0, v1, duration) = head_on(robot, posture, substeps, 0.0)
    try:
        (episode,) = world.contacts
        assert episode.steps >= 4 * substeps
        assert episode.impulse == pytest.approx(momentum_along_normal(world, v0, v1, duration), rel=1e-3)
    finally:
        world.close()


def drop_on_top(robot, posture, substeps: int, ticks: int = 40):
    """A ball (e = 0) dropped at 1 m/s onto the top of the held bat, 1 cm above it: it lands and rests there, the
    bat holding it up against gravity for the rest of the ticks."""
    world = BatWorld(robot, SimConfig(substeps=substeps), BallConfig(restitution=0.0, **NO_AIR))
    a = robot.bat_point(posture.q, robot.tool_d)
    b = robot.bat_point(posture.q, robot.tool_d + robot.bat_length)
    axis = (b - a) / np.linalg.norm(b - a)
    up = np.array([0.0, 0.0, 1.0]) - axis[2] * axis  # the bat's upward normal (perpendicular to its axis)
    up /= np.linalg.norm(up)
    start = robot.bat_point(posture.q, posture.q5) + up * (robot.bat_radius + world.ball_config.radius + 0.01)
    world.reset(posture.q, start, [0.0, 0.0, -1.0], [0.0, 0.0, 0.0])
    return world, bracket(world, posture.q, ticks), up


@pytest.mark.parametrize("substeps", [1, 2, 4])
def test_a_ball_resting_on_the_bat_is_held_by_the_summed_impulse(robot, posture, substeps):
    """The landing and then the bat's support against gravity: the episode stays open, it has a positive force
    in every substep since it began (steps = the substeps since t_start), and its impulse is the ball's
    momentum change along the normal less gravity's over the time, m (dv - g T) . n ~ 0.0117 N s."""
    world, (v0, v1, duration), up = drop_on_top(robot, posture, substeps)
    try:
        (episode,) = world.contacts
        assert episode.open
        np.testing.assert_array_equal(episode.after[3], world.ball_state()[1])  # its last substep is the last one
        assert episode.steps == round((world.time - episode.t_start) * 1000 * substeps)
        assert episode.normal @ up > 0.999
        assert episode.impulse == pytest.approx(momentum_along_normal(world, v0, v1, duration), rel=1e-4)
        # more than the landing's m |v . n| ~ m 1 m/s: the support against gravity since then adds to it
        assert episode.impulse > world.ball_config.mass * 1.0 * up[2]
    finally:
        world.close()


def test_the_impulse_does_not_depend_on_the_substeps(robot, posture):
    """Physics, not bookkeeping: the resting ball's impulse over the same 40 ms is the same with 1, 2 and 4
    substeps per tick (a share of each substep, or a whole tick per substep, would be off by 2-4x)."""
    impulses = []
    for substeps in (1, 2, 4):
        world, _, _ = drop_on_top(robot, posture, substeps)
        impulses.append(world.contacts[0].impulse)
        world.close()
    assert impulses[1] == pytest.approx(impulses[0], rel=3e-3)
    assert impulses[2] == pytest.approx(impulses[0], rel=3e-3)


@pytest.mark.parametrize("substeps", [2, 4])
def test_the_clock_counts_ticks_and_the_contact_starts_on_a_substep(robot, posture, substeps):
    """After 30 ticks the world's time is 30 ms whatever the substeps; the rebound's contact starts at the
    start of a substep (a multiple of 1 ms / substeps) within one substep of when the ball's surface reaches
    the bat's: 0.2 m - (bat radius + ball radius) / n_x at 7 m/s, ~15 ms."""
    world, _ = head_on(robot, posture, substeps, 0.6, ticks=30)
    try:
        assert world.time == pytest.approx(0.030, abs=1e-12)
        (episode,) = world.contacts
        sub = TICK / substeps
        assert episode.t_start / sub == pytest.approx(round(episode.t_start / sub), abs=1e-6)
        gap = 0.2 - (robot.bat_radius + world.ball_config.radius) / episode.normal[0]
        assert abs(episode.t_start - gap / 7.0) <= sub + 1e-4
    finally:
        world.close()


@pytest.mark.parametrize("substeps", [1, 4])
def test_the_contact_point_is_on_the_bats_surface(robot, posture, substeps):
    """The impulse-weighted contact point lies on the bat's surface, one bat radius (5 cm) from its axis (the
    axis by Pinocchio's kinematics at the posture just before the contact), on the side of the normal, whether one
    substep pushed (rebound) or many (resting ball)."""
    for world in (head_on(robot, posture, substeps, 0.6)[0], drop_on_top(robot, posture, substeps)[0]):
        try:
            (episode,) = world.contacts
            frame = robot.bat_placement(np.asarray(episode.before[0]))
            a, axis = frame.translation, frame.rotation[:, 2]
            point = episode.point
            off_axis = (point - a) - ((point - a) @ axis) * axis
            assert np.linalg.norm(off_axis) == pytest.approx(robot.bat_radius, abs=1e-3)
            assert off_axis @ episode.normal > 0.99 * robot.bat_radius
            assert 0.0 < (point - a) @ axis < robot.bat_length
        finally:
            world.close()
