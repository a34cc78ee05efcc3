"""Experiment configuration: immutable, validated, loaded from TOML (data/configs/paper.toml by default).

Config (this module) is kept apart from state (the planner's, the simulator's), as Pinocchio keeps
`model` apart from `data`. Every field carries its unit; a bad field is one InputError line naming the
field, the value and what is allowed. Sections are added by the modules that need them.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from batbot.core.ball import BallConfig
from batbot.core.errors import InputError, input_error_from_validation, load_toml_model
from batbot.core.estimation import EstimatorConfig
from batbot.core.outcome import OutcomeConfig
from batbot.core.robot import DATA_DIR, finite_vector
from batbot.core.throws import ThrowConfig
from batbot.core.vision import VisionConfig

CONFIG_DIR = DATA_DIR / "configs"
DEFAULT_CONFIG = CONFIG_DIR / "paper.toml"

Vec4 = list[float]
Vec3 = list[float]


class Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class PlannerConfig(Frozen):
    """The hybrid planner (paper sections 2.3 and 3.2). Joints q1..q4; rad, rad/s, rad/s², s, m.

    The swing's terminal state is designed from the bat speed wanted at the hitting point (end_state
    "bat_speed", core/swing_design.py), or given as joint vectors (end_state "joint": the paper's printed
    c_v and c_a). q_s is derived from the design when start_posture is not given."""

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


class SimConfig(Frozen):
    """Simulation and servo settings (SI units)."""

    substeps: int = Field(1, ge=1, le=20)  # physics steps per 1 ms control tick
    kp: list[float] = [9000.0, 6000.0, 1200.0, 900.0]  # N m/rad, PD position gains per joint
    kd: list[float] = [200.0, 160.0, 25.0, 18.0]  # N m s/rad, PD velocity gains per joint
    gravity_compensation: bool = False  # the paper's servo is plain PD
    follow_through: bool = False  # simulate the 0.6 s follow-through to rest (`simulate --log all` does);
    # otherwise a trial ends once decided (exit velocity taken, or the ball past the robot)
    plant_armature_scale: float = Field(1.0, ge=0.0, le=10.0)  # plant rotor inertia / model's
    ball_friction: float = Field(0.5, ge=0.0, le=5.0)  # the effective bat-ball friction coefficient

    @field_validator("kp", "kd")
    @classmethod
    def _gains(cls, value: list[float]) -> list[float]:
        if len(value) != 4 or min(value) < 0 or not all(math.isfinite(v) for v in value):
            raise ValueError(f"needs 4 finite gains >= 0 (J1..J4), got {value}")
        return value


class ExperimentConfig(Frozen):
    """One experiment: the robot's limits profile and each stage's settings."""

    name: str = "paper"
    robot_profile: str = "paper"  # a shipped limits profile name or a path to a .toml
    planner: PlannerConfig = PlannerConfig()
    ball: BallConfig = BallConfig()
    throws: ThrowConfig = ThrowConfig()
    vision: VisionConfig = VisionConfig()
    estimator: EstimatorConfig = EstimatorConfig()
    sim: SimConfig = SimConfig()
    outcome: OutcomeConfig = OutcomeConfig()

    @model_validator(mode="after")
    def _one_ball(self) -> ExperimentConfig:
        if abs(self.vision.ball_radius - self.ball.radius) > 1e-12:
            raise ValueError(f"vision.ball_radius {self.vision.ball_radius} m must equal ball.radius "
                             f"{self.ball.radius} m (one ball)")
        if abs(self.throws.hit_plane_x - self.estimator.zone_x) > 1e-12:
            raise ValueError(f"throws.hit_plane_x {self.throws.hit_plane_x} m must equal estimator.zone_x "
                             f"{self.estimator.zone_x} m (one hitting plane)")
        return self

    def with_fields(self, overrides: dict[str, Any], source: str = "overrides") -> ExperimentConfig:
        """A validated copy with dotted fields replaced ({"planner.variant": "ruckig"}); one InputError
        line naming a key that is no field, or a value that is not allowed."""
        data = self.model_dump()
        for key, value in overrides.items():
            node, parts = data, key.split(".")
            for part in parts[:-1]:
                if not isinstance(node, dict) or part not in node:
                    raise InputError(f"{source}.{key}", f"{part!r} is not a config section or field")
                node = node[part]
            if not isinstance(node, dict) or parts[-1] not in node:
                raise InputError(f"{source}.{key}", f"{parts[-1]!r} is not a field of {'.'.join(parts[:-1])}")
            node[parts[-1]] = value
        try:
            return ExperimentConfig.model_validate(data)
        except ValidationError as exc:
            raise input_error_from_validation(source, exc) from None

    def with_overrides(self, **sections: dict[str, Any]) -> ExperimentConfig:
        """with_fields by section: with_overrides(planner={"variant": "ruckig"})."""
        return self.with_fields({f"{name}.{k}": v for name, fields in sections.items() for k, v in fields.items()})


def load_config(path: str | Path | None = None) -> ExperimentConfig:
    """Read and validate an experiment config (TOML). None means the paper configuration."""
    return load_toml_model(DEFAULT_CONFIG if path is None else path, ExperimentConfig, "config")
