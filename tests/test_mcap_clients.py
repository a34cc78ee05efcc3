"""A logged trial's MCAP as the tools a user opens it in read it, each an independent reader: the mcap library with
every CRC checked, protobuf classes built from the file's own descriptors (not batbot's compiled ones), the ROS 2
messages by their layout (and by the ROS 2 decoder that parses their definitions, as Foxglove does, when installed),
and Rerun's own MCAP importer when rerun-sdk is installed: the ball, the bat and the joints are where each viewer
looks for them, the file is in time order, and its metadata states its time base."""

import base64
import json
import struct
import zlib

import numpy as np
import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import SeekingReader
from mcap.records import Chunk, DataEnd, Footer
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import MCAP0_MAGIC

from batbot.core.config import load_config
from batbot.core.experiments.runs import simulate
from batbot.core.experiments.trial_log import ROS2_TOPICS, TICK_TOPICS, read_log
from batbot.core.throws.aiming import generate_throws
from batbot.core.world.robot import Robot

CONFIG = load_config()
ROBOT = Robot(CONFIG.robot_profile)


@pytest.fixture(scope="module")
def log_path(tmp_path_factory):
    out = tmp_path_factory.mktemp("clients")
    frame = simulate(CONFIG, generate_throws(CONFIG.throws, CONFIG.ball, 1, seed=11), seed=11, out=out, log="all",
                     image_rate_hz=100.0)
    return out / "logs" / f"{frame.trial_id[0]}.mcap"


@pytest.fixture(scope="module")
def messages(log_path):
    """(topic, schema, log time ns, data) of every message in file order, every chunk's CRC checked."""
    with open(log_path, "rb") as f:
        reader = SeekingReader(f, validate_crcs=True)
        return [(c.topic, s, m.log_time, m.data) for s, c, m in reader.iter_messages(log_time_order=False)]


def _proto_classes(schema) -> type:
    """The message class of a protobuf schema, built from the FileDescriptorSet the file stores."""
    files = descriptor_pb2.FileDescriptorSet.FromString(schema.data).file
    pool, added = descriptor_pool.DescriptorPool(), set()
    while len(added) < len(files):  # each file after the files it imports
        for file in files:
            if file.name not in added and set(file.dependency) <= added:
                pool.Add(file)
                added.add(file.name)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))


def _cdr(data: bytes):
    """Readers of a little-endian CDR message (ROS 2's encoding), written here from the CDR rules (not batbot's
    writer): each value aligned to its size from the end of the 4-byte encapsulation header. `read(fmt)` gives the
    values of the struct format `fmt` (one type), `one(fmt)` the one value, `string()` a string, `raw(n)` n bytes."""
    assert data[:4] == b"\x00\x01\x00\x00"  # CDR, little-endian
    at = 4

    def read(fmt: str) -> tuple:
        nonlocal at
        at += -(at - 4) % struct.calcsize(fmt[-1])
        values = struct.unpack_from("<" + fmt, data, at)
        at += struct.calcsize("<" + fmt)
        return values

    def raw(n: int) -> bytes:
        nonlocal at
        at += n
        return data[at - n:at]

    def one(fmt: str):
        return read(fmt)[0]

    def string() -> str:
        return raw(one("I"))[:-1].decode()  # (its length counts a final NUL)

    return read, one, string, raw


def _joint_state(data: bytes) -> dict:
    read, one, string, _ = _cdr(data)
    out = {"stamp": read("iI"), "frame_id": string(), "name": [string() for _ in range(one("I"))]}
    for field in ("position", "velocity", "effort"):
        out[field] = list(read(f"{one('I')}d"))
    return out


def _point_cloud(data: bytes) -> dict:
    read, one, string, raw = _cdr(data)
    out = {"stamp": read("iI"), "frame_id": string(), "height": one("I"), "width": one("I")}
    out["fields"] = [(string(), one("I"), one("B"), one("I")) for _ in range(one("I"))]
    out["is_bigendian"], out["point_step"], out["row_step"] = one("B"), one("I"), one("I")
    out["data"] = raw(one("I"))
    out["is_dense"] = one("B")
    return out


ROS2_READERS = {"sensor_msgs/msg/JointState": _joint_state, "sensor_msgs/msg/PointCloud2": _point_cloud}


def _points(cloud: dict) -> np.ndarray:
    """A cloud's x, y, z (float32 fields at offsets 0, 4, 8) as n x 3."""
    assert [f[:3] for f in cloud["fields"][:3]] == [("x", 0, 7), ("y", 4, 7), ("z", 8, 7)]
    step = cloud["point_step"]
    return np.frombuffer(cloud["data"], np.float32).reshape(-1, step // 4)[:, :3].astype(float)


def test_every_message_passes_its_crcs_and_decodes_with_the_files_own_schemas(log_path, messages):
    with open(log_path, "rb") as f:  # every record to the footer, the data section's CRC and every chunk's checked
        records = list(StreamReader(f, emit_chunks=True, validate_crcs=True).records)
    chunks = [r for r in records if isinstance(r, Chunk)]
    data_end, footer = (next(r for r in records if isinstance(r, kind)) for kind in (DataEnd, Footer))
    assert data_end.data_section_crc != 0 and all(c.uncompressed_crc != 0 for c in chunks)  # (0: none to check)
    raw = log_path.read_bytes()  # the summary's CRC: its bytes through the footer's summary_offset_start
    assert footer.summary_start and zlib.crc32(raw[footer.summary_start:-len(MCAP0_MAGIC) - 4]) == footer.summary_crc
    assert sum(len(breakup_chunk(c, validate_crc=True)) for c in chunks) >= len(messages) > 5000
    classes, decoded = {}, {}
    for topic, schema, _, data in messages:
        if schema.encoding == "protobuf":
            if schema.id not in classes:
                classes[schema.id] = _proto_classes(schema)
            message = classes[schema.id].FromString(data)
            assert message.SerializeToString() == data, topic  # all of it understood: nothing left unknown
        elif schema.encoding == "ros2msg":
            message = ROS2_READERS[schema.name](data)
        else:
            assert schema.encoding == "jsonschema"
            message = json.loads(data)
            assert set(message) <= set(json.loads(schema.data).get("properties", message)), topic
        decoded[topic] = schema.name
    assert {t: decoded[t] for t in ROS2_TOPICS} == {t: k.name for t, k in ROS2_TOPICS.items()}
    assert decoded["/tf"] == "foxglove.FrameTransforms" and decoded["/scene"] == "foxglove.SceneUpdate"
    assert set(TICK_TOPICS) <= set(decoded)


def test_the_ros2_messages_decode_by_their_definitions_as_foxglove_reads_them(messages):
    """The ros2msg definitions stored in the file are what a viewer parses to decode CDR (Foxglove does): the ROS 2
    reference decoder (mcap-ros2-support) built from them reads every message as the layout reader above does."""
    from mcap_ros2.decoder import DecoderFactory

    factory, decoders = DecoderFactory(), {}
    for topic, schema, _, data in messages:
        if schema.encoding != "ros2msg":
            continue
        if schema.id not in decoders:
            decoders[schema.id] = factory.decoder_for("cdr", schema)
        message = decoders[schema.id](data)
        mine = ROS2_READERS[schema.name](data)
        assert (message.header.stamp.sec, message.header.stamp.nanosec) == mine["stamp"], topic
        if topic == "/arm/joints":
            assert list(message.position) == mine["position"] and list(message.effort) == mine["effort"]
        else:
            assert bytes(message.data) == mine["data"] and message.width == mine["width"]


def test_read_log_gives_the_ros2_messages_fields(log_path, messages):
    """batbot's own reading of the ROS 2 messages (read_log, by the definitions in the file) is the layout reader's."""
    log = read_log(log_path, tuple(ROS2_TOPICS))
    for topic in ROS2_TOPICS:
        mine = [ROS2_READERS[schema.name](data) for t, schema, _, data in messages if t == topic]
        assert len(log[topic]) == len(mine) > 300
        for (_, got), want in zip(log[topic], mine, strict=True):
            assert (got["header"]["stamp"]["sec"], got["header"]["stamp"]["nanosec"]) == want["stamp"]
            assert got["header"]["frame_id"] == want["frame_id"]
            if topic == "/arm/joints":
                assert [got[k] for k in ("name", "position", "velocity", "effort")] == [
                    want[k] for k in ("name", "position", "velocity", "effort")]
            else:
                assert base64.b64decode(got["data"]) == want["data"] and got["point_step"] == want["point_step"]
                assert [tuple(f.values()) for f in got["fields"]] == want["fields"]


def test_log_times_are_in_time_order_events_and_first_plan_among_the_ticks(messages):
    times = np.array([t for _, _, t, _ in messages])
    assert (np.diff(times) >= 0).all()  # the whole file, in file order
    topics = [topic for topic, *_ in messages]
    events = [i for i, topic in enumerate(topics) if topic == "/events"]
    ticks = [i for i, topic in enumerate(topics) if topic == "/ball/truth"]
    assert events and events[0] < ticks[-1] and topics.index("/planner/first_plan") < ticks[-1]
    assert topics[-1] == "/result"


def test_the_metadata_states_the_time_base_and_the_stamps_keep_it(log_path, messages):
    with open(log_path, "rb") as f:
        metadata = {m.name: m.metadata for m in SeekingReader(f, validate_crcs=True).iter_metadata()}
    time_base = metadata["time"]
    assert time_base["trial_start_ns"] == "0" and "since the ball's release" in time_base["log_time"]
    assert "duration" in time_base["log_time"] and "--timeline-type duration" in time_base["rerun"]
    for topic, _, t, data in messages:
        if topic in ROS2_TOPICS:  # every header stamp is its log time
            sec, nanosec = struct.unpack_from("<iI", data, 4)
            assert sec * 10**9 + nanosec == t
    log = read_log(log_path, ("/ball/truth",))["/ball/truth"]  # read_log's trial time is the log time
    raw = [t for topic, _, t, _ in messages if topic == "/ball/truth"]
    assert [t for t, _ in log] == [t * 1e-9 for t in raw] and raw[0] < 10**9


def test_the_ball_the_bat_and_the_joints_are_where_rerun_reads_them(log_path, messages):
    """The ball's and the bat's frames in /tf, their surfaces as point clouds in those frames, and the joints as a
    ROS 2 JointState: the ball's frame at its true position, the clouds on the ball's and the bat's surfaces, the
    joints those of /arm/state."""
    truth = {t: np.array(m["position"]) for t, m in read_log(log_path, ("/ball/truth",))["/ball/truth"]}
    arm = {t: m for t, m in read_log(log_path, ("/arm/state",))["/arm/state"]}
    tf_class = None
    frames = set()
    for topic, schema, t, data in messages:
        s = t * 1e-9
        if topic == "/tf":
            tf_class = tf_class or _proto_classes(schema)
            poses = {tf.child_frame_id: tf for tf in tf_class.FromString(data).transforms}
            frames |= set(poses)
            ball = poses["ball"]
            assert [ball.translation.x, ball.translation.y, ball.translation.z] == truth[s].tolist()
            assert (ball.rotation.w, ball.parent_frame_id) == (1.0, "world")
        elif topic == "/ball/points":
            cloud = _point_cloud(data)
            assert cloud["frame_id"] == "ball" and cloud["width"] >= 12
            np.testing.assert_allclose(np.linalg.norm(_points(cloud), axis=1), CONFIG.ball.radius, rtol=1e-6)
        elif topic == "/bat/points":
            cloud = _point_cloud(data)
            p = _points(cloud)
            assert cloud["frame_id"] == "bat_link" and cloud["width"] >= 12
            np.testing.assert_allclose(np.hypot(p[:, 0], p[:, 1]), ROBOT.bat_radius, rtol=1e-6)
            assert p[:, 2].min() == 0.0 and p[:, 2].max() == pytest.approx(ROBOT.bat_length)
        elif topic == "/arm/joints":
            joints = _joint_state(data)
            assert joints["name"] == list(ROBOT.joint_names)
            for field, key in (("position", "q"), ("velocity", "qd"), ("effort", "tau")):
                assert joints[field] == arm[s][key], (s, field)
    assert {"ball", "bat_link", "camera0", "camera1"} <= frames


def test_rerun_imports_the_ball_and_the_bat_as_points_and_the_joints_as_scalars(log_path):
    """Rerun's own MCAP importer (rerun-sdk's McapReader, as `rerun file.mcap` reads it): the ball and the bat are
    Points3D in their frames, which /tf's Transform3D places; the joints' position, velocity and effort are Scalars,
    a named line per joint; and with durations asked for, its timelines are durations from the release."""
    rerun_chunk = pytest.importorskip("rerun.chunk")
    found: dict[str, dict[str, list]] = {}
    for chunk in rerun_chunk.McapReader(log_path).stream():
        batch = chunk.to_record_batch()
        entity = found.setdefault(chunk.entity_path, {})
        for name in batch.schema.names:
            entity.setdefault(name, []).extend(batch.column(name).to_pylist())
    for entity, frame, n in (("/ball/points", "ball", 16), ("/bat/points", "bat_link", 24)):
        assert {f for row in found[entity]["CoordinateFrame:frame"] for f in row} == {frame}, entity
        positions = np.array(found[entity]["Points3D:positions"][0])
        assert positions.shape == (n, 3), entity
    assert {"ball", "bat_link"} <= {frame for frames in found["/tf"]["Transform3D:child_frame"] for frame in frames}
    for quantity in ("position", "velocity", "effort"):
        scalars = found[f"/arm/joints/{quantity}"]
        assert len(scalars["Scalars:scalars"]) > 300 and {len(row) for row in scalars["Scalars:scalars"]} == {4}
        assert scalars["SeriesLines:names"][0] == list(ROBOT.joint_names)
    first = np.array(found["/arm/joints/position"]["Scalars:scalars"][0])
    q0 = read_log(log_path, ("/arm/state",))["/arm/state"][0][1]["q"]
    np.testing.assert_array_equal(first, q0)
    as_durations = rerun_chunk.McapReader(log_path, timeline_type="duration", include_topic_regex=["^/arm/joints$"])
    timelines = {f.name: str(f.type) for chunk in as_durations.stream() for f in chunk.to_record_batch().schema
                 if f.name in chunk.timeline_names}
    assert timelines["message_log_time"].startswith("duration")  # (the time base's advice holds)
