"""Why the planner does not swing: a typed refusal, never a sentence to be parsed back.

A refusal names its kind, the joint involved (1-4, 5 for the virtual q5, 0 for the J2/J3 motor pair,
None when no joint is involved), the value that was needed and the limit it broke, in the kind's unit.
`amount` is how far beyond the limit the need was. The planner records one per refused swing-start
attempt; the last one of a throw that is never swung at is the trial's no-swing reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

from ..world.robot import ReachError, ReachFailure
from .dynamics_check import Violation, ViolationKind


class RefusalKind(StrEnum):
    """The reasons a swing is not started, in the order a researcher asks about them."""

    NOT_CONFIDENT = "not_confident"  # no estimate confident enough before the last moment to start
    TOO_LATE = "too_late"  # the first confident estimate left less time than the shortest allowed swing
    OUT_OF_ZONE = "out_of_zone"  # the point is beyond the arm's geometry (the elbow's reach in x)
    Q5_RANGE = "q5_range"  # the point is beyond the bat's usable length on the start posture's branch
    JOINT_RANGE = "joint_range"  # the hitting posture or the plan needs a joint beyond its stop
    VELOCITY = "velocity"  # the plan needs a joint faster than its limit
    TORQUE = "torque"  # the plan needs more torque than a joint (or the J2/J3 motors) can give
    NO_TRAJECTORY = "no_trajectory"  # the jerk-limited generator has no plan that ends in time

    @property
    def unit(self) -> str:
        return _UNITS[self]


_UNITS = {RefusalKind.NOT_CONFIDENT: "m", RefusalKind.TOO_LATE: "s", RefusalKind.OUT_OF_ZONE: "m",
          RefusalKind.Q5_RANGE: "m", RefusalKind.JOINT_RANGE: "rad", RefusalKind.VELOCITY: "rad/s",
          RefusalKind.TORQUE: "N m", RefusalKind.NO_TRAJECTORY: "s"}
_OF_VIOLATION = {ViolationKind.POSITION: RefusalKind.JOINT_RANGE, ViolationKind.VELOCITY: RefusalKind.VELOCITY,
                 ViolationKind.COMMAND_STEP: RefusalKind.VELOCITY, ViolationKind.TORQUE: RefusalKind.TORQUE,
                 ViolationKind.J23_MOTOR: RefusalKind.TORQUE}
_OF_REACH = {ReachFailure.UNREACHABLE: RefusalKind.OUT_OF_ZONE, ReachFailure.JOINT_RANGE: RefusalKind.JOINT_RANGE,
             ReachFailure.Q5_RANGE: RefusalKind.Q5_RANGE}


@dataclass(frozen=True)
class Refusal:
    """One refused swing start at trial time `t` (s)."""

    kind: RefusalKind
    t: float
    joint: int | None = None
    value: float = math.nan  # what was needed, in kind.unit (for NOT_CONFIDENT: the estimate's 1-sigma)
    limit: float = math.nan  # the limit broken, in kind.unit (a range's nearer end)
    detail: str = ""  # for people; nothing reads it back

    @property
    def amount(self) -> float:
        """How far beyond the limit (kind.unit, >= 0): |value| - limit for velocity and torque, the distance
        past a range's end, the time short for TOO_LATE, the plan's lateness for NO_TRAJECTORY."""
        if math.isnan(self.value) or math.isnan(self.limit):
            return math.nan
        if self.kind in (RefusalKind.VELOCITY, RefusalKind.TORQUE):
            return abs(self.value) - abs(self.limit)
        return abs(self.value - self.limit)

    def describe(self) -> str:
        who = "" if self.joint is None else (" J2/J3 motors" if self.joint == 0 else
                                             " q5" if self.joint == 5 else f" J{self.joint}")
        size = "" if math.isnan(self.amount) else f" by {self.amount:.4g} {self.kind.unit}"
        return f"{self.kind}{who}{size}" + (f": {self.detail}" if self.detail else "")

    @classmethod
    def of_reach(cls, exc: ReachError, t: float) -> Refusal:
        """From l^-1's ReachError: the joint (5 = q5) with the value it would need and the range's nearer end."""
        if exc.kind is ReachFailure.UNREACHABLE:  # beyond the elbow's reach in x: a distance, no joint
            return cls(RefusalKind.OUT_OF_ZONE, t, None, abs(exc.value), exc.hi, str(exc))
        limit = exc.lo if exc.value < exc.lo else exc.hi
        return cls(_OF_REACH[exc.kind], t, exc.joint, exc.value, limit, str(exc))

    @classmethod
    def of_violation(cls, violation: Violation, t: float) -> Refusal:
        """From the first limit a plan breaks (dynamics check)."""
        return cls(_OF_VIOLATION[violation.kind], t, violation.joint, violation.value, violation.limit,
                   violation.describe())
