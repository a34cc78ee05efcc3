"""Experiment configuration: immutable, validated, loaded from TOML (data/configs/paper.toml by default).

Config (this module) is kept apart from state (the planner's, the simulator's), as Pinocchio keeps
`model` apart from `data`. Every field carries its unit; a bad field is one InputError line naming the
field, the value and what is allowed. Sections are added by the modules that need them.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from batbot.core.errors import InputError, input_error_from_validation
from batbot.core.robot import DATA_DIR

CONFIG_DIR = DATA_DIR / "configs"
DEFAULT_CONFIG = CONFIG_DIR / "paper.toml"

Vec4 = list[float]
Vec3 = list[float]


class Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


def _finite_len(value: list[float], n: int) -> list[float]:
    if len(value) != n:
        raise ValueError(f"needs {n} values, got {len(value)}")
    if not all(math.isfinite(v) for v in value):
        raise ValueError(f"every value must be finite, got {value}")
    return value


class PlannerConfig(Frozen):
    """The hybrid planner (paper sections 2.3 and 3.2). Joints q1..q4; rad, rad/s, rad/s², s, m."""

    variant: Literal["quintic", "ruckig"] = "quintic"
    hit_time: float = Field(0.23, gt=0.02, le=2.0)  # t_b, s: swing start to impact
    end_velocity: Vec4 = [1.5, 0.0, -1.0, 1.5]  # c_v, rad/s
    end_acceleration: Vec4 = [1.5, 0.0, -2.0, 2.5]  # c_a, rad/s²
    start_posture: Vec4 = [-1.40, 1.35, -1.00, 1.60]  # q_s, rad; q2 stays here for the whole swing
    nominal_hit_point: Vec3 = [0.33, -0.85, -0.30]  # m, world; `batbot plan`'s default r_b
    follow_through_time: float = Field(0.6, gt=0.05, le=5.0)  # s, quintic to rest after impact
    check_step: float = Field(0.005, gt=0.0, le=0.05)  # s, sampling of the swing-start dynamics check
    check_samples_per_tick: int = Field(2, ge=1, le=64)  # remaining-plan samples checked each 1 ms tick
    limit_fraction: float = Field(1.0, gt=0.0, le=1.5)  # a plan is refused beyond this share of a limit

    @field_validator("end_velocity", "end_acceleration", "start_posture")
    @classmethod
    def _vec4(cls, value: list[float]) -> list[float]:
        return _finite_len(value, 4)

    @field_validator("nominal_hit_point")
    @classmethod
    def _vec3(cls, value: list[float]) -> list[float]:
        return _finite_len(value, 3)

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


class ExperimentConfig(Frozen):
    """One experiment: the robot's limits profile and each stage's settings."""

    name: str = "paper"
    robot_profile: str = "paper"  # a shipped limits profile name or a path to a .toml
    planner: PlannerConfig = PlannerConfig()


def load_config(path: str | Path | None = None) -> ExperimentConfig:
    """Read and validate an experiment config (TOML). None means the paper configuration."""
    path = DEFAULT_CONFIG if path is None else Path(path)
    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise InputError("config", f"file {str(path)!r} does not exist") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError(str(path), f"not valid TOML ({exc})") from None
    try:
        return ExperimentConfig(**raw)
    except ValidationError as exc:
        raise input_error_from_validation(str(path), exc) from None
