"""`batbot --help/--version/robot`: the printout, and one-line errors with exit code 2 on bad input."""

import subprocess

from cli_env import BATBOT, cli_env
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from batbot.core import __version__
from batbot.core.errors import InputError
from batbot.core.world.robot import load_limits


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*BATBOT, *args], capture_output=True, text=True, timeout=120,
                          env=cli_env(COLUMNS="120"))


def assert_one_line_error(proc: subprocess.CompletedProcess, *fragments: str) -> None:
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    for fragment in fragments:
        assert fragment in lines[0]


def test_version_and_help():
    assert run("--version").stdout.strip() == f"batbot {__version__}"
    proc = run("--help")
    assert proc.returncode == 0 and "robot" in proc.stdout


def test_robot_prints_joints_limits_masses_reach_and_bat():
    proc = run("robot", "--profile", "stock")
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    for fragment in ("J1 shoulder", "J4 elbow", "q5 virtual", "62.6", "26.8", "reach", "1.300 m",
                     "Bat: cylinder r = 0.050 m", "Moving mass", "-2.60 … +2.60"):
        assert fragment in out, fragment


def test_unknown_profile_is_one_line_exit_2():
    assert_one_line_error(run("robot", "--profile", "nosuch"), "nosuch", "paper", "stock")


def test_malformed_limits_file_is_one_line_exit_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "bad"\nposition_min = [1.0, 2.0]\n')
    assert_one_line_error(run("robot", "--profile", str(bad)), "position_min", "4 values")
    garbage = tmp_path / "garbage.toml"
    garbage.write_text("this is = = not toml")
    assert_one_line_error(run("robot", "--profile", str(garbage)), "not valid TOML")


def test_unknown_option_is_one_line_exit_2():
    assert_one_line_error(run("robot", "--bogus"), "--bogus")


def test_debug_shows_the_traceback():
    proc = run("robot", "--profile", "nosuch", "--debug")
    assert proc.returncode != 0 and "Traceback" in proc.stderr


STOCK = load_limits("stock").model_dump()


def _toml_value(value) -> str:
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if value != value:
            return "nan"
        return {float("inf"): "inf", float("-inf"): "-inf"}.get(value, repr(value))
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + " }"
    return repr(value)


def write_profile(path, fields: dict) -> None:
    path.write_text("".join(f"{k} = {_toml_value(v)}\n" for k, v in fields.items() if v is not None))


PRINTABLE = st.characters(min_codepoint=32, max_codepoint=126)
MALFORMED = st.one_of(st.text(PRINTABLE, max_size=5), st.integers(-5, 5).map(float),
                      st.just(-1.0), st.just(0.0),
                      st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=6),
                      st.just([1.0, 0.0, -1.0, 2.0]), st.just({"x": 1.0}), st.booleans())


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(field=st.sampled_from(sorted(STOCK) + ["unknown_field"]), value=MALFORMED)
def test_any_malformed_profile_field_is_an_input_error_naming_it(tmp_path, field, value):
    """A profile with one field replaced loads (if the value happens to be valid) or raises an
    InputError whose one line names the file and the field."""
    fields = dict(STOCK)
    fields[field] = value
    path = tmp_path / "profile.toml"
    write_profile(path, fields)
    try:
        load_limits(path)
    except InputError as exc:
        message = str(exc)
        assert "\n" not in message
        assert str(path) in message
        assert field in message or "position_min" in message or "q5" in message
