"""The paper's figures drawn from a trial's log (core/plotting.py draws and saves them)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..plotting import pyplot, save


def _series(log: dict, topic: str, key: str) -> tuple[np.ndarray, np.ndarray]:
    rows = log.get(topic, [])
    return np.array([t for t, _ in rows]), np.array([m[key] for _, m in rows], dtype=float)


def _events(log: dict) -> dict[str, float]:
    return {m["name"]: t for t, m in log.get("/events", [])}


def fig7_ball_and_arm(log: dict, path: Path) -> Path:
    """Fig. 7: the ball's path and the bat in 3-D, every 20 ms around the swing."""
    plt = pyplot()
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    ev = _events(log)
    start = ev.get("swing_start", 0.0)
    end = ev.get("planned_impact", start + 0.23) + 0.04
    t_ball, ball = _series(log, "/ball/truth", "position")
    keep = t_ball <= end
    ax.plot(ball[keep, 0], ball[keep, 1], ball[keep, 2], color="0.4", linewidth=1, label="ball (truth)")
    bat_length = 0.4
    for t, msg in log.get("/tf", [])[::20]:
        if t < start - 0.02 or t > end:
            continue
        frames = {f["child_frame_id"]: f for f in msg["transforms"]}
        bat = frames["bat_link"]
        x, y, z, w = (bat["rotation"][k] for k in "xyzw")
        axis = np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])  # rotated z
        flange = np.array([bat["translation"][k] for k in "xyz"])
        elbow = np.array([frames["forearm_link"]["translation"][k] for k in "xyz"])
        pts = np.array([[0.0, 0.0, 0.0], elbow, flange, flange + bat_length * axis])
        ax.plot(pts[:3, 0], pts[:3, 1], pts[:3, 2], color="tab:blue", alpha=0.35)
        ax.plot(pts[2:, 0], pts[2:, 1], pts[2:, 2], color="tab:orange", alpha=0.6, linewidth=2.5)
    t_pred, pred = _series(log, "/estimator/hit", "point")
    before = t_pred <= ev.get("planned_impact", np.inf)
    if before.any():
        last = pred[before][-1]
        ax.scatter(last[0], last[1], last[2], color="tab:red", s=30, label="hitting point r_b(t_b)")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_box_aspect((np.ptp(ball[keep, 0]) + 0.6, 1.6, 1.2))
    ax.view_init(elev=20, azim=-60)
    ax.legend(fontsize=8)
    ax.set_title("Fig. 7: ball and arm (arm and bat every 20 ms from swing start)")
    return save(fig, path)


def fig8_hitting_point(log: dict, path: Path) -> Path:
    """Fig. 8: the estimated hitting point r_b(t) over the swing."""
    plt = pyplot()
    ev = _events(log)
    t, pred = _series(log, "/estimator/hit", "point")
    start = ev.get("swing_start", t[0] if len(t) else 0.0)
    t_b = log["/planner/first_plan"][0][1]["t_b"] if "/planner/first_plan" in log else 0.23
    mask = (t >= start) & (t <= start + t_b)
    fig, ax = plt.subplots(figsize=(7, 4))
    for k, name in ((1, "y"), (2, "z")):
        ax.plot(t[mask] - start, (pred[mask, k] - pred[mask][0, k]) * 100, label=f"{name} of r_b(t) − r_b(0)")
    moved = np.linalg.norm(pred[mask][-1] - pred[mask][0]) * 100 if mask.any() else float("nan")
    ax.set_xlabel("time from swing start (s)")
    ax.set_ylabel("cm")
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title(f"Fig. 8: movement of the hitting point during the swing ({moved:.1f} cm)")
    return save(fig, path)


def fig9_joint_angles(log: dict, path: Path) -> Path:
    """Fig. 9: q1 (SW), q3 and q4 (HT): the first plan, the corrected plan, and the measured angle."""
    plt = pyplot()
    first = log["/planner/first_plan"][0][1]
    t_first, q_first = np.array(first["t"]), np.array(first["q"])
    t_cmd, q_cmd = _series(log, "/planner/command", "q_d")
    t_arm, q_arm = _series(log, "/arm/state", "q")
    start = t_first[0]
    fig, axes = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    for ax, j, label in zip(axes, (0, 2, 3), ("(a) SW mode (q1)", "(b) HT mode (q3)", "(c) HT mode (q4)"),
                            strict=True):
        window = (t_cmd >= start - 0.02) & (t_cmd <= t_first[-1] + 0.05)
        ax.plot(t_first - start, q_first[:, j], "--", label="first plan, from r_b(0)")
        ax.plot(t_cmd[window] - start, q_cmd[window, j], label="corrected plan (commanded)")
        window = (t_arm >= start - 0.02) & (t_arm <= t_first[-1] + 0.05)
        ax.plot(t_arm[window] - start, q_arm[window, j], ":", label="measured")
        ax.set_ylabel(f"{label} (rad)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("time from swing start (s)")
    fig.suptitle("Fig. 9: time response of the joint angles")
    fig.tight_layout()
    return save(fig, path)


def fig11_velocity_torque(log: dict, path: Path, velocity_max, torque_max) -> Path:
    """Fig. 11: joint velocities and torques over the trial against the limits."""
    plt = pyplot()
    t, qd = _series(log, "/arm/state", "qd")
    _, tau = _series(log, "/arm/state", "tau")
    ev = _events(log)
    fig, axes = plt.subplots(2, 1, figsize=(7, 7), sharex=True)
    colors = ["tab:blue", "tab:orange", "tab:green", "tab:red"]
    for ax, values, limits, label in ((axes[0], qd, velocity_max, "q̇ (rad/s)"), (axes[1], tau, torque_max, "τ (N m)")):
        for j in range(4):
            ax.plot(t, values[:, j], color=colors[j], label=f"J{j + 1}")
            ax.axhline(limits[j], color=colors[j], linestyle=":", linewidth=0.8)
            ax.axhline(-limits[j], color=colors[j], linestyle=":", linewidth=0.8)
        for name in ("first_detection", "swing_start", "planned_impact"):
            if name in ev:
                ax.axvline(ev[name], color="k", linewidth=0.6)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(ncol=4, fontsize=8)
    axes[1].set_xlabel("time from release (s); lines: first detection, swing start, planned impact")
    fig.suptitle("Fig. 11: joint velocity and torque (dotted: limits)")
    fig.tight_layout()
    return save(fig, path)


def paper_figures(log_path: Path, out: Path, robot) -> dict[str, Path]:
    """Figs. 7, 8, 9, 11 from one trial's MCAP log (written with --log all); none from a summary log (it has no
    estimator messages to draw them from)."""
    from ..experiments.trial_log import read_log

    log = read_log(log_path)
    if not log.get("/estimator/hit"):
        return {}
    lim = robot.limits
    return {
        "Fig. 7 — ball and arm in 3-D": fig7_ball_and_arm(log, out / "fig7_ball_and_arm.png"),
        "Fig. 8 — hitting point during the swing": fig8_hitting_point(log, out / "fig8_hitting_point.png"),
        "Fig. 9 — joint angles, first and corrected plan": fig9_joint_angles(log, out / "fig9_joint_angles.png"),
        "Fig. 11 — joint velocity and torque": fig11_velocity_torque(log, out / "fig11_velocity_torque.png",
                                                                     lim.velocity_max, lim.torque_max),
    }
