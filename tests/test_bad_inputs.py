"""Malformed inputs from an outside review, each refused as one line on stderr that names the field and the value,
exit code 2 and no traceback; and what the CLI does with warnings (one line each; folded into an error line), Dask's
log lines (silent) and its progress bars (nothing on a stderr that is not a terminal).

The CLI runs as a subprocess with the test run's environment; one tiny `batbot simulate` run (2 trials, summary logs)
is shared by the module, and the bad files are derived from it with batbot's own writers."""

import os
import subprocess
import sys

import pandas as pd
import pytest
from cli_env import BATBOT, cli_env

from batbot.core.errors import InputError
from batbot.core.experiments.rows import ERROR_COLUMNS, IDENTITY, MEASURED, OUTCOME, SWEEP
from batbot.core.experiments.runs import write_results
from batbot.core.reporting.reproduction import load_results


def run(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([*BATBOT, *map(str, args)], capture_output=True, text=True, timeout=300, cwd=cwd,
                          env=cli_env())


def one_line_error(proc: subprocess.CompletedProcess, *fragments: str) -> str:
    """The one stderr line of a refused command, holding every fragment."""
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    return lines[0]


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    """A `batbot simulate` run: (folder, its results). Its stderr is empty: no progress bar on a pipe, no blank
    line after it (rich's Progress ends a bar on a non-terminal with one)."""
    out = tmp_path_factory.mktemp("sim") / "run"
    proc = run("simulate", "--n", "2", "--log", "summary", "--image-rate", "0", "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    return out, pd.read_parquet(out / "results.parquet")


def results_dir(tmp_path, frame: pd.DataFrame, name: str = "bad"):
    """A run folder holding `frame` as results.parquet, written by the real writer."""
    folder = tmp_path / name
    write_results(frame, folder / "results.parquet", {"seed": 0})
    return folder


def error_rows(frame: pd.DataFrame) -> list[dict]:
    """The rows of `frame` as the trials' error rows would be: the identity and outcome columns only."""
    return [{**{c: row[c] for c in ERROR_COLUMNS}, "outcome": "error", "hit": False, "contact": False,
             "swung": False, "error": "RuntimeError: boom"} for row in frame.to_dict("records")]


# ---------------------------------------------------------------------------------------- 1. report's results file

@pytest.mark.parametrize(("case", "fragments"), [
    ("missing", ["results.parquet: column outcome: is missing", "every identity and outcome column"]),
    ("outcome dtype", ["column hit: has type large_string; allowed: bool"]),
    ("measured dtype", ["column bat_speed_at_contact: has type large_string; allowed: number"]),
    ("no rows", ["results.parquet: holds 0 trials"]),
    ("not parquet", ["results.parquet: not a readable Parquet file", "magic bytes"]),
    ("empty file", ["results.parquet: not a readable Parquet file", "0 bytes"]),
])
def test_report_refuses_a_results_file_off_the_row_schema(sim, tmp_path, case, fragments):
    frame = sim[1]
    folder = tmp_path / "bad"
    if case == "missing":
        results_dir(tmp_path, frame.drop(columns=["outcome"]))
    elif case == "outcome dtype":
        results_dir(tmp_path, frame.assign(hit=frame.hit.map({True: "yes", False: "no"})))
    elif case == "measured dtype":
        results_dir(tmp_path, frame.assign(bat_speed_at_contact="fast"))
    elif case == "no rows":
        results_dir(tmp_path, frame.iloc[:0])
    else:
        folder.mkdir()
        (folder / "results.parquet").write_bytes(os.urandom(300) if case == "not parquet" else b"")
    one_line_error(run("report", folder, "--out", tmp_path / "report"), *fragments)
    assert not (tmp_path / "report" / "report.md").exists()


def test_results_as_the_writers_write_them_pass(sim, tmp_path):
    """What simulate and sweep write passes: an integer MEASURED column widened to float by an error row, a
    boolean one all-null, a run whose every trial failed (no MEASURED columns at all: they come back all missing),
    results of older code without a newer MEASURED column, a sweep's own and cond.* columns."""
    frame = sim[1]
    assert load_results(sim[0]).shape[0] == 2
    mixed = pd.DataFrame([*frame.to_dict("records"), *error_rows(frame)])
    assert mixed.refusal_joint.dtype == float
    sweep = {"sweep": "s", "condition": "all", "speed": 7.0, "spin": 0.0, "cond.planner.variant": "quintic",
             "cond.sim.seedless": True}
    for name, rows in {"mixed": mixed, "all errors": pd.DataFrame(error_rows(frame)),
                       "older": frame.drop(columns=["exit_speed", "cross_in_zone"]),
                       "unknown crossing": frame.assign(cross_in_zone=None), "sweep": mixed.assign(**sweep)}.items():
        loaded = load_results(results_dir(tmp_path, rows, name.replace(" ", "_")))
        assert set(MEASURED) <= set(loaded.columns), name
        assert len(loaded) == len(rows), name
    assert set(SWEEP) <= set(loaded.columns)


def test_only_identity_and_outcome_columns_are_required(sim, tmp_path):
    """Each IDENTITY and OUTCOME column is required; a MEASURED or SWEEP column of a wrong dtype is refused too."""
    frame = sim[1]
    for column in (*IDENTITY, *OUTCOME):
        with pytest.raises(InputError, match=f"column {column}: is missing"):
            load_results(results_dir(tmp_path, frame.drop(columns=[column]), column))
    with pytest.raises(InputError, match="column condition: has type int64; allowed: string"):
        load_results(results_dir(tmp_path, frame.assign(condition=3), "condition"))
    with pytest.raises(InputError, match=r"column refusal_joint: has type large_string; allowed: integer \(or float"):
        load_results(results_dir(tmp_path, frame.assign(refusal_joint="two"), "joint"))


# ---------------------------------------------------------------------------------------- 2. report --include

@pytest.mark.parametrize(("make", "fragment"), [
    (None, "--include: '{x}' is not an existing folder"),
    ("file", "--include: '{x}' is a file, not a folder"),
    ("folder", "--include: '{x}' holds neither comparison.json nor any .png figure"),
])
def test_report_refuses_an_include_that_is_no_folder_of_outputs(sim, tmp_path, make, fragment):
    extra = tmp_path / "extra"
    if make == "file":
        extra.write_text("not a folder")
    elif make == "folder":
        extra.mkdir()
    one_line_error(run("report", sim[0], "--include", extra, "--out", tmp_path / "report"),
                   fragment.format(x=extra))


# ---------------------------------------------------------------------------------------- 3. export of bad logs

@pytest.fixture(scope="module")
def whole_log(sim) -> bytes:
    return next((sim[0] / "logs").glob("*.mcap")).read_bytes()


@pytest.mark.parametrize(("kind", "fmt", "fragments"), [
    ("random", "parquet", ["not an MCAP file: it does not begin with MCAP's magic bytes"]),
    ("empty", "parquet", ["not an MCAP file: it is empty (0 bytes)"]),
    ("magic only", "parquet", ["holds no ticks of a trial, cut short after 8 bytes (no MCAP footer)",
                               "(warning: ", "truncated or corrupt MCAP"]),
    ("first bytes", "parquet", ["holds no ticks of a trial, cut short after 300 bytes"]),
    ("random", "lerobot", ["not an MCAP file"]),
    ("magic only", "lerobot", ["not a whole trial log"]),
])
def test_export_refuses_a_log_that_is_not_mcap_or_holds_no_ticks(whole_log, tmp_path, kind, fmt, fragments):
    log = tmp_path / "run" / "logs" / "t.mcap"
    log.parent.mkdir(parents=True)
    log.write_bytes({"random": os.urandom(500), "empty": b"", "magic only": whole_log[:8],
                     "first bytes": whole_log[:300]}[kind])
    out = tmp_path / ("d.parquet" if fmt == "parquet" else "lerobot")
    one_line_error(run("export", log.parents[1], "--format", fmt, "--out", out), str(log), *fragments)
    assert not out.is_file() and not (out / "meta").exists()


# ---------------------------------------------------------------------------------------- 4. warnings, Dask's logs

def test_a_warning_is_one_line_and_its_detail_shows_with_debug(whole_log, tmp_path):
    """A log cut short but holding ticks exports with batbot's warning as one line (no source line); --debug shows
    Python's own warning with its detail."""
    log = tmp_path / "run" / "logs" / "t.mcap"
    log.parent.mkdir(parents=True)
    log.write_bytes(whole_log[:-100])
    proc = run("export", log.parents[1], "--out", tmp_path / "d.parquet")
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.splitlines() == [proc.stderr.strip()]
    assert proc.stderr.startswith(f"batbot: warning: {log}: truncated or corrupt MCAP; kept the ")
    proc = run("export", log.parents[1], "--out", tmp_path / "e.parquet", "--debug")
    assert proc.returncode == 0 and "BatbotWarning: " in proc.stderr, proc.stderr


def test_dask_log_lines_are_silent_without_debug():
    """The CLI's entry sets Dask's loggers to critical before distributed is imported (a sweep imports it lazily)."""
    code = ("from batbot.cli.main import _quiet_dask\nwith _quiet_dask():\n import logging, distributed\n "
            "logging.getLogger('distributed.worker').warning('Task cancelled')\n "
            "logging.getLogger('distributed.client').error('lost')")
    env = {k: v for k, v in cli_env().items() if k != "DASK_LOGGING"}
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr


def test_a_progress_bar_writes_nothing_to_a_stderr_that_is_not_a_terminal(capsys):
    from batbot.cli.common import progress_bar

    with progress_bar("trials") as bar:
        task = bar.add_task("trials", total=2)
        bar.update(task, completed=2)
    assert capsys.readouterr().err == ""


# ---------------------------------------------------------------------------------------- 5. option values

@pytest.mark.parametrize("args", [
    ["bench", "--swings", "x"], ["bench", "--trials", "0"], ["throws", "--n", "0"], ["throws", "--seed", "-1"],
    ["estimate", "--n", "many"], ["estimate", "--seed", "1.5"], ["simulate", "--n", "0"], ["simulate", "--seed", "-1"],
    ["simulate", "--image-rate", "fast"], ["sweep", "smoke", "--workers", "two"], ["sweep", "smoke", "--workers", "-1"],
    ["sweep", "smoke", "--image-rate", "x"], ["sweep", "smoke", "--connect-timeout", "0"],
])
def test_a_bad_option_value_is_named_with_what_is_allowed(args):
    option, value = args[-2:]
    line = one_line_error(run(*args), f"{option}: {value!r} is not allowed; use a ")
    assert line.endswith(("number", "or more")) or " from " in line


@pytest.mark.parametrize(("args", "fragments"), [
    (["export", ".", "--images=x"], ["'--images' does not take a value", "'--images=x'"]),
    (["plan", "--point", "0.5,,0.1,0.2"], ["--point: '0.5,,0.1,0.2' is not 3 comma-separated numbers"]),
    (["simulate", "--config", "."], ["config: '.' is a folder; give a .toml file"]),
])
def test_other_bad_options_name_the_value(args, fragments):
    one_line_error(run(*args), *fragments)


# ---------------------------------------------------------------------------------------- 6. sweep spec paths

@pytest.mark.parametrize(("make", "given", "fragment"), [
    ("folder", "some_folder", "'some_folder' is a folder"),
    ("folder", "d.toml", "'d.toml' is a folder"),
    ("file", "notes.txt", "'notes.txt' is not a .toml file"),
    (None, "nope", "'nope' does not exist and is not a shipped name"),
    (None, "sub/paper", "'sub/paper' does not exist and is not a shipped name"),
    (None, "nope.toml", "'nope.toml' does not exist;"),
])
def test_load_spec_names_the_path_and_what_it_is(tmp_path, monkeypatch, make, given, fragment):
    from batbot.core.experiments.sweep import load_spec

    monkeypatch.chdir(tmp_path)
    if make == "folder":
        (tmp_path / given).mkdir()
    elif make == "file":
        (tmp_path / given).write_text("notes")
    with pytest.raises(InputError) as info:
        load_spec(given)
    text = str(info.value)
    assert info.value.field == "spec" and fragment in text and "\n" not in text
    assert text.endswith("or a shipped name: breaking, breaking-policy, faults, mismatch, paper, paper-printed, "
                         "pareto, replan, restitution, smoke, timing")


def test_sweep_of_a_folder_is_one_line(tmp_path):
    (tmp_path / "some_folder").mkdir()
    one_line_error(run("sweep", "some_folder/", "--workers", "0", cwd=tmp_path),
                   "spec: 'some_folder' is a folder; give a sweep spec (.toml file) or a shipped name: ")


# ---------------------------------------------------------------------------------------- 7. silently accepted

@pytest.mark.parametrize(("which", "fragment"), [
    ("swing,,zone", "'swing,,zone' has an empty item (item 2)"), ("swing,", "'swing,' has an empty item (item 2)"),
    ("swing,swing", "'swing,swing' names 'swing' twice"),
    ("swing,zones", "'swing,zones' is not allowed ('zones' is not an analysis)"),
])
def test_analyze_refuses_an_empty_repeated_or_unknown_item(tmp_path, which, fragment):
    one_line_error(run("analyze", "--which", which, "--quick", "--out", tmp_path / "a"), f"--which: {fragment}")
    assert not (tmp_path / "a").exists()


def test_plan_refuses_an_out_that_is_no_image_and_writes_the_format_of_its_suffix(tmp_path):
    one_line_error(run("plan", "--out", tmp_path / "x.txt"), f"--out: '{tmp_path / 'x.txt'}' does not end in an "
                   "image suffix; use ", ".png", ".pdf", ".svg")
    assert not (tmp_path / "x.txt").exists()
    proc = run("plan", "--out", tmp_path / "plan.svg")
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "plan.svg").read_text().startswith("<?xml")


def test_a_boolean_spin_in_a_throw_file_is_one_line(tmp_path):
    proc = run("throws", "--n", "2", "--out", tmp_path / "t.csv")
    assert proc.returncode == 0, proc.stderr
    frame = pd.read_csv(tmp_path / "t.csv").assign(spin_x=[True, False])
    frame.to_csv(tmp_path / "bad.csv", index=False)
    one_line_error(run("simulate", "--throws", tmp_path / "bad.csv", "--log", "none", "--out", tmp_path / "run"),
                   f"{tmp_path / 'bad.csv'}: row 1, column spin_x: True is a boolean, not a number (in rad/s)")
    assert not (tmp_path / "run" / "results.parquet").exists()
