"""How a person throws: the distributions of a throw's release, speed, aim and spin, and one throw's draws;
and the breaking balls that move the true hitting point during the swing in a controlled way.

Throw families (the `family` column of a throws table, `Family`):

- "human": the paper's throws: no spin, or (with `spin_probability`) the light spin of a hand, 5-25 rad/s.
- "magnus": natural breaking balls. The same spin draws, named so by `spin_family = "magnus"`, with a high
  rate (30-60 rad/s) about backspin, topspin or sidespin. The Magnus acceleration k_lift C_L |v|² (ball.py,
  k_lift = rho A / 2m = 0.40 1/m for the 9.5 g, 4.5 cm ball) has C_L = r |w| / |v| capped at lift_max = 0.35:
  at 7 m/s the cap is reached from 54 rad/s, so the light ball carries at most about 7 m/s² of lift, which
  moves the hitting point about a t_b² / 2 = 18 cm during a 0.23 s swing (10 cm at 30 rad/s).
- "late_break": a MODEL of a gust or a knuckle-like deflection: a constant extra acceleration b that switches
  on at a chosen time (ball.LateBreak, part of the true physics: the truth flight and the simulated ball both
  apply it; the estimators do not know it). A late-break throw has no spin (a knuckle ball's; its deflection
  is the break's alone). It is set by what a user controls:

  - `break_shift` d (m): the true shift of the hitting point during the swing (below);
  - `break_onset` delta (s): the onset relative to the nominal swing start t_s = t_c - t_b (t_c the true
    crossing time, t_b = `swing_time`, 0.23 s); the break switches on at max(0, t_s + delta) after release;
  - the direction, one of `break_directions` with a random sign: "vertical" (world z), "along_bat" (the bat's
    axis at the nominal hitting posture, `bat_axis`, projected onto the hitting plane x = const) and
    "across_bat" (perpendicular to it in that plane: e_x x along_bat). `bat_axis` is a config vector so that
    the throws need no robot model; its default is the axis Robot.bat_axis gives at the paper's nominal
    posture (hitting point [0.33, -0.955, -0.10] m, q2 = 1.35 rad, design_swing's branch), which a test checks.

  Without drag, a predictor that starts from the true state at t_s and knows no break misses the crossing by
  b (t_b - max(delta, 0))² / 2 (ballistic superposition: the break's displacement over the time it acts
  after t_s), so b = 2 d / (t_b - max(delta, 0))² along the direction. The predicted point then moves at
  b (t_c - t) at time t once the break is on: a shift d with onset at or before the swing start moves the
  predicted hitting point at up to 2 d / t_b (3.5 m/s for 40 cm; the paper tracked 2 m/s), a later onset at
  up to 2 d / (t_b - delta). With drag that is not exact: the aiming (aiming.py) scales b on the true flight
  until the recorded shift matches d within SHIFT_TOLERANCE.

Every throw records its true shift during the swing (aiming.py `swing_shift`): the true crossing of the
hitting plane minus the crossing predicted from the true state at the nominal swing start by gravity and
drag alone (neither Magnus nor the break).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .throw_config import Family, Normal, ThrowConfig

DRAWS_PER_THROW = 14  # uniforms per throw, see draw
BREAK_DRAWS = 5  # uniforms per throw for the late break, taken from the same generator after the first 14


@dataclass(frozen=True)
class ThrowDraw:
    """One throw's draws (`draw`), before it is aimed: what aiming.py turns into a release velocity."""

    release: np.ndarray  # m
    speed: float  # m/s
    target: np.ndarray  # m, (y, z) on the hitting plane
    deflection: np.ndarray  # rad, (elevation, azimuth) scatter
    spin: np.ndarray  # rad/s
    family: Family = Family.HUMAN
    break_shift: float = 0.0  # m, the wanted true shift of a late break
    break_onset: float = 0.0  # s after the nominal swing start
    break_direction: np.ndarray | None = None  # unit vector (with its sign) of a late break; None: no late break
    break_direction_name: str = ""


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


def draw(config: ThrowConfig, u: np.ndarray) -> ThrowDraw:
    """One throw from DRAWS_PER_THROW uniforms, each with a fixed role (so streams never shift):
    0-2 release x, y, z; 3 speed; 4-5 target y, z; 6-7 direction scatter; 8 spin or not; 9 spin rate;
    10 spin axis; 11 sidespin sign; 12-13 random axis; then, if `u` has them, BREAK_DRAWS more for the late
    break: 14 late break or not; 15 its shift; 16 its onset; 17 its direction; 18 its sign. A late-break throw
    has no spin; with break_probability 0 (the default) the first 14 decide everything, as before."""
    release = np.array([config.release_x.draw(u[0]), config.release_y.draw(u[1]), config.release_z.draw(u[2])])
    target = np.array([config.target_y.draw(u[4]), config.target_z.draw(u[5])])
    scatter = Normal(mean=0.0, sd=math.radians(config.direction_sd))
    deflection = np.array([scatter.draw(u[6]), scatter.draw(u[7])])
    speed = config.speed.draw(u[3])
    if len(u) >= DRAWS_PER_THROW + BREAK_DRAWS and u[14] < config.break_probability:
        names = config.break_directions
        name = names[min(int(u[17] * len(names)), len(names) - 1)]
        direction = config.break_direction(name) * (1.0 if u[18] < 0.5 else -1.0)
        return ThrowDraw(release, speed, target, deflection, np.zeros(3), Family.LATE_BREAK,
                     config.break_shift.draw(u[15]), config.break_onset.draw(u[16]), direction, name)
    spin = np.zeros(3)
    if u[8] < config.spin_probability:
        axis = config.spin_axes[min(int(u[10] * len(config.spin_axes)), len(config.spin_axes) - 1)]
        spin = config.spin_rate.draw(u[9]) * _spin_axis(axis, u[11], u[12], u[13])
    family = Family(config.spin_family) if spin.any() else Family.HUMAN
    return ThrowDraw(release, speed, target, deflection, spin, family)
