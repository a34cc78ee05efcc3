"""`batbot plan`: one swing without physics, its margins and its plot; bad options give exit 2."""

import subprocess

from cli_env import BATBOT, cli_env


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*BATBOT, *args], capture_output=True, text=True, timeout=120,
                          env=cli_env(COLUMNS="150"))


def test_plan_prints_margins_and_writes_the_plot(tmp_path):
    out = tmp_path / "plan.png"
    proc = run("plan", "--variant", "ruckig", "--move", "0,0,0.1", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    for fragment in ("ruckig plan", "peak |τ| / τ_max", "J4", "bat speed: peak", "Ruckig lateness"):
        assert fragment in proc.stdout, fragment
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plan_refuses_a_point_out_of_reach_under_the_wait_policy(tmp_path):
    config = tmp_path / "wait.toml"
    config.write_text('[planner]\nstart_policy = "wait"\n')
    proc = run("plan", "--point", "1.5,0,0", "--config", str(config), "--out", str(tmp_path / "never.png"))
    assert proc.returncode == 1 and "out_of_zone" in proc.stderr and "beyond the elbow's reach" in proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "never.png").exists()


def test_plan_clamps_a_point_out_of_reach_under_the_commit_policy(tmp_path):
    """The default policy swings toward the farthest point on the line to the nominal one that has a plan, and
    says how far it moved the point and why."""
    proc = run("plan", "--point", "1.5,0,0", "--out", str(tmp_path / "clamped.png"))
    assert proc.returncode == 0, proc.stderr
    assert "clamped" in proc.stdout and "out_of_zone" in proc.stdout and (tmp_path / "clamped.png").exists()


def test_plan_bad_options_are_one_line_exit_2(tmp_path):
    for args, fragment in ((["--point", "1,2"], "--point"), (["--variant", "cubic"], "--variant"),
                           (["--move", "a,b,c"], "--move"), (["--config", str(tmp_path / "no.toml")], "config")):
        proc = run("plan", *args)
        assert proc.returncode == 2, (args, proc.stderr)
        assert len(proc.stderr.strip().splitlines()) == 1 and fragment in proc.stderr
