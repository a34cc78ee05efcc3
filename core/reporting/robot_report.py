"""A human-readable description of the robot model and a limits profile (for `batbot robot`)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from rich.console import Console
from rich.table import Table

from ..world.robot import N_JOINTS, LimitsProfile, Robot

ARMS = ("shoulder yaw", "shoulder pitch", "upper-arm roll", "elbow")


def robot_summary(robot: Robot) -> dict:
    """The model's facts as plain numbers: joint axes at q = 0 (world), masses (kg), reach (m), bat."""
    q0 = np.zeros(N_JOINTS)
    pin.forwardKinematics(robot.model, robot.data, q0)
    axes = [robot.data.oMi[j + 1].rotation[:, 2].round(12) + 0.0 for j in range(N_JOINTS)]
    masses = [float(robot.model.inertias[j + 1].mass) for j in range(N_JOINTS)]
    bat = robot.bat_placement(q0)
    return {
        "axes_at_zero": axes,
        "link_masses": masses,  # Pinocchio merges the bat into link 4
        "moving_mass": float(sum(masses)),
        "reach": robot.reach,
        "upper_arm_length": robot.upper_arm_length,
        "bat_flange_at_zero": bat.translation,
        "bat_axis_at_zero": bat.rotation[:, 2],
    }


def _axis_text(axis: np.ndarray) -> str:
    for i, name in enumerate("xyz"):
        if abs(abs(axis[i]) - 1.0) < 1e-9:
            return ("+" if axis[i] > 0 else "-") + name
    return np.array2string(axis, precision=3)


def _vec(v: np.ndarray) -> str:
    return "(" + ", ".join(f"{x:+.3f}" for x in np.asarray(v) + 0.0) + ")"


def describe_robot(limits: LimitsProfile, console: Console) -> None:
    """Print joints, axes, limits, masses, reach and where the bat and q5 are."""
    robot = Robot(limits)
    facts = robot_summary(robot)
    console.print(f"[bold]{robot.model.name}[/bold] — 4-DOF Barrett WAM with bat; limits profile "
                  f"[bold]{limits.name}[/bold]: {limits.description}")
    console.print(f"URDF: {robot.urdf_path}")
    table = Table(title="Joints (axis: world direction at q = 0; world = shoulder, x to the pitcher, z up)")
    for col in ("joint", "axis", "q range (rad)", "ω max (rad/s)", "τ max (N m)", "q̈ max", "jerk max",
                "rotor (kg m²)", "mass (kg)"):
        table.add_column(col, justify="left" if col == "joint" else "right")
    for j in range(N_JOINTS):
        table.add_row(f"J{j + 1} {ARMS[j]}", _axis_text(facts["axes_at_zero"][j]),
                      f"{limits.position_min[j]:+.2f} … {limits.position_max[j]:+.2f}",
                      f"{limits.velocity_max[j]:.2f}", f"{limits.torque_max[j]:.1f}",
                      f"{limits.acceleration_max[j]:.0f}", f"{limits.jerk_max[j]:.0f}",
                      f"{robot.model.armature[j]:.4f}", f"{facts['link_masses'][j]:.3f}")
    table.add_row("q5 virtual, along bat", "z4", f"{limits.q5_min:.3f} … {limits.q5_max:.3f} m",
                  "", "", "", "", "", "")
    console.print(table)
    console.print("q̈ max (rad/s²) and jerk max (rad/s³) bound the Ruckig planner; masses are Pinocchio's "
                  "bodies (the bat is merged into J4's).")
    if limits.j23_motor_torque_max is not None:
        console.print(f"J2/J3 share motors M2/M3: |τ2|/56.5 + |τ3|/33.63 ≤ {limits.j23_motor_torque_max} N m")
    console.print(f"Moving mass {facts['moving_mass']:.3f} kg (bat included); upper arm L_u = "
                  f"{facts['upper_arm_length']:.3f} m; reach (shoulder to bat tip, arm straight) "
                  f"{facts['reach']:.3f} m")
    console.print(f"Bat: cylinder r = {robot.bat_radius:.3f} m, length {robot.bat_length:.3f} m, from the "
                  f"flange at {robot.tool_d:.3f} m along z4 (q = 0: flange at "
                  f"{_vec(facts['bat_flange_at_zero'])}, axis "
                  f"{_vec(facts['bat_axis_at_zero'])})")
    console.print(f"q5 = distance along z4 from the DH frame-4 origin (elbow) to the ball contact point; "
                  f"the bat spans q5 ∈ [{robot.tool_d:.3f}, {robot.tool_d + robot.bat_length:.3f}] m")
    if limits.bat_speed_max is not None:
        extra = f", acceleration {limits.bat_acceleration_max} m/s²" if limits.bat_acceleration_max else ""
        console.print(f"End-point reference figures: speed {limits.bat_speed_max} m/s{extra}")
