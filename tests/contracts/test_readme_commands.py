"""The README's "Command line" block lists every subcommand the ``evacgym`` parser has, and every
subcommand (and every trainer of ``evacgym train``) builds its ``--help``.

The commands come from :func:`evacgym.cli.build_parser` itself, so a new subcommand that the README
does not mention fails here.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from evacgym.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[2]


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    """``name -> sub-parser`` of ``parser``'s subcommands (empty when it has none)."""
    for action in parser._actions:  # argparse keeps its sub-parsers only there
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def command_line_block(readme: str) -> str:
    """The fenced code of the README's ``## Command line`` section (up to the next heading of level
    1 or 2), all its blocks joined; the prose around them does not count."""
    m = re.search(r"^## Command line[^\n]*\n(.*?)(?=^#{1,2} )", readme + "\n## end\n", re.M | re.S)
    if m is None:
        raise AssertionError("README.md has no '## Command line' section")
    code = re.findall(r"^```[^\n]*\n(.*?)^```", m.group(1), re.M | re.S)
    if not code:
        raise AssertionError("README.md's '## Command line' section has no code block")
    return "\n".join(code)


def test_command_line_block_is_the_code_of_the_section() -> None:
    readme = "# x\n## Command line\nprose: calibrate\n```\nevacgym sweep\n```\n## Next\n```\nevacgym bench\n```\n"
    assert words(command_line_block(readme)) == {"evacgym", "sweep"}


def words(text: str) -> set[str]:
    """Command-like words: lower-case letters, digits and inner hyphens (``batch-bench``)."""
    return set(re.findall(r"(?<![\w-])[a-z][a-z0-9]*(?:-[a-z0-9]+)*(?![\w-])", text))


COMMANDS = _subcommands(build_parser())
TRAINERS = _subcommands(COMMANDS["train"])


def test_the_parser_has_commands_and_trainers() -> None:
    assert {"simulate", "sweep", "train"} <= set(COMMANDS)
    assert {"design", "door-control", "pedestrians"} <= set(TRAINERS)


def test_words_keeps_hyphenated_commands_whole() -> None:
    assert words("evacgym sweep | batch-bench | train {design,door-control}") == {
        "evacgym", "sweep", "batch-bench", "train", "design", "door-control"}
    assert "bench" not in words("batch-bench")  # a listed batch-bench does not count as bench


def test_readme_command_line_lists_every_subcommand() -> None:
    listed = words(command_line_block((ROOT / "README.md").read_text(encoding="utf-8")))
    missing = [c for c in COMMANDS if c not in listed]
    assert not missing, f"README.md's 'Command line' section does not list: {', '.join(missing)}"
    missing_trainers = [t for t in TRAINERS if t not in listed]
    assert not missing_trainers, f"README.md's 'Command line' section does not list the trainers: {missing_trainers}"


@pytest.mark.parametrize("argv", [[c] for c in COMMANDS] + [["train", t] for t in TRAINERS],
                         ids=lambda a: " ".join(a))
def test_every_command_builds_its_help(argv: list[str], capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: evacgym " + " ".join(argv))
