"""The simulation's and the servo's settings (config only: loading a config imports no physics library)."""

from __future__ import annotations

from pydantic import Field, field_validator

from ..validation import Frozen, finite_vector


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
        if min(finite_vector(value)) < 0:
            raise ValueError(f"needs 4 finite gains >= 0 (J1..J4), got {value}")
        return value
