"""The refilled per-tick Foxglove messages (foxglove.TickMessages, foxglove.CameraMessages) against the same
messages built from their parts here: byte-identical serializations, whatever came before (a refilled message keeps
nothing of its last tick)."""

import numpy as np
import pinocchio as pin
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from google.protobuf.timestamp_pb2 import Timestamp
from hypothesis import given, settings
from hypothesis import strategies as st

from batbot.core.config import ExperimentConfig
from batbot.core.experiments.foxglove import CameraMessages, TickMessages, camera_calibration, raw_image
from batbot.core.sensing.vision.geometry import camera_rotation
from batbot.core.world.robot_urdf import BAT_LINK, LINK_NAMES

MOUNTS = [(1.0, -2.0, 0.5), (1.5, 2.0, 0.4)]
angle = st.floats(-2.5, 2.5)
vector = st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3)


def _stamp(t: float) -> Timestamp:
    ns = int(round(t * 1e9))
    return Timestamp(seconds=ns // 10**9, nanos=ns % 10**9)


def transforms_from_parts(robot, q, t, heads) -> bytes:
    """FrameTransforms built whole: one FrameTransform per link, the bat, then the cameras."""
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    out = FrameTransforms()
    for name, frame in zip((*LINK_NAMES, BAT_LINK), (*robot.link_frames, robot.bat_frame), strict=True):
        pose = data.oMf[frame]
        quat = pin.Quaternion(pose.rotation).coeffs()  # x, y, z, w
        out.transforms.add(timestamp=_stamp(t), parent_frame_id="world", child_frame_id=name,
                           translation=dict(zip("xyz", pose.translation.tolist(), strict=True)),
                           rotation=dict(zip("xyzw", quat.tolist(), strict=True)))
    for i, (mount, (pan, tilt)) in enumerate(zip(MOUNTS, heads, strict=True)):
        quat = pin.Quaternion(camera_rotation(pan, tilt)).coeffs()
        out.transforms.add(timestamp=_stamp(t), parent_frame_id="world", child_frame_id=f"camera{i}",
                           translation=dict(zip("xyz", mount, strict=True)),
                           rotation=dict(zip("xyzw", quat.tolist(), strict=True)))
    return out.SerializeToString()


@settings(max_examples=30, deadline=None)
@given(st.lists(st.tuples(st.lists(angle, min_size=4, max_size=4), st.floats(0.0, 2.0),
                          st.lists(st.tuples(angle, angle), min_size=2, max_size=2)), min_size=1, max_size=3))
def test_frame_transforms_match_those_built_from_parts(robot, ticks):
    messages = TickMessages(robot, MOUNTS, 0.036)
    for q, t, heads in ticks:
        q = np.array(q)
        got = messages.frame_transforms(q, t, np.array(heads)).SerializeToString()
        want = transforms_from_parts(robot, q, t, heads)
        parsed, expected = FrameTransforms.FromString(got), FrameTransforms.FromString(want)
        assert [tf.child_frame_id for tf in parsed.transforms] == [tf.child_frame_id for tf in expected.transforms]
        for a, b in zip(parsed.transforms, expected.transforms, strict=True):  # FK to rounding (two quaternion paths)
            assert (a.timestamp.seconds, a.timestamp.nanos) == (b.timestamp.seconds, b.timestamp.nanos)
            np.testing.assert_allclose([a.translation.x, a.translation.y, a.translation.z],
                                       [b.translation.x, b.translation.y, b.translation.z], atol=1e-12)
            qa = np.array([a.rotation.x, a.rotation.y, a.rotation.z, a.rotation.w])
            qb = np.array([b.rotation.x, b.rotation.y, b.rotation.z, b.rotation.w])
            assert min(np.abs(qa - qb).max(), np.abs(qa + qb).max()) < 1e-12


@settings(max_examples=30, deadline=None)
@given(st.lists(st.tuples(st.floats(0.0, 2.0), vector, st.one_of(st.none(), vector)), min_size=2, max_size=4))
def test_scene_update_keeps_nothing_of_the_last_tick(robot, ticks):
    messages = TickMessages(robot, MOUNTS, 0.036)
    for t, ball, predicted in ticks:
        scene = messages.scene_update(t, ball, predicted)
        fresh = TickMessages(robot, MOUNTS, 0.036).scene_update(t, ball, predicted)
        assert scene.SerializeToString() == fresh.SerializeToString()
        spheres = scene.entities[0].spheres
        assert len(spheres) == (1 if predicted is None else 2)
        assert [spheres[0].pose.position.x, spheres[0].pose.position.y, spheres[0].pose.position.z] == ball
        assert spheres[0].size.x == 2 * 0.036
        assert [e.timestamp.seconds * 10**9 + e.timestamp.nanos for e in scene.entities] == [round(t * 1e9)] * 2


def test_joint_states_carry_this_ticks_values(robot):
    messages = TickMessages(robot, MOUNTS, 0.036)
    messages.joint_states(0.5, [9.0] * 4, [9.0] * 4, [9.0] * 4)
    got = JointStates.FromString(messages.joint_states(0.123, [0.1, 0.2, 0.3, 0.0], [1, 2, 3, 4], [5, 6, 7, 8])
                                 .SerializeToString())
    assert (got.timestamp.seconds, got.timestamp.nanos) == (0, 123_000_000)
    assert [j.name for j in got.joints] == list(robot.joint_names)
    assert [(j.position, j.velocity, j.effort) for j in got.joints] == [(0.1, 1, 5), (0.2, 2, 6), (0.3, 3, 7),
                                                                         (0.0, 4, 8)]


@settings(max_examples=20, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 1), st.floats(0.0, 2.0), st.integers(0, 2**32 - 1)), min_size=2, max_size=5))
def test_camera_messages_serialize_as_those_built_from_parts(ticks):
    """The refilled image and calibration of either camera are byte for byte the ones raw_image and
    camera_calibration build, whatever image either camera sent before."""
    config = ExperimentConfig().vision
    messages = CameraMessages(config)
    n = config.image_size
    for camera, t, seed in ticks:
        image = np.random.default_rng(seed).integers(0, 256, (n, n), dtype=np.uint8)
        assert messages.image(image, camera, t).SerializeToString() == raw_image(image, camera, t).SerializeToString()
        assert (messages.calibration(camera, t).SerializeToString()
                == camera_calibration(config, camera, t).SerializeToString())
