"""The WAM model: one URDF, Pinocchio and PyBullet agree on it, and it matches the DH facts."""

import math
import re

import numpy as np
import pinocchio as pin
import pybullet as p
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from batbot.core.world.robot import URDF_PATH, Robot, load_limits, load_params, urdf_limits
from batbot.core.world.robot_urdf import build_urdf, inertia_matrix, link_inertial, rot_x


@pytest.fixture(scope="module")
def bullet():
    cid = p.connect(p.DIRECT)
    body = p.loadURDF(str(URDF_PATH), useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE,
                      physicsClientId=cid)
    p.setGravity(0, 0, -9.81, physicsClientId=cid)
    yield cid, body
    p.disconnect(cid)


def random_states(robot, rng, n):
    for _ in range(n):
        yield (rng.uniform(robot.q_min, robot.q_max), rng.uniform(-5, 5, 4), rng.uniform(-60, 60, 4))


NUMBER = re.compile(r"-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


def test_shipped_urdf_is_the_generated_one():
    """The shipped URDF is what wam4.toml generates: the same text between the numbers, and the same numbers to 1e-12
    relative. (The inertias are rotated with numpy's and scipy's floating point, whose last bit can depend on the
    machine: on a 2-core AVX2 host the generated file differed from the shipped one, generated on another machine
    with the same library versions, in the 16th digit of a few inertia entries. Any edit of the parameters moves
    them by far more.)"""
    shipped = URDF_PATH.read_text()
    expected = build_urdf(load_params(), urdf_limits(load_limits("stock")))
    hint = "run `batbot robot --write-urdf` after editing wam4.toml"
    assert NUMBER.split(shipped) == NUMBER.split(expected), hint
    got, want = (np.array(NUMBER.findall(text), float) for text in (shipped, expected))
    assert got.shape == want.shape and want.size > 100
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15, err_msg=hint)


def dh_transform(theta, row):
    """Standard DH: Rz(theta) Tz(d) Tx(a) Rx(alpha), written out independently of the URDF builder."""
    ct, st_, ca, sa = math.cos(theta), math.sin(theta), math.cos(row["alpha"]), math.sin(row["alpha"])
    return np.array([[ct, -st_ * ca, st_ * sa, row["a"] * ct],
                     [st_, ct * ca, -ct * sa, row["a"] * st_],
                     [0.0, sa, ca, row["d"]],
                     [0.0, 0.0, 0.0, 1.0]])


def test_pinocchio_bat_matches_the_dh_chain(robot, rng):
    params = load_params()
    for q in (rng.uniform(robot.q_min, robot.q_max) for _ in range(50)):
        t = np.eye(4)
        for theta, row in zip(q, params["dh"], strict=True):
            t = t @ dh_transform(theta, row)
        tool = t @ dh_transform(0.0, {"a": 0.0, "alpha": 0.0, "d": params["tool"]["d"]})
        m = robot.bat_placement(q)
        np.testing.assert_allclose(m.translation, tool[:3, 3], atol=1e-12)
        np.testing.assert_allclose(m.rotation, tool[:3, :3], atol=1e-12)


def test_zero_pose_points_straight_up(robot):
    np.testing.assert_allclose(robot.bat_point(np.zeros(4), 0.35), [0, 0, 0.90], atol=1e-12)
    assert robot.reach == pytest.approx(0.90 + 0.40)


def test_pybullet_and_pinocchio_forward_kinematics_agree(robot, bullet, rng):
    cid, body = bullet
    for q, qd, _ in random_states(robot, rng, 100):
        for j in range(4):
            p.resetJointState(body, j, q[j], qd[j], physicsClientId=cid)
        frames = robot.link_placements(q) + [robot.bat_placement(q)]
        for link, m in enumerate(frames):
            state = p.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=cid)
            np.testing.assert_allclose(state[4], m.translation, atol=1e-6)
            rot = np.array(p.getMatrixFromQuaternion(state[5])).reshape(3, 3)
            np.testing.assert_allclose(rot, m.rotation, atol=1e-6)


def test_pybullet_and_pinocchio_inverse_dynamics_agree(robot, bullet, rng):
    cid, body = bullet
    for q, qd, qdd in random_states(robot, rng, 100):
        tau_bullet = np.array(p.calculateInverseDynamics(body, list(q), list(qd), list(qdd),
                                                         physicsClientId=cid))
        tau_pin = robot.inverse_dynamics(q, qd, qdd, armature=False)
        np.testing.assert_allclose(tau_bullet, tau_pin, rtol=1e-6, atol=1e-6 * np.abs(tau_pin).max())


def test_inverse_dynamics_is_eq_17_with_rotor_inertia(robot, rng):
    """tau = M(q) qdd + h(q, qd) + g(q), M with the armature on its diagonal."""
    for q, qd, qdd in random_states(robot, rng, 30):
        m = robot.mass_matrix(q)
        np.testing.assert_allclose(m, m.T, atol=1e-12)
        assert np.all(np.linalg.eigvalsh(m) > 0)
        np.testing.assert_allclose(np.diag(m) - np.diag(robot.mass_matrix(q, armature=False)),
                                   load_params()["armature"], atol=1e-12)
        h_plus_g = pin.nonLinearEffects(robot.model, robot.data, q, qd)
        np.testing.assert_allclose(robot.inverse_dynamics(q, qd, qdd), m @ qdd + h_plus_g, atol=1e-9)
        np.testing.assert_allclose(robot.inverse_dynamics(q, np.zeros(4), np.zeros(4)),
                                   robot.gravity_torque(q), atol=1e-12)


def test_static_gravity_torque_of_the_horizontal_arm():
    """Arm stretched horizontally along +x: J2 holds the moment of every moving mass beyond it."""
    r = Robot("paper")
    q = np.array([0.0, math.pi / 2, 0.0, 0.0])
    pin.centerOfMass(r.model, r.data, q)
    # Moment about the J2 axis (world y, through the shoulder) of the links J2 carries (links 2-4 + bat).
    moment = sum(r.model.inertias[i].mass * (r.data.oMi[i].act(r.model.inertias[i].lever))[0]
                 for i in (2, 3, 4))
    assert abs(r.gravity_torque(q)[1]) == pytest.approx(9.81 * abs(moment), rel=1e-9)


def test_inertials_follow_the_fact_sheet_mapping():
    """COM c_i of DH frame i lands at (a_i, 0, d_i) + Rx(alpha_i) c_i; the tensor's trace is invariant."""
    params = load_params()
    for row, link in zip(params["dh"], params["link"], strict=True):
        inertial = link_inertial(row, link)
        expected = np.array([row["a"], 0, row["d"]]) + rot_x(row["alpha"]) @ np.array(link["com"])
        np.testing.assert_allclose(inertial.com, expected, atol=1e-15)
        assert inertial.principal.sum() == pytest.approx(np.trace(inertia_matrix(link["inertia"])))
        assert np.all(inertial.principal > 0)


def test_upper_arm_com_reproduces_the_jhu_urdf():
    """Facts §7: the mapping reproduces jhu-lcsr's upper-arm COM (0.0068, 0.00003, 0.3425)."""
    params = load_params()
    com = link_inertial(params["dh"][2], params["link"][2]).com
    np.testing.assert_allclose(com, [0.0068, 0.00003, 0.3425], atol=2e-4)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=5, max_size=5))
def test_eq5_split_matches_pinocchio(robot, u):
    """r_e = r_SW(q1, q2) + T(q1, q2) r_HT(q3, q4, q5): the paper's eq. 5, against Pinocchio's FK."""
    mid, half = (robot.q_min + robot.q_max) / 2, (robot.q_max - robot.q_min) / 2
    q = mid + half * np.array(u[:4])
    q5 = 0.5 + 0.125 * u[4]
    split = robot.elbow_point(q[0], q[1]) + robot.upper_arm_rotation(q[0], q[1]) @ robot.forearm_vector(
        q[2], q[3], q5)
    np.testing.assert_allclose(split, robot.bat_point(q, q5), atol=1e-12)


def test_bat_jacobian_matches_finite_differences(robot, rng):
    for q, _, _ in random_states(robot, rng, 20):
        q5 = rng.uniform(0.4, 0.6)
        jac = robot.bat_jacobian(q, q5)
        x = np.append(q, q5)
        numeric = np.empty((3, 5))
        for k in range(5):
            dx = np.zeros(5)
            dx[k] = 1e-6
            plus, minus = x + dx, x - dx
            numeric[:, k] = (robot.bat_point(plus[:4], plus[4]) - robot.bat_point(minus[:4], minus[4])) / 2e-6
        np.testing.assert_allclose(jac, numeric, atol=1e-8)


def _rnea_agrees(model, data, q, qd, qdd) -> None:
    """The dynamics check's RNEA (dynamics_check.rnea_torques over rnea_model) against pin.rnea on one sample: equal
    to rounding, 1e-12 of the largest torque (the two sum the same terms in different orders)."""
    from batbot.core.planning.dynamics_check import rnea_model, rnea_torques, rnea_work

    joints, gravity = rnea_model(model)
    tau = np.full(model.nv, np.nan)
    rnea_torques(joints, gravity, q, qd, qdd, tau, rnea_work(model.nv))
    expected = pin.rnea(model, data, q.copy(), qd.copy(), qdd.copy())
    np.testing.assert_allclose(tau, expected, rtol=0, atol=1e-12 * max(1.0, np.abs(expected).max()))


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([1.0, 10.0, 300.0]))
def test_the_checks_rnea_is_pin_rnea_on_the_wam(robot, seed, scale):
    """On the WAM's model, at postures across and beyond the joint range, speeds and accelerations up to `scale`
    times the swing's."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(-2 * np.pi, 2 * np.pi, 4)
    qd, qdd = rng.uniform(-1, 1, 4) * 10 * scale, rng.uniform(-1, 1, 4) * 100 * scale
    _rnea_agrees(robot.model, robot.data, q, qd, qdd)


def _random_chain(rng, n: int) -> pin.Model:
    """A model of n revolute joints about random x, y or z axes, each on a random earlier joint (a tree), at random
    placements, with random bodies (mass, centre of mass, a positive-definite inertia), armature and gravity."""
    model = pin.Model()
    kinds = (pin.JointModelRX, pin.JointModelRY, pin.JointModelRZ)
    for i in range(n):
        parent = int(rng.integers(0, i + 1))
        placement = pin.SE3(pin.exp3(rng.normal(0, 1.5, 3)), rng.normal(0, 0.4, 3))
        joint = model.addJoint(parent, kinds[int(rng.integers(0, 3))](), placement, f"j{i}")
        a = rng.normal(0, 0.2, (3, 3))
        model.appendBodyToJoint(joint, pin.Inertia(float(rng.uniform(0.1, 5.0)), rng.normal(0, 0.2, 3),
                                                   a @ a.T + 0.01 * np.eye(3)), pin.SE3.Identity())
    model.armature = rng.uniform(0.0, 0.5, n)
    model.gravity.linear = rng.normal(0, 10, 3)
    return model


@settings(max_examples=80, deadline=None)
@given(st.integers(1, 6), st.integers(0, 2**32 - 1))
def test_the_checks_rnea_is_pin_rnea_on_any_revolute_tree(n, seed):
    """On random trees of revolute joints about x, y or z (every axis, branching, off-axis bodies, armature, any
    gravity): the check's RNEA is Pinocchio's to rounding, so it is no WAM-shaped shortcut."""
    rng = np.random.default_rng(seed)
    model = _random_chain(rng, n)
    _rnea_agrees(model, model.createData(), rng.uniform(-np.pi, np.pi, n), rng.normal(0, 5, n), rng.normal(0, 50, n))


def test_the_checks_rnea_refuses_the_joints_it_does_not_model():
    """A joint that is not revolute about its own x, y or z (here a free flyer) is refused with the reason, not
    computed wrongly."""
    from batbot.core.planning.dynamics_check import rnea_model

    model = pin.Model()
    model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "base")
    with pytest.raises(ValueError, match="revolute joints about x, y or z.*JointModelFreeFlyer"):
        rnea_model(model)
