"""The ball and its flight: gravity, quadratic drag and Magnus lift (one force model for everything).

The paper's ball is a 4.5 cm-radius styrofoam (expanded polystyrene) ball thrown at 6-8 m/s. It is
light, so at 7 m/s drag is about as strong as gravity and the path bends away from the fitted
parabola (the paper's hitting point moved ~15 cm during one swing). Defaults, with their sources:

- radius 0.045 m: the paper (section 3.2).
- mass 0.0095 kg: EPS foam of 25 kg/m³ (EPS is sold at 15-30 kg/m³) over the sphere's 3.82e-4 m³.
  The paper gives no mass; this is the number to change for another ball.
- drag coefficient 0.47: a smooth sphere in the subcritical regime; Re = v d / nu is about 4e4 at
  7 m/s (nu = 1.5e-5 m²/s), well below the drag crisis near 3e5.
- lift (Magnus) coefficient C_L = lift_slope * S with the spin ratio S = r |w| / |v|, capped at
  `lift_max`: a linear fit that matches measured C_L of smooth and seamed balls for S < 0.3
  (e.g. Nathan 2008, Am. J. Phys. 76:119, for baseballs: C_L ~ S at low spin). Spin is taken as
  constant over a 0.4 s flight (spin decay times of balls are seconds).
- air density 1.2 kg/m³ (sea level, 20 °C); gravity 9.81 m/s² along -z.

    F = m g - 1/2 rho C_d A |v| v + 1/2 rho C_L A |v|² (w x v) / |w x v|,   A = pi r²

`ForceModel.accel` is the single force law: the truth integration here, the simulator (as external
forces in PyBullet) and the drag-aware Kalman filter all call it.

A throw may add a late break (`LateBreak`, core/throws/distributions.py): a model, not a measured force, of a
gust or a knuckle-like deflection, as one constant acceleration b (m/s²) that switches on at a time t_on
(s after release) and stays on:

    a(t) = accel(v, w) + b [t >= t_on]

It is part of the throw's true physics, not of the ball: `fly` takes it (integrated in two pieces, before and
after t_on, so the solver never steps across the switch) and the simulator applies it as an external force
with the exact impulse of the step that straddles t_on; both evaluate aerodynamics.late_break_acceleration. The
estimators build their own ForceModel from the BallConfig and never see it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .aerodynamics import ball_acceleration, late_break_acceleration
from .ball_config import BallConfig

GRAVITY = 9.81  # m/s²


@dataclass(frozen=True)
class ForceModel:
    """Precomputed constants of the force law for one BallConfig (cheap per call)."""

    k_drag: float  # 1/m: a_drag = -k_drag |v| v
    k_lift: float  # 1/m: a_lift = k_lift C_L |v|² e_(w x v)
    radius: float
    lift_slope: float
    lift_max: float

    @classmethod
    def of(cls, ball: BallConfig) -> ForceModel:
        half_rho_a_over_m = 0.5 * ball.air_density * ball.area / ball.mass
        return cls(half_rho_a_over_m * ball.drag_coefficient if ball.drag else 0.0,
                   half_rho_a_over_m if ball.magnus else 0.0, ball.radius, ball.lift_slope, ball.lift_max)

    def accel(self, vx: float, vy: float, vz: float, wx: float = 0.0, wy: float = 0.0,
              wz: float = 0.0) -> tuple[float, float, float]:
        """THE force law: acceleration (m/s²) at velocity (m/s) and spin (rad/s): gravity, drag and
        Magnus (aerodynamics.ball_acceleration, compiled: the simulated ball runs the same code every step). Plain
        floats in and out (one compiled signature; the flight's ODE calls it at every step)."""
        return ball_acceleration(self.k_drag, self.k_lift, self.radius, self.lift_slope, self.lift_max, GRAVITY,
                                 float(vx), float(vy), float(vz), float(wx), float(wy), float(wz))

    def acceleration(self, v, w=(0.0, 0.0, 0.0)) -> np.ndarray:
        """`accel` for (3,) vectors, as an array."""
        return np.array(self.accel(*map(float, v), *map(float, w)))


@dataclass(frozen=True)
class LateBreak:
    """A throw's late break: the constant acceleration `accel` (m/s², world) on from `onset` s after release (see
    the module docstring; a model of a gust or a knuckle-like deflection)."""

    accel: tuple[float, float, float]  # m/s²
    onset: float  # s after release

    @property
    def active(self) -> bool:
        """It acts at all: a nonzero acceleration that switches on at a finite time."""
        return any(a != 0.0 for a in self.accel) and math.isfinite(self.onset)

    @classmethod
    def of_row(cls, row) -> LateBreak | None:
        """The late break of a throws-table row (a dict or a namedtuple; columns break_ax, break_ay, break_az m/s²,
        break_onset s), None if it has none or the row has no break columns (a file written before breaks)."""
        get = row.get if isinstance(row, dict) else lambda k, default=None: getattr(row, k, default)
        if get("break_ax") is None:
            return None
        late_break = cls((float(get("break_ax")), float(get("break_ay")), float(get("break_az"))),
                         float(get("break_onset")))
        return late_break if late_break.active else None

    def mean_acceleration(self, t0: float, t1: float) -> tuple[float, float, float]:
        """The break's acceleration (m/s²) averaged over [t0, t1] s (t1 = t0: at t0): late_break_acceleration."""
        return late_break_acceleration(float(self.onset), *map(float, self.accel), float(t0), float(t1))


class _Joined:
    """Two OdeSolutions joined at time `at` (s): the first before it, the second from it on."""

    def __init__(self, first, second, at: float):
        self.first, self.second, self.at = first, second, at

    def __call__(self, t):
        if np.ndim(t) == 0:
            return (self.first if t < self.at else self.second)(t)
        t = np.asarray(t, float)
        early = t < self.at
        out = np.empty((6, t.size))
        if early.any():
            out[:, early] = self.first(t[early])
        if not early.all():
            out[:, ~early] = self.second(t[~early])
        return out


@dataclass(frozen=True)
class Flight:
    """A ball's true flight from release (t = 0): dense states from scipy's solve_ivp."""

    solution: object  # scipy OdeSolution
    duration: float  # s, the end of the integrated interval
    spin: np.ndarray  # rad/s, constant

    def state(self, t) -> tuple[np.ndarray, np.ndarray]:
        """Position (m) and velocity (m/s) at time(s) t (s): (3,) each, or (len(t), 3)."""
        y = self.solution(t)
        return (y[:3].T, y[3:].T) if np.ndim(t) else (y[:3], y[3:])

    def position(self, t) -> np.ndarray:
        return self.state(t)[0]


def fly(p0, v0, spin, forces: ForceModel, duration: float = 1.0, late_break: LateBreak | None = None) -> Flight:
    """Integrate the flight from release state (p0 m, v0 m/s, spin rad/s) for `duration` s, with the throw's
    `late_break` if it has one.

    solve_ivp (DOP853, rtol 1e-10) with dense output; for gravity alone the result is the parabola
    to ~1e-9 m. A late break that switches on within the flight splits it at its onset: the solver integrates
    the flight before it and the flight after it, each with a smooth right-hand side. A throw without a break
    takes exactly the same path as before breaks existed."""
    from scipy.integrate import solve_ivp  # (here: the trial's processes never integrate, and it costs 0.25 s)

    w = np.asarray(spin, float)
    wx, wy, wz = map(float, w)

    def rhs(_t, y):
        return (y[3], y[4], y[5], *forces.accel(y[3], y[4], y[5], wx, wy, wz))

    def solve(f, t0: float, y0: np.ndarray, t1: float = duration):
        sol = solve_ivp(f, (t0, t1), y0, method="DOP853", rtol=1e-10, atol=1e-12, dense_output=True)
        if not sol.success:  # pragma: no cover - only for absurd inputs
            raise RuntimeError(f"ball flight integration failed: {sol.message}")
        return sol

    y0 = np.concatenate((np.asarray(p0, float), np.asarray(v0, float)))
    if late_break is None or not late_break.active or late_break.onset >= duration:
        return Flight(solve(rhs, 0.0, y0).sol, duration, w)

    def broken(t, y):
        ax, ay, az = forces.accel(y[3], y[4], y[5], wx, wy, wz)
        bx, by, bz = late_break.mean_acceleration(t, t)
        return (y[3], y[4], y[5], ax + bx, ay + by, az + bz)

    onset = float(late_break.onset)
    if onset <= 0.0:
        return Flight(solve(broken, 0.0, y0).sol, duration, w)
    first = solve(rhs, 0.0, y0, onset)
    second = solve(broken, onset, first.y[:, -1])
    return Flight(_Joined(first.sol, second.sol, onset), duration, w)


def plane_crossing(flight: Flight, x_plane: float) -> tuple[float, np.ndarray, np.ndarray] | None:
    """First time (s) the ball crosses x = x_plane moving toward -x, with its position and velocity;
    None if it never does within the flight."""
    t = np.linspace(0.0, flight.duration, int(flight.duration * 1000) + 1)
    x = flight.position(t)[:, 0]
    below = np.flatnonzero((x[:-1] >= x_plane) & (x[1:] < x_plane))
    if not below.size:
        return None
    lo, hi = t[below[0]], t[below[0] + 1]
    for _ in range(60):  # bisection to well below a nanosecond
        mid = 0.5 * (lo + hi)
        if mid == lo or mid == hi:  # adjacent floats (~45 halvings of 1 ms): every further step keeps tc = mid
            break
        if flight.position(mid)[0] >= x_plane:
            lo = mid
        else:
            hi = mid
    tc = 0.5 * (lo + hi)
    p, v = flight.state(tc)
    return tc, p, v
