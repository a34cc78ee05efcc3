"""The hooks `run_trial` puts around a steppable trial (core/experiments/stepping.py, TrialHook): what a batch of
trials shares (the throw's camera frames, the ticks before the first swing attempt, the strike zone's verdict) and
what a trial keeps of itself (its log's ticks, its strobe frames). None of them changes the trial's row.
"""

from __future__ import annotations

import math

import numpy as np

from ..config import ExperimentConfig
from ..planning.planner import HitEstimate, HybridPlanner
from ..sensing.vision.replay import SharedFrames
from .records import Recording, TickRecord, TrialOutcome
from .shared_start import SharedStarts
from .stepping import Tick, Trial, TrialHook
from .trial_inputs import Throw
from .trial_result import first_plan_of


def throw_key(throw: Throw, seed: int) -> tuple:
    """What a trial's camera frames depend on of its throw: its noise streams come from the seed and the throw id,
    and the cameras start aimed at its release point (m)."""
    return int(seed), throw.throw_id, *map(float, throw.position)


def frames_keys(config: ExperimentConfig, throw: Throw, seed: int) -> tuple[tuple, str]:
    """What a trial's camera frames depend on besides the ball's path: the throw (`throw_key`) and the vision
    config."""
    return throw_key(throw, seed), config.vision.model_dump_json()


def start_key(config: ExperimentConfig, planner: HybridPlanner) -> str:
    """What a trial's ticks before its first swing attempt depend on besides the throw: the config but for the
    trajectory generator (its variant and Ruckig's bounds), which acts only from that attempt on, and the start
    posture the arm holds until then (rad; derived from the config, named for safety's sake)."""
    generic = config.with_fields({"planner.variant": "quintic", "planner.ruckig_bounds": "lowest"})
    return f"{generic.model_dump_json()}|{planner.q_s.tobytes().hex()}"


class FrameSharing(TrialHook):
    """The trial drives the throw's shared camera frames (core/sensing/vision/replay.py): it records them as the
    first trial of its throw and vision config, or replays them while its ball is the recording's."""

    def __init__(self, frames: SharedFrames):
        self.frames = frames

    def cameras(self, trial: Trial, cameras):
        key, vision_key = frames_keys(trial.config, trial.throw, trial.seed)
        return self.frames.cameras(cameras, key, vision_key)


class StartSharing(TrialHook):
    """The trial shares its ticks before its first swing attempt with the trials of its throw and configuration but
    for the trajectory generator (core/experiments/shared_start.py): it takes over a saved start at reset, or saves
    its own at that attempt, before its planner step; and the strike zone's verdict on the throw's crossing with the
    trials of the same robot, ball and planner config. Only for trials whose cameras share frames (FrameSharing)."""

    def __init__(self, starts: SharedStarts):
        self.starts = starts
        self._keys: tuple[tuple, str] | None = None  # (throw, start) until the trial's first attempt

    def zone_refusal(self, trial: Trial, compute):
        config = trial.config
        planner_key = f"{config.robot_profile}|{config.ball.radius!r}|{config.planner.model_dump_json()}"
        return self.starts.zone_refusal(throw_key(trial.throw, trial.seed), planner_key, compute)

    def started(self, trial: Trial) -> None:
        self._keys = (throw_key(trial.throw, trial.seed), start_key(trial.config, trial.planner))
        start = self.starts.start_for(*self._keys, trial.world)
        if start is not None:  # take over the source's state at its first swing attempt, before its planner ran
            trial.resume(start)

    def before_plan(self, trial: Trial, prediction, estimate: HitEstimate | None) -> None:
        if self._keys is None or not trial.planner.would_attempt(estimate):
            return
        if self.starts.wants(*self._keys):
            self.starts.save(*self._keys, trial.world, trial.k, trial.first_seen, prediction, trial.vision,
                             trial.estimator, trial.stats)
        self._keys = None  # (a trial saves or forks at its first attempt only)


class HeadAngles:
    """A trial's cameras that keep the heads' true (pan, tilt) (rad, (2, 2)) of each exposure for its log: read
    between the exposure and its processing, before the servo step moves them. Everything else is the cameras'."""

    def __init__(self, cameras):
        self._cameras = cameras
        self._heads: np.ndarray | None = None

    def expose(self, t: float, world_p_ball) -> None:
        self._cameras.expose(t, world_p_ball)
        self._heads = self._cameras.pan_tilt()

    def process(self, t: float):
        return self._cameras.process(t)

    def take(self) -> np.ndarray | None:
        """The head angles of the exposure since the last take (None: no exposure since)."""
        heads, self._heads = self._heads, None
        return heads

    def __getattr__(self, name: str):
        return getattr(self._cameras, name)


class TickRecorder(TrialHook):
    """The ticks a log keeps (TickRecords, into the result's `ticks`), as `recording` asks: every `every`-th tick,
    the last, and every `image_every`-th with both cameras' images (0: none); with the sensing (the heads' angles at
    each exposure, and the cameras and estimator run to the trial's end) if the recording keeps it or images."""

    def __init__(self, recording: Recording, image_every: int = 0):
        self.recording, self.image_every = recording, image_every
        self.keeps_sensing = recording.sensing or image_every > 0
        self.ticks: list[TickRecord] = []
        self._heads: HeadAngles | None = None

    def cameras(self, trial: Trial, cameras):
        if not self.keeps_sensing:
            return cameras
        self._heads = HeadAngles(cameras)
        return self._heads

    def started(self, trial: Trial) -> None:
        self.ticks = []

    def after_tick(self, trial: Trial, tick: Tick) -> None:
        heads = self._heads.take() if self._heads is not None else None
        k = tick.k
        images = self.image_every > 0 and k % self.image_every == 0
        if not (k % self.recording.every == 0 or images or tick.done):
            return
        # (the log has the gap at every tick it keeps; the trial measures it only while the ball is near)
        gap = tick.gap if math.isfinite(tick.gap) else trial.bat_ball_gap(tick.ball)
        ball_p, ball_v, _ = trial.world.ball_state()  # (this step's own arrays: nothing writes them)
        cmd, state = tick.command, tick.state
        self.ticks.append(TickRecord(tick.t, ball_p, ball_v, tick.measurement, tick.prediction, str(cmd.phase),
                                     cmd.q.copy(), cmd.qd.copy(), cmd.qdd.copy(), cmd.q5, state.q.copy(),
                                     state.qd.copy(), state.tau.copy(), gap, heads,
                                     trial.vision.last_images() if images else None))

    def finished(self, trial: Trial, result: TrialOutcome) -> None:
        result.ticks = self.ticks
        result.first_plan = first_plan_of(trial.planner)


class StrobeFrames(TrialHook):
    """PyBullet TinyRenderer frames `every` s apart from swing start to 90 ms after the planned impact (Fig. 10),
    into the result's `strobe` as (t, RGB image)."""

    def __init__(self, every: float):
        self.every = every
        self.frames: list = []

    def started(self, trial: Trial) -> None:
        self.frames = []

    def after_tick(self, trial: Trial, tick: Tick) -> None:
        planner = trial.planner
        if planner.swing_start is not None and _strobe_due(tick.t, planner, self.every, self.frames):
            self.frames.append((tick.t, trial.world.render()))

    def finished(self, trial: Trial, result: TrialOutcome) -> None:
        result.strobe = self.frames


def _strobe_due(t: float, planner, every: float, frames: list) -> bool:
    """A frame every `every` s from swing start to 90 ms after the planned impact."""
    s = t - planner.swing_start
    if s > planner.duration + 0.09 + 1e-9:
        return False
    return abs(s / every - round(s / every)) < 1e-6 and len(frames) <= round(s / every)
