"""The hybrid planner's configuration (paper sections 2.3 and 3.2): the swing, its terminal state, the start
posture, the checks. Joints q1..q4; rad, rad/s, rad/s², s, m."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator, model_validator

from ..validation import Frozen, finite_vector

Vec4 = list[float]
Vec3 = list[float]


class PlannerConfig(Frozen):
    """The hybrid planner (paper sections 2.3 and 3.2). Joints q1..q4; rad, rad/s, rad/s², s, m.

    The swing's terminal state is designed from the bat speed wanted at the hitting point (end_state
    "bat_speed", core/planning/swing_design.py), or given as joint vectors (end_state "joint": the paper's printed
    c_v and c_a). q_s is derived from the design when start_posture is not given.

    `mode` says which joints re-plan during the swing (the paper's split, or the two alternatives it is measured
    against), `replan_period` how often, and `start_policy` when a swing starts and which estimates it follows
    (core/planning/planner.py's module docstring has the whole of each)."""

    variant: Literal["quintic", "septic", "ruckig"] = "quintic"  # the trajectory generator (swing_generators.py)
    ruckig_bounds: Literal["lowest", "full"] = "lowest"  # ruckig: the lowest acceleration/jerk scale that is on
    # time (found at swing start by bisection), or the full bounds (stepped down only past a limit)
    hit_time: float = Field(0.23, gt=0.02, le=2.0)  # t_b, s: swing start to impact
    end_state: Literal["bat_speed", "joint"] = "bat_speed"  # how (c_v, c_a) are found
    bat_speed: float = Field(6.0, gt=0.0, le=20.0)  # m/s of the bat point at contact, toward +x (end_state
    # "bat_speed"): the paper's "about 6 m/s near the hitting point" (section 3.3)
    end_velocity: Vec4 = [1.5, 0.0, -1.0, 1.5]  # c_v, rad/s, for end_state "joint" (the paper's, section 3.2)
    end_acceleration: Vec4 = [1.5, 0.0, -2.0, 2.5]  # c_a, rad/s², for end_state "joint"
    shoulder_pitch: float = Field(1.35, ge=-2.0, le=2.0)  # q2, rad, held for the whole swing (section 3.2)
    start_posture: Vec4 | None = None  # q_s, rad; None: q_b - c_v t_b / 2 at the nominal point (swing_design)
    nominal_hit_point: Vec3 = [0.33, -0.955, -0.10]  # m, world: the throws' aim and `batbot plan`'s default r_b
    follow_through_time: float = Field(0.6, gt=0.05, le=5.0)  # s, quintic to rest after impact
    check_step: float = Field(0.005, gt=0.0, le=0.05)  # s, sampling of the swing-start dynamics check
    check_samples_per_tick: int = Field(2, ge=1, le=64)  # remaining-plan samples checked each 1 ms tick
    limit_fraction: float = Field(1.0, gt=0.0, le=1.5)  # a plan is refused beyond this share of a limit
    max_late_start: float = Field(0.03, ge=0.0, le=0.2)  # s: a refused swing start is retried on later ticks,
    # and a late one swings in the time left (at least t_b - max_late_start), for this long after the estimate
    # first reaches t_b
    mode: Literal["hybrid", "sw", "ht"] = "hybrid"  # hybrid: q1, q2 fixed at swing start, q3, q4 (and q5) re-planned
    # by eq. 13 (the paper); sw: every joint fixed at swing start (prediction only); ht: every joint but the held q2
    # re-planned by the full l^-1 of the newest point
    replan_period: float = 0.001  # s between re-plans during the swing: a whole number of 1 ms ticks, 0.001 to 0.1
    start_policy: Literal["commit", "wait"] = "commit"  # commit: start at the first due tick toward the best current
    # point (clamped toward the nominal one when it has no plan), and follow every estimate; wait: retry refused
    # attempts while there is time, and act on confident estimates only (the behaviour before)
    aim: Literal["contact", "crossing"] = "contact"  # contact: the bat is aimed at the ball's centre at the contact
    # instant, the crossing moved back along the ball's predicted path by the time the bat-ball gap of r_ball + r_bat
    # closes (core/experiments/trial.py `contact_aim`); crossing: at the ball's centre when it crosses the plane at t_b
    # (the behaviour before: contact then comes that much earlier, on a descending ball higher on its path)

    @field_validator("replan_period")
    @classmethod
    def _whole_ticks(cls, value: float) -> float:
        ticks = round(value / 0.001)
        if not (0.001 - 1e-9 <= value <= 0.1 + 1e-9) or abs(value - ticks * 0.001) > 1e-9:
            raise ValueError(f"replan_period must be a whole number of 1 ms ticks from 0.001 to 0.1 s "
                             f"(a multiple of 0.001 within 1e-9), got {value} s")
        return value

    @property
    def replan_ticks(self) -> int:
        """replan_period in whole 1 ms ticks."""
        return round(self.replan_period / 0.001)

    @field_validator("end_velocity", "end_acceleration")
    @classmethod
    def _vec4(cls, value: list[float]) -> list[float]:
        return finite_vector(value, 4)

    @field_validator("start_posture")
    @classmethod
    def _posture(cls, value: list[float] | None) -> list[float] | None:
        return None if value is None else finite_vector(value, 4)

    @field_validator("nominal_hit_point")
    @classmethod
    def _vec3(cls, value: list[float]) -> list[float]:
        return finite_vector(value, 3)

    @model_validator(mode="after")
    def _shoulder_pitch_still(self) -> PlannerConfig:
        # The paper fixes q2 (section 3.2): its end velocity and acceleration must be zero.
        if self.end_velocity[1] != 0.0 or self.end_acceleration[1] != 0.0:
            raise ValueError("end_velocity[1] and end_acceleration[1] (q2) must be 0: q2 is held constant "
                             f"(got {self.end_velocity[1]}, {self.end_acceleration[1]})")
        if self.start_posture is not None and self.start_posture[1] != self.shoulder_pitch:
            raise ValueError(f"start_posture[1] (q2 = {self.start_posture[1]}) must equal shoulder_pitch "
                             f"{self.shoulder_pitch}: q2 is held for the whole swing")
        if self.max_late_start >= self.hit_time:
            raise ValueError(f"max_late_start {self.max_late_start} s must be below hit_time {self.hit_time} s")
        return self

    @property
    def q2(self) -> float:
        """The fixed shoulder pitch (rad)."""
        return self.shoulder_pitch
