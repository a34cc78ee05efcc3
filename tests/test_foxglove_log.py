"""The MCAP's Foxglove messages decoded by the schemas stored in the file (not batbot's classes), as a viewer does:
every well-known message decodes, both cameras' images are there, and frames, calibration and image agree."""

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from scipy.spatial.transform import Rotation

from batbot.core.config import load_config
from batbot.core.experiments.runs import simulate
from batbot.core.experiments.trial_log import CALIBRATION_TOPICS, IMAGE_TOPICS, read_log
from batbot.core.throws.aiming import generate_throws

CONFIG = load_config()
WELL_KNOWN = {"/tf": "foxglove.FrameTransforms", "/scene": "foxglove.SceneUpdate",
              "/arm/joint_states": "foxglove.JointStates", "/camera0/image": "foxglove.RawImage",
              "/camera1/image": "foxglove.RawImage", "/camera0/calibration": "foxglove.CameraCalibration",
              "/camera1/calibration": "foxglove.CameraCalibration"}


@pytest.fixture(scope="module")
def log_path(tmp_path_factory):
    out = tmp_path_factory.mktemp("fox")
    frame = simulate(CONFIG, generate_throws(CONFIG.throws, CONFIG.ball, 1, seed=7), seed=7, out=out, log="all",
                     image_rate_hz=100.0)
    return out / "logs" / f"{frame.trial_id[0]}.mcap"


def decoded(path, topics=None):
    """(topic, time s, message) of every protobuf message, decoded with the file's own schemas."""
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        topics = topics or [c.topic for c in reader.get_summary().channels.values() if c.message_encoding == "protobuf"]
        return [(c.topic, m.log_time * 1e-9, d) for s, c, m, d in reader.iter_decoded_messages(topics=topics)]


def test_every_well_known_message_decodes_with_its_schema(log_path):
    messages = decoded(log_path)
    seen = {topic: type(msg).DESCRIPTOR.full_name for topic, _, msg in messages}
    assert seen == WELL_KNOWN
    for topic, t, msg in messages:
        stamped = [*getattr(msg, "transforms", ()), *getattr(msg, "entities", ())] or [msg]
        for part in stamped:  # every stamp is the log time
            assert part.timestamp.seconds * 10**9 + part.timestamp.nanos == round(t * 1e9), topic
    frames = {tf.child_frame_id for _, _, msg in messages if type(msg).DESCRIPTOR.name == "FrameTransforms"
              for tf in msg.transforms}
    assert {"camera0", "camera1", "bat_link"} <= frames


def test_both_cameras_images_at_the_configured_rate(log_path):
    n = CONFIG.vision.image_size
    for topic in IMAGE_TOPICS:
        images = decoded(log_path, [topic])
        times = np.array([t for _, t, _ in images])
        np.testing.assert_allclose(np.diff(times), 0.01, atol=1e-9)  # 100 Hz of the 1 kHz frames
        for _, _, img in images:
            assert (img.width, img.height, img.step, img.encoding, len(img.data)) == (n, n, n, "mono8", n * n)
        bright = [np.frombuffer(img.data, np.uint8).max() for _, _, img in images]
        assert max(bright) > CONFIG.vision.ball_level - 30  # the ball is in view in some frames


def test_the_ball_projected_through_the_logged_frame_and_calibration_lands_on_its_image(log_path):
    """Independent of batbot's camera code: the ball's true position, moved into the logged camera frame (scipy's
    quaternion) and projected with the logged K, falls on the bright blob's centroid of the logged image."""
    truth = {round(t * 1000): np.array(m["position"]) for t, m in read_log(log_path, ("/ball/truth",))["/ball/truth"]}
    poses = {}
    for _, t, msg in decoded(log_path, ["/tf"]):
        for tf in msg.transforms:
            poses[(round(t * 1000), tf.child_frame_id)] = tf
    checked = 0
    for i, (image_topic, calib_topic) in enumerate(zip(IMAGE_TOPICS, CALIBRATION_TOPICS, strict=True)):
        calib = {round(t * 1000): c for _, t, c in decoded(log_path, [calib_topic])}
        for _, t, img in decoded(log_path, [image_topic]):
            ms = round(t * 1000)
            pixels = np.frombuffer(img.data, np.uint8).reshape(img.height, img.width).astype(float)
            mask = pixels > (CONFIG.vision.background_level + CONFIG.vision.ball_level) / 2
            if mask.sum() < 20 or mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any():
                continue  # no whole blob in this frame
            vs, us = np.nonzero(mask)
            tf = poses[(ms, f"camera{i}")]
            r = Rotation.from_quat([tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w])
            p_cam = r.inv().apply(truth[ms] - np.array([tf.translation.x, tf.translation.y, tf.translation.z]))
            k = np.array(calib[ms].K).reshape(3, 3)
            u, v, w = k @ p_cam
            # a near ball off the optical axis images as an ellipse whose centroid lies outward of the projected
            # centre (by ~0.5 px at 300 px of blob here): compare the smaller blobs
            if mask.sum() <= 300:
                assert np.hypot(u / w - us.mean(), v / w - vs.mean()) < 0.6, (image_topic, t)
                checked += 1
    assert checked >= 4
