"""No function of ``evacgym`` takes more than 15 parameters, the public entry points included
(issue 21): settings that belong together are grouped into small frozen objects
(``evacgym.envs.config``, ``evacgym.sfm.Numerics``) instead.

A parameter is a positional or keyword-only one other than ``self`` / ``cls``; ``*args`` and
``**kwargs`` count one each. The functions still above the limit are listed in :data:`ALLOWED`,
which may only shrink: the test fails when one of them grows, when a new one exceeds the limit,
and when a listed one is fixed (so that its entry is removed).
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2] / "evacgym"
MAX_PARAMS = 15

#: Functions allowed above the limit, with their counts (may only shrink): none is left; a new
#: entry needs a reason here.
ALLOWED: dict[str, int] = {}


def count(args: ast.arguments) -> int:
    """Parameters of a signature: positional and keyword-only ones but ``self`` / ``cls``, plus one
    each for ``*args`` and ``**kwargs``."""
    names = [a.arg for a in (*args.posonlyargs, *args.args, *args.kwonlyargs)]
    return len([n for n in names if n not in ("self", "cls")]) + (args.vararg is not None) + (args.kwarg is not None)


def signatures(root: Path = ROOT) -> dict[str, int]:
    """``{"path:Qualified.name": parameters}`` of every function and method under ``root``
    (nested functions included)."""
    out: dict[str, int] = {}

    def walk(node: ast.AST, rel: str, prefix: str) -> None:
        for ch in ast.iter_child_nodes(node):
            if isinstance(ch, (ast.FunctionDef, ast.AsyncFunctionDef)):
                out[f"{rel}:{prefix}{ch.name}"] = count(ch.args)
                walk(ch, rel, f"{prefix}{ch.name}.")
            elif isinstance(ch, ast.ClassDef):
                walk(ch, rel, f"{prefix}{ch.name}.")
            else:
                walk(ch, rel, prefix)

    for path in sorted(root.rglob("*.py")):
        walk(ast.parse(path.read_text(encoding="utf-8")), path.relative_to(root).as_posix(), "")
    return out


def test_the_counter_counts_what_the_rule_says():
    fn = ast.parse("class A:\n    def f(self, a, b=1, /, c=2, *args, d, e=3, **kw): pass\n").body[0].body[0]
    assert count(fn.args) == 7  # a, b, c, d, e, *args, **kw


def test_no_function_takes_more_than_15_parameters():
    sigs = signatures()
    big = {name: n for name, n in sigs.items() if n > MAX_PARAMS and name not in ALLOWED}
    assert not big, f"functions with more than {MAX_PARAMS} parameters (group settings instead): {big}"


def test_the_allowlist_only_shrinks():
    sigs = signatures()
    gone = sorted(name for name in ALLOWED if name not in sigs)
    assert not gone, f"allowlisted functions that no longer exist (remove them from ALLOWED): {gone}"
    grown = {name: sigs[name] for name, n in ALLOWED.items() if sigs[name] > n}
    assert not grown, f"allowlisted functions that grew: {grown}"
    fixed = sorted(name for name in ALLOWED if sigs[name] <= MAX_PARAMS)
    assert not fixed, f"allowlisted functions now within {MAX_PARAMS} parameters (remove them from ALLOWED): {fixed}"


def test_the_environments_are_within_the_limit():
    """The Gymnasium / PettingZoo constructors are not allowlisted (issue 21's main case)."""
    sigs = signatures()
    for name in ("envs/door_control.py:DoorControlEnv.__init__", "envs/design.py:DesignEnv.__init__",
                 "envs/design.py:VestibuleDesignEnv.__init__", "envs/pedestrians.py:PedestrianEvacuationEnv.__init__",
                 "envs/_pedestrian_obs.py:build_observations"):
        assert sigs[name] <= MAX_PARAMS, (name, sigs[name])
