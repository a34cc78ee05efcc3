"""Limit checks of planned joint trajectories against the arm's dynamics (paper eqs. 15-17).

Each sample (q, qd, qdd) gives the joint torque tau = M(q) qdd + h(q, qd) + g(q) with rotor inertia
(Pinocchio's RNEA), and is compared with the limits profile: position range, |qd| <= omega_max,
|tau| <= tau_max, and the J2/J3 motor coupling |tau2|/56.5 + |tau3|/33.63 <= motor maximum.
"Usage" is value / limit (1.0 = at the limit); a violation is usage above `limit_fraction`.

The check runs every 1 ms tick, so its common case (nothing wrong) is one call of C++ (dynamics_glue.cpp): the
torques and the per-sample usages of all its samples, kept as rows, and the running peaks, reduced to the `usage`
only when someone asks. Only a check that finds something builds its violations in Python.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np
import pinocchio as pin

from ..world.robot import Robot
from ._dynamics_glue import Rnea, SampleCheck

# J2/J3 joint-to-motor torque coefficients of the cable differential (facts §4: btclient j2mt).
J2_MOTOR_RATIO = 56.5
J3_MOTOR_RATIO = 33.63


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


def compiled_rnea(model: pin.Model) -> Rnea:
    """Pinocchio's RNEA of `model` from C++ (core/planning/dynamics_glue.cpp): the model rebuilt there from its joints'
    kinds, parents and placements, its bodies' inertias, its armature and its gravity, each number as it is, so that
    `Rnea.torques` gives pin.rnea's torques bit for bit, for many samples in one call."""
    joints = range(1, model.njoints)  # joint 0 is the universe
    return Rnea(kinds=[model.joints[i].shortname() for i in joints], parents=[int(model.parents[i]) for i in joints],
                placements=np.array([model.jointPlacements[i].homogeneous for i in joints]),
                masses=np.array([model.inertias[i].mass for i in joints]),
                levers=np.array([model.inertias[i].lever for i in joints]),
                inertias=np.array([model.inertias[i].inertia for i in joints]),
                armature=np.asarray(model.armature, float), gravity=np.asarray(model.gravity.linear, float))


class DynamicsChecker:
    """Checks samples of a joint trajectory against a Robot's limits; keeps peaks and violations. The dynamics are
    the robot model's as it is when the checker is built (its C++ check rebuilds it then: `compiled_rnea`)."""

    def __init__(self, robot: Robot, limit_fraction: float = 1.0):
        self.robot = robot
        self.limit_fraction = float(limit_fraction)
        lim = robot.limits
        self.q_min = np.asarray(lim.position_min, float)
        self.q_max = np.asarray(lim.position_max, float)
        self.v_max = np.asarray(lim.velocity_max, float)
        self.tau_max = np.asarray(lim.torque_max, float)
        self.j23_max = lim.j23_motor_torque_max
        # One row of usage per sample: |qd| / omega_max (4), |tau| / tau_max (4), J2/J3 motor share (1).
        j23 = (np.zeros(2) if self.j23_max is None else
               self.tau_max[1:3] / (np.array([J2_MOTOR_RATIO, J3_MOTOR_RATIO]) * self.j23_max))
        self._scale = np.concatenate((1.0 / self.v_max, 1.0 / self.tau_max))
        self._j23_weights = np.zeros(8)
        self._j23_weights[5:7] = j23  # applied to the usage row: tau2, tau3 columns
        self._peak_rows = np.zeros(9)  # the largest usage row entries recorded (reset in place: the check holds it)
        self._min_margin = np.full(4, np.inf)  # rad, the smallest margins recorded (the same)
        self._check = SampleCheck(compiled_rnea(robot.model), self._scale, self._j23_weights, self.q_min, self.q_max,
                                  self.limit_fraction, self.limit_fraction * self.v_max, self._peak_rows,
                                  self._min_margin)
        self.check_address = self._check.address  # for a compiled caller of the check (kernels.sample_check)
        self._tau_buf = np.zeros((0, 4))
        self.reserve(64)
        self.reset()

    def reserve(self, k: int) -> None:
        """Scratch for checks of up to k samples (allocated once, grown for a longer check): torques, usage rows and
        stop margins, also as `scratch` (tau, rows, margin) for a compiled caller, which reads it anew each call."""
        if k > self._tau_buf.shape[0]:
            self._tau_buf, self._rows_buf, self._margin_buf = np.zeros((k, 4)), np.zeros((k, 9)), np.zeros((k, 4))
            self.scratch = (self._tau_buf, self._rows_buf, self._margin_buf)

    def reset(self) -> None:
        """Forget peaks and violations (a new trial)."""
        self.violations: list[Violation] = []
        self._peak_rows[:] = 0.0
        self._min_margin[:] = np.inf
        self._recorded = 0

    @property
    def usage(self) -> Usage:
        """Peak usages over every sample checked since reset."""
        if not self._recorded:
            zeros = np.zeros(4)
            return Usage(zeros, zeros.copy(), zeros.copy(), np.full(4, np.inf), 0.0)
        rows, margin = self._peak_rows.copy(), self._min_margin.copy()
        return Usage(rows[:4], rows[4:8], rows[4:8] * self.tau_max, margin, float(rows[8]))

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
        # eq. 17 with rotor inertia into the torques, |qd| / omega_max, |tau| / tau_max and the J2/J3 share into the
        # rows, the margins to the stops (rad, < 0 beyond one)
        fine = self._check.check(q, qd, qdd, q_prev if q_prev is not None else q[0], dt, record, self._tau_buf,
                                 self._rows_buf, self._margin_buf)
        return self.checked(times, q, qd, fine, record, q_prev, dt, time_offset)

    def counted(self, k: int) -> None:
        """`checked` for a recorded check of k samples by a compiled caller that found nothing (the swing ticks'
        common case): the samples counted, nothing else to do."""
        self._recorded += k

    def checked(self, times: np.ndarray, q: np.ndarray, qd: np.ndarray, fine: bool, record: bool = True,
                q_prev: np.ndarray | None = None, dt: float = 0.0, time_offset: float = 0.0) -> list[Violation]:
        """check_many's end, after its samples (the rows of q, qd) went through the check, here or in a compiled
        caller (kernels.polynomial_tick or jerk_limited_tick, which check recorded, with the command's step) with the
        verdict `fine`: the samples counted, and the violations, if any, found from the check's scratch (and
        recorded)."""
        k = q.shape[0]
        if record:  # a plan only looked at (and maybe refused) leaves no trace in the peaks
            self.counted(k)
        if fine:
            return []  # the common case: nothing to report
        # the rare case, for the report
        step = None if q_prev is None else (q[0] - q_prev) / dt
        found = self._violations(times + time_offset, q, qd, self._tau_buf[:k].copy(), self._margin_buf[:k].copy(),
                                 self._rows_buf[:k].copy(), step)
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
        first(rows[:, :4] > f, ViolationKind.VELOCITY, qd, np.broadcast_to(f * self.v_max, q.shape))
        first(rows[:, 4:8] > f, ViolationKind.TORQUE, tau, np.broadcast_to(f * self.tau_max, q.shape))
        if self.j23_max is not None:
            hits = np.flatnonzero(rows[:, 8] > f)
            if hits.size:
                i = hits[0]
                found[(0, ViolationKind.J23_MOTOR)] = Violation(float(times[i]), 0, ViolationKind.J23_MOTOR,
                                                    float(rows[i, 8] * self.j23_max), f * self.j23_max)
        if step is not None:
            limit = f * self.v_max
            for j in np.flatnonzero(np.abs(step) > limit):
                found[(int(j) + 1, ViolationKind.COMMAND_STEP)] = Violation(float(times[0]), int(j) + 1,
                                                                             ViolationKind.COMMAND_STEP,
                                                                float(step[j]), float(limit[j]))
        return sorted(found.values(), key=lambda v: (v.t, v.joint))

