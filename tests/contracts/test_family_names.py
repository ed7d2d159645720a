"""Only the paper's family definitions spell the paper's family names (issue 21): everywhere else
code names them through :mod:`evacgym.sfm.paper_families` (``BARE_ROOM.name``, ``ONE_DOOR.name``,
``TWO_DOOR.name``, ``PAPER_FAMILIES``) or a registry lookup, so renaming a family is one edit.

The scan is over string constants in code (docstrings are skipped; comments are not in the AST).
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2] / "evacgym"
NAMES = frozenset({"none", "one-door", "two-door"})

#: Modules that define the families (their names live there).
DEFINITIONS = ("sfm/paper_families.py", "sfm/layouts.py")
#: Folders not scanned yet (none: every package names the paper's families through paper_families).
NOT_YET: tuple[str, ...] = ()
#: Literals equal to a family name that mean something else: ``(module, value)``.
OTHER_MEANING = {
    ("sfm/state.py", "none"),  # FAULT_KINDS[0]: "no numerical fault", not the bare room
    ("studies/calibrate/study.py", "none"),  # an option value "none" parsed as Python's None
    ("studies/reproduce/analysis.py", "none"),  # the word "none" in a report line (no runs)
    ("studies/frontier/study.py", "none"),  # --weighted none: no weighted-sum optimum
    ("sfm/readings.py", "none"),  # reading="none": no reading, the engine's options
    ("studies/compare/config.py", "none"),  # --reading none: no reading
}


def docstring_nodes(tree: ast.AST) -> set[int]:
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) and isinstance(first.value.value, str):
                out.add(id(first.value))
    return out


def family_literals(text: str) -> list[tuple[int, str]]:
    """``(line, value)`` of the string constants of ``text`` equal to a paper family's name,
    docstrings left out."""
    tree = ast.parse(text)
    docs = docstring_nodes(tree)
    return [(n.lineno, n.value) for n in ast.walk(tree)
            if isinstance(n, ast.Constant) and isinstance(n.value, str) and n.value in NAMES and id(n) not in docs]


def test_the_scan_sees_code_and_skips_docstrings():
    text = '"""one-door"""\ndef f(x="two-door"):\n    """none"""\n    # "none"\n    return x == "none"\n'
    assert sorted(family_literals(text)) == [(2, "two-door"), (5, "none")]


def test_the_names_are_the_paper_families():
    from evacgym.sfm.paper_families import PAPER_FAMILIES

    assert NAMES == {f.name for f in PAPER_FAMILIES}


def test_no_module_spells_a_family_name():
    found = []
    for path in sorted(ROOT.rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        if rel in DEFINITIONS or rel.startswith(NOT_YET):
            continue
        found += [f"{rel}:{line}: {value!r}" for line, value in family_literals(path.read_text(encoding="utf-8"))
                  if (rel, value) not in OTHER_MEANING]
    assert not found, "family names spelled outside evacgym/sfm/paper_families.py (use its constants): " + "; ".join(found)


def test_the_exceptions_still_exist():
    """Each OTHER_MEANING entry is still there (else remove it)."""
    for rel, value in OTHER_MEANING:
        assert value in {v for _, v in family_literals((ROOT / rel).read_text(encoding="utf-8"))}, (rel, value)
