"""The environment of the CLI subprocesses the tests start: the test run's own (so that the child computes as the
parent does: OPENBLAS_CORETYPE and the like pass through), with a wide terminal and a non-interactive plot backend."""

import os
import sys


def cli_env(**extra: str) -> dict[str, str]:
    """os.environ with COLUMNS=200 and MPLBACKEND=Agg, and `extra` on top."""
    return {**os.environ, "COLUMNS": "200", "MPLBACKEND": "Agg", **extra}


# the CLI as the tests run it: this interpreter (the venv's), without relying on the console script being on PATH
BATBOT = [sys.executable, "-c", "from batbot.cli.main import app; app()"]
