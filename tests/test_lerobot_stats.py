"""The LeRobot export's statistics and success flag (core/experiments/lerobot.py), against numpy over the exported
data file itself: meta/stats.json (whole dataset) and each episode's stats are numpy's min, max, mean, population
std and linear quantiles q01, q10, q50, q90, q99 over the frames with their count; the ball estimate's over its
valid frames only (elsewhere it holds the fill value, 0.0: no NaN anywhere); images per channel over every pixel in
[0, 1], shaped (channels, 1, 1). An episode without a valid estimate has count 0 and figures that LeRobot's
aggregation over episodes passes over. `next.success` is true on the last frame of a batted episode and nowhere
else."""

import base64
import io
import json

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from batbot.core.config import load_config
from batbot.core.experiments import lerobot
from batbot.core.experiments.lerobot import FILL, MASKS, QUANTILE_KEYS, QUANTILES, export_lerobot
from batbot.core.experiments.runs import simulate
from batbot.core.experiments.trial_log import IMAGE_TOPICS, read_log
from batbot.core.throws.aiming import generate_throws

CONFIG = load_config()
VECTORS = ("observation.state", "action", "observation.ball_estimate")
SCALARS = ("observation.ball_estimate_valid", "next.done", "next.success", "timestamp", "frame_index",
           "episode_index", "index", "task_index")
CAMERAS = ("observation.images.camera0", "observation.images.camera1")
STATS = ("min", "max", "mean", "std", *QUANTILE_KEYS)
# what each episode of the edited export is made to be (by trial id order, the export's episode order)
EDITED = ("foul", None, "batted-no-estimates")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """Three logged trials (summary images at 100 Hz, the existing export test's run at its smallest)."""
    out = tmp_path_factory.mktemp("run")
    frame = simulate(CONFIG, generate_throws(CONFIG.throws, CONFIG.ball, 3, seed=9), seed=9, out=out, log="all",
                     image_rate_hz=100.0)
    return out, frame


def load(dataset):
    data = pd.read_parquet(dataset / "data" / "chunk-000" / "file-000.parquet")
    episodes = pd.read_parquet(dataset / "meta" / "episodes" / "chunk-000" / "file-000.parquet")
    stats = json.loads((dataset / "meta" / "stats.json").read_text())
    return data, episodes, stats


@pytest.fixture(scope="module")
def plain(run, tmp_path_factory):
    out = tmp_path_factory.mktemp("plain") / "ds"
    export_lerobot(run[0], out)
    return load(out)


@pytest.fixture(scope="module")
def grey(run, tmp_path_factory):
    """The images as logged, one channel (channels=1)."""
    out = tmp_path_factory.mktemp("grey") / "ds"
    export_lerobot(run[0], out, channels=1)
    return load(out)


SHIFT = 0.005  # s, added to every message time of the edited logs: a log whose first frame is not at 0 s


def pointless(i: int, n: int, message: dict) -> dict:
    """The edited first episode's estimator message i of n: the first half without a point, the next 20 with a
    point missing its y, the rest as logged."""
    if i < n // 2:
        return {**message, "point": None}
    if i < n // 2 + 20:
        return {**message, "point": [message["point"][0], None, message["point"][2]]}
    return message


@pytest.fixture(scope="module")
def edited(run, tmp_path_factory):
    """The same logs read 5 ms later, with their outcomes changed (the first a foul, the third batted), the
    first's estimator messages partly without a point, and the third without any estimator message (its ball
    estimate the fill on every frame), to see the flag and the fill rule on data of a known kind."""
    logs = sorted((run[0] / "logs").glob("*.mcap"))
    original = lerobot.read_log

    def read(path, topics):
        log = {topic: [(t + SHIFT, m) for t, m in messages] for topic, messages in original(path, topics).items()}
        kind = EDITED[logs.index(path)]
        if kind == "foul":
            log["/estimator/hit"] = [(t, pointless(i, len(log["/estimator/hit"]), m))
                                     for i, (t, m) in enumerate(log["/estimator/hit"])]
        if kind is None:
            return log
        t, result = log["/result"][0]
        log["/result"] = [(t, {**result, "outcome": kind.split("-")[0]})]
        if kind.endswith("no-estimates"):
            log.pop("/estimator/hit", None)
        return log

    mp = pytest.MonkeyPatch()
    mp.setattr(lerobot, "read_log", read)
    try:
        out = tmp_path_factory.mktemp("edited") / "ds"
        export_lerobot(run[0], out)
    finally:
        mp.undo()
    return load(out)


def values(data: pd.DataFrame, name: str) -> np.ndarray:
    """A numeric column as (frames, elements) float64, as the file stores it."""
    column = data[name].to_numpy()
    rows = np.stack(column) if name in VECTORS else column[:, None]
    return rows.astype(np.float64)


def counted(data: pd.DataFrame, name: str) -> np.ndarray:
    """A numeric column's rows its stats count: every frame, the ball estimate's valid frames only."""
    v = values(data, name)
    return v[data[MASKS[name]].to_numpy(bool)] if name in MASKS else v


def pixels(data: pd.DataFrame, name: str) -> np.ndarray:
    """An image column decoded from its PNG bytes: (frames, h, w) in [0, 1] (an RGB image's channels checked
    equal, the grey replicated)."""
    cells = np.stack([np.asarray(Image.open(io.BytesIO(cell["bytes"]))) for cell in data[name]]) / 255.0
    if cells.ndim == 4:
        assert cells.shape[-1] == 3 and (cells == cells[..., :1]).all(), name
        cells = cells[..., 0]
    return cells


def numpy_stats(v: np.ndarray) -> dict:
    """Stats per element over the frames (axis 0): numpy's own, population std, linear quantiles."""
    return {"min": v.min(axis=0), "max": v.max(axis=0), "mean": v.mean(axis=0), "std": v.std(axis=0),
            **dict(zip(QUANTILE_KEYS, np.quantile(v, QUANTILES, axis=0), strict=True)), "count": [len(v)]}


def assert_stats(got: dict, want: dict, what: str) -> None:
    """got (a stats.json entry, or an episode's stats/<feature>/* cells) is want, to float64 rounding."""
    assert list(got["count"]) == want["count"], what
    for key in STATS:
        np.testing.assert_allclose(np.asarray(got[key], float), want[key], rtol=1e-9, atol=1e-12,
                                   err_msg=f"{what} {key}")


def nested(cell):
    """A Parquet list cell as pandas reads it (an array of arrays for a nested list) as nested lists."""
    return [nested(x) for x in cell] if isinstance(cell, np.ndarray | list) else cell


def episode_stats(ep: pd.Series, name: str) -> dict:
    """An episode's stats/<name>/* cells as arrays (an image's (channels, 1, 1)); count as a list."""
    got = {k: np.asarray(nested(ep[f"stats/{name}/{k}"]), float) for k in STATS}
    return {**got, "count": [int(c) for c in ep[f"stats/{name}/count"]]}


@pytest.mark.parametrize("which", ["plain", "edited"])
@pytest.mark.parametrize("name", VECTORS + SCALARS)
def test_dataset_stats_are_numpys_over_the_data_file(request, which, name):
    """stats.json's figures of every numeric feature, from the frames in data/ (the ball estimate's valid ones)."""
    data, _, stats = request.getfixturevalue(which)
    assert_stats(stats[name], numpy_stats(counted(data, name)), name)


@pytest.mark.parametrize("which", ["plain", "edited"])
@pytest.mark.parametrize("name", VECTORS + SCALARS)
def test_each_episodes_stats_are_numpys_over_its_rows(request, which, name):
    """The episodes table's stats/<feature>/*: numpy over the episode's rows [from, to) of the data file (an
    episode without any valid estimate: see the next test)."""
    data, episodes, _ = request.getfixturevalue(which)
    assert len(episodes) == 3
    for _, ep in episodes.iterrows():
        part = data.iloc[ep.dataset_from_index:ep.dataset_to_index]
        assert len(part) == ep.length
        if len(counted(part, name)):
            assert_stats(episode_stats(ep, name), numpy_stats(counted(part, name)), f"episode {ep.episode_index}")


def test_the_ball_estimate_is_the_fill_where_not_valid_and_its_stats_count_the_valid_frames(plain, edited):
    """The real run has frames before the first estimate (the fill, not valid): the stats are over the valid
    frames only, with their count. The edited third episode has no estimate at all: the fill on every frame, count
    0, and (finite) figures outside the others' range, which LeRobot's aggregation over episodes passes over: min
    and the lower quantiles the dataset's max, max and the upper quantiles its min, mean the dataset's, std 0; the
    dataset's figures are those of the other episodes' valid frames."""
    data, episodes, stats = plain
    v = values(data, "observation.ball_estimate")
    valid = data["observation.ball_estimate_valid"].to_numpy(bool)
    assert (~valid).any() and valid.any() and (v[~valid] == FILL).all()
    np.testing.assert_allclose(stats["observation.ball_estimate"]["mean"], v[valid].mean(axis=0), rtol=1e-9)
    assert stats["observation.ball_estimate"]["count"] == [valid.sum()] != [len(data)]

    data, episodes, stats = edited
    last = episodes.iloc[-1]
    part = data.iloc[last.dataset_from_index:last.dataset_to_index]
    assert (values(part, "observation.ball_estimate") == FILL).all()
    assert not part["observation.ball_estimate_valid"].any()
    whole = stats["observation.ball_estimate"]
    got = episode_stats(last, "observation.ball_estimate")
    assert list(got["count"]) == [0]
    for key in ("min", "q01", "q10", "q50"):
        np.testing.assert_array_equal(got[key], whole["max"], err_msg=key)
    for key in ("max", "q90", "q99"):
        np.testing.assert_array_equal(got[key], whole["min"], err_msg=key)
    np.testing.assert_array_equal(got["mean"], whole["mean"])
    np.testing.assert_array_equal(got["std"], 0.0)
    assert_stats(whole, numpy_stats(counted(data.iloc[:last.dataset_from_index], "observation.ball_estimate")),
                 "the other episodes'")


def lerobot_aggregate(episodes: list[dict], quantiles: str) -> dict:
    """LeRobot's aggregate_feature_stats (lerobot/datasets/compute_stats.py), as its tools rebuild stats.json from
    the episodes' stats (e.g. after deleting episodes), written anew here: min and max over the episodes, the
    count-weighted mean, the pooled variance; the quantiles count-weighted ("mean", LeRobot 0.4) or as the min (up
    to q50) / max (above) over the episodes ("envelope", LeRobot 0.6)."""
    count = sum(ep["count"][0] for ep in episodes)
    mean = sum(ep["mean"] * ep["count"][0] for ep in episodes) / count
    variance = sum((ep["std"] ** 2 + (ep["mean"] - mean) ** 2) * ep["count"][0] for ep in episodes) / count
    out = {"min": np.min([ep["min"] for ep in episodes], axis=0), "max": np.max([ep["max"] for ep in episodes], axis=0),
           "mean": mean, "std": np.sqrt(variance), "count": [count]}
    for key, q in zip(QUANTILE_KEYS, QUANTILES, strict=True):
        stacked = np.stack([ep[key] for ep in episodes])
        if quantiles == "mean":
            out[key] = sum(ep[key] * ep["count"][0] for ep in episodes) / count
        else:
            out[key] = stacked.min(axis=0) if q <= 0.5 else stacked.max(axis=0)
    return out


@pytest.mark.parametrize("rule", ["mean", "envelope"])
@pytest.mark.parametrize("name", VECTORS + SCALARS + CAMERAS)
def test_lerobots_aggregation_of_the_episodes_stats_passes_over_an_episode_without_values(edited, rule, name):
    """The episodes' stats aggregated as LeRobot does are what they are without the edited third episode (no
    valid estimate): its count-0 figures change nothing; and over all three episodes min, max, mean, std and count
    are stats.json's (the quantiles are LeRobot's approximation, stats.json's exact)."""
    _, episodes, stats = edited
    every = [episode_stats(ep, name) for _, ep in episodes.iterrows()]
    valued = [ep for ep in every if ep["count"][0] > 0]
    assert len(valued) == (2 if name in MASKS else 3)
    together, alone = lerobot_aggregate(every, rule), lerobot_aggregate(valued, rule)
    for key in STATS:
        np.testing.assert_allclose(together[key], alone[key], rtol=1e-12, atol=1e-15, err_msg=key)
    for key in ("min", "max", "mean", "std"):
        np.testing.assert_allclose(together[key], np.asarray(stats[name][key], float), rtol=1e-9, atol=1e-12,
                                   err_msg=key)
    assert together["count"] == stats[name]["count"]


@pytest.mark.parametrize("which", ["plain", "edited", "grey"])
def test_no_value_or_stat_is_nan_and_every_feature_has_stats_per_episode(request, which):
    """No NaN (or infinity) in any float column of the data file, nor in stats.json or the episodes' stats; every
    feature, images included, has stats.json's figures and each episode's stats/<feature>/<stat>."""
    data, episodes, stats = request.getfixturevalue(which)
    for name in VECTORS + ("timestamp",):
        assert np.isfinite(values(data, name)).all(), name
    names = VECTORS + SCALARS + CAMERAS
    assert set(stats) == set(names)
    assert {c for c in episodes.columns if c.startswith("stats/")} == {f"stats/{n}/{k}" for n in names
                                                                      for k in (*STATS, "count")}
    for name in names:
        assert set(stats[name]) == {*STATS, "count"}, name
        assert all(np.isfinite(np.asarray(v, float)).all() for v in stats[name].values()), name
        for _, ep in episodes.iterrows():
            assert all(np.isfinite(v).all() for v in episode_stats(ep, name).values()), (name, ep.episode_index)


@pytest.mark.parametrize(("which", "channels"), [("plain", 3), ("grey", 1)])
@pytest.mark.parametrize("name", CAMERAS)
def test_image_stats_are_per_channel_over_every_pixel_in_0_1(request, which, channels, name):
    """An image feature's stats, in stats.json and per episode: per channel (RGB: the grey's in each of 3;
    grey: 1), shaped (channels, 1, 1), over every pixel of every frame / 255, numpy's quantiles included; the
    count the frames."""
    data, episodes, stats = request.getfixturevalue(which)
    parts = [("dataset", data, stats[name])]
    parts += [(f"episode {ep.episode_index}", data.iloc[ep.dataset_from_index:ep.dataset_to_index],
               episode_stats(ep, name)) for _, ep in episodes.iterrows()]
    for what, part, got in parts:
        p = pixels(part, name).ravel()
        want = numpy_stats(p[:, None])
        assert list(got["count"]) == [len(part)], what
        for key in STATS:
            value = np.asarray(got[key], float)
            assert value.shape == (channels, 1, 1), (what, key)
            np.testing.assert_allclose(value, np.full((channels, 1, 1), want[key][0]), rtol=1e-9, atol=1e-12,
                                       err_msg=f"{what} {key}")
        assert 0.0 <= p.min() < p.max() <= 1.0


@pytest.mark.parametrize("which", ["plain", "edited"])
def test_success_is_true_on_exactly_the_last_frame_of_a_batted_episode(request, which, run):
    """next.success: on the last frame of each episode whose outcome is batted, false on every other frame;
    next.done on the last frame of every episode."""
    data, episodes, _ = request.getfixturevalue(which)
    outcomes = dict(zip(run[1].trial_id, run[1].outcome, strict=True))
    success, done = data["next.success"].to_numpy(), data["next.done"].to_numpy()
    expected_success, expected_done = np.zeros(len(data), bool), np.zeros(len(data), bool)
    for k, ep in enumerate(episodes.itertuples()):
        outcome = outcomes[ep.trial_id] if which == "plain" or EDITED[k] is None else EDITED[k].split("-")[0]
        assert ep.outcome == outcome
        expected_done[ep.dataset_to_index - 1] = True
        expected_success[ep.dataset_to_index - 1] = outcome == "batted"
    np.testing.assert_array_equal(done, expected_done)
    np.testing.assert_array_equal(success, expected_success)
    if which == "edited":  # one batted episode kept as it was, one batted made, one foul: two flags
        assert success.sum() == 2 and not success[episodes.iloc[0].dataset_to_index - 1]


def episode_log(run, trial_id: str):
    """An episode's MCAP read here: its ticks (ms) that carry both cameras' images, in order, the states,
    commands and camera messages by ms, and the estimator messages in time order."""
    log = read_log(run[0] / "logs" / f"{trial_id}.mcap", ("/arm/state", "/planner/command", "/estimator/hit",
                                                          *IMAGE_TOPICS))
    states = {_ms(t): m for t, m in log["/arm/state"]}
    cams = [{_ms(t): m for t, m in log[topic]} for topic in IMAGE_TOPICS]
    ticks = sorted(set(states) & set(cams[0]) & set(cams[1]))
    commands = {_ms(t): m["q_d"] for t, m in log["/planner/command"]}
    estimates = sorted((_ms(t), m) for t, m in log["/estimator/hit"])
    return ticks, states, commands, cams, estimates


def _ms(t: float) -> int:
    return int(round(t * 1000))


def estimate_row(message) -> np.ndarray:
    """[x, y, z, time_to_hit] of an estimator message, the fill when it has no whole point."""
    if message is None or message["point"] is None or None in message["point"]:
        return np.full(4, FILL, np.float32)
    return np.float32([*message["point"], message["time_to_hit"]])


def test_frames_are_the_logged_ticks_with_both_images(plain, run):
    """Each episode's rows, against its MCAP: one per tick (ms) with both cameras' images, in order; timestamp
    from the first of them (s); the arm's q, qd; the commanded q_d (the measured q where no command was logged);
    the estimate of the estimator's message at the tick (the fill and not valid before its first message); each
    camera's pixels as logged."""
    data, episodes, _ = plain
    for _, ep in episodes.iterrows():
        part = data.iloc[ep.dataset_from_index:ep.dataset_to_index]
        ticks, states, commands, cams, estimates = episode_log(run, ep.trial_id)
        assert len(ticks) == len(part)
        np.testing.assert_allclose(part.timestamp, (np.array(ticks) - ticks[0]) / 1000.0, atol=1e-6)
        at = dict(estimates)
        first = estimates[0][0]
        for k, tick in enumerate(ticks):
            row = part.iloc[k]
            s = states[tick]
            np.testing.assert_array_equal(row["observation.state"], np.float32([*s["q"], *s["qd"]]))
            np.testing.assert_array_equal(row["action"], np.float32(commands.get(tick, s["q"])))
            if tick < first:
                assert (row["observation.ball_estimate"] == FILL).all() and not row["observation.ball_estimate_valid"]
            elif tick in at:
                np.testing.assert_array_equal(row["observation.ball_estimate"], estimate_row(at[tick]))
                message = at[tick]
                whole = message["point"] is not None and None not in message["point"]
                assert row["observation.ball_estimate_valid"] == whole
        for i in range(2):
            logged = np.frombuffer(base64.b64decode(cams[i][ticks[-1]]["data"]), np.uint8).reshape(128, 128)
            exported = pixels(part.iloc[[-1]], f"observation.images.camera{i}")[0] * 255.0  # RGB: the grey in each
            np.testing.assert_array_equal(exported, logged)


def test_a_frame_carries_the_latest_estimate_at_or_before_it(plain, run):
    """The estimate in force at a frame is the estimator's latest message at or before its tick (the module's
    'held between estimator messages'). With images at 100 Hz the frames are every 10 ms, the messages every
    1 ms until the estimator stops (e.g. at 374 ms): the frame at 380 ms must carry the 374 ms estimate."""
    data, episodes, _ = plain
    for _, ep in episodes.iterrows():
        part = data.iloc[ep.dataset_from_index:ep.dataset_to_index]
        ticks, _, _, _, estimates = episode_log(run, ep.trial_id)
        for k, tick in enumerate(ticks):
            before = [m for t, m in estimates if t <= tick]
            want = estimate_row(before[-1] if before else None)
            np.testing.assert_array_equal(part.iloc[k]["observation.ball_estimate"], want, err_msg=f"{tick} ms")


def test_frame_times_start_at_zero_whenever_the_log_starts(edited):
    """The edited logs start 5 ms late: each episode's timestamps still run 0, 0.01, 0.02 ... s."""
    data, episodes, _ = edited
    for _, ep in episodes.iterrows():
        stamps = data.timestamp.iloc[ep.dataset_from_index:ep.dataset_to_index].to_numpy()
        np.testing.assert_allclose(stamps, 0.01 * np.arange(ep.length), atol=1e-6)


def test_an_estimate_without_a_whole_point_is_the_fill_and_not_valid(edited, run):
    """The edited first episode: frames whose estimator message has no point, or a point with a missing
    coordinate, are the fill and not valid; the frames of the later, whole messages are valid and as logged."""
    data, episodes, _ = edited
    ep = episodes.iloc[0]
    part = data.iloc[ep.dataset_from_index:ep.dataset_to_index]
    ticks, _, _, _, estimates = episode_log(run, ep.trial_id)
    index = {t: i for i, (t, _) in enumerate(estimates)}
    seen = set()
    for k, tick in enumerate(ticks):
        if tick not in index:
            continue
        i, row = index[tick], part.iloc[k]
        kind = "none" if i < len(estimates) // 2 else "partial" if i < len(estimates) // 2 + 20 else "whole"
        seen.add(kind)
        if kind == "whole":
            assert row["observation.ball_estimate_valid"]
            np.testing.assert_array_equal(row["observation.ball_estimate"], estimate_row(estimates[i][1]))
        else:
            assert not row["observation.ball_estimate_valid"] and (row["observation.ball_estimate"] == FILL).all()
    assert seen == {"none", "partial", "whole"}
