"""The one base of batbot's configuration models and its one list validator.

Every config section (and the sweep spec, the limits profile) is a `Frozen` pydantic model: immutable once
made, no field it does not declare, and no NaN or infinity in a number field. A config is kept apart from
state, as Pinocchio keeps `model` apart from `data`.
"""

from __future__ import annotations

import math

from pydantic import BaseModel, ConfigDict

JOINTS = 4  # the WAM's real joints, J1..J4


class Frozen(BaseModel):
    """An immutable, closed, finite config model."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


def finite_vector(value: list[float], n: int = JOINTS) -> list[float]:
    """A validator for config lists: exactly n finite numbers (n = 4: J1..J4)."""
    if len(value) != n:
        raise ValueError(f"needs {n} values{' (J1..J4)' if n == JOINTS else ''}, got {len(value)}")
    if not all(math.isfinite(v) for v in value):
        raise ValueError(f"every value must be finite, got {value}")
    return value
