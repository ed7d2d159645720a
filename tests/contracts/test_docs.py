"""Docs that cannot go stale: every fenced code block of README.md and docs/*.md runs here, or is
marked as not run.

* ```` ```python ```` blocks are executed (in a fresh namespace, in a temporary folder);
* ```` ```bash ```` blocks whose every command is ``evacgym ...`` run through ``evacgym.cli.main``;
  other bash blocks (installs, heredocs, long studies) must be marked;
* ```` ```toml ```` blocks (sweep files) are loaded as sweeps;
* a block is skipped only when the line just above its fence is ``<!-- not run: REASON -->``
  (a reason is required);
* when a code block is followed by a line starting with "Output" and then a plain fenced block,
  that block is the expected output: its numbers are compared with what the code printed (rounded
  as printed). Lines with wall-clock numbers (``wall time``, ``steps/s``, ``ns per``, ``per step``,
  ``took``, a rate such as ``23.5/s``) are not compared.

``python tests/test_docs.py`` lists the blocks; ``python tests/test_docs.py FILE:LINE`` runs one
and prints its output (to refresh a doc).
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import shlex
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
RUN_LANGS = ("python", "bash", "sh", "toml")
NOT_RUN = re.compile(r"^<!--\s*not run:\s*(\S.*?)\s*-->$")
NUMBER = re.compile(r"(?<![\w.])[-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")
TIMING = re.compile(r"wall|steps/s|ns per|per step|per second|took|elapsed|\bs/it\b|\d/s\b", re.IGNORECASE)


@dataclass
class Block:
    path: Path
    line: int  # 1-based line of the opening fence
    lang: str
    code: str
    not_run: str | None
    output: str | None

    @property
    def name(self) -> str:
        return f"{self.path.relative_to(ROOT)}:{self.line}"


def blocks(path: Path) -> list[Block]:
    lines = path.read_text(encoding="utf-8").splitlines()
    out: list[Block] = []
    i = 0
    while i < len(lines):
        m = re.match(r"^```(\S*)\s*$", lines[i])
        if not m:
            i += 1
            continue
        lang, start = m.group(1).lower(), i
        j = i + 1
        while j < len(lines) and lines[j].strip() != "```":
            j += 1
        code = "\n".join(lines[start + 1:j])
        k = start - 1
        while k >= 0 and not lines[k].strip():
            k -= 1
        mark = NOT_RUN.match(lines[k].strip()) if k >= 0 else None
        out.append(Block(path, start + 1, lang, code, mark.group(1) if mark else None, None))
        i = j + 1
    # expected outputs: a plain block right after "Output ..." that follows a code block
    for a, b in zip(out, out[1:]):
        if a.lang not in RUN_LANGS or b.lang not in ("", "text"):
            continue
        between = [ln.strip() for ln in lines[a.line + a.code.count("\n") + 2:b.line - 1] if ln.strip()]
        if len(between) == 1 and between[0].lower().startswith("output"):
            a.output = b.code
    return out


ALL = [b for p in DOCS for b in blocks(p) if b.lang in RUN_LANGS]


def run_block(b: Block, cwd: Path) -> str:
    """Run a block in ``cwd``; returns what it printed."""
    buf = io.StringIO()
    old = os.getcwd()
    os.chdir(cwd)
    try:
        with contextlib.redirect_stdout(buf):
            if b.lang == "python":
                code = compile(b.code, b.name, "exec")
                exec(code, {"__name__": "__main__", "__file__": str(cwd / "doc_block.py")})  # noqa: S102
            elif b.lang == "toml":
                from evacgym.runs.sweep import SweepSpec

                tasks = SweepSpec.from_mapping(tomllib.loads(b.code)).tasks()
                assert tasks, "the sweep file gives no task"
            else:
                from evacgym.cli import main

                for cmd in bash_commands(b):
                    argv = shlex.split(cmd, comments=True)
                    rc = main(argv[1:])
                    assert rc == 0, f"{b.name}: `{cmd}` exited with {rc}"
    finally:
        os.chdir(old)
    return buf.getvalue()


def bash_commands(b: Block) -> list[str]:
    text = b.code.replace("\\\n", " ")
    cmds = [ln.strip() for ln in text.splitlines() if ln.strip() and not ln.strip().startswith("#")]
    bad = [c for c in cmds if not c.startswith("evacgym ")]
    if bad:
        raise AssertionError(f"{b.name}: bash block runs {bad[0]!r}, which is not an `evacgym` command: run it "
                             "another way, or mark the block with <!-- not run: REASON -->")
    return cmds


def numbers(text: str) -> list[float]:
    keep = [ln for ln in text.splitlines() if not TIMING.search(ln)]
    return [float(x) for x in NUMBER.findall("\n".join(keep))]


def compare_output(b: Block, got: str) -> None:
    want_n, got_n = numbers(b.output or ""), numbers(got)
    assert len(want_n) == len(got_n), (f"{b.name}: the doc shows {len(want_n)} numbers, the code printed "
                                       f"{len(got_n)}:\n--- doc\n{b.output}\n--- printed\n{got}")
    for w, g in zip(want_n, got_n):
        # rounded as printed: the doc's number has the printed precision
        assert g == pytest.approx(w, rel=1e-6, abs=1e-9), (f"{b.name}: doc says {w}, code prints {g}"
                                                           f"\n--- doc\n{b.output}\n--- printed\n{got}")


def test_output_check_catches_a_stale_number() -> None:
    b = Block(ROOT / "README.md", 1, "python", "", None, "flow J [p/s]  7.899\nwall time [s]  0.64\n")
    compare_output(b, "flow J [p/s]  7.899\nwall time [s]  1.2\n")  # wall time is not compared
    with pytest.raises(AssertionError, match="doc says 7.899"):
        compare_output(b, "flow J [p/s]  7.9\nwall time [s]  0.64\n")
    with pytest.raises(AssertionError, match="numbers"):
        compare_output(b, "flow J [p/s]  7.899 8\n")


RUN = [b for b in ALL if not b.not_run]  # marked blocks are listed by test_every_marker_has_a_reason...


@pytest.mark.parametrize("block", RUN, ids=[b.name for b in RUN])
def test_doc_block(block: Block, tmp_path: Path) -> None:
    got = run_block(block, tmp_path)
    if block.output is not None:
        compare_output(block, got)


def test_every_marker_has_a_reason_and_precedes_a_block() -> None:
    for p in DOCS:
        lines = p.read_text(encoding="utf-8").splitlines()
        for i, ln in enumerate(lines):
            if "not run" in ln and ln.strip().startswith("<!--"):
                assert NOT_RUN.match(ln.strip()), f"{p.name}:{i + 1}: marker needs a reason: {ln!r}"
                nxt = next((x for x in lines[i + 1:] if x.strip()), "")
                assert nxt.startswith("```"), f"{p.name}:{i + 1}: a not-run marker must be just above a code block"


if __name__ == "__main__":  # list blocks, or run one: python tests/test_docs.py docs/envs.md:33
    import tempfile
    import time

    sys.path.insert(0, str(ROOT))
    if len(sys.argv) == 1:
        for b in ALL:
            print(f"{b.name:28s} {b.lang:7s} {'not run: ' + b.not_run if b.not_run else 'runs'}"
                  + (" (+output)" if b.output is not None else ""))
    for name in sys.argv[1:]:
        b = next(x for x in ALL if x.name == name)
        with tempfile.TemporaryDirectory() as d:
            t = time.perf_counter()
            print(run_block(b, Path(d)), end="")
            print(f"[{b.name}: {time.perf_counter() - t:.1f} s]", file=sys.stderr)
