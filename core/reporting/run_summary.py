"""The figures `batbot simulate` and `batbot sweep` print for a run: success with its interval, the outcomes,
the bat at contact, timing, torque."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from ..experiments.outcome import Outcome
from ..experiments.rows import TAU_RATIO_COLUMNS
from .stats import wilson_ci


def summarize(frame: pd.DataFrame) -> dict:
    """The figures `batbot simulate` prints: success (batted balls) with its 95 % interval, the outcomes,
    the bat at contact, timing, torque."""
    n = len(frame)
    hits = int(frame.hit.sum())
    swung = int(frame.swung.sum())
    lo, hi = wilson_ci(hits, n)
    outcomes = frame["outcome"].value_counts()
    contact = frame[frame.contact.astype(bool)] if "contact" in frame else frame.iloc[:0]
    batted = frame[frame.hit]
    tau_cols = [c for c in TAU_RATIO_COLUMNS if c in frame.columns]
    median = (lambda part, col: float(part[col].median()) if len(part) and col in part else math.nan)  # noqa: E731
    return {
        "trials": n, "hits": hits, "success": hits / n if n else math.nan, "success_ci": (lo, hi),
        "swung": swung, "hits_of_swung": hits / swung if swung else math.nan,
        "outcomes": {str(o): int(outcomes.get(str(o), 0)) for o in Outcome},
        "bat_speed_at_contact": median(contact, "bat_speed_at_contact"),
        "bat_normal_speed": median(contact, "bat_normal_speed"),
        "exit_speed": median(batted, "exit_speed"),
        "peak_bat_speed": median(frame[frame.swung], "peak_bat_speed"),
        "timing_error": median(contact, "timing_error"),
        "abs_timing_error": float(contact.timing_error.abs().median()) if len(contact) else math.nan,
        "swing_start_delay": median(frame[frame.swung], "swing_start_delay"),
        "contact_cor": median(contact, "contact_cor"),
        "peak_tau_ratio": float(np.nanmedian(frame[frame.swung][tau_cols].max(axis=1))) if swung else math.nan,
    }
