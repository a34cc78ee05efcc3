"""What a trial is run on and how it is named: its throw, its noise streams (from the run's seed and the throw), its id
and the identity columns every row starts with. (Moved out of core/experiments/trial.py, which re-exports them, so
that the steppable trial, core/experiments/stepping.py, and `run_trial` share them without importing each other.)"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass

import numpy as np

from ..config import ExperimentConfig
from ..provenance import row_identity
from ..world.ball import LateBreak


@dataclass(frozen=True)
class Throw:
    """Release state of one throw (world frame, SI units), its id, its late break (if it has one: part of the true
    physics, applied by the simulator), and (if known) where it truly crosses the hitting plane (m) and how far its
    hitting point truly moves during the swing (m)."""

    throw_id: int
    position: np.ndarray  # m
    velocity: np.ndarray  # m/s
    spin: np.ndarray  # rad/s
    crossing: np.ndarray | None = None  # m, the true crossing point of the hitting plane
    set_id: str = ""  # the identity of the throw's set (core/throws/files.py `throw_set_id`; '': a throw on its own)
    late_break: LateBreak | None = None  # the extra acceleration (m/s²) and its onset (s after release); None: none
    true_shift: float = math.nan  # m, the true shift of the hitting point during the swing (nan: not known)
    family: str = ""  # human, magnus or late_break ('': not known)
    crossing_velocity: np.ndarray | None = None  # m/s, the ball's true velocity at the crossing

    @classmethod
    def from_row(cls, row) -> Throw:
        """From a row of a throws table (core/throws/files.py schema; `throw_records` adds its set's id). A row
        without break columns has no late break; one without shift columns an unknown (nan) true_shift."""
        crossing = crossing_velocity = None
        if all(k in row for k in ("cross_x", "cross_y", "cross_z")):
            crossing = np.array([row["cross_x"], row["cross_y"], row["cross_z"]], float)
        if all(k in row for k in ("cross_vx", "cross_vy", "cross_vz")):
            crossing_velocity = np.array([row["cross_vx"], row["cross_vy"], row["cross_vz"]], float)
        return cls(int(row["throw_id"]),
                   np.array([row["release_x"], row["release_y"], row["release_z"]], float),
                   np.array([row["release_vx"], row["release_vy"], row["release_vz"]], float),
                   np.array([row["spin_x"], row["spin_y"], row["spin_z"]], float), crossing,
                   str(row.get("throw_set", "") or ""), LateBreak.of_row(row), float(row.get("true_shift", math.nan)),
                   str(row.get("family", "") or ""), crossing_velocity)


def trial_rng(seed: int, throw_id: int) -> np.random.Generator:
    """The noise of one trial: from the run's root seed and the throw alone, so every configuration
    (every planner variant, both estimators) sees the same noise draws on the same throw."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(throw_id)]))


def config_hash(config: ExperimentConfig) -> str:
    """A short stable hash of a configuration (its canonical JSON)."""
    text = json.dumps(config.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def trial_id(config: ExperimentConfig, throw: Throw, seed: int) -> str:
    """Id of one trial: a hash of the config, the throw's identity and the seed. A throw of a set is its set's id and
    its index (a drawn set's id hashes its config and seed, a file's its content), so an id never depends on the last
    bits of a computed float, which another BLAS kernel or CPU changes; a throw on its own (no set) is named by its
    release state as given."""
    if throw.set_id:
        which = [throw.set_id, str(throw.throw_id)]
    else:
        which = [*(repr(float(v)) for v in (*throw.position, *throw.velocity, *throw.spin)), str(throw.throw_id)]
    return hashlib.sha256("|".join([config_hash(config), *which, str(int(seed))]).encode()).hexdigest()[:16]


def row_header(config: ExperimentConfig, throw: Throw, seed: int) -> dict:
    """The columns every row starts with: its identity and the code that computed it."""
    return {"trial_id": trial_id(config, throw, seed), "seed": int(seed), "config_hash": config_hash(config),
            **row_identity(), "throw_set": throw.set_id, "throw_id": throw.throw_id, "variant": config.planner.variant,
            "estimator": config.estimator.kind, "ball_restitution": config.ball.restitution}
