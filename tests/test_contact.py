"""Contact physics that matches its config, and what counts as a batted ball (core/simulation, core/outcome)."""

import math

import numpy as np
import pybullet as p
import pytest

from batbot.core.config import load_config
from batbot.core.experiments.outcome import Contact, Outcome, classify
from batbot.core.experiments.outcome_config import OutcomeConfig
from batbot.core.experiments.trial import contact_of
from batbot.core.planning.swing_design import design_swing
from batbot.core.world.ball_config import BallConfig
from batbot.core.world.sim_config import SimConfig
from batbot.core.world.simulation import BatWorld

CONFIG = load_config()
NO_AIR = dict(drag=False, magnus=False)


@pytest.fixture(scope="module")
def posture(robot):
    """The nominal hitting posture: the bat lies in the plane x = 0.33 m, its normal there is about +x."""
    return design_swing(robot, CONFIG.planner).nominal


def link_state(world: BatWorld) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """PyBullet's own bat link state: centre of mass, its velocity and the angular velocity (world)."""
    state = p.getLinkState(world.body, world.bat_link, computeLinkVelocity=1, computeForwardKinematics=1,
                           physicsClientId=world.client)
    return np.array(state[0]), np.array(state[6]), np.array(state[7])


def point_velocity(state, point) -> np.ndarray:
    """Velocity of the bat-fixed point at `point` from a link state: v_com + w x (p - com)."""
    com, linear, angular = state
    return linear + np.cross(angular, np.asarray(point) - com)


def head_on(robot, posture, restitution: float, speed: float, offset=(0.0, 0.0, 0.0)):
    """A ball thrown at `speed` along -x at the held bat's point (plus `offset`, m); returns the world after the
    contact, the restitution along the contact normal computed from PyBullet's own states (the ball's velocity,
    the bat link's velocity at the contact point, just before and just after the contact step), and the ball's
    momentum change along the normal."""
    world = BatWorld(robot, SimConfig(), BallConfig(restitution=restitution, **NO_AIR))
    target = robot.bat_point(posture.q, posture.q5) + np.asarray(offset)
    world.reset(posture.q, target + np.array([0.2, 0.0, 0.0]), [-speed, 0.0, 0.0], [0.0, 0.0, 0.0])
    for _ in range(200):
        v_in, link_in = world.ball_state()[1].copy(), link_state(world)
        world.step(posture.q, np.zeros(4))
        points = p.getContactPoints(world.body, world.ball, world.bat_link, -1, physicsClientId=world.client)
        if points and sum(pt[9] for pt in points) > 0:
            break
    else:
        raise AssertionError("no contact")
    normal, point = -np.asarray(points[0][7]), points[0][5]  # contactNormalOnB points from the ball to the bat
    v_out, link_out = world.ball_state()[1].copy(), link_state(world)
    approach = (v_in - point_velocity(link_in, point)) @ normal
    separation = (v_out - point_velocity(link_out, point)) @ normal
    return world, -separation / approach, world.ball_config.mass * float((v_out - v_in) @ normal)


@pytest.mark.parametrize("restitution", [0.4, 0.6, 0.8])
@pytest.mark.parametrize("speed", [5.0, 7.5, 10.0])
def test_effective_restitution_is_the_configured_one(robot, posture, restitution, speed):
    """Head-on at 5-10 m/s: the coefficient measured from PyBullet's own velocities (ball, and the bat link's
    velocity at the contact point) equals the configured one, and batbot's contact record says the same."""
    world, e, momentum = head_on(robot, posture, restitution, speed)
    try:
        assert e == pytest.approx(restitution, abs=0.03)
        contact = contact_of(robot, world.contacts[0])
        assert contact.restitution == pytest.approx(restitution, abs=0.03)
        assert contact.impulse == pytest.approx(momentum, rel=1e-3)  # the impulse is the ball's momentum change
        assert contact.steps == 1
    finally:
        world.close()


def test_restitution_does_not_depend_on_where_the_ball_meets_the_bat(robot, posture):
    """Off the bat's axis (the normal tilts) the coefficient stays the configured one."""
    for dz in (-0.04, 0.03):
        world, e, _ = head_on(robot, posture, 0.6, 7.0, offset=(0.0, 0.0, dz))
        world.close()
        assert e == pytest.approx(0.6, abs=0.03)


def test_pybullet_would_multiply_the_coefficients(robot, posture):
    """The reason the bat's own coefficient is 1: with 0.6 on both bodies PyBullet gives ~0.36."""
    world = BatWorld(robot, SimConfig(), BallConfig(restitution=0.6, **NO_AIR))
    p.changeDynamics(world.body, world.bat_link, restitution=0.6, physicsClientId=world.client)
    target = robot.bat_point(posture.q, posture.q5)
    world.reset(posture.q, target + np.array([0.2, 0.0, 0.0]), [-7.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    for _ in range(80):
        world.step(posture.q, np.zeros(4))
    contact = contact_of(robot, world.contacts[0])
    world.close()
    assert contact.restitution == pytest.approx(0.36, abs=0.03)


def test_a_fly_by_within_the_contact_margin_is_no_contact(robot, posture):
    """A ball passing 1 mm outside the bat: PyBullet reports contact points (at a positive distance, with zero
    force) but nothing pushes on the ball; the world records no contact episode and the ball flies on."""
    with BatWorld(robot, SimConfig(), BallConfig(**NO_AIR)) as world:
        p.setGravity(0.0, 0.0, 0.0, physicsClientId=world.client)  # a straight path past the bat
        world.reset(posture.q, [3.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
        a, b = world.bat_segment()
        axis = (b - a) / np.linalg.norm(b - a)
        across = np.cross(axis, [1.0, 0.0, 0.0])
        across /= np.linalg.norm(across)
        gap = robot.bat_radius + world.ball_config.radius + 0.001
        middle = a + 0.5 * (b - a)
        world.reset(posture.q, middle + gap * across + np.array([0.3, 0.0, 0.0]), [-7.0, 0.0, 0.0], [0, 0, 0])
        for _ in range(120):
            world.step(posture.q, np.zeros(4))
        assert world.contact_seen  # PyBullet saw the ball within its margin...
        assert world.contacts == []  # ...but no force: no contact
        np.testing.assert_allclose(world.ball_state()[1], [-7.0, 0.0, 0.0], atol=1e-6)


def make_contact(**changes) -> Contact:
    """A contact of a good hit: a 6 m/s bat into a 7 m/s ball, the ball leaving at 11 m/s toward the pitcher."""
    values = dict(t=0.40, q5=0.55, normal=np.array([1.0, 0.0, 0.0]), impulse=0.15, steps=1,
                  bat_velocity=np.array([6.0, 0.5, 0.0]), bat_velocity_after=np.array([5.5, 0.5, 0.0]),
                  ball_velocity_in=np.array([-7.0, 0.0, -1.0]), ball_velocity_out=np.array([11.0, -1.0, 2.0]))
    values.update(changes)
    return Contact(**values)


RULES = OutcomeConfig()


def test_a_good_contact_is_a_batted_ball():
    assert classify(make_contact(), True, 0.405, RULES) is Outcome.BATTED


@pytest.mark.parametrize(("changes", "expected"), [
    ({"impulse": 0.01}, Outcome.GRAZE),  # a graze: too little push
    ({"impulse": 0.0}, Outcome.GRAZE),
    ({"t": 0.52}, Outcome.OFF_WINDOW),  # in the follow-through, 115 ms after the planned impact
    ({"t": 0.30}, Outcome.OFF_WINDOW),  # before the bat is under way
    ({"bat_velocity": np.array([1.0, 0.0, 0.0])}, Outcome.PARKED_BAT),  # a bat nearly at rest
    ({"ball_velocity_out": np.array([2.0, -9.0, 1.0])}, Outcome.FOUL),  # off to the side
    ({"ball_velocity_out": np.array([1.0, 0.0, 10.0])}, Outcome.FOUL),  # a pop-up
    ({"ball_velocity_out": np.array([-3.0, 0.0, 0.0])}, Outcome.FOUL),  # on toward the catcher
])
def test_touches_are_not_batted_balls(changes, expected):
    outcome = classify(make_contact(**changes), True, 0.405, RULES)
    assert outcome is expected and outcome.is_touch


def test_no_swing_and_miss():
    assert classify(None, True, 0.4, RULES) is Outcome.MISS
    assert classify(make_contact(), False, math.nan, RULES) is Outcome.NO_SWING  # a ball that hit the parked bat


def test_contact_figures_are_derived_from_the_states():
    c = make_contact()
    assert c.bat_normal_speed == pytest.approx(6.0)
    assert c.exit_azimuth == pytest.approx(math.degrees(math.atan2(-1.0, 11.0)))
    assert c.exit_elevation == pytest.approx(math.degrees(math.atan2(2.0, math.hypot(11.0, 1.0))))
    assert c.restitution == pytest.approx((11.0 - 5.5) / 13.0)  # separation / approach along +x
