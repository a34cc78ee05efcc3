"""The result row of one trial, declared once: every column's dtype, unit and meaning.

`trial.run_trial` builds rows with exactly the TRIAL columns (a test holds it to that), an error row has the
IDENTITY columns and the outcome columns, and a sweep adds the SWEEP columns and one `cond.<section.field>`
column per swept field. Readers name columns from here (`TAU_RATIO_COLUMNS`), never by a prefix.
"""

from __future__ import annotations

N_ARM_JOINTS = 4
TAU_RATIO_COLUMNS = tuple(f"peak_tau_ratio_j{j + 1}" for j in range(N_ARM_JOINTS))
CONDITION_PREFIX = "cond."  # + the swept "section.field": the grid value of the row's condition

_REFUSAL_JOINT = "1-4 arm joint, 5 = q5, 0 = the J2/J3 motors, -1 = none"

IDENTITY: dict[str, tuple[str, str, str]] = {
    "trial_id": ("string", "-", "hash of the config, the throw's release state and the seed"),
    "seed": ("int64", "-", "root seed of the trial's noise (with the throw id)"),
    "config_hash": ("string", "-", "hash of the experiment config's canonical JSON"),
    "batbot_version": ("string", "-", "batbot's version"),
    "git_commit": ("string", "-", "commit of the source tree, +dirty when a code file differs"),
    "code_hash": ("string", "-", "SHA-256 of batbot.core's sources and data/robot (first 12 hex digits)"),
    "throw_id": ("int64", "-", "the throw's id in its set"),
    "variant": ("string", "-", "trajectory generator: quintic, septic, ruckig"),
    "estimator": ("string", "-", "ball-path estimator: rls, kalman"),
    "ball_restitution": ("float64", "-", "configured bat-ball restitution"),
}

OUTCOME: dict[str, tuple[str, str, str]] = {
    "outcome": ("string", "-", "typed outcome: batted, foul, graze, parked_bat, off_window, miss, no_swing, error"),
    "hit": ("bool", "-", "outcome is batted"),
    "contact": ("bool", "-", "the bat touched the ball"),
    "swung": ("bool", "-", "the planner started a swing"),
    "error": ("string", "-", "why the trial failed ('' when it did not)"),
}

MEASURED: dict[str, tuple[str, str, str]] = {
    "refusal_kind": ("string", "-", "the planner's last refusal ('' for none)"),
    "refusal_joint": ("int64", "-", _REFUSAL_JOINT),
    "refusal_amount": ("float64", "kind's unit", "how far beyond the limit"),
    "refused_attempts": ("int64", "-", "swing starts refused before the swing (or the end)"),
    "cross_in_zone": ("boolean", "-", "the throw's true crossing is in the strike zone (null: unknown)"),
    "cross_refusal_kind": ("string", "-", "why the true crossing is outside the zone ('' in it)"),
    "cross_refusal_joint": ("int64", "-", _REFUSAL_JOINT),
    "cross_refusal_amount": ("float64", "kind's unit", "how far beyond the limit"),
    "first_seen_t": ("float64", "s", "first stereo measurement, from release"),
    "swing_start_t": ("float64", "s", "swing start, from release"),
    "swing_start_delay": ("float64", "s", "swing start after the first measurement"),
    "swing_time": ("float64", "s", "planned swing duration t_b"),
    "contact_t": ("float64", "s", "first bat-ball contact, from release"),
    "timing_error": ("float64", "s", "contact time - planned impact time"),
    "contact_q5": ("float64", "m", "where on the bat the ball touched"),
    "planned_q5": ("float64", "m", "where on the bat the plan put it"),
    "contacts": ("int64", "-", "contact episodes in the trial"),
    "min_bat_ball_gap": ("float64", "m", "closest bat-ball distance (nan: never near)"),
    "bat_speed_at_contact": ("float64", "m/s", "bat speed at the contact point just before contact"),
    "bat_normal_speed": ("float64", "m/s", "bat speed along the contact normal, into the ball"),
    "normal_impulse": ("float64", "N s", "normal impulse of the first contact episode"),
    "contact_cor": ("float64", "-", "restitution measured at the contact"),
    "bat_speed_at_impact": ("float64", "m/s", "bat speed at the planned impact"),
    "peak_bat_speed": ("float64", "m/s", "peak bat speed in the swing"),
    "exit_speed": ("float64", "m/s", "ball speed after the contact"),
    "exit_vx": ("float64", "m/s", "ball velocity x after the contact"),
    "exit_vy": ("float64", "m/s", "ball velocity y after the contact"),
    "exit_vz": ("float64", "m/s", "ball velocity z after the contact"),
    "exit_azimuth": ("float64", "rad", "exit direction about z from +x"),
    "exit_elevation": ("float64", "rad", "exit direction above the horizontal"),
    "hit_point_moved": ("float64", "m", "hitting point, last estimate against the first"),
    **{c: ("float64", "-", f"peak |tau|/tau_max of joint {c[-1]}") for c in TAU_RATIO_COLUMNS},
    "peak_tau_rate": ("float64", "N m/s", "peak |dtau/dt| of the applied torque before contact"),
    "rms_jerk_qd": ("float64", "rad/s^3", "RMS jerk of the commanded q_d over the swing"),
    "torque_rate_jump_start": ("float64", "N m/s", "|tau(k+1) - 2 tau(k) + tau(k-1)|/dt of the command at swing start"),
    "torque_rate_jump_impact": ("float64", "N m/s", "the same at the planned impact"),
    "rms_tracking_error": ("float64", "rad", "RMS of q_d - q over the swing"),
    "limit_violations": ("int64", "-", "dynamics-check violations of the plans taken"),
    "max_lateness": ("float64", "s", "latest of every Ruckig plan computed"),
    "kept_targets": ("int64", "-", "HT re-plans not taken"),
    "bound_scale": ("float64", "-", "Ruckig's acceleration/jerk scale of the first plan (nan: polynomial)"),
    "sim_time": ("float64", "s", "simulated time of the trial"),
}

SWEEP: dict[str, tuple[str, str, str]] = {
    "sweep": ("string", "-", "the sweep spec's name"),
    "condition": ("string", "-", "the grid point's label"),
    "speed": ("float64", "m/s", "release speed of the throw"),
    "spin": ("float64", "rad/s", "spin magnitude of the throw"),
}

TRIAL_COLUMNS = (*IDENTITY, *OUTCOME, *MEASURED)
ERROR_COLUMNS = (*IDENTITY, *OUTCOME)
ROW_SCHEMA: dict[str, tuple[str, str, str]] = {**IDENTITY, **OUTCOME, **MEASURED, **SWEEP}


def condition_column(field: str) -> str:
    """The row column of a swept "section.field"."""
    return CONDITION_PREFIX + field


def condition_columns(columns) -> list[str]:
    """The `cond.*` columns among `columns`, in their order."""
    return [c for c in columns if c.startswith(CONDITION_PREFIX)]


def units() -> dict[str, str]:
    """Column -> unit, for a results file's metadata."""
    return {c: spec[1] for c, spec in ROW_SCHEMA.items()}
