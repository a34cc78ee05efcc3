"""The rotors in the bat-ball impact (core/world/simulation.py, `BatWorld._rotor_correction`): PyBullet resolves the
contact on the link-only arm, the simulator corrects the impulse for the geared rotors' reflected inertia. Checked
against an analytic two-body impact computed here on its own terms: the held arm's effective mass along the normal
from a finite-difference Jacobian of the forward kinematics and Pinocchio's CRBA, and Newton's restitution,

    lambda = (1 + e) v_rel / (1/m_ball + 1/m_eff),   m_eff = 1 / (n^T J (M + diag(I_a))^-1 J^T n).

The ball is fired along a normal n of the bat (perpendicular to its axis) through the axis, so its spin and the
friction take no part, and the bat point's normal velocity is the axis point's (n . (w x r_bat n) = 0): J of
robot.bat_point is the contact point's along n. The arm holds its posture with gravity compensated (servo torque
g(q), the rotors' share zero), so the bat is at rest when the ball arrives."""

import numpy as np
import pinocchio as pin
import pytest
from test_contact import NO_AIR, link_state, make_contact, point_velocity, posture  # noqa: F401 (posture: a fixture)

from batbot.core.config import load_config
from batbot.core.experiments.trial import contact_of
from batbot.core.world.ball_config import BallConfig
from batbot.core.world.sim_config import SimConfig
from batbot.core.world.simulation import BatWorld

CONFIG = load_config()
RESTITUTION = 0.6
SPEED = 7.0  # m/s, along -n
Q5 = 0.55  # m along the bat: its middle (usable 0.375-0.725)


def normal_of(robot, q) -> np.ndarray:
    """The bat's unit normal toward the pitcher at posture q: +x less its component along the bat's axis."""
    axis = robot.bat_axis(q)
    n = np.array([1.0, 0.0, 0.0]) - axis[0] * axis
    return n / np.linalg.norm(n)


def effective_mass(robot, q, q5: float, n: np.ndarray, rotors: bool, h: float = 1e-6) -> float:
    """kg: the held arm's mass along n at the bat point q5, 1 / (n^T J M^-1 J^T n), J by central differences of the
    forward kinematics, M by CRBA without the rotors (pin.crba includes model.armature: taken out) or with them."""
    jac = np.column_stack([(robot.bat_point(q + h * e, q5) - robot.bat_point(q - h * e, q5)) / (2 * h)
                           for e in np.eye(4)])
    m = pin.crba(robot.model, robot.data, np.asarray(q, float)).copy()
    m += np.diag(robot.model.armature) * (float(rotors) - 1.0)
    jn = n @ jac
    return 1.0 / float(jn @ np.linalg.solve(m, jn))


def fire(robot, q, q5: float, n: np.ndarray, armature_scale: float, friction: float = 0.5):
    """A SPEED ball along -n through the bat's axis at q5, 2 cm short of touching the held bat; the world after its
    first contact episode closed."""
    ball = BallConfig(restitution=RESTITUTION, **NO_AIR)
    world = BatWorld(robot, SimConfig(plant_armature_scale=armature_scale, gravity_compensation=True,
                                      ball_friction=friction), ball)
    start = robot.bat_point(q, q5) + (robot.bat_radius + ball.radius + 0.02) * n
    world.reset(q, start, -SPEED * n, [0.0, 0.0, 0.0])
    for _ in range(30):
        world.step(q, np.zeros(4))
        if world.contacts and not world.contacts[0].open:
            return world
    world.close()
    raise AssertionError("no contact")


def analytic(robot, world, q5: float, n: np.ndarray, rotors: bool) -> tuple[float, float]:
    """The two-body impact's normal impulse (N s) and the ball's exit speed along the normal (m/s), from the approach
    velocity of the simulated contact's own states just before it."""
    contact = contact_of(robot, world.contacts[0])
    m_ball = world.ball_config.mass
    v_in = contact.ball_velocity_in @ contact.normal
    v_rel = -(contact.ball_velocity_in - contact.bat_velocity) @ contact.normal  # approach speed
    impulse = (1 + RESTITUTION) * v_rel / (1 / m_ball + 1 / effective_mass(robot, contact.q, q5, n, rotors))
    return impulse, v_in + impulse / m_ball


# The simulation and the analytic impact agree to 4e-5 (impulse) and 1e-4 (exit speed) here: the ball descends under
# gravity for the ~3 ms of its approach (its normal tilts by ~4 mrad from n) and gravity acts during the contact step
# (m g dt ~ 1e-4 N s); the correction itself is exact linear algebra. 3e-4 is three times that, and 1/30 and 1/90 of
# what the rotors change at q5 = 0.55 m: the impulse by 1.0 %, the exit normal speed by 2.8 %.
REL = 3e-4


def test_the_impact_moves_the_rotors(robot, posture):  # noqa: F811
    """With the plant's rotors (scale 1) the impulse and the exit speed are the rotor-loaded two-body impact's, and
    not the link-only arm's (which PyBullet alone would give); the rotors make the arm 1.54x heavier along n."""
    q, n = posture.q, normal_of(robot, posture.q)
    ratio = effective_mass(robot, q, Q5, n, True) / effective_mass(robot, q, Q5, n, False)
    assert 1.3 < ratio < 1.7  # 1.54 at the nominal posture's mid-bat
    world = fire(robot, q, Q5, n, 1.0)
    try:
        (episode,) = world.contacts
        contact = contact_of(robot, episode)
        assert episode.steps == 1 and contact.normal @ n > 0.9999
        exit_n = contact.ball_velocity_out @ contact.normal
        rotor_impulse, rotor_exit = analytic(robot, world, Q5, n, rotors=True)
        link_impulse, link_exit = analytic(robot, world, Q5, n, rotors=False)
        assert episode.impulse == pytest.approx(rotor_impulse, rel=REL)
        assert exit_n == pytest.approx(rotor_exit, rel=REL)
        assert episode.impulse != pytest.approx(link_impulse, rel=10 * REL)  # ~1.0 % more than the link-only arm's
        assert exit_n != pytest.approx(link_exit, rel=30 * REL)  # the exit speed ~2.8 % more
        # the record is the corrected state: the impulse is the ball's momentum change, the restitution Newton's
        m_ball = world.ball_config.mass
        assert episode.impulse == pytest.approx(m_ball * (contact.ball_velocity_out - contact.ball_velocity_in)
                                                @ contact.normal, rel=1e-4)
        assert contact.restitution == pytest.approx(RESTITUTION, abs=1e-3)
        # against the bat's velocity before (at rest): the arm's recoil (0.21 m/s back along -n) takes 0.03 off it
        recoil = -contact.bat_velocity_after @ contact.normal
        assert recoil > 0.1
        v_in = contact.ball_velocity_in @ contact.normal
        assert contact.restitution_bat_before == pytest.approx(-exit_n / v_in, rel=1e-9)
        assert contact.restitution_bat_before == pytest.approx(RESTITUTION - recoil / -v_in, abs=1e-3)
    finally:
        world.close()


def test_restitution_both_ways():
    """A 6 m/s bat slowed to 5.5 m/s along the normal by a 7 m/s ball that leaves at 11 m/s: Newton's coefficient
    with the bat's velocity after, (11 - 5.5) / 13, and with its velocity before, (11 - 6) / 13."""
    contact = make_contact()
    assert contact.restitution == pytest.approx(5.5 / 13.0)
    assert contact.restitution_bat_before == pytest.approx(5.0 / 13.0)
    assert np.isnan(make_contact(ball_velocity_in=np.array([7.0, 0.0, 0.0])).restitution_bat_before)  # no approach


def test_without_rotors_the_impact_is_the_link_only_arms(robot, posture):  # noqa: F811
    """plant_armature_scale = 0: no rotors in the plant, no correction; PyBullet's impulse is the link-only two-body
    impact's."""
    q, n = posture.q, normal_of(robot, posture.q)
    world = fire(robot, q, Q5, n, 0.0)
    try:
        link_impulse, link_exit = analytic(robot, world, Q5, n, rotors=False)
        assert world.contacts[0].impulse == pytest.approx(link_impulse, rel=REL)
        assert np.asarray(world.contacts[0].after[3]) @ n == pytest.approx(link_exit, rel=REL)
    finally:
        world.close()


def test_an_oblique_spinning_ball_keeps_bullets_contact_velocity(robot, posture):  # noqa: F811
    """An oblique, spinning ball, so friction pushes along the bat's surface too: the correction changes the
    impulse, not PyBullet's outcome at the contact point (the bat's surface velocity less the ball's there after the
    contact step, normal and tangential, by PyBullet's own link state); the ball's momentum change is the corrected
    impulse, and the arm's rotor-loaded momentum change is J^T of the same impulse (which checks the friction's
    signs: an impulse read wrong from PyBullet's contact point would break it)."""
    q = posture.q
    n = normal_of(robot, q)
    ball = BallConfig(restitution=RESTITUTION, **NO_AIR)
    found = {}
    for scale in (0.0, 1.0):
        world = BatWorld(robot, SimConfig(plant_armature_scale=scale, gravity_compensation=True), ball)
        start = robot.bat_point(q, Q5) + np.array([0.0, 0.0, 0.02]) + (robot.bat_radius + ball.radius + 0.02) * n
        world.reset(q, start, -SPEED * n + np.array([0.0, 1.5, 0.0]), [0.0, 60.0, -90.0])
        for _ in range(30):
            before = (*world.arm_state(), *(a.copy() for a in world.ball_state()))
            world.step(q, np.zeros(4))
            if world.contacts:
                break
        (pt, *_) = world.bat_contact()
        point, r = np.asarray(pt[5]), np.asarray(pt[6]) - before[2]  # on the bat; ball centre -> its contact point
        _, v, w = world.ball_state()
        slip = point_velocity(link_state(world), point) - (v + np.cross(w, r))
        found[scale] = (slip, v.copy(), before, world.arm_state(), point, world.contacts[0].impulse)
        world.close()
    (slip0, v_link, *_, impulse0), (slip, v, before, (_, qd1), point, impulse) = found[0.0], found[1.0]
    assert np.linalg.norm(slip0) > 0.5  # the ball slides on the bat (its spin and the tangential velocity)
    np.testing.assert_allclose(slip, slip0, atol=1e-4)  # Bullet's contact outcome, kept
    assert impulse / impulse0 > 1.005 and np.linalg.norm(v - v_link) > 0.01  # with a larger impulse
    q0, qd0, _, v0, _ = before
    on_arm = -ball.mass * (v - v0 - np.array([0.0, 0.0, -9.81]) * 0.001)  # the impulse on the bat (less gravity's)
    jac = np.column_stack([robot.bat_point_velocity(q0, e, point) for e in np.eye(4)])
    rotor_mass = robot.mass_matrix(q0)  # with model.armature, the plant's at scale 1
    np.testing.assert_allclose(rotor_mass @ (qd1 - qd0), jac.T @ on_arm, atol=1e-6)
