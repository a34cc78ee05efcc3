"""The trajectory generators of the hybrid planner: one interface, one class per variant.

A generator turns a swing request (q_s at rest, the hitting posture q_b, the terminal state c_v, c_a and
the swing's duration) into a plan, re-plans the HT joints (q3, q4) toward a moved q_b^HT during the swing,
and makes the follow-through to rest. The planner (core/planner.py) does the rest the same way for
every variant: l^-1, the dynamics checks, the state machine. A plan answers `evaluate(swing times)` for
all four joints (SW and HT joined) and is immutable: a re-plan returns a new one, so the plan made at
swing start stays available (paper Fig. 9's first plan).

- quintic (the paper, eq. 11): one 4-joint quintic from (q_s, 0, 0) to (q_b, c_v, c_a); the SW columns
  never change, an HT re-plan moves q_b^HT, and since eq. 11 is linear in q_b that is a rank-one update
  of k3..k5 (Quintic.retarget).
- ruckig (jerk-limited, the paper's future work): SW (2 joints) from rest to (q_b^SW, c_v, c_a) with
  minimum_duration = the swing's duration; HT re-planned each tick from the state commanded at the
  previous tick to (q_b^HT(t), c_v, c_a) in the time left. Ruckig may need longer: that lateness is kept
  per plan, never hidden. At swing start the acceleration and jerk bounds are tried at full scale and then
  scaled down until the plan passes the dynamics check (fixed-duration profiles use the full acceleration
  and reach the torque limits through the joints' coupling); the swing keeps the scale it started with.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from batbot.core.dynamics_check import Violation
from batbot.core.refusal import Refusal, RefusalKind
from batbot.core.trajectory import JerkLimited, JerkLimitedPlanner, Quintic, TrajectoryError

TICK = 0.001  # s: the paper's cycle time for vision, estimation, planning and servo
SW, HT = slice(0, 2), slice(2, 4)
RUCKIG_SCALES = (1.0, 0.85, 0.7, 0.55, 0.4)  # acceleration/jerk bound scales tried at swing start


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

    def evaluate(self, s):
        """(q, qd, qdd) at swing time(s) s: (4,) each for a scalar, (len, 4) for an array."""

    def switch_times(self) -> np.ndarray:
        """Swing times where the plan's acceleration has corners (checked besides the regular grid)."""


@dataclass(frozen=True, eq=False)
class QuinticPlan:
    """The paper's plan: one 4-joint Quintic (SW columns fixed, HT columns re-planned)."""

    quintic: Quintic
    duration: float
    scale: float = 1.0

    def evaluate(self, s):
        return self.quintic.evaluate(s)

    def switch_times(self) -> np.ndarray:
        return np.empty(0)  # smooth: the regular grid suffices

    def retargeted(self, q_b: np.ndarray, new_ht: np.ndarray) -> QuinticPlan:
        """The same plan ending at q_b^HT = new_ht (2,) instead of q_b[2:4]."""
        shift = np.zeros(4)
        shift[HT] = new_ht - q_b[HT]
        return QuinticPlan(self.quintic.retarget(shift), self.duration)


@dataclass(frozen=True, eq=False)
class JerkLimitedPlan:
    """SW and HT Ruckig segments; the HT one starts at swing time `ht_start`."""

    sw: JerkLimited
    ht: JerkLimited
    ht_start: float
    duration: float
    scale: float
    planners: dict[str, JerkLimitedPlanner] = field(repr=False)

    def evaluate(self, s):
        if np.ndim(s):  # both segments' states per time joined in one array (the 1 kHz path)
            times = np.asarray(s, float)
            ht_times = (times - self.ht_start).tolist()
            rows = [[a + b for a, b in zip(sw, ht, strict=True)] for sw, ht in
                    zip(self.sw.states(times.tolist()), self.ht.states(ht_times), strict=True)]
            out = np.array(rows)  # (len, 3, 4)
            return out[:, 0], out[:, 1], out[:, 2]
        sw = self.sw.evaluate(s)
        ht = self.ht.evaluate(s - self.ht_start)
        return tuple(np.concatenate((a, b)) for a, b in zip(sw, ht, strict=True))

    def switch_times(self) -> np.ndarray:
        times = np.concatenate((self.sw.switch_times(), self.ht.switch_times() + self.ht_start))
        return times[(times > 0.0) & (times < self.duration)]


class QuinticGenerator:
    """The paper's quintic (eq. 11) for the swing and the follow-through."""

    name = "quintic"

    def __init__(self, limits):
        self.lateness: list[float] = []  # a quintic always ends on time

    def reset(self) -> None:
        self.lateness.clear()

    def start(self, request: SwingRequest, check: Check, t: float) -> tuple[SwingPlan | None, Refusal | None]:
        """The first plan, or the refusal of the first limit it breaks."""
        quintic = Quintic.from_boundary(request.q_s, 0.0, 0.0, request.q_b, request.c_v, request.c_a,
                                        request.duration)
        plan = QuinticPlan(quintic, request.duration)
        found = check(plan)
        return (None, Refusal.of_violation(found[0], t)) if found else (plan, None)

    def retarget(self, plan: QuinticPlan, s: float, q_b: np.ndarray, new_ht: np.ndarray,
                 request: SwingRequest) -> QuinticPlan:
        """Eq. 11 with the new q_b^HT: linear in q_b, so a rank-one update (no time dependence)."""
        return plan.retargeted(q_b, new_ht)

    def follow_through(self, q0, v0, a0, q_rest, duration: float):
        """To rest at q_rest in `duration` s."""
        return Quintic.from_boundary(q0, v0, a0, q_rest, 0.0, 0.0, duration)


class JerkLimitedGenerator:
    """Ruckig segments (community edition, offline), with the bound scale searched at swing start."""

    name = "ruckig"

    def __init__(self, limits):
        self.v_max = np.asarray(limits.velocity_max, float)
        self.a_max = np.asarray(limits.acceleration_max, float)
        self.j_max = np.asarray(limits.jerk_max, float)
        self._planners: dict[float, dict[str, JerkLimitedPlanner]] = {}  # built on first use
        self.lateness: list[float] = []  # s per Ruckig plan, SW first

    def reset(self) -> None:
        self.lateness.clear()

    def planners(self, scale: float) -> dict[str, JerkLimitedPlanner]:
        """The SW, HT and all-joint Ruckig planners at `scale` x the acceleration and jerk bounds."""
        if scale not in self._planners:
            self._planners[scale] = {
                name: JerkLimitedPlanner(self.v_max[j], scale * self.a_max[j], scale * self.j_max[j])
                for name, j in (("sw", SW), ("ht", HT), ("all", slice(0, 4)))}
        return self._planners[scale]

    def _segment(self, planner: JerkLimitedPlanner, q0, v0, a0, qb, vb, ab, duration: float) -> JerkLimited:
        zeros = np.zeros(planner.n)
        segment = planner.plan(q0 + zeros, v0 + zeros, a0 + zeros, qb, vb, ab, max(duration, 0.0))
        self.lateness.append(segment.lateness)
        return segment

    def start(self, request: SwingRequest, check: Check, t: float) -> tuple[SwingPlan | None, Refusal | None]:
        """The first plan at the largest bound scale whose plan passes `check`, or a refusal."""
        r = request
        found: list[Violation] = []
        for scale in RUCKIG_SCALES:
            planners = self.planners(scale)
            try:
                sw = self._segment(planners["sw"], r.q_s[SW], 0.0, 0.0, r.q_b[SW], r.c_v[SW], r.c_a[SW], r.duration)
                ht = self._segment(planners["ht"], r.q_s[HT], 0.0, 0.0, r.q_b[HT], r.c_v[HT], r.c_a[HT], r.duration)
            except TrajectoryError as exc:
                return None, Refusal(RefusalKind.NO_TRAJECTORY, t, detail=str(exc))
            late = max(sw.lateness, ht.lateness)
            if late > TICK:  # gentler bounds only make it later: this point is out of reach in the time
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
        if np.array_equal(new_ht, q_b[HT]):
            return plan  # same target: the current plan already ends there on time
        start = max(s - TICK, 0.0)
        q0, v0, a0 = plan.ht.evaluate(start - plan.ht_start)
        ht = self._segment(plan.planners["ht"], q0, v0, a0, new_ht, request.c_v[HT], request.c_a[HT],
                           plan.duration - start)
        return JerkLimitedPlan(plan.sw, ht, start, plan.duration, plan.scale, plan.planners)

    def follow_through(self, q0, v0, a0, q_rest, duration: float):
        """To rest at q_rest in (at least) `duration` s, at the full bounds."""
        return self.planners(1.0)["all"].plan(q0, v0, np.clip(a0, -self.a_max, self.a_max), q_rest, np.zeros(4),
                                              np.zeros(4), duration)


GENERATORS = {"quintic": QuinticGenerator, "ruckig": JerkLimitedGenerator}


def make_generator(name: str, limits):
    """The generator of a variant name (the planner config's `variant`)."""
    return GENERATORS[name](limits)
