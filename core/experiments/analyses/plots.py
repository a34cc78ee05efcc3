"""The section-4 figures (Figs. 11-14), matplotlib Agg, written atomically.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ...errors import DomainError
from ...planning.planner import Phase
from ...plotting import pyplot, save
from ...world.robot import Robot
from .common import TIME_LIMIT, cm
from .swing import SwingTorques
from .timing import EdgeLimit, TimingTolerance
from .track import TrackableRegion
from .zone import StrikeZone

COLORS = ["tab:blue", "tab:orange", "tab:green", "tab:red"]
BOUND_COLORS = {TIME_LIMIT: "tab:green", "time": "tab:green", "q5 range": "tab:blue", "joint range": "tab:purple",
                "velocity": "tab:orange", "torque": "tab:red", "torque (J2/J3 motors)": "darkred",
                "tracking": "tab:gray", "time (late plan)": "gold", "trajectory": "black", "reach": "tab:brown",
                "other": "k"}


def plot_swing_torque_overlay(swings: dict[str, SwingTorques], path: Path) -> Path:
    """Fig. 11 with the variants overlaid: per joint the commanded velocity and the torque of eq. 17 over the
    swing and the start of the follow-through, with the limits; where the torque's slope jumps (swing start,
    impact) the variants differ most."""
    plt = pyplot()
    fig, axes = plt.subplots(2, 4, figsize=(16, 6.4), sharex=True)
    variant_colors = {"quintic": "tab:blue", "septic": "tab:green", "ruckig": "tab:red"}
    t_b = 0.0
    for v, s in swings.items():
        d = s.series[s.series.plan == "corrected"]
        t_b = float(d[d.phase == Phase.SWING].t.max())
        d = d[d.t <= t_b + 0.15]
        for j in range(4):
            for row, name in ((0, "qd"), (1, "tau")):
                axes[row, j].plot(d.t, d[f"{name}{j + 1}"], color=variant_colors.get(v, "k"), linewidth=1.1,
                                  label=f"{v} (peak |τ|/τ_max {100 * s.peak_torque_use:.0f} %)")
    lim = next(iter(swings.values())).peaks
    for j in range(4):
        for row, name, quantity, unit in ((0, "q̇", "velocity", "rad/s"), (1, "τ", "torque", "N m")):
            ax = axes[row, j]
            pick = (lim.source == "planner") & (lim.quantity == quantity) & (lim.joint == j + 1)
            for sign in (1, -1):
                ax.axhline(sign * float(lim[pick].limit.iloc[0]), color="k", linestyle=":", linewidth=0.8)
            for instant in (0.0, t_b):
                ax.axvline(instant, color="gray", linewidth=0.6)
            ax.set_title(f"J{j + 1} {name}", fontsize=9)
            ax.set_ylabel(unit)
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time from swing start (s)")
    axes[1, 0].legend(fontsize=7)
    move = next(iter(swings.values())).move
    fig.suptitle(f"Fig. 11, the variants overlaid: hitting point moving {np.round(100 * move, 1).tolist()} cm "
                 "during the swing; joint velocity and torque (eq. 17) against the limits (dotted); grey: swing start "
                 "and planned impact", fontsize=10)
    fig.tight_layout()
    return save(fig, path)


def plot_swing_torques(swings: dict[str, SwingTorques], path: Path) -> Path:
    """Fig. 11: per variant, joint velocity and torque over time (solid: corrected, dashed: first plan)."""
    plt = pyplot()
    fig, axes = plt.subplots(2 * len(swings), 4, figsize=(15, 3.2 * 2 * len(swings)), sharex=True, squeeze=False)
    for r, (v, s) in enumerate(swings.items()):
        lim = s.peaks
        for j in range(4):
            for row, name, unit in ((2 * r, "qd", "rad/s"), (2 * r + 1, "tau", "N m")):
                ax = axes[row, j]
                for plan, style in (("corrected", "-"), ("first", "--")):
                    d = s.series[s.series.plan == plan]
                    ax.plot(d.t, d[f"{name}{j + 1}"], style, color=COLORS[j], linewidth=1.2 if style == "-" else 0.9,
                            label=plan)
                quantity = "velocity" if name == "qd" else "torque"
                pick = (lim.source == "planner") & (lim.quantity == quantity) & (lim.joint == j + 1)
                limit = float(lim[pick].limit.iloc[0])
                for sign in (1, -1):
                    ax.axhline(sign * limit, color="k", linestyle=":", linewidth=0.8)
                t_b = float(s.series[s.series.phase == Phase.SWING].t.max())
                ax.axvline(t_b, color="k", linewidth=0.6)
                use = s.peak_use("corrected", quantity)[j]
                ax.set_title(f"{v}: J{j + 1} {'q̇' if name == 'qd' else 'τ'} (swing peak {100 * use:.0f} % of limit)",
                             fontsize=9)
                ax.set_ylabel(unit)
                ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("time from swing start (s)")
    move = next(iter(swings.values())).move
    fig.suptitle(f"Swing with the hitting point moving {np.round(move * 100, 1).tolist()} cm (paper Fig. 11); "
                 "dotted: limits, vertical: impact")
    fig.tight_layout()
    return save(fig, path)


def plot_strike_zone(zones: dict[str, StrikeZone], path: Path) -> Path:
    """Fig. 12: per variant the zone in 3-D (every plane x) and seen from the pitcher (the hitting plane),
    refused points coloured by the limit that refuses them."""
    plt = pyplot()
    fig = plt.figure(figsize=(13, 6 * len(zones)))
    for r, (v, z) in enumerate(zones.items()):
        p = z.points
        ax = fig.add_subplot(len(zones), 2, 2 * r + 1, projection="3d")
        inz = p[p.in_zone]
        sc = ax.scatter(inz.x, inz.y, inz.z, c=inz.x, cmap="viridis", s=3)
        ax.scatter([0], [0], [0], color="k", s=30)
        ax.set_xlabel("x (m, toward pitcher)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m)")
        ax.set_title(f"{v}: strike zone in 3-D (planes x, colour = x)")
        fig.colorbar(sc, ax=ax, shrink=0.6, label="x (m)")
        ax2 = fig.add_subplot(len(zones), 2, 2 * r + 2)
        plane = p[p.on_plane]
        for (why, bound), g in plane[~plane.in_zone].groupby(["why", "bound"]):
            label = {"refused": f"refused: {bound}", "late": "accepted, first plan late",
                     "missed by planner": f"accepted, {bound} between the 5 ms checks"}.get(why, bound)
            ax2.scatter(g.y, g.z, s=4, color=BOUND_COLORS.get(bound, "k"), alpha=0.35 if why == "refused" else 0.6,
                        marker="o" if why == "refused" else "x", label=label)
        zp = plane[plane.in_zone]
        ax2.scatter(zp.y, zp.z, s=6, color="tab:cyan", label="strike zone")
        ax2.plot(*z.elbow[1:], "k+", markersize=10, label="elbow r^SW")
        e = z.extent()
        if e["points"]:
            ax2.add_patch(plt.Rectangle((e["y_min"], e["z_min"]), e["width"], e["height"], fill=False, linestyle="--",
                                        label="bounding box"))
        lines = z.through_nominal()
        for name, line in lines.items():
            ax2.plot([line["y_minus"], line["y_plus"]], [line["z_minus"], line["z_plus"]], "-", color="k",
                     linewidth=1.2, marker="|" if name == "horizontal" else "_", markersize=8,
                     label="through the nominal point" if name == "vertical" else None)
        if z.nominal is not None:
            ax2.plot(*z.nominal[1:], "r*", markersize=10, label="nominal hitting point")
        ax2.set_aspect("equal")
        ax2.set_xlabel("y (m)")
        ax2.set_ylabel("z (m)")
        ax2.invert_xaxis()  # seen from the pitcher (looking along -x): +y is to the left
        through = (f"through the nominal point {cm(lines['vertical']['length'])} high, "
                   f"{cm(lines['horizontal']['length'])} wide, radial {cm(lines['radial']['length'])}\n"
                   if lines else "")
        ax2.set_title(f"{v}: seen from the pitcher, x = {z.plane_x:.2f} m\n{through}bounding box "
                      f"{cm(e['height'])} high, {cm(e['width'])} wide; {e['area']:.2f} m²", fontsize=9)
        ax2.legend(fontsize=7, loc="lower left", markerscale=2)
        ax2.grid(alpha=0.3)
    fig.suptitle("Strike zone (paper Fig. 12): points where the planner starts an on-time swing within the limits")
    fig.tight_layout()
    return save(fig, path)


def _ik_domain(robot: Robot, elbow: np.ndarray, q_b: np.ndarray, elbow_branch: int, step: float = 0.015):
    """Grid over the plane around the elbow: 1 where l_HT^-1 has a solution inside the limits on the swing's
    elbow branch."""
    span = robot.limits.q5_max + robot.elbow_offset + 0.05
    ys = np.arange(elbow[1] - span, elbow[1] + span, step)
    zs = np.arange(elbow[2] - span, elbow[2] + span, step)
    ok = np.zeros((len(zs), len(ys)))
    for i, zz in enumerate(zs):
        for k, yy in enumerate(ys):
            try:
                robot.hand_posture(np.array([elbow[0], yy, zz]), q_b[0], q_b[1], elbow_branch)
                ok[i, k] = 1.0
            except DomainError:
                pass
    return ys, zs, ok


def plot_trackable_region(tracks: dict[str, TrackableRegion], robot: Robot | None, path: Path) -> Path:
    """Fig. 13: rays of trackable movement from each start point, coloured by what bounds them, with the
    annulus W of eq. 19 (q5_min <= |r - r^SW| <= q5_max) and the true domain of l_HT^-1 (shaded)."""
    plt = pyplot()
    fig, axes = plt.subplots(1, len(tracks), figsize=(7.5 * len(tracks), 7), squeeze=False)
    for ax, (v, tr) in zip(axes[0], tracks.items(), strict=True):
        robot = tr.robot or robot
        lim = robot.limits
        e = tr.elbow
        ys, zs, ok = _ik_domain(robot, e, np.array([*tr.q_sw, 0.0, 0.0]), tr.elbow_branch)
        ax.contourf(ys, zs, ok, levels=[0.5, 1.5], colors=["#e8e8e8"])
        phi = np.linspace(0, 2 * math.pi, 300)
        for radius in (lim.q5_min, lim.q5_max):
            ax.plot(e[1] + radius * np.cos(phi), e[2] + radius * np.sin(phi), "k--", linewidth=0.8)
        ax.plot(e[1], e[2], "k+", markersize=10)
        seen = set()
        for r in tr.select("hybrid", tr.speed).itertuples():
            label = r.bound if r.bound not in seen else None
            seen.add(r.bound)
            ax.plot([r.start_y, r.end_y], [r.start_z, r.end_z], color=BOUND_COLORS.get(r.bound, "k"), linewidth=1.4,
                    label=label)
        for speed, marker in zip(tr.speeds[1:], ("o", "s", "^", "D"), strict=False):
            ends = tr.select("hybrid", speed)
            ax.scatter(ends.end_y, ends.end_z, s=14, marker=marker, facecolors="none",
                       edgecolors=[BOUND_COLORS.get(b, "k") for b in ends.bound], linewidths=0.9,
                       label=f"end at {speed:g} m/s")
        for name, s in tr.starts.items():
            ax.plot(s[1], s[2], "ko", markersize=5)
            ax.annotate(name, (s[1], s[2]), textcoords="offset points", xytext=(6, 6), fontsize=8)
        ax.set_aspect("equal")
        ax.invert_xaxis()
        ax.set_xlabel("y (m)")
        ax.set_ylabel("z (m)")
        circ = "; ".join(f"{speed:g} m/s " + ", ".join(
            f"{k} {'≥ ' if tr.circle_at_time_limit('hybrid', speed)[k] else ''}{cm(d)}"
            for k, d in tr.along_circle("hybrid", speed).items()) for speed in tr.speeds)
        ax.set_title(f"{v}, hybrid: rays at {tr.speed:g} m/s, open markers: their ends at higher speeds\n"
                     f"along the circle: {circ}\ndashed: W of eq. 19; grey: domain of l_HT⁻¹", fontsize=9)
        ax.legend(fontsize=8, loc="lower left", title="bounded by", title_fontsize=8)
        ax.grid(alpha=0.3)
    fig.suptitle(f"Trackable region (paper Fig. 13), seen from the pitcher, plane x = {tr.elbow[0]:.2f} m")
    fig.tight_layout()
    return save(fig, path)


def plot_timing_tolerance(timings: dict[str, TimingTolerance], path: Path) -> Path:
    """Fig. 14: per variant, the tolerated timing error against the incidence angle for each reading of eq. 20 (and
    the previous report's allowance rule, dashed), beside the paper's 48 ms and its saturation at 23°. Open markers:
    a tolerance whose nearer edge a window's end or a rule closes, not the swing."""
    plt = pyplot()
    fig, axes = plt.subplots(1, len(timings), figsize=(5.5 * len(timings), 4.6), squeeze=False, sharey=True)
    for ax, (v, t) in zip(axes[0], timings.items(), strict=True):
        for k, d in enumerate(t.definitions):
            rows = t.rows(d.name)
            color = "k" if d.cutoff else COLORS[k % len(COLORS)]
            ax.plot(rows.alpha_deg, 1e3 * rows.tolerance, "--" if d.cutoff else "-", color=color, linewidth=1.3,
                    label=d.name)
            nearer = np.where(-rows.dt_minus <= rows.dt_plus, rows.limit_minus, rows.limit_plus)
            odd = rows[[EdgeLimit(x) is not EdgeLimit.SWING for x in nearer]]
            ax.plot(odd.alpha_deg, 1e3 * odd.tolerance, "o", mfc="none", color=color, markersize=3)
        ax.axhline(48, color="gray", linestyle=":", label="paper: 48 ms")
        ax.axvline(23, color="gray", linestyle="-.", linewidth=0.8, label="paper: saturates at 23°")
        ax.set_title(f"{v}: bat {t.bat_speed_at_impact:.1f} m/s at t_b", fontsize=10)
        ax.set_xlabel("incidence angle α (deg, ball coming down)")
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("tolerated timing error min(|Δt−|, Δt+) (ms)")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("Timing tolerance (paper Fig. 14, eq. 20): ball centre within Δ1 + Δ2 = 10 cm of the bat; "
                 "open: the nearer edge is a window's end or a rule, not the swing", fontsize=9)
    fig.tight_layout()
    return save(fig, path)
