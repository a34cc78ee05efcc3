"""How the hybrid planner clamps a hitting point with no plan (core/planning/planner.py's `start_policy`).

Swing decision (`start_policy`). Either way the first due tick is the one where the estimate's time to hit first
reaches t_b; an estimate that then leaves less than the shortest swing (t_b - max_late_start) closes the window at
once (TOO_LATE). A swing started k ms late takes t_b - k ms, so that it still ends when the ball is predicted to arrive.
- "commit" (the default): start at the first due tick toward the estimate's point, confident or not. A point with no
  plan within the limits (beyond the arm's reach or the bat, a joint's stop, a dynamics limit: any refusal of the
  plan) is clamped into the zone: moved along the straight line toward the nominal hitting point (config
  `nominal_hit_point`) to the farthest point whose plan passes every check (bisection on the fraction of the way, to
  CLAMP_RESOLUTION m), and the swing starts toward it (event SWING_START_CLAMPED, its `Clamp` as `start_clamp`). The
  nominal point must pass, else the attempt is refused and retried on later ticks as under "wait". During the swing
  every estimate is taken, confident or not (the estimate converges as the ball nears); a re-plan's point with no
  posture within the limits is clamped the same way, toward the last target point that had one (TARGET_CLAMPED).
- "wait" (the behaviour before): a refused attempt (the point outside the strike zone on the start posture's
  branch, a plan beyond a limit, an estimate not confident yet) is retried on every later tick while the ball is still
  at least t_b - max_late_start away, because a later estimate is a better one (the RLS's first one is 5-13 cm off);
  during the swing only confident estimates are taken, and a re-plan's point with no posture keeps the previous
  target (HT_TARGET_KEPT). When the window closes, the last refusal is the throw's no-swing reason.
`target_unreachable` says whether the newest point the swing considered (at its start, or at its latest re-plan) had
no plan within the limits (under "commit": the target in force is a clamped one; under "wait": the previous target
was kept), and `clamp_distance` how far (m) the last clamp moved its point.
"""

from __future__ import annotations

import numpy as np

from ..world.robot import ReachError
from .planner_types import Clamp, EventKind
from .refusal import Refusal

CLAMP_RESOLUTION = 1e-3  # m: how close a clamp's bisection comes to the boundary of the points with a plan


class SwingClamps:
    """HybridPlanner's clamps (a mixin: they read and write the planner's state, and call its swing-start and event
    methods)."""

    def _start_clamped(self, t: float, point: np.ndarray, duration: float, refusal: Refusal) -> Refusal | None:
        """start_policy "commit": `point` (m) has no plan (`refusal`): start toward the farthest point along the line
        to the nominal hitting point whose plan passes every check, or return `refusal` if the nominal one has none."""
        found = self._clamp(point, self._nominal, lambda p: self._swing_plan(t, p, duration))
        if found is None:
            return refusal
        target, prepared = found
        clamp = self._clamp_record(t, True, point, target, self._nominal, refusal)
        self._begin_swing(t, target, duration, prepared)
        self.start_clamp = clamp
        self._unreachable = True
        self._event(t, EventKind.SWING_START_CLAMPED, f"{refusal.kind}: moved {clamp.distance * 1e3:.1f} mm toward "
                                                      f"{np.round(self._nominal, 4).tolist()}", clamp)
        return None

    @staticmethod
    def _clamp(point: np.ndarray, anchor: np.ndarray, solve) -> tuple[np.ndarray, object] | None:
        """The farthest point on the segment from `anchor` (m, solved) toward `point` (m, not) that `solve` accepts,
        to CLAMP_RESOLUTION m (bisection on the fraction of the way, assuming the accepted points along it are one
        interval from the anchor), with what `solve` gave for it; None if it refuses the anchor. `solve(p)` is a
        Refusal when p has no plan."""
        best = solve(anchor)
        if isinstance(best, Refusal):
            return None
        way = anchor - point
        length = float(np.linalg.norm(way))
        lo, hi = 0.0, 1.0  # fractions of the way from point to anchor: lo refused, hi accepted
        while (hi - lo) * length > CLAMP_RESOLUTION:
            mid = 0.5 * (lo + hi)
            found = solve(point + mid * way)
            if isinstance(found, Refusal):
                lo = mid
            else:
                hi, best = mid, found
        return (anchor.copy() if hi == 1.0 else point + hi * way), best

    def _clamp_record(self, t: float, at_start: bool, point, target, anchor, refusal: Refusal) -> Clamp:
        def floats(v) -> tuple[float, float, float]:
            return tuple(float(x) for x in v)

        clamp = Clamp(round(t, 6), at_start, floats(point), floats(target), floats(anchor),
                      float(np.linalg.norm(np.asarray(target) - np.asarray(point))), refusal)
        self.clamps.append(clamp)
        return clamp

    def _target_clamped(self, s: float, point: np.ndarray, exc: ReachError, solve) -> tuple | None:
        """A re-plan's `point` (m) has no posture (`exc`): under start_policy "commit", the farthest point toward the
        last target point with one (the newest of hit_points) that `solve` (a posture, or ReachError) gives a posture,
        recorded as a re-plan toward it, and (that point, its posture); under "wait", or if there is none, the previous
        target is kept (recorded) and None."""
        t = self.swing_start + s
        refusal = Refusal.of_reach(exc, t)
        self._unreachable = True
        if self._commit:
            anchor = self.hit_points[-1][1]

            def attempt(p):
                try:
                    return solve(p)
                except ReachError as failure:
                    return Refusal.of_reach(failure, t)

            found = self._clamp(np.asarray(point, float), anchor, attempt)
            if found is not None:
                target, posture = found
                clamp = self._clamp_record(t, False, point, target, anchor, refusal)
                self._record_replan(s, target)
                self._unreachable = True
                self._event(t, EventKind.TARGET_CLAMPED, f"{refusal.kind}: moved {clamp.distance * 1e3:.1f} mm", clamp)
                return target, posture
        self._keep(refusal)
        self._event(t, EventKind.HT_TARGET_KEPT, str(exc))
        return None
