"""`make reproduce-baseline`: an older commit's `make reproduce`, timed on this machine for the speed-up
(python -m batbot.bench.reproduce_baseline COMMIT OUT). The commit is cloned from this checkout into a temporary
folder, its virtual environment installed there (not timed), and its reproduction timed from its first step, as
`make reproduce` times its own; the clone is removed afterwards."""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

from batbot.bench.reproduce_time import record


class NotACommit(ValueError):
    """BASELINE names no commit of the repository."""


def full_commit(commit: str, repo: Path = Path(".")) -> str:
    """The 40-hex name of `commit` in `repo`; NotACommit if it names none."""
    found = subprocess.run(["git", "-C", str(repo), "rev-parse", "--verify", "--quiet", f"{commit}^{{commit}}"],
                           capture_output=True, text=True)
    if found.returncode != 0:
        raise NotACommit(f"BASELINE {commit!r} is not a commit of {repo.resolve()} (allowed: a commit name, a branch "
                         "or a tag that `git rev-parse` knows there)")
    return found.stdout.strip()


def time_baseline(commit: str, out: Path, repo: Path = Path(".")) -> dict:
    """Clone `commit` of `repo`, install it, run its `make reproduce` and record the wall time in `out`."""
    full = full_commit(commit, repo)
    with tempfile.TemporaryDirectory(prefix="batbot-baseline-") as clone:
        subprocess.run(["git", "clone", "--quiet", str(repo), clone], check=True)
        subprocess.run(["git", "-C", clone, "checkout", "--quiet", full], check=True)
        subprocess.run(["make", "-C", clone, "install"], check=True)
        started = time.time()
        subprocess.run(["make", "-C", clone, "reproduce"], check=True)
        return record(started, out, full)


if __name__ == "__main__":
    try:
        done = time_baseline(sys.argv[1], Path(sys.argv[2]))
    except NotACommit as exc:
        print(f"make reproduce-baseline: {exc}", file=sys.stderr)
        sys.exit(2)
    except subprocess.CalledProcessError as exc:
        print(f"make reproduce-baseline: `{' '.join(exc.cmd)}` failed with exit code {exc.returncode}; "
              f"{sys.argv[2]} is unchanged", file=sys.stderr)
        sys.exit(1)
    print(f"make reproduce-baseline: {done['git_commit'][:7]} took {done['wall_s'] / 60:.1f} min from its first "
          f"step (recorded in {sys.argv[2]})")
