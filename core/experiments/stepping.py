"""A trial as an object that steps at 1 kHz: `Trial.reset(seed, throw)`, then `Trial.step(action)` once per 1 ms
tick until the tick it returns is `done`; the trial's `result` (a TrialOutcome: its row, typed outcome, events,
contact) is then set. `run_trial` (core/experiments/trial.py) is this loop with no action; so is a Gymnasium episode
whose policy always answers None (core/experiments/batting_env.py).

One tick, in the order of the clock's marks (STAGES): the cameras expose and process a frame (every
`vision_frame_ticks` ticks, while sensing), the estimator takes the delivered measurement and predicts the crossing
of the hitting plane, the planner (the paper's HybridPlanner) ticks on that estimate, the servo's PD torque is set
toward the tick's joint targets, and the physics steps 1 ms; then the state's sanity check, the trial's end
condition, the bat-ball gap (when the ball is near the arm), the row's running statistics and the hooks.

The joint targets of a tick are the planner's command when the step's `action` is None, else the action's: 4 joint
angles q_d (rad), which the servo is asked to hold (qd_d = 0), or a (2, 4) array of angles q_d (rad) and rates qd_d
(rad/s), the PD law's two inputs (world/simulation.py). The planner runs every tick either way, on the estimates, so
control can pass back to it; a trial in which any tick took an action is judged as the arm's trial, not the plan's
(`classify_unplanned`: no swing window; it ends when its first contact is over, or when the ball is past the robot).
Its row's planner columns (swung, swing_start_t, refusal, ...) stay the planner's, which ran beside the arm.

Sensing stops, unless the trial is told to sense to its end (a log of its sensing; an environment's observations),
once the planner no longer reads estimates and the ball has been seen: nothing of the row depends on the cameras or
the estimator any more (`execute_trial`'s recorded rerun checks that the rows agree).

The optimisations and the recording are hooks (TrialHook: core/experiments/trial_hooks.py), not branches of the
tick: what the trial drives as its cameras (a shared recording of the throw's frames, a log's head angles), the
strike zone's verdict (shared per throw), a shared start taken over at reset and saved before the first swing
attempt's planner step, and observers of each tick and of the end (the log's ticks, the strobe). The benchmark's
`clock` is called with the stage number at each mark (STAGES).
"""

from __future__ import annotations

import copy
import functools
import math
from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np

from ..config import ExperimentConfig
from ..errors import BatbotError, InputError
from ..planning.generators import TICK
from ..planning.planner import Command, HitEstimate, HybridPlanner, Phase
from ..planning.refusal import Refusal
from ..sensing.estimation import HitPrediction, make_estimator
from ..sensing.vision.stereo import StereoMeasurement, StereoVision
from ..world.robot import Robot
from ..world.simulation import ArmState, BatWorld, ContactEpisode
from .aim import aim_of
from .outcome import classify, classify_unplanned
from .records import TrialOutcome
from .shared_start import TrialStart
from .tick_statistics import NOT_FINITE, STOP, sanity
from .trial_inputs import Throw, row_header, trial_rng
from .trial_result import contact_of, result_row, trial_events
from .trial_stats import TrialStats

MAX_TRIAL_TIME = 1.6  # s after release: the ball is long past the robot by then
LAST_TICK = int(MAX_TRIAL_TIME / TICK) - 1  # the index of a trial's last tick (its time limit)

# What happens between the clock's marks k and k + 1 of a tick (the benchmark's names). The robot's own
# computer would run "vision", "estimator", "planner" and "pd": the controller's 1 kHz loop.
STAGES = ("synthesis", "vision", "estimator", "planner", "pd", "physics", "bookkeeping")
CONTROLLER_STAGES = ("vision", "estimator", "planner", "pd")


class TrialError(BatbotError):
    """A trial that cannot count as a hit or a miss (NaN, tunnelling, a joint through its stop)."""


class Tick(NamedTuple):
    """What one step did. Its arrays are the trial's own and are overwritten by the next step: copy to keep."""

    k: int  # the tick's index
    t: float  # s since release, at the tick's start (k * TICK)
    measurement: StereoMeasurement | None  # what the cameras delivered this tick (None: nothing)
    prediction: HitPrediction | None  # the estimator's crossing prediction (None: none yet, or no longer sensing)
    command: Command  # the joint targets the servo was given: the planner's command, or the action's
    state: ArmState  # the arm measured at the tick's end (t + TICK)
    ball: tuple[float, float, float]  # m, the ball's true centre at the tick's end
    gap: float  # m, the bat-ball gap at the tick's end while the ball is near the arm; inf otherwise
    decided: bool  # the trial's end condition holds: its outcome is decided
    done: bool  # the trial is over: decided, or at its time limit (LAST_TICK)
    result: TrialOutcome | None = None  # on the last tick: the trial's result


class TrialHook:
    """Something a trial calls at fixed points of its reset, of every tick and of its end. Every method is optional:
    a trial calls only those a hook overrides, so a point no hook uses costs nothing per tick. A hook keeps the state
    of one trial at a time (its `started` starts it again)."""

    keeps_sensing = False  # the trial must run its cameras and estimator to its end (a log of its sensing)

    def cameras(self, trial: Trial, cameras):
        """At reset: what the trial drives in place of `cameras` (its own, just reset on the throw)."""
        return cameras

    def zone_refusal(self, trial: Trial, compute: Callable[[], Refusal | None]) -> Refusal | None:
        """At reset: the strike zone's verdict on the throw's true crossing, `compute()` (the planner's)."""
        return compute()

    def started(self, trial: Trial) -> None:
        """At the end of reset (a hook may make the trial take over a shared start: `Trial.resume`)."""

    def before_plan(self, trial: Trial, prediction: HitPrediction | None, estimate: HitEstimate | None) -> None:
        """Every tick, after its sensing and before its planner step (`trial.k` is the tick's index)."""

    def after_tick(self, trial: Trial, tick: Tick) -> None:
        """Every tick, after its physics and statistics (before the clock's last mark)."""

    def finished(self, trial: Trial, result: TrialOutcome) -> None:
        """Once, when the trial is over: `result` is its outcome, which a hook may complete (ticks, strobe)."""


def _overriding(hooks: Sequence[TrialHook], name: str) -> list[Callable]:
    """The bound `name` methods of the hooks that override TrialHook's."""
    return [getattr(h, name) for h in hooks if getattr(type(h), name) is not getattr(TrialHook, name)]


def _no_clock(_stage: int) -> None:
    """The clock of an unmeasured trial."""


class Trial:
    """One trial of one configuration, steppable one 1 ms tick at a time; `reset` starts it on a throw.

    `world` is the PyBullet world to run in (None: its own, closed by `close`); `hooks` (TrialHook) are called in
    their order; `clock(stage)` (the benchmark's) at each mark of STAGES; `sense_to_end` keeps the cameras and the
    estimator running to the trial's end. Between steps: `k` is the next tick's index, `world` holds the arm's and
    the ball's state, `planner`, `estimator` and `vision` the controller's, `result` the outcome once it is over."""

    def __init__(self, config: ExperimentConfig, robot: Robot | None = None, world: BatWorld | None = None, *,
                 hooks: Sequence[TrialHook] = (), clock: Callable[[int], None] | None = None,
                 sense_to_end: bool = False):
        self.config = config
        self.robot = robot if robot is not None else Robot(config.robot_profile)
        self._own_world = world is None
        self.world = world if world is not None else BatWorld(self.robot, config.sim, config.ball)
        self.hooks = tuple(hooks)
        self._mark = clock or _no_clock
        self._sense_to_end = sense_to_end or any(h.keeps_sensing for h in self.hooks)
        self._camera_hooks, self._zone_hooks, self._started_hooks, self._before_plan, self._after_tick, \
            self._finished_hooks = (_overriding(self.hooks, name) for name in (
                "cameras", "zone_refusal", "started", "before_plan", "after_tick", "finished"))
        limits = self.robot.limits
        self._q_min, self._q_max = np.asarray(limits.position_min, float), np.asarray(limits.position_max, float)
        self._usable_q5 = (float(limits.q5_min), float(limits.q5_max))  # m, the bat's usable length
        self._ball_r, self._bat_r = config.ball.radius, self.robot.bat_radius  # m
        self._follow_through = config.sim.follow_through
        self._arrival_delay = config.estimator.arrival_delay  # s, the estimates' timing error (eq. 20's Δt; 0: none)
        self._frame_ticks = config.vision_frame_ticks  # the cameras expose every frame_ticks ticks (1 at 1 kHz)
        self._action_command = Command()  # an action's targets, as a command (overwritten every action tick)
        self.planner: HybridPlanner | None = None
        self.result: TrialOutcome | None = None
        self._running = False  # reset, and no tick has ended it (or raised)

    def close(self) -> None:
        """Close the trial's own world (a world it was given stays open)."""
        if self._own_world:
            self.world.close()

    def __enter__(self) -> Trial:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---- reset ----------------------------------------------------------------------------------------------------
    def reset(self, seed: int, throw: Throw) -> None:
        """Start the trial on `throw` with the noise of (`seed`, the throw's id) (`trial_rng`): a new planner,
        estimator and cameras (aimed at the release point), the world at the planner's start posture with the ball
        released; tick 0 is next (or a later one, if a hook made it take over a shared start)."""
        config, robot = self.config, self.robot
        self.seed, self.throw = int(seed), throw
        self.k, self.first_seen, self.result, self.action_ticks = 0, None, None, 0
        planner = self.planner = HybridPlanner(robot, config.planner)
        self._aim = aim_of(config, robot, planner)
        self.zone_refusal = self._zone_verdict()
        self.estimator = make_estimator(config.estimator, config.ball)
        cameras = StereoVision(config.vision, trial_rng(seed, throw.throw_id))
        cameras.reset(throw.position)
        for wrap in self._camera_hooks:
            cameras = wrap(self, cameras)
        self.vision = cameras
        self.world.reset(planner.q_s, throw.position, throw.velocity, throw.spin, throw.late_break)
        self.stats = TrialStats(robot)
        self._sensing = Trial._sense_frame  # (a plain function: the trial holds no bound method of its own)
        self.ball = self.world.ball_position()  # m, plain floats
        for started in self._started_hooks:
            started(self)
        self._running = True

    def _zone_verdict(self) -> Refusal | None:
        """The strike zone's verdict on the throw's true hitting point (None: in the zone, or no crossing known): its
        true crossing aimed at as the planner aims at an estimate's (with planner.aim "contact", the ball's true
        centre at the contact instant); the hooks may share it between trials."""
        throw = self.throw
        if throw.crossing is None:
            return None
        verdict = functools.partial(self.planner.zone_refusal, self._aim(throw.crossing, throw.crossing_velocity))
        for hook in self._zone_hooks:
            verdict = functools.partial(hook, self, verdict)
        return verdict()

    def resume(self, start: TrialStart) -> None:
        """Take over a source trial's state at its tick `start.k`, after that tick's sensing (a TrialStart,
        core/experiments/shared_start.py): the world, the cameras, copies of the estimator and the statistics; the
        next step runs that tick from its planner step on, with the source's prediction."""
        self.world.restore_state(start.world)
        self.vision.resume_at(start.cameras)
        self.estimator, self.stats = copy.deepcopy(start.estimator), copy.deepcopy(start.stats)
        self.k, self.first_seen = start.k, start.first_seen
        self._taken_over = start.prediction
        self._sensing = Trial._sense_taken_over
        self.ball = self.world.ball_position()

    # ---- one tick -------------------------------------------------------------------------------------------------
    def step(self, action=None) -> Tick:
        """One 1 ms tick toward the planner's command (`action` None) or the action's joint targets (4 angles, rad;
        or a (2, 4) array of angles, rad, and rates, rad/s). TrialError for a non-finite state, a joint through its
        stop, or a ball through the bat; the trial then stays stopped (until the next reset)."""
        if not self._running:
            raise InputError("trial.step", "the trial is not running (over, failed, or never reset): call "
                                           "reset(seed, throw)")
        self._running = False  # (until this tick ends without raising)
        k = self.k
        t = k * TICK
        mark, world, planner = self._mark, self.world, self.planner
        mark(0)
        m, pred = self._sensing(self, k, t)
        mark(3)
        estimate = None if pred is None else HitEstimate(self._aim(pred.point, pred.velocity),
                                                         pred.time_to_hit - self._arrival_delay, pred.confident,
                                                         float(max(pred.sigma.tolist())))
        for before_plan in self._before_plan:
            before_plan(self, pred, estimate)
        cmd = planner.tick(t, estimate)
        if action is not None:
            cmd = self._action_targets(action, cmd)
        mark(4)
        world.servo(cmd.q, cmd.qd)
        mark(5)
        state = world.advance()
        ball = self.ball = world.ball_position()
        mark(6)
        _sanity(t, state.q, state.qd, ball, self._q_min, self._q_max)
        decided = self._decided(t, ball)
        gap = self._near_gap(t, ball)
        self.stats.update(t, cmd, state, gap, planner, self.robot, touched=bool(world.contacts))
        tick = Tick(k, t, m, pred, cmd, state, ball, gap, decided, decided or k == LAST_TICK)
        for after_tick in self._after_tick:
            after_tick(self, tick)
        mark(7)
        self.k = k + 1
        if tick.done:
            return tick._replace(result=self._finish(t))
        self._running = True
        return tick

    def _sense_frame(self, k: int, t: float) -> tuple[StereoMeasurement | None, HitPrediction | None]:
        """(measurement, prediction) of tick k at t (s): a frame on the frame ticks, while sensing (clock marks 1 and
        2 around the host's processing), the estimator's update and its prediction of the crossing."""
        mark, planner = self._mark, self.planner
        sensing = self._sense_to_end or self.first_seen is None or planner.reads_estimates
        frame = sensing and k % self._frame_ticks == 0
        if frame:
            self.vision.expose(t, self.ball)
        mark(1)
        m = self.vision.process(t) if frame else None
        mark(2)
        if m is not None:
            if self.first_seen is None:
                self.first_seen = t
            self.estimator.update(m.t_capture, m.position)
        if not sensing:
            return m, None
        plane = planner.hit_plane_x if planner.hit_plane_x is not None else self.config.estimator.zone_x
        return m, self.estimator.predict_crossing(t, plane)

    def _sense_taken_over(self, k: int, t: float) -> tuple[None, HitPrediction | None]:
        """The sensing of the tick a resumed trial took over: the source's (its cameras and estimator were taken
        over after it), once; the ticks after it sense as any."""
        self._sensing = Trial._sense_frame
        return None, self._taken_over

    def _action_targets(self, action, planned: Command) -> Command:
        """The action's joint targets as this tick's command (no acceleration; the planned q5 and phase)."""
        q_d, qd_d = joint_targets(action)
        cmd = self._action_command
        cmd.q, cmd.qd = q_d, qd_d
        cmd.qdd[:] = 0.0
        cmd.q5, cmd.phase = planned.q5, planned.phase
        self.action_ticks += 1
        return cmd

    def _decided(self, t: float, ball) -> bool:
        """The trial's end condition at the end of the tick at t (s): the plan's, or the driven arm's."""
        if self.action_ticks:
            return _arm_finished(ball, self.world.contacts, t)
        return _finished(self.planner, ball, self.world.contacts, t, self._follow_through)

    def _near_gap(self, t: float, ball) -> float:
        """The bat-ball gap (m) while the ball is near the arm, else inf (no contact possible, no gap worth
        measuring); TrialError if the ball's centre is inside the bat with no contact (tunnelling)."""
        world = self.world
        if not world.ball_near_arm():
            return math.inf
        dist, _s = world.bat_distance(ball)
        if world.passed_through(ball, dist):
            raise TrialError(f"ball passed through the bat at t = {t:.3f} s (centre {dist * 1e3:.1f} mm from its "
                             f"axis, no contact)")
        return dist - self._ball_r - self._bat_r

    def bat_ball_gap(self, ball) -> float:
        """The gap (m) between the bat's surface and the ball centred at `ball` (m), wherever the ball is."""
        dist, _s = self.world.bat_distance(ball)
        return dist - self._ball_r - self._bat_r

    # ---- the end --------------------------------------------------------------------------------------------------
    def _finish(self, t: float) -> TrialOutcome:
        """The trial's result after its last tick at t (s): the outcome of its first contact, its row, its events."""
        planner, robot, contacts = self.planner, self.robot, self.world.contacts
        planner.finish(t)
        contact = contact_of(robot, contacts[0]) if contacts else None
        if self.action_ticks:
            outcome = classify_unplanned(contact, self.config.outcome, self._usable_q5)
        else:
            outcome = classify(contact, planner.swing_start is not None, planner.planned_impact, self.config.outcome,
                               self._usable_q5, planner.target_unreachable)
        row = result_row(planner, self.stats, contact, outcome, self.first_seen, self.zone_refusal, self.throw,
                         len(contacts))
        row["sim_time"] = t + TICK  # s of simulated time this trial took
        self.result = TrialOutcome({**row_header(self.config, self.throw, self.seed), **row}, [],
                                   trial_events(planner, self.first_seen, contact, outcome), [], None, contact, outcome)
        for finished in self._finished_hooks:
            finished(self, self.result)
        return self.result


def joint_targets(action) -> tuple[np.ndarray, np.ndarray]:
    """(q_d rad, qd_d rad/s) of an action, copied: 4 joint angles (held: qd_d = 0) or a (2, 4) array of angles and
    rates. InputError for another shape or a non-finite value."""
    targets = np.array(action, dtype=float)
    if targets.shape not in ((4,), (2, 4)) or not np.isfinite(targets).all():
        raise InputError("action", f"needs 4 finite joint angles (rad) or a (2, 4) array of angles (rad) and rates "
                                   f"(rad/s), got {action!r}")
    if targets.shape == (4,):
        return targets, np.zeros(4)
    return targets[0].copy(), targets[1].copy()


def _finished(planner, ball_p, contacts: list[ContactEpisode], t, follow_through: bool) -> bool:
    """The trial has decided: the ball is past the robot (or its first contact is over and the swing window
    with it), and, if `follow_through`, the arm is at rest again."""
    if planner.phase is Phase.NO_SWING:
        return ball_p[0] < -0.3 or t > 1.0
    if planner.phase is Phase.DONE:
        return True
    if follow_through or planner.phase is not Phase.FOLLOW_THROUGH:
        return False
    past_impact = t >= planner.planned_impact + 0.05
    if contacts:
        return past_impact and not contacts[0].open
    return past_impact and ball_p[0] < -0.3


def _arm_finished(ball_p, contacts: list[ContactEpisode], t) -> bool:
    """A driven arm's trial has decided (no plan to wait for): its first contact is over, or, without one, the ball
    is past the robot (x < -0.3 m) or 1 s has passed."""
    if contacts:
        return not contacts[0].open
    return ball_p[0] < -0.3 or t > 1.0


def _sanity(t, q, qd, ball_p, q_min, q_max) -> None:
    """TrialError for a non-finite state or a joint more than 0.05 rad past a mechanical stop (q_min, q_max rad;
    the compiled check)."""
    code = sanity(q, qd, ball_p, q_min, q_max, 0.05)
    if code == NOT_FINITE:
        raise TrialError(f"non-finite state at t = {t:.3f} s")
    if code >= STOP:
        j = code - STOP
        raise TrialError(f"J{j + 1} at {float(q[j]):+.3f} rad, beyond its stop, at t = {t:.3f} s")
