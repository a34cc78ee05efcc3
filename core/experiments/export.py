"""Dataset export (`batbot export`): a run's MCAP logs as one tidy per-tick table.

One row per trial and 1 ms tick (columns; SI units, world frame):
- trial_id (str), t (s since release)
- ball_x, ball_y, ball_z (m), ball_vx, ball_vy, ball_vz (m/s): the truth
- stereo_t_capture (s), stereo_x, stereo_y, stereo_z (m), stereo_ray_gap (m): the triangulated
  measurement delivered at this tick (NaN when none); cam{0,1}_u, cam{0,1}_v (px), cam{0,1}_pan,
  cam{0,1}_tilt (rad, as measured)
- est_x, est_y, est_z (m), est_time_to_hit (s), est_sigma (m), est_confident: the estimator's
  hitting point
- phase (str), q_d1..4 (rad), qd_d1..4 (rad/s), qdd_d1..4 (rad/s²), q5_d (m): the planner's command
- q1..4 (rad), qd1..4 (rad/s), tau1..4 (N m): the measured arm and the applied torque
- event (str): the events of this tick, ";"-joined ("" if none)
Logs written with `--log all` carry every column; summary logs only some (NaN elsewhere).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from ..atomic import write_atomic
from ..errors import InputError
from .trial_log import check_mcap, read_log

NAN = math.nan
TOPICS = ("/ball/truth", "/vision/stereo", "/estimator/hit", "/planner/command", "/arm/state", "/events")


def _ms(t: float) -> int:
    return int(round(t * 1000))


def trial_table(path: Path) -> pd.DataFrame:
    """The per-tick rows of one trial's MCAP."""
    log = read_log(path, TOPICS)
    trial = path.stem
    ticks: dict[int, dict] = {}

    def row(t: float) -> dict:
        return ticks.setdefault(_ms(t), {"trial_id": trial, "t": _ms(t) / 1000.0})

    for t, m in log.get("/ball/truth", []):
        r = row(t)
        r.update(zip(("ball_x", "ball_y", "ball_z"), m["position"], strict=True))
        r.update(zip(("ball_vx", "ball_vy", "ball_vz"), m["velocity"], strict=True))
    for t, m in log.get("/vision/stereo", []):
        r = row(t)
        r.update({"stereo_t_capture": m["t_capture"], "stereo_ray_gap": m["ray_gap"]})
        r.update(zip(("stereo_x", "stereo_y", "stereo_z"), m["position"], strict=True))
        for i, cam in enumerate(m["cameras"]):
            r.update({f"cam{i}_u": cam["u"], f"cam{i}_v": cam["v"], f"cam{i}_pan": cam["pan"],
                      f"cam{i}_tilt": cam["tilt"]})
    for t, m in log.get("/estimator/hit", []):
        r = row(t)
        r.update(zip(("est_x", "est_y", "est_z"), m["point"], strict=True))
        sigma = [v for v in m["sigma"] if v is not None]
        r.update({"est_time_to_hit": m["time_to_hit"], "est_sigma": max(sigma) if sigma else NAN,
                  "est_confident": m["confident"]})
    for t, m in log.get("/planner/command", []):
        r = row(t)
        r["phase"] = m["phase"]
        for key in ("q_d", "qd_d", "qdd_d"):
            r.update({f"{key}{j + 1}": v for j, v in enumerate(m[key])})
        r["q5_d"] = m["q5_d"]
    for t, m in log.get("/arm/state", []):
        r = row(t)
        for key, name in (("q", "q"), ("qd", "qd"), ("tau", "tau")):
            r.update({f"{name}{j + 1}": v for j, v in enumerate(m[key])})
    for t, m in log.get("/events", []):
        r = row(t)
        r["event"] = (r.get("event", "") + ";" if r.get("event") else "") + m["name"]
    frame = pd.DataFrame([ticks[k] for k in sorted(ticks)])
    if "event" not in frame:
        frame["event"] = ""
    frame["event"] = frame["event"].fillna("")
    return frame


def export_run(run_dir: Path, out: Path) -> tuple[Path, int]:
    """Every MCAP under run_dir/logs as one Parquet table, written atomically; (path, trials)."""
    logs = sorted((Path(run_dir) / "logs").glob("*.mcap"))
    if not logs:
        raise InputError("RUN_DIR", f"{str(run_dir)!r} has no logs/*.mcap (run it with --log all or failures)")
    tables = []
    for path in logs:
        table = trial_table(path)
        if table.empty:  # a whole trial log has ticks: this one is damaged (an export of it would have no rows)
            whole = "" if check_mcap(path) else f", cut short after {path.stat().st_size} bytes (no MCAP footer)"
            raise InputError(str(path), f"holds no ticks of a trial{whole}; export needs whole trial logs: remove it "
                                        "or rerun its trial")
        tables.append(table)
    frame = pd.concat(tables, ignore_index=True)
    for column in frame.columns:
        if frame[column].dtype == object and column not in ("trial_id", "phase", "event"):
            frame[column] = pd.to_numeric(frame[column], errors="coerce").astype(np.float64)
    return write_atomic(out, lambda tmp: frame.to_parquet(tmp, index=False)), len(logs)
