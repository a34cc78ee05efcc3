"""MCAP logs of trials: everything at 1 kHz, viewable in Foxglove and Rerun.

Two encodings, by who defines the message. Foxglove's well-known types are protobuf with their schemas
(core/experiments/foxglove.py), as viewers read them best; batbot's own records stay JSON with JSON schemas:
readable in any viewer's raw-message panel and by any MCAP reader without compiled schemas, and read back by
`batbot export` and the report's figures.

Topics (log time = trial time since release, in ns):
- /ball/truth             ball position and velocity (world, m, m/s)
- /vision/stereo          triangulated position, ray gap, each camera's centroid and pan/tilt
- /estimator/hit          predicted hitting point, time to hit, 1-sigma, confidence
- /planner/command        phase, q_d, qd_d, qdd_d (q1..q4), q5_d
- /arm/state              measured q, qd and applied tau
- /arm/limits             margins: rad to each stop, |qd| / omega_max, |tau| / tau_max
- /arm/joint_states       foxglove.JointStates (protobuf): position, velocity, effort per joint
- /tf                     foxglove.FrameTransforms (protobuf): world -> each link and the bat (Pinocchio FK of q),
                          world -> camera0, camera1 (each head's optical frame at its true pan/tilt)
- /scene                  foxglove.SceneUpdate (protobuf): the ball, the predicted hitting point, the bat
- /camera{0,1}/image      foxglove.RawImage (protobuf, mono8, 128 x 128) at the log's image rate
- /camera{0,1}/calibration foxglove.CameraCalibration (protobuf), with each image
- /events                 the planner's events (swing start, impact, refusals, late plans)
- /result                 the trial's result row (once, at the end)
- /planner/first_plan     the swing as planned at its start from r_b(0) alone (once)
Metadata "trial": the config (JSON), seed, throw, batbot and package versions.

Files are written to a temporary name and renamed when complete. Reading tolerates a truncated
file (a power cut): it returns what was complete, with a warning.
"""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path

import foxglove as foxglove_sdk
import numpy as np
import orjson
from foxglove.mcap import MCAPCompression, MCAPWriteOptions
from google.protobuf.json_format import MessageToDict
from mcap.reader import NonSeekingReader
from mcap_protobuf.decoder import DecoderFactory
from mcap_protobuf.schema import build_file_descriptor_set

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
TOPICS = {  # the JSON topics and their schema names; the protobuf topics take their message's type
    "/ball/truth": "batbot.BallTruth", "/vision/stereo": "batbot.Stereo", "/estimator/hit": "batbot.HitEstimate",
    "/planner/command": "batbot.Command", "/arm/state": "batbot.ArmState", "/arm/limits": "batbot.LimitMargins",
    "/events": "batbot.Event", "/result": "batbot.Result", "/planner/first_plan": "batbot.FirstPlan",
}
TICK_TOPICS = ("/ball/truth", "/planner/command", "/arm/state", "/arm/limits", "/arm/joint_states", "/tf", "/scene")
IMAGE_TOPICS = ("/camera0/image", "/camera1/image")
CALIBRATION_TOPICS = ("/camera0/calibration", "/camera1/calibration")


def _ns(t: float) -> int:
    return int(round(t * 1e9))


def _vec(a) -> np.ndarray:
    """A vector as float64 (the encoder writes arrays as lists, non-finite entries as null)."""
    return np.asarray(a, dtype=float)


class TrialLogWriter:
    """Writes one trial's MCAP atomically: `path.tmp` while open, renamed to `path` on `close`. The records are
    written by the Foxglove SDK's native (Rust) MCAP writer, a writing context of its own per file: a Python
    writer's framing costs ~5 us a message, a log's largest cost after its protobuf messages."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.tmp = self.path.with_name(self.path.name + ".tmp")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._context = foxglove_sdk.Context()
        options = MCAPWriteOptions(chunk_size=CHUNK_BYTES, compression=MCAPCompression.Zstd,
                                   compression_level=ZSTD_LEVEL, compression_threads=0, profile="")
        self._writer = foxglove_sdk.open_mcap(self.tmp, allow_overwrite=True, context=self._context,
                                              writer_options=options)
        self._channels: dict[str, foxglove_sdk.Channel] = {}

    def _channel(self, topic: str) -> foxglove_sdk.Channel:
        if topic not in self._channels:
            name = TOPICS[topic]
            schema = foxglove_sdk.Schema(name=name, encoding="jsonschema", data=json.dumps(SCHEMAS[name]).encode())
            self._channels[topic] = foxglove_sdk.Channel(topic, message_encoding="json", schema=schema,
                                                         context=self._context)
        return self._channels[topic]

    def _proto_channel(self, topic: str, message) -> foxglove_sdk.Channel:
        if topic not in self._channels:
            descriptors = build_file_descriptor_set(message_class=type(message))  # its dependencies included
            schema = foxglove_sdk.Schema(name=message.DESCRIPTOR.full_name, encoding="protobuf",
                                         data=descriptors.SerializeToString())
            self._channels[topic] = foxglove_sdk.Channel(topic, message_encoding="protobuf", schema=schema,
                                                         context=self._context)
        return self._channels[topic]

    def write(self, topic: str, t: float, payload: dict) -> None:
        """One JSON message (a batbot record: str keys; numbers, strings, lists and numpy arrays) at trial time
        t (s)."""
        self._channel(topic).log(orjson.dumps(payload, option=JSON_OPTIONS), log_time=_ns(t))

    def write_proto(self, topic: str, t: float, message) -> None:
        """One protobuf message (a Foxglove well-known type) at trial time t (s)."""
        self._proto_channel(topic, message).log(message.SerializeToString(), log_time=_ns(t))

    def metadata(self, name: str, data: dict) -> None:
        self._writer.write_metadata(name, {k: str(v) for k, v in data.items()})

    def close(self) -> Path:
        """Finish the file and move it into place."""
        self._writer.close()
        os.replace(self.tmp, self.path)
        return self.path

    def abort(self) -> None:
        """Drop the partial file."""
        try:
            self._writer.close()
        finally:
            self.tmp.unlink(missing_ok=True)


def _decoder(decoders: DecoderFactory, channel, schema):
    """How to decode a message of this channel: JSON, or protobuf by the schema stored in the file (not by
    batbot's compiled classes: a reader needs nothing but the file)."""
    if channel.message_encoding == "protobuf":
        decode = decoders.decoder_for(channel.message_encoding, schema)
        return lambda data: MessageToDict(decode(data), preserving_proto_field_name=True,
                                          always_print_fields_with_no_presence=True)
    return json.loads


def read_log(path: Path, topics: tuple[str, ...] | None = None) -> dict[str, list[tuple[float, dict]]]:
    """Every message by topic (or those of `topics`) as (trial time s, payload dict), in file order; protobuf
    messages as their proto3 JSON mapping (field names kept, bytes base64); metadata records under the key
    '@metadata'. A truncated file (a power cut) gives what was complete, with a warning."""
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
                          f"messages before the damage ({type(exc).__name__}: {exc})", stacklevel=2)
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


def write_trial_log(path: Path, outcome, config, robot: Robot, metadata: dict, level: str = "all") -> Path:
    """The MCAP of one trial from its per-tick records. `level`: "all" (every topic every tick) or
    "summary" (events and result, and ball, command and arm state at 100 Hz). The cameras' images go in at
    whichever ticks recorded them (the trial's image rate), at either level."""
    writer = TrialLogWriter(path)
    try:
        writer.metadata("trial", {**metadata, "config": json.dumps(config.model_dump(mode="json"), sort_keys=True)})
        every = 1 if level == "all" else SUMMARY_EVERY
        ball_r = config.ball.radius
        v_max = np.asarray(robot.limits.velocity_max)
        tau_max = np.asarray(robot.limits.torque_max)
        messages = foxglove.TickMessages(robot, [cam.position for cam in config.vision.cameras], ball_r)
        cameras = foxglove.CameraMessages(config.vision)
        for tick in outcome.ticks:
            t = tick.t
            if tick.measurement is not None and level == "all":
                writer.write("/vision/stereo", tick.measurement.t_available, _stereo_payload(tick.measurement))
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
                writer.write_proto("/tf", t, messages.frame_transforms(tick.q, t, tick.heads))
                writer.write_proto("/scene", t, messages.scene_update(t, tick.ball_p, point))
        if outcome.first_plan is not None:
            writer.write("/planner/first_plan", outcome.first_plan["t"][0], outcome.first_plan)
        for event in outcome.events:
            writer.write("/events", event.t, {"name": event.name, "detail": event.detail})
        end = outcome.ticks[-1].t if outcome.ticks else 0.0
        writer.write("/result", end, outcome.row)
        return writer.close()
    except BaseException:
        writer.abort()
        raise
