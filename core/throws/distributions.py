"""How a person throws: the distributions of a throw's release, speed, aim and spin, and one throw's draws.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from pydantic import Field, model_validator
from scipy.special import ndtr, ndtri

from ..validation import Frozen

MIN_RELEASE_X = 0.4  # m: a release point must lie in front of the hitting plane (x = 0.33 m)

DRAWS_PER_THROW = 14  # uniforms per throw, see draw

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
        for name in ("release_y", "release_z", "target_y", "target_z"):
            dist: Normal = getattr(self, name)
            if dist.lo < -20.0 or dist.hi > 20.0:
                raise ValueError(f"{name} draws span {dist.lo:g} to {dist.hi:g} m (mean ± clip·sd); "
                                 "they must stay within -20 to 20 m")
        return self



# ----------------------------------------------------------------------------------------------- drawing


@dataclass(frozen=True)
class _Draw:
    release: np.ndarray  # m
    speed: float  # m/s
    target: np.ndarray  # m, (y, z) on the hitting plane
    deflection: np.ndarray  # rad, (elevation, azimuth) scatter
    spin: np.ndarray  # rad/s


def _spin_axis(name: str, u_sign: float, u_a: float, u_b: float) -> np.ndarray:
    if name == "backspin":
        return np.array([0.0, 1.0, 0.0])
    if name == "topspin":
        return np.array([0.0, -1.0, 0.0])
    if name == "sidespin":
        return np.array([0.0, 0.0, 1.0 if u_sign < 0.5 else -1.0])
    z, phi = 2.0 * u_a - 1.0, 2.0 * math.pi * u_b  # uniform on the sphere
    r = math.sqrt(max(0.0, 1.0 - z * z))
    return np.array([r * math.cos(phi), r * math.sin(phi), z])


def draw(config: ThrowConfig, u: np.ndarray) -> _Draw:
    """One throw from DRAWS_PER_THROW uniforms, each with a fixed role (so streams never shift):
    0-2 release x, y, z; 3 speed; 4-5 target y, z; 6-7 direction scatter; 8 spin or not; 9 spin rate;
    10 spin axis; 11 sidespin sign; 12-13 random axis."""
    release = np.array([config.release_x.draw(u[0]), config.release_y.draw(u[1]), config.release_z.draw(u[2])])
    target = np.array([config.target_y.draw(u[4]), config.target_z.draw(u[5])])
    scatter = Normal(mean=0.0, sd=math.radians(config.direction_sd))
    deflection = np.array([scatter.draw(u[6]), scatter.draw(u[7])])
    spin = np.zeros(3)
    if u[8] < config.spin_probability:
        axis = config.spin_axes[min(int(u[10] * len(config.spin_axes)), len(config.spin_axes) - 1)]
        spin = config.spin_rate.draw(u[9]) * _spin_axis(axis, u[11], u[12], u[13])
    return _Draw(release, config.speed.draw(u[3]), target, deflection, spin)
