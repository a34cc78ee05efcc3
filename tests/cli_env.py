"""The environment of the CLI subprocesses the tests start: the test run's own (so that the child computes as the
parent does: OPENBLAS_CORETYPE and the like pass through), with a wide terminal and a non-interactive plot backend."""

import os


def cli_env(**extra: str) -> dict[str, str]:
    """os.environ with COLUMNS=200 and MPLBACKEND=Agg, and `extra` on top."""
    return {**os.environ, "COLUMNS": "200", "MPLBACKEND": "Agg", **extra}
