"""What a trial keeps of itself: its ticks, as the log records them, and its outcome (core/experiments/trial.py)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .outcome import Contact, Outcome


@dataclass(frozen=True)
class Recording:
    """What a recorded trial (`run_trial` with keep_ticks) keeps of its ticks, as TickRecords, for its log."""

    every: int = 1  # ticks from one kept tick to the next (1: all of them); the last tick and image ticks are kept too
    sensing: bool = True  # the measurement, the prediction and the heads' angles of every kept tick: the cameras and
    # the estimator run to the trial's end (without, they stop when the planner no longer reads them, as unrecorded)

    def __post_init__(self):
        if not (isinstance(self.every, int) and self.every >= 1):
            raise ValueError(f"Recording.every must be a whole number of ticks >= 1, got {self.every!r}")


SUMMARY_EVERY = 10  # ticks between two of a summary log's ball, command and arm states (100 Hz)
ALL_TICKS = Recording()  # a full log's: every tick, everything
SUMMARY_TICKS = Recording(every=SUMMARY_EVERY, sensing=False)  # a summary log's: its 100 Hz states, no sensing


@dataclass
class TickRecord:
    """Everything of one tick, for the log (arrays are copies)."""

    t: float
    ball_p: np.ndarray
    ball_v: np.ndarray
    measurement: object | None
    prediction: object | None
    phase: str
    q_d: np.ndarray
    qd_d: np.ndarray
    qdd_d: np.ndarray
    q5_d: float
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    bat_ball_distance: float
    heads: np.ndarray | None = None  # (2, 2) true (pan, tilt) rad of the camera heads at this tick's exposure
    images: tuple[np.ndarray, np.ndarray] | None = None  # both cameras' 8-bit images, at the image rate only


@dataclass
class TrialOutcome:
    """The result row (`row`), its typed outcome (`outcome`; row["outcome"] is its value) and, if asked, the
    per-tick records and events."""

    row: dict
    ticks: list[TickRecord] = field(default_factory=list)
    events: list = field(default_factory=list)
    strobe: list = field(default_factory=list)  # (t, RGB image) frames, if asked
    first_plan: dict | None = None  # the swing as planned at its start from r_b(0) alone (paper Fig. 9), for the
    # log of a trial that keeps its ticks
    contact: Contact | None = None
    outcome: Outcome | None = None
