"""`batbot robot` and `batbot plan`: the robot model, and one hybrid swing without physics."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from batbot.core.atomic import writable_file
from batbot.core.errors import BatbotError

from .common import check_variant, console, parse_vector


def robot(
    profile: Annotated[str, typer.Option(
        help="Limits profile: a shipped name (stock, paper) or a .toml path.")] = "paper",
    write_urdf: Annotated[bool, typer.Option(
        "--write-urdf", help="Regenerate data/robot/wam4_bat.urdf from wam4.toml.")] = False,
) -> None:
    """Print the robot model: joints, axes, limits, masses, reach, the bat and its virtual joint q5."""
    from batbot.core.reporting.robot_report import describe_robot
    from batbot.core.world.robot import URDF_PATH, load_limits, load_params, urdf_limits
    from batbot.core.world.robot_urdf import build_urdf
    from batbot.core.world.robot_urdf import write_urdf as write

    limits = load_limits(profile)
    if write_urdf:
        write(build_urdf(load_params(), urdf_limits(load_limits("stock"))), Path(URDF_PATH))
        console.print(f"wrote {URDF_PATH}")
    describe_robot(limits, console)


def plan(
    config: Annotated[Path | None, typer.Option(help="Experiment config (TOML); default: the paper's.")]
    = None,
    variant: Annotated[str | None, typer.Option(help="quintic (the paper's), septic (7th order, jerk-continuous) or "
                                                     "ruckig (jerk-limited).")] = None,
    point: Annotated[str | None, typer.Option(
        help="Hitting point r_b(0) as x,y,z in m (world = shoulder frame); default: the config's nominal.")]
    = None,
    move: Annotated[str, typer.Option(
        help="How far r_b moves during the swing, dx,dy,dz in m (paper Fig. 11: 0,0,0.1).")] = "0,0,0",
    out: Annotated[Path, typer.Option(help="Figure of q, q̇, q̈, τ against the limits (.png, or another image "
                                           "format by its suffix: .pdf, .svg, ...).")]
    = Path("reports/plan.png"),
) -> None:
    """One hybrid swing without physics: limit margins, and q, q̇, q̈, τ plotted against the limits."""
    import numpy as np

    from batbot.core.config import load_config
    from batbot.core.experiments.plan_preview import moving_point, plot_plan, preview
    from batbot.core.planning.planner import HybridPlanner
    from batbot.core.plotting import check_image_path
    from batbot.core.world.robot import Robot

    cfg = load_config(config)
    check_variant(variant)
    check_image_path(out)  # before any work: matplotlib writes the format its suffix names
    planner_cfg = cfg.planner.model_copy(update={"variant": variant or cfg.planner.variant})
    out = writable_file(out)
    start = np.array(parse_vector("--point", point, 3) if point else planner_cfg.nominal_hit_point)
    shift = np.array(parse_vector("--move", move, 3))
    robot = Robot(cfg.robot_profile)
    planner = HybridPlanner(robot, planner_cfg)
    record = preview(planner, moving_point(start, shift, planner_cfg.hit_time))
    if record is None:
        raise BatbotError(f"no swing: {planner.refusal.describe()}")
    describe_plan(planner, record)
    title = (f"{planner_cfg.variant} swing, r_b(0) = {np.round(start, 3).tolist()} m, "
             f"moving {np.round(shift, 3).tolist()} m; profile {robot.limits.name}")
    console.print(f"wrote {plot_plan(record, planner, out, title)}")


def describe_plan(planner, record) -> None:
    """Print the plan's limit margins and figures."""
    import numpy as np
    from rich.table import Table

    u = planner.checker.usage
    lim = planner.robot.limits
    table = Table(title=f"{planner.variant} plan: peak use of each limit over swing + follow-through")
    for col in ("joint", "q_b(0) (rad)", "q_b(t_b) (rad)", "peak |q̇| / ω_max", "peak |τ| (N m)",
                "peak |τ| / τ_max", "min margin to a stop (rad)"):
        table.add_column(col, justify="right")
    for j in range(4):
        table.add_row(f"J{j + 1}", f"{planner.q_b_initial[j]:+.3f}", f"{planner.q_b[j]:+.3f}",
                      f"{u.velocity[j]:.2f}", f"{u.peak_torque[j]:.1f}", f"{u.torque[j]:.2f}",
                      f"{u.position_margin[j]:.3f}")
    console.print(table)
    clamp = planner.start_clamp
    if clamp is not None:
        console.print(f"start point clamped: {np.round(clamp.point, 3).tolist()} m has no plan within the limits "
                      f"({clamp.refusal.describe()}); the swing aims {clamp.distance * 100:.1f} cm nearer the nominal "
                      f"point, at {np.round(clamp.target, 3).tolist()} m")
    swing = record.t <= record.hit_time + 1e-12
    cfg = planner.config
    how = "derived: q_b − c_v t_b / 2 at the nominal point" if cfg.start_posture is None else "given"
    console.print(f"start posture q_s: {np.round(planner.q_s, 3).tolist()} rad ({how})")
    design = (f"designed for {cfg.bat_speed:g} m/s toward +x at the hitting point" if cfg.end_state == "bat_speed"
              else "given (end_state = joint)")
    q_b0 = planner.q_b_initial
    bat_v = planner.robot.bat_jacobian(q_b0[:4], q_b0[4])[:, :4] @ planner.end_velocity
    console.print(f"terminal state: c_v = {np.round(planner.end_velocity, 3).tolist()} rad/s, "
                  f"c_a = {np.round(planner.end_acceleration, 3).tolist()} rad/s² ({design}); J(q_b(0)) c_v = "
                  f"{np.round(bat_v, 2).tolist()} m/s")
    console.print(f"q5 (contact point along the bat): {planner.q_b_initial[4]:.3f} → {planner.q_b[4]:.3f} m "
                  f"(range {lim.q5_min}–{lim.q5_max})")
    console.print(f"J2/J3 motor coupling peak: {u.j23_motor:.2f} of {lim.j23_motor_torque_max} N m")
    console.print(f"bat speed: peak {record.bat_speed[swing].max():.2f} m/s during the swing, "
                  f"{record.bat_speed[swing][-1]:.2f} m/s at impact (paper: about 6 m/s near the hitting point)")
    if planner.lateness:
        console.print(f"Ruckig lateness: max {planner.max_lateness * 1e3:.2f} ms over {len(planner.lateness)} plans")
    if planner.violations:
        console.print(f"[red]{len(planner.violations)} limit violations[/red], first: "
                      f"{planner.violations[0].describe()}")
    else:
        console.print("no limit violations")
    del np
