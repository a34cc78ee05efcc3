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
    ns = int(round(t * 1e9))
    return Timestamp(seconds=ns // 1_000_000_000, nanos=ns % 1_000_000_000)


def _quaternion(x: float, y: float, z: float, w: float) -> Quaternion:
    return Quaternion(x=x, y=y, z=z, w=w)


def _vector(p) -> Vector3:
    return Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2]))


def frame_transforms(robot: Robot, q: np.ndarray, t: float, mounts=(), heads: np.ndarray | None = None,
                     ) -> FrameTransforms:
    """world -> each link and the bat at posture q (Pinocchio FK), and world -> each camera's optical frame at its
    mount (m) with its true (pan, tilt) (rad, rows of `heads`), when given."""
    pin.framesForwardKinematics(robot.model, robot.data, q)
    stamp = timestamp(t)
    out = []
    for name, frame in zip((*LINK_NAMES, BAT_LINK), (*robot.link_frames, robot.bat_frame), strict=True):
        x, y, z, *quaternion = pin.SE3ToXYZQUAT(robot.data.oMf[frame]).tolist()  # (qx, qy, qz, qw)
        out.append(FrameTransform(timestamp=stamp, parent_frame_id=WORLD, child_frame_id=name,
                                  translation=Vector3(x=x, y=y, z=z), rotation=_quaternion(*quaternion)))
    if heads is not None:
        for i, (mount, (pan, tilt)) in enumerate(zip(mounts, heads, strict=True)):
            quaternion = pin.Quaternion(camera_rotation(float(pan), float(tilt))).coeffs().tolist()
            out.append(FrameTransform(timestamp=stamp, parent_frame_id=WORLD, child_frame_id=camera_frame(i),
                                      translation=_vector(mount), rotation=_quaternion(*quaternion)))
    return FrameTransforms(transforms=out)


def _sphere(p, diameter: float, rgba) -> SpherePrimitive:
    return SpherePrimitive(pose=Pose(position=_vector(p), orientation=Quaternion(w=1.0)),
                           size=Vector3(x=diameter, y=diameter, z=diameter), color=Color(r=rgba[0], g=rgba[1],
                                                                                         b=rgba[2], a=rgba[3]))


def scene_update(robot: Robot, t: float, ball_p, ball_r: float, predicted) -> SceneUpdate:
    """The ball (white) and the predicted hitting point (red) in the world, the bat (a cylinder) on its link."""
    stamp = timestamp(t)
    spheres = [_sphere(ball_p, 2 * ball_r, (1.0, 1.0, 1.0, 1.0))]
    if predicted is not None:
        spheres.append(_sphere(predicted, 0.03, (1.0, 0.2, 0.2, 0.8)))
    d = 2 * robot.bat_radius
    bat = CylinderPrimitive(pose=Pose(position=Vector3(z=robot.bat_length / 2), orientation=Quaternion(w=1.0)),
                            size=Vector3(x=d, y=d, z=robot.bat_length), bottom_scale=1.0, top_scale=1.0,
                            color=Color(r=0.85, g=0.55, b=0.2, a=1.0))
    return SceneUpdate(entities=[
        SceneEntity(timestamp=stamp, frame_id=WORLD, id="ball", frame_locked=True, spheres=spheres),
        SceneEntity(timestamp=stamp, frame_id=BAT_LINK, id="bat", frame_locked=True, cylinders=[bat]),
    ])


def joint_states(robot: Robot, t: float, q, qd, tau) -> JointStates:
    """Measured position (rad), velocity (rad/s) and applied torque (N m) of each joint."""
    return JointStates(timestamp=timestamp(t), joints=[
        JointState(name=name, position=float(q[j]), velocity=float(qd[j]), effort=float(tau[j]))
        for j, name in enumerate(robot.joint_names)])


def raw_image(image: np.ndarray, i: int, t: float) -> RawImage:
    """Camera i's 8-bit image ([v, u]) exposed at t (s) as mono8 in its optical frame."""
    image = np.ascontiguousarray(image, dtype=np.uint8)
    h, w = image.shape
    return RawImage(timestamp=timestamp(t), frame_id=camera_frame(i), width=w, height=h, encoding="mono8", step=w,
                    data=image.tobytes())


def camera_calibration(config: VisionConfig, i: int, t: float) -> CameraCalibration:
    """Camera i's pinhole model: focal length and principal point (px) of the simulated 128 x 128 sensor, no
    distortion (the simulation has none)."""
    f, c, n = config.focal_px, config.principal_point, config.image_size
    return CameraCalibration(timestamp=timestamp(t), frame_id=camera_frame(i), width=n, height=n,
                             distortion_model="plumb_bob", D=[0.0] * 5, K=[f, 0.0, c, 0.0, f, c, 0.0, 0.0, 1.0],
                             R=[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                             P=[f, 0.0, c, 0.0, 0.0, f, c, 0.0, 0.0, 0.0, 1.0, 0.0])
