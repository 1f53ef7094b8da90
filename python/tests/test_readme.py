"""The README's Python example runs as written (on the mini suite it names)."""

import contextlib
import io
import os
import re

from conftest import ROOT


def test_the_readme_example_runs(mini, tmp_path):
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## From Python") :]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    (tmp_path / "suite").symlink_to(mini)
    out = io.StringIO()
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        with contextlib.redirect_stdout(out):
            exec(compile(code, "README.md", "exec"), {})
    finally:
        os.chdir(cwd)
    lines = out.getvalue().splitlines()
    assert len(lines) == 21, lines  # 20 frames, then the scores
    assert lines[0].startswith("0 (") and lines[0].endswith(" Ok")
