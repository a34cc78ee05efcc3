"""One plan without physics (`batbot plan`): feed the planner a known hitting point, tick by tick,
and record q, qd, qdd and the torque tau (eq. 17) against the limits, as in the paper's Fig. 11."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..planning.generators import TICK
from ..planning.planner import HitEstimate, HybridPlanner, Phase


@dataclass(frozen=True)
class PlanRecord:
    """The commanded trajectory at 1 kHz from swing start (t = 0, s) to rest; SI units."""

    t: np.ndarray  # (N,) s
    q: np.ndarray  # (N, 4) rad
    qd: np.ndarray  # (N, 4) rad/s
    qdd: np.ndarray  # (N, 4) rad/s²
    tau: np.ndarray  # (N, 4) N m, RNEA with rotor inertia
    bat_speed: np.ndarray  # (N,) m/s of the planned contact point
    hit_time: float  # s
    first_plan_q: np.ndarray  # (N, 4) the plan made at swing start, never corrected


def moving_point(start: np.ndarray, move: np.ndarray, hit_time: float) -> Callable[[float], np.ndarray]:
    """r_b(s) = start + move * s / t_b: a hitting point that moves by `move` (m) during the swing."""
    start, move = np.asarray(start, float), np.asarray(move, float)
    return lambda s: start + move * min(max(s / hit_time, 0.0), 1.0)


def preview(planner: HybridPlanner, point_at: Callable[[float], np.ndarray]) -> PlanRecord | None:
    """Run `planner` from swing start with the estimate point_at(s) and a perfect time to hit.
    None if the planner refuses the swing (its typed `refusal` says why)."""
    planner.reset()
    t_b = planner.t_b
    rows = []
    for k in range(int(round((t_b + planner.config.follow_through_time) / TICK)) + 2):
        s = k * TICK
        cmd = planner.tick(s, HitEstimate(point_at(s), t_b - s))
        if cmd.phase is Phase.NO_SWING:
            break
        rows.append((s, cmd.q.copy(), cmd.qd.copy(), cmd.qdd.copy(), cmd.q5))
        if cmd.phase is Phase.DONE:
            break
    if not rows or planner.phase is Phase.NO_SWING:
        return None
    robot = planner.robot
    t = np.array([r[0] for r in rows])
    q, qd, qdd = (np.array([r[i] for r in rows]) for i in (1, 2, 3))
    tau = np.array([robot.inverse_dynamics(*x) for x in zip(q, qd, qdd, strict=True)])
    speed = np.array([np.linalg.norm(robot.bat_jacobian(q[i], rows[i][4])[:, :4] @ qd[i])
                      for i in range(len(t))])
    first = _first_plan(planner, t)
    return PlanRecord(t, q, qd, qdd, tau, speed, t_b, first)


def _first_plan(planner: HybridPlanner, t: np.ndarray) -> np.ndarray:
    """The swing as planned at t = 0 from r_b(0) alone (the paper's Fig. 9 'first plan')."""
    swing = t <= planner.duration + 1e-12
    out = np.full((len(t), 4), np.nan)
    out[swing] = planner.first_plan.evaluate(t[swing])[0]
    return out


def plot_plan(record: PlanRecord, planner: HybridPlanner, path: Path, title: str) -> Path:
    """q, qd, qdd and tau per joint against the limits (PNG, Agg backend)."""
    from ..plotting import pyplot, save

    plt = pyplot()

    lim = planner.robot.limits
    fig, axes = plt.subplots(4, 1, figsize=(9, 11), sharex=True)
    colors = ["tab:blue", "tab:orange", "tab:green", "tab:red"]
    # (label, values, limits, with the first plan dashed)
    panels = [("q (rad)", record.q, None, True), ("q̇ (rad/s)", record.qd, lim.velocity_max, False),
              ("q̈ (rad/s²)", record.qdd, lim.acceleration_max, False), ("τ (N m)", record.tau, lim.torque_max, False)]
    for ax, (label, values, limits, with_first) in zip(axes, panels, strict=True):
        for j in range(4):
            ax.plot(record.t, values[:, j], color=colors[j], label=f"q{j + 1}")
            if limits is not None:
                for sign in (1, -1):
                    ax.axhline(sign * limits[j], color=colors[j], linestyle=":", linewidth=0.8)
        if with_first:
            for j in range(4):
                ax.plot(record.t, record.first_plan_q[:, j], color=colors[j], linestyle="--", linewidth=0.8)
        ax.axvline(record.hit_time, color="k", linewidth=0.8)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(ncol=4, fontsize=8, loc="upper left")
    axes[0].set_title(title + "\n(dashed: first plan from r_b(0); dotted: limits; black: impact)")
    axes[-1].set_xlabel("time from swing start (s)")
    fig.tight_layout()
    return save(fig, path)
