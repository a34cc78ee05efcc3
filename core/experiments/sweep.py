"""Sweeps (`batbot sweep`): a grid of configurations x a throw set x one root seed, run in parallel.

Spec (TOML, validated; one InputError line per bad field):

    name = "paper-reproduction"
    config = "paper"                 # base experiment config: a shipped name or a path
    seed = 1                         # root seed: the throws and every trial's noise
    log = "failures"                 # MCAP per trial: none | failures | all
    [throws]
    n = 1000                         # or: file = "throws.parquet"
    [grid]                           # "section.field" = [values]; the product of all lists
    "planner.variant" = ["quintic", "ruckig"]
    "estimator.kind" = ["rls", "kalman"]
    # fields that vary together: "a+b" = [[a1, b1], [a2, b2]], one grid axis (its values are zipped, not crossed)
    "planner.replan_period+vision.frame_rate_hz" = [[0.001, 1000.0], [0.005, 200.0]]

Paired design: every grid point sees the same throws, and a trial's noise comes from (seed,
throw_id) alone, so the variants meet the same balls and the same camera noise.

Crash safety: each finished trial is written atomically as trials/<trial_id>.json, the id a hash of the
config, the throw's identity (its set and index) and the seed; a rerun skips the ids already there, so an
interrupted sweep resumes losing nothing and duplicating nothing. A trial that raises becomes a row with outcome
"error", its message and its kind, and the sweep goes on; a transient error (a lost worker) is computed again by the
next run, a physics error is kept. A trial file that does not hold a valid row is computed again. Rows name the code
(code hash) and the environment (env hash) that computed them: a rerun over rows of other code or of another
environment refuses, naming what changed, or with `recompute_stale` recomputes them, so a results table never mixes
either. At the end every trial file of the sweep's grid is gathered into results.parquet, in a fixed order.

The run folder belongs to one spec (core/experiments/run_folder.py): another spec's sweep into it refuses, unless
`overwrite`.

Execution: dask.distributed, the same code path everywhere: a LocalCluster of one process per core
by default, or an existing cluster with `scheduler="tcp://host:8786"` (dask-jobqueue on SLURM gives
such an address). For `workers=0`, trials run in this process. Workers write nothing: each trial's row and
MCAP come back to the client through Dask, and the client writes them atomically under its own --out (an
absolute path), so workers need neither a shared file system nor the client's working directory.
"""

from __future__ import annotations

import itertools
import json
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import pandas as pd
from pydantic import Field, field_validator, model_validator

from ..atomic import write_atomic, write_text
from ..config import ExperimentConfig, load_config
from ..errors import InputError, load_toml_model
from ..paths import DATA_DIR
from ..provenance import code_hash, environment, environment_change
from ..sensing.vision.replay import SharedFrames
from ..throws.files import throw_records, write_throws
from ..validation import Frozen
from ..world.robot import Robot
from ..world.simulation import BatWorld
from .cluster import Executor, SharedCluster
from .executor import SWEEP_LOGS, LoggedTrials, LogPolicy, error_row, execute_trial, log_policy
from .grid import axis_overrides, grid_fields, varying_fields
from .outcome import ErrorKind
from .rows import TRIAL_COLUMNS, condition_column, row_problem
from .run_folder import claim, record_environments, recorded_environments
from .runs import write_results
from .shared_start import SharedStarts
from .trial import Throw, trial_id

SWEEP_DIR = DATA_DIR / "sweeps"


class ThrowSource(Frozen):

    n: int | None = Field(None, ge=1, le=1_000_000)
    file: str | None = None

    @model_validator(mode="after")
    def _one(self) -> ThrowSource:
        if (self.n is None) == (self.file is None):
            raise ValueError("give exactly one of throws.n or throws.file")
        return self


class ReportSpec(Frozen):
    """How the study's report leads: its title, the question it answers, and optionally a swept field whose
    levels are compared with each other on the same throws (the faults study: the frame-loss rate)."""


    title: str | None = None
    question: str | None = None
    levels: str | None = None  # a grid field
    paper: bool = True  # the paper-vs-batbot table and the paper's figures belong in this study's report


class SweepSpec(Frozen):
    """A sweep: base config, throws, seed, the grid of overrides, and how its report leads."""


    name: str = Field(min_length=1)
    config: str = "paper"
    seed: int = Field(0, ge=0, lt=2**63)
    log: Literal["none", "failures", "all"] = "failures"
    image_rate_hz: float = Field(0.0, ge=0.0, le=1000.0)  # the cameras' images in each kept MCAP (0: none)
    throws: ThrowSource
    grid: dict[str, list[Any]] = Field(min_length=1)
    report: ReportSpec = ReportSpec()

    @model_validator(mode="after")
    def _levels_swept(self) -> SweepSpec:
        fields = [f for key in self.grid for f in grid_fields(key)]
        if self.report.levels is not None and self.report.levels not in fields:
            raise ValueError(f"report.levels {self.report.levels!r} must be one of the grid's fields "
                             f"({', '.join(fields)})")
        return self

    @field_validator("grid")
    @classmethod
    def _lists(cls, grid: dict[str, list[Any]]) -> dict[str, list[Any]]:
        for key, values in grid.items():
            if not values:
                raise ValueError(f"grid.{key} is empty; give at least one value")
            fields = grid_fields(key)
            if any(f.count(".") < 1 for f in fields):
                raise ValueError(f"grid key {key!r} must name a config field as section.field (or several joined "
                                 "by '+', whose values are zipped)")
            if len(fields) > 1:
                bad = [v for v in values if not isinstance(v, list) or len(v) != len(fields)]
                if bad:
                    raise ValueError(f"grid.{key} value {bad[0]!r} must be a list of {len(fields)} values, one per "
                                     f"field ({', '.join(fields)})")
            seen = []
            for value in values:
                if value in seen:
                    raise ValueError(f"grid.{key} gives {value!r} twice; every grid value must be different (a "
                                     "value given twice would run, and count, every trial of it twice)")
                seen.append(value)
        return grid


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a sweep spec: a .toml file, or a shipped name (data/sweeps/NAME.toml). Anything else (a
    folder, another kind of file, a path that does not exist) is an InputError naming the path as given."""
    given, path = str(path), Path(path)
    shipped = sorted(p.stem for p in SWEEP_DIR.glob("*.toml"))
    allowed = f"give a sweep spec (.toml file) or a shipped name: {', '.join(shipped)}"
    toml = path.suffix.lower() == ".toml"
    if not toml and len(path.parts) == 1 and path.name in shipped:  # a bare name: the shipped spec, not a local path
        path = SWEEP_DIR / f"{path.name}.toml"
    elif path.is_dir():
        raise InputError("spec", f"{given!r} is a folder; {allowed}")
    elif not path.exists():
        raise InputError("spec", f"{given!r} does not exist{'' if toml else ' and is not a shipped name'}; {allowed}")
    elif not toml:
        raise InputError("spec", f"{given!r} is not a .toml file; {allowed}")
    spec = load_toml_model(path, SweepSpec, "spec")
    conditions(spec, source=str(path))  # every grid point must be a valid config
    return spec


def base_config(spec: SweepSpec) -> ExperimentConfig:
    name = spec.config
    path = Path(name) if name.endswith(".toml") else DATA_DIR / "configs" / f"{name}.toml"
    return load_config(path)


def conditions(spec: SweepSpec, source: str = "grid") -> list[tuple[dict[str, Any], ExperimentConfig]]:
    """Every grid point: its overrides and its validated config, in a fixed order."""
    base = base_config(spec)
    keys = list(spec.grid)
    out = []
    for values in itertools.product(*(spec.grid[k] for k in keys)):
        overrides = {f: v for k, value in zip(keys, values, strict=True) for f, v in axis_overrides(k, value).items()}
        out.append((overrides, base.with_fields(overrides, f"{source}: grid")))
    return out


def condition_label(overrides: dict[str, Any], spec: SweepSpec) -> str:
    """The grid point by the fields that vary across the grid, without the planner variant (the pairing key of
    the variants); "all" when nothing else varies."""
    varying = varying_fields(spec.grid)
    parts = [f"{k}={v}" for k, v in overrides.items() if k != "planner.variant" and k in varying]
    return ", ".join(parts) or "all"


# ---- workers ----------------------------------------------------------------------------------------
_WORKER_CACHE: dict = {}


def _world(config: ExperimentConfig):
    """One Robot and one PyBullet world per worker process and physical setup."""
    key = (config.robot_profile, config.sim.model_dump_json(), config.ball.model_dump_json())
    if key not in _WORKER_CACHE:
        robot = Robot(config.robot_profile)
        _WORKER_CACHE[key] = (robot, BatWorld(robot, config.sim, config.ball))
    return _WORKER_CACHE[key]


@dataclass(frozen=True)
class TaskResult:
    """What a worker sends back for one trial: its row and its files (path under --out -> bytes: the MCAP, if
    the log policy keeps one). Workers write nothing themselves, so a cluster needs no shared file system."""

    row: dict
    files: dict[str, bytes] = field(default_factory=dict)
    environment: dict = field(default_factory=dict)  # the worker's fingerprint (its hash is the row's env_hash)


def run_task(config_json: str, overrides: dict, throw_row: dict, seed: int, policy: LogPolicy, sweep_name: str = "",
             label: str = "all") -> TaskResult:
    """One trial on a worker (core/experiments/executor.py) with the sweep's columns added; its MCAP is written in
    a scratch folder of the worker and returned as bytes."""
    return run_batch([(config_json, overrides, throw_row, seed, policy, sweep_name, label)])[0]


def run_batch(batch: list[tuple]) -> list[TaskResult]:
    """Several trials (each `run_task`'s arguments) on a worker, in order: one Dask task, so that the scheduler's and
    the client's per-task cost is paid once per batch (`batch_results`)."""
    return list(batch_results(batch))


def batch_results(batch: list[tuple]):
    """Yield the TaskResult of each trial of `batch` in order as it finishes. Each configuration is validated once
    per batch, and consecutive trials of the same throw share their camera frames (core/sensing/vision/replay.py)
    and, but for the trajectory generator, their ticks before the first swing attempt (shared_start.py)."""
    configs: dict[str, ExperimentConfig] = {}
    frames, starts = SharedFrames(), SharedStarts()
    try:
        for config_json, overrides, throw_row, seed, policy, sweep_name, label in batch:
            config = configs.get(config_json)
            if config is None:
                config = configs[config_json] = ExperimentConfig.model_validate_json(config_json)
            yield _one_trial(config, overrides, throw_row, seed, policy, sweep_name, label, frames, starts)
    finally:
        starts.release()


def _one_trial(config: ExperimentConfig, overrides: dict, throw_row: dict, seed: int, policy: LogPolicy,
               sweep_name: str, label: str, frames: SharedFrames | None = None,
               starts: SharedStarts | None = None) -> TaskResult:
    throw = Throw.from_row(throw_row)
    _injected_crash(throw.throw_id)
    robot, world = _world(config)
    files: dict[str, bytes] = {}
    if policy.trials is LoggedTrials.NONE:
        row = execute_trial(config, robot, world, throw, seed, None, policy, frames=frames, starts=starts)
    else:
        try:
            with tempfile.TemporaryDirectory(prefix="batbot-trial-") as scratch:
                row = execute_trial(config, robot, world, throw, seed, Path(scratch), policy, frames=frames,
                                    starts=starts)
                files = {p.relative_to(scratch).as_posix(): p.read_bytes() for p in sorted(Path(scratch).rglob("*"))
                         if p.is_file()}
        except OSError as exc:  # (OutputError too) the worker's own scratch space: the run's failure, not the trial's
            row = error_row(config, throw, seed, f"the worker could not write the trial's log: {exc}",
                            ErrorKind.TRANSIENT)
            files = {}
    return TaskResult({**row, **sweep_columns(sweep_name, overrides, label), **throw_columns(throw_row)}, files,
                      environment())


def throw_columns(throw_row: dict) -> dict:
    """The columns a sweep's row takes from its throw: the release speed (m/s) and the spin rate (rad/s)."""
    return {"speed": float(throw_row.get("speed", float("nan"))),
            "spin": float((throw_row["spin_x"] ** 2 + throw_row["spin_y"] ** 2 + throw_row["spin_z"] ** 2) ** 0.5)}


def store_result(out: Path, result: TaskResult) -> None:
    """On the client: the trial's files, then its row (the row marks the trial done, so a row on disk always has
    its log beside it), each atomically."""
    for relative, data in result.files.items():
        write_atomic(out / relative, lambda tmp, data=data: tmp.write_bytes(data))
    if result.environment:
        record_environments(out, {result.row["env_hash"]: result.environment})
    write_row(out / "trials" / f"{result.row['trial_id']}.json", result.row)


def sweep_columns(sweep_name: str, overrides: dict, label: str) -> dict:
    """The columns a sweep adds to a trial's row: its name, the grid values (`cond.*`) and the condition label."""
    return {"sweep": sweep_name, **{condition_column(k): v for k, v in overrides.items()}, "condition": label}


CRASH_ENV = "BATBOT_CRASH_THROW"  # fault injection for the crash-safety tests: a throw id whose worker dies


def _injected_crash(throw_id: int) -> None:
    """Kill this worker process outright (no cleanup, as a segfault would) on the throw named in $BATBOT_CRASH_THROW."""
    if os.environ.get(CRASH_ENV) == str(throw_id):
        os._exit(70)


def write_row(path: Path, row: dict) -> None:
    """Atomically: a temporary file in the same folder, then rename (so a file is whole or absent)."""
    write_text(path, json.dumps(row, sort_keys=True, default=_json_default))


def _json_default(value):
    if hasattr(value, "item"):
        return value.item()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


# ---- the sweep --------------------------------------------------------------------------------------
def plan_tasks(spec: SweepSpec, throws: pd.DataFrame) -> list[tuple[str, dict, ExperimentConfig, dict]]:
    """(trial id, overrides, config, throw row) for every trial of the sweep, in a fixed order."""
    tasks = []
    rows = throw_records(throws)
    for overrides, config in conditions(spec):
        for row in rows:
            tasks.append((trial_id(config, Throw.from_row(row), spec.seed), overrides, config, row))
    return tasks


def run_sweep(spec: SweepSpec, throws: pd.DataFrame, out: Path, scheduler: str | None = None,
              workers: int | None = None, log: str | None = None,
              progress: Callable[[int, int], None] | None = None, recompute_stale: bool = False,
              image_rate_hz: float | None = None, cluster: SharedCluster | None = None,
              reuse: dict[str, Path] | None = None, overwrite: bool = False,
              connect_timeout_s: float = 10.0) -> pd.DataFrame:
    """Run every trial not done yet; gather all into out/results.parquet; return the frame.

    `out` must be free or this spec's (`run_folder.claim`; `overwrite` replaces another run's). A finished trial
    computed by other code (another code hash) or in another environment (another env hash whose fingerprint differs
    from every executor's: core/provenance.py) is never reused silently: the sweep stops with an InputError naming how
    many and what changed, unless `recompute_stale`, which recomputes them. `cluster`: a local cluster shared with
    other sweeps (in place of `scheduler` and `workers`), so that its workers start, and load the code, once for all
    of them. `reuse`: the row files of trials other sweeps have run ({trial id: trials/<id>.json},
    `reusable_trials`), taken over rather than run again (`take_over`). `connect_timeout_s`: how long to wait for the
    scheduler at `scheduler`."""
    policy = log_policy(log or spec.log, SWEEP_LOGS).with_images(
        spec.image_rate_hz if image_rate_hz is None else image_rate_hz)
    out = Path(out).expanduser().absolute()  # the client's --out, whatever the workers' working directories
    out.mkdir(parents=True, exist_ok=True)
    claim(out, {"command": "sweep", "name": spec.name, "spec": spec.model_dump(mode="json")}, overwrite)
    write_text(out / "spec.json", spec.model_dump_json(indent=2))
    write_throws(throws, out / "throws.parquet")
    tasks = plan_tasks(spec, throws)
    done = finished_trials(out, {t[0] for t in tasks})
    stale = _other_code(done, out, recompute_stale)
    with Executor(None if cluster is not None else scheduler, workers, cluster, connect_timeout_s, run_batch,
                  batch_results, _lost) as executor:
        stale |= _other_environments(done, stale, out, recompute_stale, executor)
        todo = [t for t in tasks if t[0] not in done or t[0] in stale]
        taken = take_over(todo, reuse or {}, policy, spec, out)
        todo = throw_major([t for t in todo if t[0] not in taken])
        total, finished = len(tasks), len(tasks) - len(todo)
        if progress:
            progress(finished, total)
        args = [(t[2].model_dump_json(), t[1], t[3], spec.seed, policy, spec.name, condition_label(t[1], spec))
                for t in todo]
        for result in executor.results(args):
            store_result(out, result)
            finished += 1
            if progress:
                progress(finished, total)
    return gather(out, [t[0] for t in tasks], spec)


@dataclass(frozen=True)
class Finished:
    """A trial file of the sweep that holds a valid row to keep: which code and which environment computed it."""

    code_hash: str
    env_hash: str


def _other_code(done: dict[str, Finished], out: Path, recompute: bool) -> set[str]:
    """The finished trials computed by other code, to recompute (`recompute`); InputError naming them otherwise."""
    stale = {tid for tid, f in done.items() if f.code_hash != code_hash()}
    if stale and not recompute:
        codes = sorted({done[tid].code_hash for tid in stale})
        raise InputError("--out", f"{len(stale)} of the {len(done)} finished trials in {str(out)!r} were computed by "
                         f"other code (code hash {', '.join(codes)}; this code is {code_hash()}): rerun with "
                         "--recompute-stale to recompute them, or choose another --out")
    return stale


def _other_environments(done: dict[str, Finished], stale: set[str], out: Path, recompute: bool,
                        executor: Executor) -> set[str]:
    """The finished trials (of this code) computed in an environment none of the executors has, whose last bits may
    differ from what they would compute: to recompute (`recompute`); InputError naming what changed otherwise. (The
    executors' environments, not this process's: rows this process computed are foreign to an external cluster whose
    workers differ from it.)"""
    kept = [tid for tid in done if tid not in stale]
    if not kept:
        return set()
    current = executor.environments()
    other = {tid for tid in kept if done[tid].env_hash not in current}
    if not other or recompute:
        return other
    recorded = recorded_environments(out)
    old_hash = sorted({done[tid].env_hash for tid in other})[0]
    new_hash, new = next(iter(current.items()))
    if isinstance(recorded.get(old_hash), dict):
        change = environment_change(recorded[old_hash], new)
    else:
        change = f"environment {old_hash}, not recorded in {out / 'environments.json'}"
    raise InputError("--out", f"{len(other)} of the {len(done)} finished trials in {str(out)!r} were computed in "
                     f"another environment (env hash {old_hash}; this one is {new_hash}: {change}), so their last "
                     "bits may differ: rerun with --recompute-stale to recompute them, or choose another --out")


def reusable_trials(frame: pd.DataFrame, out: Path) -> dict[str, Path]:
    """{trial id: row file} of a gathered sweep's trials computed by this code (`run_sweep`'s frame and --out), for
    the later sweeps of the same command (`take_over`)."""
    current = frame.trial_id[frame.code_hash == code_hash()] if len(frame) else []
    return {tid: Path(out).expanduser().absolute() / "trials" / f"{tid}.json" for tid in current}


def take_over(tasks: list[tuple], reuse: dict[str, Path], policy: LogPolicy, spec: SweepSpec, out: Path) -> set[str]:
    """Write the rows of the `tasks` (`plan_tasks`' tuples) another sweep has already run: the same trial id is the
    same config, throw and seed, so the same trial (a trial is a function of them alone); its own columns are kept
    and this sweep's put in place of the other's. A trial this sweep keeps a log of (`policy.wants` its row) is run
    again, for its log; so is one whose row file cannot be read or is of other code. Returns the ids taken over."""
    taken = set()
    for tid, overrides, _config, throw_row in tasks:
        source = reuse.get(tid)
        if source is None:
            continue
        try:
            row = json.loads(source.read_text())
        except (OSError, ValueError):
            continue  # (the trial runs here)
        if row.get("code_hash") != code_hash() or policy.wants(row):
            continue
        own = {k: row[k] for k in TRIAL_COLUMNS if k in row}  # (an error row has only some of them)
        write_row(out / "trials" / f"{tid}.json", {**own, **sweep_columns(spec.name, overrides, condition_label(
            overrides, spec)), **throw_columns(throw_row)})
        taken.add(tid)
    return taken


def throw_major(tasks: list[tuple]) -> list[tuple]:
    """The tasks (`plan_tasks`' tuples) throw by throw, in the order the throws first appear, each throw's in the grid's
    order: the trials of one throw are consecutive, so that a batch's trials share their camera frames."""
    first: dict[int, int] = {}
    for task in tasks:
        first.setdefault(task[3]["throw_id"], len(first))
    return sorted(tasks, key=lambda task: first[task[3]["throw_id"]])


def finished_trials(out: Path, trial_ids: set[str]) -> dict[str, Finished]:
    """{trial id: its code and environment} of the sweep's trials already written in out/trials that stay. Not
    finished, so computed again: a file that cannot be read or holds no valid row of its trial (`row_problem`), and a
    transient error row (a lost worker: ErrorKind.TRANSIENT). A row of other code is kept as such, with the
    environment "unknown" (it is recomputed, or refused, as other code's)."""
    folder = out / "trials"
    found = {}
    for path in folder.glob("*.json") if folder.is_dir() else ():
        if path.stem not in trial_ids:
            continue
        try:
            row = json.loads(path.read_text())
        except (OSError, ValueError):
            continue  # a damaged file: the trial runs again
        if not isinstance(row, dict):
            continue  # not a row: the trial runs again
        if isinstance(row.get("code_hash"), str) and row["code_hash"] != code_hash():
            found[path.stem] = Finished(row["code_hash"], "unknown")  # other code: recomputed or refused as such
            continue
        if row_problem(row) is not None or row.get("trial_id") != path.stem:
            continue  # not a valid row of this trial: it runs again
        if row.get("error_kind") == ErrorKind.TRANSIENT:
            continue
        found[path.stem] = Finished(row["code_hash"], str(row.get("env_hash", "unknown")))
    return found


def _lost(task_args: tuple, exc: BaseException) -> TaskResult:
    """A trial whose worker died: an error row, so the sweep goes on and the rerun does not repeat it."""
    config_json, overrides, throw_row, seed, _policy, sweep_name, label = task_args
    config = ExperimentConfig.model_validate_json(config_json)
    row = error_row(config, Throw.from_row(throw_row), seed, f"worker lost: {type(exc).__name__}: {exc}",
                    ErrorKind.TRANSIENT)
    return TaskResult(row | sweep_columns(sweep_name, overrides, label) | throw_columns(throw_row), {}, environment())


def gather(out: Path, trial_ids: list[str], spec: SweepSpec) -> pd.DataFrame:
    """The sweep's rows in task order, written to out/results.parquet (atomically)."""
    rows = [json.loads((out / "trials" / f"{tid}.json").read_text()) for tid in trial_ids]
    frame = pd.DataFrame(rows)
    recorded = recorded_environments(out)
    environments = {h: recorded.get(h, "not recorded") for h in sorted(set(frame.get("env_hash", [])))}
    write_results(frame, out / "results.parquet", {"sweep": spec.name, "seed": spec.seed,
                                                   "spec": spec.model_dump_json(), "environments": environments})
    return frame
