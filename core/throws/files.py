"""Throw files: the table's schema (every column with dtype, unit and meaning), Parquet and CSV written atomically
with deterministic bytes, and read back validated cell by cell (one line naming the file, the row, the column).
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..atomic import write_atomic
from ..errors import InputError
from .throw_config import MIN_RELEASE_X

SUFFIXES = (".parquet", ".csv")

# ----------------------------------------------------------------------------------------------- schema

_POS = "world (shoulder) frame"
SCHEMA: dict[str, tuple[str, str, str]] = {
    "throw_id": ("int64", "-", "index i of the throw in its set (child i of the root SeedSequence)"),
    "seed": ("int64", "-", "root seed of the numpy.random.SeedSequence the set was drawn from"),
    "release_x": ("float64", "m", f"release position x, {_POS}"),
    "release_y": ("float64", "m", f"release position y, {_POS}"),
    "release_z": ("float64", "m", f"release position z, {_POS} (floor at -1.10)"),
    "release_vx": ("float64", "m/s", "release velocity x (negative: toward the robot)"),
    "release_vy": ("float64", "m/s", "release velocity y"),
    "release_vz": ("float64", "m/s", "release velocity z"),
    "speed": ("float64", "m/s", "release speed |v|"),
    "spin_x": ("float64", "rad/s", "ball spin x, world frame, constant over the flight"),
    "spin_y": ("float64", "rad/s", "ball spin y (+y: backspin for a ball flying along -x)"),
    "spin_z": ("float64", "rad/s", "ball spin z (sidespin)"),
    "target_y": ("float64", "m", "aim point y on the hitting plane, before the direction scatter"),
    "target_z": ("float64", "m", "aim point z on the hitting plane, before the direction scatter"),
    "cross_t": ("float64", "s", "truth: time from release to the hitting plane"),
    "cross_x": ("float64", "m", "the hitting plane x = hit_plane_x the crossing refers to"),
    "cross_y": ("float64", "m", "truth: crossing point y on the hitting plane"),
    "cross_z": ("float64", "m", "truth: crossing point z on the hitting plane"),
    "cross_vx": ("float64", "m/s", "truth: ball velocity x at the crossing"),
    "cross_vy": ("float64", "m/s", "truth: ball velocity y at the crossing"),
    "cross_vz": ("float64", "m/s", "truth: ball velocity z at the crossing"),
    "family": ("object", "-", "kind of throw: human, magnus (high spin) or late_break (distributions.py)"),
    "break_direction": ("object", "-", "named direction of a late break: vertical, along_bat, across_bat; none"),
    "break_ax": ("float64", "m/s^2", "late break: extra constant acceleration x, world frame (0: none)"),
    "break_ay": ("float64", "m/s^2", "late break: extra constant acceleration y (0: none)"),
    "break_az": ("float64", "m/s^2", "late break: extra constant acceleration z (0: none)"),
    "break_onset": ("float64", "s", "late break: time from release it switches on (inf: never)"),
    "shift_y": ("float64", "m", "truth: crossing y less the one predicted from the true state at the nominal swing "
                "start (crossing time - swing_time) by gravity and drag alone"),
    "shift_z": ("float64", "m", "truth: crossing z less the predicted one (see shift_y)"),
    "true_shift": ("float64", "m", "truth: shift of the hitting point during the swing, |(shift_y, shift_z)|"),
    "ball_mass": ("float64", "kg", "BallConfig.mass used for the truth"),
    "ball_radius": ("float64", "m", "BallConfig.radius used for the truth"),
    "drag_coefficient": ("float64", "-", "BallConfig.drag_coefficient used for the truth"),
    "lift_slope": ("float64", "-", "BallConfig.lift_slope (C_L per unit spin ratio) used for the truth"),
    "lift_max": ("float64", "-", "BallConfig.lift_max used for the truth"),
    "air_density": ("float64", "kg/m^3", "BallConfig.air_density used for the truth"),
    "drag": ("bool", "-", "BallConfig.drag: quadratic drag on"),
    "magnus": ("bool", "-", "BallConfig.magnus: Magnus lift on"),
}
REQUIRED = ("throw_id", "release_x", "release_y", "release_z", "release_vx", "release_vy", "release_vz",
            "spin_x", "spin_y", "spin_z")
# optional columns that go together: all present or all absent
GROUPS = {
    "target": ("target_y", "target_z"),
    "crossing": ("cross_t", "cross_x", "cross_y", "cross_z", "cross_vx", "cross_vy", "cross_vz"),
    "ball": ("ball_mass", "ball_radius", "drag_coefficient", "lift_slope", "lift_max", "air_density", "drag",
             "magnus"),
    "break": ("break_ax", "break_ay", "break_az", "break_onset"),  # absent: no late break
    "shift": ("shift_y", "shift_z", "true_shift"),  # absent: unknown (with_crossings computes them)
}
# the allowed values of the text columns (each optional: absent, a throw's family is unknown)
CHOICES = {"family": ("human", "magnus", "late_break"),
           "break_direction": ("none", "vertical", "along_bat", "across_bat")}
INFINITE_OK = ("break_onset",)  # +inf allowed: a break that never switches on
BALL_FIELDS = {"ball_mass": "mass", "ball_radius": "radius", "drag_coefficient": "drag_coefficient",
                "lift_slope": "lift_slope", "lift_max": "lift_max", "air_density": "air_density", "drag": "drag",
                "magnus": "magnus"}


@dataclass(frozen=True)
class _Rule:
    """Allowed values of a numeric column: lo..hi, each end open or closed, with a note on failure."""

    lo: float
    hi: float
    lo_open: bool = False
    hi_open: bool = False
    note: str = ""

    def bad(self, x: np.ndarray) -> np.ndarray:
        low = x <= self.lo if self.lo_open else x < self.lo
        high = x >= self.hi if self.hi_open else x > self.hi
        return low | high

    def describe(self, unit: str) -> str:
        """'0.5-60 m/s', '-20 to 20 m', with '(above 0.4)' for open ends."""
        lo, hi, unit = f"{self.lo:g}", f"{self.hi:g}", "" if unit == "-" else f" {unit}"
        span = f"{lo} to {hi}" if self.lo < 0 else f"{lo}-{hi}"
        ends = [f"above {lo}" for _ in range(self.lo_open)] + [f"below {hi}" for _ in range(self.hi_open)]
        return f"{span}{unit}" + (f" ({', '.join(ends)})" if ends else "")


_SPAN = _Rule(-20.0, 20.0)
_VEL = _Rule(-60.0, 60.0)
RULES: dict[str, _Rule] = {
    "throw_id": _Rule(0, 1e15), "seed": _Rule(0, 2**63 - 1),
    "release_x": _Rule(MIN_RELEASE_X, 20.0, lo_open=True,
                       note="; the release point must lie in front of the hitting plane"),
    "release_y": _SPAN, "release_z": _SPAN,
    "release_vx": _Rule(-60.0, 0.0, hi_open=True, note="; the ball must fly toward the robot (-x)"),
    "release_vy": _VEL, "release_vz": _VEL, "speed": _Rule(0.5, 60.0),
    "spin_x": _Rule(-1000.0, 1000.0), "spin_y": _Rule(-1000.0, 1000.0), "spin_z": _Rule(-1000.0, 1000.0),
    "target_y": _SPAN, "target_z": _SPAN,
    "cross_t": _Rule(0.0, 60.0, lo_open=True), "cross_x": _Rule(-2.0, 2.0), "cross_y": _SPAN, "cross_z": _SPAN,
    "cross_vx": _Rule(-100.0, 100.0), "cross_vy": _Rule(-100.0, 100.0), "cross_vz": _Rule(-100.0, 100.0),
    "break_ax": _Rule(-1000.0, 1000.0), "break_ay": _Rule(-1000.0, 1000.0), "break_az": _Rule(-1000.0, 1000.0),
    "break_onset": _Rule(0.0, 60.0, note=", or inf for none"), "shift_y": _SPAN, "shift_z": _SPAN,
    "true_shift": _Rule(0.0, 40.0),
    # the bounds of BallConfig
    "ball_mass": _Rule(1e-4, 1.0, lo_open=True), "ball_radius": _Rule(0.005, 0.2, lo_open=True),
    "drag_coefficient": _Rule(0.0, 2.0), "lift_slope": _Rule(0.0, 3.0), "lift_max": _Rule(0.0, 1.0),
    "air_density": _Rule(0.0, 2.0),
}


# ----------------------------------------------------------------------------------------------- files


def check_suffix(path: str | Path, field: str = "path") -> str:
    """'.parquet' or '.csv' (the path's suffix, lower case); InputError naming `field` otherwise."""
    suffix = Path(path).suffix.lower()
    if suffix not in SUFFIXES:
        raise InputError(field, f"{str(path)!r} must end in .parquet or .csv")
    return suffix


def _versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for pkg in ("batbot", "numpy", "scipy", "pandas", "pyarrow"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:  # pragma: no cover - a source tree that is not installed
            out[pkg] = "unknown"
    return out


def _parquet_bytes_to(df: pd.DataFrame, handle) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(df, preserve_index=False)
    meta = dict(table.schema.metadata or {})
    meta[b"batbot.units"] = json.dumps({c: SCHEMA[c][1] for c in df.columns}).encode()
    meta[b"batbot.schema"] = json.dumps({c: list(SCHEMA[c]) for c in df.columns}).encode()
    meta[b"batbot.versions"] = json.dumps(_versions(), sort_keys=True).encode()
    if df.attrs:
        meta[b"batbot.attrs"] = json.dumps(df.attrs, sort_keys=True, default=str).encode()
    pq.write_table(table.replace_schema_metadata(meta), handle, compression="snappy")


def write_throws(df: pd.DataFrame, path: str | Path) -> Path:
    """Write a throws frame as Parquet or CSV (by suffix) atomically: a temp file in the same folder,
    then os.replace. Columns in SCHEMA order; Parquet metadata carries the units, the schema, the
    package versions and the frame's attrs (configs, seed). Same frame -> same bytes."""
    path = Path(path)
    suffix = check_suffix(path)
    unknown = [c for c in df.columns if c not in SCHEMA]
    if unknown:
        raise InputError("columns", f"{unknown} are not throws columns; allowed: {', '.join(SCHEMA)}")
    df = df[[c for c in SCHEMA if c in df.columns]]

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as handle:
            if suffix == ".parquet":
                _parquet_bytes_to(df, handle)
            else:
                handle.write(df.to_csv(index=False, lineterminator="\n").encode())
            handle.flush()
            os.fsync(handle.fileno())

    return write_atomic(path, write)


def _load(path: Path, suffix: str) -> tuple[pd.DataFrame, dict]:
    """The raw frame and, for Parquet written by write_throws, its attrs (configs, seed)."""
    try:
        if suffix == ".parquet":
            import pyarrow.parquet as pq

            table = pq.read_table(path)
            meta = table.schema.metadata or {}
            attrs = json.loads(meta[b"batbot.attrs"]) if b"batbot.attrs" in meta else {}
            return table.to_pandas(), attrs if isinstance(attrs, dict) else {}
        return pd.read_csv(path), {}
    except FileNotFoundError:
        raise InputError(str(path), "file does not exist") from None
    except (OSError, ValueError, UnicodeDecodeError, pd.errors.ParserError) as exc:
        kind = "Parquet" if suffix == ".parquet" else "CSV"
        text = " ".join(str(exc).split())[:200] or type(exc).__name__
        raise InputError(str(path), f"not a readable {kind} file ({text})") from None


def _check_columns(name: str, df: pd.DataFrame) -> None:
    unknown = [c for c in df.columns if c not in SCHEMA]
    if unknown:
        raise InputError(f"{name}: column {unknown[0]}", f"is not a throws column; allowed: {', '.join(SCHEMA)}")
    for col in REQUIRED:
        if col not in df.columns:
            raise InputError(f"{name}: column {col}", f"is missing; required: {', '.join(REQUIRED)}")
    for group, cols in GROUPS.items():
        present = [c for c in cols if c in df.columns]
        missing = [c for c in cols if c not in df.columns]
        if present and missing:
            raise InputError(f"{name}: column {missing[0]}",
                             f"is missing; the {group} columns {', '.join(cols)} go all together or not at all")
    if df.empty:
        raise InputError(name, "holds no throws (no data rows)")


def _show(value) -> str:
    if isinstance(value, str | bool | np.bool_):
        return repr(value if isinstance(value, str) else bool(value))
    if isinstance(value, int | np.integer) and not isinstance(value, bool | np.bool_):
        return str(int(value))
    try:
        return repr(float(value))
    except (TypeError, ValueError):
        return repr(value)


def _bool_column(raw: pd.Series) -> tuple[pd.Series, np.ndarray]:
    """(values as bool, mask of cells that are not booleans)."""
    if pd.api.types.is_bool_dtype(raw):
        return raw.astype(bool), np.zeros(len(raw), bool)
    text = raw.astype(str).str.strip().str.lower()
    truth = text.isin(["true", "1", "1.0"]).to_numpy()
    bad = ~(truth | text.isin(["false", "0", "0.0"]).to_numpy()) | raw.isna().to_numpy()
    return pd.Series(truth, index=raw.index), bad


def _boolean_cells(raw: pd.Series) -> np.ndarray:
    """Mask of the booleans in a column (all of a bool column; the bool cells of a mixed one): no numbers, though
    pandas would read them as 0.0 and 1.0 (CSV text true/false among numbers stays text, also no number)."""
    if pd.api.types.is_bool_dtype(raw):
        return np.ones(len(raw), bool)
    if raw.dtype == object:
        return raw.map(lambda v: isinstance(v, bool | np.bool_)).to_numpy(bool)
    return np.zeros(len(raw), bool)


def _numeric_problem(col: str, raw: pd.Series) -> tuple[int, str, pd.Series | None]:
    """(first bad row index or len, message for it, numeric values) of a numeric column."""
    unit = SCHEMA[col][1]
    unit_s, unit_p = ("", "") if unit == "-" else (f" {unit}", f" (in {unit})")
    num = raw if pd.api.types.is_numeric_dtype(raw) and not pd.api.types.is_bool_dtype(raw) else \
        pd.to_numeric(raw.astype(object), errors="coerce")
    x = num.to_numpy(dtype=float, na_value=np.nan)
    empty = raw.isna().to_numpy()
    boolean = _boolean_cells(raw) & ~empty
    not_number = (np.isnan(x) & ~empty) | boolean
    non_finite = ~np.isfinite(x) & ~empty & ~not_number
    if col in INFINITE_OK:
        non_finite &= x != np.inf
    integral = SCHEMA[col][0] == "int64"
    not_int = np.zeros(len(x), bool)
    if integral:
        with np.errstate(invalid="ignore"):
            not_int = np.isfinite(x) & (x != np.round(x))
    rule = RULES[col]
    with np.errstate(invalid="ignore"):
        out_of_range = np.isfinite(x) & rule.bad(x)
    bad = empty | not_number | non_finite | not_int | out_of_range
    if not bad.any():
        return len(x), "", num
    i = int(np.argmax(bad))
    value = raw.iloc[i]
    if empty[i]:
        msg = f"the cell is empty or NaN; a finite number{unit_p} is needed"
    elif not_number[i]:
        msg = f"{_show(value)} is {'a boolean, ' if boolean[i] else ''}not a number{unit_p}"
    elif non_finite[i]:
        msg = f"{_show(value)} is not a finite number{unit_p}"
    elif not_int[i]:
        msg = f"{_show(value)} is not a whole number"
    else:
        msg = f"{_show(value)}{unit_s} is outside {rule.describe(unit)}{rule.note}"
    return i, msg, num


def _check_cells(name: str, df: pd.DataFrame) -> pd.DataFrame:
    """Every cell's type, finiteness and range; the first bad cell (by row, then column) raises."""
    first: tuple[int, int, str, str] | None = None
    clean = {}
    for order, col in enumerate(df.columns):
        if SCHEMA[col][0] == "bool":
            values, bad = _bool_column(df[col])
            i = int(np.argmax(bad)) if bad.any() else len(df)
            msg = f"{_show(df[col].iloc[i])} is not a boolean (true or false)" if i < len(df) else ""
        elif col in CHOICES:
            values, allowed = df[col], CHOICES[col]
            bad = ~values.map(lambda v, allowed=allowed: isinstance(v, str) and v in allowed).to_numpy(bool)
            i = int(np.argmax(bad)) if bad.any() else len(df)
            msg = (f"{_show(values.iloc[i])} is not one of {', '.join(CHOICES[col])}" if i < len(df) else "")
        else:
            i, msg, values = _numeric_problem(col, df[col])
        if i < len(df) and (first is None or (i, order) < first[:2]):
            first = (i, order, col, msg)
        clean[col] = values
    if first is not None:
        raise InputError(f"{name}: row {first[0] + 1}, column {first[2]}", first[3])
    return pd.DataFrame(clean)


def _check_relations(name: str, df: pd.DataFrame) -> None:
    """Cross-column rules: speed = |release velocity|, the plane ahead of the release, unique throw ids."""
    v = np.linalg.norm(df[["release_vx", "release_vy", "release_vz"]].to_numpy(float), axis=1)
    if "speed" in df:
        speed = df["speed"].to_numpy(float)
        off = np.abs(speed - v) > 1e-6 * np.maximum(1.0, speed)
        if off.any():
            i = int(np.argmax(off))
            raise InputError(f"{name}: row {i + 1}, column speed",
                             f"{_show(speed[i])} m/s differs from |release velocity| = {_show(v[i])} m/s")
    else:
        bad = (v < RULES["speed"].lo) | (v > RULES["speed"].hi)
        if bad.any():
            i = int(np.argmax(bad))
            raise InputError(f"{name}: row {i + 1}, column release_vx",
                             f"|release velocity| = {_show(v[i])} m/s is outside 0.5-60 m/s")
    if "cross_x" in df:
        behind = (df["release_x"] <= df["cross_x"]).to_numpy()
        if behind.any():
            i = int(np.argmax(behind))
            raise InputError(f"{name}: row {i + 1}, column cross_x", f"{_show(df['cross_x'].iloc[i])} m must be "
                             f"below release_x = {_show(df['release_x'].iloc[i])} m (the plane lies ahead of the ball)")
    if "true_shift" in df:
        norm = np.hypot(df["shift_y"].to_numpy(float), df["shift_z"].to_numpy(float))
        off = np.abs(df["true_shift"].to_numpy(float) - norm) > 1e-9 * np.maximum(1.0, norm)
        if off.any():
            i = int(np.argmax(off))
            raise InputError(f"{name}: row {i + 1}, column true_shift", f"{_show(df['true_shift'].iloc[i])} m "
                             f"differs from |(shift_y, shift_z)| = {_show(norm[i])} m")
    dup = df["throw_id"].duplicated().to_numpy()
    if dup.any():
        i = int(np.argmax(dup))
        raise InputError(f"{name}: row {i + 1}, column throw_id",
                         f"{int(df['throw_id'].iloc[i])} repeats an earlier row's; throw ids must be unique")


def validate_throws(df: pd.DataFrame, name: str = "throws") -> pd.DataFrame:
    """Check a throws frame (columns, every cell, cross-column rules) and return it with SCHEMA's
    column order and dtypes, `speed` added if absent. InputError on the first problem, naming `name`,
    the row (1 = first data row) and the column."""
    _check_columns(name, df)
    clean = _check_cells(name, df)
    _check_relations(name, clean)
    if "speed" not in clean:
        clean["speed"] = np.linalg.norm(clean[["release_vx", "release_vy", "release_vz"]].to_numpy(float), axis=1)
    cols = [c for c in SCHEMA if c in clean.columns]
    return clean[cols].astype({c: SCHEMA[c][0] for c in cols}).reset_index(drop=True)


def content_set_id(df: pd.DataFrame) -> str:
    """The identity of a throw set read from a file: "f" + a hash of its content (each throw's id and release state,
    as stored), so that a trial's id names the throws it ran, not the last bits of a computed float."""
    digest = hashlib.sha256()
    for col in REQUIRED:
        dtype = "<i8" if SCHEMA[col][0] == "int64" else "<f8"
        digest.update(col.encode() + b"\0" + np.ascontiguousarray(df[col].to_numpy(), dtype=dtype).tobytes())
    return "f" + digest.hexdigest()[:12]


def drawn_set_id(throw_config: dict, ball: dict, seed: int) -> str:
    """The identity of a drawn throw set: "g" + a hash of its throw config, ball and root seed (JSON of the config
    models), which set every throw of it (throw i does not depend on how many are drawn)."""
    text = json.dumps({"throw_config": throw_config, "ball": ball, "seed": int(seed)}, sort_keys=True,
                      separators=(",", ":"))
    return "g" + hashlib.sha256(text.encode()).hexdigest()[:12]


def throw_records(df: pd.DataFrame) -> list[dict]:
    """The throws of a frame as row dicts, each with its set's id (the frame's attrs["throw_set"], '' if it has
    none) under "throw_set", as a trial's Throw.from_row reads it."""
    set_id = str(df.attrs.get("throw_set", ""))
    return [{**row, "throw_set": set_id} for row in df.to_dict("records")]


def read_throws(path: str | Path) -> pd.DataFrame:
    """Read and validate a throws file (.parquet or .csv, SCHEMA's columns; the target, crossing,
    ball, family, break and shift columns may be absent: see with_crossings; a file written before breaking
    balls has no break (trial.Throw.from_row: none) and an unknown shift (nan) until with_crossings computes it).
    A Parquet file's attrs (throw config, ball,
    seed) come back as the frame's attrs. Every problem is one InputError line naming the
    file, the row and the column, the value and what is allowed."""
    path = Path(path)
    df, attrs = _load(path, check_suffix(path))
    out = validate_throws(df, str(path))
    out.attrs = {**attrs, "throw_set": content_set_id(out)}
    return out
