"""The cameras' frames of one throw computed once for every trial that sees the same ball.

The cameras (core/sensing/vision/stereo.py) look at the ball and at nothing else: their frames are a function of
the vision config, the trial's noise streams (from the seed and the throw id alone, `trial_rng`) and the ball's
path. The trials of one throw under several planner variants or estimators meet the same ball until the bat
touches it, so they would render, moment and triangulate the same frames. `SharedFrames` lets the first of them
(the recording) keep each frame's delivered measurement with the cameras' state after it; a later trial of the
same throw and cameras (a replay) takes the recorded measurement as long as its ball is exactly where the
recording's was at that tick, and from the first tick it is not (its bat touched the ball, or the recording's
did) it restores the state after the tick before and computes its own frames from there. Every trial thus gets
the frames it would have computed alone, bit for bit (tested against trials run alone).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .frame_pipeline import PAN, TILT
from .stereo import Status, StereoMeasurement, StereoVision, VisionState


@dataclass(frozen=True, slots=True)
class RecordedFrame:
    """One tick of a recording: its time (s), the ball centre the cameras were exposed on (m), what `process`
    delivered (the measurement or None, and its status), and the cameras' state after it."""

    t: float
    ball: tuple[float, float, float]
    measurement: StereoMeasurement | None
    status: Status
    state: VisionState


def _ball_tuple(world_p_ball: np.ndarray) -> tuple[float, float, float]:
    return float(world_p_ball[0]), float(world_p_ball[1]), float(world_p_ball[2])


def _process_and_record(vision: StereoVision, t: float, ball: tuple[float, float, float],
                        frames: list[RecordedFrame]) -> StereoMeasurement | None:
    """`vision.process(t)` of the frame exposed on `ball`, appended to `frames` with the cameras' state after it."""
    m = vision.process(t)
    frames.append(RecordedFrame(t, ball, m, vision.last_status, vision.snapshot()))
    return m


class _Recording:
    """A trial's own cameras, each frame recorded (what the first trial of a throw drives)."""

    def __init__(self, vision: StereoVision, frames: list[RecordedFrame]):
        self._vision, self._frames = vision, frames
        self._ball: tuple[float, float, float] | None = None

    def expose(self, t: float, world_p_ball: np.ndarray) -> None:
        self._ball = _ball_tuple(world_p_ball)
        self._vision.expose(t, world_p_ball)

    def process(self, t: float) -> StereoMeasurement | None:
        return _process_and_record(self._vision, t, self._ball, self._frames)

    def pan_tilt(self) -> np.ndarray:
        """The heads' true (pan, tilt) of the last exposure (StereoVision.pan_tilt)."""
        return self._vision.pan_tilt()

    def fork_point(self) -> ForkPoint:
        """Where another trial of these frames takes over after the last processed frame (`_Replay.resume_at`)."""
        return ForkPoint(len(self._frames), None)


@dataclass(frozen=True)
class ForkPoint:
    """The cameras of a trial after `frames` frames: on the recording's frames (state None), or on their own from
    `state` (a replay that had gone on alone)."""

    frames: int
    state: VisionState | None


class _Replay:
    """A later trial of the same throw and cameras: the recording's frames while its ball is the recording's, its
    own cameras (restored to the recording's state after the last shared tick) from the first tick it is not.

    A replay that outlives the recording (the recording stopped sensing earlier: it did not swing, or its swing
    ended sooner) goes on from the recording's last frame and records its own frames after it, so that the next
    replays of the throw take them in turn instead of computing them again: the frames stay one chain, each frame
    the one that follows the frame before it on the ball it was exposed on."""

    def __init__(self, vision: StereoVision, frames: list[RecordedFrame], counts: FrameCounts):
        self._vision, self._frames, self._counts = vision, frames, counts
        self._k = 0  # frames exposed so far (a trial's sensing is a prefix of its ticks: frame k is at tick k)
        self._live = False
        self._extends = False  # live from the recording's end on: its frames are recorded after the recording's
        self._ball: tuple[float, float, float] | None = None  # what the frame being extended was exposed on (m)
        self._pending: RecordedFrame | None = None

    def expose(self, t: float, world_p_ball: np.ndarray) -> None:
        k, frames = self._k, self._frames
        self._k += 1
        if not self._live:
            if k < len(frames) and frames[k].t == t and frames[k].ball == _ball_tuple(world_p_ball):
                self._pending = frames[k]
                self._counts.replayed += 1
                return
            if k > 0:  # (at k = 0 the trial's own cameras are already where the recording started)
                self._vision.restore(frames[k - 1].state)
            self._live = True
            self._extends = k == len(frames)
            self._counts.forked += 1
        if self._extends:
            self._ball = _ball_tuple(world_p_ball)
            self._counts.extended += 1
        self._vision.expose(t, world_p_ball)

    def process(self, t: float) -> StereoMeasurement | None:
        if self._extends:
            return _process_and_record(self._vision, t, self._ball, self._frames)
        if self._live:
            return self._vision.process(t)
        frame, self._pending = self._pending, None
        if frame is None or frame.t != t:
            raise RuntimeError(f"replayed cameras: process({t}) without the matching expose")
        self._vision.last_status = frame.status
        return frame.measurement

    def fork_point(self) -> ForkPoint:
        """Where another trial of these frames takes over after the last processed frame (`resume_at`): on the
        recorded frames while this replay is on them (replaying, or extending them), else on its own state."""
        return ForkPoint(self._k, self._vision.snapshot() if self._live and not self._extends else None)

    def resume_at(self, point: ForkPoint) -> None:
        """Take over another trial's cameras at its `fork_point`, as if this trial had exposed and processed those
        frames itself: on the recording's frames from there, or on its own cameras from the state it had."""
        self._k, self._pending = point.frames, None
        if point.state is not None:
            self._vision.restore(point.state)
            self._live = True
        elif point.frames:
            self._vision.last_status = self._frames[point.frames - 1].status

    def pan_tilt(self) -> np.ndarray:
        """The heads' true (pan, tilt) of the last exposure (StereoVision.pan_tilt): a replayed frame k was exposed
        at the heads the recording's state after frame k - 1 holds (frame 0 at the trial's own, just reset)."""
        k = self._k - 1
        if self._live or k == 0:
            return self._vision.pan_tilt()
        return self._frames[k - 1].state.heads[:, [PAN, TILT]]


@dataclass
class FrameCounts:
    """How much was shared: frames taken from a recording, and replays that went on with their own cameras."""

    recorded: int = 0  # trials that recorded
    replayed: int = 0  # frames
    forked: int = 0  # replays that computed their own frames from some tick on
    extended: int = 0  # frames replays recorded after the recording's last (for the replays after them)


class SharedFrames:
    """The recordings of the throw being run, one per vision config, handed to the trials of a batch one after the
    other (`cameras`).

    A trial of the same throw (seed, throw id, release point) and vision config as a recording replays it; the first
    trial of a vision config records; a trial of another throw drops the recordings of the last one. Trials that
    keep camera images for a log get their own cameras (a replay has each frame's heads, not its images)."""

    def __init__(self):
        self._throw: tuple | None = None
        self._recordings: dict[str, list[RecordedFrame]] = {}
        self.counts = FrameCounts()

    def cameras(self, vision: StereoVision, throw_key: tuple, vision_key: str) -> _Recording | _Replay:
        """What the trial of this throw and vision config drives in place of `vision` (its own cameras, just
        reset on the throw)."""
        if throw_key != self._throw:
            self._throw, self._recordings = throw_key, {}
        frames = self._recordings.get(vision_key)
        if frames:
            return _Replay(vision, frames, self.counts)
        frames = self._recordings[vision_key] = []
        self.counts.recorded += 1
        return _Recording(vision, frames)
