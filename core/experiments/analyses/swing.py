"""Section 4.1 of the paper (Fig. 11): the swing's joint velocities and torques while the hitting point moves.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from ...errors import DomainError
from ...experiments.plan_preview import moving_point, preview
from ...planning.config import PlannerConfig
from ...planning.dynamics_check import J2_MOTOR_RATIO, J3_MOTOR_RATIO, Usage
from ...planning.planner import Phase
from ...world.robot import Robot
from .common import PAPER_MOVE, planner_for

# ---------------------------------------------------------------------------------------------------
# 4.1 Swing torques (Fig. 11)
# ---------------------------------------------------------------------------------------------------


@dataclass
class SwingTorques:
    """Section 4.1 for one variant. `series`: one row per 1 ms sample and plan ("first": planned at swing
    start from r_b(0), swing only; "corrected": what the planner commands, swing and follow-through) with
    q, qd, qdd, tau per joint (SI) and the J2/J3 motor use. `peaks`: per source, quantity and joint the peak
    value, its limit and the use = peak / limit; "planner" is the planner's own DynamicsChecker."""

    variant: str
    start: np.ndarray
    move: np.ndarray
    series: pd.DataFrame
    peaks: pd.DataFrame
    planner_usage: Usage
    violations: list[str]
    q_b_initial: np.ndarray
    q_b_final: np.ndarray
    bat_speed_peak: float  # m/s, during the swing
    elapsed: float = 0.0  # s

    @property
    def peak_torque_use(self) -> float:
        """Largest |tau| / tau_max (joints and J2/J3 motor coupling) of the commanded swing + follow-through."""
        p = self.peaks
        rows = p[(p.source != "first") & (p.source != "planner") & p.quantity.isin(["torque", "j23_motor"])]
        return float(rows.use.max())

    @property
    def peak_velocity_use(self) -> float:
        p = self.peaks
        return float(p[(p.source != "first") & (p.source != "planner") & (p.quantity == "velocity")].use.max())

    def peak_use(self, source: str, quantity: str) -> np.ndarray:
        """(4,) per-joint use of `quantity` ("velocity"/"torque") for `source`."""
        p = self.peaks
        rows = p[(p.source == source) & (p.quantity == quantity)].sort_values("joint")
        return rows.use.to_numpy()


def _peak_rows(robot: Robot, source: str, q, qd, tau) -> list[dict]:
    lim = robot.limits
    v_max, tau_max = np.asarray(lim.velocity_max), np.asarray(lim.torque_max)
    rows = []
    for j in range(4):
        peak_v, peak_t = float(np.abs(qd[:, j]).max()), float(np.abs(tau[:, j]).max())
        rows.append(dict(source=source, quantity="velocity", joint=j + 1, peak=peak_v, limit=v_max[j],
                         use=peak_v / v_max[j]))
        rows.append(dict(source=source, quantity="torque", joint=j + 1, peak=peak_t, limit=tau_max[j],
                         use=peak_t / tau_max[j]))
        margin = float(np.minimum(q[:, j] - robot.q_min[j], robot.q_max[j] - q[:, j]).min())
        rows.append(dict(source=source, quantity="position_margin", joint=j + 1, peak=margin, limit=np.nan,
                         use=np.nan))
    if lim.j23_motor_torque_max is not None:
        motor = float((np.abs(tau[:, 1]) / J2_MOTOR_RATIO + np.abs(tau[:, 2]) / J3_MOTOR_RATIO).max())
        rows.append(dict(source=source, quantity="j23_motor", joint=0, peak=motor, limit=lim.j23_motor_torque_max,
                         use=motor / lim.j23_motor_torque_max))
    return rows


def _series_frame(plan: str, t, q, qd, qdd, tau, robot: Robot, t_b: float) -> pd.DataFrame:
    data = {"plan": plan, "t": t, "phase": np.where(t <= t_b + 1e-12, str(Phase.SWING), str(Phase.FOLLOW_THROUGH))}
    for name, arr in (("q", q), ("qd", qd), ("qdd", qdd), ("tau", tau)):
        for j in range(4):
            data[f"{name}{j + 1}"] = arr[:, j]
    j23 = robot.limits.j23_motor_torque_max
    data["j23_use"] = ((np.abs(tau[:, 1]) / J2_MOTOR_RATIO + np.abs(tau[:, 2]) / J3_MOTOR_RATIO) / j23
                       if j23 else np.nan)
    return pd.DataFrame(data)


def swing_torques(robot: Robot, planner_config: PlannerConfig, variant: str | None = None,
                  start: Sequence[float] | None = None, move: Sequence[float] = PAPER_MOVE) -> SwingTorques:
    """Section 4.1 / Fig. 11: the hitting point moves from `start` (default: the nominal hitting point) by
    `move` (default 10 cm up) linearly over the swing; velocities and torques of the first and the corrected
    plan against the limits. Raises DomainError if the planner refuses the swing."""
    clock = time.perf_counter()
    planner = planner_for(robot, planner_config, variant)
    start = np.asarray(planner.config.nominal_hit_point if start is None else start, float)
    move = np.asarray(move, float)
    t_b = planner.t_b
    record = preview(planner, moving_point(start, move, t_b))
    if record is None:
        raise DomainError(f"{planner.variant}: no swing to {start.round(3).tolist()}: "
                          f"{planner.refusals[-1].describe()}")
    swing = record.t <= t_b + 1e-12
    ts = record.t[swing]
    fq, fqd, fqdd = planner.first_plan.evaluate(ts)
    ftau = np.array([robot.inverse_dynamics(*x) for x in zip(fq, fqd, fqdd, strict=True)])
    series = pd.concat([_series_frame("first", ts, fq, fqd, fqdd, ftau, robot, t_b),
                        _series_frame("corrected", record.t, record.q, record.qd, record.qdd, record.tau, robot, t_b)],
                       ignore_index=True)
    rows = _peak_rows(robot, "first", fq, fqd, ftau)
    rows += _peak_rows(robot, "corrected", record.q[swing], record.qd[swing], record.tau[swing])
    rows += _peak_rows(robot, "follow_through", record.q[~swing], record.qd[~swing], record.tau[~swing])
    usage = planner.checker.usage
    lim = robot.limits
    for j in range(4):
        rows.append(dict(source="planner", quantity="velocity", joint=j + 1,
                         peak=usage.velocity[j] * lim.velocity_max[j], limit=lim.velocity_max[j],
                         use=usage.velocity[j]))
        rows.append(dict(source="planner", quantity="torque", joint=j + 1, peak=usage.peak_torque[j],
                         limit=lim.torque_max[j], use=usage.torque[j]))
        rows.append(dict(source="planner", quantity="position_margin", joint=j + 1, peak=usage.position_margin[j],
                         limit=np.nan, use=np.nan))
    if lim.j23_motor_torque_max is not None:
        rows.append(dict(source="planner", quantity="j23_motor", joint=0,
                         peak=usage.j23_motor * lim.j23_motor_torque_max, limit=lim.j23_motor_torque_max,
                         use=usage.j23_motor))
    peaks = pd.DataFrame(rows)
    peaks.insert(0, "variant", planner.variant)
    series.insert(0, "variant", planner.variant)
    return SwingTorques(planner.variant, start, move, series, peaks, usage,
                        [v.describe() for v in planner.violations], planner.q_b_initial.copy(), planner.q_b.copy(),
                        float(record.bat_speed[swing].max()), time.perf_counter() - clock)
