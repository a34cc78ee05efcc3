"""The README's Gymnasium example is true: its code block, run as it is in a fresh interpreter (the environment
inherited), prints the output the README shows under it."""

import re
import subprocess
import sys
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def _blocks_after(heading: str) -> tuple[str, str]:
    """The first python and the first text code block of the README's section `heading`."""
    text = README.read_text()
    section = text[text.index(heading):]
    section = section[:section.index("\n## ", 1)]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    shown = re.search(r"```text\n(.*?)```", section, re.S).group(1)
    return code, shown


def test_the_readme_gym_example_prints_what_the_readme_shows(tmp_path):
    code, shown = _blocks_after("## Step a trial (Gymnasium)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout == shown
