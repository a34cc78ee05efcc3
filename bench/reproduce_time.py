"""`make reproduce`'s wall time, recorded by the Makefile at its end
(python -m batbot.bench.reproduce_time START OUT [COMMIT]): START is the epoch second the reproduction's first step
began (after the virtual environment is installed); COMMIT names the code that ran when it is not this checkout's
(`make reproduce-baseline` times an older commit's reproduction in a clone of its own)."""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

from batbot.core.atomic import write_text
from batbot.core.provenance import versions


def record(started: float, out: Path, commit: str | None = None) -> dict:
    """Write the wall time since `started` (s since the epoch) with the commit (this checkout's unless given) and
    the machine's core count."""
    finished = time.time()
    record = {"wall_s": finished - started, "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(finished)),
              "git_commit": commit or versions().get("git_commit"), "cpu_count": os.cpu_count()}
    write_text(out, json.dumps(record, indent=2) + "\n")
    return record


if __name__ == "__main__":
    done = record(float(sys.argv[1]), Path(sys.argv[2]), sys.argv[3] if len(sys.argv) > 3 else None)
    print(f"make reproduce: {done['wall_s'] / 60:.1f} min wall (recorded in {sys.argv[2]})")
