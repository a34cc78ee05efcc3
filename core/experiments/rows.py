"""The result row of one trial, declared once: every column's dtype, unit and meaning.

`trial.run_trial` builds rows with exactly the TRIAL columns (a test holds it to that), an error row has the
IDENTITY columns and the outcome columns, and a sweep adds the SWEEP columns and one `cond.<section.field>`
column per swept field. Readers name columns from here (`TAU_RATIO_COLUMNS`), never by a prefix.

A results file carries each column's unit and meaning as Arrow field metadata (`field_metadata`), so that pandas,
pyarrow and DuckDB users (and `batbot schema`) see them without the README. Units: SI, angles of the arm in rad,
exit directions in deg (as the outcome's fair wedge is configured), "-" for a number without a unit or a label.
"""

from __future__ import annotations

N_ARM_JOINTS = 4
TAU_RATIO_COLUMNS = tuple(f"peak_tau_ratio_j{j + 1}" for j in range(N_ARM_JOINTS))
CONDITION_PREFIX = "cond."  # + the swept "section.field": the grid value of the row's condition

_REFUSAL_JOINT = ("the joint the refusal names: 1-4 = arm joint J1-J4, 5 = q5 (the hitting point's distance along the "
                  "bat), 0 = the J2/J3 motor pair (their coupled torque); -1 = no joint: no refusal, or a kind that "
                  "names none (not_confident, too_late, out_of_zone, no_trajectory)")
# What a refusal's amount measures, kind by kind (core/planning/refusal.py `Refusal.amount`, with the value and the
# limit each refusal is built with in core/planning/planner.py, generators.py and refusal.py), shared by both refusals
_REFUSAL_AMOUNT_UNIT = "s, m, rad, rad/s or N m (by the kind)"
_REFUSAL_AMOUNT = ("how far the need was beyond the limit it broke (>= 0), in the kind's unit: "
                   "too_late s (the time left to the hitting point short of the shortest allowed swing, "
                   "t_b - max_late_start); "
                   "out_of_zone m (the hitting point's |x| beyond the elbow's reach L_u |sin q2|; nan when the elbow "
                   "branch has no solution); "
                   "q5_range m (along the bat, past its usable length); "
                   "joint_range rad (past the joint's stop); "
                   "velocity rad/s (|joint velocity| over its limit x planner.limit_fraction: the plan's, a command "
                   "step's between two ticks, or the designed end velocity c_v's); "
                   "torque N m (|tau| over tau_max x planner.limit_fraction; joint 0: the J2/J3 motors' coupled torque "
                   "|tau2|/56.5 + |tau3|/33.63 over their maximum x the same, in motor N m); "
                   "no_trajectory s (how much longer than the swing time Ruckig's plan takes; nan when Ruckig found "
                   "none); "
                   "not_confident: always nan (the estimate's 1-sigma has no limit to exceed)")

IDENTITY: dict[str, tuple[str, str, str]] = {
    "trial_id": ("string", "-", "hash of the config hash, the throw's identity (throw_set and throw_id; a "
                                   "throw on its own: its release state) and the seed"),
    "seed": ("int64", "-", "the run's root seed: with throw_id, it seeds the trial's noise"),
    "config_hash": ("string", "-", "hash of the experiment config's canonical JSON"),
    "batbot_version": ("string", "-", "batbot's version"),
    "git_commit": ("string", "-", "commit of the source tree, +dirty when a code file differs"),
    "code_hash": ("string", "-", "SHA-256 of batbot.core's sources and data/robot (first 12 hex digits)"),
    "env_hash": ("string", "-", "hash of the computing environment: CPU, BLAS kernels, libc, Python, numeric "
                                "libraries (the run's metadata lists each)"),
    "throw_set": ("string", "-", "the throw set's id: g + hash of its config and seed (drawn), f + hash of its "
                                 "content (a file); '' for a throw on its own"),
    "throw_id": ("int64", "-", "the throw's id in its set (the throws table's throw_id)"),
    "variant": ("string", "-", "trajectory generator: quintic, septic, ruckig"),
    "estimator": ("string", "-", "ball-path estimator: rls, kalman"),
    "ball_restitution": ("float64", "-", "configured bat-ball coefficient of restitution (ball.restitution)"),
}

OUTCOME: dict[str, tuple[str, str, str]] = {
    "outcome": ("string", "-", "typed outcome: batted, foul, graze, parked_bat, off_window, off_bat, unreachable, "
                "miss, no_swing, error"),
    "hit": ("bool", "-", "outcome is batted"),
    "contact": ("bool", "-", "the bat touched the ball"),
    "swung": ("bool", "-", "the planner started a swing"),
    "error": ("string", "-", "why the trial failed ('' when it did not)"),
    "error_kind": ("string", "-", "'' (no error); physics: the simulated physics failed, the same on every run, kept; "
                                  "transient: a lost worker or another failure, recomputed by the next run"),
}

MEASURED: dict[str, tuple[str, str, str]] = {
    "refusal_kind": ("string", "-", "why the planner never swung: the kind of its last refused swing-start attempt "
                                    "(not_confident, too_late, out_of_zone, q5_range, joint_range, velocity, torque, "
                                    "no_trajectory); '' when it swung"),
    "refusal_joint": ("int64", "-", _REFUSAL_JOINT),
    "refusal_amount": ("float64", _REFUSAL_AMOUNT_UNIT, f"the no-swing reason's excess: {_REFUSAL_AMOUNT}; nan when "
                                                        "the planner swung"),
    "refused_attempts": ("int64", "-", "swing-start attempts the planner refused (each retried on a later tick while "
                                       "there was time), before it swung or its window closed"),
    "cross_in_zone": ("boolean", "-", "the strike zone's test passes on the throw's true hitting point: its true "
                                      "crossing of the hitting plane, aimed at as the planner aims (planner.aim "
                                      "contact: the ball's true centre at the contact instant) (a swing planned to it "
                                      "exactly t_b ahead would start); null: crossing unknown"),
    "cross_refusal_kind": ("string", "-", "why the strike zone's test refuses the throw's true crossing point (one of "
                                          "the refusal kinds, as refusal_kind); '' when it is in the zone or unknown"),
    "cross_refusal_joint": ("int64", "-", _REFUSAL_JOINT),
    "cross_refusal_amount": ("float64", _REFUSAL_AMOUNT_UNIT, f"the true crossing's refusal excess: {_REFUSAL_AMOUNT}; "
                                                              "nan when it is in the zone or unknown"),
    "first_seen_t": ("float64", "s", "first stereo measurement of the ball, from release (nan: never seen)"),
    "swing_start_t": ("float64", "s", "swing start, from release (nan: no swing)"),
    "swing_start_delay": ("float64", "s", "swing start after the first measurement"),
    "swing_time": ("float64", "s", "planned swing duration, start to planned impact: t_b, shorter for a late start"),
    "contact_t": ("float64", "s", "first bat-ball contact, from release (nan: none)"),
    "timing_error": ("float64", "s", "first contact time - planned impact time (> 0: late)"),
    "contact_q5": ("float64", "m", "where on the bat the ball touched: q5, along the bat's axis from the DH frame-4 "
                                   "origin"),
    "planned_q5": ("float64", "m", "where on the bat the plan put the ball: the q5 of its last hitting posture"),
    "contacts": ("int64", "-", "bat-ball contact episodes in the trial"),
    "min_bat_ball_gap": ("float64", "m", "closest bat-ball surface distance while the ball was near the arm (< 0: "
                                         "overlap at contact; nan: never near)"),
    "bat_speed_at_contact": ("float64", "m/s", "bat speed at the contact point just before contact"),
    "bat_normal_speed": ("float64", "m/s", "bat speed along the contact normal, into the ball"),
    "normal_impulse": ("float64", "N s", "normal impulse of the first contact episode (normal force x step, summed)"),
    "contact_cor": ("float64", "-", "restitution measured at the contact, Newton's (and Bullet's): -(separating "
                                    "speed)/(approach speed) along the normal, the bat's velocity at the contact point "
                                    "after contact in the separating speed"),
    "contact_cor_bat_before": ("float64", "-", "the same with the bat's velocity before contact in the separating "
                                               "speed too: -(v_ball_after - v_bat_before).n / ((v_ball_before - "
                                               "v_bat_before).n); lower by the bat's loss of normal speed (the arm's "
                                               "recoil)"),
    "bat_speed_at_impact": ("float64", "m/s", "speed of the planned contact point of the bat at the planned impact"),
    "peak_bat_speed": ("float64", "m/s", "peak speed of the planned contact point of the bat in the swing"),
    "exit_speed": ("float64", "m/s", "ball speed just after the first contact"),
    "exit_vx": ("float64", "m/s", "ball velocity x (world, toward the pitcher) just after the first contact"),
    "exit_vy": ("float64", "m/s", "ball velocity y (world) just after the first contact"),
    "exit_vz": ("float64", "m/s", "ball velocity z (world, up) just after the first contact"),
    "exit_azimuth": ("float64", "deg", "exit direction about z: atan2(exit_vy, exit_vx) in degrees, 0 = straight "
                                       "back toward the pitcher (+x)"),
    "exit_elevation": ("float64", "deg", "exit direction above the horizontal: atan2(exit_vz, hypot(exit_vx, "
                                         "exit_vy)) in degrees"),
    "hit_point_moved": ("float64", "m", "distance from the swing start's estimated hitting point r_b(0) to the last "
                                        "re-plan's (nan: no swing)"),
    **{c: ("float64", "-", f"peak |tau|/tau_max of joint {c[-1]} over the trial (applied torque)")
       for c in TAU_RATIO_COLUMNS},
    "true_shift": ("float64", "m", "truth: how far the throw's true hitting point moves during the swing: the true "
                                   "crossing of the hitting plane against the one predicted from the true state at "
                                   "the nominal swing start (crossing time - t_b) by gravity and drag alone (no spin, "
                                   "no late break; core/throws/aiming.py); nan when the throw does not say"),
    "clamps": ("int64", "-", "hitting points the planner clamped (start_policy commit): a point with no plan within "
                             "the limits moved along the line toward the nominal point (at the start) or toward the "
                             "last reachable target (during the swing) to the farthest that has one"),
    "clamp_distance": ("float64", "m", "how far the last clamp moved its point (0: none; nan: no swing)"),
    "target_unreachable": ("bool", "-", "the swing ended toward a point it could not reach: the newest estimate's "
                                        "hitting point had no plan within the limits (its target clamped, or kept)"),
    "peak_tau_rate": ("float64", "N m/s", "peak over the joints of |dtau/dt| of the applied torque (tick to tick) "
                                          "before contact"),
    "rms_jerk_qd": ("float64", "rad/s^3", "RMS over the swing's ticks of the commanded q_d's jerk (norm over the 4 "
                                          "joints)"),
    "torque_rate_jump_start": ("float64", "N m/s", "max over the joints of |tau(k+1) - 2 tau(k) + tau(k-1)|/dt of the "
                                                   "torque the command asks for, across swing start (nan: no swing)"),
    "torque_rate_jump_impact": ("float64", "N m/s", "the same across the planned impact"),
    "rms_tracking_error": ("float64", "rad", "RMS over the swing's ticks of q_d - q (norm over the 4 joints)"),
    "limit_violations": ("int64", "-", "limit violations (position, velocity, torque, J2/J3 motors, command step) "
                                       "the dynamics checks found on the plans in force: every swing tick's, the "
                                       "impact's and the follow-through's (refused swing starts not counted)"),
    "max_lateness": ("float64", "s", "ruckig: the largest lateness (how long after the planned impact a plan would "
                                     "end) of every Ruckig plan computed: the swing-start attempts' and every HT "
                                     "re-plan's, taken or not (one more than 1 ms late is not taken); 0 for quintic "
                                     "and septic, and when none was computed"),
    "kept_targets": ("int64", "-", "swing ticks whose new hitting-point estimate was not followed (the previous "
                                   "target kept): it had no hand posture (beyond the reach, q5's or a joint's range), "
                                   "or Ruckig found no re-plan or only one ending more than 1 ms late"),
    "bound_scale": ("float64", "-", "factor on the acceleration and jerk limits the first swing plan was made with: "
                                    "ruckig's lowest on-time scale (planner.ruckig_bounds lowest) or its step of the "
                                    "full bounds that passed the checks (full); 1 for quintic and septic; nan: no "
                                    "swing"),
    "sim_time": ("float64", "s", "simulated time of the trial, from release"),
}

SWEEP: dict[str, tuple[str, str, str]] = {
    "sweep": ("string", "-", "the sweep spec's name"),
    "condition": ("string", "-", "the grid point's label: field=value of the fields that vary across the grid but "
                                 "planner.variant ('all' when none does)"),
    "speed": ("float64", "m/s", "release speed |v| of the throw"),
    "spin": ("float64", "rad/s", "spin rate |omega| of the throw at release"),
}

# The units of the config fields a sweep may put on its grid (a `cond.<section.field>` column's unit), from the
# config sections' own declarations (core/*/config.py and the like); every shipped sweep's grid field is listed (a
# test holds data/sweeps to it), and a field not listed gets "-" with its description saying so.
CONDITION_UNITS: dict[str, str] = {
    "planner.variant": "-", "planner.ruckig_bounds": "-", "planner.bat_speed": "m/s", "planner.hit_time": "s",
    "planner.max_late_start": "s", "planner.limit_fraction": "-", "estimator.kind": "-", "ball.restitution": "-",
    "vision.frame_drop_probability": "-", "vision.frame_drop_mean_burst": "frames",
    "vision.outlier_probability": "-", "planner.mode": "-", "planner.start_policy": "-", "planner.replan_period": "s",
    "planner.aim": "-", "vision.frame_rate_hz": "Hz", "vision.latency_ms": "ms", "estimator.model_error": "-",
    "estimator.arrival_delay": "s",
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


GROUPS: dict[str, dict[str, tuple[str, str, str]]] = {"identity": IDENTITY, "outcome": OUTCOME, "measured": MEASURED,
                                                      "sweep": SWEEP}
CONDITION_DTYPE = "as its grid values"  # a cond.* column's dtype is its values' (string, float64, int64 or bool)
UNIT_KEY, DESCRIPTION_KEY = b"unit", b"description"  # the keys of a results column's Arrow field metadata


def condition_spec(field: str) -> tuple[str, str, str]:
    """(dtype, unit, meaning) of the `cond.<field>` column a sweep adds for the config field `field` on its grid."""
    unit = CONDITION_UNITS.get(field)
    meaning = f"the grid value of the swept config field {field} in the row's condition (the sweep spec's [grid])"
    if unit is None:  # (not "-" silently: the field may well have a unit, only the row schema does not know it)
        meaning += "; its unit is not declared in the row schema: see the config field"
    return CONDITION_DTYPE, unit or "-", meaning


def column_spec(column: str) -> tuple[str, str, str] | None:
    """(dtype, unit, meaning) of a results column: ROW_SCHEMA's, or a `cond.*` column's (`condition_spec`); None for
    a column the row schema does not declare."""
    if column in ROW_SCHEMA:
        return ROW_SCHEMA[column]
    if column.startswith(CONDITION_PREFIX):
        return condition_spec(column[len(CONDITION_PREFIX):])
    return None


def undeclared_columns(columns) -> list[str]:
    """The columns among `columns` the row schema does not declare (`column_spec` None), in their order."""
    return [c for c in columns if column_spec(c) is None]


def field_metadata(column: str) -> dict[bytes, bytes]:
    """A results column's Arrow field metadata, {b"unit": ..., b"description": ...} (UTF-8), from `column_spec`;
    KeyError for a column the row schema does not declare."""
    spec = column_spec(column)
    if spec is None:
        raise KeyError(f"column {column!r} is not declared in core/experiments/rows.py")
    return {UNIT_KEY: spec[1].encode(), DESCRIPTION_KEY: spec[2].encode()}


# the JSON values a trial file may hold in a column of each dtype (NaN is a float; a missing figure may be null)
_JSON_TYPES: dict[str, tuple[type, ...]] = {"string": (str,), "int64": (int,), "float64": (float, int, type(None)),
                                            "bool": (bool,), "boolean": (bool, type(None))}


def row_problem(row: dict, sweep: bool = True) -> str | None:
    """Why `row` (a trial file's JSON) is not a valid result row, or None: each column of a trial row (an error row's
    fewer; a sweep's own too, with `sweep`) present with a value of its declared dtype, and a known outcome."""
    from .outcome import ErrorKind, Outcome

    error = row.get("outcome") == Outcome.ERROR
    columns = [*(ERROR_COLUMNS if error else TRIAL_COLUMNS), *(SWEEP if sweep else ())]
    for column in columns:
        if column not in row:
            return f"column {column} is missing"
        value, dtype = row[column], ROW_SCHEMA[column][0]
        if not isinstance(value, _JSON_TYPES[dtype]) or (isinstance(value, bool) and dtype in ("int64", "float64")):
            return f"column {column} holds {value!r}, not a {dtype} value"
    if row["outcome"] not in set(Outcome):
        return f"column outcome holds {row['outcome']!r}, not one of {', '.join(Outcome)}"
    if row["error_kind"] not in {"", *ErrorKind}:
        return f"column error_kind holds {row['error_kind']!r}, not '' or one of {', '.join(ErrorKind)}"
    return None

