"""The 4-DOF WAM with its bat on Pinocchio: limits profiles, kinematics, dynamics, and the paper's IK.

Frames: the world is the paper's Sigma_SW, at the shoulder (DH frame 0), x toward the pitcher... the
ball travels from large x toward the robot; z up. Sigma_HT is fixed to link 2 (DH frame 2), whose z
is the upper-arm axis. The paper's model has five joints: the real q1..q4 and a virtual prismatic
q5, the distance along the forearm/bat axis z4 from the DH frame-4 origin to where the ball is met.

    r_e = r_SW(q1, q2) + T(q1, q2) r_HT(q3, q4, q5)        (paper eq. 5)

with r_SW the shoulder-to-elbow vector (the upper-arm axis, length d3 = 0.55 m) and T the rotation of
Sigma_HT. Barrett's elbow offsets (a3 = -a4 = 0.045 m) make r_HT

    r_HT = (rho cos q3, rho sin q3, a sin q4 + q5 cos q4),  rho = a (1 - cos q4) + q5 sin q4,

which l_HT^-1 inverts in closed form; a test checks it against Pinocchio's FK.

Armature (rotor inertia) is part of the dynamics here (model.armature). PyBullet has no armature; how
the simulation accounts for it is the simulator's decision (see core/simulation when it exists), and
the comparison tests leave it out.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from enum import StrEnum
from functools import cached_property
from pathlib import Path

import numpy as np
import pinocchio as pin
from pydantic import field_validator, model_validator

from ..errors import DomainError, InputError, load_toml_model
from ..paths import DATA_DIR
from ..validation import Frozen, finite_vector
from .arm_kinematics import (
    NO_SOLUTION,
    OUT_OF_REACH,
    WITHIN_LIMITS,
    bat_point_speed,
    hand_solution,
    hitting_solution,
    shoulder_yaw,
)
from .robot_urdf import BAT_LINK, JOINT_NAMES, LINK_NAMES

N_JOINTS = 4
ROBOT_DIR = DATA_DIR / "robot"
PARAMS_PATH = ROBOT_DIR / "wam4.toml"
URDF_PATH = ROBOT_DIR / "wam4_bat.urdf"
LIMITS_DIR = ROBOT_DIR / "limits"
EX = np.array([1.0, 0.0, 0.0])


class LimitsProfile(Frozen):
    """Joint limits of one arm (paper eq. 15) plus the virtual joint q5. Immutable; SI units, radians."""


    name: str
    description: str = ""
    position_min: list[float]  # rad
    position_max: list[float]  # rad
    velocity_max: list[float]  # rad/s, symmetric
    torque_max: list[float]  # N m, symmetric
    j23_motor_torque_max: float | None = None  # N m at M2/M3: |tau2|/56.5 + |tau3|/33.63 <= this
    acceleration_max: list[float]  # rad/s^2 (Ruckig)
    jerk_max: list[float]  # rad/s^3 (Ruckig)
    q5_min: float  # m
    q5_max: float  # m
    bat_speed_max: float | None = None  # m/s, for reports
    bat_acceleration_max: float | None = None  # m/s^2, for reports

    @field_validator("position_min", "position_max", "velocity_max", "torque_max", "acceleration_max",
                     "jerk_max")
    @classmethod
    def _four_finite(cls, value: list[float], info) -> list[float]:
        return finite_vector(value)

    @field_validator("velocity_max", "torque_max", "acceleration_max", "jerk_max")
    @classmethod
    def _positive(cls, value: list[float]) -> list[float]:
        if min(value) <= 0:
            raise ValueError(f"every value must be > 0, got {value}")
        return value

    @model_validator(mode="after")
    def _ordered(self) -> LimitsProfile:
        for j, (lo, hi) in enumerate(zip(self.position_min, self.position_max, strict=True)):
            if not lo < hi:
                raise ValueError(f"J{j + 1}: position_min {lo} must be below position_max {hi}")
        if not 0 < self.q5_min < self.q5_max:
            raise ValueError(f"q5 range must satisfy 0 < q5_min < q5_max, got {self.q5_min}, {self.q5_max}")
        return self


def profile_names() -> list[str]:
    """Names of the limits profiles shipped in data/robot/limits."""
    return sorted(p.stem for p in LIMITS_DIR.glob("*.toml"))


def load_limits(name_or_path: str | Path) -> LimitsProfile:
    """A shipped profile by name (`stock`, `paper`) or a limits TOML file by path.

    Raises InputError naming the field, the value and what is allowed.
    """
    path = Path(name_or_path)
    if path.suffix != ".toml":
        path = LIMITS_DIR / f"{name_or_path}.toml"
        if not path.is_file():
            raise InputError("profile", f"no limits profile {str(name_or_path)!r}; "
                                        f"allowed: {', '.join(profile_names())} or a path to a .toml file")
    return _parse_limits(path)


def _parse_limits(path: Path) -> LimitsProfile:
    return load_toml_model(path, LimitsProfile, "profile")


def load_params(path: Path = PARAMS_PATH) -> dict:
    """The raw robot description (DH, inertials, armature, bat) from data/robot/wam4.toml."""
    return tomllib.loads(path.read_text())


def urdf_limits(profile: LimitsProfile) -> dict[int, dict]:
    """Per-joint limits in the form robot_urdf.build_urdf writes into the URDF."""
    return {j: {"lower": profile.position_min[j], "upper": profile.position_max[j],
                "effort": profile.torque_max[j], "velocity": profile.velocity_max[j]}
            for j in range(N_JOINTS)}


@dataclass(frozen=True)
class HittingPosture:
    """A posture of the paper's 5-DOF model: q (q1..q4, rad) and the virtual q5 (m)."""

    q: np.ndarray
    q5: float

    @property
    def q5dof(self) -> np.ndarray:
        """q1..q5 as one vector."""
        return np.append(self.q, self.q5)


@dataclass(frozen=True)
class Branch:
    """One of l^-1's (up to four) solutions: `shoulder` is the sign of q1 = +/- acos(x / (L_u sin q2))
    (which side of the robot the elbow is on), `elbow` the sign of rho (which way the elbow bends,
    module docstring). A swing keeps the branch of its start posture: moving to another one needs
    joints to turn by radians within t_b."""

    shoulder: int  # +1 or -1
    elbow: int  # +1 or -1


class ReachFailure(StrEnum):
    """Why l^-1 has no posture for a point."""

    UNREACHABLE = "unreachable"  # beyond the elbow's reach in x, or no solution on the branch
    JOINT_RANGE = "joint_range"  # the branch's solution needs a joint beyond its stop
    Q5_RANGE = "q5_range"  # the point is beyond the bat's usable length (the virtual joint's range)


class ReachError(DomainError):
    """A hitting point l^-1 cannot serve: `kind`, the `joint` (1-5; 5 is q5, the distance along the bat)
    with the `value` it would need and its range [lo, hi], and the point."""

    def __init__(self, kind: ReachFailure, joint: int, value: float, lo: float, hi: float, point: np.ndarray,
                 detail: str = ""):
        self.kind, self.joint, self.value, self.lo, self.hi = kind, joint, value, lo, hi
        self.point = np.asarray(point, float)
        where = np.round(self.point, 4).tolist()
        if kind is ReachFailure.UNREACHABLE:
            text = f"hitting point {where} is unreachable" + (f": {detail}" if detail else "")
        else:
            name = "q5" if joint == 5 else f"q{joint}"
            unit = "m" if joint == 5 else "rad"
            text = f"hitting point {where} needs {name} = {value:.4f} {unit}, outside its range [{lo:.4f}, {hi:.4f}]"
        super().__init__(text)

    @property
    def excess(self) -> float:
        """How far beyond the range the needed value is (rad, or m for q5); nan when unreachable."""
        if self.kind is ReachFailure.UNREACHABLE:
            return math.nan
        return max(self.lo - self.value, self.value - self.hi)


class Robot:
    """The WAM with bat: Pinocchio model (immutable) plus its limits profile.

    State lives in `pin.Data`; each Robot keeps one for its own queries, so a Robot is not shared
    between threads. All angles in rad, lengths in m, torques in N m.
    """

    def __init__(self, profile: LimitsProfile | str = "paper", urdf_path: Path = URDF_PATH,
                 params: dict | None = None):
        self.params = params if params is not None else load_params()
        self.limits = load_limits(profile) if isinstance(profile, str) else profile
        self.urdf_path = Path(urdf_path)
        self.model = pin.buildModelFromUrdf(str(self.urdf_path))
        self.model.armature = np.asarray(self.params["armature"], float)
        self.model.lowerPositionLimit = np.asarray(self.limits.position_min, float)
        self.model.upperPositionLimit = np.asarray(self.limits.position_max, float)
        self.model.velocityLimit = np.asarray(self.limits.velocity_max, float)
        self.model.effortLimit = np.asarray(self.limits.torque_max, float)
        self.data = self.model.createData()
        self.bat_frame = self.model.getFrameId(BAT_LINK)
        self.link_frames = [self.model.getFrameId(n) for n in LINK_NAMES]
        dh = self.params["dh"]
        self.upper_arm_length = float(dh[2]["d"])  # L_u: shoulder to elbow along z2, m
        self.elbow_offset = float(dh[2]["a"])  # a = a3 = -a4, m
        self.tool_d = float(self.params["tool"]["d"])  # flange along z4, m
        self.bat_length = float(self.params["bat"]["length"])
        self.bat_radius = float(self.params["bat"]["radius"])
        self.q_min = self.model.lowerPositionLimit.copy()
        self.q_max = self.model.upperPositionLimit.copy()
        # The q1..q4 and q5 ranges of the per-tick IK (rad, m).
        self._lo5 = np.append(self.q_min, float(self.limits.q5_min))
        self._hi5 = np.append(self.q_max, float(self.limits.q5_max))
        self._bat_offset = np.zeros(3)  # m, the bat point in the bat frame (bat_point_speed sets its z)

    # ---- forward kinematics -------------------------------------------------------------------
    def _update(self, q: np.ndarray) -> None:
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, float))

    def link_placements(self, q: np.ndarray) -> list[pin.SE3]:
        """World placements of the four link frames (URDF link frames)."""
        self._update(q)
        return [self.data.oMf[f].copy() for f in self.link_frames]

    def bat_placement(self, q: np.ndarray) -> pin.SE3:
        """World placement of the bat frame (flange, z along the bat)."""
        self._update(q)
        return self.data.oMf[self.bat_frame].copy()

    def bat_point(self, q: np.ndarray, q5: float) -> np.ndarray:
        """World position of the point at distance q5 along z4 from the DH frame-4 origin (l(q))."""
        self._update(q)
        m = self.data.oMf[self.bat_frame]
        return m.translation + (q5 - self.tool_d) * m.rotation[:, 2]

    def bat_axis(self, q: np.ndarray) -> np.ndarray:
        """Unit vector along the bat (z4) in the world."""
        self._update(q)
        return self.data.oMf[self.bat_frame].rotation[:, 2].copy()

    def bat_jacobian(self, q: np.ndarray, q5: float) -> np.ndarray:
        """3x5 Jacobian of bat_point with respect to (q1..q4, q5)."""
        q = np.asarray(q, float)
        j6 = pin.computeFrameJacobian(self.model, self.data, q, self.bat_frame, pin.LOCAL_WORLD_ALIGNED)
        m = self.data.oMf[self.bat_frame]
        offset = (q5 - self.tool_d) * m.rotation[:, 2]
        jac = np.empty((3, 5))
        jac[:, :4] = j6[:3] - pin.skew(offset) @ j6[3:]  # v_p = v_o + w x r
        jac[:, 4] = m.rotation[:, 2]
        return jac

    def bat_point_speed(self, q: np.ndarray, qd: np.ndarray, q5: float) -> float:
        """|d bat_point / dt| (m/s) at joint rates qd (rad/s), q5 fixed: |bat_jacobian(q, q5)[:, :4] qd|, compiled
        (it runs every tick of a swing). In the bat frame's own axes (Pinocchio's LOCAL Jacobian), where the point
        sits at (0, 0, q5 - d_tool): a speed is the same in any axes, and the frame's rotation is not read."""
        j6 = pin.computeFrameJacobian(self.model, self.data, np.asarray(q, float), self.bat_frame, pin.LOCAL)
        self._bat_offset[2] = q5 - self.tool_d
        return bat_point_speed(j6, self._bat_offset, np.asarray(qd, float))

    def bat_point_velocity(self, q: np.ndarray, qd: np.ndarray, world_p: np.ndarray) -> np.ndarray:
        """World velocity (m/s) of the bat-fixed point that is at `world_p` (m) at posture q, joint rates qd:
        v = v_o + w x (p - o) of the bat frame's origin o (Pinocchio, LOCAL_WORLD_ALIGNED)."""
        q, qd = np.asarray(q, float), np.asarray(qd, float)
        j6 = pin.computeFrameJacobian(self.model, self.data, q, self.bat_frame, pin.LOCAL_WORLD_ALIGNED)
        twist = j6 @ qd
        offset = np.asarray(world_p, float) - self.data.oMf[self.bat_frame].translation
        return twist[:3] + np.cross(twist[3:], offset)

    def q5_of_point(self, q: np.ndarray, world_p: np.ndarray) -> float:
        """The q5 (m along z4 from the DH frame-4 origin) of a world point's projection onto the bat's axis."""
        self._update(q)
        m = self.data.oMf[self.bat_frame]
        return float(self.tool_d + (np.asarray(world_p, float) - m.translation) @ m.rotation[:, 2])

    def elbow_point(self, q1: float, q2: float) -> np.ndarray:
        """r_SW: the elbow point on the upper-arm axis, L_u [cos q1 sin q2, sin q1 sin q2, cos q2]."""
        s2 = math.sin(q2)
        return self.upper_arm_length * np.array([math.cos(q1) * s2, math.sin(q1) * s2, math.cos(q2)])

    def upper_arm_rotation(self, q1: float, q2: float) -> np.ndarray:
        """T: rotation from Sigma_HT (DH frame 2) to the world, Rz(q1) Rx(-pi/2) Rz(q2) Rx(pi/2)."""
        c1, s1, c2, s2 = math.cos(q1), math.sin(q1), math.cos(q2), math.sin(q2)
        # Columns: x2, y2, z2 in world coordinates (derived by multiplying the four rotations).
        return np.array([[c1 * c2, -s1, c1 * s2],
                         [s1 * c2, c1, s1 * s2],
                         [-s2, 0.0, c2]])

    def forearm_vector(self, q3: float, q4: float, q5: float) -> np.ndarray:
        """r_HT in Sigma_HT: elbow point to the bat point (module docstring)."""
        a = self.elbow_offset
        rho = a * (1.0 - math.cos(q4)) + q5 * math.sin(q4)
        return np.array([rho * math.cos(q3), rho * math.sin(q3), a * math.sin(q4) + q5 * math.cos(q4)])

    # ---- dynamics (paper eq. 17) ----------------------------------------------------------------
    def inverse_dynamics(self, q, qd, qdd, armature: bool = True) -> np.ndarray:
        """tau = M(q) qdd + h(q, qd) + g(q), with the rotor inertia on the diagonal of M if `armature`."""
        q, qd, qdd = (np.asarray(v, float) for v in (q, qd, qdd))
        tau = pin.rnea(self.model, self.data, q, qd, qdd).copy()  # includes model.armature * qdd
        return tau if armature else tau - self.model.armature * qdd

    def mass_matrix(self, q, armature: bool = True) -> np.ndarray:
        """M(q), symmetric, with armature on the diagonal if `armature`."""
        m = pin.crba(self.model, self.data, np.asarray(q, float)).copy()  # full, armature included
        if not armature:
            m -= np.diag(self.model.armature)
        return m

    def gravity_torque(self, q) -> np.ndarray:
        """g(q)."""
        return pin.computeGeneralizedGravity(self.model, self.data, np.asarray(q, float)).copy()

    # ---- inverse kinematics (paper eqs. 12-14) --------------------------------------------------
    def postures(self, r_b: np.ndarray, q2: float) -> list[tuple[Branch, HittingPosture]]:
        """Every solution of l^-1 (eqs. 12, 14) for r_b with q2 fixed, one per branch, limits unchecked.

        Raises ReachError (UNREACHABLE) when r_b's x is beyond the elbow's reach."""
        base = self._shoulder_yaw(r_b, q2)
        found = []
        for shoulder in (1, -1):
            for elbow in (1, -1):
                c = self._hand_solution(r_b, shoulder * base, q2, elbow, check_limits=False)
                if c is not None:
                    found.append((Branch(shoulder, elbow), HittingPosture(c[:4], float(c[4]))))
        return found

    def _shoulder_yaw(self, r_b, q2: float) -> float:
        """|q1| of a hitting point (eq. 14 puts the elbow at the point's x): acos(x / (L_u sin q2)) in rad."""
        x = float(r_b[0])
        base = shoulder_yaw(x, float(q2), self.upper_arm_length)  # (the compiled tick's own l^-1: the same floats)
        if base == -1.0:  # (beyond the elbow's reach)
            reach = self.upper_arm_length * math.sin(q2)
            raise ReachError(ReachFailure.UNREACHABLE, 1, x, -abs(reach), abs(reach), np.asarray(r_b, float),
                             f"x is beyond the elbow's reach |x| <= L_u |sin q2| = {abs(reach):.4f} m "
                             f"(q2 = {q2:.4f} rad)")
        return base

    def hitting_posture(self, r_b: np.ndarray, q2: float, branch: Branch,
                        check_limits: bool = True) -> HittingPosture:
        """l^-1 (eqs. 12, 14) on one branch: the posture q1..q5 with q2 fixed and the forearm vector
        T r_HT orthogonal to e_x, so the elbow point shares the hitting point's x.

        q1 = branch.shoulder * acos(x_b / (L_u sin q2)), then l_HT^-1 on branch.elbow. The branch is
        never changed: a solution beyond a limit on it raises ReachError (JOINT_RANGE or Q5_RANGE, with
        the joint and how far), even when the other branch would be inside (it needs another swing)."""
        point = np.asarray(r_b, float)
        c = np.empty(5)  # (the compiled tick's own l^-1, arm_kinematics.hitting_solution: the same floats)
        status = hitting_solution(point, float(q2), float(branch.shoulder), self.upper_arm_length, self.elbow_offset,
                                  float(branch.elbow), self._lo5, self._hi5, check_limits, c)
        if status == OUT_OF_REACH:
            self._shoulder_yaw(point, q2)  # (raises the reach's ReachError, with its words)
        return self._posture_of(self._solution_of(status, c, point), point, branch.elbow)

    def hand_posture(self, r_b: np.ndarray, q1: float, q2: float, elbow: int,
                     check_limits: bool = True) -> HittingPosture:
        """l_HT^-1 (eq. 13): q3, q4, q5 that put the bat point at r_b given the shoulder q1, q2, on the
        elbow branch `elbow` (the sign of rho, module docstring).

        Raises ReachError when the solution is beyond a joint or the q5 range (if `check_limits`), or
        when the branch has no solution. Compiled (core/world/arm_kinematics.py): it runs every 1 ms tick."""
        return self._posture_of(self._hand_solution(r_b, q1, q2, elbow, check_limits), r_b, elbow)

    def _posture_of(self, c: np.ndarray | None, r_b, elbow: int) -> HittingPosture:
        """The posture of a solution c (5,), or ReachError when the elbow branch has none (c None)."""
        if c is None:
            raise ReachError(ReachFailure.UNREACHABLE, 5, math.nan, float(self._lo5[4]), float(self._hi5[4]),
                             np.asarray(r_b, float), f"the elbow branch {elbow:+d} has no solution (the point is "
                                                     "inside the elbow offset)")
        return HittingPosture(c[:4], float(c[4]))

    @property
    def hand_solution_constants(self) -> tuple[float, float, np.ndarray, np.ndarray]:
        """The arm's part of the compiled l_HT^-1 (arm_kinematics.hand_solution's upper_arm, a, lo5, hi5): the upper
        arm's length (m), the elbow offset (m) and the ranges of (q1..q4 rad, q5 m), for a kernel that calls it
        itself."""
        return self.upper_arm_length, self.elbow_offset, self._lo5, self._hi5

    def _hand_solution(self, r_b, q1: float, q2: float, elbow: int, check_limits: bool) -> np.ndarray | None:
        """(q1, q2, q3, q4, q5) of eq. 13 on the elbow branch `elbow`, None when it has none; ReachError naming the
        coordinate (1-5, 5 = q5) furthest beyond its range, if `check_limits`."""
        point = np.asarray(r_b, float)
        c = np.empty(5)
        status = hand_solution(point, float(q1), float(q2), self.upper_arm_length, self.elbow_offset, float(elbow),
                               self._lo5, self._hi5, check_limits, c)
        return self._solution_of(status, c, point)

    def _solution_of(self, status: int, c: np.ndarray, point: np.ndarray) -> np.ndarray | None:
        """A compiled l_HT^-1's solution c (5,) by its status: c, None when the branch has none, or ReachError naming
        the coordinate (1-5, 5 = q5) furthest beyond its range."""
        if status == NO_SOLUTION:
            return None
        if status != WITHIN_LIMITS:
            kind = ReachFailure.Q5_RANGE if status == 4 else ReachFailure.JOINT_RANGE
            raise ReachError(kind, status + 1, float(c[status]), float(self._lo5[status]), float(self._hi5[status]),
                             point.copy())
        return c

    def branch_of(self, q: np.ndarray, q5: float) -> Branch:
        """The branch a posture lies on, computed from the posture itself: the sign of q1 and of
        rho = a (1 - cos q4) + q5 sin q4 (q1 = 0 or rho = 0 count as +1)."""
        a = self.elbow_offset
        rho = a * (1.0 - math.cos(float(q[3]))) + q5 * math.sin(float(q[3]))
        return Branch(1 if q[0] >= 0 else -1, 1 if rho >= 0 else -1)

    # ---- description ----------------------------------------------------------------------------
    @cached_property
    def reach(self) -> float:
        """Shoulder to the far end of the bat with the arm straight (m), for the printout."""
        straight = np.zeros(N_JOINTS)
        return float(np.linalg.norm(self.bat_point(straight, self.tool_d + self.bat_length)))

    @property
    def joint_names(self) -> tuple[str, ...]:
        return JOINT_NAMES
