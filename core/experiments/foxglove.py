"""The viewers' well-known messages for a trial's MCAP: Foxglove's (protobuf, foxglove-schemas-protobuf) and the few
ROS 2 ones (CDR) that Rerun turns into points and plots.

What a viewer draws without any batbot knowledge: the arm's links, the bat, the ball and both camera heads as frames
(FrameTransforms), the ball, the predicted hitting point and the bat as a SceneUpdate, the joints as
JointStates, and each camera's image (RawImage, mono8) with its CameraCalibration in the head's optical frame
(x right, y down, z along the optical axis, as batbot's camera model), so the 3-D panel shows where each camera
looks and the image panel what it saw.

Rerun (0.47) decodes Foxglove's FrameTransforms, RawImage and CameraCalibration but neither SceneUpdate nor
JointStates (its Foxglove lenses cover CameraCalibration, Compressed{Image,Video}, FrameTransform(s),
LocationFix(es), Log, PointCloud, Pose(s)InFrame, RawImage and VoxelGrid; its ROS 2 decoder turns
sensor_msgs/JointState into scalars and sensor_msgs/PointCloud2 into points). So the joints are also a ROS 2
JointState, and the ball and the bat also ROS 2 point clouds (their surfaces, in their own frames: /tf moves them),
which Foxglove reads as well (`Ros2Messages`).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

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
BALL = "ball"  # the ball's frame (its centre, the world's axes): its point cloud is drawn there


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
        self._cameras = slice(len(self._frames), len(self._frames) + len(mounts))  # their transforms, when shown
        cameras = [camera_frame(i) for i in range(len(mounts))]
        # one message per (cameras shown, ball shown): the links and the bat, then the cameras, then the ball
        self._tf = {(heads, ball): self._transforms((*LINK_NAMES, BAT_LINK, *(cameras if heads else ()),
                                                     *((BALL,) if ball else ())))
                    for heads in {False, bool(mounts)} for ball in (False, True)}
        for (heads, _), message in self._tf.items():
            if heads:
                for transform, mount in zip(message.transforms[self._cameras], mounts, strict=True):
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

    def frame_transforms(self, q: np.ndarray, t: float, heads: np.ndarray | None = None,
                         ball: np.ndarray | None = None) -> FrameTransforms:
        """world -> each link and the bat at posture q (Pinocchio FK), world -> each camera's optical frame at its
        mount (m) with its true (pan, tilt) (rad, rows of `heads`), when given, and world -> the ball's frame at its
        centre `ball` (m), when given; stamped t (s)."""
        robot = self.robot
        with_heads = heads is not None and (True, False) in self._tf  # (no mounts: no cameras)
        out = self._tf[with_heads, ball is not None]
        pin.framesForwardKinematics(robot.model, robot.data, q)
        seconds, nanos = _stamp(t)
        transforms = out.transforms
        for transform, frame in zip(transforms, self._frames, strict=False):  # (the cameras and ball follow)
            x, y, z, qx, qy, qz, qw = pin.SE3ToXYZQUAT(robot.data.oMf[frame]).tolist()
            _set_transform(transform, seconds, nanos, x, y, z, qx, qy, qz, qw)
        if with_heads:
            for transform, (pan, tilt) in zip(transforms[self._cameras], heads, strict=True):
                qx, qy, qz, qw = pin.Quaternion(camera_rotation(float(pan), float(tilt))).coeffs().tolist()
                stamp, rotation = transform.timestamp, transform.rotation
                stamp.seconds, stamp.nanos = seconds, nanos
                rotation.x, rotation.y, rotation.z, rotation.w = qx, qy, qz, qw
        if ball is not None:
            _set_transform(transforms[-1], seconds, nanos, float(ball[0]), float(ball[1]), float(ball[2]),
                           0.0, 0.0, 0.0, 1.0)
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


# ---- ROS 2 messages (CDR): the joints, the ball and the bat as Rerun plots and draws them ------------------------

@dataclass(frozen=True)
class Ros2Type:
    """A ROS 2 message type as an MCAP schema: its name and its definition with those of the types it uses
    (ros2msg, the text Foxglove parses to decode CDR)."""

    name: str
    definition: str


_SEPARATOR = "\n" + "=" * 80 + "\n"
_HEADER = ("MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id" + _SEPARATOR
           + "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec")
JOINT_STATE = Ros2Type("sensor_msgs/msg/JointState", "std_msgs/Header header\nstring[] name\nfloat64[] position\n"
                       "float64[] velocity\nfloat64[] effort" + _SEPARATOR + _HEADER)
POINT_CLOUD2 = Ros2Type("sensor_msgs/msg/PointCloud2",
                        "std_msgs/Header header\nuint32 height\nuint32 width\nsensor_msgs/PointField[] fields\n"
                        "bool is_bigendian\nuint32 point_step\nuint32 row_step\nuint8[] data\nbool is_dense"
                        + _SEPARATOR + "MSG: sensor_msgs/PointField\nstring name\nuint32 offset\nuint8 datatype\n"
                        "uint32 count" + _SEPARATOR + _HEADER)
_FLOAT32 = 7  # sensor_msgs/PointField's datatype of a float32
_STAMP = struct.Struct("<iI")  # builtin_interfaces/Time, the first field of every message here (offset 4)


class _CdrWriter:
    """A little-endian CDR message (ROS 2's encoding): the 4-byte encapsulation header, then each field aligned to
    its size counted from the header's end. Each `put` returns the offset of what it wrote, for a template's
    refill."""

    def __init__(self):
        self.data = bytearray(b"\x00\x01\x00\x00")  # CDR_LE

    def put(self, fmt: str, *values) -> int:
        """`values` packed by the struct format `fmt` (one type, e.g. "4d"), aligned to that type's size (none: no
        alignment, as an empty sequence's elements)."""
        if values:
            self.data += bytes(-(len(self.data) - 4) % struct.calcsize(fmt[-1]))
        offset = len(self.data)
        self.data += struct.pack("<" + fmt, *values)
        return offset

    def string(self, text: str) -> None:
        raw = text.encode() + b"\0"
        self.put("I", len(raw))
        self.data += raw

    def header(self, frame_id: str) -> None:
        """std_msgs/Header, stamped 0 (its stamp is at offset 4: `_STAMP`)."""
        self.put("iI", 0, 0)
        self.string(frame_id)


def _point_cloud(frame_id: str, points: np.ndarray, rgb: tuple[int, int, int]) -> bytearray:
    """sensor_msgs/PointCloud2 of `points` (n x 3, m, float32) in `frame_id`, one colour (packed as PCL's "rgb":
    the 0x00RRGGBB bits as a float32, which Foxglove reads)."""
    packed = np.array([(rgb[0] << 16) | (rgb[1] << 8) | rgb[2]], np.uint32).view(np.float32)[0]
    cloud = np.column_stack([np.asarray(points, np.float32), np.full(len(points), packed, np.float32)])
    out = _CdrWriter()
    out.header(frame_id)
    out.put("2I", 1, len(cloud))
    out.put("I", 4)
    for i, name in enumerate(("x", "y", "z", "rgb")):
        out.string(name)
        out.put("I", 4 * i)
        out.put("B", _FLOAT32)
        out.put("I", 1)
    out.put("B", 0)  # little-endian
    out.put("2I", cloud.strides[0], cloud.nbytes)  # a point's bytes, a row's (the one row)
    out.put("I", cloud.nbytes)
    out.data += cloud.tobytes()
    out.put("B", 1)  # dense
    return out.data


def _sphere_points(radius: float, n: int = 16) -> np.ndarray:
    """n points spread evenly over a sphere's surface (a Fibonacci lattice)."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    azimuth = np.pi * (3.0 - np.sqrt(5.0)) * k
    r = np.sqrt(1.0 - z * z)
    return radius * np.column_stack([r * np.cos(azimuth), r * np.sin(azimuth), z])


def _cylinder_points(radius: float, length: float, rings: int = 4, around: int = 6) -> np.ndarray:
    """Rings of points over a cylinder's surface along z, from 0 to `length` (the bat in its frame)."""
    z, azimuth = np.meshgrid(np.linspace(0.0, length, rings), np.arange(around) * 2 * np.pi / around, indexing="ij")
    return np.column_stack([radius * np.cos(azimuth).ravel(), radius * np.sin(azimuth).ravel(), z.ravel()])


class Ros2Messages:
    """The per-tick ROS 2 messages of one log, as CDR bytes from templates refilled every tick (a stamp and the
    joints' values: 1-2 µs a message): the joints as sensor_msgs/JointState, which Rerun plots (position, velocity
    and effort, a line per joint), and the ball and the bat as sensor_msgs/PointCloud2 over their surfaces in their
    own frames, which Rerun draws as points where /tf puts those frames (it reads neither Foxglove's SceneUpdate nor
    its JointStates). Foxglove reads them too (its Plot and 3D panels), each cloud at its frame's pose at its stamp:
    hence one every tick, though the points never move in their frames."""

    def __init__(self, robot: Robot, ball_radius: float):
        n = len(robot.joint_names)
        joints = _CdrWriter()
        joints.header("")
        joints.put("I", n)
        for name in robot.joint_names:
            joints.string(name)
        self._arrays = []  # the offsets of position, velocity and effort (each after its length)
        for _ in range(3):
            joints.put("I", n)
            self._arrays.append(joints.put(f"{n}d", *[0.0] * n))
        self._joints, self._array = joints.data, struct.Struct(f"<{n}d")
        self._ball = _point_cloud(BALL, _sphere_points(ball_radius), (255, 255, 255))
        self._bat = _point_cloud(BAT_LINK, _cylinder_points(robot.bat_radius, robot.bat_length), (217, 140, 51))

    def joint_state(self, t: float, q, qd, tau) -> bytes:
        """Measured position (rad), velocity (rad/s) and applied torque (N m) of each joint at t (s)."""
        _STAMP.pack_into(self._joints, 4, *_stamp(t))
        for offset, values in zip(self._arrays, (q, qd, tau), strict=True):
            self._array.pack_into(self._joints, offset, *np.asarray(values, float).tolist())
        return bytes(self._joints)

    def ball(self, t: float) -> bytes:
        """The ball's surface in its frame (`BALL`), stamped t (s)."""
        _STAMP.pack_into(self._ball, 4, *_stamp(t))
        return bytes(self._ball)

    def bat(self, t: float) -> bytes:
        """The bat's surface in its link's frame, stamped t (s)."""
        _STAMP.pack_into(self._bat, 4, *_stamp(t))
        return bytes(self._bat)
