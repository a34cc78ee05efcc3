"""The compiled kernels' cache: once per machine and code version, wherever the checkout is (core/compile_cache.py).
Each case runs a fresh interpreter with its own cache home, compiling one small kernel."""

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from batbot.core.compile_cache import _prune, cpu_key
from batbot.core.provenance import code_hash
from batbot.core.world import servo_law

# Compile (or load) world.servo_law.minus_rotor_share, check its result, and print numba's cache hits and misses.
PROBE = """
import numpy as np
from batbot.core.world.servo_law import minus_rotor_share
out = np.empty(2)
minus_rotor_share(np.array([1.0, 2.0]), np.array([0.5, 0.25]), np.array([2.0, 4.0]), out)
assert out.tolist() == [0.0, 1.0], out
stats = minus_rotor_share.stats
print(sum(stats.cache_hits.values()), sum(stats.cache_misses.values()))
"""


def _probe(env_updates: dict) -> tuple[int, int]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_CACHE")}
    env.update(env_updates)
    done = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    hits, misses = map(int, done.stdout.split())
    return hits, misses


def _cached_files(root):
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*.nb[ic]"))


def test_a_kernel_is_compiled_once_into_the_machine_cache_and_loaded_from_it_after(tmp_path):
    home = tmp_path / "cache-home"
    assert _probe({"XDG_CACHE_HOME": str(home)}) == (0, 1)  # compiled, then written
    files = _cached_files(home)
    # The path holds the code version, the CPU and the folder inside core/, nothing of where this checkout is.
    assert files and all(f.startswith(f"batbot/numba/{code_hash()}/{cpu_key()}/core/world/servo_law.minus_rotor_share")
                          for f in files), files
    assert _probe({"XDG_CACHE_HOME": str(home)}) == (1, 0)  # the next process loads it


def test_another_cpu_target_gets_its_own_folder(tmp_path):
    """Nodes of a cluster sharing one home (or numba told to compile for a generic CPU) never share cache files."""
    home = tmp_path / "cache-home"
    assert _probe({"XDG_CACHE_HOME": str(home)}) == (0, 1)
    assert _probe({"XDG_CACHE_HOME": str(home), "NUMBA_CPU_NAME": "generic"}) == (0, 1)  # compiled again, apart
    folders = sorted({f.split("/")[3] for f in _cached_files(home)})
    assert len(folders) == 2 and cpu_key() in folders and any(f.startswith("generic-") for f in folders), folders


def test_numba_s_own_cache_dir_is_left_to_the_user(tmp_path):
    home, own = tmp_path / "cache-home", tmp_path / "numba-dir"
    assert _probe({"XDG_CACHE_HOME": str(home), "NUMBA_CACHE_DIR": str(own)}) == (0, 1)
    assert not home.exists()
    assert any(p.name.startswith("servo_law.minus_rotor_share") for p in own.rglob("*.nbi"))


def test_a_cache_home_that_cannot_be_written_falls_back_to_numba_s_own(tmp_path):
    blocked = tmp_path / "a-file"
    blocked.write_text("not a folder")
    hits, misses = _probe({"XDG_CACHE_HOME": str(blocked)})  # the kernel still runs, with numba's in-tree cache
    assert hits + misses == 1
    in_tree = Path(servo_law.__file__).parent / "__pycache__"  # (a hit can only have come from there)
    assert list(in_tree.glob("servo_law.minus_rotor_share-*.nbi"))


def test_only_the_newest_code_versions_are_kept(tmp_path):
    now = time.time()
    for age in range(5):
        folder = tmp_path / f"version{age}"
        folder.mkdir()
        os.utime(folder, (now - 100 * age, now - 100 * age))
    _prune(tmp_path, keep=3)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["version0", "version1", "version2"]


@pytest.mark.parametrize("keep", [0, 10])
def test_pruning_an_empty_or_small_cache_keeps_what_it_may(tmp_path, keep):
    (tmp_path / "only").mkdir()
    _prune(tmp_path, keep=keep)
    assert [p.name for p in tmp_path.iterdir()] == ([] if keep == 0 else ["only"])
