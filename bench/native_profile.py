"""Where the time of a trial goes: py-spy samples of `batbot simulate` with native frames, each sorted by the
stage of the 1 kHz loop it is in and by the code the CPU was executing."""

from __future__ import annotations

import os
import re
from pathlib import Path

EXECUTOR = "execute_trial"  # core/experiments/executor.py: one trial with its log and row

# py-spy's native frames: which code the CPU was in, by where a leaf frame's code lives. A frame is
# "function (file.py:line)" for Python, "function (library.so)" or "function (source.cpp:line)" for native
# code; the first class whose name part is in the location (or starts its file name) wins. Each class has
# its column of the bench's table: the interpreter's work against the libraries' own compute.
PYTHON_CODE = "Python bytecode (batbot's and the libraries' Python)"
OTHER_CODE = "other native code"
WHERE = (  # (class, column, parts of the location, prefixes of the file name)
    ("numpy.random (pixel noise, draws)", "numpy", ("numpy/random", "_generator.", "_pcg64", "bit_generator"), ()),
    ("numpy (call machinery and array work)", "numpy", ("numpy/", "_multiarray_umath", "_umath"), ()),
    ("PyBullet / Bullet physics", "PyBullet, Pinocchio, Ruckig, BLAS", ("pybullet",), ("bt", "b3", "Physics")),
    ("Pinocchio (with eigenpy, Boost.Python)", "PyBullet, Pinocchio, Ruckig, BLAS",
     ("pinocchio", "eigenpy", "boost_python"), ()),
    ("Ruckig", "PyBullet, Pinocchio, Ruckig, BLAS", ("ruckig",), ()),
    ("BLAS", "PyBullet, Pinocchio, Ruckig, BLAS", ("openblas",), ()),
    ("CPython runtime (objects, calls, GC)", "Python", ("libpython",), ()),
    ("libc, libm (malloc, math)", "libc, libm, other",
     ("libc.", "libm.", "ld-linux", "vdso", "mathmodule", "libstdc++"), ()),
)
CODE_GROUPS: dict[str, list[str]] = {"Python": [PYTHON_CODE]}  # column -> its classes
for _label, _column, _, _ in WHERE:
    CODE_GROUPS.setdefault(_column, []).append(_label)
CODE_GROUPS["libc, libm, other"].append(OTHER_CODE)
# The frames of the 1 kHz loop (core/experiments/stepping.py: a tick, and its sensing); the function the innermost
# of them calls, by the stage of the loop it belongs to (trial.STAGES); the rest of the loop's own work (and its
# hooks': the log's ticks, the strobe) is bookkeeping; what run_trial does outside the loop (Trial.reset: seeding,
# the planner, the cameras, the strike zone's verdict) is trial setup, and what the executor does around run_trial
# (EXECUTOR) is the log and the row.
LOOP_FRAMES = ("Trial.step", "Trial._sense_frame")
STAGE_OF_CALL = {"StereoVision.expose": "synthesis", "StereoVision.process": "vision",
                 "HeadAngles.expose": "synthesis", "HeadAngles.process": "vision",  # (a recorded trial's cameras)
                 "GatedEstimator.update": "estimator", "PaperRLS.predict_crossing": "estimator",
                 "DragKalman.predict_crossing": "estimator", "HybridPlanner.tick": "planner",
                 "BatWorld.servo": "pd", "BatWorld.advance": "physics"}
TRIAL_SETUP = ("StereoVision.__init__", "StereoVision.reset", "HybridPlanner.__init__", "BatWorld.reset",
               "make_estimator", "HybridPlanner.zone_refusal")  # (the row's strike-zone label, before the loop)


def frame_library(frame: str) -> str:
    """The class (WHERE, Python bytecode, or other) of the code of one py-spy frame."""
    location = frame[frame.rfind("(") + 1:-1] if frame.endswith(")") else frame
    location = re.sub(r":\d+$", "", location)
    if location.endswith(".py") or location.startswith("<"):
        return PYTHON_CODE
    name = location.rsplit("/", 1)[-1]
    for label, _column, parts, prefixes in WHERE:
        if any(part in location for part in parts) or (prefixes and name.startswith(prefixes)):
            return label
    return OTHER_CODE


def sample_stage(frames: list[str]) -> str | None:
    """The stage (trial.STAGES, "trial setup", or "log and row") of one sample's stack; None outside the executor."""
    names = [f.split(" (", 1)[0] for f in frames]
    if EXECUTOR not in names:
        return None
    loop = [i for i, name in enumerate(names) if name in LOOP_FRAMES]
    if not loop:  # run_trial outside the loop (Trial.reset, the row's keys) is setup; the executor's own work the log
        return "trial setup" if "run_trial" in names else "log and row"
    i = loop[-1]
    callee = names[i + 1] if i + 1 < len(names) else names[i]
    if callee in TRIAL_SETUP:
        return "trial setup"
    return STAGE_OF_CALL.get(callee, "bookkeeping")


def classify_samples(raw_lines) -> dict:
    """Shares of py-spy raw samples ("f1;f2;...;leaf count" per line) inside the executor: by stage, by the code
    the CPU was in (WHERE), and the two crossed; {"samples": n, "by_stage": {...}, "by_code": {...},
    "by_stage_code": {stage: {code: share}}}."""
    by_cell: dict[tuple[str, str], int] = {}
    for line in raw_lines:
        line = line.rstrip()
        if not line:
            continue
        stack, count = line.rsplit(" ", 1)
        frames = stack.split(";")
        stage = sample_stage(frames)
        if stage is not None:
            key = (stage, frame_library(frames[-1]))
            by_cell[key] = by_cell.get(key, 0) + int(count)
    total = sum(by_cell.values())
    if not total:
        return {"samples": 0, "by_stage": {}, "by_code": {}, "by_stage_code": {}}
    by_stage: dict[str, float] = {}
    by_code: dict[str, float] = {}
    crossed: dict[str, dict[str, float]] = {}
    for (stage, code), n in sorted(by_cell.items(), key=lambda kv: -kv[1]):
        by_stage[stage] = by_stage.get(stage, 0.0) + n / total
        by_code[code] = by_code.get(code, 0.0) + n / total
        crossed.setdefault(stage, {})[code] = n / total
    order = lambda d: dict(sorted(d.items(), key=lambda kv: -kv[1]))  # noqa: E731
    return {"samples": total, "by_stage": order(by_stage), "by_code": order(by_code), "by_stage_code": crossed}


def native_profile(config_path: Path | None, trials: int, tmp: Path, rate_hz: int = 25,
                   timeout_s: float = 300.0) -> dict:
    """Where the time of `batbot simulate --log summary` goes, by py-spy sampling the real command with native
    frames (`classify_samples`); {"skipped": why} when py-spy is missing, may not read the process, or takes longer
    than `timeout_s`. 25 Hz: each native sample stops the process while py-spy unwinds its stack, which through
    numba's compiled frames takes milliseconds (at 250 Hz the sampled run hardly advanced)."""
    import shutil
    import subprocess
    import sys

    bin_dir = Path(sys.executable).parent
    spy = shutil.which("py-spy", path=f"{bin_dir}{os.pathsep}{os.environ.get('PATH', '')}")
    batbot = bin_dir / "batbot"
    if spy is None or not batbot.exists():
        return {"skipped": "py-spy or the batbot command is not installed (pip install -e '.[dev]')"}
    raw = tmp / "py-spy.txt"
    command = [spy, "record", "--native", "--rate", str(rate_hz), "--format", "raw", "--output", str(raw),
               "--", str(batbot), "simulate", "--n", str(trials), "--seed", "7", "--log", "summary",
               "--out", str(tmp / "run")]
    if config_path is not None:
        command += ["--config", str(config_path)]
    try:
        done = subprocess.run(command, capture_output=True, text=True, timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return {"skipped": f"py-spy did not finish in {timeout_s:.0f} s (its native unwinding of the numba-compiled "
                           "frames stops the sampled process for long)"}
    if done.returncode != 0 or not raw.exists():
        last = (done.stderr.strip().splitlines() or ["no output"])[-1]
        return {"skipped": f"py-spy failed (exit {done.returncode}): {last}"}
    with raw.open() as lines:
        out = classify_samples(lines)
    out.update(rate_hz=rate_hz, trials=trials, command="py-spy record --native ... -- batbot simulate "
               f"--n {trials} --seed 7 --log summary")
    return out
