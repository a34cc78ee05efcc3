"""pybullet, imported without its banner.

pybullet's C extension prints "pybullet build time: ..." straight to the process's file descriptor on
import, which would break batbot's promise of one clean line on bad input. The import runs with fd 1
and fd 2 pointed at /dev/null, then restored.
"""

from __future__ import annotations

import os
import sys


def _import_quietly():
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        import pybullet
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            os.close(fd)
    return pybullet


pybullet = _import_quietly()
