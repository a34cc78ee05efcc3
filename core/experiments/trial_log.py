"""MCAP logs of trials: everything at 1 kHz, JSON messages with JSON schemas, viewable in Foxglove.

Topics (log time = trial time since release, in ns):
- /ball/truth             ball position and velocity (world, m, m/s)
- /vision/stereo          triangulated position, ray gap, each camera's centroid and pan/tilt
- /estimator/hit          predicted hitting point, time to hit, 1-sigma, confidence
- /planner/command        phase, q_d, qd_d, qdd_d (q1..q4), q5_d
- /arm/state              measured q, qd and applied tau
- /arm/limits             margins: rad to each stop, |qd| / omega_max, |tau| / tau_max
- /arm/joint_states       name/position/velocity/effort (for Foxglove's plots)
- /tf                     foxglove.FrameTransforms: world -> each link and the bat (Pinocchio FK of q)
- /scene                  foxglove.SceneUpdate: the ball, the predicted hitting point, the bat
- /events                 the planner's events (swing start, impact, refusals, late plans)
- /result                 the trial's result row (once, at the end)
- /planner/first_plan     the swing as planned at its start from r_b(0) alone (once)
Metadata "trial": the config (JSON), seed, throw, batbot and package versions.

Files are written to a temporary name and renamed when complete. Reading tolerates a truncated
file (a power cut): it returns what was complete, with a warning.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
from mcap.reader import NonSeekingReader
from mcap.writer import Writer

from ..world.robot import Robot
from ..world.robot_urdf import BAT_LINK, LINK_NAMES

CHUNK_BYTES = 64 * 1024  # small chunks: a file cut short (a power cut) keeps all but its last chunk


def _object(properties: dict, title: str) -> dict:
    return {"type": "object", "title": title, "properties": properties}


NUM = {"type": "number"}
VEC = {"type": "array", "items": NUM}
TIME = _object({"sec": {"type": "integer"}, "nsec": {"type": "integer"}}, "foxglove.Time")
XYZ = _object({k: NUM for k in "xyz"}, "foxglove.Vector3")
QUAT = _object({k: NUM for k in "xyzw"}, "foxglove.Quaternion")
POSE = _object({"position": XYZ, "orientation": QUAT}, "foxglove.Pose")
COLOR = _object({k: NUM for k in "rgba"}, "foxglove.Color")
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
    "batbot.JointStates": _object({"name": {"type": "array"}, "position": VEC, "velocity": VEC, "effort": VEC},
                                  "batbot.JointStates"),
    "batbot.Event": _object({"name": {"type": "string"}, "detail": {"type": "string"}}, "batbot.Event"),
    "batbot.FirstPlan": _object({"t": VEC, "q": {"type": "array"}, "r_b0": VEC, "q_b0": VEC, "t_b": NUM},
                                "batbot.FirstPlan"),
    "batbot.Result": {"type": "object", "title": "batbot.Result"},
    "foxglove.FrameTransforms": _object({"transforms": {"type": "array", "items": _object({
        "timestamp": TIME, "parent_frame_id": {"type": "string"}, "child_frame_id": {"type": "string"},
        "translation": XYZ, "rotation": QUAT}, "foxglove.FrameTransform")}}, "foxglove.FrameTransforms"),
    "foxglove.SceneUpdate": _object({"deletions": {"type": "array"}, "entities": {"type": "array"}},
                                    "foxglove.SceneUpdate"),
}
TOPICS = {
    "/ball/truth": "batbot.BallTruth", "/vision/stereo": "batbot.Stereo", "/estimator/hit": "batbot.HitEstimate",
    "/planner/command": "batbot.Command", "/arm/state": "batbot.ArmState", "/arm/limits": "batbot.LimitMargins",
    "/arm/joint_states": "batbot.JointStates",
    "/tf": "foxglove.FrameTransforms", "/scene": "foxglove.SceneUpdate", "/events": "batbot.Event",
    "/result": "batbot.Result", "/planner/first_plan": "batbot.FirstPlan",
}
TICK_TOPICS = ("/ball/truth", "/planner/command", "/arm/state", "/arm/limits", "/arm/joint_states", "/tf", "/scene")


def _ns(t: float) -> int:
    return int(round(t * 1e9))


def _time(t: float) -> dict:
    ns = _ns(t)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _vec(a) -> list[float]:
    return [float(x) for x in a]


def _clean(value):
    """JSON-safe: NaN/inf become None, numpy scalars plain numbers."""
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


class TrialLogWriter:
    """Writes one trial's MCAP atomically: `path.tmp` while open, renamed to `path` on `close`."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.tmp = self.path.with_name(self.path.name + ".tmp")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.tmp, "wb")  # noqa: SIM115 (closed in close())
        self._writer = Writer(self._file, chunk_size=CHUNK_BYTES)
        self._writer.start(profile="", library="batbot")
        self._channels: dict[str, int] = {}
        self._sequence = 0

    def _channel(self, topic: str) -> int:
        if topic not in self._channels:
            name = TOPICS[topic]
            schema = self._writer.register_schema(name, "jsonschema", json.dumps(SCHEMAS[name]).encode())
            self._channels[topic] = self._writer.register_channel(topic, "json", schema)
        return self._channels[topic]

    def write(self, topic: str, t: float, payload: dict) -> None:
        """One message at trial time t (s)."""
        self._sequence += 1
        data = json.dumps(_clean(payload), separators=(",", ":"), sort_keys=True).encode()
        self._writer.add_message(self._channel(topic), _ns(t), data, _ns(t), self._sequence)

    def metadata(self, name: str, data: dict) -> None:
        self._writer.add_metadata(name, {k: str(v) for k, v in data.items()})

    def close(self) -> Path:
        """Finish the file and move it into place."""
        self._writer.finish()
        self._file.close()
        os.replace(self.tmp, self.path)
        return self.path

    def abort(self) -> None:
        """Drop the partial file."""
        self._file.close()
        self.tmp.unlink(missing_ok=True)


def frame_transforms(robot: Robot, q: np.ndarray, t: float) -> dict:
    """foxglove.FrameTransforms of the links and the bat at posture q."""
    pin.framesForwardKinematics(robot.model, robot.data, q)
    out = []
    for name in (*LINK_NAMES, BAT_LINK):
        m = robot.data.oMf[robot.model.getFrameId(name)]
        x, y, z, w = pin.Quaternion(m.rotation).coeffs()
        out.append({"timestamp": _time(t), "parent_frame_id": "world", "child_frame_id": name,
                    "translation": dict(zip("xyz", _vec(m.translation), strict=True)),
                    "rotation": {"x": float(x), "y": float(y), "z": float(z), "w": float(w)}})
    return {"transforms": out}


IDENTITY = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}


def _sphere(pos, diameter: float, rgba) -> dict:
    return {"pose": {"position": dict(zip("xyz", _vec(pos), strict=True)), "orientation": IDENTITY},
            "size": {"x": diameter, "y": diameter, "z": diameter}, "color": dict(zip("rgba", rgba, strict=True))}


def scene_update(robot: Robot, t: float, ball_p, ball_r: float, predicted) -> dict:
    """foxglove.SceneUpdate: the ball and the predicted hitting point in the world, the bat on its link."""
    spheres = [_sphere(ball_p, 2 * ball_r, (1.0, 1.0, 1.0, 1.0))]
    if predicted is not None:
        spheres.append(_sphere(predicted, 0.03, (1.0, 0.2, 0.2, 0.8)))
    bat = {"pose": {"position": {"x": 0, "y": 0, "z": robot.bat_length / 2}, "orientation": IDENTITY},
           "size": {"x": 2 * robot.bat_radius, "y": 2 * robot.bat_radius, "z": robot.bat_length},
           "bottom_scale": 1.0, "top_scale": 1.0, "color": {"r": 0.85, "g": 0.55, "b": 0.2, "a": 1.0}}
    base = {"timestamp": _time(t), "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": True, "metadata": [],
            "arrows": [], "cubes": [], "lines": [], "triangles": [], "texts": [], "models": []}
    return {"deletions": [], "entities": [
        {**base, "frame_id": "world", "id": "ball", "spheres": spheres, "cylinders": []},
        {**base, "frame_id": BAT_LINK, "id": "bat", "spheres": [], "cylinders": [bat]},
    ]}


def read_log(path: Path) -> dict[str, list[tuple[float, dict]]]:
    """Every message by topic as (trial time s, payload), in file order; metadata records under the
    key '@metadata'. A truncated file (a power cut) gives what was complete, with a warning."""
    out: dict[str, list] = {}
    with open(path, "rb") as f:
        try:
            for _schema, channel, message in NonSeekingReader(f).iter_messages(log_time_order=False):
                out.setdefault(channel.topic, []).append((message.log_time * 1e-9, json.loads(message.data)))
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


def write_trial_log(path: Path, outcome, config, robot: Robot, metadata: dict, level: str = "all") -> Path:
    """The MCAP of one trial from its per-tick records. `level`: "all" (every topic every tick) or
    "summary" (events and result, and ball, command and arm state at 100 Hz)."""
    writer = TrialLogWriter(path)
    try:
        writer.metadata("trial", {**metadata, "config": json.dumps(config.model_dump(mode="json"), sort_keys=True)})
        every = 1 if level == "all" else 10
        ball_r = config.ball.radius
        v_max = np.asarray(robot.limits.velocity_max)
        tau_max = np.asarray(robot.limits.torque_max)
        for k, tick in enumerate(outcome.ticks):
            t = tick.t
            if tick.measurement is not None and level == "all":
                writer.write("/vision/stereo", tick.measurement.t_available, _stereo_payload(tick.measurement))
            pred = tick.prediction
            point = None if pred is None else pred.point
            if pred is not None and level == "all":
                writer.write("/estimator/hit", t, {"t": t, "point": _vec(point), "time_to_hit": pred.time_to_hit,
                                                   "sigma": _vec(pred.sigma), "confident": bool(pred.confident)})
            if k % every:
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
                writer.write("/arm/joint_states", t, {"name": list(robot.joint_names), "position": _vec(tick.q),
                                                      "velocity": _vec(tick.qd), "effort": _vec(tick.tau)})
                writer.write("/tf", t, frame_transforms(robot, tick.q, t))
                writer.write("/scene", t, scene_update(robot, t, tick.ball_p, ball_r, point))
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
