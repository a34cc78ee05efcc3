"""Estimator evaluation (`batbot estimate`): a throw set through the two cameras and both estimators,
without the robot, as the paper's protocol would use them.

For each throw and each estimator, every tick from first sight to the crossing: the predicted
hitting point on the strike-zone plane and the predicted arrival time, against the truth of the same
flight. Swing start is where the prediction is confident and the time to hit reaches t_b; the
hitting point's move from there to the crossing is the paper's Fig. 8 quantity (~15 cm in the
paper). Run once on the configured throws (drag and spin) and once on the same release states
with drag and spin switched off (the parabola the paper's RLS assumes).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..config import ExperimentConfig
from ..planning.generators import TICK
from ..sensing.estimation import make_estimator
from ..sensing.vision.stereo import StereoVision
from ..throws.aiming import with_crossings
from ..world.ball import ForceModel, fly
from ..world.ball_config import BallConfig

KINDS = ("rls", "kalman")


@dataclass(frozen=True)
class EvalResult:
    ticks: pd.DataFrame  # one row per (condition, throw, estimator, tick) with a prediction
    summary: pd.DataFrame  # one row per (condition, throw, estimator)


def evaluate_throw(config: ExperimentConfig, ball: BallConfig, throw, seed_seq: np.random.SeedSequence,
                   condition: str) -> tuple[list[dict], list[dict]]:
    """All ticks and the summary of one throw for both estimators (same measurements for both)."""
    forces = ForceModel.of(ball)
    p0 = np.array([throw.release_x, throw.release_y, throw.release_z])
    v0 = np.array([throw.release_vx, throw.release_vy, throw.release_vz])
    spin = np.array([throw.spin_x, throw.spin_y, throw.spin_z])
    t_cross, plane = float(throw.cross_t), float(throw.cross_x)
    truth_point = np.array([plane, throw.cross_y, throw.cross_z])
    flight = fly(p0, v0, spin, forces, duration=t_cross + 0.05)
    vision = StereoVision(config.vision, np.random.default_rng(seed_seq))
    vision.reset(p0)
    estimators = {kind: make_estimator(config.estimator.model_copy(update={"kind": kind}), ball) for kind in KINDS}
    t_b = config.planner.hit_time
    ticks, starts, last = [], {}, {}
    n = int(t_cross / TICK) + 1
    # m, (n, 3): the flight at every tick in one call to the dense solution (a scalar call costs ~20 us; the same
    # floats: its arithmetic is elementwise)
    positions = flight.position(np.arange(n) * TICK)
    for k in range(n):
        t = k * TICK
        m = vision.tick(t, positions[k])
        for kind, est in estimators.items():
            if m is not None:
                est.update(m.t_capture, m.position)
            pred = est.predict_crossing(t, plane)
            if pred is None:
                continue
            error = float(np.linalg.norm(pred.point - truth_point))
            time_error = t + pred.time_to_hit - t_cross
            ticks.append({"condition": condition, "throw_id": int(throw.throw_id), "estimator": kind,
                          "time_before_impact": t_cross - t, "point_error": error, "time_error": time_error,
                          "sigma": float(np.max(pred.sigma)), "confident": bool(pred.confident)})
            last[kind] = (t, pred)
            if kind not in starts and pred.confident and pred.time_to_hit <= t_b + TICK / 2:
                starts[kind] = (t, pred, error, time_error)
    summary = []
    for kind in KINDS:
        row = {"condition": condition, "throw_id": int(throw.throw_id), "estimator": kind,
               "started": kind in starts}
        if kind in starts and kind in last:
            t0, p_start, e0, te0 = starts[kind]
            row |= {"swing_start_t": t0, "start_point_error": e0, "start_time_error": te0,
                    "final_point_error": float(np.linalg.norm(last[kind][1].point - truth_point)),
                    "hit_point_moved": float(np.linalg.norm(last[kind][1].point - p_start.point))}
        summary.append(row)
    return ticks, summary


def evaluate(config: ExperimentConfig, throws: pd.DataFrame, seed: int, progress=None) -> EvalResult:
    """Both conditions (configured ball; no drag and no spin) for every throw."""
    calm = config.ball.model_copy(update={"drag": False, "magnus": False})
    conditions = {"drag and spin": (config.ball, throws),
                  "no drag, no spin": (calm, with_crossings(throws, calm, config.throws.hit_plane_x))}
    all_ticks, all_summary = [], []
    children = np.random.SeedSequence(seed).spawn(len(throws))
    done = 0
    for condition, (ball, frame) in conditions.items():
        for child, throw in zip(children, frame.itertuples(index=False), strict=True):
            ticks, summary = evaluate_throw(config, ball, throw, child, condition)
            all_ticks.extend(ticks)
            all_summary.extend(summary)
            done += 1
            if progress:
                progress(done)
    return EvalResult(pd.DataFrame(all_ticks), pd.DataFrame(all_summary))


def summary_table(result: EvalResult) -> pd.DataFrame:
    """Median figures per condition and estimator."""
    s = result.summary
    return (s[s.started].groupby(["condition", "estimator"])
            [["start_point_error", "start_time_error", "final_point_error", "hit_point_moved"]]
            .median().reset_index())


def plot_evaluation(result: EvalResult, path: Path) -> Path:
    """Hitting-point and arrival-time error against time before impact (median and quartiles)."""
    from ..plotting import pyplot, save

    plt = pyplot()

    df = result.ticks.copy()
    df["bin"] = (df.time_before_impact / 0.01).round() * 0.01
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    styles = {("rls", "drag and spin"): ("tab:red", "-"), ("kalman", "drag and spin"): ("tab:blue", "-"),
              ("rls", "no drag, no spin"): ("tab:red", ":"), ("kalman", "no drag, no spin"): ("tab:blue", ":")}
    for (kind, condition), (color, style) in styles.items():
        part = df[(df.estimator == kind) & (df.condition == condition)]
        for ax, column, scale in ((axes[0], "point_error", 100.0), (axes[1], "time_error", 1000.0)):
            values = part[column].abs() * scale if column == "point_error" else part[column] * scale
            g = values.groupby(part["bin"])
            ax.plot(g.median().index, g.median().values, style, color=color, label=f"{kind}, {condition}")
            ax.fill_between(g.median().index, g.quantile(0.25).values, g.quantile(0.75).values, color=color,
                            alpha=0.12 if style == "-" else 0.05)
    axes[0].set_ylabel("hitting-point error (cm)")
    axes[1].set_ylabel("arrival-time error (ms, predicted − true)")
    for ax in axes:
        ax.set_xlabel("time before impact (s)")
        ax.invert_xaxis()
        ax.grid(alpha=0.3)
        ax.axvline(0.23, color="k", linewidth=0.8)
    axes[0].set_yscale("log")
    axes[0].legend(fontsize=8)
    axes[0].set_title("prediction of the hitting point (black: t_b = 0.23 s)")
    axes[1].set_title("prediction of the arrival time")
    fig.tight_layout()
    return save(fig, path)
