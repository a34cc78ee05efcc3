"""Where the package's shipped data lives (robot model, configs, sweeps)."""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

DATA_DIR = Path(str(files("batbot.data")))
