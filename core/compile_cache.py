"""Where numba keeps batbot's compiled kernels: once per machine and code version, not once per checkout.

numba's own cache (`cache=True`) lives in `__pycache__` beside each source file, so every fresh clone compiled
every kernel again (~13 s a process on 2 cores, and each process of a clone's first sweep pays it). The kernels
import `njit` from here instead, which first puts a locator before numba's defaults (its documented
NUMBA_CACHE_LOCATOR_CLASSES, set on numba's config, not in the environment, so that no child process without
batbot has to import it): the kernels of batbot.core are cached under

    $XDG_CACHE_HOME/batbot/numba/<code hash>/<cpu>/<their folder in core>   (XDG_CACHE_HOME: ~/.cache by default)

The code hash (provenance.code_hash, every file of core/ and the robot model) is in the path because a kernel's
machine code also depends on what it took from other files when it was compiled (constants, inlined callees),
which numba's per-file stamp does not see. numba still checks each file's own content and its version and CPU;
the CPU (its name and a hash of the target and features numba compiles for) is in the path too, so that the nodes of
a cluster sharing one home never write the same cache files.
The newest KEEP_VERSIONS code versions are kept. Nothing changes when the user chose numba's cache place
(NUMBA_CACHE_DIR or NUMBA_CACHE_LOCATOR_CLASSES), and a cache folder that cannot be written falls back to
numba's in-tree one."""

from __future__ import annotations

import hashlib
import os
import shutil
from functools import cache
from pathlib import Path

import llvmlite.binding as llvm
from numba import njit
from numba.core import caching
from numba.core import config as numba_config
from numba.core.codegen import get_host_cpu_features

from .provenance import CORE_DIR, code_hash

__all__ = ["njit", "MachineCacheLocator", "cpu_key", "kernel_cache_dir", "use_machine_cache"]

KEEP_VERSIONS = 8  # code versions whose kernels stay on disk (~2 MB each)
# numba's default locators, in its order (numba.core.caching; listed in its "Notes on caching"): after ours.
NUMBA_LOCATORS = ("UserProvidedCacheLocator", "InTreeCacheLocator", "UserWideCacheLocator", "IPythonCacheLocator",
                  "ZipCacheLocator")


def machine_cache_root() -> Path:
    """$XDG_CACHE_HOME/batbot/numba (~/.cache/batbot/numba when XDG_CACHE_HOME is unset or empty)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "batbot" / "numba"


def cpu_key() -> str:
    """The CPU numba compiles for, as a folder name: its name and the first hex digits of a SHA-256 over the
    target triple, the name and the features (numba's NUMBA_CPU_NAME / NUMBA_CPU_FEATURES when set)."""
    name = numba_config.CPU_NAME or llvm.get_host_cpu_name()
    features = numba_config.CPU_FEATURES if numba_config.CPU_FEATURES is not None else get_host_cpu_features()
    digest = hashlib.sha256("\0".join((llvm.get_process_triple(), name, features)).encode()).hexdigest()
    return f"{name}-{digest[:10]}"


@cache
def kernel_cache_dir() -> Path:
    """This code version's folder of compiled kernels for this CPU (made on first use; older versions beyond
    KEEP_VERSIONS removed then)."""
    version = machine_cache_root() / code_hash()
    if not version.is_dir():
        version.mkdir(parents=True, exist_ok=True)
        _prune(version.parent, KEEP_VERSIONS)
    folder = version / cpu_key()
    folder.mkdir(exist_ok=True)
    return folder


def _prune(root: Path, keep: int) -> None:
    """Remove all but the `keep` most recently made version folders under `root` (a process still running an
    old version only compiles again on its next miss)."""
    try:
        versions = sorted((p for p in root.iterdir() if p.is_dir()), key=lambda p: p.stat().st_mtime, reverse=True)
    except OSError:  # (another process pruning at the same time)
        return
    for old in versions[keep:]:
        shutil.rmtree(old, ignore_errors=True)


class MachineCacheLocator(caching.InTreeCacheLocator):
    """numba's in-tree locator (the file's content hash as its stamp, its line as the disambiguator) with the
    cache folder moved to kernel_cache_dir(); only for files of batbot.core (others: numba's own locators)."""

    def __init__(self, py_func, py_file):
        super().__init__(py_func, py_file)
        folder = Path(py_file).resolve().parent.relative_to(CORE_DIR)  # (CORE_DIR is resolved)
        self._machine_path = str(kernel_cache_dir() / "core" / folder)

    def get_cache_path(self) -> str:
        return self._machine_path

    @classmethod
    def from_function(cls, py_func, py_file):
        """A locator for a kernel of batbot.core whose cache folder can be written, else None (numba then asks
        its next locator)."""
        if not Path(py_file).resolve().is_relative_to(CORE_DIR):
            return None
        try:
            return super().from_function(py_func, py_file)
        except (OSError, RuntimeError):  # (the cache root cannot be made, or there is no home to put it in)
            return None


def use_machine_cache() -> None:
    """Put MachineCacheLocator first in numba's locators, unless the user chose the cache's place (which includes
    a second call: the list is then set)."""
    if not (numba_config.CACHE_DIR or numba_config.CACHE_LOCATOR_CLASSES):
        ours = f"{MachineCacheLocator.__module__}.{MachineCacheLocator.__qualname__}"
        numba_config.CACHE_LOCATOR_CLASSES = ",".join((ours, *NUMBA_LOCATORS))


use_machine_cache()
