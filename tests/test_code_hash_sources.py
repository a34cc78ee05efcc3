"""The code hash covers the sources that compute a row (core/provenance.py): batbot.core's Python and the robot
description (data/robot's .urdf and .toml, nested folders too), and nothing that cannot
change a row. Run on a scratch tree (CORE_DIR and ROBOT_DATA_DIR pointed at it, the cache cleared), so the real
tree is never touched; the expected hash is computed here by hand from the documented recipe."""

import hashlib
from pathlib import Path

import pytest

from batbot.core import provenance

TREE = {  # a tree shaped like batbot's: relative path -> content
    "core/__init__.py": "x = 1\n",
    "core/planning/tick.py": "y = 2\n",
    "core/planning/old_glue.cpp": "int f() { return 1; }\n",
    "data/robot/arm.urdf": "<robot name='wam'/>\n",
    "data/robot/arm.toml": "mass = 1.0\n",
    "data/robot/limits/paper.toml": "torque = [1, 2]\n",
    "core/README.md": "# notes\n",
    "core/planning/notes.txt": "scratch\n",
    "core/__pycache__/tick.cpython-311.pyc": "bytecode",
    "data/robot/README.md": "# the robot\n",
    "data/robot/mesh.stl": "solid\n",
    "data/configs/paper.toml": "seed = 1\n",
    "tests/test_a.py": "def test(): pass\n",
    "README.md": "# batbot\n",
}
HASHED = ["core/__init__.py", "core/planning/tick.py", "data/robot/arm.toml",
          "data/robot/arm.urdf", "data/robot/limits/paper.toml"]


@pytest.fixture
def tree(tmp_path, monkeypatch):
    root = tmp_path / "batbot"
    for rel, text in TREE.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    monkeypatch.setattr(provenance, "CORE_DIR", root / "core")
    monkeypatch.setattr(provenance, "ROBOT_DATA_DIR", root / "data" / "robot")
    provenance.code_hash.cache_clear()
    yield root
    provenance.code_hash.cache_clear()


def fresh_hash() -> str:
    provenance.code_hash.cache_clear()
    return provenance.code_hash()


def by_hand(root: Path, files: list[str]) -> str:
    """The documented recipe: SHA-256 over each file's path relative to the tree's root (posix), a NUL, its
    bytes and a NUL, in sorted path order; the first 12 hex digits."""
    digest = hashlib.sha256()
    for rel in sorted(files):
        digest.update(rel.encode() + b"\0" + (root / rel).read_bytes() + b"\0")
    return digest.hexdigest()[:12]


def test_the_code_files_are_the_python_sources_and_the_robot_description(tree):
    assert provenance.code_files() == sorted(tree / rel for rel in HASHED)


def test_the_hash_is_the_documented_recipe_over_those_files(tree):
    h = fresh_hash()
    assert h == by_hand(tree, HASHED)
    assert len(h) == 12 and int(h, 16) >= 0


@pytest.mark.parametrize("rel", ["data/robot/arm.urdf", "data/robot/arm.toml", "data/robot/limits/paper.toml",
                                 "core/planning/tick.py"])
def test_a_changed_source_changes_the_hash(tree, rel):
    """One byte more in a Python source, the URDF or a robot TOML (nested too) gives another hash."""
    before = fresh_hash()
    path = tree / rel
    path.write_text(path.read_text() + " ")
    assert fresh_hash() != before


@pytest.mark.parametrize("rel", ["core/planning/new.py", "data/robot/extra.urdf", "data/robot/limits/fast.toml",
                                 "core/world/new.py"])
def test_a_new_source_changes_the_hash(tree, rel):
    before = fresh_hash()
    (tree / rel).parent.mkdir(parents=True, exist_ok=True)
    (tree / rel).write_text("new\n")
    assert fresh_hash() != before


@pytest.mark.parametrize("rel", ["core/README.md", "core/planning/notes.txt", "core/planning/old_glue.cpp",
                                 "core/__pycache__/tick.cpython-311.pyc", "data/robot/README.md",
                                 "data/robot/mesh.stl", "data/configs/paper.toml", "tests/test_a.py", "README.md"])
def test_a_changed_file_outside_the_sources_keeps_the_hash(tree, rel):
    """Docs, bytecode, a stray C++ file (batbot compiles none), other files in data/robot, the experiment configs,
    tests: not part of the hash."""
    before = fresh_hash()
    (tree / rel).write_text("changed entirely\n")
    (tree / "tests" / "test_new.py").write_text("def test_new(): pass\n")
    (tree / "data" / "configs" / "sweep.toml").write_text("n = 2\n")
    assert fresh_hash() == before


def test_a_renamed_source_changes_the_hash(tree):
    """The paths are hashed with the contents: the same bytes under another name are other code."""
    before = fresh_hash()
    (tree / "core/planning/tick.py").rename(tree / "core/planning/tick2.py")
    assert fresh_hash() != before


def test_moving_bytes_between_two_files_changes_the_hash(tree):
    """The separators keep file boundaries: 'ab' + 'c' is not 'a' + 'bc'."""
    (tree / "data/robot/arm.toml").write_text("ab")
    (tree / "data/robot/arm.urdf").write_text("c")
    before = fresh_hash()
    (tree / "data/robot/arm.toml").write_text("a")
    (tree / "data/robot/arm.urdf").write_text("bc")
    assert fresh_hash() != before


def test_a_directory_named_like_a_robot_file_is_not_read(tree):
    """Only files count in data/robot (a folder named x.toml holds nothing to hash by itself)."""
    before = fresh_hash()
    (tree / "data/robot/old.toml").mkdir()
    assert fresh_hash() == before


def test_without_a_robot_folder_the_core_sources_alone_are_hashed(tree, monkeypatch):
    """An installed tree without data/robot: the hash is over core's sources only."""
    monkeypatch.setattr(provenance, "ROBOT_DATA_DIR", tree / "nowhere")
    assert fresh_hash() == by_hand(tree, [r for r in HASHED if r.startswith("core/")])


def test_the_hash_is_cached_until_cleared(tree):
    """Once per process: a change is seen only after cache_clear (the tests clear it; a run never does)."""
    before = fresh_hash()
    (tree / "core/__init__.py").write_text("x = 2\n")
    assert provenance.code_hash() == before
    assert fresh_hash() != before
