"""One trial: one throw, one configuration, one seed -> one result row (and optionally a log).

The loop closes at 1 kHz as on the real robot: physics (PyBullet) -> two cameras -> estimator ->
hybrid planner -> PD servo -> physics. Time t is measured from the ball's release. The loop is a steppable object,
`Trial` (core/experiments/stepping.py: `reset(seed, throw)`, then `step(action)` per 1 ms tick); `run_trial` is that
loop with the paper's planner acting on every tick, and the shared frames and starts, the log's ticks, the strobe and
the benchmark's clock as hooks around it (core/experiments/trial_hooks.py).

The row's outcome (core/experiments/outcome.py) is judged from the simulation's first bat-ball contact episode
(core/world/simulation.py): its normal impulse, the bat's velocity at the contact point just before it, and the
ball's velocities just before and just after it. The row also records whether the throw's true hitting point
(its true crossing of the hitting plane, aimed at as the planner aims: `contact_aim`) lies in the planner's strike
zone, so a reader can tell an estimator's refusal from a ball no swing could reach.

The cameras expose every `vision_frame_ticks` ticks (1 at 1 kHz; a slower camera's frame period is a whole number of
ticks), the estimator predicts and the planner and the servo run every tick.
"""

from __future__ import annotations

from collections.abc import Callable

from ..config import ExperimentConfig
from ..planning.generators import TICK
from ..sensing.vision.replay import SharedFrames
from ..world.robot import Robot
from ..world.simulation import BatWorld
from .records import ALL_TICKS, Recording, TrialOutcome
from .shared_start import SharedStarts
from .stepping import CONTROLLER_STAGES, MAX_TRIAL_TIME, STAGES, Tick, Trial, TrialError, TrialHook
from .trial_hooks import FrameSharing, StartSharing, StrobeFrames, TickRecorder, frames_keys, start_key
from .trial_inputs import Throw, config_hash, row_header, trial_id, trial_rng
from .trial_result import contact_of, refusal_columns
from .trial_stats import TrialStats

__all__ = ["CONTROLLER_STAGES", "MAX_TRIAL_TIME", "STAGES", "TICK", "Throw", "Tick", "Trial", "TrialError",
           "TrialHook", "TrialOutcome", "TrialStats", "config_hash", "contact_of", "frames_keys", "refusal_columns",
           "row_header", "run_trial", "run_trial_hooks", "start_key", "trial_id", "trial_rng"]


def run_trial(config: ExperimentConfig, robot: Robot, throw: Throw, seed: int, keep_ticks: bool = False,
              world: BatWorld | None = None, strobe_every: float | None = None,
              clock: Callable[[int], None] | None = None, image_every: int = 0,
              frames: SharedFrames | None = None, starts: SharedStarts | None = None,
              recording: Recording = ALL_TICKS) -> TrialOutcome:
    """Run one trial and return its result row; errors of the physics become TrialError.

    `keep_ticks` records the ticks (TrialOutcome.ticks) that `recording` asks for: every tick with everything by
    default, or (a summary log's) every `recording.every`-th without the sensing; the row is the same either way.

    `strobe_every` (s) renders PyBullet TinyRenderer frames that far apart around the swing (Fig. 10).
    `image_every` (frames; 0: never) keeps both cameras' images in the tick records that often (with keep_ticks).
    `clock` (the benchmark's) is called with the stage number as each tick passes the marks in STAGES.
    `frames` shares the cameras' frames with the other trials of the same throw run with it (a sweep's batch:
    core/sensing/vision/replay.py); the row, and a recorded trial's ticks, are the same with or without (a trial that
    keeps images uses its own cameras). `starts` (with `frames`) shares the ticks before the first swing attempt with
    the trials of the same throw and configuration but for the trajectory generator, and the strike zone's verdict on
    the throw's crossing with those of the same planner config (core/experiments/shared_start.py; only trials that
    record nothing, strobe nothing and are not clocked take part); the row is the same."""
    hooks = run_trial_hooks(keep_ticks, strobe_every, clock is not None, image_every, frames, starts, recording)
    with Trial(config, robot, world, hooks=hooks, clock=clock) as trial:
        trial.reset(seed, throw)
        while not trial.step().done:
            pass
    return trial.result


def run_trial_hooks(keep_ticks: bool, strobe_every: float | None, clocked: bool, image_every: int,
                    frames: SharedFrames | None, starts: SharedStarts | None, recording: Recording) -> list[TrialHook]:
    """`run_trial`'s hooks, in the order the trial calls them: the shared frames (unless a log keeps the cameras'
    own images), the shared starts (only with shared frames, for a trial that records, strobes and is clocked not),
    the strobe and the log's ticks."""
    hooks: list[TrialHook] = []
    if frames is not None and not (keep_ticks and image_every):  # (a log's images are its own cameras' exposures)
        hooks.append(FrameSharing(frames))
    if starts is not None and frames is not None and not (keep_ticks or strobe_every or clocked):
        hooks.append(StartSharing(starts))
    if strobe_every:
        hooks.append(StrobeFrames(strobe_every))
    if keep_ticks:
        hooks.append(TickRecorder(recording, image_every))
    return hooks
