"""A run's MCAP logs as a LeRobot v3.0 dataset (`batbot export --format lerobot`), written with pyarrow.

One episode per trial. Frames are the logged ticks: every tick of the arm's state (1 kHz for `--log all`, 100 Hz
for summary logs), or, with the cameras' images, the ticks that carry both images (the log's image rate).

Layout (LeRobot's v3.0, with its writer's defaults):
- meta/info.json                                  fps, path templates, file size limits and the typed features
- meta/stats.json                                 min, max, mean, std, q01, q10, q50, q90, q99 and count of every
                                                  feature over the whole dataset
- meta/tasks.parquet                              the one task, by task_index
- meta/episodes/chunk-000/file-000.parquet        per episode: length, its rows' range and data file, the trial and
                                                  its outcome, and its own stats (stats/<feature>/<stat>)
- data/chunk-000/file-000.parquet                 the frames, one row group per episode; a new file before one
                                                  would reach 100 MB (an episode is never split), a new chunk every
                                                  1000 files

Features: observation.state (q1..q4 rad, qd1..qd4 rad/s, measured), action (q_d1..q_d4 rad, the commanded joints),
observation.ball_estimate (the estimator's hitting point x, y, z m and time to hit s) with
observation.ball_estimate_valid (false before the first estimate and while the estimate has no whole point: there
the estimate holds FILL, 0.0, so that no float feature has a NaN), observation.images.camera0/camera1 (128 x 128
PNG, when kept: the mono8 camera's grey replicated to RGB, as LeRobot's writer and vision policies take images, or
grey with channels=1), next.done (the episode's last frame), next.success (the last frame of a batted ball), and
LeRobot's timestamp, frame_index, episode_index, index, task_index. The outcome is in the episodes' metadata.

Stats are LeRobot's (`lerobot/datasets/compute_stats.py`), computed exactly: per element over the frames, std the
population's, quantiles numpy's linear ones; an image's per channel over every pixel of every frame in [0, 1],
shaped (channels, 1, 1). The ball estimate's are over its valid frames only, with their count.
"""

from __future__ import annotations

import base64
import bisect
import io
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from ..atomic import write_atomic, write_text
from ..errors import InputError
from .outcome import Outcome
from .trial_log import IMAGE_TOPICS, read_log

CODEBASE_VERSION = "v3.0"
# LeRobot's writer defaults (lerobot/datasets/utils.py): files per chunk folder, and the size a data / video file
# grows to before the next is started
CHUNK_SIZE = 1000
DATA_FILE_MB = 100
VIDEO_FILE_MB = 200
QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)  # LeRobot's DEFAULT_QUANTILES, stats q01 ... q99
QUANTILE_KEYS = tuple(f"q{round(q * 100):02d}" for q in QUANTILES)
FILL = 0.0  # the ball estimate's elements on a frame where it is not valid
TASK = "bat the thrown ball back toward the pitcher"
JOINTS = ("q1", "q2", "q3", "q4")
STATE_NAMES = [*JOINTS, *(f"qd{j + 1}" for j in range(4))]
ACTION_NAMES = [f"q_d{j + 1}" for j in range(4)]
ESTIMATE_NAMES = ["x", "y", "z", "time_to_hit"]
LOG_TOPICS = ("/arm/state", "/planner/command", "/estimator/hit", "/result")
# a feature whose stats count only the frames where another (bool) feature is true
MASKS = {"observation.ball_estimate": "observation.ball_estimate_valid"}
NUMPY = {"float32": np.float32, "int64": np.int64, "bool": np.bool_}


def features(image_size: int | None, channels: int = 3) -> dict:
    """info.json's features: dtype, shape and names of each column."""
    out = {
        "observation.state": {"dtype": "float32", "shape": [8], "names": STATE_NAMES},
        "action": {"dtype": "float32", "shape": [4], "names": ACTION_NAMES},
        "observation.ball_estimate": {"dtype": "float32", "shape": [4], "names": ESTIMATE_NAMES},
        "observation.ball_estimate_valid": {"dtype": "bool", "shape": [1], "names": None},
    }
    if image_size is not None:
        for i in range(len(IMAGE_TOPICS)):
            out[f"observation.images.camera{i}"] = {"dtype": "image", "shape": [image_size, image_size, channels],
                                                    "names": ["height", "width", "channel"]}
    out |= {"next.done": {"dtype": "bool", "shape": [1], "names": None},
            "next.success": {"dtype": "bool", "shape": [1], "names": None},
            "timestamp": {"dtype": "float32", "shape": [1], "names": None}}
    for name in ("frame_index", "episode_index", "index", "task_index"):
        out[name] = {"dtype": "int64", "shape": [1], "names": None}
    return out


def _arrow_type(feature: dict) -> pa.DataType:
    if feature["dtype"] == "image":
        return pa.struct([("bytes", pa.binary()), ("path", pa.string())])
    scalar = {"float32": pa.float32(), "int64": pa.int64(), "bool": pa.bool_()}[feature["dtype"]]
    return scalar if feature["shape"] == [1] else pa.list_(scalar, feature["shape"][0])


def _hf_features(feats: dict) -> dict:
    """The Hugging Face `datasets` feature types of the columns (kept in the Parquet schema's metadata, as
    `datasets` writes them), so that images load as images and vectors with their length."""
    out = {}
    for name, f in feats.items():
        if f["dtype"] == "image":
            out[name] = {"_type": "Image"}
        elif f["shape"] == [1]:
            out[name] = {"dtype": f["dtype"], "_type": "Value"}
        else:
            out[name] = {"feature": {"dtype": f["dtype"], "_type": "Value"}, "length": f["shape"][0], "_type": "List"}
    return out


def _pixels(data_b64: str, size: int) -> np.ndarray:
    """A logged mono8 image (its RawImage data, base64 in read_log's mapping) as (size, size) uint8."""
    return np.frombuffer(base64.b64decode(data_b64), np.uint8).reshape(size, size)


def _png(grey: np.ndarray, channels: int) -> dict:
    """One image cell as `datasets` stores an Image: PNG bytes (grey, or RGB with the grey in every channel), no
    path."""
    from PIL import Image

    image = Image.fromarray(grey)
    buffer = io.BytesIO()
    (image.convert("RGB") if channels == 3 else image).save(buffer, format="PNG")
    return {"bytes": buffer.getvalue(), "path": None}


def _ms(t: float) -> int:
    return int(round(t * 1000))


def _in_time_order(stamped: list[tuple[int, dict]]) -> tuple[list[int], list[dict]]:
    """(times, messages) of (time, message) pairs sorted by time, the later of two at the same time kept last."""
    stamped = sorted(stamped, key=lambda pair: pair[0])
    return [t for t, _ in stamped], [m for _, m in stamped]


def episode_frames(path: Path, with_images: bool, image_size: int) -> tuple[dict, str, str, float]:
    """One trial's frames as columns (without LeRobot's index columns; an image column is (frames, h, w) uint8
    grey), its trial id, outcome and fps."""
    log = read_log(path, (*LOG_TOPICS, *(IMAGE_TOPICS if with_images else ())))
    states = log.get("/arm/state", [])
    if len(states) < 2 or not log.get("/result"):
        raise InputError("RUN_DIR", f"{str(path)!r} has fewer than two arm states or no result: not a whole trial log")
    commands = {_ms(t): m["q_d"] for t, m in log.get("/planner/command", [])}
    estimate_ms, estimate_msgs = _in_time_order([(_ms(t), m) for t, m in log.get("/estimator/hit", [])])
    images = [{_ms(t): m for t, m in log.get(topic, [])} for topic in IMAGE_TOPICS] if with_images else []
    ticks = [(_ms(t), m) for t, m in states]
    if with_images:
        ticks = [(ms, m) for ms, m in ticks if all(ms in camera for camera in images)]
        if len(ticks) < 2:
            raise InputError("RUN_DIR", f"{str(path)!r} has no camera images: simulate with --image-rate above 0, or "
                                        "export with --no-images")
    step_ms = ticks[1][0] - ticks[0][0]
    columns: dict[str, list] = {k: [] for k in ("observation.state", "action", "observation.ball_estimate",
                                                "observation.ball_estimate_valid", "timestamp")}
    for ms, state in ticks:
        columns["observation.state"].append([*state["q"], *state["qd"]])
        columns["action"].append(commands.get(ms, state["q"]))
        # the estimate in force at this frame: the latest at or before it (frames may be further apart than messages)
        k = bisect.bisect_right(estimate_ms, ms)
        last = estimate_msgs[k - 1] if k else None
        valid = last is not None and last["point"] is not None and None not in last["point"]
        columns["observation.ball_estimate"].append([*last["point"], last["time_to_hit"]] if valid else [FILL] * 4)
        columns["observation.ball_estimate_valid"].append(bool(valid))
        columns["timestamp"].append((ms - ticks[0][0]) / 1000.0)
    for name in ("observation.state", "action", "observation.ball_estimate"):
        # the log writes a NaN as null: a trial that diverged would put NaN into training batches unannounced
        if not np.isfinite(np.asarray(columns[name], np.float64)).all():
            raise InputError("RUN_DIR", f"{str(path)!r} has non-finite or missing values in {name}")
    for i, camera in enumerate(images):
        columns[f"observation.images.camera{i}"] = np.stack([_pixels(camera[ms]["data"], image_size)
                                                             for ms, _ in ticks])
    result = log["/result"][0][1]
    n = len(ticks)
    columns["next.done"] = [k == n - 1 for k in range(n)]
    columns["next.success"] = [k == n - 1 and result.get("outcome") == str(Outcome.BATTED) for k in range(n)]
    return columns, str(result["trial_id"]), str(result.get("outcome")), 1000.0 / step_ms


@dataclass(frozen=True)
class _Values:
    """One feature's values over some frames, as its stats need them. A numeric feature: the counted frames'
    elements, (frames, elements) in the stored dtype (a masked feature: its valid frames only). An image: the
    number of pixels at each grey level 0..255 over every frame, which gives its stats exactly and adds across
    episodes, so the dataset's image stats keep no pixels."""

    frames: int
    data: np.ndarray
    channels: int = 0  # an image's (its grey's stats stand for each channel); 0: a numeric feature

    @classmethod
    def of(cls, column, feature: dict, valid=None) -> _Values:
        """Of one episode's column (an image column as (frames, h, w) grey); only the frames where `valid`."""
        if feature["dtype"] == "image":
            grey = np.asarray(column, np.uint8)
            return cls(len(grey), np.bincount(grey.ravel(), minlength=256), feature["shape"][-1])
        v = np.asarray(column, dtype=NUMPY[feature["dtype"]])  # the values as the data file stores them
        v = v.reshape(len(v), -1)
        if valid is not None:
            v = v[np.asarray(valid, bool)]
        return cls(len(v), v)

    @classmethod
    def joined(cls, parts: list[_Values]) -> _Values:
        """Of several episodes together."""
        frames = sum(p.frames for p in parts)
        if parts[0].channels:
            return cls(frames, sum(p.data for p in parts), parts[0].channels)
        return cls(frames, np.concatenate([p.data for p in parts]))

    def figures(self) -> dict[str, np.ndarray] | None:
        """min, max, mean, std, q01..q99 per element (an image: one grey value, in [0, 1]); None without values."""
        if self.frames == 0:
            return None
        if not self.channels:
            v = self.data.astype(np.float64)
            return {"min": v.min(axis=0), "max": v.max(axis=0), "mean": v.mean(axis=0), "std": v.std(axis=0),
                    **dict(zip(QUANTILE_KEYS, np.quantile(v, QUANTILES, axis=0), strict=True))}
        levels, n, running = np.arange(256) / 255.0, self.data.sum(), np.cumsum(self.data)
        mean = self.data @ levels / n
        # numpy's linear quantile q interpolates between the sorted pixels k and k + 1 around (n - 1) q; the k-th
        # (from 0) is at the first level whose running count exceeds k
        at = (n - 1) * np.asarray(QUANTILES)
        low = np.floor(at).astype(np.int64)
        a = levels[np.searchsorted(running, low, side="right")]
        b = levels[np.searchsorted(running, np.minimum(low + 1, n - 1), side="right")]
        seen = np.flatnonzero(self.data)
        return {"min": levels[seen[0]], "max": levels[seen[-1]], "mean": mean,
                "std": np.sqrt(self.data @ (levels - mean) ** 2 / n),
                **dict(zip(QUANTILE_KEYS, a + (b - a) * (at - low), strict=True))}

    def stats(self, figures: dict[str, np.ndarray]) -> dict:
        """`figures` in stats.json's layout, with this count: lists per element, an image's (channels, 1, 1)."""

        def laid_out(v) -> np.ndarray:
            return np.full((self.channels, 1, 1), float(v)) if self.channels else np.atleast_1d(np.float64(v))

        return {**{k: laid_out(v).tolist() for k, v in figures.items()}, "count": [self.frames]}


def _none(elements: int) -> dict[str, np.ndarray]:
    """The figures of a feature that has no value in the whole dataset (the ball estimate of a run without any):
    FILL with a spread of 0, finite, so that a policy's normalisation maps its FILL frames to a constant, not NaN."""
    return {k: np.full(elements, 0.0 if k == "std" else FILL) for k in ("min", "max", "mean", "std", *QUANTILE_KEYS)}


def _placeholder(whole: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The figures of an episode in which a masked feature is never valid (count 0), chosen to leave LeRobot's
    aggregation of the episodes' stats as it is when one of its tools rebuilds stats.json (e.g. after deleting
    episodes): the count of 0 weighs mean, std and (LeRobot 0.4) the count-weighted quantiles out; min and the lower
    quantiles are the dataset's max, max and the upper quantiles its min, which a min / max over episodes (LeRobot's
    rule for min and max, and 0.6's for the quantiles) passes over."""
    high, low = whole["max"], whole["min"]
    return {"min": high, "max": low, "mean": whole["mean"], "std": np.zeros_like(whole["std"]),
            **{k: high if q <= 0.5 else low for k, q in zip(QUANTILE_KEYS, QUANTILES, strict=True)}}


def _data_files(sizes: list[int]) -> list[list[int]]:
    """The episodes (by index) of each data file, by LeRobot's rule: in order, a new file before an episode that
    would take the current one to DATA_FILE_MB (by its in-memory size, which the PNG bytes dominate; an episode is
    never split)."""
    files: list[list[int]] = []
    size = 0
    for e, nbytes in enumerate(sizes):
        if not files or size + nbytes >= DATA_FILE_MB * 1024 * 1024:
            files.append([])
            size = 0
        files[-1].append(e)
        size += nbytes
    return files


def export_lerobot(run_dir: Path, out: Path, with_images: bool = True, image_size: int = 128,
                   channels: int = 3) -> tuple[Path, int]:
    """Every MCAP under run_dir/logs as a LeRobot v3.0 dataset in `out` (a new or empty folder); (out, episodes).
    channels: the images' 3 (RGB, the grey in each: LeRobot's writer takes no other 8-bit images, and its stats
    code and vision policies read RGB) or 1 (grey, as logged; LeRobot 0.4's dataset tools reject it)."""
    if channels not in (1, 3):
        raise InputError("--channels", f"{channels} is not allowed; use 3 (RGB) or 1 (grey)")
    logs = sorted((Path(run_dir) / "logs").glob("*.mcap"))
    if not logs:
        raise InputError("RUN_DIR", f"{str(run_dir)!r} has no logs/*.mcap (run it with --log all or failures)")
    if out.exists() and any(out.iterdir()):
        raise InputError("--out", f"{str(out)!r} is not empty: a LeRobot dataset needs a new or empty folder")
    feats = features(image_size if with_images else None, channels)
    episodes, tables, fps_seen, start = [], [], set(), 0
    for e, path in enumerate(logs):
        columns, trial, outcome, fps = episode_frames(path, with_images, image_size)
        n = len(columns["timestamp"])
        columns |= {"frame_index": list(range(n)), "episode_index": [e] * n, "index": list(range(start, start + n)),
                    "task_index": [0] * n}
        fps_seen.add(fps)
        values = {k: _Values.of(columns[k], f, columns[MASKS[k]] if k in MASKS else None) for k, f in feats.items()}
        cells = {k: [_png(img, channels) for img in columns[k]] if f["dtype"] == "image" else columns[k]
                 for k, f in feats.items()}
        tables.append(pa.table({k: pa.array(cells[k], type=_arrow_type(f)) for k, f in feats.items()}))
        episodes.append({"episode_index": e, "tasks": [TASK], "length": n, "data/chunk_index": 0,
                         "data/file_index": 0, "dataset_from_index": start, "dataset_to_index": start + n,
                         "meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0, "trial_id": trial,
                         "outcome": outcome, "_values": values})  # its data file is set once all are sized
        start += n
    if len(fps_seen) != 1:
        raise InputError("RUN_DIR", f"the logs in {str(run_dir)!r} have different frame rates ({sorted(fps_seen)} Hz): "
                                    "export runs logged alike")
    fps = fps_seen.pop()
    fps = int(fps) if float(fps).is_integer() else fps  # LeRobot reads an integer frame rate
    schema = tables[0].schema.with_metadata(
        {b"huggingface": json.dumps({"info": {"features": _hf_features(feats)}}).encode()})
    for k, members in enumerate(_data_files([t.nbytes for t in tables])):
        chunk, file = divmod(k, CHUNK_SIZE)
        for e in members:
            episodes[e] |= {"data/chunk_index": chunk, "data/file_index": file}
        write_atomic(out / "data" / f"chunk-{chunk:03d}" / f"file-{file:03d}.parquet",
                     lambda tmp, members=members: _write_row_groups(tmp, schema, [tables[e] for e in members]))
    _write_meta(out, feats, episodes, sum(len(t) for t in tables), fps)
    return out, len(episodes)


def _write_row_groups(path: Path, schema: pa.Schema, tables: list[pa.Table]) -> None:
    """One Parquet file of these episodes, each its own row group (as LeRobot writes them: an episode reads
    alone)."""
    with pq.ParquetWriter(path, schema) as writer:
        for table in tables:
            writer.write_table(table)


def _write_meta(out: Path, feats: dict, episodes: list[dict], total: int, fps: float) -> None:
    """info.json, stats.json (over the whole dataset), tasks and the episodes table with each one's stats."""
    whole = {k: _Values.joined([ep["_values"][k] for ep in episodes]) for k in feats}
    figures = {k: v.figures() or _none(feats[k]["shape"][0]) for k, v in whole.items()}
    rows = []
    for ep in episodes:
        row = {k: v for k, v in ep.items() if k != "_values"}
        for name, values in ep["_values"].items():
            own = values.figures() or _placeholder(figures[name])
            row |= {f"stats/{name}/{k}": v for k, v in values.stats(own).items()}
        rows.append(row)
    write_atomic(out / "meta" / "episodes" / "chunk-000" / "file-000.parquet",
                 lambda tmp: pq.write_table(pa.Table.from_pylist(rows), tmp))
    tasks = pd.DataFrame({"task_index": [0]}, index=pd.Index([TASK], name="task"))  # LeRobot: tasks by name
    write_atomic(out / "meta" / "tasks.parquet", lambda tmp: tasks.to_parquet(tmp))
    stats = {k: whole[k].stats(figures[k]) for k in feats}
    write_text(out / "meta" / "stats.json", json.dumps(stats, indent=2))
    info = {"codebase_version": CODEBASE_VERSION, "robot_type": "barrett_wam_4dof", "total_episodes": len(episodes),
            "total_frames": total, "total_tasks": 1, "chunks_size": CHUNK_SIZE, "data_files_size_in_mb": DATA_FILE_MB,
            "video_files_size_in_mb": VIDEO_FILE_MB, "fps": fps, "splits": {"train": f"0:{len(episodes)}"},
            "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet", "video_path": None,
            "features": feats}
    write_text(out / "meta" / "info.json", json.dumps(info, indent=2))
