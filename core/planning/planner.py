"""The hybrid trajectory planner of the paper (sections 2.2-2.3), for any trajectory generator, and the two
alternatives it is measured against.

One state machine, driven once per 1 ms tick by the estimator's newest hitting-point estimate:

    WAITING --(predicted time to the hitting point reaches t_b, a plan within limits)--> SWING
            --(t = end of the swing)--> FOLLOW_THROUGH --(at rest)--> DONE
    WAITING --(no swing can start in time any more)--> NO_SWING, with a typed Refusal

Swing decision (`start_policy`, core/planning/clamping.py): "commit" starts at the first due tick, clamping a point
with no plan into the zone, and follows every estimate; "wait" retries a refused start while there is time and follows
confident estimates only.

Re-plans during the swing (`mode`), on the ticks whose swing tick index is a multiple of `replan_period` (1 ms: every
tick; the others command and check the plan in force):
- "hybrid" (the paper). SW (q1, q2): fixed at swing start from q_b^SW = A l^-1(r_b(0)) (eq. 12); never reacts again.
  HT (q3, q4, and the virtual q5): q_b^HT = l_HT^-1(T^-1 (r_b(t) - r^SW(t_b))) (eq. 13), with r^SW(t_b) and T taken
  at q_b^SW, the SW state at t_b, known since SW is a fixed function of time.
- "sw" (prediction only): every joint follows the swing fixed at its start; no re-plan at all.
- "ht" (every joint re-planned): q_b = l^-1(r_b(t)) (eq. 12, the full inverse kinematics on the swing's branch),
  q1 moving too (q2 held); c_v and c_a keep the values designed at swing start. A polynomial's re-plan is the same
  rank-one update as the hybrid's, with a shift on q1 as well; Ruckig re-plans its SW segment as it re-plans the HT
  one, from the previous tick's commanded state (JerkLimitedGenerator.retarget_all).
Every hitting posture stays on the branch of the nominal one (core/world/robot.py, Branch): l^-1 never switches elbow
branch. Every mode works with every generator and is checked the same way, with the same events and refusals.

Paths: a generator with a compiled tick (the polynomials) runs every swing tick, in every mode, as one compiled call
(core/planning/compiled_ticks.py); Ruckig's ticks run step by step (`retarget`). Terminal state: (c_v, c_a) from the bat
velocity wanted at contact, designed at q_b(0) at swing start, or the config's joint vectors (swing_design.py); the
trajectory comes from the variant's generator (generators.py). q2 is held at q_s2 for the whole swing (the paper's
q2 = constant). After impact the generator stops the arm in the follow-through time at q(t_b) + qd(t_b) T / 2.

Dynamics checks (eqs. 15-17): at swing start the whole plan is sampled every `check_step` s (plus the generator's
switching times) and a plan beyond any limit is refused with the limit it breaks. During the swing each tick checks the
commanded state plus `check_samples_per_tick` samples of the remaining plan on a grid that rotates by one tick each
time, so the remaining plan is covered on a ~1 ms grid over a few ticks. What it can miss: a limit crossed only
between grid points (the quintic's torque peaks are broad, tens of ms, so a 1-5 ms grid is close), and a violation
that a later re-plan would remove anyway (recorded all the same).
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import TrajectoryError
from ..world.robot import ReachError, Robot
from .clamping import CLAMP_RESOLUTION, SwingClamps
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
from .planner_types import Clamp, Command, Event, EventKind, HitEstimate, Phase, PreparedSwing
from .polynomial_tick import check_times
from .refusal import Refusal, RefusalKind
from .swing_design import design_swing

__all__ = ["SW", "HT", "TICK", "CLAMP_RESOLUTION", "Clamp", "Command", "Event", "EventKind", "HitEstimate",
           "HybridPlanner", "Phase", "swing_duration_ticks"]


class HybridPlanner(SwingClamps, CompiledSwingTicks):
    """The paper's hybrid planner as a 1 kHz state machine (and its modes "sw" and "ht"). Config is immutable; the
    rest is state."""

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
        self.mode = config.mode
        self._replan_ticks = config.replan_ticks  # re-plans on swing ticks that are multiples of this
        self._commit = config.start_policy == "commit"
        self._nominal = np.asarray(config.nominal_hit_point, float)  # m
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
        self.clamps: list[Clamp] = []  # every clamp (start_policy "commit"), in time order
        self.start_clamp: Clamp | None = None  # the swing start's clamp, if its point was clamped
        self._unreachable = False  # the newest point considered had no plan within the limits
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

    def _event(self, t: float, name: EventKind, detail: str = "", clamp: Clamp | None = None) -> None:
        self._record_late()  # (the late re-plans' events come first: they are older)
        self._events.append(Event(round(t, 6), name, detail, clamp))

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
    def target_unreachable(self) -> bool:
        """Whether the newest point the swing considered (at its start, or at its latest re-plan) had no plan within
        the limits: under start_policy "commit" the target in force is then a clamped point (`clamps`), under "wait"
        the previous target was kept. Read after the swing: the swing ended aiming short of the newest point."""
        return self._unreachable

    @property
    def clamp_distance(self) -> float:
        """m: how far the last clamp moved its point (0 when nothing was clamped)."""
        return self.clamps[-1].distance if self.clamps else 0.0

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
            point = self._replan_point(s, estimate)
            before_impact = s < self.duration - 1e-9
            if self._compiled_swing:  # (the generator's own compiled tick: compiled_ticks.py)
                self._compiled_swing_tick(s, point, before_impact)
            else:
                self._stepwise_swing_tick(s, point, before_impact)
            if not before_impact:
                self._q_prev[:] = self.command.q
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

    def _replan_point(self, s: float, estimate: HitEstimate | None) -> np.ndarray | None:
        """The point (m) a swing tick at swing time s re-plans toward, or None: none in mode "sw", none off the
        re-plan period's ticks, an unconfident estimate's only under start_policy "commit" (and only if finite)."""
        if estimate is None or self.mode == "sw":
            return None
        if self._replan_ticks > 1 and int(round(s / TICK)) % self._replan_ticks:
            return None
        if estimate.confident:
            return estimate.point
        if self._commit and np.isfinite(estimate.point).all():
            return estimate.point
        return None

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
        if not (estimate.confident or self._commit and np.isfinite(estimate.point).all()):
            self._attempt_refused(Refusal(RefusalKind.NOT_CONFIDENT, t, value=estimate.sigma,
                                          detail="the estimate's point is not finite" if self._commit else
                                          "the estimate is not confident yet"))
            return
        duration = min(self.t_b, max(shortest, round(estimate.time_to_hit / TICK) * TICK))
        refusal = self._start_swing(t, estimate, duration)
        if refusal is not None and self._commit:
            refusal = self._start_clamped(t, np.asarray(estimate.point, float), duration, refusal)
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
        point = np.asarray(estimate.point, float)
        prepared = self._swing_plan(t, point, duration)
        if isinstance(prepared, Refusal):
            return prepared
        self._begin_swing(t, point, duration, prepared)
        return None

    def _swing_plan(self, t: float, point: np.ndarray, duration: float) -> PreparedSwing | Refusal:
        """A swing to `point` (m) in `duration` s, planned and checked and not started (the generator's lateness of
        it taken back: `_begin_swing` records it), or why there is none."""
        try:
            posture = self.robot.hitting_posture(point, self.config.q2, self.branch)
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
        recorded = self.generator.lateness
        n = len(recorded)
        try:
            plan, refusal = self.generator.start(request, self._check_whole_plan, t)
        except TrajectoryError as exc:
            return Refusal(RefusalKind.NO_TRAJECTORY, t, detail=str(exc))
        finally:
            lateness = recorded[n:]
            del recorded[n:]
        if refusal is not None:
            return refusal
        return PreparedSwing(posture, c_v, c_a, request, plan, lateness)

    def _begin_swing(self, t: float, point: np.ndarray, duration: float, prepared: PreparedSwing) -> None:
        """Start the swing of `_swing_plan` toward `point` (m) at trial time t."""
        posture, c_v, c_a, request, plan, lateness = prepared
        self.generator.lateness.extend(lateness)
        if plan.scale < 1.0:
            self._event(t, EventKind.RUCKIG_LIMITS_SCALED, f"acceleration and jerk bounds x {plan.scale}")
        self.phase = Phase.SWING
        self.swing_start, self.duration = t, duration
        self.hit_plane_x = float(point[0])
        self.q_b_initial = posture.q5dof
        self.q_b = self._hitting_posture_in_state(posture.q5dof)
        self.end_velocity, self.end_acceleration = c_v, c_a
        self.hit_points.append((0.0, point.copy()))
        self.plan = self.first_plan = plan
        self._request = request
        self.command.q5 = posture.q5
        self._event(t, EventKind.SWING_START, f"r_b(0) = {np.round(point, 4).tolist()}, "
                                              f"swing {duration * 1e3:.0f} ms")
        self._write(*plan.evaluate(0.0))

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
    def _stepwise_swing_tick(self, s: float, point: np.ndarray | None, before_impact: bool) -> None:
        """A swing tick at swing time s of a generator without a compiled tick (Ruckig's): the re-plan toward `point`
        (m; None: none this tick) by the generator's `retarget` (`retarget_all` in mode "ht"), and before the
        impact the command and the check."""
        if point is not None:
            if self.mode == "ht":
                self._replan_all(s, point)
            else:
                self._replan_ht(s, point)
        if before_impact:
            self._q_prev[:] = self.command.q
            self._command_and_check(s)

    def _replan_ht(self, s: float, point: np.ndarray) -> None:
        """Eq. 13 with the newest r_b(t), then a new HT trajectory."""
        q_b = self.q_b
        try:
            hand = self.robot.hand_posture(point, q_b[0], q_b[1], self.branch.elbow)
        except ReachError as exc:
            found = self._target_clamped(s, point, exc, lambda p: self.robot.hand_posture(p, q_b[0], q_b[1],
                                                                                          self.branch.elbow))
            if found is None:
                return
            point, hand = found
        else:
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

    def _replan_all(self, s: float, point: np.ndarray) -> None:
        """Mode "ht": the full l^-1 (eq. 12) of the newest r_b(t) on the swing's branch, then a new plan of every joint
        (q2 held, c_v and c_a the swing's)."""
        q_b = self.q_b
        q2, branch = self.config.q2, self.branch
        try:
            posture = self.robot.hitting_posture(point, q2, branch)
        except ReachError as exc:
            found = self._target_clamped(s, point, exc, lambda p: self.robot.hitting_posture(p, q2, branch))
            if found is None:
                return
            point, posture = found
        else:
            self._record_replan(s, point)
        try:
            plan = self.generator.retarget_all(self.plan, s, q_b[:4], posture.q, self._request)
        except TrajectoryError as exc:
            self._keep(Refusal(RefusalKind.NO_TRAJECTORY, self.swing_start + s, detail=str(exc)))
            self._event(self.swing_start + s, EventKind.HT_PLAN_KEPT, str(exc))
            return
        if plan.lateness > TICK:  # (as _replan_ht)
            self._replan_late(s, plan.lateness)
            return
        self.plan = plan
        q_b[0], q_b[HT] = posture.q[0], posture.q[HT]
        q_b[4] = posture.q5
        self.command.q5 = posture.q5

    def _record_replan(self, s: float, point: np.ndarray) -> None:
        """A re-plan at swing time s toward `point` (m: the estimate's, or its clamp), with a posture for it (taken or
        not)."""
        self.replans += 1
        self._unreachable = False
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
