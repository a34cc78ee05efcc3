"""The trajectory generators of the hybrid planner: one interface, one class per variant.

A generator turns a swing request (q_s at rest, the hitting posture q_b, the terminal state c_v, c_a and
the swing's duration) into a plan, re-plans the HT joints (q3, q4) toward a moved q_b^HT during the swing, and makes
the follow-through to rest. It declares how it re-plans (`compiled_tick`): the polynomials' swing ticks are one
compiled call each (core/planning/compiled_ticks.py); a generator without one (None: Ruckig's) answers `retarget`
(every joint but q2 toward a moved q_b: `retarget_all`, the planner's mode "ht") on the planner's step-by-step path.
The planner (core/planning/planner.py) does the rest the same way for every variant: l^-1, the dynamics checks, the
state machine. A plan answers `evaluate(swing times)` for all four joints (SW and
HT joined) and is immutable: a re-plan returns a new one, so the plan made at swing start stays available (paper
Fig. 9's first plan).

- quintic (the paper, eq. 11): one 4-joint quintic from (q_s, 0, 0) to (q_b, c_v, c_a); the SW columns
  never change, an HT re-plan moves q_b^HT, and since eq. 11 is linear in q_b that is a rank-one update
  of k3..k5 (Polynomial.retarget).
- septic (the paper's "order 7 or more", section 4.1): the same hybrid scheme with a 7th-order polynomial
  that also starts with zero jerk and ends with zero jerk, and a septic follow-through that starts from the
  impact's state and jerk: jerk is continuous at swing start and at impact, so the torque's rate is too.
- ruckig (jerk-limited, the paper's future work): SW (2 joints) from rest to (q_b^SW, c_v, c_a) with
  minimum_duration = the swing's duration; HT re-planned each tick from the state commanded at the
  previous tick to (q_b^HT(t), c_v, c_a) in the time left (in the planner's mode "ht", SW too: `retarget_all`).
  Ruckig may need longer: that lateness is kept
  per plan, never hidden. At swing start its acceleration and jerk bounds are scaled to the lowest that is
  still on time (or, with bounds "full", kept full unless the plan breaks a limit); the swing keeps its scale.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from ..errors import TrajectoryError
from .dynamics_check import Violation
from .jerk_limited import JerkLimited, JerkLimitedPlanner
from .joint_inputs import check_duration
from .polynomials import Polynomial, Quintic, Septic
from .refusal import Refusal, RefusalKind

TICK = 0.001  # s: the paper's cycle time for vision, estimation, planning and servo
SW, HT = slice(0, 2), slice(2, 4)
RUCKIG_SCALES = (1.0, 0.85, 0.7, 0.55, 0.4)  # acceleration/jerk bound scales tried at swing start ("full" bounds)
ON_TIME = 1e-6  # s: a Ruckig plan at most this late counts as reaching its target in the time asked


@dataclass(frozen=True)
class SwingRequest:
    """What a swing must do: from rest at q_s (4,) to q_b (4,) with velocity c_v and acceleration c_a
    (rad, rad/s, rad/s²) after `duration` s."""

    q_s: np.ndarray
    q_b: np.ndarray
    c_v: np.ndarray
    c_a: np.ndarray
    duration: float


Check = Callable[["SwingPlan"], list[Violation]]


class SwingPlan(Protocol):
    """A plan of the four joints over swing time s in [0, duration]."""

    duration: float  # s
    scale: float  # the acceleration/jerk bound scale it was made with (Ruckig), 1 otherwise

    @property
    def lateness(self) -> float:
        """s by which its latest segment ends after the planned impact (0 for a polynomial)."""

    def evaluate(self, s):
        """(q, qd, qdd) at swing time(s) s: (4,) each for a scalar, (len, 4) for an array."""

    def jerk(self, s) -> np.ndarray:
        """Jerk (rad/s^3) at swing time s, (4,)."""

    def switch_times(self) -> np.ndarray:
        """Swing times where the plan's acceleration has corners (checked besides the regular grid)."""


@dataclass(frozen=True, eq=False)
class PolynomialPlan:
    """A polynomial plan (the paper's quintic, or the septic): one 4-joint Polynomial whose SW columns are fixed
    at swing start and whose HT columns are re-planned."""

    polynomial: Polynomial
    duration: float
    scale: float = 1.0
    lateness: float = 0.0  # a polynomial always ends on time

    def evaluate(self, s):
        return self.polynomial.evaluate(s)

    def jerk(self, s) -> np.ndarray:
        return self.polynomial.jerk(s)

    def switch_times(self) -> np.ndarray:
        return np.empty(0)  # smooth: the regular grid suffices



@dataclass(frozen=True, eq=False)
class JerkLimitedPlan:
    """SW and HT Ruckig segments; the HT one starts at swing time `ht_start`, the SW one at `sw_start` (0 but in the
    planner's mode "ht", whose re-plans re-plan the SW segment too)."""

    sw: JerkLimited
    ht: JerkLimited
    ht_start: float
    duration: float
    scale: float
    planners: dict[str, JerkLimitedPlanner] = field(repr=False)
    sw_start: float = 0.0  # s

    def evaluate(self, s):
        if self.sw_start != 0.0:  # (a re-planned SW segment: its own time)
            return self._evaluate_shifted(s)
        if np.ndim(s):  # both segments' states per time, side by side (the 1 kHz path)
            out = self.sw.side_by_side(self.ht, self.ht_start, s)
            return out[:, 0], out[:, 1], out[:, 2]
        sw = self.sw.evaluate(s)
        ht = self.ht.evaluate(s - self.ht_start)
        return tuple(np.concatenate((a, b)) for a, b in zip(sw, ht, strict=True))

    def _evaluate_shifted(self, s):
        if np.ndim(s):
            out = self.sw.side_by_side(self.ht, self.ht_start - self.sw_start, np.asarray(s, float) - self.sw_start)
            return out[:, 0], out[:, 1], out[:, 2]
        sw = self.sw.evaluate(s - self.sw_start)
        ht = self.ht.evaluate(s - self.ht_start)
        return tuple(np.concatenate((a, b)) for a, b in zip(sw, ht, strict=True))

    @property
    def lateness(self) -> float:
        """s by which its later segment ends after the planned impact (the SW segment's is within a tick unless it
        was re-planned: start refuses more)."""
        return max(self.sw.lateness, self.ht.lateness)

    def jerk(self, s) -> np.ndarray:
        return np.concatenate((self.sw.jerk(s - self.sw_start), self.ht.jerk(s - self.ht_start)))

    def switch_times(self) -> np.ndarray:
        times = np.concatenate((self.sw.switch_times() + self.sw_start, self.ht.switch_times() + self.ht_start))
        return times[(times > 0.0) & (times < self.duration)]


class PolynomialGenerator:
    """Polynomial swings and follow-throughs: the paper's quintic (eq. 11), or the septic, which also starts and
    ends each segment with a given jerk (zero at rest; the swing's end jerk is carried into the follow-through),
    so that the torque's rate is continuous at swing start and at impact (the paper's section 4.1)."""

    # its swing ticks are one compiled call each (compiled_ticks.py): an HT re-plan moves q_b^HT, and since eq. 11 is
    # linear in q_b that is a rank-one update of the stack (polynomial_tick.shifted_stack; Polynomial.retarget)
    compiled_tick = "polynomial"

    def __init__(self, name: str, limits=None):
        self.name = name
        self.septic = name == "septic"
        self.lateness: list[float] = []  # a polynomial always ends on time

    def reset(self) -> None:
        self.lateness.clear()

    def _segment(self, q0, v0, a0, j0, qb, vb, ab, duration: float) -> Polynomial:
        if self.septic:  # end jerk 0: the follow-through starts without a jerk step
            return Septic.from_boundary(q0, v0, a0, j0, qb, vb, ab, 0.0, duration)
        return Quintic.from_boundary(q0, v0, a0, qb, vb, ab, duration)

    def start(self, request: SwingRequest, check: Check, t: float) -> tuple[SwingPlan | None, Refusal | None]:
        """The first plan, or the refusal of the first limit it breaks."""
        r = request
        plan = PolynomialPlan(self._segment(r.q_s, 0.0, 0.0, 0.0, r.q_b, r.c_v, r.c_a, r.duration), r.duration)
        found = check(plan)
        return (None, Refusal.of_violation(found[0], t)) if found else (plan, None)

    def follow_through(self, q0, v0, a0, j0, q_rest, duration: float, scale: float = 1.0):
        """To rest at q_rest in `duration` s from the state (and, for the septic, the jerk) at impact."""
        return self._segment(q0, v0, a0, j0, q_rest, 0.0, 0.0, duration)


class JerkLimitedGenerator:
    """Ruckig segments (community edition, offline) to the same terminal state as the polynomials.

    `bounds = "lowest"` (the default): the acceleration and jerk bounds are scaled uniformly (velocity bounds
    unscaled) to the lowest scale at which both the SW and the HT segment still reach (q_b, c_v, c_a) within the
    swing time, found at swing start by bisection on the scale (to `SCALE_TOLERANCE`). A fixed-duration Ruckig
    profile uses its bounds fully (bang-coast-bang), so at full bounds its "jerk-limited" swing is the
    jerkiest of the three; at the lowest feasible bounds it is the gentlest jerk-limited swing that arrives on
    time, which is the comparison on equal terms. The re-plans keep the swing's scale.
    `bounds = "full"`: the full bounds, scaled down in RUCKIG_SCALES steps only until the plan passes the
    dynamics check (the behaviour before; kept to show what full bounds do)."""

    name = "ruckig"
    compiled_tick = None  # its swing ticks run step by step (Ruckig through its Python API)
    SCALE_MIN = 1e-3  # the lowest scale tried
    SCALE_TOLERANCE = 2e-3  # relative resolution of the bisection

    def __init__(self, limits, bounds: str = "lowest"):
        self.v_max = np.asarray(limits.velocity_max, float)
        self.a_max = np.asarray(limits.acceleration_max, float)
        self.j_max = np.asarray(limits.jerk_max, float)
        self.bounds = bounds
        self._planners: dict[float, dict[str, JerkLimitedPlanner]] = {}  # the full-bounds steps, built on first use
        self._probes: dict[str, JerkLimitedPlanner] | None = None  # the bisection's SW and HT planners
        self.lateness: list[float] = []  # s per Ruckig plan, SW first

    def reset(self) -> None:
        self.lateness.clear()

    def _build(self, scale: float, names: tuple[str, ...] = ("sw", "ht", "all")) -> dict[str, JerkLimitedPlanner]:
        joints = {"sw": SW, "ht": HT, "all": slice(0, 4)}
        return {name: JerkLimitedPlanner(self.v_max[joints[name]], scale * self.a_max[joints[name]],
                                         scale * self.j_max[joints[name]]) for name in names}

    def planners(self, scale: float) -> dict[str, JerkLimitedPlanner]:
        """The SW, HT and all-joint Ruckig planners at `scale` x the acceleration and jerk bounds (cached for the
        few scales of RUCKIG_SCALES; a bisected scale builds its own)."""
        if scale not in RUCKIG_SCALES:
            return self._build(scale)
        if scale not in self._planners:
            self._planners[scale] = self._build(scale)
        return self._planners[scale]

    def _segment(self, planner: JerkLimitedPlanner, q0, v0, a0, qb, vb, ab, duration: float,
                 keep: bool = True) -> JerkLimited:
        zeros = np.zeros(planner.n)
        segment = planner.plan(q0 + zeros, v0 + zeros, a0 + zeros, qb, vb, ab, max(duration, 0.0))
        if keep:
            self.lateness.append(segment.lateness)
        return segment

    def _segments(self, planners, r: SwingRequest, keep: bool = True) -> tuple[JerkLimited, JerkLimited]:
        sw = self._segment(planners["sw"], r.q_s[SW], 0.0, 0.0, r.q_b[SW], r.c_v[SW], r.c_a[SW], r.duration, keep)
        ht = self._segment(planners["ht"], r.q_s[HT], 0.0, 0.0, r.q_b[HT], r.c_v[HT], r.c_a[HT], r.duration, keep)
        return sw, ht

    def _on_time(self, scale: float, r: SwingRequest) -> bool:
        """Whether both segments reach the terminal state within the swing time at `scale` (a Ruckig failure
        at that scale counts as not), planned by two probe planners re-bounded to the scale: the whole plans
        (the reference of `_probe_on_time`)."""
        self._rebound_probes(scale)
        try:
            sw, ht = self._segments(self._probes, r, keep=False)
        except TrajectoryError:
            return False
        return max(sw.lateness, ht.lateness) <= ON_TIME

    def _rebound_probes(self, scale: float) -> None:
        if self._probes is None:
            self._probes = self._build(1.0, ("sw", "ht"))
        for name, joints in (("sw", SW), ("ht", HT)):
            self._probes[name].rebound(scale * self.a_max[joints], scale * self.j_max[joints])

    def _probe_inputs(self, r: SwingRequest) -> tuple[dict[str, dict], float] | None:
        """The SW and HT segments' inputs as `_segment` passes them, checked once for the whole bisection, and the
        minimum duration (s); None when no scale can plan them."""
        self._rebound_probes(1.0)
        inputs = {}
        try:
            duration = check_duration("min_duration", max(r.duration, 0.0), allow_zero=True)
            for name, joints in (("sw", SW), ("ht", HT)):
                zeros = np.zeros(self._probes[name].n)
                inputs[name] = self._probes[name].fixed_inputs(r.q_s[joints] + zeros, 0.0 + zeros, 0.0 + zeros,
                                                               r.q_b[joints], r.c_v[joints], r.c_a[joints])
        except TrajectoryError:
            return None
        return inputs, duration

    def _probe_on_time(self, scale: float, inputs: dict[str, dict], duration: float) -> bool:
        """`_on_time` from `_probe_inputs`: the same Ruckig calls, without building the plans."""
        self._rebound_probes(scale)
        for name in ("sw", "ht"):
            planned = self._probes[name].duration_within(inputs[name], duration)
            if planned is None or max(planned - duration, 0.0) > ON_TIME:
                return False
        return True

    def lowest_scale(self, r: SwingRequest) -> float | None:
        """The lowest uniform acceleration/jerk scale in [SCALE_MIN, 1] at which the swing is on time (bisection,
        assuming later-is-lower: lower bounds never make a profile shorter); None when even full bounds are late."""
        probe = self._probe_inputs(r)
        if probe is None or not self._probe_on_time(1.0, *probe):
            return None
        lo, hi = self.SCALE_MIN, 1.0
        if self._probe_on_time(lo, *probe):
            return lo
        while hi - lo > self.SCALE_TOLERANCE * hi:
            mid = math.sqrt(lo * hi)  # the scale spans decades: bisect its logarithm
            lo, hi = (lo, mid) if self._probe_on_time(mid, *probe) else (mid, hi)
        return hi

    def start(self, request: SwingRequest, check: Check, t: float) -> tuple[SwingPlan | None, Refusal | None]:
        """The first plan (at the lowest on-time scale, or the largest full-bounds step that passes `check`), or a
        refusal."""
        r = request
        scales = RUCKIG_SCALES
        if self.bounds == "lowest":
            lowest = self.lowest_scale(r)
            scales = (1.0,) if lowest is None else (lowest,)
        found: list[Violation] = []
        for scale in scales:
            planners = self.planners(scale)
            try:
                sw, ht = self._segments(planners, r)
            except TrajectoryError as exc:
                return None, Refusal(RefusalKind.NO_TRAJECTORY, t, detail=str(exc))
            late = max(sw.lateness, ht.lateness)
            # gentler bounds only make it later: this point is out of reach in the time (and so no plan in force is
            # ever more than a tick late)
            if late > TICK:
                return None, Refusal(RefusalKind.NO_TRAJECTORY, t, value=r.duration + late, limit=r.duration,
                                     detail=f"the jerk-limited swing needs {late * 1e3:.0f} ms more than "
                                            f"{r.duration:.3f} s")
            plan = JerkLimitedPlan(sw, ht, 0.0, r.duration, scale, planners)
            found = check(plan)
            if not found:
                return plan, None
        return None, Refusal.of_violation(found[0], t)

    def retarget(self, plan: JerkLimitedPlan, s: float, q_b: np.ndarray, new_ht: np.ndarray,
                 request: SwingRequest) -> JerkLimitedPlan:
        """A new HT segment from the state commanded at the previous tick, for the time left from then.
        Raises TrajectoryError when Ruckig has none."""
        target = new_ht.tolist()
        if target == q_b[HT].tolist():
            return plan  # same target: the current plan already ends there on time
        start, min_duration = replan_window(plan, s)
        # from the state at `start` as Ruckig gives it, each entry + 0.0 as `_segment` adds zeros (-0.0 -> 0.0)
        ht = plan.planners["ht"].replan_from(plan.ht, start - plan.ht_start, target, request.c_v[HT].tolist(),
                                             request.c_a[HT].tolist(), min_duration)
        self.lateness.append(ht.lateness)
        return JerkLimitedPlan(plan.sw, ht, start, plan.duration, plan.scale, plan.planners)

    def retarget_all(self, plan: JerkLimitedPlan, s: float, q_b: np.ndarray, new_q: np.ndarray,
                     request: SwingRequest) -> JerkLimitedPlan:
        """The planner's mode "ht": new SW and HT segments, each from its state commanded at the previous tick
        (`replan_window`) to new_q (4,; q2 held at its target) with the swing's c_v, c_a, for the time left from then;
        both start at that swing time. Two segments rather than one all-joint segment, so that each group keeps its
        own time synchronisation, as in the first plan. Raises TrajectoryError when Ruckig has none."""
        target = np.asarray(new_q, float).tolist()
        if target == q_b[:4].tolist():
            return plan
        start, min_duration = replan_window(plan, s)
        sw = plan.planners["sw"].replan_from(plan.sw, start - plan.sw_start, target[:2], request.c_v[SW].tolist(),
                                             request.c_a[SW].tolist(), min_duration)
        ht = plan.planners["ht"].replan_from(plan.ht, start - plan.ht_start, target[2:], request.c_v[HT].tolist(),
                                             request.c_a[HT].tolist(), min_duration)
        self.lateness.extend((sw.lateness, ht.lateness))
        return JerkLimitedPlan(sw, ht, start, plan.duration, plan.scale, plan.planners, sw_start=start)

    def follow_through(self, q0, v0, a0, j0, q_rest, duration: float, scale: float = 1.0):
        """To rest at q_rest in (at least) `duration` s at the swing's bound scale (the impact's jerk is not
        carried: a Ruckig segment starts from a state, and jerk is not part of it)."""
        planner = self.planners(scale)["all"]
        return planner.plan(q0, v0, np.clip(a0, -planner.a_max, planner.a_max), q_rest, np.zeros(4), np.zeros(4),
                            duration)


def replan_window(plan: JerkLimitedPlan, s: float) -> tuple[float, float]:
    """(start, minimum duration) in s of a Ruckig HT re-plan at swing time s: from the state commanded a tick before
    (not before the swing's start), for the time left from then."""
    start = max(s - TICK, 0.0)
    return start, max(plan.duration - start, 0.0)


VARIANTS = ("quintic", "septic", "ruckig")


def make_generator(name: str, limits, ruckig_bounds: str = "lowest"):
    """The generator of a variant name (the planner config's `variant`: one of VARIANTS)."""
    if name == "ruckig":
        return JerkLimitedGenerator(limits, ruckig_bounds)
    if name in ("quintic", "septic"):
        return PolynomialGenerator(name)
    raise ValueError(f"no trajectory generator {name!r}; the variants are {', '.join(VARIANTS)}")
