"""The PyBullet world: the same ball flight as the truth, the rotor inertia, the PD servo."""

import numpy as np
import pinocchio as pin
import pytest

from batbot.core.world.ball import ForceModel, fly
from batbot.core.world.ball_config import BallConfig
from batbot.core.world.sim_config import SimConfig
from batbot.core.world.simulation import BatWorld, segment_distance

Q_REST = np.array([-1.41, 1.35, -1.30, 1.34])


@pytest.fixture
def world(robot):
    with BatWorld(robot, SimConfig(), BallConfig()) as w:
        yield w


def test_ball_flies_as_the_truth_integration(world):
    """Drag and Magnus enter PyBullet from the same force law as the throw generator."""
    p0, v0, spin = np.array([2.5, -2.5, 0.4]), np.array([-7.0, 0.0, 1.2]), np.array([0.0, 0.0, 25.0])
    world.reset(Q_REST, p0, v0, spin)
    truth = fly(p0, v0, spin, ForceModel.of(BallConfig()))
    for _ in range(300):
        world.step(Q_REST, np.zeros(4))
    pos, vel, _ = world.ball_state()
    assert np.linalg.norm(pos - truth.position(0.3)) < 0.005  # m: 1 ms semi-implicit Euler against DOP853
    no_air = fly(p0, v0, spin, ForceModel.of(BallConfig(drag=False, magnus=False)))
    assert np.linalg.norm(pos - no_air.position(0.3)) > 0.1  # the air forces are really applied


def test_rotor_inertia_is_in_the_plant(robot):
    """Under a constant torque from rest, the simulated arm follows Pinocchio's ABA with armature, and a
    rotor-less plant runs away from it."""
    tau = np.array([20.0, 0.0, 3.0, 2.0])
    results = {}
    for scale in (1.0, 0.0):
        with BatWorld(robot, SimConfig(plant_armature_scale=scale), BallConfig()) as w:
            w.reset(Q_REST, [3, -3, 0], [0, 0, 0], [0, 0, 0])
            w.kp[:] = 0.0
            w.kd[:] = 0.0
            w.pd_torque = lambda q, qd, q_d, qd_d: tau  # a constant torque instead of the servo
            for _ in range(50):
                w.step(Q_REST, np.zeros(4))
            results[scale] = w.arm_state()
    model = robot.model
    data = model.createData()
    q, v = Q_REST.copy(), np.zeros(4)
    for _ in range(50):  # semi-implicit Euler at 1 ms, as Bullet
        v = v + 1e-3 * pin.aba(model, data, q, v, tau)
        q = q + 1e-3 * v
    np.testing.assert_allclose(results[1.0][0], q, atol=2e-4)
    assert np.abs(results[0.0][0] - q).max() > 5e-3


def test_pd_servo_holds_a_posture_against_gravity(world):
    world.reset(Q_REST, [3, -3, 0], [0, 0, 0], [0, 0, 0])
    for _ in range(400):
        state = world.step(Q_REST, np.zeros(4))
    assert np.abs(state.q - Q_REST).max() < 0.005 and np.abs(state.qd).max() < 1e-3
    assert np.abs(state.tau[1]) > 1.0  # it pushes against gravity


def test_segment_distance():
    a, b = np.zeros(3), np.array([0.0, 0.0, 1.0])
    assert segment_distance(np.array([0.3, 0.0, 0.5]), a, b) == pytest.approx((0.3, 0.5))
    assert segment_distance(np.array([0.0, 0.4, 2.0]), a, b)[0] == pytest.approx(np.hypot(0.4, 1.0))


@pytest.mark.parametrize(("substeps", "tunnels"), [(1, True), (8, False)])
def test_a_ball_too_fast_for_the_step_is_caught_as_tunnelling(robot, substeps, tunnels):
    """At 50 m/s the ball moves 5 cm per 1 ms step, half the bat-ball contact distance: its centre
    gets inside the bat before any contact registers, which the world reports (a trial makes it an
    error); with substeps the contact is found first. Batting speeds (~15 m/s relative) stay far away."""
    with BatWorld(robot, SimConfig(substeps=substeps), BallConfig(drag=False, magnus=False)) as w:
        w.reset(Q_REST, [3, -3, 0], [0, 0, 0], [0, 0, 0])
        a, b = w.bat_segment()
        axis = (b - a) / np.linalg.norm(b - a)
        across = np.cross(axis, [0.0, 0.0, 1.0])
        across /= np.linalg.norm(across)
        w.reset(Q_REST, (a + b) / 2 + 0.6 * across, -50.0 * across, [0, 0, 0])
        flagged = False
        for _ in range(20):
            w.step(Q_REST, np.zeros(4))
            flagged |= w.passed_through(w.ball_state()[0])
        assert flagged is tunnels
        assert w.contact_seen
