"""How a person throws: the throw distributions' settings (config only; drawing a throw is distributions.py's).
"""

from __future__ import annotations

import math
from enum import StrEnum
from typing import Literal

import numpy as np
from pydantic import Field, model_serializer, model_validator
from scipy.special import ndtr, ndtri

from ..validation import Frozen

MIN_RELEASE_X = 0.4  # m: a release point must lie in front of the hitting plane (x = 0.33 m)

MIN_BREAK_TIME = 0.05  # s: a late break acts at least this long before the nominal crossing
NOMINAL_BAT_AXIS = (-0.0239, -0.9157, -0.4011)  # the bat's axis at the nominal posture (distributions.py)

# ----------------------------------------------------------------------------------------------- config


class Normal(Frozen):
    """A normal distribution truncated at `clip` standard deviations (sd = 0: the constant mean)."""

    mean: float
    sd: float = Field(ge=0.0)
    clip: float = Field(2.0, gt=0.0, le=10.0)  # in units of sd: draws stay within mean ± clip·sd

    @property
    def lo(self) -> float:
        return self.mean - self.clip * self.sd

    @property
    def hi(self) -> float:
        return self.mean + self.clip * self.sd

    @property
    def truncated_sd(self) -> float:
        """Standard deviation of the truncated draws (sd · 0.88 for clip = 2)."""
        c, mass = self.clip, 1.0 - 2.0 * float(ndtr(-self.clip))
        density = math.exp(-0.5 * c * c) / math.sqrt(2.0 * math.pi)
        return self.sd * math.sqrt(1.0 - 2.0 * c * density / mass)

    def draw(self, u: float) -> float:
        """The value for a uniform u in [0, 1) (inverse CDF of the truncated normal)."""
        edge = ndtr(-self.clip)
        return self.mean + self.sd * float(ndtri(edge + u * (1.0 - 2.0 * edge)))


class Uniform(Frozen):
    """A uniform distribution on [lo, hi] (lo = hi: a constant)."""

    lo: float
    hi: float

    @model_validator(mode="after")
    def _ordered(self) -> Uniform:
        if self.lo > self.hi:
            raise ValueError(f"lo ({self.lo}) must not exceed hi ({self.hi})")
        return self

    def draw(self, u: float) -> float:
        """The value for a uniform u in [0, 1)."""
        return self.lo + (self.hi - self.lo) * u


SpinAxis = Literal["backspin", "topspin", "sidespin", "random"]
BreakDirection = Literal["vertical", "along_bat", "across_bat"]


class Family(StrEnum):
    """The kind of a throw (module docstring)."""

    HUMAN = "human"
    MAGNUS = "magnus"
    LATE_BREAK = "late_break"


class ThrowConfig(Frozen):
    """How a person throws (paper section 3.3). World = shoulder frame, x toward the pitcher, z up; SI units.

    Defaults: release ~2.5 m away at about 1.6 m above the floor, 6-8 m/s, aimed around the nominal
    hitting point with 10 cm scatter on the plane and 1° of direction error; 30 % of throws spin.
    Every normal is clipped at 2 sd unless its `clip` says otherwise.
    """

    hit_plane_x: float = Field(0.33, ge=-2.0, le=2.0)  # m, the plane x = const where the ball is met
    release_x: Normal = Normal(mean=2.5, sd=0.1)  # m, distance of the hand from the shoulder along x
    release_y: Normal = Normal(mean=-0.955, sd=0.1)  # m, hand roughly in line with the target
    release_z: Normal = Normal(mean=0.5, sd=0.1)  # m, ≈1.6 m above the floor (shoulder at 1.10 m)
    speed: Uniform = Uniform(lo=6.0, hi=8.0)  # m/s, release speed
    target_y: Normal = Normal(mean=-0.955, sd=0.10)  # m, aim point on the hitting plane
    target_z: Normal = Normal(mean=-0.10, sd=0.10)  # m, aim point on the hitting plane
    direction_sd: float = Field(1.0, ge=0.0, le=20.0)  # deg, sd of elevation and of azimuth errors (clip 2 sd)
    spin_probability: float = Field(0.3, ge=0.0, le=1.0)  # share of throws that spin
    spin_rate: Uniform = Uniform(lo=5.0, hi=25.0)  # rad/s, |w| of a spinning throw
    # axis of a spinning throw, chosen uniformly from this list (repeat an entry to weight it):
    # backspin +y (lifts a ball flying along -x), topspin -y, sidespin ±z (random sign), random: uniform on the sphere
    spin_axes: tuple[SpinAxis, ...] = Field(("backspin", "topspin", "sidespin"), min_length=1)
    # breaking balls (module docstring); the defaults draw none, and every throw of an older config is the same
    spin_family: Literal["human", "magnus"] = "human"  # the family of a spinning throw without a late break
    swing_time: float = Field(0.23, gt=0.05, le=1.0)  # s, t_b: the nominal swing start is the true crossing less this
    break_probability: float = Field(0.0, ge=0.0, le=1.0)  # share of throws that break late (they have no spin)
    break_shift: Uniform = Uniform(lo=0.0, hi=0.0)  # m, the true shift of the hitting point during the swing
    break_onset: Uniform = Uniform(lo=0.0, hi=0.0)  # s, onset of the break after the nominal swing start (< 0: before)
    # direction of a late break, chosen uniformly from this list (repeat an entry to weight it), random sign
    break_directions: tuple[BreakDirection, ...] = Field(("vertical", "along_bat", "across_bat"), min_length=1)
    bat_axis: tuple[float, float, float] = NOMINAL_BAT_AXIS  # the bat's axis at the nominal posture (world, any norm)

    @model_validator(mode="after")
    def _consistent(self) -> ThrowConfig:
        if not 0.5 <= self.speed.lo <= self.speed.hi <= 60.0:
            raise ValueError(f"speed must stay within 0.5-60 m/s (got {self.speed.lo}-{self.speed.hi})")
        if not 0.0 <= self.spin_rate.lo <= self.spin_rate.hi <= 1000.0:
            raise ValueError(f"spin_rate must stay within 0-1000 rad/s (got {self.spin_rate.lo}-{self.spin_rate.hi})")
        floor = max(self.hit_plane_x + 0.2, MIN_RELEASE_X)
        if self.release_x.lo <= floor or self.release_x.hi > 20.0:
            raise ValueError(f"release_x draws span {self.release_x.lo:g}-{self.release_x.hi:g} m (mean ± clip·sd); "
                             f"they must stay within {floor:g}-20 m (0.2 m in front of the hitting plane)")
        if not 0.0 <= self.break_shift.lo <= self.break_shift.hi <= 0.5:
            raise ValueError(f"break_shift must stay within 0-0.5 m (got {self.break_shift.lo}-{self.break_shift.hi})")
        latest = self.swing_time - MIN_BREAK_TIME
        if not -1.0 <= self.break_onset.lo <= self.break_onset.hi <= latest:
            raise ValueError(f"break_onset must stay within -1 to {latest:g} s of the nominal swing start (the break "
                             f"acts at least {MIN_BREAK_TIME:g} s before the crossing; got "
                             f"{self.break_onset.lo}-{self.break_onset.hi})")
        if math.hypot(self.bat_axis[1], self.bat_axis[2]) < 0.1 * math.hypot(*self.bat_axis):
            raise ValueError(f"bat_axis {list(self.bat_axis)} lies (nearly) along x: it has no direction in the "
                             "hitting plane")
        for name in ("release_y", "release_z", "target_y", "target_z"):
            dist: Normal = getattr(self, name)
            if dist.lo < -20.0 or dist.hi > 20.0:
                raise ValueError(f"{name} draws span {dist.lo:g} to {dist.hi:g} m (mean ± clip·sd); "
                                 "they must stay within -20 to 20 m")
        return self



# ----------------------------------------------------------------------------------------------- drawing


    @model_serializer(mode="wrap")
    def _without_unset_breaks(self, handler):
        """The breaking-ball fields are left out of a dump while they keep their defaults: a config without
        breaking balls dumps, hashes and names its throw sets and trials exactly as before they existed."""
        data = handler(self)
        for name in _BREAK_FIELDS:
            if getattr(self, name) == _BREAK_DEFAULTS[name]:
                data.pop(name, None)
        return data

    def break_direction(self, name: str) -> np.ndarray:
        """The unit vector (world, in the hitting plane or along z) of a named late-break direction."""
        if name == "vertical":
            return np.array([0.0, 0.0, 1.0])
        along = np.array([0.0, self.bat_axis[1], self.bat_axis[2]])
        along /= np.linalg.norm(along)
        return along if name == "along_bat" else np.array([0.0, -along[2], along[1]])  # e_x x along


_BREAK_FIELDS = ("spin_family", "swing_time", "break_probability", "break_shift", "break_onset", "break_directions",
                 "bat_axis")
_BREAK_DEFAULTS = {name: ThrowConfig.model_fields[name].default for name in _BREAK_FIELDS}
