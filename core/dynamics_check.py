"""Limit checks of planned joint trajectories against the arm's dynamics (paper eqs. 15-17).

Each sample (q, qd, qdd) gives the joint torque tau = M(q) qdd + h(q, qd) + g(q) with rotor inertia
(Pinocchio RNEA), and is compared with the limits profile: position range, |qd| <= omega_max,
|tau| <= tau_max, and the J2/J3 motor coupling |tau2|/56.5 + |tau3|/33.63 <= motor maximum.
"Usage" is value / limit (1.0 = at the limit); a violation is usage above `limit_fraction`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from batbot.core.robot import Robot

# J2/J3 joint-to-motor torque coefficients of the cable differential (facts §4: btclient j2mt).
J2_MOTOR_RATIO = 56.5
J3_MOTOR_RATIO = 33.63
KINDS = ("position", "velocity", "torque", "j23_motor", "command_step")


@dataclass(frozen=True)
class Violation:
    """A limit exceeded at time `t` (s): `kind` of `joint` (1-based; 0 for the J2/J3 coupling)."""

    t: float
    joint: int
    kind: str
    value: float
    limit: float

    def describe(self) -> str:
        """One line: what, where, by how much."""
        unit = {"position": "rad", "velocity": "rad/s", "torque": "N m", "j23_motor": "N m (motor)",
                "command_step": "rad/s"}[self.kind]
        who = "J2/J3 motors" if self.joint == 0 else f"J{self.joint}"
        return (f"{who} {self.kind} {self.value:+.3f} {unit} beyond its limit {self.limit:.3f} "
                f"at t = {self.t:.3f} s")


@dataclass
class Usage:
    """Peak usage per joint and kind over everything checked so far (mutable, accumulates)."""

    velocity: np.ndarray = field(default_factory=lambda: np.zeros(4))  # peak |qd| / omega_max
    torque: np.ndarray = field(default_factory=lambda: np.zeros(4))  # peak |tau| / tau_max
    position_margin: np.ndarray = field(default_factory=lambda: np.full(4, np.inf))  # min rad to a stop
    j23_motor: float = 0.0  # peak coupled motor torque / its maximum
    peak_torque: np.ndarray = field(default_factory=lambda: np.zeros(4))  # N m

    def worst(self) -> float:
        """The largest velocity/torque/coupling usage."""
        return float(max(self.velocity.max(), self.torque.max(), self.j23_motor))


class DynamicsChecker:
    """Checks samples of a joint trajectory against a Robot's limits; keeps peaks and violations."""

    def __init__(self, robot: Robot, limit_fraction: float = 1.0):
        self.robot = robot
        self.limit_fraction = float(limit_fraction)
        lim = robot.limits
        self.q_min = np.asarray(lim.position_min, float)
        self.q_max = np.asarray(lim.position_max, float)
        self.v_max = np.asarray(lim.velocity_max, float)
        self.tau_max = np.asarray(lim.torque_max, float)
        self.j23_max = lim.j23_motor_torque_max
        self.reset()

    def reset(self) -> None:
        """Forget peaks and violations (a new trial)."""
        self.usage = Usage()
        self.violations: list[Violation] = []

    def torque(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Eq. 17 with rotor inertia, N m."""
        return self.robot.inverse_dynamics(q, qd, qdd)

    def check_step(self, t: float, q_prev: np.ndarray, q_new: np.ndarray, dt: float) -> list[Violation]:
        """A jump of the commanded position between ticks, as a rate (rad/s) against omega_max.

        The paper's HT quintic is a direct function of the estimate, so a jump of the estimate jumps
        q_d itself; the planned qd does not show it, this does (kind "command_step")."""
        rate = (q_new - q_prev) / dt
        limit = self.limit_fraction * self.v_max
        found = [Violation(t, int(j) + 1, "command_step", float(rate[j]), float(limit[j]))
                 for j in np.flatnonzero(np.abs(rate) > limit)]
        self.violations.extend(found)
        return found

    def check(self, t: float, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
              record: bool = True) -> list[Violation]:
        """Check one sample (q, qd, qdd at time t, s); update the peaks; return its violations."""
        return self.check_many(np.array([t]), q[None, :], qd[None, :], qdd[None, :], record)

    def check_many(self, times: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                   record: bool = True) -> list[Violation]:
        """Check samples (one per row, times in s); update the peaks; return the violations found,
        the first per joint and kind, in time order (and record them if `record`)."""
        tau = np.empty_like(q)
        for k in range(q.shape[0]):
            tau[k] = self.robot.inverse_dynamics(q[k], qd[k], qdd[k])
        v_use = np.abs(qd) / self.v_max
        t_use = np.abs(tau) / self.tau_max
        margin = np.minimum(q - self.q_min, self.q_max - q)  # rad, < 0 beyond a stop
        u = self.usage
        np.maximum(u.velocity, v_use.max(axis=0), out=u.velocity)
        np.maximum(u.torque, t_use.max(axis=0), out=u.torque)
        np.maximum(u.peak_torque, np.abs(tau).max(axis=0), out=u.peak_torque)
        np.minimum(u.position_margin, margin.min(axis=0), out=u.position_margin)
        j23 = None
        if self.j23_max is not None:
            j23 = (np.abs(tau[:, 1]) / J2_MOTOR_RATIO + np.abs(tau[:, 2]) / J3_MOTOR_RATIO) / self.j23_max
            u.j23_motor = max(u.j23_motor, float(j23.max()))
        f = self.limit_fraction
        if (v_use.max() <= f and t_use.max() <= f and margin.min() >= 0.0
                and (j23 is None or j23.max() <= f)):
            return []  # the common case: nothing to report
        found = self._violations(times, q, qd, tau, margin, v_use, t_use, j23)
        if record:
            self.violations.extend(found)
        return found

    def _violations(self, times, q, qd, tau, margin, v_use, t_use, j23) -> list[Violation]:
        f = self.limit_fraction
        found: dict[tuple[int, str], Violation] = {}

        def first(mask: np.ndarray, kind: str, values: np.ndarray, limits: np.ndarray) -> None:
            for j in range(mask.shape[1]):
                rows = np.flatnonzero(mask[:, j])
                if rows.size:
                    k = rows[0]
                    found.setdefault((j + 1, kind), Violation(float(times[k]), j + 1, kind,
                                                              float(values[k, j]), float(limits[k, j])))

        stops = np.where(q < self.q_min, self.q_min, self.q_max)
        first(margin < 0.0, "position", q, stops)
        first(v_use > f, "velocity", qd, np.broadcast_to(f * self.v_max, q.shape))
        first(t_use > f, "torque", tau, np.broadcast_to(f * self.tau_max, q.shape))
        if j23 is not None:
            rows = np.flatnonzero(j23 > f)
            if rows.size:
                k = rows[0]
                found[(0, "j23_motor")] = Violation(float(times[k]), 0, "j23_motor",
                                                    float(j23[k] * self.j23_max), f * self.j23_max)
        return sorted(found.values(), key=lambda v: (v.t, v.joint))
