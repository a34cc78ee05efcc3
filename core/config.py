"""Experiment configuration: the sections of every stage assembled, validated, loaded from TOML
(data/configs/paper.toml by default).

Each section lives beside the module that owns it (the ball with the ball, the planner's with the planner...);
this module only puts them together and checks what spans two of them. Config is kept apart from state (the
planner's, the simulator's), as Pinocchio keeps `model` apart from `data`. Every field carries its unit; a bad
field is one InputError line naming the field, the value and what is allowed.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pydantic import ValidationError, model_validator

from .errors import InputError, input_error_from_validation, load_toml_model
from .experiments.outcome_config import OutcomeConfig
from .paths import DATA_DIR
from .planning.config import PlannerConfig
from .sensing.estimator_config import EstimatorConfig
from .sensing.vision.config import VisionConfig
from .throws.throw_config import ThrowConfig
from .validation import Frozen
from .world.ball_config import BallConfig
from .world.sim_config import SimConfig

CONFIG_DIR = DATA_DIR / "configs"
DEFAULT_CONFIG = CONFIG_DIR / "paper.toml"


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
        ticks = 1000.0 / self.vision.frame_rate_hz
        if ticks < 1.0 - 1e-9 or abs(ticks - round(ticks)) > 1e-6 * ticks:
            raise ValueError(f"vision.frame_rate_hz {self.vision.frame_rate_hz:g} Hz must be 1000 Hz / n for a whole n "
                             f"(the trial's loop runs at 1 kHz and the cameras expose on its ticks: 1000, 500, 200, "
                             f"100, 1000/33 ...)")
        return self

    @property
    def vision_frame_ticks(self) -> int:
        """1 ms ticks of the trial's loop between two camera frames (1 at 1 kHz)."""
        return max(1, round(1000.0 / self.vision.frame_rate_hz))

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
