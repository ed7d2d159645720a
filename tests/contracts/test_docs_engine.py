"""The force-term walkthrough of docs/performance.md runs and prints what the doc says."""

from __future__ import annotations

import contextlib
import io
import pathlib
import re

DOC = pathlib.Path(__file__).parents[2] / "docs" / "performance.md"


def test_adding_a_force_term_walkthrough_runs():
    text = DOC.read_text()
    section = text[text.index("### Adding a force term"):]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    expected = re.search(r"Output:\n\n```\n(.*?)```", section, re.S).group(1)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, str(DOC), "exec"), {"__name__": "docs"})
    assert out.getvalue() == expected
