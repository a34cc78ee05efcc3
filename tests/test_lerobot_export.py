"""`batbot export --format lerobot`: a LeRobot v3.0 dataset that Hugging Face `datasets` loads with the features
info.json declares (RGB images, no NaN), with LeRobot's writer defaults, whose frames are the logged trial's."""

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from cli_env import cli_env

from batbot.core.config import load_config
from batbot.core.errors import InputError
from batbot.core.experiments import lerobot
from batbot.core.experiments.lerobot import export_lerobot
from batbot.core.experiments.runs import simulate
from batbot.core.experiments.trial_log import read_log
from batbot.core.throws.aiming import generate_throws

CONFIG = load_config()
NUMPY = {"float32": np.float32, "int64": np.int64, "bool": np.bool_}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    frame = simulate(CONFIG, generate_throws(CONFIG.throws, CONFIG.ball, 2, seed=9), seed=9, out=out, log="all",
                     image_rate_hz=100.0)
    return out, frame


@pytest.fixture(scope="module")
def dataset(run, tmp_path_factory):
    out = tmp_path_factory.mktemp("lerobot") / "ds"
    export_lerobot(run[0], out)
    return out


def test_datasets_loads_every_feature_with_the_shape_and_dtype_of_info_json(dataset):
    """Every frame's every feature as info.json declares it; images RGB with the grey in every channel; no float
    value NaN or infinite."""
    datasets = pytest.importorskip("datasets")
    info = json.loads((dataset / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == 100
    files = sorted(str(p) for p in (dataset / "data").rglob("*.parquet"))
    assert files == [str(dataset / info["data_path"].format(chunk_index=0, file_index=0))]
    ds = datasets.load_dataset("parquet", data_files=files, split="train")
    assert set(ds.column_names) == set(info["features"]) and len(ds) == info["total_frames"]
    for name, feature in info["features"].items():
        for value in ds[name]:
            if feature["dtype"] == "image":
                pixels = np.asarray(value)
                assert value.mode == "RGB" and pixels.shape == tuple(feature["shape"]) == (128, 128, 3), name
                assert (pixels == pixels[..., :1]).all(), name  # the camera's grey, replicated
                continue
            array = np.asarray(value, dtype=NUMPY[feature["dtype"]])
            assert array.shape == (() if feature["shape"] == [1] else tuple(feature["shape"])), name
            assert np.asarray(value).dtype.kind == np.dtype(NUMPY[feature["dtype"]]).kind, name
            assert feature["dtype"] != "float32" or np.isfinite(array).all(), name
        declared = ds.features[name]  # the column's type as `datasets` reads it from the file
        if feature["dtype"] == "image":
            assert isinstance(declared, datasets.Image), name
        elif feature["shape"] == [1]:
            assert isinstance(declared, datasets.Value) and declared.dtype == feature["dtype"], (name, declared)
        else:
            assert isinstance(declared, datasets.List) and declared.length == feature["shape"][0], (name, declared)
            assert declared.feature.dtype == feature["dtype"], (name, declared)


def test_info_json_has_lerobots_writer_defaults_and_each_episode_is_a_row_group(dataset):
    """LeRobot's DEFAULT_CHUNK_SIZE, DEFAULT_DATA_FILE_SIZE_IN_MB and DEFAULT_VIDEO_FILE_SIZE_IN_MB
    (lerobot/datasets/utils.py), no video path without videos, and its data files' one row group per episode, so
    that an episode reads alone."""
    info = json.loads((dataset / "meta" / "info.json").read_text())
    assert (info["chunks_size"], info["data_files_size_in_mb"], info["video_files_size_in_mb"]) == (1000, 100, 200)
    assert info["video_path"] is None
    episodes = pd.read_parquet(dataset / "meta" / "episodes" / "chunk-000" / "file-000.parquet")
    data = pq.ParquetFile(dataset / "data" / "chunk-000" / "file-000.parquet")
    assert data.num_row_groups == len(episodes) == info["total_episodes"]
    for k, ep in episodes.iterrows():
        assert data.metadata.row_group(k).num_rows == ep.length
        assert (ep["data/chunk_index"], ep["data/file_index"]) == (0, 0)


def test_a_data_file_takes_episodes_until_the_next_would_reach_the_size_limit(run, tmp_path, monkeypatch):
    """LeRobot's rule for data files: a new one before an episode that would take the current one to
    data_files_size_in_mb (an episode never split, one alone over the limit in a file of its own). With the limit
    made a byte, each episode gets a file; the episodes point at their rows."""
    mb = 1024 * 1024
    assert lerobot._data_files([40 * mb, 50 * mb, 20 * mb, 150 * mb, mb]) == [[0, 1], [2], [3], [4]]
    assert lerobot._data_files([50 * mb, 50 * mb - 1, 1]) == [[0, 1], [2]]  # reaching 100 MB starts a file
    monkeypatch.setattr(lerobot, "DATA_FILE_MB", 1 / mb)
    export_lerobot(run[0], tmp_path / "ds")
    episodes = pd.read_parquet(tmp_path / "ds" / "meta" / "episodes" / "chunk-000" / "file-000.parquet")
    assert [(ep["data/chunk_index"], ep["data/file_index"]) for _, ep in episodes.iterrows()] == [(0, 0), (0, 1)]
    for _, ep in episodes.iterrows():
        part = pd.read_parquet(tmp_path / "ds" / "data" / f"chunk-{ep['data/chunk_index']:03d}"
                               / f"file-{ep['data/file_index']:03d}.parquet", columns=["index", "episode_index"])
        assert list(part["index"]) == list(range(ep.dataset_from_index, ep.dataset_to_index))
        assert (part.episode_index == ep.episode_index).all()


def test_export_refuses_a_channel_count_other_than_3_or_1(run, tmp_path):
    with pytest.raises(InputError, match="--channels"):
        export_lerobot(run[0], tmp_path / "ds", channels=2)
    assert not (tmp_path / "ds").exists()


def test_frames_are_the_logged_trial_and_episodes_index_them(run, dataset):
    out, frame = run
    data = pd.read_parquet(dataset / "data" / "chunk-000" / "file-000.parquet", columns=[
        "observation.state", "action", "timestamp", "frame_index", "episode_index", "index", "next.done",
        "next.success"])
    episodes = pd.read_parquet(dataset / "meta" / "episodes" / "chunk-000" / "file-000.parquet")
    assert list(data["index"]) == list(range(len(data)))
    for ep in episodes.itertuples():
        part = data.iloc[ep.dataset_from_index:ep.dataset_to_index]
        assert (part.episode_index == ep.episode_index).all() and len(part) == ep.length
        assert list(part.frame_index) == list(range(ep.length)) and part["next.done"].tolist()[-1]
        np.testing.assert_allclose(np.diff(part.timestamp), 0.01, atol=1e-6)  # the image rate
        row = frame.set_index("trial_id").loc[ep.trial_id]
        assert ep.outcome == row.outcome and part["next.success"].iloc[-1] == bool(row.hit)
        log = read_log(out / "logs" / f"{ep.trial_id}.mcap", ("/arm/state",))["/arm/state"]
        q0 = np.array([*log[0][1]["q"], *log[0][1]["qd"]], np.float32)
        np.testing.assert_array_equal(np.asarray(part["observation.state"].iloc[0]), q0)
    stats = json.loads((dataset / "meta" / "stats.json").read_text())
    assert stats["observation.state"]["count"] == [len(data)]
    state = np.stack(data["observation.state"].to_numpy())
    np.testing.assert_allclose(stats["observation.state"]["mean"], state.mean(axis=0), rtol=1e-5)


def test_cli_lerobot_export_refuses_a_non_empty_folder_and_a_bad_format(run, tmp_path):
    base = [sys.executable, "-c", "from batbot.cli.main import app; app()", "export", str(run[0])]
    env = cli_env()
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "keep.txt").write_text("mine")
    for args, fragment in ((["--format", "lerobot", "--out", str(tmp_path / "full")], "not empty"),
                           (["--format", "rosbag"], "--format")):
        proc = subprocess.run([*base, *args], capture_output=True, text=True, timeout=300, env=env)
        assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1 and fragment in proc.stderr
    assert (tmp_path / "full" / "keep.txt").read_text() == "mine"
