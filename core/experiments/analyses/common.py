"""What the section-4 analyses share: their names and constants, the grid resolution, the planner they drive,
and the strike zone's verdict on a point (the planner's own swing-start test, on the 1 ms grid of the servo).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...errors import DomainError, InputError
from ...planning.config import PlannerConfig
from ...planning.dynamics_check import DynamicsChecker, Violation
from ...planning.generators import TICK, VARIANTS
from ...planning.planner import HitEstimate, HybridPlanner, Phase, swing_duration_ticks
from ...planning.refusal import Refusal, RefusalKind
from ...world.robot import Robot

ANALYSES = ("swing", "zone", "track", "timing")
PAPER_MOVE = (0.0, 0.0, 0.10)  # m: section 4.1, the hitting point moves 10 cm up during the swing
TRACK_SPEED = 2.0  # m/s: section 4.3, the fastest hitting-point movement seen in the experiments
TRACK_SPEEDS = (2.0, 4.0, 6.0)  # m/s: the paper's speed, and faster, so that every ray ends on a limit of the swing
TIME_LIMIT = "speed × t_b"  # a ray's bound when the point cannot move further in the swing at that speed
MODES = ("hybrid", "sw", "ht")  # planner.mode: the paper's split, all joints fixed at swing start, all re-planned
TRACK_TOLERANCE = 1e-3  # m: the bat point at t_b must be this close to the moved hitting point
BALL_SPEED = 6.0  # m/s: section 4.4
DELTA_2 = 0.05  # m: section 4.4, the paper's ball radius in eq. 20 (the bat's Delta_1 comes from the model)
LATE = 1e-3  # s: a first plan later than this (Ruckig) does not reach the hitting point within t_b

# The limit families the analyses name, from the planner's typed refusals and the checker's violations.
BOUND_OF_REFUSAL = {RefusalKind.Q5_RANGE: "q5 range", RefusalKind.JOINT_RANGE: "joint range",
                    RefusalKind.VELOCITY: "velocity", RefusalKind.TORQUE: "torque", RefusalKind.OUT_OF_ZONE: "reach",
                    RefusalKind.NO_TRAJECTORY: "trajectory", RefusalKind.TOO_LATE: "late start",
                    RefusalKind.NOT_CONFIDENT: "not confident"}

@dataclass(frozen=True)
class Resolution:
    """Grid sizes of the analyses. `Resolution()` is the default (each analysis well under a minute per
    variant on two cores); `Resolution.quick()` is for tests and a first look (seconds)."""

    zone_l_step: float = 0.01  # m, radial step on the hitting plane
    zone_phi_step: float = 2.0  # deg, angular step on the hitting plane
    zone_slices: int = 6  # further planes x for the 3-D view (coarser grid)
    zone_slice_l_step: float = 0.025  # m
    zone_slice_phi_step: float = 5.0  # deg
    track_directions: int = 24  # rays per start point (a multiple of 4 includes both tangents)
    track_scan_step: float = 0.04  # m, first scan along a ray, then bisection
    track_tol: float = 0.005  # m, bisection resolution of the trackable distance
    track_mode_directions: int = 24  # rays per start point of the modes other than the paper's hybrid (sw, ht)
    zone_line_step: float = 0.005  # m, samples along the lines through the nominal point, then bisection
    zone_line_tol: float = 0.001  # m, bisection resolution of the ends of those lines
    timing_alpha_step: float = 1.0  # deg
    timing_alpha_max: float = 60.0  # deg
    timing_upsample: int = 10  # samples per 1 ms tick for the bat-ball distance (linear interpolation)
    timing_throws: int = 100  # throws of the config's distribution whose own eq.-20 window is computed

    @classmethod
    def quick(cls) -> Resolution:
        return cls(zone_l_step=0.04, zone_phi_step=10.0, zone_slices=2, zone_slice_l_step=0.06,
                   zone_slice_phi_step=20.0, track_directions=8, track_scan_step=0.1, track_tol=0.02,
                   track_mode_directions=4, zone_line_step=0.02, zone_line_tol=0.001,
                   timing_alpha_step=15.0, timing_upsample=4, timing_throws=4)


def planner_for(robot: Robot, planner_config: PlannerConfig, variant: str | None,
                mode: str | None = None) -> HybridPlanner:
    """The analyses' planner: `planner_config` (with `variant` and `mode` when given) under start_policy "wait"."""
    if variant is not None and variant not in VARIANTS:
        raise InputError("variant", f"{variant!r} is not allowed; use {' or '.join(VARIANTS)}")
    if mode is not None and mode not in MODES:
        raise InputError("mode", f"{mode!r} is not allowed; use {' or '.join(MODES)}")
    # The analyses map the planner's own limits (the zone's edges, how far a moving point can be followed): under
    # start_policy "wait" it refuses a point beyond them, where "commit" would clamp it and hide the edge.
    update: dict = {"start_policy": "wait"}
    if variant is not None:
        update["variant"] = variant
    if mode is not None:
        update["mode"] = mode
    return HybridPlanner(robot, planner_config.model_copy(update=update))


def elbow_for_plane(robot: Robot, planner: HybridPlanner, x: float) -> np.ndarray:
    """r^SW of a hitting point at x: eq. 14 puts the elbow in the plane x; q1's sign is the branch of the
    planner's reference posture. (The other branch, the elbow on the far side of the robot, needs q1 to
    turn by about 2.3 rad within t_b from q_s: the quintic is refused there, and Ruckig plans it late.)"""
    q2 = planner.config.q2
    reach = robot.upper_arm_length * math.sin(q2)
    if abs(x) > abs(reach):
        raise DomainError(f"plane x = {x:.3f} m is beyond the elbow's reach |x| <= {abs(reach):.3f} m")
    q1 = planner.branch.shoulder * math.acos(x / reach)
    return robot.elbow_point(q1, q2)


# ---------------------------------------------------------------------------------------------------
# Refusals and violations -> the limit that bounds
# ---------------------------------------------------------------------------------------------------


def bound_of(refusal: Refusal | None) -> tuple[str, str]:
    """(bound, detail) of a typed refusal: bound is one of "q5 range", "joint range", "velocity", "torque",
    "torque (J2/J3 motors)", "reach", "trajectory", "late start", "not confident"; detail names the joint."""
    if refusal is None:
        return "", ""
    bound = BOUND_OF_REFUSAL[refusal.kind]
    if refusal.kind is RefusalKind.TORQUE and refusal.joint == 0:
        bound = "torque (J2/J3 motors)"
    joint = {None: "", 0: "J2/J3 motors", 5: "q5"}.get(refusal.joint, f"J{refusal.joint}")
    return bound, f"{joint} {refusal.kind}".strip()


def bound_of_violation(violation: Violation) -> tuple[str, str]:
    """(bound, detail) of the first limit a plan breaks (as the planner would refuse it)."""
    return bound_of(Refusal.of_violation(violation, violation.t))


def swing_start(planner: HybridPlanner, point: np.ndarray) -> tuple[bool, Refusal | None, float]:
    """The planner's own swing-start decision for a ball predicted at `point` in exactly t_b:
    (accepted, its refusal, lateness of the first plan in s)."""
    planner.reset()
    planner.tick(0.0, HitEstimate(point, planner.t_b, True))
    if planner.phase is Phase.SWING:
        return True, None, planner.max_lateness
    return False, planner.refusals[-1], 0.0


class Verdict:
    """Whether a hitting point is in the strike zone: the planner starts a swing (its own check), the first
    plan ends on time (Ruckig may plan longer than t_b; the planner does not refuse that) and stays within
    every limit on the 1 ms grid of the servo (the planner's swing-start check samples every `check_step`,
    5 ms, and can miss the narrow torque peaks of a jerk-limited plan)."""

    def __init__(self, planner: HybridPlanner):
        if planner.config.start_policy != "wait":
            raise ValueError(f"the strike zone's verdict needs a planner that refuses a point beyond its limits "
                             f"(start_policy wait, as planner_for builds), not {planner.config.start_policy!r}")
        self.planner = planner
        self.checker = DynamicsChecker(planner.robot, planner.config.limit_fraction)
        self.times = np.arange(swing_duration_ticks(planner.t_b) + 1) * TICK

    def __call__(self, point: np.ndarray) -> dict:
        planner = self.planner
        ok, refusal, late = swing_start(planner, point)
        bound, detail = bound_of(refusal)
        why = "" if ok else "refused"
        if ok and late > LATE:
            bound, detail, why = "time (late plan)", f"first plan {late * 1e3:.0f} ms late", "late"
        elif ok:
            self.checker.reset()
            found = self.checker.check_many(self.times, *planner.first_plan.evaluate(self.times), record=False)
            if found:
                bound, detail = bound_of_violation(found[0])
                why = "missed by planner"
        return dict(accepted=ok, lateness=late, in_zone=why == "", bound=bound, detail=detail, why=why,
                    refusal="" if refusal is None else str(refusal.kind))


def cm(x: float) -> str:
    return f"{100 * x:.0f} cm"


def ms(x: float) -> str:
    return f"{1e3 * x:.0f} ms"
