"""Malformed input at every entry point: one line naming the field, exit code 2, no traceback."""

import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from batbot.cli.main import app
from batbot.core.config import ExperimentConfig, load_config
from batbot.core.errors import InputError
from batbot.core.experiments.sweep import load_spec

PRINTABLE = st.characters(min_codepoint=32, max_codepoint=126, exclude_characters='"\\')
JUNK = st.one_of(st.text(PRINTABLE, max_size=6), st.integers(-10**6, 10**6), st.just(-1.0), st.just(1e9),
                 st.floats(allow_nan=True, allow_infinity=True), st.booleans(),
                 st.lists(st.one_of(st.floats(-5, 5), st.text(PRINTABLE, max_size=2)), max_size=6),
                 st.just({"x": 1}))


def toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value + '"'
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {toml_value(v)}" for k, v in value.items() if v is not None) + " }"
    raise TypeError(value)


def to_toml(data: dict) -> str:
    """Top-level keys, then one [table] per nested dict (inline tables deeper down)."""
    def line(k, v) -> str:
        return f'"{k}" = {toml_value(v)}' if "." in k else f"{k} = {toml_value(v)}"

    lines = [line(k, v) for k, v in data.items() if v is not None and not isinstance(v, dict)]
    for key, table in data.items():
        if isinstance(table, dict):
            lines.append(f"[{key}]")
            lines += [line(k, v) for k, v in table.items() if v is not None]
    return "\n".join(lines) + "\n"


def leaf_paths(data: dict, prefix=()) -> list[tuple[str, ...]]:
    out = []
    for key, value in data.items():
        if isinstance(value, dict) and value:
            out += leaf_paths(value, (*prefix, key))
        else:
            out.append((*prefix, key))
    return out


BASE = ExperimentConfig().model_dump(mode="json")
PATHS = [p for p in leaf_paths(BASE) if len(p) <= 3]


def replaced(data: dict, path: tuple[str, ...], value) -> dict:
    out = {k: (replaced(v, path[1:], value) if k == path[0] and len(path) > 1 else v) for k, v in data.items()}
    if len(path) == 1:
        out[path[0]] = value
    return out


def assert_one_line_naming(exc: InputError, source: str, names: tuple[str, ...]) -> None:
    message = str(exc)
    assert "\n" not in message and source in message
    assert any(name in message for name in names), (names, message)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(path=st.sampled_from(PATHS), value=JUNK)
def test_any_malformed_config_field(tmp_path, path, value):
    section = {path[0]: replaced(BASE[path[0]], path[1:], value)} if len(path) > 1 else {path[0]: value}
    file = tmp_path / "c.toml"
    file.write_text(to_toml(section))
    try:
        load_config(file)
    except InputError as exc:
        assert_one_line_naming(exc, str(file), path)


SPEC = {"name": "p", "config": "paper", "seed": 1, "log": "none", "throws": {"n": 3},
        "grid": {"planner.variant": ["quintic", "ruckig"]}}


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(key=st.sampled_from(["name", "config", "seed", "log", "throws.n", "grid.planner.variant",
                            "grid.vision.latency_ms", "grid.nosuch.field", "extra"]), value=JUNK)
def test_any_malformed_sweep_spec_field(tmp_path, key, value):
    spec = {k: (dict(v) if isinstance(v, dict) else v) for k, v in SPEC.items()}
    head, _, rest = key.partition(".")
    if rest:
        spec[head][rest] = value if head == "throws" else (value if isinstance(value, list) else [value])
    else:
        spec[head] = value
    file = tmp_path / "s.toml"
    file.write_text(to_toml(spec))
    try:
        load_spec(file)
    except InputError as exc:
        assert_one_line_naming(exc, "", (head, rest.split(".")[-1] if rest else head, "grid"))


RUNNER = CliRunner()
OPTIONS = {
    "simulate": {"--n": ["0", "-3", "x", "1e9"], "--seed": ["-1", "s"], "--log": None, "--variant": None,
                 "--estimator": None, "--config": ["/nonexistent.toml"]},
    "throws": {"--n": ["0", "-1", "many"], "--out": ["t.xlsx", "t"], "--seed": ["-5"]},
    "plan": {"--point": None, "--move": None, "--variant": None},
    "sweep": {"--log": None, "--workers": ["-1", "x"]},
}
VALID = {"--log": {"all", "summary", "none", "failures"}, "--variant": {"quintic", "septic", "ruckig"},
         "--estimator": {"rls", "kalman"}}
VECTORS = {"--point", "--move"}  # three comma-separated numbers (m): any that parse are valid


def is_valid(option: str, value: str) -> bool:
    """Whether the CLI accepts `value` for `option` (the text values the test must not draw as bad)."""
    if option in VECTORS:
        parts = value.split(",")
        try:
            return len(parts) == 3 and all(math.isfinite(float(p)) for p in parts)
        except ValueError:
            return False
    return value in VALID.get(option, ())


@settings(max_examples=120, deadline=None)
@given(data=st.data())
def test_any_bad_cli_option_is_one_line_exit_2(data):
    command = data.draw(st.sampled_from(sorted(OPTIONS)))
    option = data.draw(st.sampled_from(sorted(OPTIONS[command])))
    choices = OPTIONS[command][option]
    if choices is None:
        value = data.draw(st.text(PRINTABLE, min_size=1, max_size=8).filter(
            lambda v: not is_valid(option, v) and not v.startswith("-")))
    else:
        value = data.draw(st.sampled_from(choices))
    args = [command, *(["smoke"] if command == "sweep" else []), option, value]
    result = RUNNER.invoke(app, args)
    assert result.exit_code == 2, (args, result.output)
    assert "Traceback" not in result.output
    assert len([line for line in result.output.strip().splitlines() if line.strip()]) == 1, result.output
