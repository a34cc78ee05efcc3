"""batbot.core: the pipeline, a package per stage (world, throws, sensing, planning, experiments, reporting).
Nothing here imports the CLI."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("batbot")
except PackageNotFoundError:  # a source tree that is not installed
    __version__ = "0.0.0+unknown"
