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
    """The hybrid planner (paper sections 2.3 and 3.2). Joints q1..q4; rad, rad/s, rad/s², s, m."""

    variant: Literal["quintic", "ruckig"] = "quintic"
    hit_time: float = Field(0.23, gt=0.02, le=2.0)  # t_b, s: swing start to impact
    end_velocity: Vec4 = [1.5, 0.0, -1.0, 1.5]  # c_v, rad/s
    end_acceleration: Vec4 = [1.5, 0.0, -2.0, 2.5]  # c_a, rad/s²
    start_posture: Vec4 = [-1.41, 1.35, -1.30, 1.34]  # q_s, rad; q2 stays here for the whole swing
    nominal_hit_point: Vec3 = [0.33, -0.93, -0.10]  # m, world; `batbot plan`'s default r_b
    follow_through_time: float = Field(0.6, gt=0.05, le=5.0)  # s, quintic to rest after impact
    check_step: float = Field(0.005, gt=0.0, le=0.05)  # s, sampling of the swing-start dynamics check
    check_samples_per_tick: int = Field(2, ge=1, le=64)  # remaining-plan samples checked each 1 ms tick
    limit_fraction: float = Field(1.0, gt=0.0, le=1.5)  # a plan is refused beyond this share of a limit
    max_late_start: float = Field(0.03, ge=0.0, le=0.2)  # s: swing even if the first confident estimate
    # already has less than t_b left, by up to this much (the paper's timing tolerance is ±48 ms)

    @field_validator("end_velocity", "end_acceleration", "start_posture")
    @classmethod
    def _vec4(cls, value: list[float]) -> list[float]:
        return finite_vector(value, 4)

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
        return self

    @property
    def q2(self) -> float:
        """The fixed shoulder pitch (rad)."""
        return self.start_posture[1]


class SimConfig(Frozen):
    """Simulation and servo settings (SI units)."""

    substeps: int = Field(1, ge=1, le=20)  # physics steps per 1 ms control tick
    kp: list[float] = [9000.0, 6000.0, 1200.0, 900.0]  # N m/rad, PD position gains per joint
    kd: list[float] = [200.0, 160.0, 25.0, 18.0]  # N m s/rad, PD velocity gains per joint
    gravity_compensation: bool = False  # the paper's servo is plain PD
    follow_through: bool = False  # simulate the 0.6 s follow-through to rest (`simulate --log all` does);
    # otherwise a trial ends once decided (exit velocity taken, or the ball past the robot)
    plant_armature_scale: float = Field(1.0, ge=0.0, le=10.0)  # plant rotor inertia / model's
    ball_friction: float = Field(0.5, ge=0.0, le=5.0)
    bat_restitution: float = Field(0.6, ge=0.0, le=1.0)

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
