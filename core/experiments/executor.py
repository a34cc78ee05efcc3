"""One trial as `batbot simulate` and `batbot sweep` both run it: the trial, its MCAP and strobe, one error policy.

Any exception of a trial's computation becomes that trial's error row, typed by its kind (`ErrorKind`): a TrialError
of the physics is the trial's own and kept; anything else is the run's (transient), and the next run of a sweep
computes the trial again. A run or a sweep always goes on to the next throw; KeyboardInterrupt still stops it. Writing
is not the trial's: an MCAP or a strobe picture that cannot be written stops the run (OutputError), and is never an
error row. Which trials keep an MCAP and in how much detail is a `LogPolicy`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, replace
from enum import StrEnum
from pathlib import Path

from ..config import ExperimentConfig
from ..errors import InputError
from ..provenance import versions
from ..sensing.vision.replay import SharedFrames
from ..world.robot import Robot
from ..world.simulation import BatWorld
from .outcome import ErrorKind, Outcome
from .records import ALL_TICKS, SUMMARY_TICKS, Recording
from .shared_start import SharedStarts
from .trial import Throw, TrialError, row_header, run_trial
from .trial_log import write_trial_log

STROBE_EVERY = 0.03  # s between the frames of a strobe picture (the paper's Fig. 10)


class LoggedTrials(StrEnum):
    """Which trials keep an MCAP."""

    NONE = "none"
    FAILURES = "failures"  # every trial that is not a batted ball
    ALL = "all"


class LogDetail(StrEnum):
    """How much of a trial its MCAP keeps (core/experiments/trial_log.py)."""

    ALL = "all"  # every topic at every tick
    SUMMARY = "summary"  # events, result, and ball, command and arm state at 100 Hz


DEFAULT_IMAGE_RATE_HZ = 100.0  # both cameras' images in a log, per simulated second (the cameras run at 1 kHz)


@dataclass(frozen=True)
class LogPolicy:
    trials: LoggedTrials = LoggedTrials.ALL
    detail: LogDetail = LogDetail.ALL
    image_rate_hz: float = 0.0  # the cameras' images in the MCAP (0: none)

    def with_images(self, rate_hz: float, field: str = "--image-rate") -> LogPolicy:
        """This policy with the cameras' images at `rate_hz` (0 to 1000 Hz, the frame rate's divisors in
        effect: the log keeps every round(1000 / rate)-th frame)."""
        if not (0.0 <= rate_hz <= 1000.0):  # also refuses NaN
            raise InputError(field, f"{rate_hz} Hz is not allowed; use 0 (no images) to 1000 Hz (every frame)")
        return replace(self, image_rate_hz=float(rate_hz))

    def image_every(self, frame_rate_hz: float) -> int:
        """Frames between two logged images (0: none), for cameras at frame_rate_hz."""
        if self.image_rate_hz <= 0 or self.trials is LoggedTrials.NONE:
            return 0
        return max(1, round(frame_rate_hz / self.image_rate_hz))

    @property
    def recording(self) -> Recording:
        """What of a logged trial's ticks its MCAP needs: all of everything, or a summary's 100 Hz states (and no
        sensing, images aside)."""
        return ALL_TICKS if self.detail is LogDetail.ALL else SUMMARY_TICKS

    @property
    def keeps_ticks(self) -> bool:
        """Whether a trial records its ticks as it runs: only when every trial keeps its log. A trial that keeps
        its log only as a failure runs unrecorded and, if it fails, again recorded (`execute_trial`)."""
        return self.trials is LoggedTrials.ALL

    def wants(self, row: dict) -> bool:
        """Whether this finished trial's MCAP is written."""
        return self.trials is LoggedTrials.ALL or (self.trials is LoggedTrials.FAILURES and not row["hit"])


SIMULATE_LOGS = {"all": LogPolicy(), "summary": LogPolicy(detail=LogDetail.SUMMARY),
                 "none": LogPolicy(LoggedTrials.NONE)}
SWEEP_LOGS = {"none": LogPolicy(LoggedTrials.NONE), "failures": LogPolicy(LoggedTrials.FAILURES), "all": LogPolicy()}


def log_policy(value: str, choices: dict[str, LogPolicy], field: str = "--log") -> LogPolicy:
    """The policy named `value` among `choices`; InputError naming the allowed ones otherwise."""
    if value not in choices:
        raise InputError(field, f"{value!r} is not allowed; use {', '.join(choices)}")
    return choices[value]


def error_row(config: ExperimentConfig, throw: Throw, seed: int, message: str, kind: ErrorKind) -> dict:
    """The row of a trial that failed: its identity, outcome "error", the message and its kind, every figure
    missing."""
    return {**row_header(config, throw, seed), "outcome": str(Outcome.ERROR), "hit": False, "contact": False,
            "swung": False, "error": message, "error_kind": str(kind)}


def trial_error_row(config: ExperimentConfig, throw: Throw, seed: int, exc: Exception) -> dict:
    """The error row of a trial whose computation raised `exc`: the physics' own (TrialError) or transient."""
    kind = ErrorKind.PHYSICS if isinstance(exc, TrialError) else ErrorKind.TRANSIENT
    return error_row(config, throw, seed, f"{type(exc).__name__}: {exc}", kind)


def execute_trial(config: ExperimentConfig, robot: Robot, world: BatWorld, throw: Throw, seed: int,
                  out: Path | None, log: LogPolicy, strobe: bool = False, frames: SharedFrames | None = None,
                  starts: SharedStarts | None = None) -> dict:
    """Run one trial in `world`, write its MCAP (out/logs/<id>.mcap) and strobe (out/strobe/<id>.png) if asked,
    and return its row. A failure of the trial's computation becomes its error row "<Type>: <message>"
    (`trial_error_row`); a file that cannot be written raises OutputError. `frames`, `starts`: the camera frames and
    the ticks before the first swing attempt shared with the other trials of its throw (`run_trial`)."""
    try:
        outcome = run_trial(config, robot, throw, seed, keep_ticks=log.keeps_ticks, world=world,
                            strobe_every=STROBE_EVERY if strobe else None,
                            image_every=log.image_every(config.vision.frame_rate_hz), frames=frames, starts=starts,
                            recording=log.recording)
        row = outcome.row
        if out is not None and log.wants(row) and not log.keeps_ticks:
            outcome = _recorded_rerun(config, robot, world, throw, seed, log, row, frames)
    except Exception as exc:  # noqa: BLE001 - one trial's failure is its row; the run goes on
        return trial_error_row(config, throw, seed, exc)
    if out is not None and log.wants(row):
        meta = {"seed": seed, "throw_id": throw.throw_id, "trial_id": row["trial_id"],
                "versions": json.dumps(versions(), sort_keys=True)}
        write_trial_log(Path(out) / "logs" / f"{row['trial_id']}.mcap", outcome, config, robot, meta,
                        str(log.detail))
    if out is not None and strobe and outcome.strobe:
        from ..plotting import strobe_sheet

        strobe_sheet(outcome.strobe, row, Path(out) / "strobe" / f"{row['trial_id']}.png")
    return row


class RerunMismatch(TrialError):
    """A trial run again to record its log did not repeat itself (a determinism bug: its log would not be its own)."""


def _recorded_rerun(config: ExperimentConfig, robot: Robot, world: BatWorld, throw: Throw, seed: int, log: LogPolicy,
                    row: dict, frames: SharedFrames | None = None):
    """The same trial again with its ticks recorded, for its log (replaying the frames its throw's trials share,
    `frames`, as far as its ball is theirs). A trial is a function of its config, throw and seed (its noise from
    (seed, throw id) alone), and recording does not change the trial, so it repeats: the row is checked to be the
    same, column by column (NaN equal to NaN)."""
    outcome = run_trial(config, robot, throw, seed, keep_ticks=True, world=world, recording=log.recording,
                        image_every=log.image_every(config.vision.frame_rate_hz), frames=frames)
    differing = [k for k, v in row.items() if not _same(v, outcome.row.get(k))]
    if differing:
        raise RerunMismatch(f"the recorded rerun of trial {row['trial_id']} differs in {', '.join(differing)}")
    return outcome


def _same(a, b) -> bool:
    """Equal, NaN equal to NaN."""
    return a == b or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b))
