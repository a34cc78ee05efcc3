"""Experiment configs: the paper's defaults, and one clear InputError per bad field."""

import pytest

from batbot.core.config import DEFAULT_CONFIG, ExperimentConfig, load_config
from batbot.core.errors import InputError


def test_paper_config_carries_the_papers_numbers():
    cfg = load_config()
    p = cfg.planner
    assert p.hit_time == 0.23
    assert p.end_velocity == [1.5, 0.0, -1.0, 1.5]
    assert p.end_acceleration == [1.5, 0.0, -2.0, 2.5]
    assert p.follow_through_time == 0.6
    assert cfg.robot_profile == "paper"
    assert load_config(DEFAULT_CONFIG) == cfg == ExperimentConfig()  # the file and the defaults agree


@pytest.mark.parametrize(("section", "line", "fragments"), [
    ("planner", "hit_time = -1", ["planner.hit_time", "greater than 0.02"]),
    ("planner", "end_velocity = [1, 2]", ["planner.end_velocity", "4 values"]),
    ("planner", "end_velocity = [1.5, 0.3, -1.0, 1.5]", ["q2", "must be 0"]),
    ("planner", "variant = \"cubic\"", ["planner.variant", "cubic"]),
    ("planner", "start_posture = [0, 0, \"a\", 0]", ["planner.start_posture", "a"]),
    ("planner", "wobble = 3", ["planner.wobble", "Extra inputs"]),
])
def test_bad_field_is_one_input_error_naming_it(tmp_path, section, line, fragments):
    path = tmp_path / "c.toml"
    path.write_text(f"[{section}]\n{line}\n")
    with pytest.raises(InputError) as err:
        load_config(path)
    message = str(err.value)
    assert "\n" not in message and str(path) in message
    for fragment in fragments:
        assert fragment in message


def test_missing_and_unparsable_files(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        load_config(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[planner\n")
    with pytest.raises(InputError, match="not valid TOML"):
        load_config(bad)
