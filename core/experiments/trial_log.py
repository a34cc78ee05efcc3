"""MCAP logs of trials: everything at 1 kHz, viewable in Foxglove and Rerun.

Three encodings, by who defines the message. Foxglove's well-known types are protobuf with their schemas
(core/experiments/foxglove.py), as viewers read them best; the few ROS 2 types that Rerun draws and plots where it
reads no Foxglove type (the ball and the bat as points, the joints as scalars) are CDR with their ros2msg
definitions; batbot's own records stay JSON with JSON schemas: readable in any viewer's raw-message panel and by any
MCAP reader without compiled schemas, and read back by `batbot export` and the report's figures.

Time: log time = trial time since release, in ns (a duration from t = 0, not a date; the metadata "time" says so),
and each Foxglove or ROS 2 message's stamp is its log time. Foxglove shows such times as seconds; Rerun reads log
times as dates (1970-01-01 + trial time) unless told they are durations: `rerun mcap convert --timeline-type
duration`. The messages are in time order in the file (the events and the first plan among the ticks).

Topics:
- /ball/truth             ball position and velocity (world, m, m/s)
- /vision/stereo          triangulated position, ray gap, each camera's centroid and pan/tilt
- /estimator/hit          predicted hitting point, time to hit, 1-sigma, confidence
- /planner/command        phase, q_d, qd_d, qdd_d (q1..q4), q5_d
- /arm/state              measured q, qd and applied tau
- /arm/limits             margins: rad to each stop, |qd| / omega_max, |tau| / tau_max
- /arm/joint_states       foxglove.JointStates (protobuf): position, velocity, effort per joint
- /arm/joints             sensor_msgs/JointState (ROS 2, CDR): the same, which Rerun plots
- /tf                     foxglove.FrameTransforms (protobuf): world -> each link and the bat (Pinocchio FK of q),
                          world -> camera0, camera1 (each head's optical frame at its true pan/tilt), world -> ball
- /scene                  foxglove.SceneUpdate (protobuf): the ball, the predicted hitting point, the bat
- /ball/points, /bat/points sensor_msgs/PointCloud2 (ROS 2, CDR): the ball's and the bat's surfaces in their frames,
                          which Rerun draws (it reads no SceneUpdate)
- /camera{0,1}/image      foxglove.RawImage (protobuf, mono8, 128 x 128) at the log's image rate
- /camera{0,1}/calibration foxglove.CameraCalibration (protobuf), with each image
- /events                 the planner's events (swing start, impact, refusals, late plans)
- /result                 the trial's result row (once, at the end)
- /planner/first_plan     the swing as planned at its start from r_b(0) alone (once)
Metadata "trial": the config (JSON), seed, throw, batbot and package versions; "time": the time base (TIME_BASE).

Files are written to a temporary name and renamed when complete. Reading tolerates a truncated
file (a power cut): it returns what was complete, with a warning.
"""

from __future__ import annotations

import base64
import json
import logging
import os
import shutil
import warnings
from collections import deque
from functools import cache
from pathlib import Path
from types import SimpleNamespace

import foxglove as foxglove_sdk
import numpy as np
import orjson
from foxglove.mcap import MCAPCompression, MCAPWriteOptions
from google.protobuf.json_format import MessageToDict
from mcap.reader import NonSeekingReader
from mcap.writer import MCAP0_MAGIC
from mcap_protobuf.decoder import DecoderFactory
from mcap_protobuf.schema import build_file_descriptor_set
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory

from ..errors import BatbotWarning, InputError, OutputError
from ..planning.generators import TICK
from ..world.robot import Robot
from . import foxglove
from .records import SUMMARY_EVERY

# orjson: compact, keys sorted, numpy arrays and scalars as numbers, NaN and inf as null (JSON has neither); its
# shortest round-trip floats read back as the same float64 (json.dumps's text costs ~15x more: a log's main cost)
JSON_OPTIONS = orjson.OPT_SORT_KEYS | orjson.OPT_SERIALIZE_NUMPY
CHUNK_BYTES = 64 * 1024  # small chunks: a file cut short (a power cut) keeps all but its last chunk
# zstd's fastest level: a 16 kB camera image's chunk share compresses in ~37 us at level 1 against ~60 us at the
# default 3, to files no larger (the images' background is flat, their noise incompressible at any level)
ZSTD_LEVEL = 1


def _object(properties: dict, title: str) -> dict:
    return {"type": "object", "title": title, "properties": properties}


NUM = {"type": "number"}
VEC = {"type": "array", "items": NUM}
SCHEMAS = {
    "batbot.BallTruth": _object({"t": NUM, "position": VEC, "velocity": VEC}, "batbot.BallTruth"),
    "batbot.Stereo": _object({"t_capture": NUM, "position": VEC, "ray_gap": NUM, "cameras": {"type": "array"}},
                             "batbot.Stereo"),
    "batbot.HitEstimate": _object({"t": NUM, "point": VEC, "time_to_hit": NUM, "sigma": VEC,
                                   "confident": {"type": "boolean"}}, "batbot.HitEstimate"),
    "batbot.Command": _object({"phase": {"type": "string"}, "q_d": VEC, "qd_d": VEC, "qdd_d": VEC, "q5_d": NUM},
                              "batbot.Command"),
    "batbot.ArmState": _object({"q": VEC, "qd": VEC, "tau": VEC, "bat_ball_gap": NUM}, "batbot.ArmState"),
    "batbot.LimitMargins": _object({"position_margin": VEC, "velocity_use": VEC, "torque_use": VEC},
                                   "batbot.LimitMargins"),
    "batbot.Event": _object({"name": {"type": "string"}, "detail": {"type": "string"}}, "batbot.Event"),
    "batbot.FirstPlan": _object({"t": VEC, "q": {"type": "array"}, "r_b0": VEC, "q_b0": VEC, "t_b": NUM},
                                "batbot.FirstPlan"),
    "batbot.Result": {"type": "object", "title": "batbot.Result"},
}
TOPICS = {  # the JSON topics and their schema names (a protobuf topic takes its message's type; ROS 2: ROS2_TOPICS)
    "/ball/truth": "batbot.BallTruth", "/vision/stereo": "batbot.Stereo", "/estimator/hit": "batbot.HitEstimate",
    "/planner/command": "batbot.Command", "/arm/state": "batbot.ArmState", "/arm/limits": "batbot.LimitMargins",
    "/events": "batbot.Event", "/result": "batbot.Result", "/planner/first_plan": "batbot.FirstPlan",
}
ROS2_TOPICS = {"/arm/joints": foxglove.JOINT_STATE, "/ball/points": foxglove.POINT_CLOUD2,
               "/bat/points": foxglove.POINT_CLOUD2}
TICK_TOPICS = ("/ball/truth", "/planner/command", "/arm/state", "/arm/limits", "/arm/joint_states", "/tf", "/scene",
               *ROS2_TOPICS)
IMAGE_TOPICS = ("/camera0/image", "/camera1/image")
CALIBRATION_TOPICS = ("/camera0/calibration", "/camera1/calibration")
# Trial time, not wall-clock time: identical trials write identical files, and a simulated trial has no date. Rerun
# takes log times for dates by default (its MCAP importer's timeline type is a reading option, --timeline-type,
# which no file can set), Foxglove shows times under 20 years as seconds.
TIME_BASE = {"log_time": "trial time in ns since the ball's release (t = 0): a duration, not a date",
             "trial_start_ns": "0", "stamps": "each Foxglove or ROS 2 message's timestamp is its log time",
             "rerun": "rerun mcap convert --timeline-type duration (rerun.chunk.McapReader(path, "
                      "timeline_type='duration')) shows the log times as durations"}


def _ns(t: float) -> int:
    return int(round(t * 1e9))


def _vec(a) -> np.ndarray:
    """A vector as float64 (the encoder writes arrays as lists, non-finite entries as null)."""
    return np.asarray(a, dtype=float)


@cache
def _quiet_sdk() -> None:
    """Keep the Foxglove SDK from logging (once per process, before its first writer, as it requires): a write that
    fails (a full disk) would print a line for every message after it; the failure is raised at close instead
    (`TrialLogWriter.close`). The SDK's set_log_level sets up Python's root logging if nothing has; a handler held
    there for the call keeps it from changing the root logger of the program that uses batbot."""
    root, hold = logging.getLogger(), logging.NullHandler()
    root.addHandler(hold)
    try:
        foxglove_sdk.set_log_level("CRITICAL")  # (the SDK never logs at CRITICAL or above: off)
    finally:
        root.removeHandler(hold)


class TrialLogWriter:
    """Writes one trial's MCAP atomically: `path.tmp` while open, renamed to `path` on `close`. The records are
    written by the Foxglove SDK's native (Rust) MCAP writer, a writing context of its own per file: a Python
    writer's framing costs ~5 us a message, a log's largest cost after its protobuf messages."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.tmp = self.path.with_name(self.path.name + ".tmp")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(str(self.path), f"cannot be written ({exc.strerror or type(exc).__name__})") from exc
        _quiet_sdk()
        self._context = foxglove_sdk.Context()
        options = MCAPWriteOptions(chunk_size=CHUNK_BYTES, compression=MCAPCompression.Zstd,
                                   compression_level=ZSTD_LEVEL, compression_threads=0, profile="")
        self._writer = foxglove_sdk.open_mcap(self.tmp, allow_overwrite=True, context=self._context,
                                              writer_options=options)
        self._channels: dict[str, foxglove_sdk.Channel] = {}

    def _open(self, topic: str, message_encoding: str, name: str, schema_encoding: str,
              schema: bytes) -> foxglove_sdk.Channel:
        """The topic's channel, opened at its first message."""
        self._channels[topic] = foxglove_sdk.Channel(
            topic, message_encoding=message_encoding, context=self._context,
            schema=foxglove_sdk.Schema(name=name, encoding=schema_encoding, data=schema))
        return self._channels[topic]

    # Each write logs through the channel's `base`, the SDK's native channel, whose `log` takes the bytes as they are:
    # the Python wrapper's checks of each message add ~0.3 us to its ~0.4 (~3 ms of a full log's ~60).

    def write(self, topic: str, t: float, payload: dict) -> None:
        """One JSON message (a batbot record: str keys; numbers, strings, lists and numpy arrays) at trial time
        t (s)."""
        channel = self._channels.get(topic)
        if channel is None:
            name = TOPICS[topic]
            channel = self._open(topic, "json", name, "jsonschema", json.dumps(SCHEMAS[name]).encode())
        channel.base.log(orjson.dumps(payload, option=JSON_OPTIONS), _ns(t))

    def write_proto(self, topic: str, t: float, message) -> None:
        """One protobuf message (a Foxglove well-known type) at trial time t (s)."""
        channel = self._channels.get(topic)
        if channel is None:
            descriptors = build_file_descriptor_set(message_class=type(message))  # its dependencies included
            channel = self._open(topic, "protobuf", message.DESCRIPTOR.full_name, "protobuf",
                                 descriptors.SerializeToString())
        channel.base.log(message.SerializeToString(), _ns(t))

    def write_ros2(self, topic: str, t: float, data: bytes) -> None:
        """One ROS 2 message (the CDR bytes of its topic's type, ROS2_TOPICS) at trial time t (s)."""
        channel = self._channels.get(topic)
        if channel is None:
            kind = ROS2_TOPICS[topic]
            channel = self._open(topic, "cdr", kind.name, "ros2msg", kind.definition.encode())
        channel.base.log(data, _ns(t))

    def metadata(self, name: str, data: dict) -> None:
        self._writer.write_metadata(name, {k: str(v) for k, v in data.items()})

    def close(self) -> Path:
        """Finish the file and move it into place. A write that failed on the way (the SDK raises it here) is an
        OutputError naming the file, the writer's error and the space left on its file system."""
        try:
            self._writer.close()
            os.replace(self.tmp, self.path)
        except (RuntimeError, OSError) as exc:
            try:  # (before the partial file is dropped: a full disk shows as one)
                free = f"; {shutil.disk_usage(self.path.parent).free} bytes free on its file system"
            except OSError:
                free = ""
            self.tmp.unlink(missing_ok=True)
            raise OutputError(str(self.path), f"cannot be written ({' '.join(str(exc).split())}{free})") from exc
        return self.path

    def abort(self) -> None:
        """Drop the partial file (whatever its writer says on closing: the error that aborts it is the one raised)."""
        try:
            self._writer.close()
        except (RuntimeError, OSError):
            pass
        finally:
            self.tmp.unlink(missing_ok=True)


def _decoder(decoders: DecoderFactory, channel, schema):
    """How to decode a message of this channel: JSON, or protobuf or CDR by the schema stored in the file (not by
    batbot's compiled classes: a reader needs nothing but the file)."""
    if channel.message_encoding == "protobuf":
        decode = decoders.decoder_for(channel.message_encoding, schema)
        return lambda data: MessageToDict(decode(data), preserving_proto_field_name=True,
                                          always_print_fields_with_no_presence=True)
    if channel.message_encoding == "cdr":
        decode = Ros2DecoderFactory().decoder_for(channel.message_encoding, schema)
        return lambda data: _plain(decode(data))
    return json.loads


def _plain(value):
    """A decoded ROS 2 message (mcap_ros2's namespaces) as plain data: dicts, lists, numbers, strings, and a uint8[]
    as base64 text (as the proto3 JSON mapping gives a protobuf message's bytes)."""
    if isinstance(value, SimpleNamespace):  # (its fields, the definition's, are the class's slots)
        return {k: _plain(getattr(value, k)) for k in getattr(type(value), "__slots__", ()) or vars(value)}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, bytes | bytearray):
        return base64.b64encode(value).decode()
    return value


def check_mcap(path: Path) -> bool:
    """InputError unless `path` begins with MCAP's magic bytes; returns whether it ends with them too (False: cut
    short before its footer, as a power cut leaves it)."""
    size = Path(path).stat().st_size
    with open(path, "rb") as f:
        head = f.read(len(MCAP0_MAGIC))
        f.seek(max(size - len(MCAP0_MAGIC), 0))
        tail = f.read()
    if head != MCAP0_MAGIC:
        what = "is empty (0 bytes)" if size == 0 else f"does not begin with MCAP's magic bytes (it begins {head[:8]!r})"
        raise InputError(str(path), f"not an MCAP file: it {what}; a trial log written by batbot is needed")
    return size >= 2 * len(MCAP0_MAGIC) and tail == MCAP0_MAGIC


def read_log(path: Path, topics: tuple[str, ...] | None = None) -> dict[str, list[tuple[float, dict]]]:
    """Every message by topic (or those of `topics`) as (trial time s, payload dict), in file order; protobuf
    messages as their proto3 JSON mapping (field names kept, bytes base64), ROS 2 ones as their fields (uint8[]
    base64); metadata records under the key
    '@metadata'. A truncated file (a power cut) gives what was complete, with a warning; a file that is not MCAP
    (its first bytes are not MCAP's magic: empty, random, another format) is an InputError naming it."""
    check_mcap(path)
    out: dict[str, list] = {}
    decoders, by_channel = DecoderFactory(), {}
    with open(path, "rb") as f:
        try:
            for schema, channel, message in NonSeekingReader(f).iter_messages(topics=topics, log_time_order=False):
                if channel.id not in by_channel:
                    by_channel[channel.id] = _decoder(decoders, channel, schema)
                payload = by_channel[channel.id](message.data)
                out.setdefault(channel.topic, []).append((message.log_time * 1e-9, payload))
        except Exception as exc:  # noqa: BLE001 - whatever the damage, keep what was read before it
            warnings.warn(f"{path}: truncated or corrupt MCAP; kept the {sum(map(len, out.values()))} "
                          f"messages before the damage ({type(exc).__name__}: {exc})", BatbotWarning, stacklevel=2)
            return out
    with open(path, "rb") as f:
        try:
            out["@metadata"] = [(0.0, {"name": m.name, **m.metadata}) for m in NonSeekingReader(f).iter_metadata()]
        except Exception:  # noqa: BLE001 - metadata of a damaged file is simply absent
            pass
    return out


def _stereo_payload(m) -> dict:
    return {"t_capture": m.t_capture, "position": _vec(m.position), "ray_gap": m.ray_gap,
            "cameras": [{"u": c.u, "v": c.v, "pan": c.pan, "tilt": c.tilt, "pixels": c.pixel_count} for c in m.cameras]}


def _write_images(writer: TrialLogWriter, cameras: foxglove.CameraMessages, images, t: float) -> None:
    """Both cameras' images exposed at t (s), each with its calibration."""
    for i, image in enumerate(images):
        writer.write_proto(IMAGE_TOPICS[i], t, cameras.image(image, i, t))
        writer.write_proto(CALIBRATION_TOPICS[i], t, cameras.calibration(i, t))


def _once_records(outcome) -> deque:
    """The trial's once-only records, the first plan and the events, as (topic, t, payload) in time order (the
    plan first at a tie, the events in their order)."""
    plan = outcome.first_plan
    records = [] if plan is None else [("/planner/first_plan", plan["t"][0], plan)]
    records += [("/events", event.t, {"name": event.name, "detail": event.detail}) for event in outcome.events]
    return deque(sorted(records, key=lambda record: record[1]))


def write_trial_log(path: Path, outcome, config, robot: Robot, metadata: dict, level: str = "all") -> Path:
    """The MCAP of one trial from its per-tick records, in time order. `level`: "all" (every topic every tick) or
    "summary" (events and result, and ball, command and arm state at 100 Hz). The cameras' images go in at
    whichever ticks recorded them (the trial's image rate), at either level."""
    writer = TrialLogWriter(path)
    try:
        writer.metadata("trial", {**metadata, "config": json.dumps(config.model_dump(mode="json"), sort_keys=True)})
        writer.metadata("time", TIME_BASE)
        every = 1 if level == "all" else SUMMARY_EVERY
        ball_r = config.ball.radius
        v_max = np.asarray(robot.limits.velocity_max)
        tau_max = np.asarray(robot.limits.torque_max)
        messages = foxglove.TickMessages(robot, [cam.position for cam in config.vision.cameras], ball_r)
        ros2 = foxglove.Ros2Messages(robot, ball_r)
        cameras = foxglove.CameraMessages(config.vision)
        once = _once_records(outcome)
        for tick in outcome.ticks:
            t = tick.t
            stereo = tick.measurement if level == "all" else None
            earliest = t if stereo is None else min(t, stereo.t_available)  # (a measurement is logged when available)
            while once and once[0][1] <= earliest:  # each once-only record before the first tick message after it
                writer.write(*once.popleft())
            if stereo is not None:
                writer.write("/vision/stereo", stereo.t_available, _stereo_payload(stereo))
            pred = tick.prediction
            point = None if pred is None else pred.point
            if pred is not None and level == "all":
                writer.write("/estimator/hit", t, {"t": t, "point": _vec(point), "time_to_hit": pred.time_to_hit,
                                                   "sigma": _vec(pred.sigma), "confident": bool(pred.confident)})
            if tick.images is not None:
                _write_images(writer, cameras, tick.images, t)
            if round(t / TICK) % every:  # (by the tick's number: a summary's recording keeps only some ticks)
                continue
            writer.write("/ball/truth", t, {"t": t, "position": _vec(tick.ball_p), "velocity": _vec(tick.ball_v)})
            writer.write("/planner/command", t, {"phase": tick.phase, "q_d": _vec(tick.q_d), "qd_d": _vec(tick.qd_d),
                                                 "qdd_d": _vec(tick.qdd_d), "q5_d": tick.q5_d})
            writer.write("/arm/state", t, {"q": _vec(tick.q), "qd": _vec(tick.qd), "tau": _vec(tick.tau),
                                           "bat_ball_gap": tick.bat_ball_distance})
            if level == "all":
                writer.write("/arm/limits", t, {
                    "position_margin": _vec(np.minimum(tick.q - robot.q_min, robot.q_max - tick.q)),  # rad
                    "velocity_use": _vec(np.abs(tick.qd) / v_max), "torque_use": _vec(np.abs(tick.tau) / tau_max)})
                writer.write_proto("/arm/joint_states", t, messages.joint_states(t, tick.q, tick.qd, tick.tau))
                writer.write_ros2("/arm/joints", t, ros2.joint_state(t, tick.q, tick.qd, tick.tau))
                writer.write_proto("/tf", t, messages.frame_transforms(tick.q, t, tick.heads, tick.ball_p))
                writer.write_proto("/scene", t, messages.scene_update(t, tick.ball_p, point))
                writer.write_ros2("/ball/points", t, ros2.ball(t))  # (after /tf: their frames)
                writer.write_ros2("/bat/points", t, ros2.bat(t))
        for record in once:  # (any after the last tick)
            writer.write(*record)
        end = outcome.ticks[-1].t if outcome.ticks else 0.0
        writer.write("/result", end, outcome.row)
        return writer.close()
    except BaseException:
        writer.abort()
        raise
