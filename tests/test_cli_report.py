"""`batbot report` and `batbot export` from the command line, on a small sweep with logs."""

import subprocess

import pytest
from cli_env import BATBOT, cli_env

ENV = cli_env()
SPEC = """name = "report-test"
config = "paper"
seed = 8
log = "all"
[throws]
n = 3
[grid]
"planner.variant" = ["quintic", "ruckig"]
"""


def run(*args):
    return subprocess.run([*BATBOT, *args], capture_output=True, text=True, timeout=600, env=ENV)


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("rep")
    spec = tmp / "spec.toml"
    spec.write_text(SPEC)
    proc = run("sweep", str(spec), "--out", str(tmp / "run"), "--workers", "0")
    assert proc.returncode == 0, proc.stderr
    return tmp / "run"


def test_report_has_the_comparison_the_paper_table_and_figures(sweep_dir, tmp_path):
    proc = run("report", str(sweep_dir), "--out", str(tmp_path / "report"))
    assert proc.returncode == 0, proc.stderr
    md = (tmp_path / "report" / "report.md").read_text()
    for fragment in ("Success rate", "Wilson", "Paired comparison", "McNemar", "Paper vs batbot", "over 90 %",
                     "Fig. 9"):
        assert fragment in md, fragment
    html = (tmp_path / "report" / "report.html").read_text()
    assert html.count('src="data:image/png;base64,') >= 5


def test_export_cli(sweep_dir, tmp_path):
    proc = run("export", str(sweep_dir), "--out", str(tmp_path / "d.parquet"))
    assert proc.returncode == 0 and "6 trials" in proc.stdout, proc.stderr


def test_report_and_export_refuse_a_folder_without_results(tmp_path):
    for args in (["report", str(tmp_path)], ["export", str(tmp_path)]):
        proc = run(*args)
        assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
