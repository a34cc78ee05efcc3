"""The LeRobot export read by LeRobot itself, only where `lerobot` is installed (it pulls in torch, so it is no
dependency of batbot; the whole module skips without it): `LeRobotDataset` loads it with RGB images and the
quantile stats, a DataLoader batch of it goes through LeRobot's QUANTILES normalisation (pi0.5's mode for state and
action) finite, and LeRobot's `delete_episodes` keeps every feature's stats, the cameras' included, and rebuilds
stats.json from the episodes' stats as numpy computes them over the frames kept; and each episode's stats are
what LeRobot's own compute_stats makes of its frames."""

import io
import json

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from PIL import Image

pytest.importorskip("lerobot")
torch = pytest.importorskip("torch")

from lerobot.configs.types import FeatureType, NormalizationMode, PolicyFeature  # noqa: E402
from lerobot.datasets.compute_stats import get_feature_stats  # noqa: E402
from lerobot.datasets.dataset_tools import delete_episodes  # noqa: E402
from lerobot.datasets.lerobot_dataset import LeRobotDataset  # noqa: E402
from lerobot.processor import NormalizerProcessorStep, TransitionKey, create_transition  # noqa: E402

from batbot.core.config import load_config  # noqa: E402
from batbot.core.experiments import lerobot as export  # noqa: E402
from batbot.core.experiments.lerobot import MASKS, QUANTILE_KEYS, QUANTILES, export_lerobot  # noqa: E402
from batbot.core.experiments.runs import simulate  # noqa: E402
from batbot.core.throws.aiming import generate_throws  # noqa: E402

CONFIG = load_config()
CAMERAS = ("observation.images.camera0", "observation.images.camera1")
REPO_ID = "local/batbot"  # LeRobot wants one; with `root` nothing is fetched


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """Three trials with images at 100 Hz, the last exported as if its estimator had never reported (no valid
    ball estimate in the episode: count-0 stats that LeRobot's aggregation has to pass over)."""
    run = tmp_path_factory.mktemp("run")
    simulate(CONFIG, generate_throws(CONFIG.throws, CONFIG.ball, 3, seed=9), seed=9, out=run, log="all",
             image_rate_hz=100.0)
    last = sorted((run / "logs").glob("*.mcap"))[-1]
    original = export.read_log

    def read(path, topics):
        log = original(path, topics)
        if path == last:
            log.pop("/estimator/hit", None)
        return log

    mp = pytest.MonkeyPatch()
    mp.setattr(export, "read_log", read)
    try:
        out = tmp_path_factory.mktemp("lerobot") / "ds"
        export_lerobot(run, out)
    finally:
        mp.undo()
    return out


def frames(root) -> pd.DataFrame:
    return pd.read_parquet(root / "data" / "chunk-000" / "file-000.parquet")


def test_lerobot_dataset_loads_rgb_frames_quantile_stats_and_delta_timestamps(dataset):
    """Every frame; images (3, 128, 128) float in [0, 1] with equal channels; stats with LeRobot's quantiles for
    every feature, an image's shaped (3, 1, 1); an action chunk by delta_timestamps."""
    info = json.loads((dataset / "meta" / "info.json").read_text())
    ds = LeRobotDataset(REPO_ID, root=dataset)
    assert len(ds) == info["total_frames"] and ds.num_episodes == info["total_episodes"] == 3
    item = ds[len(ds) // 2]
    for name in CAMERAS:
        image = item[name]
        assert image.shape == (3, 128, 128) and image.dtype == torch.float32, name
        assert 0.0 <= image.min() <= image.max() <= 1.0 and torch.equal(image[0], image[2]), name
    assert item["observation.state"].shape == (8,) and item["observation.ball_estimate"].shape == (4,)
    for name in info["features"]:
        stats = ds.meta.stats[name]
        assert {"min", "max", "mean", "std", "count", *QUANTILE_KEYS} <= set(stats), name
        if name in CAMERAS:
            assert all(np.shape(stats[k]) == (3, 1, 1) for k in ("min", "max", "mean", "std", *QUANTILE_KEYS))
    chunked = LeRobotDataset(REPO_ID, root=dataset, delta_timestamps={"action": [0.0, 0.01, 0.02]})
    assert chunked[0]["action"].shape == (3, 4)


def decoded(cells: pd.Series) -> np.ndarray:
    """An image column's PNG cells as (frames, h, w, channels) uint8."""
    return np.stack([np.asarray(Image.open(io.BytesIO(c["bytes"]))) for c in cells])


def test_each_episodes_stats_are_lerobots_compute_stats_over_its_frames(dataset):
    """Each episode's stats/<feature>/* against LeRobot's own get_feature_stats over the same frames, laid out as
    its compute_episode_stats lays them out (numeric: per element; images: (N, C, H, W) reduced over (0, 2, 3),
    / 255, (C, 1, 1)). The quantiles are estimates of one another: ours numpy's linear one (between the sorted
    values k and k + 1, k = floor((n - 1) q)), LeRobot's from a 5000-bin histogram at the count q n, so LeRobot's
    lies among the sorted values k - 1 .. k + 2, give or take two bins. The ball estimate over its valid frames (an
    episode without any: LeRobot has no stats of nothing, and is skipped)."""
    info = json.loads((dataset / "meta" / "info.json").read_text())
    data = frames(dataset)
    for ep in pq.read_table(dataset / "meta" / "episodes" / "chunk-000" / "file-000.parquet").to_pylist():
        part = data.iloc[ep["dataset_from_index"]:ep["dataset_to_index"]]
        for name, feature in info["features"].items():
            if feature["dtype"] == "image":
                # as float: LeRobot 0.4's stats overflow uint8 squares (fixed in 0.6, lerobot#3697)
                array = decoded(part[name]).transpose(0, 3, 1, 2).astype(np.float64)
                theirs = get_feature_stats(array, axis=(0, 2, 3), keepdims=True)
                theirs = {k: v if k == "count" else np.squeeze(v / 255.0, axis=0) for k, v in theirs.items()}
                array = array.transpose(0, 2, 3, 1).reshape(-1, array.shape[1]) / 255.0  # (pixels, channels)
            else:
                column = part[name].to_numpy()
                array = np.stack(column) if feature["shape"] != [1] else column.astype(np.float64)
                if name in MASKS:
                    array = array[part[MASKS[name]].to_numpy(bool)]
                    if not len(array):
                        continue
                array = array.astype(np.float64).reshape(len(array), -1)
                theirs = get_feature_stats(array, axis=0, keepdims=False)
            ours = {k: np.asarray(ep[f"stats/{name}/{k}"], np.float64) for k in theirs}
            what = f"episode {ep['episode_index']} {name}"
            assert list(ours["count"]) == list(theirs["count"]), what
            for key in ("min", "max", "mean", "std"):
                assert ours[key].shape == np.shape(theirs[key]), (what, key)
                np.testing.assert_allclose(ours[key], theirs[key], rtol=1e-6, atol=1e-9, err_msg=f"{what} {key}")
            ordered, n = np.sort(array, axis=0), len(array)
            slack = 2 * (ordered[-1] - ordered[0]) / 5000 + 1e-9
            for key, q in zip(QUANTILE_KEYS, QUANTILES, strict=True):
                assert ours[key].shape == np.shape(theirs[key]), (what, key)
                k = int(np.floor((n - 1) * q))
                mine, lerobots = ours[key].reshape(-1), np.asarray(theirs[key]).reshape(-1)
                assert (ordered[k] <= mine + 1e-12).all() and (mine <= ordered[min(k + 1, n - 1)] + 1e-12).all()
                assert (ordered[max(k - 1, 0)] - slack <= lerobots).all(), (what, key)
                assert (lerobots <= ordered[min(k + 2, n - 1)] + slack).all(), (what, key)


def test_a_dataloader_batch_normalises_with_quantiles(dataset):
    """A batch of the DataLoader through LeRobot's NormalizerProcessorStep in QUANTILES mode (state and action, as
    pi0.5; the images too): finite (no NaN reaches it), and each value 2 (x - q01) / (q99 - q01) - 1 by
    stats.json's figures where the spread is not 0."""
    ds = LeRobotDataset(REPO_ID, root=dataset)
    batch = next(iter(torch.utils.data.DataLoader(ds, batch_size=16, shuffle=True,
                                                  generator=torch.Generator().manual_seed(0))))
    shapes = {"observation.state": (FeatureType.STATE, (8,)), "observation.ball_estimate": (FeatureType.STATE, (4,)),
              "action": (FeatureType.ACTION, (4,)), **{c: (FeatureType.VISUAL, (3, 128, 128)) for c in CAMERAS}}
    step = NormalizerProcessorStep(
        features={k: PolicyFeature(type=t, shape=s) for k, (t, s) in shapes.items()},
        norm_map={t: NormalizationMode.QUANTILES for t in (FeatureType.STATE, FeatureType.ACTION,
                                                           FeatureType.VISUAL)},
        stats=ds.meta.stats)
    observation = {k: batch[k] for k in shapes if k != "action"}
    out = step(create_transition(observation=observation, action=batch["action"]))
    normalised = {**out[TransitionKey.OBSERVATION], "action": out[TransitionKey.ACTION]}
    stats = json.loads((dataset / "meta" / "stats.json").read_text())
    for name in shapes:
        got, x = normalised[name].numpy(), batch[name].numpy()
        assert np.isfinite(x).all() and np.isfinite(got).all(), name
        q01, q99 = (np.asarray(stats[name][k], np.float32) for k in ("q01", "q99"))
        spread = q99 - q01
        want = 2.0 * (x - q01) / np.where(spread == 0, 1.0, spread) - 1.0
        # where the spread is 0 (the estimate's x, the hitting plane) LeRobot divides by its eps instead
        np.testing.assert_allclose(np.where(spread == 0, want, got), want, rtol=1e-4, atol=1e-4, err_msg=name)


def test_delete_episodes_keeps_every_features_stats_and_rebuilds_them_as_numpy_would(dataset, tmp_path):
    """LeRobot's delete_episodes (what `lerobot-edit-dataset --operation.type delete_episodes` runs) of the first
    episode: the new stats.json has every feature, the cameras' shaped (3, 1, 1) with the kept frames' count, and
    min, max, mean, std are numpy's over the frames kept (the ball estimate's valid ones: the kept episode without
    any passes over)."""
    ds = LeRobotDataset(REPO_ID, root=dataset)
    new = delete_episodes(ds, [0], output_dir=tmp_path / "kept", repo_id="local/kept")
    assert new.num_episodes == 2
    before, after = frames(dataset), frames(tmp_path / "kept")
    kept = before[before.episode_index > 0]
    assert len(after) == len(kept) == new.meta.total_frames
    stats = json.loads((tmp_path / "kept" / "meta" / "stats.json").read_text())
    assert set(stats) == set(json.loads((dataset / "meta" / "info.json").read_text())["features"])
    for name in CAMERAS:
        grey = decoded(kept[name])[..., 0] / 255.0
        assert stats[name]["count"] == [len(kept)], name
        for key, want in (("min", grey.min()), ("max", grey.max()), ("mean", grey.mean()), ("std", grey.std())):
            np.testing.assert_allclose(stats[name][key], np.full((3, 1, 1), want), rtol=1e-7, err_msg=f"{name} {key}")
    valid = kept["observation.ball_estimate_valid"].to_numpy(bool)
    estimate = np.stack(kept["observation.ball_estimate"].to_numpy())[valid].astype(np.float64)
    assert 0 < valid.sum() < len(kept) and stats["observation.ball_estimate"]["count"] == [valid.sum()]
    for key, want in (("min", estimate.min(axis=0)), ("max", estimate.max(axis=0)),
                      ("mean", estimate.mean(axis=0)), ("std", estimate.std(axis=0))):
        np.testing.assert_allclose(stats["observation.ball_estimate"][key], want, rtol=1e-6, atol=1e-9, err_msg=key)
    state = np.stack(kept["observation.state"].to_numpy()).astype(np.float64)
    np.testing.assert_allclose(stats["observation.state"]["mean"], state.mean(axis=0), rtol=1e-6, atol=1e-9)
