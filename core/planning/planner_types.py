"""The hybrid planner's types (core/planning/planner.py): its phases, its events and their kinds, the estimate it is
ticked with, the command it gives, and a clamp's record."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum
from typing import NamedTuple

import numpy as np

from .generators import SwingPlan, SwingRequest
from .refusal import Refusal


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
    SWING_START_CLAMPED = "swing_start_clamped"  # start_policy "commit": the swing starts toward a clamped point
    TARGET_CLAMPED = "target_clamped"  # start_policy "commit": a re-plan's point had no posture, its clamp is taken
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
class Clamp:
    """A point with no plan within the limits, moved along the straight line toward an `anchor` (the nominal hitting
    point at swing start; the last target point with a posture during the swing) to the farthest point that has one
    (to CLAMP_RESOLUTION m): world points in m, as float tuples."""

    t: float  # s, trial time
    at_start: bool  # the swing's start (else a re-plan during the swing)
    point: tuple[float, float, float]  # m, the estimate's point, which had no plan
    target: tuple[float, float, float]  # m, the clamped point the swing aims at instead
    anchor: tuple[float, float, float]  # m, the end of the line that had a plan
    distance: float  # m, |target - point|: how far the point was moved
    refusal: Refusal  # why the point itself had no plan


@dataclass(frozen=True)
class Event:
    t: float  # s, trial time
    name: EventKind
    detail: str = ""
    clamp: Clamp | None = None  # SWING_START_CLAMPED, TARGET_CLAMPED: the clamp, typed


class PreparedSwing(NamedTuple):
    """A swing start's plan, checked and not yet started: the posture, c_v, c_a, the request, the plan, and the
    lateness (s) the generator recorded planning it."""

    posture: object
    c_v: np.ndarray
    c_a: np.ndarray
    request: SwingRequest
    plan: SwingPlan
    lateness: list[float]
