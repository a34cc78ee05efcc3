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
from functools import cached_property
from importlib.resources import files
from pathlib import Path

import numpy as np
import pinocchio as pin
from pydantic import BaseModel, ConfigDict, field_validator, model_validator

from batbot.core.errors import DomainError, InputError, load_toml_model
from batbot.core.robot_urdf import BAT_LINK, JOINT_NAMES, LINK_NAMES

N_JOINTS = 4
DATA_DIR = Path(str(files("batbot.data")))
ROBOT_DIR = DATA_DIR / "robot"
PARAMS_PATH = ROBOT_DIR / "wam4.toml"
URDF_PATH = ROBOT_DIR / "wam4_bat.urdf"
LIMITS_DIR = ROBOT_DIR / "limits"
EX = np.array([1.0, 0.0, 0.0])


def finite_vector(value: list[float], n: int = N_JOINTS) -> list[float]:
    """A validator for config lists: exactly n finite numbers (n = 4: J1..J4)."""
    if len(value) != n:
        raise ValueError(f"needs {n} values{' (J1..J4)' if n == N_JOINTS else ''}, got {len(value)}")
    if not all(math.isfinite(v) for v in value):
        raise ValueError(f"every value must be finite, got {value}")
    return value


class LimitsProfile(BaseModel):
    """Joint limits of one arm (paper eq. 15) plus the virtual joint q5. Immutable; SI units, radians."""

    model_config = ConfigDict(frozen=True, extra="forbid")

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
        # Plain floats for the per-tick IK: q1..q4 and q5 ranges, and the middle of q1..q4.
        self._lo5 = [*map(float, self.q_min), float(self.limits.q5_min)]
        self._hi5 = [*map(float, self.q_max), float(self.limits.q5_max)]
        self._mid4 = [(a + b) / 2 for a, b in zip(self._lo5[:4], self._hi5[:4], strict=True)]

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
    def hand_posture(self, r_b: np.ndarray, q1: float, q2: float, q_ref: np.ndarray | None = None,
                     check_limits: bool = True) -> HittingPosture:
        """l_HT^-1 (eq. 13): q3, q4, q5 that put the bat point at r_b given the shoulder q1, q2.

        Up to two branches exist (rho > 0, or rho < 0 with q3 turned by pi); the one inside the
        limits and nearest q_ref (default: the middle of the ranges) is returned. Raises DomainError
        when none is inside the limits (joint or q5 range). Scalar math only: it runs every 1 ms tick.
        """
        # The rho < 0 branch always exists ((-|rho| - a)^2 >= a^2), so there is always a candidate.
        return self._pick(self._hand_candidates(r_b, q1, q2), r_b, q_ref, check_limits)

    def _hand_candidates(self, r_b, q1: float, q2: float) -> list[tuple]:
        """Every (q1, q2, q3, q4, q5) solving eq. 13 for the shoulder at (q1, q2), limits unchecked."""
        x, y, z = float(r_b[0]), float(r_b[1]), float(r_b[2])
        c1, s1, c2, s2 = math.cos(q1), math.sin(q1), math.cos(q2), math.sin(q2)
        # v = T^T (r_b - r_SW), with T's columns x2, y2, z2 (upper_arm_rotation) and r_SW = L_u z2.
        vx = c1 * c2 * x + s1 * c2 * y - s2 * z
        vy = -s1 * x + c1 * y
        vz = c1 * s2 * x + s1 * s2 * y + c2 * z - self.upper_arm_length
        a = self.elbow_offset
        rho_abs = math.hypot(vx, vy)
        candidates = []
        for sign in (1.0, -1.0):
            rho = sign * rho_abs
            q3 = math.atan2(sign * vy, sign * vx) if rho_abs > 1e-12 else 0.0
            w_sq = (rho - a) ** 2 + vz * vz
            if w_sq < a * a:
                continue
            q5 = math.sqrt(w_sq - a * a)
            q4 = math.remainder(math.atan2(rho - a, vz) + math.atan2(a, q5), 2 * math.pi)
            candidates.append((q1, q2, q3, q4, q5))
        return candidates

    def hitting_posture(self, r_b: np.ndarray, q2: float, q_ref: np.ndarray | None = None,
                        check_limits: bool = True) -> HittingPosture:
        """l^-1 (eqs. 12, 14): the whole posture q1..q5 with q2 fixed and the forearm vector
        T r_HT orthogonal to e_x, so the elbow point shares the hitting point's x.

        q1 = +/- acos(x_b / (L_u sin q2)); every branch is solved with l_HT^-1 and the one inside
        the limits nearest q_ref is returned. Raises DomainError if none exists.
        """
        r_b = np.asarray(r_b, float)
        reach = self.upper_arm_length * math.sin(q2)
        if abs(reach) < 1e-12 or abs(r_b[0] / reach) > 1.0:
            raise DomainError(f"hitting point x = {r_b[0]:.4f} m is beyond the elbow's reach in x, "
                              f"|x| <= L_u |sin q2| = {abs(reach):.4f} m (q2 = {q2:.4f} rad)")
        base = math.acos(r_b[0] / reach)
        candidates = []
        for q1 in (base, -base):
            candidates.extend(self._hand_candidates(r_b, q1, q2))
        return self._pick(candidates, r_b, q_ref, check_limits)

    def _pick(self, candidates: list[tuple], r_b, q_ref, check_limits: bool) -> HittingPosture:
        """The candidate inside the limits nearest q_ref (plain loops: this runs every 1 ms tick)."""
        lo, hi = self._lo5, self._hi5
        ref = self._mid4 if q_ref is None else [float(v) for v in q_ref[:4]]
        best, best_distance = None, math.inf
        worst_case = (math.inf, 0, None)  # (smallest excess over the candidates, its joint, the candidate)
        for c in candidates:
            excess, joint = -math.inf, 0  # the largest excursion beyond a limit, and its joint
            for j in range(5):
                e = max(lo[j] - c[j], c[j] - hi[j])
                if e > excess:
                    excess, joint = e, j
            if excess < worst_case[0]:
                worst_case = (excess, joint, c)
            if excess > 1e-12 and check_limits:
                continue
            distance = (c[0] - ref[0]) ** 2 + (c[1] - ref[1]) ** 2 + (c[2] - ref[2]) ** 2 + (c[3] - ref[3]) ** 2
            if distance < best_distance:
                best, best_distance = c, distance
        if best is None and worst_case[2] is None:
            raise DomainError(f"hitting point {np.round(np.asarray(r_b, float), 4).tolist()} has no posture")
        if best is None:
            _, j, c = worst_case
            raise DomainError(f"hitting point {np.round(np.asarray(r_b, float), 4).tolist()} needs "
                              f"q{j + 1} = {c[j]:.4f}, outside its range [{lo[j]:.4f}, {hi[j]:.4f}]")
        return HittingPosture(np.array(best[:4]), float(best[4]))

    # ---- description ----------------------------------------------------------------------------
    @cached_property
    def reach(self) -> float:
        """Shoulder to the far end of the bat with the arm straight (m), for the printout."""
        straight = np.zeros(N_JOINTS)
        return float(np.linalg.norm(self.bat_point(straight, self.tool_d + self.bat_length)))

    @property
    def joint_names(self) -> tuple[str, ...]:
        return JOINT_NAMES
