"""Build the URDF of the 4-DOF WAM with a bat from `data/robot/wam4.toml` (Barrett's DH chain, AC-02).

Frame mapping (facts §7): URDF link i is DH frame i-1 turned by theta_i about its z, so joint i's
origin is the fixed part of DH row i-1, Tz(d) Tx(a) Rx(alpha), and its axis is z. A COM c_i given in
DH frame i sits at (a_i, 0, d_i) + Rx(alpha_i) c_i in URDF link i, and its tensor turns by Rx(alpha_i).

PyBullet keeps only the diagonal of a URDF inertia tensor (it reads <inertia> in the inertial frame
and ignores ixy, ixz, iyz), so each tensor is written in its principal axes: the rotation goes into
the inertial origin's rpy. Pinocchio reads the same file exactly, and the two agree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

JOINT_NAMES = ("j1_shoulder_yaw", "j2_shoulder_pitch", "j3_upper_arm_roll", "j4_elbow")
LINK_NAMES = ("shoulder_yaw_link", "shoulder_pitch_link", "upper_arm_link", "forearm_link")
BAT_LINK = "bat_link"
BASE_LINK = "base_link"


def rot_x(angle: float) -> np.ndarray:
    """Rotation matrix about x by `angle` (rad)."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def inertia_matrix(entries: dict) -> np.ndarray:
    """3x3 inertia tensor from AC-02 entries, whose off-diagonals are products of inertia (I_xy = -P_xy)."""
    xx, yy, zz = entries["xx"], entries["yy"], entries["zz"]
    xy, xz, yz = -entries["xy"], -entries["xz"], -entries["yz"]
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


@dataclass(frozen=True)
class Inertial:
    """A link inertial in URDF link coordinates: mass (kg), COM (m), principal axes and moments (kg m²)."""

    mass: float
    com: np.ndarray
    rpy: np.ndarray
    principal: np.ndarray


def principal_inertial(mass: float, com: np.ndarray, tensor: np.ndarray) -> Inertial:
    """Diagonalise `tensor` so the URDF carries it exactly even for PyBullet (diagonal only)."""
    from scipy.spatial.transform import Rotation  # (here: only writing the URDF needs it, not a trial's process)

    moments, axes = np.linalg.eigh(tensor)
    if np.linalg.det(axes) < 0:  # a proper rotation, not a reflection
        axes[:, 0] = -axes[:, 0]
    rpy = Rotation.from_matrix(axes).as_euler("xyz")  # URDF rpy: R = Rz(y) Ry(p) Rx(r), extrinsic xyz
    return Inertial(mass, np.asarray(com, float), rpy, moments)


def link_inertial(dh_row: dict, link: dict) -> Inertial:
    """Map an AC-02 inertial from DH frame i into URDF link i (see the module docstring)."""
    r = rot_x(dh_row["alpha"])
    com = np.array([dh_row["a"], 0.0, dh_row["d"]]) + r @ np.asarray(link["com"], float)
    tensor = r @ inertia_matrix(link["inertia"]) @ r.T
    return principal_inertial(link["mass"], com, tensor)


def solid_cylinder_inertial(mass: float, radius: float, length: float, center_z: float) -> Inertial:
    """A uniform solid cylinder along z, centred at (0, 0, center_z)."""
    i_perp = mass * (3 * radius**2 + length**2) / 12.0
    i_axis = mass * radius**2 / 2.0
    return Inertial(mass, np.array([0.0, 0.0, center_z]), np.zeros(3), np.array([i_perp, i_perp, i_axis]))


def _num(value: float) -> str:
    """Shortest text that reads back as exactly the same double."""
    return repr(float(value))


def _fmt(values) -> str:
    return " ".join(_num(v) for v in values)


def _inertial_xml(inertial: Inertial) -> str:
    ixx, iyy, izz = inertial.principal
    return (
        "    <inertial>\n"
        f'      <origin xyz="{_fmt(inertial.com)}" rpy="{_fmt(inertial.rpy)}"/>\n'
        f'      <mass value="{_num(inertial.mass)}"/>\n'
        f'      <inertia ixx="{_num(ixx)}" ixy="0" ixz="0" iyy="{_num(iyy)}" iyz="0" izz="{_num(izz)}"/>\n'
        "    </inertial>\n"
    )


def _cylinder_xml(radius: float, length: float, xyz, rpy=(0.0, 0.0, 0.0), material: str = "grey") -> str:
    geometry = f'<cylinder radius="{_num(radius)}" length="{_num(length)}"/>'
    origin = f'<origin xyz="{_fmt(xyz)}" rpy="{_fmt(rpy)}"/>'
    return (
        f"    <visual>{origin}<geometry>{geometry}</geometry><material name=\"{material}\"/></visual>\n"
        f"    <collision>{origin}<geometry>{geometry}</geometry></collision>\n"
    )


def _joint_xml(name: str, parent: str, child: str, xyz, rpy, limits: dict | None) -> str:
    if limits is None:
        return (
            f'  <joint name="{name}" type="fixed">\n'
            f'    <parent link="{parent}"/><child link="{child}"/>\n'
            f'    <origin xyz="{_fmt(xyz)}" rpy="{_fmt(rpy)}"/>\n'
            "  </joint>\n"
        )
    return (
        f'  <joint name="{name}" type="revolute">\n'
        f'    <parent link="{parent}"/><child link="{child}"/>\n'
        f'    <origin xyz="{_fmt(xyz)}" rpy="{_fmt(rpy)}"/>\n'
        '    <axis xyz="0 0 1"/>\n'
        f'    <limit lower="{_num(limits["lower"])}" upper="{_num(limits["upper"])}" '
        f'effort="{_num(limits["effort"])}" velocity="{_num(limits["velocity"])}"/>\n'
        "  </joint>\n"
    )


def _link_geometry(index: int, dh: list[dict], radius: float) -> str:
    """Primitive shapes per link, in URDF link coordinates (facts §1, §7)."""
    if index == 0:  # shoulder yaw housing around the J1/J2 crossing
        return _cylinder_xml(1.6 * radius, 0.16, (0.0, 0.0, 0.0), material="dark")
    if index == 1:  # shoulder pitch block, axis along y of this link
        return _cylinder_xml(1.4 * radius, 0.12, (0.0, 0.0, 0.0), (math.pi / 2, 0.0, 0.0), "dark")
    if index == 2:  # upper arm along z, shoulder to elbow, plus the elbow housing
        upper = dh[2]["d"]
        return _cylinder_xml(radius, upper, (0.0, 0.0, upper / 2)) + _cylinder_xml(
            1.1 * radius, 0.10, (dh[2]["a"], 0.0, upper), (math.pi / 2, 0.0, 0.0), "dark"
        )
    raise ValueError(index)


def build_urdf(params: dict, limits: dict) -> str:
    """The URDF text for `params` (data/robot/wam4.toml) with joint limits from a limits profile.

    `limits` maps each joint index 0..3 to {lower, upper, effort, velocity}; the URDF carries them
    for tools that read URDF limits, while batbot itself reads the profile files.
    """
    dh, links, tool, bat = params["dh"], params["link"], params["tool"], params["bat"]
    radius = params["link_radius"]
    base = params["base"]
    parts = [f'<?xml version="1.0"?>\n<!-- Generated by batbot.core.world.robot_urdf from data/robot/wam4.toml;'
             f' do not edit: run `batbot robot --write-urdf`. -->\n<robot name="{params["name"]}">\n']
    parts.append('  <material name="grey"><color rgba="0.75 0.75 0.78 1"/></material>\n')
    parts.append('  <material name="dark"><color rgba="0.25 0.25 0.28 1"/></material>\n')
    parts.append('  <material name="bat"><color rgba="0.85 0.55 0.2 1"/></material>\n')
    # Base: the world frame is the shoulder (frame 0); the base body hangs below it.
    base_len = base["shoulder_height"]
    parts.append(f'  <link name="{BASE_LINK}">\n')
    parts.append(_inertial_xml(solid_cylinder_inertial(base["mass"], 0.09, base_len, -base_len / 2)))
    parts.append(_cylinder_xml(0.09, base_len - 0.1, (0.0, 0.0, -(base_len + 0.1) / 2), material="dark"))
    parts.append("  </link>\n")
    parent = BASE_LINK
    previous_fixed = {"a": 0.0, "alpha": 0.0, "d": 0.0}
    for i in range(4):
        parts.append(_joint_xml(JOINT_NAMES[i], parent, LINK_NAMES[i],
                                (previous_fixed["a"], 0.0, previous_fixed["d"]),
                                (previous_fixed["alpha"], 0.0, 0.0), limits[i]))
        parts.append(f'  <link name="{LINK_NAMES[i]}">\n')
        parts.append(_inertial_xml(link_inertial(dh[i], links[i])))
        if i < 3:
            parts.append(_link_geometry(i, dh, radius))
        else:  # forearm: along z4, which is -y of this link, offset by a_4 in x
            axis_x = dh[3]["a"]
            parts.append(_cylinder_xml(radius, tool["d"], (axis_x, -tool["d"] / 2, 0.0),
                                       (math.pi / 2, 0.0, 0.0)))
        parts.append("  </link>\n")
        parent = LINK_NAMES[i]
        previous_fixed = dh[i]
    # Bat: fixed at the tool flange, its frame's z along the forearm axis z4.
    flange_xyz = (dh[3]["a"], -tool["d"], 0.0)  # Tx(a4) Rx(alpha4) Tz(tool_d) from link 4
    flange_rpy = (dh[3]["alpha"], 0.0, 0.0)
    parts.append(_joint_xml("bat_mount", LINK_NAMES[3], BAT_LINK, flange_xyz, flange_rpy, None))
    parts.append(f'  <link name="{BAT_LINK}">\n')
    parts.append(_inertial_xml(solid_cylinder_inertial(bat["mass"], bat["radius"], bat["length"],
                                                       bat["length"] / 2)))
    parts.append(_cylinder_xml(bat["radius"], bat["length"], (0.0, 0.0, bat["length"] / 2), material="bat"))
    parts.append("  </link>\n</robot>\n")
    return "".join(parts)


def write_urdf(text: str, path: Path) -> None:
    """Write atomically: a temp file beside the target, then rename."""
    from ..atomic import write_text

    write_text(path, text)
