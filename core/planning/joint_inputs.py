"""The inputs of the trajectory primitives: joint vectors that broadcast to one shape (n,), durations, times.

Every trajectory function works on n joints at once: inputs are scalars or 1-D arrays that broadcast to shape
(n,). Units: positions rad, velocities rad/s, accelerations rad/s^2, jerks rad/s^3, times s.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from ..errors import TrajectoryError


def joint_vectors(**named: npt.ArrayLike) -> dict[str, np.ndarray]:
    """Broadcast named scalars / 1-D arrays to float arrays of one common shape (n,); check finite."""
    arrays = {name: np.asarray(value, dtype=float) for name, value in named.items()}
    for name, arr in arrays.items():
        if arr.ndim > 1:
            raise TrajectoryError(f"{name} must be a scalar or a 1-D array, got shape {arr.shape}")
    try:
        shape = np.broadcast_shapes(*(arr.shape for arr in arrays.values()), (1,))
    except ValueError:
        shapes = ", ".join(f"{name}{arr.shape}" for name, arr in arrays.items())
        raise TrajectoryError(f"inputs do not broadcast to one joint count: {shapes}") from None
    out = {}
    for name, arr in arrays.items():
        vec = np.broadcast_to(arr, shape).copy()
        bad = np.flatnonzero(~np.isfinite(vec))
        if bad.size:
            raise TrajectoryError(f"{name}[{bad[0]}] must be finite, got {vec[bad[0]]}")
        out[name] = vec
    return out


def check_duration(name: str, value: float, *, allow_zero: bool) -> float:
    """Return `value` as a float (s) if finite and > 0 (or >= 0 when allow_zero)."""
    if type(value) is float and (0.0 <= value if allow_zero else 0.0 < value) and value < math.inf:
        return value  # the common case, in plain floats (it runs for every Ruckig plan of the 1 kHz loop)
    if np.ndim(value) != 0:
        raise TrajectoryError(f"{name} must be a scalar duration in s, got shape {np.shape(value)}")
    value = float(value)
    ok = np.isfinite(value) and (value >= 0.0 if allow_zero else value > 0.0)
    if not ok:
        allowed = ">= 0" if allow_zero else "> 0"
        raise TrajectoryError(f"{name} must be finite and {allowed} s, got {value}")
    return value



def classify_times(t: npt.ArrayLike) -> tuple[bool, float | np.ndarray]:
    """Classify t: (True, float) for a scalar, (False, 1-D float array) for an array."""
    if np.ndim(t) == 0:
        return True, float(t)
    arr = np.asarray(t, dtype=float)
    if arr.ndim != 1:
        raise TrajectoryError(f"t must be a scalar or a 1-D array of times in s, got shape {arr.shape}")
    return False, arr
