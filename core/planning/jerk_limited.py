"""A Ruckig jerk-limited joint trajectory segment (ruckig community edition, offline).

numpy + ruckig, through ruckig's public Python API only (Ruckig.calculate, InputParameter, Trajectory.at_time and its
profiles); nothing here knows about the robot. Every function works on n joints at once (joint_inputs).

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

import itertools
import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import numpy.typing as npt
import ruckig

from ..errors import TrajectoryError
from .joint_inputs import check_duration, classify_times, joint_vectors

# The relative closeness of vb to -v0, ab to a0 and qb to q0 under which an input counts as a constant-acceleration
# arc (_check_not_mirror_arc)
MIRROR_RTOL = 1e-13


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

    @cached_property
    def _jerk_profile(self) -> tuple[np.ndarray, np.ndarray]:
        """(n, 9) jerk switching times (s) and (n, 10) jerks (rad/s^3), built on first use only."""
        return _jerk_table(self._traj.profiles[0])

    @property
    def n(self) -> int:
        """Number of joints."""
        return self._traj.degrees_of_freedom

    @property
    def lateness(self) -> float:
        """duration - requested_duration in s; >= 0 (rounding below zero is reported as 0)."""
        return max(self.duration - self.requested_duration, 0.0)

    def switch_times(self) -> np.ndarray:
        """Every joint's jerk switching times (s, sorted, unique): where acceleration has its corners."""
        return np.unique(self._jerk_profile[0])

    def _clamp(self, t: float) -> float:
        return min(max(t, 0.0), self.duration)

    def evaluate(self, t: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, qd, qdd) at time(s) t in s, clamped to [0, duration]; (n,) for a scalar, (len(t), n) else."""
        scalar, tt = classify_times(t)
        if scalar:
            q, qd, qdd = self.state_lists(tt)
            return np.array(q), np.array(qd), np.array(qdd)
        out = self.states(tt)
        return out[:, 0], out[:, 1], out[:, 2]

    def state_lists(self, t: float) -> tuple[list[float], list[float], list[float]]:
        """(q, qd, qdd) at one time t (s, a float), clamped to [0, duration], as Ruckig gives them: float lists (for
        a re-plan starting from this state, which passes them on to Ruckig as lists)."""
        return self._traj.at_time(self._clamp(t))

    def states(self, times: np.ndarray) -> np.ndarray:
        """(len(times), 3, n): (q, qd, qdd) per time (s, a 1-D array, clamped to [0, duration]), for callers that
        join segments. Ruckig evaluates one time per call; its tuples of lists are flattened in one pass (a nested
        list through np.array costs 2.5x more)."""
        at_time, end, flat = self._traj.at_time, self.duration, itertools.chain.from_iterable
        states = [at_time(min(max(t, 0.0), end)) for t in times.tolist()]  # (plain floats: np.clip costs more here)
        return np.fromiter(flat(flat(states)), float, 3 * self.n * len(states)).reshape(len(states), 3, self.n)

    def side_by_side(self, other: JerkLimited, other_start: float, times: np.ndarray) -> np.ndarray:
        """(len(times), 3, n + other.n): (q, qd, qdd) of this segment and `other` (starting at `other_start` s) side by
        side, joint-wise, at times (s, a 1-D array): `states` of both joined (each clamped to its own [0, duration];
        the 1 kHz check's evaluation)."""
        times = np.asarray(times, dtype=float)
        out = np.empty((times.shape[0], 3, self.n + other.n))
        out[:, :, :self.n] = self.states(times)
        out[:, :, self.n:] = other.states(times - other_start)
        return out

    def jerk(self, t: npt.ArrayLike) -> np.ndarray:
        """Exact jerk (rad/s^3) at time(s) t in s, clamped to [0, duration]; 0 after the profile ends.

        Read from ruckig's piecewise-constant jerk profile (not a finite difference). At a switching
        time the jerk of the phase that starts there is returned.
        """
        edges, jerks = self._jerk_profile
        scalar, tt = classify_times(t)
        if scalar:
            k = np.count_nonzero(edges <= self._clamp(tt), axis=1)
            return jerks[np.arange(self.n), k]
        tt = np.clip(tt, 0.0, self.duration)
        k = np.count_nonzero(edges[None, :, :] <= tt[:, None, None], axis=2)  # (len(t), n)
        return np.take_along_axis(jerks[None, :, :], k[:, :, None], axis=2)[:, :, 0]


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



def _check_not_mirror_arc(v: dict[str, list[float]]) -> None:
    """Refuse the inputs on which ruckig 0.19.4 was found to crash; raise TrajectoryError naming the joint.

    A joint with qb == q0, ab == a0 != 0, vb == -v0 and a0 v0 < 0 is solved exactly by one
    constant-acceleration arc (zero jerk for 2 |v0| / |a0| s). On such inputs, equal to within a few
    ulps, ruckig's Ruckig.calculate fails in step 1 for a few in a thousand random ones and, for about
    as many, kills the process with a segmentation fault. Perturbed by 1e-14 relative they plan
    normally; no crash or failure was found in ~570k random inputs outside this family.
    """
    for i, (q0, qb) in enumerate(zip(v["q0"], v["qb"], strict=True)):  # plain floats: this runs every 1 ms tick
        if abs(qb - q0) > MIRROR_RTOL * max(abs(q0), 1.0):
            continue  # (the common case: the rest of the test only for a joint that ends where it starts)
        v0, vb, a0, ab = v["v0"][i], v["vb"][i], v["a0"][i], v["ab"][i]
        if abs(ab - a0) <= MIRROR_RTOL * abs(a0) and abs(vb + v0) <= MIRROR_RTOL * abs(v0) and a0 * v0 < 0.0:
            raise TrajectoryError(
                f"joint {i}: qb = q0 = {q0}, ab = a0 = {a0}, vb = -v0 = {vb} is a constant-acceleration "
                "arc, on which ruckig 0.19 crashes or fails; perturb the target (1e-12 relative is enough)"
            )


_PLANNED = (ruckig.Result.Working, ruckig.Result.Finished)  # the results of a calculate that planned


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


class JerkLimitedPlanner:
    """Plans jerk-limited segments for fixed limits, reusing one Ruckig instance.

    The limits are validated once; each `plan` checks only what can change per call. Not thread-safe.
    """

    def __init__(self, v_max: npt.ArrayLike, a_max: npt.ArrayLike, j_max: npt.ArrayLike):
        lim = joint_vectors(v_max=v_max, a_max=a_max, j_max=j_max)
        for name, unit in (("v_max", "rad/s"), ("a_max", "rad/s^2"), ("j_max", "rad/s^3")):
            bad = np.flatnonzero(lim[name] <= 0.0)
            if bad.size:
                raise TrajectoryError(f"{name}[{bad[0]}] must be > 0 {unit}, got {lim[name][bad[0]]}")
        self.v_max, self.a_max, self.j_max = lim["v_max"], lim["a_max"], lim["j_max"]
        self._v_max_list, self._a_max_list = self.v_max.tolist(), self.a_max.tolist()
        self.n = self.v_max.shape[0]
        self._otg = ruckig.Ruckig(self.n)
        self._inp = ruckig.InputParameter(self.n)
        self._inp.max_velocity, self._inp.max_acceleration, self._inp.max_jerk = self.v_max, self.a_max, self.j_max

    def rebound(self, a_max: np.ndarray, j_max: np.ndarray) -> None:
        """Plan with new acceleration and jerk bounds ((n,) rad/s^2, rad/s^3, each finite and > 0) from now on, with
        the same Ruckig instance: a bisection over the bounds' scale builds no planner per step."""
        a, j = np.asarray(a_max, float), np.asarray(j_max, float)
        a_list, j_list = a.ravel().tolist(), j.ravel().tolist()  # plain floats: this runs per bisection step
        if a.shape != (self.n,) or j.shape != (self.n,) or not all(0.0 < x < math.inf for x in a_list + j_list):
            raise TrajectoryError(f"new bounds must be {self.n} finite values > 0, got {a!r} and {j!r}")
        self.a_max, self.j_max = a, j
        self._a_max_list = a_list
        self._inp.max_acceleration, self._inp.max_jerk = a_list, j_list

    def _validated(self, q0, v0, a0, qb, vb, ab) -> dict[str, list[float]]:
        """The six inputs as float lists (what ruckig's input takes fastest), validated: one cheap test of the
        common case; the detailed checks (and their messages) otherwise."""
        return self._inputs((q0, v0, a0, qb, vb, ab), fixed=False)

    def fixed_inputs(self, q0, v0, a0, qb, vb, ab) -> dict[str, list[float]]:
        """The six inputs as float lists, checked as `plan` checks them except against the acceleration bound (the
        bound a `rebound` changes): for planning the same inputs under many bounds (`duration_within`). Raises
        TrajectoryError as `plan` does."""
        return self._inputs((q0, v0, a0, qb, vb, ab), fixed=True)

    def _inputs(self, inputs: tuple, fixed: bool) -> dict[str, list[float]]:
        """`_validated`, or `fixed_inputs` (no acceleration bound) if `fixed`."""
        a_max, a_max_list = (np.full(self.n, math.inf), [math.inf] * self.n) if fixed else (self.a_max,
                                                                                           self._a_max_list)
        try:
            x = np.array(inputs, dtype=float)
        except ValueError:
            x = None
        rows = x.tolist() if x is not None and x.shape == (6, self.n) else None
        if rows is not None and self._fine(rows, a_max_list):
            v = dict(zip(("q0", "v0", "a0", "qb", "vb", "ab"), rows, strict=True))
        else:
            arrays = joint_vectors(**dict(zip(("q0", "v0", "a0", "qb", "vb", "ab"), inputs, strict=True)))
            if arrays["q0"].shape[0] != self.n:
                raise TrajectoryError(f"the planner has {self.n} joints, the inputs {arrays['q0'].shape[0]}")
            _check_limits({**arrays, "v_max": self.v_max, "a_max": a_max, "j_max": self.j_max})
            v = {k: a.tolist() for k, a in arrays.items()}
        _check_not_mirror_arc(v)
        return v

    def _fine(self, rows: list[list[float]], a_max: list[float] | None = None) -> bool:
        """The common case of six n-float rows (q0, v0, a0, qb, vb, ab): all finite, the target within the velocity
        and acceleration bounds (a_max: the planner's own by default). Plain floats (a numpy call costs more on 2
        joints); a sum is finite only if all its terms are."""
        return math.isfinite(sum(map(sum, rows))) and all(
            abs(vb) <= vm and abs(ab) <= am for vb, ab, vm, am in
            zip(rows[4], rows[5], self._v_max_list, self._a_max_list if a_max is None else a_max, strict=True))

    def duration_within(self, v: dict[str, list[float]], min_duration: float) -> float | None:
        """The duration (s) Ruckig plans for `fixed_inputs` v and a validated min_duration (s) under the current
        bounds, or None where `plan` would raise (a target acceleration beyond the bound, or Ruckig failing): the
        bisection's probe, which needs nothing of the plan but its duration."""
        if any(abs(ab) > am for ab, am in zip(v["ab"], self._a_max_list, strict=True)):
            return None
        try:
            traj, result = self._calculate(v, min_duration)
        except (ruckig.RuckigError, RuntimeError):
            return None
        return float(traj.duration) if result in _PLANNED else None

    def _calculate(self, v: dict[str, list[float]], min_duration: float) -> tuple[ruckig.Trajectory, object]:
        """Ruckig's trajectory and result for the float lists v (the binding converts lists ~10x faster than arrays)."""
        inp = self._inp
        inp.current_position, inp.current_velocity, inp.current_acceleration = v["q0"], v["v0"], v["a0"]
        inp.target_position, inp.target_velocity, inp.target_acceleration = v["qb"], v["vb"], v["ab"]
        inp.minimum_duration = min_duration
        return self._calculate_input()

    def _calculate_input(self) -> tuple[ruckig.Trajectory, object]:
        """Ruckig's trajectory and result for the input as it is set."""
        traj = ruckig.Trajectory(self.n)
        return traj, self._otg.calculate(self._inp, traj)

    def plan(self, q0, v0, a0, qb, vb, ab, min_duration: float) -> JerkLimited:
        """From (q0, v0, a0) to (qb, vb, ab), all (n,) in rad, rad/s, rad/s^2, taking >= min_duration s.

        Raises TrajectoryError as plan_jerk_limited does."""
        min_duration = check_duration("min_duration", min_duration, allow_zero=True)
        return self._planned(self._validated(q0, v0, a0, qb, vb, ab), min_duration)

    def plan_lists(self, rows: list[list[float]], min_duration: float) -> JerkLimited:
        """`plan` from the six inputs already as n-float lists (q0, v0, a0, qb, vb, ab): the 1 kHz re-plan, whose
        start state comes from Ruckig as lists. The same checks and errors as `plan`."""
        if len(rows) == 6 and all(len(row) == self.n for row in rows) and self._fine(rows):
            v = dict(zip(("q0", "v0", "a0", "qb", "vb", "ab"), rows, strict=True))
            _check_not_mirror_arc(v)
            return self._planned(v, check_duration("min_duration", min_duration, allow_zero=True))
        return self.plan(*rows, min_duration)  # (its detailed checks name what is wrong)

    def replan_from(self, segment: JerkLimited, t: float, qb: list[float], vb: list[float], ab: list[float],
                    min_duration: float) -> JerkLimited:
        """`plan_lists` from `segment`'s state at time t (s, clamped to its [0, duration], each entry + 0.0: -0.0
        becomes 0.0) to (qb, vb, ab) (n-float lists; rad, rad/s, rad/s^2) in >= min_duration s: the 1 kHz re-plan.
        The same plan, checks and errors as plan_lists on those lists."""
        q, qd, qdd = segment.state_lists(t)
        return self.plan_lists([[x + 0.0 for x in q], [x + 0.0 for x in qd], [x + 0.0 for x in qdd], qb, vb, ab],
                               min_duration)

    def _planned(self, v: dict[str, list[float]], min_duration: float) -> JerkLimited:
        """Ruckig's plan of validated inputs v, or TrajectoryError."""
        try:
            traj, result = self._calculate(v, min_duration)
        except (ruckig.RuckigError, RuntimeError) as exc:
            raise TrajectoryError(f"ruckig rejected the input: {_one_line(exc)}") from None
        return self._segment_of(traj, result, min_duration)

    def _segment_of(self, traj: ruckig.Trajectory, result, min_duration: float) -> JerkLimited:
        """The segment Ruckig planned from the input as set, or TrajectoryError when it did not plan."""
        if result not in _PLANNED:
            inp = self._inp
            raise TrajectoryError(
                f"ruckig failed with {result} for q0={inp.current_position}, v0={inp.current_velocity}, "
                f"a0={inp.current_acceleration}, qb={inp.target_position}, vb={inp.target_velocity}, "
                f"ab={inp.target_acceleration}, min_duration={min_duration}"
            )
        return self._segment(traj, min_duration)

    @staticmethod
    def _segment(traj: ruckig.Trajectory, min_duration: float) -> JerkLimited:
        """The segment of a trajectory Ruckig planned for min_duration (s)."""
        return JerkLimited(
            duration=float(traj.duration),
            requested_duration=min_duration,
            independent_min_durations=tuple(traj.independent_min_durations),  # (Ruckig gives them as floats)
            _traj=traj,
        )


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
    For repeated plans with the same limits, keep a JerkLimitedPlanner instead.
    """
    v = joint_vectors(q0=q0, v0=v0, a0=a0, qb=qb, vb=vb, ab=ab, v_max=v_max, a_max=a_max, j_max=j_max)
    planner = JerkLimitedPlanner(v["v_max"], v["a_max"], v["j_max"])
    return planner.plan(v["q0"], v["v0"], v["a0"], v["qb"], v["vb"], v["ab"], min_duration)
