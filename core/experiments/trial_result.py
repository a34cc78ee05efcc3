"""A finished trial's result: its first contact as the outcome judges it, its row's columns, its events and the
first plan of its swing. Built by the steppable trial (core/experiments/stepping.py) once it is over."""

from __future__ import annotations

import math

import numpy as np

from ..planning.generators import TICK
from ..planning.planner import Event, EventKind, HybridPlanner
from ..planning.refusal import Refusal
from ..world.robot import Robot
from ..world.simulation import ContactEpisode
from .outcome import Contact, Outcome
from .rows import TAU_RATIO_COLUMNS
from .trial_inputs import Throw
from .trial_stats import TrialStats


def contact_of(robot: Robot, episode: ContactEpisode) -> Contact:
    """The outcome's view of a contact episode: the velocities of the bat's surface at the contact point
    (Pinocchio's kinematics at the measured states just before and just after) and of the ball, the normal
    and the impulse."""
    (q0, qd0, _, ball_v0), (q1, qd1, _, ball_v1) = episode.before, episode.after
    point = episode.point
    return Contact(episode.t_start, robot.q5_of_point(q0, point), episode.normal, float(episode.impulse),
                   episode.steps, robot.bat_point_velocity(q0, qd0, point), robot.bat_point_velocity(q1, qd1, point),
                   np.array(ball_v0, float), np.array(ball_v1, float), point, np.array(q0, float))


def first_plan_of(planner: HybridPlanner) -> dict | None:
    """The first plan at 1 ms over the swing (trial times), with r_b(0) and q_b(0)."""
    if planner.first_plan is None:
        return None
    s = np.arange(0.0, planner.duration + TICK / 2, TICK)
    q = planner.first_plan.evaluate(s)[0]
    return {"t": (planner.swing_start + s).tolist(), "q": q.tolist(), "r_b0": planner.hit_points[0][1].tolist(),
            "q_b0": planner.q_b_initial.tolist(), "t_b": planner.duration}


def trial_events(planner: HybridPlanner, first_seen, contact: Contact | None, outcome: Outcome) -> list[Event]:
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


def refusal_columns(refusal: Refusal | None, prefix: str) -> dict:
    """A typed refusal as row columns: kind ("" for none), joint (1-4, 5 = q5, 0 = the J2/J3 motors, -1 = none)
    and the amount beyond the limit (in the kind's unit)."""
    if refusal is None:
        return {f"{prefix}_kind": "", f"{prefix}_joint": -1, f"{prefix}_amount": math.nan}
    return {f"{prefix}_kind": str(refusal.kind), f"{prefix}_joint": -1 if refusal.joint is None else refusal.joint,
            f"{prefix}_amount": refusal.amount}


def result_row(planner: HybridPlanner, stats: TrialStats, contact: Contact | None, outcome: Outcome, first_seen,
               zone_refusal: Refusal | None, throw: Throw, contacts: int) -> dict:
    """The row's columns after its identity (row_header): the outcome, the planner's decisions, the contact's and
    the swing's figures (core/experiments/rows.py declares each)."""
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
