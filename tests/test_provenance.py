"""Rows know the code that computed them (core/provenance.py)."""

import subprocess

import pytest

from batbot.core import provenance  # the module: the tests point its paths at a scratch tree


def git(root, *args):
    subprocess.run(["git", *args], cwd=root, check=True, capture_output=True,
                   env={"GIT_AUTHOR_NAME": "t", "GIT_AUTHOR_EMAIL": "t@t", "GIT_COMMITTER_NAME": "t",
                        "GIT_COMMITTER_EMAIL": "t@t", "PATH": "/usr/bin:/bin"})


@pytest.fixture
def tree(tmp_path, monkeypatch):
    """A git checkout shaped like batbot's: core/, data/robot/, reports/, with one commit."""
    for rel, text in (("core/a.py", "x = 1\n"), ("data/robot/r.toml", "m = 1\n"), ("reports/r.md", "# r\n"),
                      ("data/configs/c.toml", "n = 1\n")):
        path = tmp_path / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    git(tmp_path, "init", "-q")
    git(tmp_path, "add", ".")
    git(tmp_path, "commit", "-q", "-m", "init")
    monkeypatch.setattr(provenance, "CORE_DIR", tmp_path / "core")
    monkeypatch.setattr(provenance, "ROBOT_DATA_DIR", tmp_path / "data" / "robot")
    provenance.git_commit.cache_clear()
    provenance.code_hash.cache_clear()
    yield tmp_path
    provenance.git_commit.cache_clear()
    provenance.code_hash.cache_clear()


def fresh(fn):
    fn.cache_clear()
    return fn()


def test_a_tree_dirtied_only_by_outputs_is_clean(tree):
    clean, code = fresh(provenance.git_commit), fresh(provenance.code_hash)
    assert "+dirty" not in clean and len(clean) == 40
    (tree / "reports" / "r.md").write_text("# regenerated\n")  # the run's own outputs
    (tree / "data" / "configs" / "c.toml").write_text("n = 2\n")  # configs are hashed into trial ids instead
    (tree / "reports" / "new.png").write_bytes(b"png")
    assert fresh(provenance.git_commit) == clean
    assert fresh(provenance.code_hash) == code


@pytest.mark.parametrize("rel", ["core/a.py", "data/robot/r.toml", "core/new.py"])
def test_a_changed_code_file_is_dirty_and_changes_the_hash(tree, rel):
    code = fresh(provenance.code_hash)
    (tree / rel).write_text("changed = True\n")
    assert fresh(provenance.git_commit).endswith("+dirty")
    assert fresh(provenance.code_hash) != code


def test_every_row_names_its_code(robot):
    from batbot.core.config import load_config
    from batbot.core.experiments.trial import Throw, row_header
    from batbot.core.throws.aiming import generate_throws

    cfg = load_config()
    throw = Throw.from_row(generate_throws(cfg.throws, cfg.ball, 1, 0).iloc[0].to_dict())
    header = row_header(cfg, throw, 0)
    assert header["code_hash"] == provenance.code_hash() and len(header["code_hash"]) == 12
    assert header["git_commit"] == provenance.git_commit() and header["batbot_version"]
