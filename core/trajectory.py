"""Joint-space trajectory primitives: the paper's quintic and a Ruckig jerk-limited segment.

Pure numpy + ruckig; nothing here knows about the robot. Every function works on n joints at once:
inputs are scalars or 1-D arrays that broadcast to shape (n,). Units: positions rad, velocities rad/s,
accelerations rad/s^2, jerks rad/s^3, times s.

Quintic (Senoo, Namiki, Ishikawa 2006, eq. 11): q(t) = sum_i k_i t^i with the six boundary values
q(0) = q0, qd(0) = v0, qdd(0) = a0, q(tb) = qb, qd(tb) = cv, qdd(tb) = ca.

Ruckig segment: a time-synchronised, jerk-limited state-to-state trajectory (ruckig community
edition, offline: no control cycle). Its duration can be longer than the one asked for; the returned
`JerkLimited` reports that as `lateness` rather than hiding it. What ruckig does:

* Target acceleration: ruckig rejects |ab| > a_max ("target acceleration ... exceeds its maximum
  acceleration limit"), and also a target it could only arrive at from beyond the velocity limit:
  with ab pointing away from zero velocity, arriving means the velocity came from
  vb - ab |ab| / (2 j_max), which must lie in [-v_max, v_max] ("DoF i will inevitably have reached a
  velocity ..."). Any other |ab| <= a_max is reached exactly at the end.
* Target velocity: |vb| > v_max is rejected.
* Current state: not checked. A current state beyond the limits (or bound to cross them) is allowed;
  ruckig prepends a brake segment that brings it back as fast as the jerk allows, and the limits are
  exceeded during that segment.
* A crash: on a joint with qb == q0, ab == a0 != 0 and vb == -v0 (to a few ulps), a pure
  constant-acceleration arc, ruckig 0.19.4 sometimes fails and sometimes segfaults. That family is
  refused with a TrajectoryError before ruckig is called (see _check_not_mirror_arc).
* Duration: the result is the shortest duration >= minimum_duration at which every joint has a
  profile. It exceeds minimum_duration when minimum_duration is below some joint's time-optimal
  duration (limits too tight), or when minimum_duration falls in a joint's blocked interval: with
  non-zero boundary velocities/accelerations, some durations above the time-optimal one have no
  jerk-limited profile, and ruckig jumps to the end of the interval.
* After the end, ruckig's own `at_time` extrapolates with the final acceleration held (position and
  velocity keep changing). `JerkLimited` clamps t to [0, duration] instead, so it holds the final
  state (q, qd, qdd) = (qb, vb, ab) and reports zero jerk beyond the end.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
import ruckig

from batbot.core.errors import DomainError

__all__ = [
    "JerkLimited",
    "Quintic",
    "TrajectoryError",
    "plan_jerk_limited",
    "quintic_coefficients",
]


class TrajectoryError(DomainError):
    """A trajectory that cannot be built from the given inputs (a ValueError)."""


# ----------------------------------------------------------------------------------------------------
# Shared helpers
# ----------------------------------------------------------------------------------------------------


def _as_joint_vectors(**named: npt.ArrayLike) -> dict[str, np.ndarray]:
    """Broadcast named scalars / 1-D arrays to float arrays of one common shape (n,); check finite."""
    arrays = {name: np.asarray(value, dtype=float) for name, value in named.items()}
    for name, arr in arrays.items():
        if arr.ndim > 1:
            raise TrajectoryError(f"{name} must be a scalar or a 1-D array, got shape {arr.shape}")
    try:
        shape = np.broadcast_shapes(*(arr.shape for arr in arrays.values()), (1,))
    except ValueError:
        shapes = ", ".join(f"{name}{arr.shape}" for name, arr in arrays.items())
        raise TrajectoryError(f"inputs do not broadcast to one joint count: {shapes}") from None
    out = {}
    for name, arr in arrays.items():
        vec = np.broadcast_to(arr, shape).copy()
        bad = np.flatnonzero(~np.isfinite(vec))
        if bad.size:
            raise TrajectoryError(f"{name}[{bad[0]}] must be finite, got {vec[bad[0]]}")
        out[name] = vec
    return out


def _check_duration(name: str, value: float, *, allow_zero: bool) -> float:
    """Return `value` as a float (s) if finite and > 0 (or >= 0 when allow_zero)."""
    if np.ndim(value) != 0:
        raise TrajectoryError(f"{name} must be a scalar duration in s, got shape {np.shape(value)}")
    value = float(value)
    ok = np.isfinite(value) and (value >= 0.0 if allow_zero else value > 0.0)
    if not ok:
        allowed = ">= 0" if allow_zero else "> 0"
        raise TrajectoryError(f"{name} must be finite and {allowed} s, got {value}")
    return value


def _horner(c: np.ndarray, t: float | np.ndarray) -> np.ndarray:
    """Evaluate sum_i c[i] t^i per joint by Horner's scheme; c is (m, n), t a float or an (k, 1) column.

    Allocates only the output: (n,) for a float t, (k, n) for a column.
    """
    out = c[-1] * t
    for i in range(c.shape[0] - 2, 0, -1):
        out += c[i]
        out *= t
    out += c[0]
    return out


def _times(t: npt.ArrayLike) -> tuple[bool, float | np.ndarray]:
    """Classify t: (True, float) for a scalar, (False, 1-D float array) for an array."""
    if np.ndim(t) == 0:
        return True, float(t)
    arr = np.asarray(t, dtype=float)
    if arr.ndim != 1:
        raise TrajectoryError(f"t must be a scalar or a 1-D array of times in s, got shape {arr.shape}")
    return False, arr


# ----------------------------------------------------------------------------------------------------
# Quintic (paper eq. 11)
# ----------------------------------------------------------------------------------------------------


def quintic_coefficients(
    q0: npt.ArrayLike,  # rad
    v0: npt.ArrayLike,  # rad/s
    a0: npt.ArrayLike,  # rad/s^2
    qb: npt.ArrayLike,  # rad
    cv: npt.ArrayLike,  # rad/s
    ca: npt.ArrayLike,  # rad/s^2
    tb: float,  # s
) -> np.ndarray:
    """Coefficients k_0..k_5 of the paper's quintic (eq. 11), shape (6, n); row i multiplies t^i.

    The quintic runs from (q0, v0, a0) at t = 0 to (qb, cv, ca) at t = tb. Inputs broadcast to (n,)
    (all scalars give n = 1). Raises TrajectoryError (a ValueError) unless tb is finite and > 0, or
    if an input is not finite or the shapes do not broadcast.
    """
    tb = _check_duration("tb", tb, allow_zero=False)
    v = _as_joint_vectors(q0=q0, v0=v0, a0=a0, qb=qb, cv=cv, ca=ca)
    q0, v0, a0, cv, ca = v["q0"], v["v0"], v["a0"], v["cv"], v["ca"]
    dq = v["qb"] - q0  # rad
    tb2 = tb * tb
    k = np.empty((6, dq.shape[0]))
    k[0] = q0
    k[1] = v0
    k[2] = a0 / 2.0
    k[3] = (20.0 * dq - tb * (8.0 * cv + 12.0 * v0) + tb2 * (ca - 3.0 * a0)) / (2.0 * tb**3)
    k[4] = (-30.0 * dq + tb * (14.0 * cv + 16.0 * v0) - tb2 * (2.0 * ca - 3.0 * a0)) / (2.0 * tb**4)
    k[5] = (12.0 * dq - 6.0 * tb * (cv + v0) + tb2 * (ca - a0)) / (2.0 * tb**5)
    return k


def _derivative(c: np.ndarray) -> np.ndarray:
    """Coefficients (m-1, n) of the time derivative of the polynomial with coefficients c (m, n)."""
    return c[1:] * np.arange(1.0, c.shape[0])[:, None]


@dataclass(frozen=True, eq=False)
class Quintic:
    """A quintic joint trajectory q(t) = sum_i coeffs[i] t^i over [0, duration].

    `coeffs` is (6, n) (stored read-only), `duration` the boundary time tb in s. `evaluate` and
    `jerk` evaluate the polynomial as it stands for any t, including outside [0, duration]: whether
    to extrapolate is the caller's decision. Compared by identity (eq=False), since it holds arrays.
    """

    coeffs: np.ndarray
    duration: float  # s
    _d1: np.ndarray = field(init=False, repr=False)  # coefficients of qd
    _d2: np.ndarray = field(init=False, repr=False)  # coefficients of qdd
    _d3: np.ndarray = field(init=False, repr=False)  # coefficients of the jerk

    def __post_init__(self) -> None:
        coeffs = np.array(self.coeffs, dtype=float)
        if coeffs.ndim != 2 or coeffs.shape[0] != 6 or coeffs.shape[1] < 1:
            raise TrajectoryError(f"coeffs must have shape (6, n) with n >= 1, got {coeffs.shape}")
        if not np.all(np.isfinite(coeffs)):
            raise TrajectoryError("coeffs must all be finite")
        duration = _check_duration("duration", self.duration, allow_zero=False)
        d1 = _derivative(coeffs)
        d2 = _derivative(d1)
        d3 = _derivative(d2)
        for arr in (coeffs, d1, d2, d3):
            arr.flags.writeable = False
        object.__setattr__(self, "coeffs", coeffs)
        object.__setattr__(self, "duration", duration)
        object.__setattr__(self, "_d1", d1)
        object.__setattr__(self, "_d2", d2)
        object.__setattr__(self, "_d3", d3)

    @classmethod
    def from_boundary(
        cls,
        q0: npt.ArrayLike,  # rad
        v0: npt.ArrayLike,  # rad/s
        a0: npt.ArrayLike,  # rad/s^2
        qb: npt.ArrayLike,  # rad
        cv: npt.ArrayLike,  # rad/s
        ca: npt.ArrayLike,  # rad/s^2
        tb: float,  # s
    ) -> Quintic:
        """The quintic from (q0, v0, a0) at t = 0 to (qb, cv, ca) at t = tb; see quintic_coefficients."""
        return cls(quintic_coefficients(q0, v0, a0, qb, cv, ca, tb), tb)

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.coeffs.shape[1]

    def evaluate(self, t: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, qd, qdd) at time(s) t in s: shapes (n,) for a scalar t, (len(t), n) for a 1-D t."""
        scalar, tt = _times(t)
        if not scalar:
            tt = tt[:, None]
        return _horner(self.coeffs, tt), _horner(self._d1, tt), _horner(self._d2, tt)

    def jerk(self, t: npt.ArrayLike) -> np.ndarray:
        """Jerk (rad/s^3) at time(s) t in s: shape (n,) for a scalar t, (len(t), n) for a 1-D t."""
        scalar, tt = _times(t)
        return _horner(self._d3, tt if scalar else tt[:, None])


# ----------------------------------------------------------------------------------------------------
# Ruckig jerk-limited segment
# ----------------------------------------------------------------------------------------------------


def _jerk_table(profiles: list) -> tuple[np.ndarray, np.ndarray]:
    """Switching times (n, 9) in s and jerks (n, 10) in rad/s^3 of a single-section ruckig trajectory.

    Per joint: the two brake phases (zero-length when there is no brake), then the seven phases of
    the main profile, then zero jerk after the profile ends. The jerk at t is jerks[k] with k the
    number of switching times <= t, the same upper-bound rule ruckig's at_time uses.
    """
    edges, jerks = [], []
    for p in profiles:
        brake = p.brake
        t_brake = brake.duration if brake.duration > 0.0 else 0.0
        b0 = brake.t[0] if t_brake > 0.0 else 0.0
        edges.append([b0, t_brake, *(t_brake + np.cumsum(p.t))])
        jerks.append([*(brake.j if t_brake > 0.0 else (0.0, 0.0)), *p.j, 0.0])
    return np.array(edges), np.array(jerks)


@dataclass(frozen=True, eq=False)
class JerkLimited:
    """A planned Ruckig segment; build it with plan_jerk_limited.

    `duration` is what ruckig planned, `requested_duration` the minimum_duration asked for, and
    `lateness` = duration - requested_duration >= 0. Times outside [0, duration] are clamped, so the
    final state is held after the end (ruckig itself would keep integrating the final acceleration).
    """

    duration: float  # s
    requested_duration: float  # s
    independent_min_durations: tuple[float, ...]  # s, time-optimal duration of each joint alone
    _traj: ruckig.Trajectory = field(repr=False)
    _edges: np.ndarray = field(repr=False)  # (n, 9) jerk switching times, s
    _jerks: np.ndarray = field(repr=False)  # (n, 10) jerk per phase, rad/s^3

    @property
    def n(self) -> int:
        """Number of joints."""
        return self._edges.shape[0]

    @property
    def lateness(self) -> float:
        """duration - requested_duration in s; >= 0 (rounding below zero is reported as 0)."""
        return max(self.duration - self.requested_duration, 0.0)

    def _clamp(self, t: float) -> float:
        return min(max(t, 0.0), self.duration)

    def evaluate(self, t: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, qd, qdd) at time(s) t in s, clamped to [0, duration]; (n,) for a scalar, (len(t), n) else."""
        scalar, tt = _times(t)
        if scalar:
            q, qd, qdd = self._traj.at_time(self._clamp(tt))
            return np.array(q), np.array(qd), np.array(qdd)
        out = np.empty((3, tt.shape[0], self.n))
        for i, ti in enumerate(np.clip(tt, 0.0, self.duration)):
            out[:, i, :] = self._traj.at_time(float(ti))
        return out[0], out[1], out[2]

    def jerk(self, t: npt.ArrayLike) -> np.ndarray:
        """Exact jerk (rad/s^3) at time(s) t in s, clamped to [0, duration]; 0 after the profile ends.

        Read from ruckig's piecewise-constant jerk profile (not a finite difference). At a switching
        time the jerk of the phase that starts there is returned.
        """
        scalar, tt = _times(t)
        if scalar:
            k = np.count_nonzero(self._edges <= self._clamp(tt), axis=1)
            return self._jerks[np.arange(self.n), k]
        tt = np.clip(tt, 0.0, self.duration)
        k = np.count_nonzero(self._edges[None, :, :] <= tt[:, None, None], axis=2)  # (len(t), n)
        return np.take_along_axis(self._jerks[None, :, :], k[:, :, None], axis=2)[:, :, 0]


def _check_limits(v: dict[str, np.ndarray]) -> None:
    """Positive limits, and a target inside them; raise TrajectoryError naming the first violation."""
    for name, unit in (("v_max", "rad/s"), ("a_max", "rad/s^2"), ("j_max", "rad/s^3")):
        bad = np.flatnonzero(v[name] <= 0.0)
        if bad.size:
            i = bad[0]
            raise TrajectoryError(f"{name}[{i}] must be > 0 {unit}, got {v[name][i]}")
    for name, limit, unit, what in (
        ("vb", "v_max", "rad/s", "velocity"),
        ("ab", "a_max", "rad/s^2", "acceleration"),
    ):
        bad = np.flatnonzero(np.abs(v[name]) > v[limit])
        if bad.size:
            i = bad[0]
            raise TrajectoryError(
                f"target {what} {name}[{i}] = {v[name][i]} {unit} exceeds {limit}[{i}] = {v[limit][i]} {unit}"
            )


# Relative closeness (of vb to -v0, ab to a0, qb to q0) under which an input counts as a mirror arc.
_MIRROR_RTOL = 1e-13


def _check_not_mirror_arc(v: dict[str, np.ndarray]) -> None:
    """Refuse the one input family on which ruckig 0.19.4 crashes; raise TrajectoryError naming the joint.

    A joint with qb == q0, ab == a0 != 0, vb == -v0 and a0 v0 < 0 is solved exactly by one
    constant-acceleration arc (zero jerk for 2 |v0| / |a0| s). On such inputs, equal to within a few
    ulps, ruckig's step 1 sometimes fails and sometimes dereferences garbage: a segmentation fault
    that would kill the process, found by the tests at a rate of about 1 in 100 of these inputs.
    Perturbed by 1e-14 relative it plans normally.
    """
    q0, qb, v0, vb, a0, ab = v["q0"], v["qb"], v["v0"], v["vb"], v["a0"], v["ab"]
    mirror = (
        (np.abs(qb - q0) <= _MIRROR_RTOL * np.maximum(np.abs(q0), 1.0))
        & (np.abs(ab - a0) <= _MIRROR_RTOL * np.abs(a0))
        & (np.abs(vb + v0) <= _MIRROR_RTOL * np.abs(v0))
        & (a0 * v0 < 0.0)
    )
    bad = np.flatnonzero(mirror)
    if bad.size:
        i = bad[0]
        raise TrajectoryError(
            f"joint {i}: qb = q0 = {q0[i]}, ab = a0 = {a0[i]}, vb = -v0 = {vb[i]} is a constant-acceleration "
            "arc, on which ruckig 0.19 crashes or fails; perturb the target (1e-12 relative is enough)"
        )


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def plan_jerk_limited(
    q0: npt.ArrayLike,  # rad
    v0: npt.ArrayLike,  # rad/s
    a0: npt.ArrayLike,  # rad/s^2
    qb: npt.ArrayLike,  # rad
    vb: npt.ArrayLike,  # rad/s
    ab: npt.ArrayLike,  # rad/s^2
    v_max: npt.ArrayLike,  # rad/s
    a_max: npt.ArrayLike,  # rad/s^2
    j_max: npt.ArrayLike,  # rad/s^3
    min_duration: float,  # s
) -> JerkLimited:
    """Plan a time-synchronised jerk-limited trajectory from (q0, v0, a0) to (qb, vb, ab) with ruckig.

    Symmetric limits |qd| <= v_max, |qdd| <= a_max, |jerk| <= j_max per joint; all joints end
    together. The duration is the shortest one >= min_duration that ruckig can plan, so it may be
    longer (see the module docstring: tight limits, blocked intervals); the result reports
    `lateness`. Raises TrajectoryError (a ValueError) with a one-line message for bad inputs
    (non-finite, non-positive limits, |vb| > v_max, |ab| > a_max) and for anything ruckig rejects
    or fails on (e.g. a target acceleration reachable only from beyond v_max), and for the
    constant-acceleration-arc inputs on which ruckig 0.19 crashes (see _check_not_mirror_arc).
    """
    min_duration = _check_duration("min_duration", min_duration, allow_zero=True)
    v = _as_joint_vectors(q0=q0, v0=v0, a0=a0, qb=qb, vb=vb, ab=ab, v_max=v_max, a_max=a_max, j_max=j_max)
    _check_limits(v)
    _check_not_mirror_arc(v)
    n = v["q0"].shape[0]
    inp = ruckig.InputParameter(n)
    inp.current_position, inp.current_velocity, inp.current_acceleration = v["q0"], v["v0"], v["a0"]
    inp.target_position, inp.target_velocity, inp.target_acceleration = v["qb"], v["vb"], v["ab"]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = v["v_max"], v["a_max"], v["j_max"]
    inp.minimum_duration = min_duration
    traj = ruckig.Trajectory(n)
    try:
        result = ruckig.Ruckig(n).calculate(inp, traj)
    except (ruckig.RuckigError, RuntimeError) as exc:
        raise TrajectoryError(f"ruckig rejected the input: {_one_line(exc)}") from None
    if result not in (ruckig.Result.Working, ruckig.Result.Finished):
        raise TrajectoryError(
            f"ruckig failed with {result} for q0={v['q0']}, v0={v['v0']}, a0={v['a0']}, qb={v['qb']}, "
            f"vb={v['vb']}, ab={v['ab']}, min_duration={min_duration}"
        )
    edges, jerks = _jerk_table(traj.profiles[0])
    return JerkLimited(
        duration=float(traj.duration),
        requested_duration=min_duration,
        independent_min_durations=tuple(float(d) for d in traj.independent_min_durations),
        _traj=traj,
        _edges=edges,
        _jerks=jerks,
    )
