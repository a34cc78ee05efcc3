"""One trial: one throw, one configuration, one seed -> one result row (and optionally a log).

The loop closes at 1 kHz as on the real robot: physics (PyBullet) -> two cameras -> estimator ->
hybrid planner -> PD servo -> physics. Time t is measured from the ball's release.

The row's outcome (core/experiments/outcome.py) is judged from the simulation's first bat-ball contact episode
(core/world/simulation.py): its normal impulse, the bat's velocity at the contact point just before it, and the
ball's velocities just before and just after it. The row also records whether the throw's true hitting point
(its true crossing of the hitting plane, aimed at as the planner aims: `contact_aim`) lies in the planner's strike
zone, so a reader can tell an estimator's refusal from a ball no swing could reach.

The cameras expose every `vision_frame_ticks` ticks (1 at 1 kHz; a slower camera's frame period is a whole number of
ticks), the estimator predicts and the planner and the servo run every tick.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..config import ExperimentConfig
from ..errors import BatbotError
from ..planning.generators import TICK
from ..planning.planner import Event, EventKind, HitEstimate, HybridPlanner, Phase
from ..planning.refusal import Refusal
from ..provenance import row_identity
from ..sensing.estimation import make_estimator
from ..sensing.vision.replay import SharedFrames
from ..sensing.vision.stereo import StereoVision
from ..world.ball import LateBreak
from ..world.robot import Robot
from ..world.simulation import BatWorld, ContactEpisode
from .aim import Aim, aim_of
from .outcome import Contact, Outcome, classify
from .records import ALL_TICKS, Recording, TickRecord, TrialOutcome
from .rows import TAU_RATIO_COLUMNS
from .shared_start import SharedStarts
from .tick_statistics import (
    NOT_FINITE,
    STOP,
    sanity,
)
from .trial_stats import TrialStats

MAX_TRIAL_TIME = 1.6  # s after release: the ball is long past the robot by then


class TrialError(BatbotError):
    """A trial that cannot count as a hit or a miss (NaN, tunnelling, a joint through its stop)."""


@dataclass(frozen=True)
class Throw:
    """Release state of one throw (world frame, SI units), its id, its late break (if it has one: part of the true
    physics, applied by the simulator), and (if known) where it truly crosses the hitting plane (m) and how far its
    hitting point truly moves during the swing (m)."""

    throw_id: int
    position: np.ndarray  # m
    velocity: np.ndarray  # m/s
    spin: np.ndarray  # rad/s
    crossing: np.ndarray | None = None  # m, the true crossing point of the hitting plane
    set_id: str = ""  # the identity of the throw's set (core/throws/files.py `throw_set_id`; '': a throw on its own)
    late_break: LateBreak | None = None  # the extra acceleration (m/s²) and its onset (s after release); None: none
    true_shift: float = math.nan  # m, the true shift of the hitting point during the swing (nan: not known)
    family: str = ""  # human, magnus or late_break ('': not known)
    crossing_velocity: np.ndarray | None = None  # m/s, the ball's true velocity at the crossing

    @classmethod
    def from_row(cls, row) -> Throw:
        """From a row of a throws table (core/throws/files.py schema; `throw_records` adds its set's id). A row
        without break columns has no late break; one without shift columns an unknown (nan) true_shift."""
        crossing = crossing_velocity = None
        if all(k in row for k in ("cross_x", "cross_y", "cross_z")):
            crossing = np.array([row["cross_x"], row["cross_y"], row["cross_z"]], float)
        if all(k in row for k in ("cross_vx", "cross_vy", "cross_vz")):
            crossing_velocity = np.array([row["cross_vx"], row["cross_vy"], row["cross_vz"]], float)
        return cls(int(row["throw_id"]),
                   np.array([row["release_x"], row["release_y"], row["release_z"]], float),
                   np.array([row["release_vx"], row["release_vy"], row["release_vz"]], float),
                   np.array([row["spin_x"], row["spin_y"], row["spin_z"]], float), crossing,
                   str(row.get("throw_set", "") or ""), LateBreak.of_row(row), float(row.get("true_shift", math.nan)),
                   str(row.get("family", "") or ""), crossing_velocity)


def trial_rng(seed: int, throw_id: int) -> np.random.Generator:
    """The noise of one trial: from the run's root seed and the throw alone, so every configuration
    (every planner variant, both estimators) sees the same noise draws on the same throw."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(throw_id)]))


def config_hash(config: ExperimentConfig) -> str:
    """A short stable hash of a configuration (its canonical JSON)."""
    text = json.dumps(config.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def trial_id(config: ExperimentConfig, throw: Throw, seed: int) -> str:
    """Id of one trial: a hash of the config, the throw's identity and the seed. A throw of a set is its set's id and
    its index (a drawn set's id hashes its config and seed, a file's its content), so an id never depends on the last
    bits of a computed float, which another BLAS kernel or CPU changes; a throw on its own (no set) is named by its
    release state as given."""
    if throw.set_id:
        which = [throw.set_id, str(throw.throw_id)]
    else:
        which = [*(repr(float(v)) for v in (*throw.position, *throw.velocity, *throw.spin)), str(throw.throw_id)]
    return hashlib.sha256("|".join([config_hash(config), *which, str(int(seed))]).encode()).hexdigest()[:16]


def row_header(config: ExperimentConfig, throw: Throw, seed: int) -> dict:
    """The columns every row starts with: its identity and the code that computed it."""
    return {"trial_id": trial_id(config, throw, seed), "seed": int(seed), "config_hash": config_hash(config),
            **row_identity(), "throw_set": throw.set_id, "throw_id": throw.throw_id, "variant": config.planner.variant,
            "estimator": config.estimator.kind, "ball_restitution": config.ball.restitution}


def run_trial(config: ExperimentConfig, robot: Robot, throw: Throw, seed: int, keep_ticks: bool = False,
              world: BatWorld | None = None, strobe_every: float | None = None,
              clock: Callable[[int], None] | None = None, image_every: int = 0,
              frames: SharedFrames | None = None, starts: SharedStarts | None = None,
              recording: Recording = ALL_TICKS) -> TrialOutcome:
    """Run one trial and return its result row; errors of the physics become TrialError.

    `keep_ticks` records the ticks (TrialOutcome.ticks) that `recording` asks for: every tick with everything by
    default, or (a summary log's) every `recording.every`-th without the sensing; the row is the same either way.

    `strobe_every` (s) renders PyBullet TinyRenderer frames that far apart around the swing (Fig. 10).
    `image_every` (frames; 0: never) keeps both cameras' images in the tick records that often (with keep_ticks).
    `clock` (the benchmark's) is called with the stage number as each tick passes the marks in STAGES.
    `frames` shares the cameras' frames with the other trials of the same throw run with it (a sweep's batch:
    core/sensing/vision/replay.py); the row, and a recorded trial's ticks, are the same with or without (a trial that
    keeps images uses its own cameras). `starts` (with `frames`) shares the ticks before the first swing attempt with
    the trials of the same throw and configuration but for the trajectory generator, and the strike zone's verdict on
    the throw's crossing with those of the same planner config (core/experiments/shared_start.py; only trials that
    record nothing, strobe nothing and are not clocked take part); the row is the same."""
    own_world = world is None
    world = world or BatWorld(robot, config.sim, config.ball)
    if keep_ticks or strobe_every or clock is not None or frames is None:
        starts = None
    try:
        outcome = _run(config, robot, throw, trial_rng(seed, throw.throw_id), world, keep_ticks, strobe_every,
                       clock, image_every, frames, seed, starts, recording)
    finally:
        if own_world:
            world.close()
    outcome.row = {**row_header(config, throw, seed), **outcome.row}
    return outcome


# What happens between the clock's marks k and k + 1 of a tick (the benchmark's names). The robot's own
# computer would run "vision", "estimator", "planner" and "pd": the controller's 1 kHz loop.
STAGES = ("synthesis", "vision", "estimator", "planner", "pd", "physics", "bookkeeping")
CONTROLLER_STAGES = ("vision", "estimator", "planner", "pd")


def _no_clock(_stage: int) -> None:
    """The clock of an unmeasured trial."""


def frames_keys(config: ExperimentConfig, throw: Throw, seed: int) -> tuple[tuple, str]:
    """What a trial's camera frames depend on besides the ball's path: the throw (its noise streams come from the
    seed and the throw id; the cameras start aimed at its release point) and the vision config."""
    return (int(seed), throw.throw_id, *map(float, throw.position)), config.vision.model_dump_json()


def start_key(config: ExperimentConfig, planner: HybridPlanner) -> str:
    """What a trial's ticks before its first swing attempt depend on besides the throw: the config but for the
    trajectory generator (its variant and Ruckig's bounds), which acts only from that attempt on, and the start
    posture the arm holds until then (rad; derived from the config, named for safety's sake)."""
    generic = config.with_fields({"planner.variant": "quintic", "planner.ruckig_bounds": "lowest"})
    return f"{generic.model_dump_json()}|{planner.q_s.tobytes().hex()}"


def _zone_refusal(config: ExperimentConfig, planner: HybridPlanner, throw: Throw, throw_key: tuple,
                  starts: SharedStarts | None, aim: Aim) -> Refusal | None:
    """The strike zone's verdict on the throw's true hitting point (None: in the zone, or no crossing known): its
    true crossing aimed at as the planner aims at an estimate's (`aim`: with planner.aim "contact", the ball's true
    centre at the contact instant). With `starts`, computed once per throw (`throw_key`, frames_keys) for the trials of
    one robot, ball and planner config."""
    if throw.crossing is None:
        return None
    point = aim(throw.crossing, throw.crossing_velocity)
    if starts is None:
        return planner.zone_refusal(point)
    planner_key = f"{config.robot_profile}|{config.ball.radius!r}|{config.planner.model_dump_json()}"
    return starts.zone_refusal(throw_key, planner_key, lambda: planner.zone_refusal(point))


def _run(config, robot, throw, rng, world, keep_ticks, strobe_every, clock, image_every, frames, seed,
         starts=None, recording: Recording = ALL_TICKS) -> TrialOutcome:
    planner = HybridPlanner(robot, config.planner)
    aim = aim_of(config, robot, planner)
    throw_key, vision_key = frames_keys(config, throw, seed)
    zone_refusal = _zone_refusal(config, planner, throw, throw_key, starts, aim)
    estimator = make_estimator(config.estimator, config.ball)
    vision = StereoVision(config.vision, rng)
    vision.reset(throw.position)
    if frames is not None and not (keep_ticks and image_every):  # (a log's images are its own cameras' exposures)
        vision = frames.cameras(vision, throw_key, vision_key)
    world.reset(planner.q_s, throw.position, throw.velocity, throw.spin, throw.late_break)
    mark = clock or _no_clock
    ball_r, bat_r, follow_through = config.ball.radius, robot.bat_radius, config.sim.follow_through
    arrival_delay = config.estimator.arrival_delay  # s, the estimates' timing error (eq. 20's Δt; 0: none)
    stats = TrialStats(robot)
    q_min, q_max = np.asarray(robot.limits.position_min, float), np.asarray(robot.limits.position_max, float)
    ticks: list[TickRecord] = []
    strobe: list = []
    first_seen = None
    first_k, forked_pred, keys = 0, None, None
    if starts is not None:
        keys = (throw_key, start_key(config, planner))
        start = starts.start_for(*keys, world)
        if start is not None:  # take over the source's state at its first swing attempt, before its planner ran
            world.restore_state(start.world)
            vision.resume_at(start.cameras)
            estimator, stats = copy.deepcopy(start.estimator), copy.deepcopy(start.stats)
            first_k, first_seen, forked_pred = start.k, start.first_seen, start.prediction
    ball_p = world.ball_position()  # m, plain floats
    # A recorded trial's log keeps the sensing (its measurements, predictions, heads and images) to the end, unless
    # its recording leaves the sensing out and keeps no images.
    log_sensing = keep_ticks and (recording.sensing or image_every > 0)
    frame_ticks = config.vision_frame_ticks  # the cameras expose every frame_ticks ticks (1 at 1 kHz)
    last_k = int(MAX_TRIAL_TIME / TICK) - 1
    for k in range(first_k, last_k + 1):
        t = k * TICK
        mark(0)
        # Once the planner no longer reads estimates (and the ball has been seen), nothing of the row depends on the
        # cameras or the estimator any more: a trial stops running them, unless its log keeps them
        # (`execute_trial`'s recorded rerun checks that the rows agree).
        sensing = log_sensing or first_seen is None or planner.reads_estimates
        heads = m = None
        if forked_pred is not None:  # this tick's sensing is the source's (its cameras and estimator are taken over)
            pred, forked_pred = forked_pred, None
        else:
            frame = sensing and k % frame_ticks == 0
            if frame:
                vision.expose(t, ball_p)
                heads = vision.pan_tilt() if log_sensing else None  # the angles of this exposure, before the servo step
            mark(1)
            m = vision.process(t) if frame else None
            mark(2)
            if m is not None:
                first_seen = t if first_seen is None else first_seen
                estimator.update(m.t_capture, m.position)
            plane = planner.hit_plane_x if planner.hit_plane_x is not None else config.estimator.zone_x
            pred = estimator.predict_crossing(t, plane) if sensing else None
        mark(3)
        estimate = None if pred is None else HitEstimate(aim(pred.point, pred.velocity),
                                                         pred.time_to_hit - arrival_delay, pred.confident,
                                                         float(max(pred.sigma.tolist())))
        if keys is not None and planner.would_attempt(estimate):
            if starts.wants(*keys):
                starts.save(*keys, world, k, first_seen, pred, vision, estimator, stats)
            keys = None  # (a trial saves or forks at its first attempt only)
        cmd = planner.tick(t, estimate)
        mark(4)
        world.servo(cmd.q, cmd.qd)
        mark(5)
        state = world.advance()
        ball_p = world.ball_position()
        mark(6)
        q = state.q
        _sanity(t, q, state.qd, ball_p, q_min, q_max)
        done = _finished(planner, ball_p, world.contacts, t, follow_through)
        images = image_every > 0 and k % image_every == 0
        record = keep_ticks and (k % recording.every == 0 or images or done or k == last_k)
        gap = math.inf  # m; the ball is not near the arm: no contact possible, no gap worth measuring
        near = world.ball_near_arm()
        if record or near:  # (a log has the gap at every tick it keeps; the row takes it only when near, log or not)
            dist, _s = world.bat_distance(ball_p)
            gap = dist - ball_r - bat_r
            if world.passed_through(ball_p, dist):
                raise TrialError(f"ball passed through the bat at t = {t:.3f} s (centre {dist * 1e3:.1f} mm from "
                                 f"its axis, no contact)")
        stats.update(t, cmd, state, gap if near else math.inf, planner, robot, touched=bool(world.contacts))
        if strobe_every and planner.swing_start is not None and _strobe_due(t, planner, strobe_every, strobe):
            strobe.append((t, world.render()))
        if record:
            ball_p_array, ball_v, _ = world.ball_state()  # (this step's own arrays: nothing writes them)
            ticks.append(TickRecord(t, ball_p_array, ball_v, m, pred, str(cmd.phase), cmd.q.copy(),
                                    cmd.qd.copy(), cmd.qdd.copy(), cmd.q5, q.copy(), state.qd.copy(),
                                    state.tau.copy(), gap, heads, vision.last_images() if images else None))
        mark(7)
        if done:
            break
    planner.finish(t)
    contact = contact_of(robot, world.contacts[0]) if world.contacts else None
    usable = (float(robot.limits.q5_min), float(robot.limits.q5_max))
    outcome = classify(contact, planner.swing_start is not None, planner.planned_impact, config.outcome, usable,
                       planner.target_unreachable)
    row = _row(planner, stats, contact, outcome, first_seen, zone_refusal, throw, len(world.contacts))
    row["sim_time"] = t + TICK  # s of simulated time this trial took
    events = _trial_events(planner, first_seen, contact, outcome)
    return TrialOutcome(row, ticks, events, strobe, _first_plan(planner) if keep_ticks else None, contact)


def contact_of(robot: Robot, episode: ContactEpisode) -> Contact:
    """The outcome's view of a contact episode: the velocities of the bat's surface at the contact point
    (Pinocchio's kinematics at the measured states just before and just after) and of the ball, the normal
    and the impulse."""
    (q0, qd0, _, ball_v0), (q1, qd1, _, ball_v1) = episode.before, episode.after
    point = episode.point
    return Contact(episode.t_start, robot.q5_of_point(q0, point), episode.normal, float(episode.impulse),
                   episode.steps, robot.bat_point_velocity(q0, qd0, point), robot.bat_point_velocity(q1, qd1, point),
                   np.array(ball_v0, float), np.array(ball_v1, float), point, np.array(q0, float))


def _first_plan(planner: HybridPlanner) -> dict | None:
    """The first plan at 1 ms over the swing (trial times), with r_b(0) and q_b(0)."""
    if planner.first_plan is None:
        return None
    s = np.arange(0.0, planner.duration + TICK / 2, TICK)
    q = planner.first_plan.evaluate(s)[0]
    return {"t": (planner.swing_start + s).tolist(), "q": q.tolist(), "r_b0": planner.hit_points[0][1].tolist(),
            "q_b0": planner.q_b_initial.tolist(), "t_b": planner.duration}


def _trial_events(planner: HybridPlanner, first_seen, contact: Contact | None, outcome: Outcome) -> list[Event]:
    """The planner's events with the trial's own: first detection, contact and the outcome."""
    events = list(planner.events)
    if first_seen is not None:
        events.append(Event(first_seen, EventKind.FIRST_DETECTION))
    if contact is not None:
        events.append(Event(contact.t, EventKind.CONTACT, f"q5 = {contact.q5:.3f} m, bat {contact.bat_speed:.2f} m/s, "
                                                          f"impulse {contact.impulse:.4f} N s"))
    end = max([e.t for e in events], default=0.0)
    events.append(Event(end, EventKind.OUTCOME, str(outcome)))
    return sorted(events, key=lambda e: e.t)


def _strobe_due(t: float, planner, every: float, frames: list) -> bool:
    """A frame every `every` s from swing start to 90 ms after the planned impact."""
    s = t - planner.swing_start
    if s > planner.duration + 0.09 + 1e-9:
        return False
    return abs(s / every - round(s / every)) < 1e-6 and len(frames) <= round(s / every)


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


def _sanity(t, q, qd, ball_p, q_min, q_max) -> None:
    """TrialError for a non-finite state or a joint more than 0.05 rad past a mechanical stop (q_min, q_max rad;
    the compiled check)."""
    code = sanity(q, qd, ball_p, q_min, q_max, 0.05)
    if code == NOT_FINITE:
        raise TrialError(f"non-finite state at t = {t:.3f} s")
    if code >= STOP:
        j = code - STOP
        raise TrialError(f"J{j + 1} at {float(q[j]):+.3f} rad, beyond its stop, at t = {t:.3f} s")


def refusal_columns(refusal: Refusal | None, prefix: str) -> dict:
    """A typed refusal as row columns: kind ("" for none), joint (1-4, 5 = q5, 0 = the J2/J3 motors, -1 = none)
    and the amount beyond the limit (in the kind's unit)."""
    if refusal is None:
        return {f"{prefix}_kind": "", f"{prefix}_joint": -1, f"{prefix}_amount": math.nan}
    return {f"{prefix}_kind": str(refusal.kind), f"{prefix}_joint": -1 if refusal.joint is None else refusal.joint,
            f"{prefix}_amount": refusal.amount}


def _row(planner: HybridPlanner, stats: TrialStats, contact: Contact | None, outcome: Outcome, first_seen,
         zone_refusal: Refusal | None, throw: Throw, contacts: int) -> dict:
    crossing_known = throw.crossing is not None
    swung = planner.swing_start is not None
    nan3 = np.full(3, math.nan)
    exit_v = contact.ball_velocity_out if contact else nan3
    moved = (float(np.linalg.norm(planner.hit_points[-1][1] - planner.hit_points[0][1]))
             if planner.hit_points else math.nan)
    n = max(stats.swing_ticks, 1)
    return {
        "outcome": str(outcome),
        "hit": outcome is Outcome.BATTED,
        "contact": contact is not None,
        "swung": swung,
        **refusal_columns(planner.refusal, "refusal"),
        "refused_attempts": len(planner.refusals),
        "error": "",
        "error_kind": "",
        "cross_in_zone": (zone_refusal is None) if crossing_known else None,
        **refusal_columns(zone_refusal, "cross_refusal"),
        "first_seen_t": math.nan if first_seen is None else first_seen,
        "swing_start_t": planner.swing_start if swung else math.nan,
        "swing_start_delay": (planner.swing_start - first_seen) if swung and first_seen is not None else math.nan,
        "swing_time": planner.duration if swung else math.nan,
        "contact_t": contact.t if contact else math.nan,
        "timing_error": (contact.t - planner.planned_impact) if contact and swung else math.nan,
        "contact_q5": contact.q5 if contact else math.nan,
        "planned_q5": float(planner.q_b[4]) if planner.q_b is not None else math.nan,
        "contacts": contacts,
        "min_bat_ball_gap": stats.min_gap if math.isfinite(stats.min_gap) else math.nan,  # nan: never near
        "bat_speed_at_contact": contact.bat_speed if contact else math.nan,
        "bat_normal_speed": contact.bat_normal_speed if contact else math.nan,
        "normal_impulse": contact.impulse if contact else math.nan,
        "contact_cor": contact.restitution if contact else math.nan,
        "contact_cor_bat_before": contact.restitution_bat_before if contact else math.nan,
        "bat_speed_at_impact": stats.bat_speed_at_impact,
        "peak_bat_speed": stats.peak_bat_speed if swung else math.nan,
        "exit_speed": float(np.linalg.norm(exit_v)),
        "exit_vx": float(exit_v[0]), "exit_vy": float(exit_v[1]), "exit_vz": float(exit_v[2]),
        "exit_azimuth": contact.exit_azimuth if contact else math.nan,
        "exit_elevation": contact.exit_elevation if contact else math.nan,
        "hit_point_moved": moved,
        **{c: float(ratio) for c, ratio in zip(TAU_RATIO_COLUMNS, stats.peak_tau_ratio, strict=True)},
        "true_shift": throw.true_shift,
        "clamps": len(planner.clamps),
        "clamp_distance": planner.clamp_distance if swung else math.nan,
        "target_unreachable": planner.target_unreachable if swung else False,
        "peak_tau_rate": stats.peak_tau_rate,
        "rms_jerk_qd": math.sqrt(stats.jerk_sq / n),
        "torque_rate_jump_start": stats.torque_rate_jump["start"],
        "torque_rate_jump_impact": stats.torque_rate_jump["impact"],
        "rms_tracking_error": math.sqrt(stats.track_sq / n),
        "limit_violations": len(planner.violations),
        "max_lateness": planner.max_lateness,  # s, of every Ruckig plan computed, taken or not
        "kept_targets": len(planner.kept),  # HT re-plans not taken: no posture on the branch, or a late Ruckig plan
        "bound_scale": planner.first_plan.scale if planner.first_plan is not None else math.nan,
    }
