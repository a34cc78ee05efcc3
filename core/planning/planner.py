"""The hybrid trajectory planner of the paper (sections 2.2-2.3), for any trajectory generator.

One state machine, driven once per 1 ms tick by the estimator's newest hitting-point estimate:

    WAITING --(predicted time to the hitting point reaches t_b, point in the strike zone,
               plan within limits)--> SWING --(t = end of the swing)--> FOLLOW_THROUGH --(at rest)--> DONE
    WAITING --(no swing can start in time any more)--> NO_SWING, with a typed Refusal

Swing decision. When the estimate's time to hit first reaches t_b, the planner tries to start a swing;
a refused attempt (the point outside the strike zone on the start posture's branch, a plan beyond a
limit, an estimate not confident yet) is retried on every later tick while the ball is still at least
t_b - max_late_start away, because a later estimate is a better one (the RLS's first one is 5-13 cm off).
A swing started k ms late takes t_b - k ms, so that it still ends when the ball is predicted to arrive.
When the window closes, the last refusal is the throw's no-swing reason.

SW mode (q1, q2): fixed at swing start from q_b^SW = A l^-1(r_b(0)) (eq. 12); never reacts again.
HT mode (q3, q4, and the virtual q5): every tick q_b^HT = l_HT^-1(T^-1 (r_b(t) - r^SW(t_b))) (eq. 13),
with r^SW(t_b) and T taken at q_b^SW, the SW state at t_b, known since SW is a fixed function of time.
Every hitting posture stays on the branch of the nominal one (core/world/robot.py, Branch): l^-1 never
switches elbow branch.

Terminal state: (c_v, c_a) from the bat velocity wanted at contact, designed at q_b(0) at swing start,
or the config's joint vectors (core/planning/swing_design.py). The trajectory itself comes from the variant's
generator (core/planning/generators.py): the paper's quintic, or Ruckig's jerk-limited segments.

q2 is held at q_s2 for the whole swing (the paper's q2 = constant). After impact the generator stops the
arm in the follow-through time at q(t_b) + qd(t_b) T / 2, kept inside the position range.

Dynamics checks (eqs. 15-17): at swing start the whole plan is sampled every `check_step` s (plus the
generator's switching times) and a plan beyond any limit is refused with the limit it breaks. During
the swing each tick checks the commanded state plus `check_samples_per_tick` samples of the remaining
plan on a grid that rotates by one tick each time, so the remaining plan is covered on a ~1 ms grid over
a few ticks. What it can miss: a limit crossed only between grid points (the quintic's torque peaks are
broad, tens of ms, so a 1-5 ms grid is close), and a violation that a later re-plan would remove anyway
(recorded all the same).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum
from typing import NamedTuple

import numpy as np

from ..errors import TrajectoryError
from ..world.robot import ReachError, Robot
from .compiled_ticks import CompiledSwingTicks
from .config import PlannerConfig
from .dynamics_check import DynamicsChecker, Violation
from .generators import (
    HT,
    SW,
    TICK,
    SwingPlan,
    SwingRequest,
    make_generator,
)
from .kernels import check_times
from .refusal import Refusal, RefusalKind
from .swing_design import design_swing

__all__ = ["SW", "HT", "TICK", "Command", "Event", "EventKind", "HitEstimate", "HybridPlanner", "Phase",
           "swing_duration_ticks"]


class Phase(StrEnum):
    WAITING = "waiting"
    SWING = "swing"
    FOLLOW_THROUGH = "follow_through"
    DONE = "done"
    NO_SWING = "no_swing"


class EventKind(StrEnum):
    """What happened at an instant of a trial (the planner's, and the trial's own)."""

    FIRST_DETECTION = "first_detection"  # the cameras first deliver a position
    SWING_REFUSED = "swing_refused"  # one swing-start attempt refused (it is retried while there is time)
    NO_SWING = "no_swing"  # the final decision not to swing
    SWING_START = "swing_start"
    RUCKIG_LIMITS_SCALED = "ruckig_limits_scaled"  # the jerk-limited swing needed gentler bounds
    HT_TARGET_KEPT = "ht_target_kept"  # a new estimate has no hand posture: the previous target is kept
    HT_PLAN_KEPT = "ht_plan_kept"  # Ruckig had no re-plan: the previous one is kept
    HT_PLAN_LATE = "ht_plan_late"  # a Ruckig re-plan would end after the planned impact: the old one is kept
    CONTACT = "contact"  # the bat's first contact with the ball (positive normal impulse)
    PLANNED_IMPACT = "planned_impact"
    DONE = "done"  # at rest after the follow-through
    OUTCOME = "outcome"  # the trial's outcome


class HitEstimate(NamedTuple):
    """What the estimator says at one tick: the predicted hitting point (world, m), the predicted
    time until the ball reaches it (s), whether it is confident enough to act on, and its 1-sigma (m). Immutable;
    a named tuple (one a tick: a frozen dataclass's construction costs 1 us more)."""

    point: np.ndarray
    time_to_hit: float
    confident: bool = True
    sigma: float = math.nan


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
    name: EventKind
    detail: str = ""


class HybridPlanner(CompiledSwingTicks):
    """The paper's hybrid planner as a 1 kHz state machine. Config is immutable; the rest is state."""

    def __init__(self, robot: Robot, config: PlannerConfig):
        self.robot = robot
        self.config = config
        self.design = design_swing(robot, config)
        self.branch = self.design.branch
        self.q_s = self.design.start_posture
        self.t_b = float(config.hit_time)
        self.variant = config.variant
        self.generator = make_generator(config.variant, robot.limits, config.ruckig_bounds)
        self.checker = DynamicsChecker(robot, config.limit_fraction)
        self.v_max = np.asarray(robot.limits.velocity_max, float)
        self.command = Command()
        self._samples = config.check_samples_per_tick  # of the remaining plan, checked per tick
        self._times = np.empty(self._samples + 1)  # s, the swing times one tick checks
        self._q_prev = np.zeros(4)  # rad, the previous tick's command (for the command-step check)
        self._init_compiled_ticks()
        self.reset()

    # ---- state --------------------------------------------------------------------------------
    def reset(self) -> None:
        """Back to WAITING at q_s, forgetting the previous trial."""
        self.phase = Phase.WAITING
        self.checker.reset()
        self.generator.reset()
        self._events: list[Event] = []  # (read as `events`, `kept`: with the late re-plans recorded so far)
        self.swing_start: float | None = None  # trial time of swing start, s
        self.duration = self.t_b  # s, this swing's start-to-impact time (shorter for a late start)
        self.hit_plane_x: float | None = None  # plane (9): x = r_b(0) . e_x, m
        self.q_b_initial: np.ndarray | None = None  # (5,) l^-1(r_b(0))
        self.q_b: np.ndarray | None = None  # (5,) current hitting posture
        self.end_velocity: np.ndarray | None = None  # c_v of this swing, rad/s
        self.end_acceleration: np.ndarray | None = None  # c_a of this swing, rad/s²
        self.hit_points: list[tuple[float, np.ndarray]] = []  # (swing time, r_b(t)) per re-plan
        self.refusals: list[Refusal] = []  # every refused swing-start attempt, in order
        self.refusal: Refusal | None = None  # the final no-swing reason
        self._kept: list[Refusal] = []  # why a new HT target (or Ruckig re-plan) was not taken, per tick
        self._late: list[tuple[float, float]] = []  # (trial time s, lateness s) of late re-plans not yet in those
        self.replans = 0
        self.first_plan: SwingPlan | None = None  # the swing as planned at its start from r_b(0) alone
        self.plan = None  # the current plan (CompiledSwingTicks.plan)
        self._request: SwingRequest | None = None
        self._follow = None
        self._grid_offset = 0
        self.command.q[:] = self.q_s
        self.command.qd[:] = 0.0
        self.command.qdd[:] = 0.0
        self.command.q5 = 0.0
        self.command.phase = self.phase

    @property
    def events(self) -> list[Event]:
        """The planner's events so far, in time order."""
        self._record_late()
        return self._events

    @property
    def kept(self) -> list[Refusal]:
        """Why each new HT target (or Ruckig re-plan) not taken was not, in time order."""
        self._record_late()
        return self._kept

    def _event(self, t: float, name: EventKind, detail: str = "") -> None:
        self._record_late()  # (the late re-plans' events come first: they are older)
        self._events.append(Event(round(t, 6), name, detail))

    def _keep(self, refusal: Refusal) -> None:
        self._record_late()
        self._kept.append(refusal)

    def _record_late(self) -> None:
        """The late re-plans' refusals and events (`_replan_late`), built when read or before a newer entry."""
        for t, lateness in self._late:
            self._kept.append(Refusal(RefusalKind.NO_TRAJECTORY, t, value=lateness, limit=0.0,
                                      detail="the re-plan would end after the planned impact"))
            self._events.append(Event(round(t, 6), EventKind.HT_PLAN_LATE, f"{lateness * 1e3:.3f} ms late: the on-time "
                                                                          "plan is kept"))
        self._late.clear()

    @property
    def violations(self) -> list[Violation]:
        return self.checker.violations

    @property
    def lateness(self) -> list[float]:
        """s per generator plan (Ruckig; empty for the quintic)."""
        return self.generator.lateness

    @property
    def max_lateness(self) -> float:
        return max(self.lateness, default=0.0)

    @property
    def planned_impact(self) -> float:
        """Trial time of the planned impact (s); nan before a swing starts."""
        return math.nan if self.swing_start is None else self.swing_start + self.duration

    @property
    def reads_estimates(self) -> bool:
        """Whether `tick` still uses its estimates: while waiting to swing and during the swing (the follow-through,
        the end and a swing not taken never read them again)."""
        return self.phase is Phase.WAITING or self.phase is Phase.SWING

    # ---- the tick -----------------------------------------------------------------------------
    def tick(self, t: float, estimate: HitEstimate | None) -> Command:
        """Advance to trial time t (s) with the newest estimate (None: nothing seen this tick)."""
        if self.phase is Phase.WAITING:
            self._decide(t, estimate)
        elif self.phase is Phase.SWING:
            s = min(t - self.swing_start, self.duration)
            point = estimate.point if estimate is not None and estimate.confident else None
            before_impact = s < self.duration - 1e-9
            if not (before_impact and self._compiled_tick(s, point)):
                if point is not None:
                    self._replan_ht(s, point)
                self._q_prev[:] = self.command.q
                if before_impact:
                    self._command_and_check(s)
                else:
                    self._impact(t)
        if self.phase is Phase.FOLLOW_THROUGH:
            s = t - self.planned_impact
            if s >= self._follow.duration - 1e-9:
                self._write(*self._follow.evaluate(self._follow.duration))
                self.phase = Phase.DONE
                self._event(t, EventKind.DONE)
            else:
                self._write(*self._follow.evaluate(s))
        self.command.phase = self.phase
        return self.command

    def would_attempt(self, estimate: HitEstimate | None) -> bool:
        """Whether `tick` with this estimate would be the planner's first change of state: a waiting planner tries
        to start a swing (or refuses, or closes its window) once the ball is t_b away; before that it only holds its
        start posture, whatever its trajectory generator."""
        return self.phase is Phase.WAITING and not self.refusals and self._swing_due(estimate)

    def _swing_due(self, estimate: HitEstimate | None) -> bool:
        """The ball is (at most) t_b away: a waiting planner acts on this estimate."""
        return estimate is not None and estimate.time_to_hit <= self.t_b + TICK / 2

    def finish(self, t: float) -> None:
        """The trial is over (the ball has passed): a planner still waiting did not swing; its reason is
        the last refused attempt, or that no confident estimate came."""
        if self.phase is Phase.WAITING:
            self._close_window(t, "no confident estimate before the ball passed")

    def zone_refusal(self, point) -> Refusal | None:
        """The strike zone's test for any point (section 4.2): None if a ball predicted there exactly t_b
        away would be swung at, else the refusal. Leaves the planner reset."""
        self.reset()
        refusal = self._start_swing(0.0, HitEstimate(np.asarray(point, float), self.t_b), self.t_b)
        self.reset()
        return refusal

    def _write(self, q, qd, qdd) -> None:
        self.command.q[:] = q
        self.command.qd[:] = qd
        self.command.qdd[:] = qdd

    # ---- swing decision -----------------------------------------------------------------------
    def _decide(self, t: float, estimate: HitEstimate | None) -> None:
        """Try to start a swing once the ball is t_b away; retry refused attempts while there is time."""
        if not self._swing_due(estimate):
            return
        shortest = self.t_b - self.config.max_late_start
        if estimate.time_to_hit < shortest - TICK / 2:
            self._close_window(t, f"the ball is {estimate.time_to_hit:.3f} s away, the shortest swing takes "
                                  f"{shortest:.3f} s", estimate.time_to_hit)
            return
        if not estimate.confident:
            self._attempt_refused(Refusal(RefusalKind.NOT_CONFIDENT, t, value=estimate.sigma,
                                          detail="the estimate is not confident yet"))
            return
        duration = min(self.t_b, max(shortest, round(estimate.time_to_hit / TICK) * TICK))
        refusal = self._start_swing(t, estimate, duration)
        if refusal is not None:
            self._attempt_refused(refusal)

    def _attempt_refused(self, refusal: Refusal) -> None:
        self.refusals.append(refusal)
        self._event(refusal.t, EventKind.SWING_REFUSED, refusal.describe())

    def _close_window(self, t: float, why: str, time_to_hit: float = math.nan) -> None:
        """No swing can start in time any more: NO_SWING with the last attempt's reason (TOO_LATE or
        NOT_CONFIDENT when there was none)."""
        if self.refusals:
            final = self.refusals[-1]
        elif math.isnan(time_to_hit):
            final = Refusal(RefusalKind.NOT_CONFIDENT, t, detail=why)
        else:
            final = Refusal(RefusalKind.TOO_LATE, t, value=time_to_hit,
                            limit=self.t_b - self.config.max_late_start, detail=why)
        self.phase = Phase.NO_SWING
        self.refusal = final
        self._event(t, EventKind.NO_SWING, final.describe())

    def _start_swing(self, t: float, estimate: HitEstimate, duration: float) -> Refusal | None:
        """Plan and check a swing to the estimate's point; start it, or return why not."""
        try:
            posture = self.robot.hitting_posture(estimate.point, self.config.q2, self.branch)
        except ReachError as exc:
            return Refusal.of_reach(exc, t)
        c_v, c_a = self.design.end_velocity_acceleration(self.robot, posture)
        fast = np.flatnonzero(np.abs(c_v) > self.config.limit_fraction * self.v_max)
        if fast.size:
            j = int(fast[0])
            return Refusal(RefusalKind.VELOCITY, t, j + 1, float(c_v[j]), float(self.config.limit_fraction
                                                                               * self.v_max[j]),
                           "the terminal velocity c_v itself is beyond the limit")
        request = SwingRequest(self.q_s, posture.q.copy(), c_v, c_a, duration)
        try:
            plan, refusal = self.generator.start(request, self._check_whole_plan, t)
        except TrajectoryError as exc:
            return Refusal(RefusalKind.NO_TRAJECTORY, t, detail=str(exc))
        if refusal is not None:
            return refusal
        if plan.scale < 1.0:
            self._event(t, EventKind.RUCKIG_LIMITS_SCALED, f"acceleration and jerk bounds x {plan.scale}")
        self.phase = Phase.SWING
        self.swing_start, self.duration = t, duration
        self.hit_plane_x = float(estimate.point[0])
        self.q_b_initial = posture.q5dof
        self.q_b = posture.q5dof
        self.end_velocity, self.end_acceleration = c_v, c_a
        self.hit_points.append((0.0, np.asarray(estimate.point, float).copy()))
        self.plan = self.first_plan = plan
        self._request = request
        self.command.q5 = posture.q5
        self._event(t, EventKind.SWING_START, f"r_b(0) = {np.round(estimate.point, 4).tolist()}, "
                                              f"swing {duration * 1e3:.0f} ms")
        self._write(*plan.evaluate(0.0))
        return None

    def _check_whole_plan(self, plan: SwingPlan) -> list:
        """Limits along a whole first plan: every `check_step` s, plus the generator's switching times
        (a jerk-limited plan's torque peaks are narrow and sit at its switches)."""
        d = plan.duration
        times = np.append(np.arange(0.0, d, self.config.check_step), d)
        switches = plan.switch_times()
        if switches.size:
            times = np.unique(np.concatenate((times, switches)))
        return self.checker.check_many(times, *plan.evaluate(times), record=False)

    # ---- during the swing ---------------------------------------------------------------------
    def _replan_ht(self, s: float, point: np.ndarray) -> None:
        """Eq. 13 with the newest r_b(t), then a new HT trajectory."""
        q_b = self.q_b
        try:
            hand = self.robot.hand_posture(point, q_b[0], q_b[1], self.branch.elbow)
        except ReachError as exc:
            self._keep(Refusal.of_reach(exc, self.swing_start + s))
            self._event(self.swing_start + s, EventKind.HT_TARGET_KEPT, str(exc))
            return
        self._record_replan(s, point)
        try:
            plan = self.generator.retarget(self.plan, s, q_b[:4], hand.q[HT], self._request)
        except TrajectoryError as exc:
            self._keep(Refusal(RefusalKind.NO_TRAJECTORY, self.swing_start + s, detail=str(exc)))
            self._event(self.swing_start + s, EventKind.HT_PLAN_KEPT, str(exc))
            return
        if plan.lateness > TICK:  # a late re-plan would miss the ball by more than the correction: keep the old
            self._replan_late(s, plan.lateness)
            return
        self.plan = plan
        q_b[HT] = hand.q[HT]
        q_b[4] = hand.q5
        self.command.q5 = hand.q5

    def _record_replan(self, s: float, point: np.ndarray) -> None:
        """A re-plan at swing time s toward the estimate's `point` (m), with a hand posture for it (taken or not)."""
        self.replans += 1
        self.hit_points.append((s, np.array(point, float)))

    def _check_stride(self, s: float) -> int:
        """Ticks between the remaining plan's check samples at swing time s: (ticks left) // check_samples_per_tick,
        at least 1."""
        return max(int(round((self.duration - s) / TICK)) // self._samples, 1)

    def _replan_late(self, s: float, lateness: float) -> None:
        """A re-plan at swing time s that would end `lateness` s (> a tick) after the planned impact is not taken: its
        refusal and event are recorded (built when read: a third of the late tick's cost, and the late ticks are the
        swing's dearest)."""
        self._late.append((self.swing_start + s, lateness))

    def _command_and_check(self, s: float) -> None:
        """The command at swing time s, checked with `check_samples_per_tick` samples of the remaining
        plan on a grid of stride (time left) / n that rotates by one tick per tick (over `stride` ticks
        every remaining millisecond is checked once); one evaluation and one check for all of them."""
        n = self._samples
        stride = self._check_stride(s)
        offset = self._grid_offset % stride
        self._grid_offset += 1
        if self._compiled_ruckig:  # the plan's evaluation, the command and the check in one compiled call
            self._jerk_limited_check(s, offset, stride)
            return
        k = check_times(s, self.duration + 1e-12, TICK, offset, stride, n, self._times)
        times = self._times[:k]
        q, qd, qdd = self.plan.evaluate(times)
        c = self.command
        c.q[:], c.qd[:], c.qdd[:] = q[0], qd[0], qdd[0]
        self.checker.check_many(times, q, qd, qdd, q_prev=self._q_prev, dt=TICK, time_offset=self.swing_start)

    # ---- impact and follow-through ------------------------------------------------------------
    def _impact(self, t: float) -> None:
        self._write(*self.plan.evaluate(self.duration))
        c = self.command
        self.checker.check_many(np.array([t]), c.q[None, :], c.qd[None, :], c.qdd[None, :],
                                q_prev=self._q_prev, dt=TICK)
        self._event(t, EventKind.PLANNED_IMPACT, f"q = {np.round(c.q, 4).tolist()}")
        q0, v0, a0 = c.q.copy(), c.qd.copy(), c.qdd.copy()
        duration = self.config.follow_through_time
        margin = 0.05  # rad inside the stops
        lo, hi = self.checker.q_min + margin, self.checker.q_max - margin
        q_rest = np.clip(q0 + v0 * duration / 2.0, lo, hi)
        j0 = self.plan.jerk(self.duration)
        self._follow = self.generator.follow_through(q0, v0, a0, j0, q_rest, duration, self.plan.scale)
        self.phase = Phase.FOLLOW_THROUGH
        times = np.arange(0.0, self._follow.duration + 1e-12, self.config.check_step)
        q, qd, qdd = self._follow.evaluate(times)
        self.checker.check_many(times + t, q, qd, qdd)


def swing_duration_ticks(t_b: float) -> int:
    """Ticks from swing start to planned impact."""
    return int(math.floor(t_b / TICK + 0.5))
