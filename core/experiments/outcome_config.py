"""When a contact is a batted ball: the outcome's thresholds (config only; the classification is outcome.py's)."""

from __future__ import annotations

from pydantic import Field, model_validator

from ..validation import Frozen


class OutcomeConfig(Frozen):
    """When a contact is a batted ball (SI units, degrees for angles). Each threshold with its reason."""


    # The paper tolerates a timing error of 48 ms (section 4.4, about 20 % of t_b): a contact farther from
    # the planned impact is not the planned hit (a bat slowing in the follow-through, or not yet swinging).
    window_before: float = Field(0.048, ge=0.0, le=1.0)  # s before the planned impact
    window_after: float = Field(0.048, ge=0.0, le=1.0)  # s after it
    # 0.02 N s changes the 9.5 g ball's velocity by 2.1 m/s; a batted ball takes ~0.2 N s (from -7 to +13 m/s).
    min_normal_impulse: float = Field(0.02, ge=0.0, le=10.0)  # N s
    # A third of the designed 6 m/s: slower than that the ball mostly rebounds off the bat (a 7 m/s ball off
    # a parked bat leaves at e 7 = 4 m/s; a 2 m/s bat adds (1 + e) 2 = 3 m/s).
    min_bat_speed: float = Field(2.0, ge=0.0, le=50.0)  # m/s, the bat's speed toward the ball along the normal
    # Fair territory: baseball's foul lines are 90 degrees apart, so +-45 degrees about +x (toward the pitcher).
    fair_azimuth: float = Field(45.0, gt=0.0, le=180.0)  # deg, |atan2(vy, vx)| of the exit velocity
    # From a grounder that bounces in front of the robot (-30 deg from 1.1 m lands ~2 m out) to a high fly;
    # steeper up is a pop-up, steeper down a ball chopped into the floor.
    min_elevation: float = Field(-30.0, ge=-90.0, le=90.0)  # deg
    max_elevation: float = Field(60.0, ge=-90.0, le=90.0)  # deg

    @model_validator(mode="after")
    def _ordered(self) -> OutcomeConfig:
        if self.min_elevation >= self.max_elevation:
            raise ValueError(f"min_elevation {self.min_elevation} must be below max_elevation {self.max_elevation}")
        return self
