"""The hybrid trajectory planner of the paper (sections 2.2-2.3), in two variants.

One state machine, driven once per 1 ms tick by the estimator's newest hitting-point estimate:

    WAITING --(predicted time to the hitting point reaches t_b, point in the strike zone,
               plan within limits)--> SWING --(t = t_b)--> FOLLOW_THROUGH --(at rest)--> DONE
    WAITING --(out of zone / plan beyond a limit / too late)--> NO_SWING

SW mode (q1, q2): fixed at swing start from q_b^SW = A l^-1(r_b(0)) (eq. 12); never reacts again.
HT mode (q3, q4, and the virtual q5): every tick q_b^HT = l_HT^-1(T^-1 (r_b(t) - r^SW(t_b))) (eq. 13),
with r^SW(t_b) and T taken at q_b^SW, the SW state at t_b, known since SW is a fixed function of time.

- quintic (the paper): q^HT(t) is the quintic of eq. 11 from (q_s, 0, 0) at t = 0 to
  (q_b^HT(t), c_v, c_a) at t_b, evaluated at t: a direct function of the ball features and time
  (eq. 1-2). Its coefficients k3..k5 change with q_b^HT each tick.
- ruckig (the paper's future work): jerk-limited; SW from rest to (q_b^SW, c_v, c_a) with
  minimum_duration t_b; HT re-planned each tick from the commanded state to (q_b^HT(t), c_v, c_a) with
  minimum_duration = the time left. Ruckig may need longer (limits, blocked intervals): that lateness is
  recorded per re-plan and never hidden.

q2 is held at q_s2 for the whole swing (the paper's q2 = constant). After impact a quintic (a Ruckig
segment for the ruckig variant) stops the arm in the follow-through time at q(t_b) + qd(t_b) T / 2,
kept inside the position range.

Dynamics checks (eqs. 15-17): at swing start the whole plan is sampled every `check_step` s and a
plan beyond any limit is refused with the reason. During the swing each tick checks the commanded
state plus `check_samples_per_tick` samples of the remaining plan on a grid that rotates by one tick
each time, so the remaining plan is covered on a ~1 ms grid over a few ticks. What it can miss: a
limit crossed only between grid points (the quintic's torque peaks are broad, tens of ms, so a 1-5 ms
grid is close), and a violation that a later re-plan would remove anyway (recorded all the same).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from batbot.core.config import PlannerConfig
from batbot.core.dynamics_check import DynamicsChecker, Violation
from batbot.core.errors import DomainError
from batbot.core.robot import Robot
from batbot.core.trajectory import JerkLimited, JerkLimitedPlanner, Quintic, TrajectoryError

TICK = 0.001  # s: the paper's cycle time for vision, estimation, planning and servo
RUCKIG_SCALES = (1.0, 0.85, 0.7, 0.55, 0.4)  # acceleration/jerk bound scales tried at swing start
SW, HT = slice(0, 2), slice(2, 4)


class Phase(StrEnum):
    WAITING = "waiting"
    SWING = "swing"
    FOLLOW_THROUGH = "follow_through"
    DONE = "done"
    NO_SWING = "no_swing"


@dataclass(frozen=True)
class HitEstimate:
    """What the estimator says at one tick: the predicted hitting point (world, m), the predicted
    time until the ball reaches it (s), and whether it is confident enough to act on."""

    point: np.ndarray
    time_to_hit: float
    confident: bool = True


@dataclass
class Command:
    """The planner's output for one tick (overwritten in place every tick; copy to keep)."""

    q: np.ndarray = field(default_factory=lambda: np.zeros(4))  # rad
    qd: np.ndarray = field(default_factory=lambda: np.zeros(4))  # rad/s
    qdd: np.ndarray = field(default_factory=lambda: np.zeros(4))  # rad/s²
    q5: float = 0.0  # m, the virtual joint: where on the bat the ball is to be met
    phase: Phase = Phase.WAITING


@dataclass(frozen=True)
class Event:
    t: float  # s, trial time
    name: str
    detail: str = ""


class HybridPlanner:
    """The paper's hybrid planner as a 1 kHz state machine. Config is immutable; the rest is state."""

    def __init__(self, robot: Robot, config: PlannerConfig):
        self.robot = robot
        self.config = config
        self.q_s = np.asarray(config.start_posture, float)
        self.c_v = np.asarray(config.end_velocity, float)
        self.c_a = np.asarray(config.end_acceleration, float)
        self.t_b = float(config.hit_time)
        self.variant = config.variant
        self.checker = DynamicsChecker(robot, config.limit_fraction)
        lim = robot.limits
        self.v_max = np.asarray(lim.velocity_max, float)
        self.a_max = np.asarray(lim.acceleration_max, float)
        self.j_max = np.asarray(lim.jerk_max, float)
        # Ruckig planners per acceleration/jerk scale: at swing start the jerk-limited plan is tried at
        # full limits, then with the acceleration and jerk bounds scaled down until its torques fit
        # (Ruckig's fixed-duration profiles use the full acceleration and reach the torque limits
        # through the joints' coupling); the swing keeps the scale it started with.
        self._jerk_limited: dict[float, dict[str, JerkLimitedPlanner]] = {}  # built on first use
        # Branch reference for l^-1: the nominal hitting posture (where the swing is designed to end).
        self.q_ref = robot.hitting_posture(np.asarray(config.nominal_hit_point, float), config.q2,
                                           q_ref=self.q_s, check_limits=False).q
        self.command = Command()
        self._grid = np.arange(config.check_samples_per_tick, dtype=float)
        self._check_times = np.empty(config.check_samples_per_tick + 1)
        self._q_prev = np.zeros(4)  # rad, the previous tick's command (for the command-step check)
        self.reset()

    # ---- state --------------------------------------------------------------------------------
    def reset(self) -> None:
        """Back to WAITING at q_s, forgetting the previous trial."""
        self.phase = Phase.WAITING
        self.checker.reset()
        self.events: list[Event] = []
        self.swing_start: float | None = None  # trial time of swing start, s
        self.hit_plane_x: float | None = None  # plane (9): x = r_b(0) . e_x, m
        self.q_b_initial: np.ndarray | None = None  # (5,) l^-1(r_b(0))
        self.q_b: np.ndarray | None = None  # (5,) current hitting posture
        self.hit_points: list[tuple[float, np.ndarray]] = []  # (swing time, r_b(t)) per re-plan
        self.lateness: list[float] = []  # s per Ruckig plan, SW first
        self.refusal: str | None = None
        self.replans = 0
        self.first_plans = None  # (SW, HT) as planned at swing start from r_b(0) alone
        # quintic: one 4-joint Quintic in _ht_plan whose SW columns never change (_sw_plan None);
        # ruckig: a 2-joint SW plan and a 2-joint HT plan.
        self._sw_plan: JerkLimited | None = None
        self._ht_plan: Quintic | JerkLimited | None = None
        self._ht_plan_start = 0.0  # swing time at which the current Ruckig HT plan starts, s
        self._shift = np.zeros(4)  # rad, the quintic's per-tick change of q_b (SW entries stay 0)
        self._scale = 1.0  # the Ruckig bound scale of this swing
        self._follow: Quintic | JerkLimited | None = None
        self._grid_offset = 0
        self.command.q[:] = self.q_s
        self.command.qd[:] = 0.0
        self.command.qdd[:] = 0.0
        self.command.q5 = 0.0
        self.command.phase = self.phase

    def _event(self, t: float, name: str, detail: str = "") -> None:
        self.events.append(Event(round(t, 6), name, detail))

    @property
    def violations(self) -> list[Violation]:
        return self.checker.violations

    @property
    def max_lateness(self) -> float:
        return max(self.lateness, default=0.0)

    # ---- the tick -----------------------------------------------------------------------------
    def tick(self, t: float, estimate: HitEstimate | None) -> Command:
        """Advance to trial time t (s) with the newest estimate (None: nothing seen this tick)."""
        if self.phase is Phase.WAITING:
            if estimate is not None and estimate.confident and estimate.time_to_hit <= self.t_b + TICK / 2:
                self._start_swing(t, estimate)
        elif self.phase is Phase.SWING:
            s = min(t - self.swing_start, self.t_b)
            if estimate is not None and estimate.confident:
                self._replan_ht(s, estimate.point)
            self._q_prev[:] = self.command.q
            if s >= self.t_b - 1e-9:
                self._impact(t)
            else:
                self._command_and_check(s)
        if self.phase is Phase.FOLLOW_THROUGH:
            s = t - self.swing_start - self.t_b
            if s >= self._follow.duration - 1e-9:
                self._write(*self._follow.evaluate(self._follow.duration))
                self.phase = Phase.DONE
                self._event(t, "done")
            else:
                self._write(*self._follow.evaluate(s))
        self.command.phase = self.phase
        return self.command

    def _write(self, q, qd, qdd) -> None:
        self.command.q[:] = q
        self.command.qd[:] = qd
        self.command.qdd[:] = qdd

    # ---- swing start --------------------------------------------------------------------------
    def _start_swing(self, t: float, estimate: HitEstimate) -> None:
        if estimate.time_to_hit < self.t_b - self.config.max_late_start:
            return self._refuse(t, f"too late: the ball reaches the hitting point in "
                                   f"{estimate.time_to_hit:.3f} s, the swing needs t_b = {self.t_b:.3f} s")
        try:
            posture = self.robot.hitting_posture(estimate.point, self.config.q2, q_ref=self.q_ref)
        except DomainError as exc:
            return self._refuse(t, f"out of the strike zone: {exc}")
        q_b = posture.q5dof
        scales = RUCKIG_SCALES if self.variant == "ruckig" else (1.0,)
        for scale in scales:
            self._scale = scale
            try:
                sw, ht = self._initial_plans(q_b)
            except TrajectoryError as exc:
                return self._refuse(t, f"no trajectory: {exc}")
            late = 0.0 if sw is None else max(sw.lateness, ht.lateness)
            if late > TICK:  # slower bounds only make it later: this point is out of reach in t_b
                return self._refuse(t, f"out of the strike zone: the jerk-limited swing needs {late * 1e3:.0f} ms "
                                       f"more than t_b = {self.t_b:.3f} s")
            found = self._check_whole_plan(sw, ht)
            if not found:
                break
        if found:
            return self._refuse(t, "plan beyond a limit: " + "; ".join(v.describe() for v in found[:3]))
        if scale < 1.0:
            self._event(t, "ruckig_limits_scaled", f"acceleration and jerk bounds x {scale}")
        self.phase = Phase.SWING
        self.swing_start = t
        self.hit_plane_x = float(estimate.point[0])
        self.q_b_initial = q_b.copy()
        self.q_b = q_b.copy()
        self.hit_points.append((0.0, np.asarray(estimate.point, float).copy()))
        self._sw_plan, self._ht_plan, self._ht_plan_start = sw, ht, 0.0
        self.first_plans = (sw, ht)
        self.command.q5 = posture.q5
        self._event(t, "swing_start", f"r_b(0) = {np.round(estimate.point, 4).tolist()}")
        self._command_swing(0.0)

    def _initial_plans(self, q_b: np.ndarray):
        """(SW plan, HT plan) from r_b(0). The quintic's SW and HT joints share one 4-joint Quintic
        (eq. 11 treats joints independently), so SW is None for it."""
        if self.variant == "quintic":
            return None, Quintic.from_boundary(self.q_s, 0.0, 0.0, q_b[:4], self.c_v, self.c_a, self.t_b)
        sw = self._ruckig("sw", self.q_s[SW], 0.0, 0.0, q_b[SW], self.t_b)
        ht = self._ruckig("ht", self.q_s[HT], 0.0, 0.0, q_b[2:4], self.t_b)
        return sw, ht

    def _ruckig_planners(self, scale: float) -> dict[str, JerkLimitedPlanner]:
        """The SW, HT and all-joint Ruckig planners at `scale` x the acceleration and jerk bounds."""
        if scale not in self._jerk_limited:
            self._jerk_limited[scale] = {
                name: JerkLimitedPlanner(self.v_max[j], scale * self.a_max[j], scale * self.j_max[j])
                for name, j in (("sw", SW), ("ht", HT), ("all", slice(0, 4)))}
        return self._jerk_limited[scale]

    def _ruckig(self, joints: str, q0, v0, a0, qb, duration: float) -> JerkLimited:
        """A jerk-limited segment to (qb, c_v, c_a) for the SW or HT joints; its lateness is recorded."""
        sl = SW if joints == "sw" else HT
        zeros = np.zeros(2)
        plan = self._ruckig_planners(self._scale)[joints].plan(q0 + zeros, v0 + zeros, a0 + zeros, qb, self.c_v[sl],
                                               self.c_a[sl], max(duration, 0.0))
        self.lateness.append(plan.lateness)
        return plan

    def _check_whole_plan(self, sw, ht) -> list[Violation]:
        """Limits along the whole first plan: every `check_step` s, plus, for Ruckig, every switching
        time of its jerk profile (its torque peaks are narrow and sit at those switches)."""
        times = np.append(np.arange(0.0, self.t_b, self.config.check_step), self.t_b)
        if sw is not None:
            switches = np.concatenate((sw.switch_times(), ht.switch_times()))
            switches = switches[(switches > 0.0) & (switches < self.t_b)]
            times = np.unique(np.concatenate((times, switches)))
        self._sw_plan, self._ht_plan, self._ht_plan_start = sw, ht, 0.0
        return self.checker.check_many(times, *self._evaluate_swing(times), record=False)

    def _refuse(self, t: float, reason: str) -> None:
        self.phase = Phase.NO_SWING
        self.refusal = reason
        self._event(t, "no_swing", reason)

    # ---- during the swing ---------------------------------------------------------------------
    def _replan_ht(self, s: float, point: np.ndarray) -> None:
        """Eq. 13 with the newest r_b(t), then a new HT trajectory."""
        q_b = self.q_b
        try:
            hand = self.robot.hand_posture(point, q_b[0], q_b[1], q_ref=q_b[:4])
        except DomainError as exc:
            self._event(self.swing_start + s, "ht_target_kept", str(exc))
            return
        self.replans += 1
        self.hit_points.append((s, np.asarray(point, float).copy()))
        if self.variant == "quintic":
            self._shift[2:] = hand.q[2:4] - q_b[2:4]
            self._ht_plan = self._ht_plan.retarget(self._shift)  # eq. 11 is linear in q_b
            self._set_ht_target(hand)
            return
        if np.array_equal(hand.q[2:4], q_b[2:4]):
            return  # same target: the current jerk-limited plan already ends there on time
        # Ruckig: from the state commanded at the previous tick, for the time left from then.
        start = max(s - TICK, 0.0)
        q0, v0, a0 = self._ht_plan.evaluate(start - self._ht_plan_start)
        try:
            plan = self._ruckig("ht", q0, v0, a0, hand.q[2:4], self.t_b - start)
        except TrajectoryError as exc:
            self._event(self.swing_start + s, "ht_plan_kept", str(exc))
            return
        self._set_ht_target(hand)
        self._ht_plan, self._ht_plan_start = plan, start
        if plan.lateness > 0.0:
            self._event(self.swing_start + s, "ht_plan_late", f"{plan.lateness * 1e3:.3f} ms")

    def _set_ht_target(self, hand) -> None:
        self.q_b[2:4] = hand.q[2:4]
        self.q_b[4] = hand.q5
        self.command.q5 = hand.q5

    def _ht_time(self, s: float) -> float:
        return s - self._ht_plan_start if self.variant == "ruckig" else s

    def _command_swing(self, s: float) -> None:
        c = self.command
        c.q[:], c.qd[:], c.qdd[:] = self._evaluate_swing(s)

    def _command_and_check(self, s: float) -> None:
        """The command at swing time s, checked with `check_samples_per_tick` samples of the remaining
        plan on a grid of stride (time left) / n that rotates by one tick per tick (over `stride` ticks
        every remaining millisecond is checked once); one evaluation and one check for all of them."""
        n = self.config.check_samples_per_tick
        ticks_left = int(round((self.t_b - s) / TICK))
        stride = max(ticks_left // n, 1)
        offset = self._grid_offset % stride
        self._grid_offset += 1
        times = self._check_times
        times[0] = s
        times[1:] = s + TICK * (1 + offset + stride * self._grid)
        m = 1 + int(np.count_nonzero(times[1:] <= self.t_b + 1e-12))
        q, qd, qdd = self._evaluate_swing(times[:m])
        c = self.command
        c.q[:], c.qd[:], c.qdd[:] = q[0], qd[0], qdd[0]
        self.checker.check_many(times[:m] + self.swing_start, q, qd, qdd, q_prev=self._q_prev, dt=TICK)

    def _evaluate_swing(self, times):
        """(q, qd, qdd) of the current swing plan at swing time(s), s: (4,) or (len, 4)."""
        if self._sw_plan is None:
            return self._ht_plan.evaluate(times)
        if np.ndim(times):  # Ruckig: both segments' states per time joined in one array (the 1 kHz path)
            ht_times = (times - self._ht_plan_start).tolist()
            rows = [[a + b for a, b in zip(sw, ht, strict=True)] for sw, ht in
                    zip(self._sw_plan.states(times.tolist()), self._ht_plan.states(ht_times), strict=True)]
            out = np.array(rows)  # (len, 3, 4)
            return out[:, 0], out[:, 1], out[:, 2]
        sw = self._sw_plan.evaluate(times)
        ht = self._ht_plan.evaluate(self._ht_time(times))
        return tuple(np.concatenate((a, b), axis=-1) for a, b in zip(sw, ht, strict=True))

    # ---- impact and follow-through ------------------------------------------------------------
    def _impact(self, t: float) -> None:
        self._command_swing(self.t_b)
        c = self.command
        self.checker.check_many(np.array([t]), c.q[None, :], c.qd[None, :], c.qdd[None, :],
                                q_prev=self._q_prev, dt=TICK)
        self._event(t, "planned_impact", f"q = {np.round(c.q, 4).tolist()}")
        q0, v0, a0 = c.q.copy(), c.qd.copy(), c.qdd.copy()
        duration = self.config.follow_through_time
        margin = 0.05  # rad inside the stops
        lo, hi = self.checker.q_min + margin, self.checker.q_max - margin
        q_rest = np.clip(q0 + v0 * duration / 2.0, lo, hi)
        if self.variant == "quintic":
            self._follow = Quintic.from_boundary(q0, v0, a0, q_rest, 0.0, 0.0, duration)
        else:
            self._follow = self._ruckig_planners(1.0)["all"].plan(q0, v0, np.clip(a0, -self.a_max, self.a_max), q_rest,
                                                          np.zeros(4), np.zeros(4), duration)
        self.phase = Phase.FOLLOW_THROUGH
        times = np.arange(0.0, self._follow.duration + 1e-12, self.config.check_step)
        q, qd, qdd = self._follow.evaluate(times)
        self.checker.check_many(times + t, q, qd, qdd)


def swing_duration_ticks(t_b: float) -> int:
    """Ticks from swing start to planned impact."""
    return int(math.floor(t_b / TICK + 0.5))
