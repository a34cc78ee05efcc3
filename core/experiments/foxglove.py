"""Foxglove's well-known messages (protobuf, foxglove-schemas-protobuf) for a trial's MCAP.

What a viewer draws without any batbot knowledge: the arm's links, the bat and both camera heads as frames
(FrameTransforms), the ball, the predicted hitting point and the bat as a SceneUpdate, the joints as
JointStates, and each camera's image (RawImage, mono8) with its CameraCalibration in the head's optical frame
(x right, y down, z along the optical axis, as batbot's camera model), so the 3-D panel shows where each camera
looks and the image panel what it saw.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CylinderPrimitive_pb2 import CylinderPrimitive
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.JointState_pb2 import JointState
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.SpherePrimitive_pb2 import SpherePrimitive
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.timestamp_pb2 import Timestamp

from ..sensing.vision.config import VisionConfig
from ..sensing.vision.geometry import camera_rotation
from ..world.robot import Robot
from ..world.robot_urdf import BAT_LINK, LINK_NAMES

WORLD = "world"


def camera_frame(i: int) -> str:
    """The frame id of camera head i's optical frame."""
    return f"camera{i}"


def timestamp(t: float) -> Timestamp:
    """Trial time t (s since release) as a protobuf Timestamp."""
    seconds, nanos = _stamp(t)
    return Timestamp(seconds=seconds, nanos=nanos)


def _vector(p) -> Vector3:
    return Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2]))


class TickMessages:
    """The per-tick Foxglove messages of one log, built once and refilled every tick (a protobuf message built from
    its parts costs ~100 µs a tick, a log's largest cost; refilled, a quarter of that). Each method returns the same
    message object every call, valid until its next call: serialize it before asking again."""

    def __init__(self, robot: Robot, mounts=(), ball_radius: float = 0.0):
        self.robot = robot
        self._frames = (*robot.link_frames, robot.bat_frame)
        self._tf, self._tf_cameras = self._transforms((*LINK_NAMES, BAT_LINK)), None
        if mounts:
            names = (*LINK_NAMES, BAT_LINK, *(camera_frame(i) for i in range(len(mounts))))
            self._tf_cameras = self._transforms(names)
            for transform, mount in zip(self._tf_cameras.transforms[len(self._frames):], mounts, strict=True):
                transform.translation.CopyFrom(_vector(mount))
        self._scenes = {False: self._scene(robot, ball_radius, False), True: self._scene(robot, ball_radius, True)}
        self._joints = JointStates(timestamp=timestamp(0.0), joints=[JointState(name=n) for n in robot.joint_names])

    @staticmethod
    def _transforms(names) -> FrameTransforms:
        out = FrameTransforms()
        for name in names:
            out.transforms.add(timestamp=Timestamp(), parent_frame_id=WORLD, child_frame_id=name,
                               translation=Vector3(), rotation=Quaternion())
        return out

    @staticmethod
    def _scene(robot: Robot, ball_radius: float, predicted: bool) -> SceneUpdate:
        spheres = [_sphere((0.0, 0.0, 0.0), 2 * ball_radius, (1.0, 1.0, 1.0, 1.0))]
        if predicted:
            spheres.append(_sphere((0.0, 0.0, 0.0), 0.03, (1.0, 0.2, 0.2, 0.8)))
        d = 2 * robot.bat_radius
        bat = CylinderPrimitive(pose=Pose(position=Vector3(z=robot.bat_length / 2), orientation=Quaternion(w=1.0)),
                                size=Vector3(x=d, y=d, z=robot.bat_length), bottom_scale=1.0, top_scale=1.0,
                                color=Color(r=0.85, g=0.55, b=0.2, a=1.0))
        return SceneUpdate(entities=[
            SceneEntity(timestamp=timestamp(0.0), frame_id=WORLD, id="ball", frame_locked=True, spheres=spheres),
            SceneEntity(timestamp=timestamp(0.0), frame_id=BAT_LINK, id="bat", frame_locked=True, cylinders=[bat]),
        ])

    def frame_transforms(self, q: np.ndarray, t: float, heads: np.ndarray | None = None) -> FrameTransforms:
        """world -> each link and the bat at posture q (Pinocchio FK), and world -> each camera's optical frame at its
        mount (m) with its true (pan, tilt) (rad, rows of `heads`), when given; stamped t (s)."""
        robot = self.robot
        out = self._tf if heads is None or self._tf_cameras is None else self._tf_cameras
        pin.framesForwardKinematics(robot.model, robot.data, q)
        seconds, nanos = _stamp(t)
        transforms = out.transforms
        for transform, frame in zip(transforms, self._frames, strict=False):  # (the cameras follow the links)
            x, y, z, qx, qy, qz, qw = pin.SE3ToXYZQUAT(robot.data.oMf[frame]).tolist()
            _set_transform(transform, seconds, nanos, x, y, z, qx, qy, qz, qw)
        if out is self._tf_cameras:
            for transform, (pan, tilt) in zip(transforms[len(self._frames):], heads, strict=True):
                qx, qy, qz, qw = pin.Quaternion(camera_rotation(float(pan), float(tilt))).coeffs().tolist()
                stamp, rotation = transform.timestamp, transform.rotation
                stamp.seconds, stamp.nanos = seconds, nanos
                rotation.x, rotation.y, rotation.z, rotation.w = qx, qy, qz, qw
        return out

    def scene_update(self, t: float, ball_p, predicted) -> SceneUpdate:
        """The ball (white) at ball_p and the predicted hitting point (red; None: none yet) in the world (m), the bat
        (a cylinder) on its link; stamped t (s)."""
        out = self._scenes[predicted is not None]
        seconds, nanos = _stamp(t)
        ball, bat = out.entities
        for entity in (ball, bat):
            entity.timestamp.seconds, entity.timestamp.nanos = seconds, nanos
        for sphere, p in zip(ball.spheres, (ball_p, predicted), strict=False):  # (no predicted point: one sphere)
            position = sphere.pose.position
            position.x, position.y, position.z = float(p[0]), float(p[1]), float(p[2])
        return out

    def joint_states(self, t: float, q, qd, tau) -> JointStates:
        """Measured position (rad), velocity (rad/s) and applied torque (N m) of each joint at t (s)."""
        out = self._joints
        out.timestamp.seconds, out.timestamp.nanos = _stamp(t)
        for j, joint in enumerate(out.joints):
            joint.position, joint.velocity, joint.effort = float(q[j]), float(qd[j]), float(tau[j])
        return out


def _stamp(t: float) -> tuple[int, int]:
    """Trial time t (s) as a Timestamp's (seconds, nanos)."""
    ns = int(round(t * 1e9))
    return ns // 1_000_000_000, ns % 1_000_000_000


def _set_transform(transform: FrameTransform, seconds: int, nanos: int, x: float, y: float, z: float, qx: float,
                   qy: float, qz: float, qw: float) -> None:
    stamp, translation, rotation = transform.timestamp, transform.translation, transform.rotation
    stamp.seconds, stamp.nanos = seconds, nanos
    translation.x, translation.y, translation.z = x, y, z
    rotation.x, rotation.y, rotation.z, rotation.w = qx, qy, qz, qw


def _sphere(p, diameter: float, rgba) -> SpherePrimitive:
    return SpherePrimitive(pose=Pose(position=_vector(p), orientation=Quaternion(w=1.0)),
                           size=Vector3(x=diameter, y=diameter, z=diameter), color=Color(r=rgba[0], g=rgba[1],
                                                                                         b=rgba[2], a=rgba[3]))


def raw_image(image: np.ndarray, i: int, t: float) -> RawImage:
    """Camera i's 8-bit image ([v, u]) exposed at t (s) as mono8 in its optical frame."""
    image = np.ascontiguousarray(image, dtype=np.uint8)
    h, w = image.shape
    return RawImage(timestamp=timestamp(t), frame_id=camera_frame(i), width=w, height=h, encoding="mono8", step=w,
                    data=image.tobytes())


class CameraMessages:
    """Both cameras' RawImage and CameraCalibration messages of one log, built once and refilled at each image (as
    TickMessages: a calibration built from its parts costs ~14 us, refilled under 1 us; an image's RawImage keeps its
    fields but the pixels and the stamp). Each method returns the same message object per camera every call, valid
    until its next call for that camera: serialize it before asking again."""

    def __init__(self, config: VisionConfig):
        cameras = range(len(config.cameras))
        self._calibrations = [camera_calibration(config, i, 0.0) for i in cameras]
        n = config.image_size
        self._images = [raw_image(np.zeros((n, n), np.uint8), i, 0.0) for i in cameras]

    def image(self, image: np.ndarray, i: int, t: float) -> RawImage:
        """`raw_image(image, i, t)`, refilled."""
        image = np.ascontiguousarray(image, dtype=np.uint8)
        h, w = image.shape
        out = self._images[i]
        out.timestamp.seconds, out.timestamp.nanos = _stamp(t)
        out.width, out.height, out.step = w, h, w
        out.data = image.tobytes()
        return out

    def calibration(self, i: int, t: float) -> CameraCalibration:
        """`camera_calibration(config, i, t)`, refilled (only its stamp changes)."""
        out = self._calibrations[i]
        out.timestamp.seconds, out.timestamp.nanos = _stamp(t)
        return out


def camera_calibration(config: VisionConfig, i: int, t: float) -> CameraCalibration:
    """Camera i's pinhole model: focal length and principal point (px) of the simulated 128 x 128 sensor, no
    distortion (the simulation has none)."""
    f, c, n = config.focal_px, config.principal_point, config.image_size
    return CameraCalibration(timestamp=timestamp(t), frame_id=camera_frame(i), width=n, height=n,
                             distortion_model="plumb_bob", D=[0.0] * 5, K=[f, 0.0, c, 0.0, f, c, 0.0, 0.0, 1.0],
                             R=[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                             P=[f, 0.0, c, 0.0, 0.0, f, c, 0.0, 0.0, 0.0, 1.0, 0.0])
