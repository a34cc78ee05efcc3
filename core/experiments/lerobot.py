"""A run's MCAP logs as a LeRobot v3.0 dataset (`batbot export --format lerobot`), written with pyarrow.

One episode per trial. Frames are the logged ticks: every tick of the arm's state (1 kHz for `--log all`, 100 Hz
for summary logs), or, with the cameras' images, the ticks that carry both images (the log's image rate).

Layout (LeRobot's v3.0):
- meta/info.json                                  fps, path templates and the typed features
- meta/stats.json                                 min, max, mean, std, count of every numeric feature
- meta/tasks.parquet                              the one task, by task_index
- meta/episodes/chunk-000/file-000.parquet        per episode: length, its rows' range, the trial and its outcome,
                                                  per-episode stats
- data/chunk-000/file-000.parquet                 the frames of every episode (a new file every 1000 episodes)

Features: observation.state (q1..q4 rad, qd1..qd4 rad/s, measured), action (q_d1..q_d4 rad, the commanded joints),
observation.ball_estimate (the estimator's hitting point x, y, z m and time to hit s; NaN before the first
estimate) with observation.ball_estimate_valid, observation.images.camera0/camera1 (128 x 128 mono8 PNG, when
kept), next.done (the episode's last frame), next.success (the last frame of a batted ball), and LeRobot's
timestamp, frame_index, episode_index, index, task_index. The outcome is in the episodes' metadata.
"""

from __future__ import annotations

import base64
import functools
import io
import json
import operator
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
CHUNK_SIZE = 1000  # episodes per data file (LeRobot's chunks_size)
TASK = "bat the thrown ball back toward the pitcher"
JOINTS = ("q1", "q2", "q3", "q4")
STATE_NAMES = [*JOINTS, *(f"qd{j + 1}" for j in range(4))]
ACTION_NAMES = [f"q_d{j + 1}" for j in range(4)]
ESTIMATE_NAMES = ["x", "y", "z", "time_to_hit"]
LOG_TOPICS = ("/arm/state", "/planner/command", "/estimator/hit", "/result")


def features(image_size: int | None) -> dict:
    """info.json's features: dtype, shape and names of each column."""
    out = {
        "observation.state": {"dtype": "float32", "shape": [8], "names": STATE_NAMES},
        "action": {"dtype": "float32", "shape": [4], "names": ACTION_NAMES},
        "observation.ball_estimate": {"dtype": "float32", "shape": [4], "names": ESTIMATE_NAMES},
        "observation.ball_estimate_valid": {"dtype": "bool", "shape": [1], "names": None},
    }
    if image_size is not None:
        for i in range(len(IMAGE_TOPICS)):
            out[f"observation.images.camera{i}"] = {"dtype": "image", "shape": [image_size, image_size, 1],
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


def _png(pixels: np.ndarray) -> dict:
    """One image cell as `datasets` stores an Image: PNG bytes, no path."""
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(pixels, mode="L").save(buffer, format="PNG")
    return {"bytes": buffer.getvalue(), "path": None}


def _ms(t: float) -> int:
    return int(round(t * 1000))


def episode_frames(path: Path, with_images: bool, image_size: int) -> tuple[dict, str, str, float]:
    """One trial's frames as columns (without LeRobot's index columns; an image column is (frames, h, w) uint8),
    its trial id, outcome and fps."""
    log = read_log(path, (*LOG_TOPICS, *(IMAGE_TOPICS if with_images else ())))
    states = log.get("/arm/state", [])
    if len(states) < 2 or not log.get("/result"):
        raise InputError("RUN_DIR", f"{str(path)!r} has fewer than two arm states or no result: not a whole trial log")
    commands = {_ms(t): m["q_d"] for t, m in log.get("/planner/command", [])}
    estimates = {_ms(t): m for t, m in log.get("/estimator/hit", [])}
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
    last = None
    for ms, state in ticks:
        columns["observation.state"].append([*state["q"], *state["qd"]])
        columns["action"].append(commands.get(ms, state["q"]))
        last = estimates.get(ms, last)  # the estimate in force at this frame (held between estimator messages)
        valid = last is not None and last["point"] is not None and None not in last["point"]
        columns["observation.ball_estimate"].append([*last["point"], last["time_to_hit"]] if valid else [np.nan] * 4)
        columns["observation.ball_estimate_valid"].append(bool(valid))
        columns["timestamp"].append((ms - ticks[0][0]) / 1000.0)
    for i, camera in enumerate(images):
        columns[f"observation.images.camera{i}"] = np.stack([_pixels(camera[ms]["data"], image_size)
                                                             for ms, _ in ticks])
    result = log["/result"][0][1]
    n = len(ticks)
    columns["next.done"] = [k == n - 1 for k in range(n)]
    columns["next.success"] = [k == n - 1 and result.get("outcome") == str(Outcome.BATTED) for k in range(n)]
    return columns, str(result["trial_id"]), str(result.get("outcome")), 1000.0 / step_ms


@dataclass(frozen=True)
class _Moments:
    """A feature's per-element sums over frames (NaN skipped): its stats derive from them, and they add across
    episodes, so the whole dataset's stats need no second pass over its frames."""

    frames: int
    n: np.ndarray  # valid values per element
    total: np.ndarray
    squares: np.ndarray
    low: np.ndarray
    high: np.ndarray
    image: bool

    @classmethod
    def of(cls, column, feature: dict) -> _Moments:
        """Of one episode's column; images per channel, in [0, 1]."""
        image = feature["dtype"] == "image"
        stored = np.uint8 if image else {"float32": np.float32, "int64": np.int64, "bool": np.bool_}[feature["dtype"]]
        v = np.asarray(column, dtype=stored).astype(np.float64)  # the values as the data file stores them
        v = v.reshape(len(v), -1, 1) / 255.0 if image else v.reshape(len(v), -1)  # (frames, pixels, 1 channel)
        axes = (0, 1) if image else 0
        ok = ~np.isnan(v)
        zeroed = np.where(ok, v, 0.0)
        return cls(len(v), ok.sum(axis=axes), zeroed.sum(axis=axes), (zeroed * zeroed).sum(axis=axes),
                   np.where(ok, v, np.inf).min(axis=axes), np.where(ok, v, -np.inf).max(axis=axes), image)

    def __add__(self, other: _Moments) -> _Moments:
        return _Moments(self.frames + other.frames, self.n + other.n, self.total + other.total,
                        self.squares + other.squares, np.minimum(self.low, other.low),
                        np.maximum(self.high, other.high), self.image)

    def stats(self) -> dict:
        """LeRobot's min, max, mean, std (population) and count; NaN where an element never had a value; images
        shaped (channels, 1, 1)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = self.total / self.n
            std = np.sqrt(np.maximum(self.squares / self.n - mean * mean, 0.0))
        none = self.n == 0
        values = {"min": np.where(none, np.nan, self.low), "max": np.where(none, np.nan, self.high), "mean": mean,
                  "std": std}
        if self.image:
            values = {k: v.reshape(-1, 1, 1) for k, v in values.items()}
        return {**{k: v.tolist() for k, v in values.items()}, "count": [self.frames]}


def export_lerobot(run_dir: Path, out: Path, with_images: bool = True, image_size: int = 128) -> tuple[Path, int]:
    """Every MCAP under run_dir/logs as a LeRobot v3.0 dataset in `out` (a new or empty folder); (out, episodes)."""
    logs = sorted((Path(run_dir) / "logs").glob("*.mcap"))
    if not logs:
        raise InputError("RUN_DIR", f"{str(run_dir)!r} has no logs/*.mcap (run it with --log all or failures)")
    if out.exists() and any(out.iterdir()):
        raise InputError("--out", f"{str(out)!r} is not empty: a LeRobot dataset needs a new or empty folder")
    feats = features(image_size if with_images else None)
    episodes, tables, fps_seen, start = [], [], set(), 0
    for e, path in enumerate(logs):
        columns, trial, outcome, fps = episode_frames(path, with_images, image_size)
        n = len(columns["timestamp"])
        columns |= {"frame_index": list(range(n)), "episode_index": [e] * n, "index": list(range(start, start + n)),
                    "task_index": [0] * n}
        fps_seen.add(fps)
        moments = {k: _Moments.of(columns[k], f) for k, f in feats.items()}
        cells = {k: [_png(img) for img in columns[k]] if f["dtype"] == "image" else columns[k]
                 for k, f in feats.items()}
        tables.append(pa.table({k: pa.array(cells[k], type=_arrow_type(f)) for k, f in feats.items()}))
        episodes.append({"episode_index": e, "tasks": [TASK], "length": n, "data/chunk_index": e // CHUNK_SIZE,
                         "data/file_index": 0, "dataset_from_index": start, "dataset_to_index": start + n,
                         "meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0, "trial_id": trial,
                         "outcome": outcome, "_moments": moments})
        start += n
    if len(fps_seen) != 1:
        raise InputError("RUN_DIR", f"the logs in {str(run_dir)!r} have different frame rates ({sorted(fps_seen)} Hz): "
                                    "export runs logged alike")
    fps = fps_seen.pop()
    fps = int(fps) if float(fps).is_integer() else fps  # LeRobot reads an integer frame rate
    schema_meta = {b"huggingface": json.dumps({"info": {"features": _hf_features(feats)}}).encode()}
    for chunk in range(0, len(tables), CHUNK_SIZE):
        table = pa.concat_tables(tables[chunk:chunk + CHUNK_SIZE])
        table = table.replace_schema_metadata(schema_meta)
        write_atomic(out / "data" / f"chunk-{chunk // CHUNK_SIZE:03d}" / "file-000.parquet",
                     lambda tmp, table=table: pq.write_table(table, tmp))
    _write_meta(out, feats, episodes, tables, fps)
    return out, len(episodes)


def _write_meta(out: Path, feats: dict, episodes: list[dict], tables: list[pa.Table], fps: float) -> None:
    """info.json, stats.json (over the whole dataset), tasks and the episodes table."""
    total = sum(len(t) for t in tables)
    stats = {k: functools.reduce(operator.add, (ep["_moments"][k] for ep in episodes)).stats() for k in feats}
    rows = []
    for ep in episodes:
        row = {k: v for k, v in ep.items() if k != "_moments"}
        for name, m in ep["_moments"].items():
            if not m.image:  # images' per-episode stats stay in stats.json's whole-set figure
                row |= {f"stats/{name}/{k}": v for k, v in m.stats().items()}
        rows.append(row)
    write_atomic(out / "meta" / "episodes" / "chunk-000" / "file-000.parquet",
                 lambda tmp: pq.write_table(pa.Table.from_pylist(rows), tmp))
    tasks = pd.DataFrame({"task_index": [0]}, index=pd.Index([TASK], name="task"))  # LeRobot: tasks by name
    write_atomic(out / "meta" / "tasks.parquet", lambda tmp: tasks.to_parquet(tmp))
    write_text(out / "meta" / "stats.json", json.dumps(stats, indent=2))
    info = {"codebase_version": CODEBASE_VERSION, "robot_type": "barrett_wam_4dof", "total_episodes": len(episodes),
            "total_frames": total, "total_tasks": 1, "chunks_size": CHUNK_SIZE, "data_files_size_in_mb": 100,
            "video_files_size_in_mb": 500, "fps": fps, "splits": {"train": f"0:{len(episodes)}"},
            "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet", "video_path": None,
            "features": feats}
    write_text(out / "meta" / "info.json", json.dumps(info, indent=2))
