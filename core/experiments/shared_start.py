"""The start of a throw's trials computed once for every trial that differs from another only in its trajectory
generator.

Until its planner first acts on an estimate (it tries to start a swing once the ball is t_b away: `would_attempt`),
a trial's arm holds the planner's start posture whatever the generator, so the trials of one throw under the
quintic, the septic and Ruckig (the same config otherwise) run the same ticks up to there: the same physics, the
same frames, the same estimates, the same statistics. `SharedStarts` lets the first of them (the source) save its
state at that tick, before its planner runs (the world's, with Bullet's saveState; the cameras' fork point; copies
of the estimator and the statistics; the tick's prediction), and a later one (a fork) restore it and go on from its
own planner's step of that tick. A fork gives the row it gives alone, bit for bit (tested against trials run alone,
camera faults included): Bullet's restored state steps exactly as the saved one would have.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass

from ..planning.refusal import Refusal
from ..sensing.vision.replay import ForkPoint
from ..world.simulation import BatWorld, WorldState


@dataclass(frozen=True)
class TrialStart:
    """A source trial's state at tick `k`, after its sensing and before its planner: what a fork takes over."""

    k: int
    first_seen: float | None  # s
    prediction: object  # the estimator's prediction of tick k (immutable)
    world: WorldState
    cameras: ForkPoint
    estimator: object  # copies, copied again for each fork
    stats: object


@dataclass
class StartCounts:
    """How much was shared: trials that saved their start, and trials that took one over."""

    saved: int = 0
    forked: int = 0
    ticks_skipped: int = 0


class SharedStarts:
    """The saved starts of the throw being run, one per configuration apart from the generator, in one world each;
    `release` frees them (Bullet keeps saved states in memory). Also the strike zone's verdict on the throw's
    crossing per planner configuration (`zone_refusal`), which the trials of both estimators share."""

    def __init__(self):
        self._throw: tuple | None = None
        self._starts: dict[str, tuple[BatWorld, TrialStart]] = {}
        self._zone: dict[str, Refusal | None] = {}
        self.counts = StartCounts()

    def _on_throw(self, throw_key: tuple) -> None:
        if throw_key != self._throw:
            self.release()
            self._zone = {}
            self._throw = throw_key

    def zone_refusal(self, throw_key: tuple, planner_key: str, compute: Callable[[], Refusal | None]
                     ) -> Refusal | None:
        """`compute()` (the planner's `zone_refusal` of this throw's crossing: a function of the crossing, the robot
        and the planner config named by `planner_key` alone) once per throw and key; the refusal is immutable."""
        self._on_throw(throw_key)
        if planner_key not in self._zone:
            self._zone[planner_key] = compute()
        return self._zone[planner_key]

    def wants(self, throw_key: tuple, start_key: str) -> bool:
        """Whether a trial of this throw and configuration should save its start (none is saved yet)."""
        self._on_throw(throw_key)
        return start_key not in self._starts

    def save(self, throw_key: tuple, start_key: str, world: BatWorld, k: int, first_seen, prediction, cameras,
             estimator, stats) -> None:
        """Keep the source's state at tick k (the estimator and statistics copied: the source goes on with its own)."""
        self._on_throw(throw_key)
        start = TrialStart(k, first_seen, prediction, world.save_state(), cameras.fork_point(),
                           copy.deepcopy(estimator), copy.deepcopy(stats))
        self._starts[start_key] = (world, start)
        self.counts.saved += 1

    def start_for(self, throw_key: tuple, start_key: str, world: BatWorld) -> TrialStart | None:
        """The saved start of this throw and configuration in this world, if any."""
        self._on_throw(throw_key)
        saved = self._starts.get(start_key)
        if saved is None or saved[0] is not world:
            return None
        self.counts.forked += 1
        self.counts.ticks_skipped += saved[1].k
        return saved[1]

    def release(self) -> None:
        """Free every saved state."""
        for world, start in self._starts.values():
            world.drop_state(start.world)
        self._starts = {}
