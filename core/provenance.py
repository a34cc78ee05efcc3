"""Which code computed a result: batbot's version, the git commit, a hash of the code, the packages.

Every trial row carries `batbot_version`, `git_commit` and `code_hash`; every output file carries the
package versions too. `code_hash` is the SHA-256 (first 12 hex digits) of the files that compute a row:
the Python sources of batbot.core and the robot description (data/robot). It does not depend on git, so
an installed wheel has one too; it leaves out what cannot change a row: the CLI, the shipped experiment
configs and sweep specs (a trial's id already hashes its config's content), tests, docs, and the run's
own outputs. `git_commit` is the commit with "+dirty" only when one of those same source files differs
from it, so a tree dirtied by the run's reports is still "clean". A resumed sweep compares code hashes
(core/experiments/sweep.py): rows of other code are never mixed in silently.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import subprocess
from functools import cache
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from batbot.core import __version__

PACKAGES = ("numpy", "scipy", "pin", "pybullet", "ruckig", "filterpy", "pandas", "pyarrow", "mcap", "foxglove-sdk",
            "pydantic")
CORE_DIR = Path(__file__).resolve().parent
ROBOT_DATA_DIR = CORE_DIR.parent / "data" / "robot"


SOURCE_SUFFIXES = (".py",)  # batbot compiles no C++: its kernels are numba's, compiled from this Python


def code_files() -> list[Path]:
    """The files whose content defines a row: batbot.core's Python sources and the robot description, sorted."""
    files = [p for p in CORE_DIR.rglob("*") if p.suffix in SOURCE_SUFFIXES]
    if ROBOT_DATA_DIR.is_dir():
        files += [p for p in ROBOT_DATA_DIR.rglob("*") if p.is_file() and p.suffix in (".toml", ".urdf")]
    return sorted(files)


@cache
def code_hash() -> str:
    """SHA-256 over the code files' relative paths and bytes, first 12 hex digits (computed once per process)."""
    digest = hashlib.sha256()
    root = CORE_DIR.parent
    for path in code_files():
        digest.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()[:12]


@cache
def git_commit() -> str:
    """The source tree's git commit, with "+dirty" when a code file (see code_files) differs from it;
    "unknown" outside a git checkout."""
    root = CORE_DIR.parent
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True,
                                timeout=5, check=True).stdout.strip()
        # (a pathspec's * matches across folders: core/*.py is every Python file under core/)
        sources = [f"core/*{suffix}" for suffix in SOURCE_SUFFIXES]
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=all", "--", *sources, "data/robot"],
                               cwd=root, capture_output=True, text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return commit + ("+dirty" if dirty else "")


def row_identity() -> dict[str, str]:
    """The columns every trial row carries about the code and the environment that computed it."""
    return {"batbot_version": __version__, "git_commit": git_commit(), "code_hash": code_hash(),
            "env_hash": environment_hash()}


# ---- the environment: what can change a row's last bits on the same code (README "Reliability") --------------------
# The libraries whose arithmetic is in a row (PyBullet, Pinocchio, Ruckig, numba and llvmlite's compiled kernels, numpy
# and scipy with their BLAS), and Python itself. pandas, pyarrow and the log writers only carry the numbers.
NUMERIC_PACKAGES = ("numpy", "scipy", "pin", "pybullet", "ruckig", "numba", "llvmlite")


def _cpu_model() -> str:
    """The CPU's model name (Linux's /proc/cpuinfo; platform.processor() elsewhere)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                if line.startswith(("model name", "Processor", "cpu model")):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _blas_kernels() -> list[str]:
    """Each loaded BLAS as 'library version kernel' (threadpoolctl's public report; OpenBLAS names the core type its
    kernels were chosen for, which OPENBLAS_CORETYPE overrides). numpy and scipy.linalg are loaded first, so that the
    report does not depend on what the caller happened to import. The thread count is left out: the matrices here are
    far below OpenBLAS's threading threshold, and Dask's workers run one thread."""
    import numpy  # noqa: F401
    import scipy.linalg  # noqa: F401
    from threadpoolctl import threadpool_info

    kernels = {f"{lib.get('internal_api', '?')} {lib.get('version') or '?'} {lib.get('architecture') or '-'}"
               for lib in threadpool_info() if lib.get("user_api") == "blas"}
    return sorted(kernels)


@cache
def environment() -> dict[str, object]:
    """What besides the code can change the last bits of a row: the CPU, the BLAS kernels (and the OpenBLAS core type
    asked for), the C library, Python and the numeric libraries' versions (once per process)."""
    packages = {}
    for name in NUMERIC_PACKAGES:
        try:
            packages[name] = version(name)
        except PackageNotFoundError:
            packages[name] = "not installed"
    return {"cpu": _cpu_model(), "machine": platform.machine(), "blas": _blas_kernels(),
            "openblas_coretype": os.environ.get("OPENBLAS_CORETYPE", ""), "libc": " ".join(platform.libc_ver()),
            "python": platform.python_version(), "packages": packages}


# The determinism contract's tolerance across environments (README "Reliability"): rows computed in two environments
# (another BLAS kernel, CPU or numeric library version) agree in every float column to within
# |a - b| <= ATOL + RTOL |b|, and in every other column but env_hash exactly (ids and outcomes included).
CROSS_ENVIRONMENT_RTOL = 1e-6
CROSS_ENVIRONMENT_ATOL = 1e-9


def fingerprint_hash(fingerprint: dict) -> str:
    """The short hash of an environment fingerprint (its canonical JSON)."""
    text = json.dumps(fingerprint, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:12]


@cache
def environment_hash() -> str:
    """This process's environment (`environment`) as a short hash: the `env_hash` of the rows it computes."""
    return fingerprint_hash(environment())


def environment_change(old: dict, new: dict) -> str:
    """What differs between two fingerprints, as 'field old -> new' items ('blas [...] -> [...]', 'packages.numpy
    2.1 -> 2.2'); '' when they are the same."""
    changes = []
    for key in sorted(set(old) | set(new)):
        a, b = old.get(key), new.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            changes += [f"{key}.{k} {a.get(k)} -> {b.get(k)}" for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]
        elif a != b:
            changes.append(f"{key} {a} -> {b}")
    return "; ".join(changes)


@cache
def _versions() -> tuple[tuple[str, str], ...]:
    out = {"batbot": __version__, "git_commit": git_commit(), "code_hash": code_hash(), "env_hash": environment_hash()}
    for name in PACKAGES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "not installed"
    return tuple(out.items())


def versions() -> dict[str, str]:
    """batbot's version, git commit and code hash, and its main packages' versions (once per process)."""
    return dict(_versions())
