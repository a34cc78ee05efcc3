"""The ball's and the air's settings (config only: loading a config imports no physics library)."""

from __future__ import annotations

import math

from pydantic import Field

from ..validation import Frozen


class BallConfig(Frozen):
    """Physical properties of the ball and the air (SI units)."""


    radius: float = Field(0.045, gt=0.005, le=0.2)  # m
    mass: float = Field(0.0095, gt=1e-4, le=1.0)  # kg
    drag_coefficient: float = Field(0.47, ge=0.0, le=2.0)
    lift_slope: float = Field(1.0, ge=0.0, le=3.0)  # C_L per unit spin ratio
    lift_max: float = Field(0.35, ge=0.0, le=1.0)
    air_density: float = Field(1.2, ge=0.0, le=2.0)  # kg/m³
    restitution: float = Field(0.6, ge=0.0, le=1.0)  # the effective bat-ball coefficient of restitution: a
    # foam ball on a hard bat is an assumption (the paper gives none); the reproduction varies it 0.4-0.8
    drag: bool = True  # switch drag off (the paper's parabola model becomes exact)
    magnus: bool = True  # switch the spin force off

    @property
    def area(self) -> float:
        """Cross-section pi r² (m²)."""
        return math.pi * self.radius**2
