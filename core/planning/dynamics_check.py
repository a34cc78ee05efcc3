"""Limit checks of planned joint trajectories against the arm's dynamics (paper eqs. 15-17).

Each sample (q, qd, qdd) gives the joint torque tau = M(q) qdd + h(q, qd) + g(q) with rotor inertia, and is compared
with the limits profile: position range, |qd| <= omega_max, |tau| <= tau_max, and the J2/J3 motor coupling
|tau2|/56.5 + |tau3|/33.63 <= motor maximum. "Usage" is value / limit (1.0 = at the limit); a violation is usage
above `limit_fraction`.

The torques are the recursive Newton-Euler algorithm (Featherstone's, as Pinocchio's `rnea` runs it) compiled with
numba over the model Pinocchio builds from the URDF: its joints' axes, parents and placements, its bodies' inertias,
its armature and its gravity, read through Pinocchio's public Python API once per checker (`rnea_model`). The check
runs every 1 ms tick inside the compiled swing tick, where a Python call of `pin.rnea` per sample cannot go; the
tests hold `rnea_torques` to `pin.rnea` to rounding (and tests/test_kernels.py the usage rows to numpy lines). The
check's common case (nothing wrong) is one compiled call: the torques, the per-sample usages kept as rows, and the
running peaks, reduced to the `usage` only when someone asks. Only a check that finds something builds its
violations in Python.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from functools import cache

import numpy as np
import pinocchio as pin

from ..compile_cache import njit  # numba's, its cache once per machine
from ..world.robot import Robot

# J2/J3 joint-to-motor torque coefficients of the cable differential (facts §4: btclient j2mt).
J2_MOTOR_RATIO = 56.5
J3_MOTOR_RATIO = 33.63

# The RNEA's model, one record per joint (in Pinocchio's order, parents first): the axis of its revolute joint in
# its own frame (0, 1, 2: x, y, z), its parent's index in this array (-1: the universe), its placement in the
# parent's frame (rotation, translation m), and its body's mass (kg), centre of mass (m, in the joint's frame),
# rotational inertia about the centre of mass (kg m^2) and rotor inertia (armature, kg m^2).
JOINT = np.dtype([("axis", np.int64), ("parent", np.int64), ("rotation", np.float64, (3, 3)),
                  ("translation", np.float64, 3), ("mass", np.float64), ("lever", np.float64, 3),
                  ("inertia", np.float64, (3, 3)), ("armature", np.float64)], align=True)
_AXES = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2}


@cache
def limits_dtype(nv: int) -> np.dtype:
    """The check's limits and running peaks for nv joints, one record: gravity (3, m/s^2), scale (2 nv: 1 / omega_max
    then 1 / tau_max), j23 (2 nv: the J2/J3 motor share's weights on a usage row), q_min, q_max (nv, rad), v_step
    (nv, rad/s: the speed the command may step at), fraction (the usage allowed), and the peaks a recorded check
    updates: peak_rows (2 nv + 1 usages) and min_margin (nv, rad)."""
    return np.dtype([("gravity", np.float64, 3), ("scale", np.float64, 2 * nv), ("j23", np.float64, 2 * nv),
                     ("q_min", np.float64, nv), ("q_max", np.float64, nv), ("v_step", np.float64, nv),
                     ("fraction", np.float64), ("peak_rows", np.float64, 2 * nv + 1),
                     ("min_margin", np.float64, nv)], align=True)


def rnea_model(model: pin.Model) -> tuple[np.ndarray, np.ndarray]:
    """(joints, gravity): the records of `model`'s joints (JOINT) and its gravity (3, m/s^2), each number as
    Pinocchio holds it. Raises ValueError for a joint that is not revolute about its own x, y or z axis (the WAM's
    are), or a model whose configuration is not one angle per joint."""
    kinds = [model.joints[i].shortname() for i in range(1, model.njoints)]  # joint 0 is the universe
    unknown = sorted({k for k in kinds if k not in _AXES})
    if unknown or model.nq != len(kinds) or model.nv != len(kinds):
        raise ValueError(f"the dynamics check's RNEA takes revolute joints about x, y or z ({', '.join(_AXES)}), "
                         f"one angle each; the model has {', '.join(unknown) or f'nq {model.nq}, nv {model.nv}'}")
    joints = np.zeros(len(kinds), JOINT)
    for i, kind in enumerate(kinds):
        placement, inertia = model.jointPlacements[i + 1], model.inertias[i + 1]
        joints[i] = (_AXES[kind], int(model.parents[i + 1]) - 1, placement.rotation, placement.translation,
                     inertia.mass, inertia.lever, inertia.inertia, float(model.armature[i]))
    return joints, np.array(model.gravity.linear, float)


@njit(cache=True)
def _cross(a, b, out):
    """out = a x b (3-vectors; out must not alias a or b)."""
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


def rnea_work(nv: int) -> np.ndarray:
    """rnea_torques' scratch for nv joints."""
    return np.zeros((nv + 1, 30))


@njit(cache=True)
def rnea_torques(joints, gravity, q, qd, qdd, tau, work):
    """tau = M(q) qdd + h(q, qd) + g(q) + armature qdd (N m, (nv,)) for one sample (rad, rad/s, rad/s^2, (nv,)):
    Featherstone's recursive Newton-Euler algorithm over `joints` (JOINT records) in the gravity (3, m/s^2), with
    spatial vectors (linear, angular) in each body's frame, as Pinocchio's rnea. `work` (rnea_work) is scratch: per
    body its rotation to the parent's frame (9), its velocity (6), acceleration (6) and force (6); a last row of
    3-vectors."""
    n = joints.shape[0]
    v, h, tmp = work[n, 0:3], work[n, 3:9], work[n, 9:12]
    for i in range(n):
        jt = joints[i]
        axis = jt.axis
        a1, a2 = (axis + 1) % 3, (axis + 2) % 3  # right-handed: a rotation by +q turns a1 toward a2
        c, s = math.cos(q[i]), math.sin(q[i])
        rot, vel, acc, force = work[i, 0:9], work[i, 9:15], work[i, 15:21], work[i, 21:27]
        for r in range(3):  # R = R_placement R_axis(q), row-major
            rot[r * 3 + axis] = jt.rotation[r, axis]
            rot[r * 3 + a1] = jt.rotation[r, a1] * c + jt.rotation[r, a2] * s
            rot[r * 3 + a2] = jt.rotation[r, a2] * c - jt.rotation[r, a1] * s
        p = jt.translation
        # the parent's velocity and acceleration in this body's frame, (R^T (v - p x w), R^T w); the universe's
        # acceleration is -gravity (gravity as a fictitious upward acceleration)
        for part in range(2):
            out = vel if part == 0 else acc
            if jt.parent < 0:
                for k in range(3):
                    v[k] = -gravity[k] if part == 1 else 0.0
                w0, w1, w2 = 0.0, 0.0, 0.0
            else:
                par = work[jt.parent, 9:15] if part == 0 else work[jt.parent, 15:21]
                w0, w1, w2 = par[3], par[4], par[5]
                v[0] = par[0] - (p[1] * w2 - p[2] * w1)
                v[1] = par[1] - (p[2] * w0 - p[0] * w2)
                v[2] = par[2] - (p[0] * w1 - p[1] * w0)
            for k in range(3):
                out[k] = rot[k] * v[0] + rot[3 + k] * v[1] + rot[6 + k] * v[2]
                out[3 + k] = rot[k] * w0 + rot[3 + k] * w1 + rot[6 + k] * w2
        vel[3 + axis] += qd[i]
        # a = a_parent + v x (S qd) + S qdd, with S qd = (0, e_axis qd): (v_lin x e qd, w x e qd)
        for o in (0, 3):
            acc[o + a1] += vel[o + a2] * qd[i]
            acc[o + a2] -= vel[o + a1] * qd[i]
        acc[3 + axis] += qdd[i]
        # f = I a + v x* (I v), with I (lin, ang) = (m (lin - c x ang), I_c ang + c x m (lin - c x ang))
        for part in range(2):
            x = acc if part == 0 else vel
            _cross(jt.lever, x[3:6], tmp)
            for k in range(3):
                h[k] = jt.mass * (x[k] - tmp[k])
            _cross(jt.lever, h[0:3], tmp)
            for k in range(3):
                h[3 + k] = jt.inertia[k, 0] * x[3] + jt.inertia[k, 1] * x[4] + jt.inertia[k, 2] * x[5] + tmp[k]
            if part == 0:
                for k in range(6):
                    force[k] = h[k]
            else:  # v x* h = (w x h_lin, w x h_ang + v_lin x h_lin)
                _cross(vel[3:6], h[0:3], tmp)
                for k in range(3):
                    force[k] += tmp[k]
                _cross(vel[3:6], h[3:6], tmp)
                for k in range(3):
                    force[3 + k] += tmp[k]
                _cross(vel[0:3], h[0:3], tmp)
                for k in range(3):
                    force[3 + k] += tmp[k]
    for i in range(n - 1, -1, -1):
        jt = joints[i]
        f = work[i, 21:27]
        tau[i] = f[3 + jt.axis] + jt.armature * qdd[i]
        if jt.parent >= 0:  # the body's force in the parent's frame, (R f, R n + p x R f), added to the parent's
            rot, dst = work[i, 0:9], work[jt.parent, 21:27]
            for k in range(3):
                v[k] = rot[3 * k] * f[0] + rot[3 * k + 1] * f[1] + rot[3 * k + 2] * f[2]
                dst[3 + k] += rot[3 * k] * f[3] + rot[3 * k + 1] * f[4] + rot[3 * k + 2] * f[5]
            for k in range(3):
                dst[k] += v[k]
            _cross(jt.translation, v, tmp)
            for k in range(3):
                dst[3 + k] += tmp[k]


@njit(cache=True)
def check_samples(joints, limits, values, k, q_prev, dt, record, scratch, work):
    """The check of k samples, values' first k rows (q, qd, qdd of the nv joints in columns [0, nv), [nv, 2 nv),
    [2 nv, 3 nv): rad, rad/s, rad/s^2), against `limits` (a one-record array of limits_dtype(nv)). Into scratch's
    first k rows: the torques (rnea_torques, N m) in columns [0, nv), the usage rows (|qd| / omega_max,
    |tau| / tau_max, the J2/J3 motor share) in [nv, 3 nv + 1), the margins to the nearest stop (rad) in
    [3 nv + 1, 4 nv + 1); with `record`, the running peaks in `limits`. True when nothing breaks a limit: every
    usage <= fraction, every margin >= 0, and the first sample's step from q_prev (nv, rad) within v_step dt (s)
    (pass q[0] as q_prev for no step check). A peak is Python's max of two floats (the first unless the second
    compares greater), so a NaN is never taken into it."""
    lim = limits[0]
    nv = joints.shape[0]
    width, m0 = 2 * nv + 1, 3 * nv + 1
    if values.shape[1] < 3 * nv or scratch.shape[0] < k or scratch.shape[1] < 4 * nv + 1 or q_prev.shape[0] != nv:
        raise ValueError("check_samples: values need q, qd, qdd columns, the scratch room for every sample")
    fine = True
    for i in range(k):
        tau = scratch[i, 0:nv]
        rnea_torques(joints, lim.gravity, values[i, 0:nv], values[i, nv:2 * nv], values[i, 2 * nv:3 * nv], tau,
                     work)
        for j in range(nv):
            scratch[i, nv + j] = abs(values[i, nv + j]) * lim.scale[j]
            scratch[i, 2 * nv + j] = abs(tau[j]) * lim.scale[nv + j]
        share = 0.0
        for j in range(2 * nv):
            share += scratch[i, nv + j] * lim.j23[j]  # (each product rounded, then the sum)
        scratch[i, 3 * nv] = share
        for j in range(nv):
            low, high = values[i, j] - lim.q_min[j], lim.q_max[j] - values[i, j]
            scratch[i, m0 + j] = high if high < low else low
            fine = fine and scratch[i, m0 + j] >= 0.0
        for j in range(width):
            u = scratch[i, nv + j]
            fine = fine and u <= lim.fraction
            if record and u > lim.peak_rows[j]:
                lim.peak_rows[j] = u
        if record:
            for j in range(nv):
                if scratch[i, m0 + j] < lim.min_margin[j]:
                    lim.min_margin[j] = scratch[i, m0 + j]
    if k > 0:
        for j in range(nv):
            fine = fine and abs(values[0, j] - q_prev[j]) <= lim.v_step[j] * dt
    return fine


class ViolationKind(StrEnum):
    """Which limit of eq. 15 (or of the servo) a sample breaks."""

    POSITION = "position"  # a joint beyond its stop
    VELOCITY = "velocity"  # |qd| > omega_max
    TORQUE = "torque"  # |tau| > tau_max (eq. 17 with rotor inertia)
    J23_MOTOR = "j23_motor"  # the J2/J3 cable differential's motors, |tau2|/56.5 + |tau3|/33.63 > their maximum
    COMMAND_STEP = "command_step"  # the command jumped faster than omega_max between two ticks

    @property
    def unit(self) -> str:
        return {"position": "rad", "velocity": "rad/s", "torque": "N m", "j23_motor": "N m (motor)",
                "command_step": "rad/s"}[self.value]


@dataclass(frozen=True)
class Violation:
    """A limit exceeded at time `t` (s): `kind` of `joint` (1-based; 0 for the J2/J3 coupling), the
    value there and the limit it broke (in kind.unit)."""

    t: float
    joint: int
    kind: ViolationKind
    value: float
    limit: float

    def describe(self) -> str:
        """One line: what, where, by how much."""
        who = "J2/J3 motors" if self.joint == 0 else f"J{self.joint}"
        return (f"{who} {self.kind} {self.value:+.3f} {self.kind.unit} beyond its limit {self.limit:.3f} "
                f"at t = {self.t:.3f} s")


@dataclass(frozen=True)
class Usage:
    """Peaks over everything checked since the last reset."""

    velocity: np.ndarray  # (4,) peak |qd| / omega_max
    torque: np.ndarray  # (4,) peak |tau| / tau_max
    peak_torque: np.ndarray  # (4,) N m, peak |tau|
    position_margin: np.ndarray  # (4,) rad, smallest distance to a stop (< 0: beyond it)
    j23_motor: float  # peak coupled M2/M3 motor torque / its maximum

    def worst(self) -> float:
        """The largest velocity/torque/coupling usage."""
        return float(max(self.velocity.max(), self.torque.max(), self.j23_motor))


class DynamicsChecker:
    """Checks samples of a joint trajectory against a Robot's limits; keeps peaks and violations. The dynamics are
    the robot model's as it is when the checker is built (`rnea_model` reads it then)."""

    def __init__(self, robot: Robot, limit_fraction: float = 1.0):
        self.robot = robot
        self.limit_fraction = float(limit_fraction)
        lim = robot.limits
        self.q_min = np.asarray(lim.position_min, float)
        self.q_max = np.asarray(lim.position_max, float)
        self.v_max = np.asarray(lim.velocity_max, float)
        self.tau_max = np.asarray(lim.torque_max, float)
        self.j23_max = lim.j23_motor_torque_max
        self.joints, gravity = rnea_model(robot.model)
        nv = self.nv = self.joints.shape[0]
        # the check's limits and running peaks, one record (the compiled check reads and updates it in place)
        self.limits = np.zeros(1, limits_dtype(nv))
        record = self.limits[0]
        record["gravity"] = gravity
        record["scale"] = np.concatenate((1.0 / self.v_max, 1.0 / self.tau_max))
        if self.j23_max is not None:  # the J2/J3 motor share, weights on the usage row's tau2, tau3 columns
            record["j23"][nv + 1:nv + 3] = self.tau_max[1:3] / (np.array([J2_MOTOR_RATIO, J3_MOTOR_RATIO])
                                                                  * self.j23_max)
        record["q_min"], record["q_max"] = self.q_min, self.q_max
        record["v_step"] = self.limit_fraction * self.v_max
        record["fraction"] = self.limit_fraction
        self.work = rnea_work(nv)
        self.scratch = np.zeros((0, 4 * nv + 1))
        self.reserve(64)
        self.reset()

    def reserve(self, k: int) -> None:
        """Scratch for checks of up to k samples (allocated once, grown for a longer check): per sample the torques,
        the usage rows and the stop margins (check_samples' layout), which a compiled caller reads anew each call."""
        if k > self.scratch.shape[0]:
            self.scratch = np.zeros((k, 4 * self.nv + 1))

    def reset(self) -> None:
        """Forget peaks and violations (a new trial)."""
        self.violations: list[Violation] = []
        self.limits["peak_rows"] = 0.0
        self.limits["min_margin"] = np.inf
        self._recorded = 0

    @property
    def usage(self) -> Usage:
        """Peak usages over every sample checked since reset."""
        nv = self.nv
        if not self._recorded:
            zeros = np.zeros(nv)
            return Usage(zeros, zeros.copy(), zeros.copy(), np.full(nv, np.inf), 0.0)
        rows, margin = self.limits["peak_rows"][0].copy(), self.limits["min_margin"][0].copy()
        return Usage(rows[:nv], rows[nv:2 * nv], rows[nv:2 * nv] * self.tau_max, margin, float(rows[2 * nv]))

    def check_many(self, times: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                   record: bool = True, q_prev: np.ndarray | None = None, dt: float = 0.0,
                   time_offset: float = 0.0) -> list[Violation]:
        """Check samples (one per row, times in s, each plus `time_offset` s in the violations: the 1 kHz check
        passes swing times and the swing's start, added only when there is something to report); return the
        violations found, the first per joint and kind, in time order (recorded, and counted in the peaks, only if
        `record`).

        With `q_prev` (the previous tick's command), the first row's jump from it, (q - q_prev) / dt,
        is checked against omega_max as kind "command_step": the paper's HT quintic is a direct
        function of the estimate, so a jump of the estimate jumps q_d itself, which qd does not show.
        """
        k = q.shape[0]
        self.reserve(k)
        values = np.concatenate((q, qd, qdd), axis=1)
        # eq. 17 with rotor inertia into the torques, |qd| / omega_max, |tau| / tau_max and the J2/J3 share into the
        # rows, the margins to the stops (rad, < 0 beyond one)
        fine = check_samples(self.joints, self.limits, values, k, q_prev if q_prev is not None else values[0, :self.nv],
                             dt, record, self.scratch, self.work)
        return self.checked(times, q, qd, fine, record, q_prev, dt, time_offset)

    def counted(self, k: int) -> None:
        """`checked` for a recorded check of k samples by a compiled caller that found nothing (the swing ticks'
        common case): the samples counted, nothing else to do."""
        self._recorded += k

    def checked(self, times: np.ndarray, q: np.ndarray, qd: np.ndarray, fine: bool, record: bool = True,
                q_prev: np.ndarray | None = None, dt: float = 0.0, time_offset: float = 0.0) -> list[Violation]:
        """check_many's end, after its samples (the rows of q, qd) went through the check, here or in a compiled
        caller (polynomial_tick, which checks recorded, with the command's step) with the
        verdict `fine`: the samples counted, and the violations, if any, found from the check's scratch (and
        recorded)."""
        k = q.shape[0]
        if record:  # a plan only looked at (and maybe refused) leaves no trace in the peaks
            self.counted(k)
        if fine:
            return []  # the common case: nothing to report
        # the rare case, for the report
        step = None if q_prev is None else (q[0] - q_prev) / dt
        nv, scratch = self.nv, self.scratch[:k].copy()
        found = self._violations(times + time_offset, q, qd, scratch[:, :nv], scratch[:, 3 * nv + 1:],
                                 scratch[:, nv:3 * nv + 1], step)
        if record:
            self.violations.extend(found)
        return found

    def _violations(self, times, q, qd, tau, margin, rows, step) -> list[Violation]:
        f = self.limit_fraction
        found: dict[tuple[int, ViolationKind], Violation] = {}

        def first(mask: np.ndarray, kind: ViolationKind, values: np.ndarray, limits: np.ndarray) -> None:
            for j in range(mask.shape[1]):
                hits = np.flatnonzero(mask[:, j])
                if hits.size:
                    i = hits[0]
                    found.setdefault((j + 1, kind), Violation(float(times[i]), j + 1, kind,
                                                              float(values[i, j]), float(limits[i, j])))

        first(margin < 0.0, ViolationKind.POSITION, q, np.where(q < self.q_min, self.q_min, self.q_max))
        nv = self.nv
        first(rows[:, :nv] > f, ViolationKind.VELOCITY, qd, np.broadcast_to(f * self.v_max, q.shape))
        first(rows[:, nv:2 * nv] > f, ViolationKind.TORQUE, tau, np.broadcast_to(f * self.tau_max, q.shape))
        if self.j23_max is not None:
            hits = np.flatnonzero(rows[:, 2 * nv] > f)
            if hits.size:
                i = hits[0]
                found[(0, ViolationKind.J23_MOTOR)] = Violation(float(times[i]), 0, ViolationKind.J23_MOTOR,
                                                    float(rows[i, 2 * nv] * self.j23_max), f * self.j23_max)
        if step is not None:
            limit = f * self.v_max
            for j in np.flatnonzero(np.abs(step) > limit):
                found[(int(j) + 1, ViolationKind.COMMAND_STEP)] = Violation(float(times[0]), int(j) + 1,
                                                                             ViolationKind.COMMAND_STEP,
                                                                float(step[j]), float(limit[j]))
        return sorted(found.values(), key=lambda v: (v.t, v.joint))

