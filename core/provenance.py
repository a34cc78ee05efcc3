"""Which code computed a result: batbot's version, the git commit, a hash of the code, the packages.

Every trial row carries `batbot_version`, `git_commit` and `code_hash`; every output file carries the
package versions too. `code_hash` is the SHA-256 (first 12 hex digits) of the files that compute a row:
the Python and C++ sources of batbot.core and the robot description (data/robot). It does not depend on git, so
an installed wheel has one too; it leaves out what cannot change a row: the CLI, the shipped experiment
configs and sweep specs (a trial's id already hashes its config's content), tests, docs, and the run's
own outputs. `git_commit` is the commit with "+dirty" only when one of those same source files differs
from it, so a tree dirtied by the run's reports is still "clean". A resumed sweep compares code hashes
(core/experiments/sweep.py): rows of other code are never mixed in silently.
"""

from __future__ import annotations

import hashlib
import subprocess
from functools import cache
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from batbot.core import __version__

PACKAGES = ("numpy", "scipy", "pin", "pybullet", "ruckig", "filterpy", "pandas", "pyarrow", "mcap", "foxglove-sdk",
            "pydantic")
CORE_DIR = Path(__file__).resolve().parent
ROBOT_DATA_DIR = CORE_DIR.parent / "data" / "robot"


def code_files() -> list[Path]:
    """The files whose content defines a row: batbot.core's sources (Python, and the C++ of its extensions) and the
    robot description, sorted."""
    files = [p for p in CORE_DIR.rglob("*") if p.suffix in (".py", ".cpp")]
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
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=all", "--", "core/*.py",
                                "core/**/*.py", "core/**/*.cpp", "data/robot"], cwd=root, capture_output=True,
                               text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return commit + ("+dirty" if dirty else "")


def row_identity() -> dict[str, str]:
    """The columns every trial row carries about the code that computed it."""
    return {"batbot_version": __version__, "git_commit": git_commit(), "code_hash": code_hash()}


@cache
def _versions() -> tuple[tuple[str, str], ...]:
    out = {"batbot": __version__, "git_commit": git_commit(), "code_hash": code_hash()}
    for name in PACKAGES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "not installed"
    return tuple(out.items())


def versions() -> dict[str, str]:
    """batbot's version, git commit and code hash, and its main packages' versions (once per process)."""
    return dict(_versions())
