"""The README's quick start runs as written (it is the user's manual's first example)."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_the_quick_start_runs_as_written(capsys):
    block = re.search(r"## Quick start\n\n```python\n(.*?)```", README.read_text(), re.S)
    assert block, "README.md has a '## Quick start' section with a python block"
    exec(compile(block.group(1), "README.md quick start", "exec"), {})
    assert "(4, 64, 64) uint8" in capsys.readouterr().out
