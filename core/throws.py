"""Seeded sets of human-like throws, aimed through the hitting plane, and their Parquet / CSV files.

The paper's throws (section 3.3): a person about 2.5 m away throws the styrofoam ball at 6-8 m/s; the
robot meets it on the plane x = 0.33 m some 0.3-0.4 s later. A throw here is drawn in four steps:

1. a release point (hand) around (2.5, -0.955, +0.5) m, i.e. about 1.6 m above the floor (the
   shoulder frame's origin is 1.10 m up), and a release speed uniform in 6-8 m/s;
2. a target on the hitting plane around the nominal hitting point (0.33, -0.955, -0.10) m;
3. the launch direction that sends the ball through the target under the full force model of
   `batbot.core.ball` (gravity, drag, Magnus: not a parabola), found by secant (Broyden) iterations
   on the launch elevation and azimuth with `fly` + `plane_crossing`;
4. a direction scatter (the thrower's error, degrees) on top; the ball's true crossing of the
   plane (time, point, velocity) is then integrated once more and stored as the ground truth.

Spin is optional: with probability `spin_probability` a throw spins at a rate drawn in `spin_rate`
about one of `spin_axes` (world frame, constant over the flight as in ball.py).

Randomness: one root `numpy.random.SeedSequence(seed)`, `.spawn(n)`, one child per throw; each
throw takes a fixed number (`DRAWS_PER_THROW`) of uniforms from its own generator whatever the
config, so throw i is the same for every n and the streams never shift when a setting changes.
Normals are truncated at `clip` standard deviations (2 by default) by the inverse CDF (one uniform
per draw): bounded draws, so `check_reachable` can prove before drawing that the hardest throw a
config allows (slowest, farthest, highest target, strongest topspin) can still be aimed.

Files: `SCHEMA` lists every column with dtype, unit and meaning. `write_throws` writes Parquet or
CSV (by suffix) atomically with deterministic bytes; `read_throws` validates a file cell by cell and
reports the first problem as one line naming the file, the row (1 = first data row; a CSV's line
is row + 1) and the column.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import pandas as pd
from pydantic import BaseModel, ConfigDict, Field, model_validator
from scipy.special import ndtr, ndtri

from batbot.core.atomic import write_atomic
from batbot.core.ball import GRAVITY, BallConfig, ForceModel, fly, plane_crossing
from batbot.core.errors import DomainError, InputError

MIN_RELEASE_X = 0.4  # m: a release point must lie in front of the hitting plane (x = 0.33 m)
MAX_FLIGHT = 10.0  # s: a throw that has not reached the plane by then is refused
AIM_TOLERANCE = 1e-6  # m: the aimed flight passes this close to its target
AIM_ITERATIONS = 15
DRAWS_PER_THROW = 14  # uniforms per throw, see _draw
SUFFIXES = (".parquet", ".csv")

# ----------------------------------------------------------------------------------------------- config


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class Normal(_Frozen):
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


class Uniform(_Frozen):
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


class ThrowConfig(_Frozen):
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


# ----------------------------------------------------------------------------------------------- schema

_POS = "world (shoulder) frame"
SCHEMA: dict[str, tuple[str, str, str]] = {
    "throw_id": ("int64", "-", "index i of the throw in its set (child i of the root SeedSequence)"),
    "seed": ("int64", "-", "root seed of the numpy.random.SeedSequence the set was drawn from"),
    "release_x": ("float64", "m", f"release position x, {_POS}"),
    "release_y": ("float64", "m", f"release position y, {_POS}"),
    "release_z": ("float64", "m", f"release position z, {_POS} (floor at -1.10)"),
    "release_vx": ("float64", "m/s", "release velocity x (negative: toward the robot)"),
    "release_vy": ("float64", "m/s", "release velocity y"),
    "release_vz": ("float64", "m/s", "release velocity z"),
    "speed": ("float64", "m/s", "release speed |v|"),
    "spin_x": ("float64", "rad/s", "ball spin x, world frame, constant over the flight"),
    "spin_y": ("float64", "rad/s", "ball spin y (+y: backspin for a ball flying along -x)"),
    "spin_z": ("float64", "rad/s", "ball spin z (sidespin)"),
    "target_y": ("float64", "m", "aim point y on the hitting plane, before the direction scatter"),
    "target_z": ("float64", "m", "aim point z on the hitting plane, before the direction scatter"),
    "cross_t": ("float64", "s", "truth: time from release to the hitting plane"),
    "cross_x": ("float64", "m", "the hitting plane x = hit_plane_x the crossing refers to"),
    "cross_y": ("float64", "m", "truth: crossing point y on the hitting plane"),
    "cross_z": ("float64", "m", "truth: crossing point z on the hitting plane"),
    "cross_vx": ("float64", "m/s", "truth: ball velocity x at the crossing"),
    "cross_vy": ("float64", "m/s", "truth: ball velocity y at the crossing"),
    "cross_vz": ("float64", "m/s", "truth: ball velocity z at the crossing"),
    "ball_mass": ("float64", "kg", "BallConfig.mass used for the truth"),
    "ball_radius": ("float64", "m", "BallConfig.radius used for the truth"),
    "drag_coefficient": ("float64", "-", "BallConfig.drag_coefficient used for the truth"),
    "lift_slope": ("float64", "-", "BallConfig.lift_slope (C_L per unit spin ratio) used for the truth"),
    "lift_max": ("float64", "-", "BallConfig.lift_max used for the truth"),
    "air_density": ("float64", "kg/m^3", "BallConfig.air_density used for the truth"),
    "drag": ("bool", "-", "BallConfig.drag: quadratic drag on"),
    "magnus": ("bool", "-", "BallConfig.magnus: Magnus lift on"),
}
REQUIRED = ("throw_id", "release_x", "release_y", "release_z", "release_vx", "release_vy", "release_vz",
            "spin_x", "spin_y", "spin_z")
# optional columns that go together: all present or all absent
GROUPS = {
    "target": ("target_y", "target_z"),
    "crossing": ("cross_t", "cross_x", "cross_y", "cross_z", "cross_vx", "cross_vy", "cross_vz"),
    "ball": ("ball_mass", "ball_radius", "drag_coefficient", "lift_slope", "lift_max", "air_density", "drag",
             "magnus"),
}
_BALL_FIELDS = {"ball_mass": "mass", "ball_radius": "radius", "drag_coefficient": "drag_coefficient",
                "lift_slope": "lift_slope", "lift_max": "lift_max", "air_density": "air_density", "drag": "drag",
                "magnus": "magnus"}


@dataclass(frozen=True)
class _Rule:
    """Allowed values of a numeric column: lo..hi, each end open or closed, with a note on failure."""

    lo: float
    hi: float
    lo_open: bool = False
    hi_open: bool = False
    note: str = ""

    def bad(self, x: np.ndarray) -> np.ndarray:
        low = x <= self.lo if self.lo_open else x < self.lo
        high = x >= self.hi if self.hi_open else x > self.hi
        return low | high

    def describe(self, unit: str) -> str:
        """'0.5-60 m/s', '-20 to 20 m', with '(above 0.4)' for open ends."""
        lo, hi, unit = f"{self.lo:g}", f"{self.hi:g}", "" if unit == "-" else f" {unit}"
        span = f"{lo} to {hi}" if self.lo < 0 else f"{lo}-{hi}"
        ends = [f"above {lo}" for _ in range(self.lo_open)] + [f"below {hi}" for _ in range(self.hi_open)]
        return f"{span}{unit}" + (f" ({', '.join(ends)})" if ends else "")


_SPAN = _Rule(-20.0, 20.0)
_VEL = _Rule(-60.0, 60.0)
RULES: dict[str, _Rule] = {
    "throw_id": _Rule(0, 1e15), "seed": _Rule(0, 2**63 - 1),
    "release_x": _Rule(MIN_RELEASE_X, 20.0, lo_open=True,
                       note="; the release point must lie in front of the hitting plane"),
    "release_y": _SPAN, "release_z": _SPAN,
    "release_vx": _Rule(-60.0, 0.0, hi_open=True, note="; the ball must fly toward the robot (-x)"),
    "release_vy": _VEL, "release_vz": _VEL, "speed": _Rule(0.5, 60.0),
    "spin_x": _Rule(-1000.0, 1000.0), "spin_y": _Rule(-1000.0, 1000.0), "spin_z": _Rule(-1000.0, 1000.0),
    "target_y": _SPAN, "target_z": _SPAN,
    "cross_t": _Rule(0.0, 60.0, lo_open=True), "cross_x": _Rule(-2.0, 2.0), "cross_y": _SPAN, "cross_z": _SPAN,
    "cross_vx": _Rule(-100.0, 100.0), "cross_vy": _Rule(-100.0, 100.0), "cross_vz": _Rule(-100.0, 100.0),
    # the bounds of BallConfig
    "ball_mass": _Rule(1e-4, 1.0, lo_open=True), "ball_radius": _Rule(0.005, 0.2, lo_open=True),
    "drag_coefficient": _Rule(0.0, 2.0), "lift_slope": _Rule(0.0, 3.0), "lift_max": _Rule(0.0, 1.0),
    "air_density": _Rule(0.0, 2.0),
}

# ----------------------------------------------------------------------------------------------- aiming


def launch_velocity(speed: float, elevation: float, azimuth: float) -> np.ndarray:
    """Release velocity (m/s) for a speed (m/s), an elevation above the horizontal (rad) and an azimuth
    (rad) from -x toward +y: speed · (-cos e cos a, cos e sin a, sin e)."""
    ce = math.cos(elevation)
    return speed * np.array([-ce * math.cos(azimuth), ce * math.sin(azimuth), math.sin(elevation)])


def flight_time_estimate(distance: float, speed: float, forces: ForceModel) -> float:
    """Time (s) to cover `distance` (m) along a straight line under drag alone (gravity ignored)."""
    k = forces.k_drag
    return distance / speed if k * distance < 1e-9 else math.expm1(k * distance) / (k * speed)


def crossing(p0, v0, spin, forces: ForceModel, plane_x: float, duration: float):
    """`plane_crossing` of the flight from (p0 m, v0 m/s, spin rad/s): (t s, p m, v m/s) or None.

    Integrates for `duration` s and doubles it while the ball has not reached the plane, up to MAX_FLIGHT."""
    while True:
        hit = plane_crossing(fly(p0, v0, spin, forces, duration), plane_x)
        if hit is not None or duration >= MAX_FLIGHT:
            return hit
        duration = min(2.0 * duration, MAX_FLIGHT)


def _initial_aim(p0: np.ndarray, speed: float, target: np.ndarray, t: float, plane_x: float):
    """Straight line to the target raised by the gravity drop; its Jacobian d(y, z)/d(elevation, azimuth)."""
    run = p0[0] - plane_x
    dy, dz = target - p0[1:]
    azim = math.atan2(dy, run)
    elev = math.atan2(dz + 0.5 * GRAVITY * t * t, math.hypot(run, dy))
    ca, ta, te = math.cos(azim), math.tan(azim), math.tan(elev)
    drop = GRAVITY * t * t
    jac = np.array([[0.0, run / ca**2],
                    [run / (math.cos(elev) ** 2 * ca) - drop * te, run * te * ta / ca - drop * ta]])
    return np.array([elev, azim]), jac


def aim_throw(p0, speed: float, target, spin, forces: ForceModel, plane_x: float,
              tolerance: float = AIM_TOLERANCE) -> tuple[float, float, tuple]:
    """Launch elevation and azimuth (rad) that send a ball released at p0 (m) with `speed` (m/s) and
    `spin` (rad/s) through `target` = (y, z) (m) on the plane x = plane_x, under the full force model.

    Broyden (secant) iterations on (elevation, azimuth) with `fly` + `plane_crossing`, starting from a
    straight line corrected for gravity; 3-6 flights. Returns (elevation, azimuth, crossing of the
    aimed flight). DomainError if no direction reaches the target."""
    p0, target = np.asarray(p0, float), np.asarray(target, float)
    t_guess = flight_time_estimate(float(np.linalg.norm([p0[0] - plane_x, *(target - p0[1:])])), speed, forces)
    angles, jac = _initial_aim(p0, speed, target, t_guess, plane_x)
    duration = 1.3 * t_guess + 0.05
    prev = None
    for _ in range(AIM_ITERATIONS):
        hit = crossing(p0, launch_velocity(speed, *angles), spin, forces, plane_x, duration)
        if hit is None:
            break
        duration = 1.2 * hit[0] + 0.02
        miss = hit[1][1:] - target
        if np.linalg.norm(miss) < tolerance:
            return float(angles[0]), float(angles[1]), hit
        if prev is not None:  # Broyden's good update from the last step
            step, change = angles - prev[0], miss - prev[1]
            jac = jac + np.outer(change - jac @ step, step) / (step @ step)
        step = -np.linalg.solve(jac, miss)
        step *= min(1.0, 0.3 / max(np.abs(step).max(), 1e-300))  # at most 0.3 rad per iteration
        prev = (angles, miss)
        angles = angles + step
    raise DomainError(f"no launch direction at {speed:.3g} m/s from {np.round(p0, 3).tolist()} m reaches the "
                      f"target (y, z) = {np.round(target, 3).tolist()} m on x = {plane_x} m")


def _hardest_throws(config: ThrowConfig) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """The release point, target and spins of the hardest throw a config can draw: from the far, low
    corner of the release draws to the high corner of the targets farthest off line, with no spin and
    with the strongest topspin (the Magnus force pushes it down) if the config can draw one."""
    ry, ty = max(((config.release_y.lo, config.target_y.hi), (config.release_y.hi, config.target_y.lo)),
                 key=lambda pair: abs(pair[1] - pair[0]))
    spins = [np.zeros(3)]
    if config.spin_probability > 0 and {"topspin", "random"} & set(config.spin_axes):
        spins.append(np.array([0.0, -config.spin_rate.hi, 0.0]))
    return np.array([config.release_x.hi, ry, config.release_z.lo]), np.array([ty, config.target_z.hi]), spins


def check_reachable(config: ThrowConfig, ball: BallConfig) -> None:
    """InputError if the hardest throw the config can draw (see _hardest_throws), at the lowest speed,
    cannot be aimed through its target under `ball`'s force model (a drag-heavy ball thrown too slowly
    from too far away falls short of a high target)."""
    forces = ForceModel.of(ball)
    p0, target, spins = _hardest_throws(config)
    for spin in spins:
        try:
            aim_throw(p0, config.speed.lo, target, spin, forces, config.hit_plane_x)
        except DomainError:
            spun = f" with {config.spin_rate.hi:g} rad/s topspin" if spin.any() else ""
            raise InputError("throws", f"the hardest throw this config draws cannot reach its target: "
                             f"{config.speed.lo:g} m/s{spun} from {np.round(p0, 3).tolist()} m to (y, z) = "
                             f"{np.round(target, 3).tolist()} m on x = {config.hit_plane_x:g} m; raise speed.lo, "
                             "or narrow the release and target draws (sd, clip)") from None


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


def _draw(config: ThrowConfig, u: np.ndarray) -> _Draw:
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


def _ball_columns(ball: BallConfig) -> dict:
    return {col: getattr(ball, name) for col, name in _BALL_FIELDS.items()}


def _crossing_columns(hit, plane_x: float) -> dict:
    t, p, v = hit
    return {"cross_t": float(t), "cross_x": float(plane_x), "cross_y": float(p[1]), "cross_z": float(p[2]),
            "cross_vx": float(v[0]), "cross_vy": float(v[1]), "cross_vz": float(v[2])}


def _throw_row(config: ThrowConfig, forces: ForceModel, child: np.random.SeedSequence) -> dict:
    """The draws, the aim and the truth of one throw (without ids and ball columns)."""
    d = _draw(config, np.random.default_rng(child).random(DRAWS_PER_THROW))
    elev, azim, hit = aim_throw(d.release, d.speed, d.target, d.spin, forces, config.hit_plane_x)
    v0 = launch_velocity(d.speed, elev + d.deflection[0], azim + d.deflection[1])
    if d.deflection.any():
        hit = crossing(d.release, v0, d.spin, forces, config.hit_plane_x, 1.3 * hit[0] + 0.05)
        if hit is None:  # pragma: no cover - a few degrees of scatter cannot stop the ball
            raise DomainError(f"a scattered throw from {d.release.tolist()} m never reaches x = {config.hit_plane_x}")
    return {"release_x": d.release[0], "release_y": d.release[1], "release_z": d.release[2],
            "release_vx": v0[0], "release_vy": v0[1], "release_vz": v0[2], "speed": d.speed,
            "spin_x": d.spin[0], "spin_y": d.spin[1], "spin_z": d.spin[2],
            "target_y": d.target[0], "target_z": d.target[1], **_crossing_columns(hit, config.hit_plane_x)}


def _typed(rows: list[dict]) -> pd.DataFrame:
    """Rows -> a frame with SCHEMA's column order and dtypes (only the columns present)."""
    df = pd.DataFrame(rows)
    cols = [c for c in SCHEMA if c in df.columns]
    return df[cols].astype({c: SCHEMA[c][0] for c in cols}).reset_index(drop=True)


def generate_throws(config: ThrowConfig, ball: BallConfig, n: int, seed: int,
                    progress: Callable[[int], None] | None = None) -> pd.DataFrame:
    """`n` throws from root seed `seed`: one SCHEMA row each, throw i drawn from child i of
    SeedSequence(seed).spawn(n) (the same throw whatever n). `progress(k)` is called after each throw.
    InputError if the config can draw a throw that cannot reach its target (check_reachable)."""
    if not 1 <= n <= 10_000_000:
        raise InputError("n", f"{n} throws is outside 1-10000000")
    if not 0 <= seed < 2**63:
        raise InputError("seed", f"{seed} is outside 0-{2**63 - 1}")
    check_reachable(config, ball)
    forces = ForceModel.of(ball)
    columns = {c: np.empty(n, SCHEMA[c][0]) for c in SCHEMA if c not in GROUPS["ball"]}
    for i, child in enumerate(np.random.SeedSequence(seed).spawn(n)):
        for col, value in {"throw_id": i, "seed": seed, **_throw_row(config, forces, child)}.items():
            columns[col][i] = value
        if progress is not None:
            progress(i + 1)
    df = pd.DataFrame(columns).assign(**_ball_columns(ball))
    df = df[list(SCHEMA)].astype({c: SCHEMA[c][0] for c in SCHEMA})
    df.attrs = {"throw_config": config.model_dump(mode="json"), "ball": ball.model_dump(mode="json"), "seed": seed}
    return df


def with_crossings(df: pd.DataFrame, ball: BallConfig, hit_plane_x: float = 0.33) -> pd.DataFrame:
    """A copy of a throws frame with the truth at the plane x = hit_plane_x (m) (re)computed from the
    release state and spin under `ball`'s force model, and the ball columns set to `ball`.
    InputError naming the row if a throw never reaches the plane within MAX_FLIGHT."""
    forces, rows = ForceModel.of(ball), []
    for r, row in enumerate(df.itertuples(index=False), start=1):
        p0 = np.array([row.release_x, row.release_y, row.release_z])
        v0 = np.array([row.release_vx, row.release_vy, row.release_vz])
        if p0[0] <= hit_plane_x or v0[0] >= 0.0:
            hit = None
        else:
            speed = float(np.linalg.norm(v0))
            hit = crossing(p0, v0, [row.spin_x, row.spin_y, row.spin_z], forces, hit_plane_x,
                           1.3 * flight_time_estimate(p0[0] - hit_plane_x, speed, forces) + 0.05)
        if hit is None:
            raise InputError(f"row {r} (throw_id {row.throw_id})",
                             f"the ball released at {np.round(p0, 3).tolist()} m never reaches the hitting plane "
                             f"x = {hit_plane_x} m within {MAX_FLIGHT:g} s")
        rows.append({**row._asdict(), **_crossing_columns(hit, hit_plane_x), **_ball_columns(ball)})
    out = _typed(rows) if rows else df.copy()
    out.attrs = {**df.attrs, "ball": ball.model_dump(mode="json")}
    return out


def summarize_throws(df: pd.DataFrame) -> dict[str, float]:
    """Figures of a throw set: count, speed range (m/s), share with spin, crossing y/z mean and sd (m),
    crossing time range (s)."""
    spin = np.linalg.norm(df[["spin_x", "spin_y", "spin_z"]].to_numpy(), axis=1)
    out = {"n": len(df), "speed_min": df.speed.min(), "speed_max": df.speed.max(),
           "spin_share": float((spin > 0).mean())}
    if "cross_t" in df:
        out |= {"cross_y_mean": df.cross_y.mean(), "cross_y_sd": df.cross_y.std(ddof=1) if len(df) > 1 else 0.0,
                "cross_z_mean": df.cross_z.mean(), "cross_z_sd": df.cross_z.std(ddof=1) if len(df) > 1 else 0.0,
                "cross_t_min": df.cross_t.min(), "cross_t_max": df.cross_t.max()}
    return {k: float(v) for k, v in out.items()}


# ----------------------------------------------------------------------------------------------- files


def check_suffix(path: str | Path, field: str = "path") -> str:
    """'.parquet' or '.csv' (the path's suffix, lower case); InputError naming `field` otherwise."""
    suffix = Path(path).suffix.lower()
    if suffix not in SUFFIXES:
        raise InputError(field, f"{str(path)!r} must end in .parquet or .csv")
    return suffix


def _versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for pkg in ("batbot", "numpy", "scipy", "pandas", "pyarrow"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:  # pragma: no cover - a source tree that is not installed
            out[pkg] = "unknown"
    return out


def _parquet_bytes_to(df: pd.DataFrame, handle) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(df, preserve_index=False)
    meta = dict(table.schema.metadata or {})
    meta[b"batbot.units"] = json.dumps({c: SCHEMA[c][1] for c in df.columns}).encode()
    meta[b"batbot.schema"] = json.dumps({c: list(SCHEMA[c]) for c in df.columns}).encode()
    meta[b"batbot.versions"] = json.dumps(_versions(), sort_keys=True).encode()
    if df.attrs:
        meta[b"batbot.attrs"] = json.dumps(df.attrs, sort_keys=True, default=str).encode()
    pq.write_table(table.replace_schema_metadata(meta), handle, compression="snappy")


def write_throws(df: pd.DataFrame, path: str | Path) -> Path:
    """Write a throws frame as Parquet or CSV (by suffix) atomically: a temp file in the same folder,
    then os.replace. Columns in SCHEMA order; Parquet metadata carries the units, the schema, the
    package versions and the frame's attrs (configs, seed). Same frame -> same bytes."""
    path = Path(path)
    suffix = check_suffix(path)
    unknown = [c for c in df.columns if c not in SCHEMA]
    if unknown:
        raise InputError("columns", f"{unknown} are not throws columns; allowed: {', '.join(SCHEMA)}")
    df = df[[c for c in SCHEMA if c in df.columns]]

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as handle:
            if suffix == ".parquet":
                _parquet_bytes_to(df, handle)
            else:
                handle.write(df.to_csv(index=False, lineterminator="\n").encode())
            handle.flush()
            os.fsync(handle.fileno())

    try:
        return write_atomic(path, write)
    except OSError as exc:
        raise InputError(str(path), f"cannot write there ({exc.strerror})") from None


def _load(path: Path, suffix: str) -> tuple[pd.DataFrame, dict]:
    """The raw frame and, for Parquet written by write_throws, its attrs (configs, seed)."""
    try:
        if suffix == ".parquet":
            import pyarrow.parquet as pq

            table = pq.read_table(path)
            meta = table.schema.metadata or {}
            attrs = json.loads(meta[b"batbot.attrs"]) if b"batbot.attrs" in meta else {}
            return table.to_pandas(), attrs if isinstance(attrs, dict) else {}
        return pd.read_csv(path), {}
    except FileNotFoundError:
        raise InputError(str(path), "file does not exist") from None
    except (OSError, ValueError, UnicodeDecodeError, pd.errors.ParserError) as exc:
        kind = "Parquet" if suffix == ".parquet" else "CSV"
        text = " ".join(str(exc).split())[:200] or type(exc).__name__
        raise InputError(str(path), f"not a readable {kind} file ({text})") from None


def _check_columns(name: str, df: pd.DataFrame) -> None:
    unknown = [c for c in df.columns if c not in SCHEMA]
    if unknown:
        raise InputError(f"{name}: column {unknown[0]}", f"is not a throws column; allowed: {', '.join(SCHEMA)}")
    for col in REQUIRED:
        if col not in df.columns:
            raise InputError(f"{name}: column {col}", f"is missing; required: {', '.join(REQUIRED)}")
    for group, cols in GROUPS.items():
        present = [c for c in cols if c in df.columns]
        missing = [c for c in cols if c not in df.columns]
        if present and missing:
            raise InputError(f"{name}: column {missing[0]}",
                             f"is missing; the {group} columns {', '.join(cols)} go all together or not at all")
    if df.empty:
        raise InputError(name, "holds no throws (no data rows)")


def _show(value) -> str:
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, int | np.integer) and not isinstance(value, bool | np.bool_):
        return str(int(value))
    try:
        return repr(float(value))
    except (TypeError, ValueError):
        return repr(value)


def _bool_column(raw: pd.Series) -> tuple[pd.Series, np.ndarray]:
    """(values as bool, mask of cells that are not booleans)."""
    if pd.api.types.is_bool_dtype(raw):
        return raw.astype(bool), np.zeros(len(raw), bool)
    text = raw.astype(str).str.strip().str.lower()
    truth = text.isin(["true", "1", "1.0"]).to_numpy()
    bad = ~(truth | text.isin(["false", "0", "0.0"]).to_numpy()) | raw.isna().to_numpy()
    return pd.Series(truth, index=raw.index), bad


def _numeric_problem(col: str, raw: pd.Series) -> tuple[int, str, pd.Series | None]:
    """(first bad row index or len, message for it, numeric values) of a numeric column."""
    unit = SCHEMA[col][1]
    unit_s, unit_p = ("", "") if unit == "-" else (f" {unit}", f" (in {unit})")
    num = raw if pd.api.types.is_numeric_dtype(raw) and not pd.api.types.is_bool_dtype(raw) else \
        pd.to_numeric(raw.astype(object), errors="coerce")
    x = num.to_numpy(dtype=float, na_value=np.nan)
    empty = raw.isna().to_numpy()
    not_number = np.isnan(x) & ~empty
    non_finite = ~np.isfinite(x) & ~empty & ~not_number
    integral = SCHEMA[col][0] == "int64"
    not_int = np.zeros(len(x), bool)
    if integral:
        with np.errstate(invalid="ignore"):
            not_int = np.isfinite(x) & (x != np.round(x))
    rule = RULES[col]
    with np.errstate(invalid="ignore"):
        out_of_range = np.isfinite(x) & rule.bad(x)
    bad = empty | not_number | non_finite | not_int | out_of_range
    if not bad.any():
        return len(x), "", num
    i = int(np.argmax(bad))
    value = raw.iloc[i]
    if empty[i]:
        msg = f"the cell is empty or NaN; a finite number{unit_p} is needed"
    elif not_number[i]:
        msg = f"{_show(value)} is not a number{unit_p}"
    elif non_finite[i]:
        msg = f"{_show(value)} is not a finite number{unit_p}"
    elif not_int[i]:
        msg = f"{_show(value)} is not a whole number"
    else:
        msg = f"{_show(value)}{unit_s} is outside {rule.describe(unit)}{rule.note}"
    return i, msg, num


def _check_cells(name: str, df: pd.DataFrame) -> pd.DataFrame:
    """Every cell's type, finiteness and range; the first bad cell (by row, then column) raises."""
    first: tuple[int, int, str, str] | None = None
    clean = {}
    for order, col in enumerate(df.columns):
        if SCHEMA[col][0] == "bool":
            values, bad = _bool_column(df[col])
            i = int(np.argmax(bad)) if bad.any() else len(df)
            msg = f"{_show(df[col].iloc[i])} is not a boolean (true or false)" if i < len(df) else ""
        else:
            i, msg, values = _numeric_problem(col, df[col])
        if i < len(df) and (first is None or (i, order) < first[:2]):
            first = (i, order, col, msg)
        clean[col] = values
    if first is not None:
        raise InputError(f"{name}: row {first[0] + 1}, column {first[2]}", first[3])
    return pd.DataFrame(clean)


def _check_relations(name: str, df: pd.DataFrame) -> None:
    """Cross-column rules: speed = |release velocity|, the plane ahead of the release, unique throw ids."""
    v = np.linalg.norm(df[["release_vx", "release_vy", "release_vz"]].to_numpy(float), axis=1)
    if "speed" in df:
        speed = df["speed"].to_numpy(float)
        off = np.abs(speed - v) > 1e-6 * np.maximum(1.0, speed)
        if off.any():
            i = int(np.argmax(off))
            raise InputError(f"{name}: row {i + 1}, column speed",
                             f"{_show(speed[i])} m/s differs from |release velocity| = {_show(v[i])} m/s")
    else:
        bad = (v < RULES["speed"].lo) | (v > RULES["speed"].hi)
        if bad.any():
            i = int(np.argmax(bad))
            raise InputError(f"{name}: row {i + 1}, column release_vx",
                             f"|release velocity| = {_show(v[i])} m/s is outside 0.5-60 m/s")
    if "cross_x" in df:
        behind = (df["release_x"] <= df["cross_x"]).to_numpy()
        if behind.any():
            i = int(np.argmax(behind))
            raise InputError(f"{name}: row {i + 1}, column cross_x", f"{_show(df['cross_x'].iloc[i])} m must be "
                             f"below release_x = {_show(df['release_x'].iloc[i])} m (the plane lies ahead of the ball)")
    dup = df["throw_id"].duplicated().to_numpy()
    if dup.any():
        i = int(np.argmax(dup))
        raise InputError(f"{name}: row {i + 1}, column throw_id",
                         f"{int(df['throw_id'].iloc[i])} repeats an earlier row's; throw ids must be unique")


def validate_throws(df: pd.DataFrame, name: str = "throws") -> pd.DataFrame:
    """Check a throws frame (columns, every cell, cross-column rules) and return it with SCHEMA's
    column order and dtypes, `speed` added if absent. InputError on the first problem, naming `name`,
    the row (1 = first data row) and the column."""
    _check_columns(name, df)
    clean = _check_cells(name, df)
    _check_relations(name, clean)
    if "speed" not in clean:
        clean["speed"] = np.linalg.norm(clean[["release_vx", "release_vy", "release_vz"]].to_numpy(float), axis=1)
    cols = [c for c in SCHEMA if c in clean.columns]
    return clean[cols].astype({c: SCHEMA[c][0] for c in cols}).reset_index(drop=True)


def read_throws(path: str | Path) -> pd.DataFrame:
    """Read and validate a throws file (.parquet or .csv, SCHEMA's columns; the target, crossing and
    ball columns may be absent: see with_crossings). A Parquet file's attrs (throw config, ball,
    seed) come back as the frame's attrs. Every problem is one InputError line naming the
    file, the row and the column, the value and what is allowed."""
    path = Path(path)
    df, attrs = _load(path, check_suffix(path))
    out = validate_throws(df, str(path))
    out.attrs = attrs
    return out
