"""Structure of the engine core: small signatures, and no code outside the engine reaching into it."""

from __future__ import annotations

import ast
import pathlib

import evacgym
from evacgym.sfm import Simulation

ROOT = pathlib.Path(evacgym.__file__).parent
MAX_PARAMS = 15


def _functions(path: pathlib.Path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            a = node.args
            n = len(a.posonlyargs) + len(a.args) + len(a.kwonlyargs) + bool(a.vararg) + bool(a.kwarg)
            yield node.name, n


def engine_signatures() -> list[tuple[int, str]]:
    """(parameter count, module:function) of every function in evacgym/sfm, largest first."""
    out = [(n, f"{p.stem}:{name}") for p in sorted((ROOT / "sfm").glob("*.py")) for name, n in _functions(p)]
    return sorted(out, reverse=True)


#: The public entry points, whose options are keyword-only with validated defaults (the kernels
#: and every other function stay within MAX_PARAMS).
KEYWORD_ONLY_API = {"simulate:simulate", "simulate:__init__"}


def test_no_engine_function_takes_more_than_15_parameters():
    big = [(n, f) for n, f in engine_signatures() if n > MAX_PARAMS and f not in KEYWORD_ONLY_API]
    assert not big, big


def test_the_public_entry_points_take_their_options_by_keyword():
    for p in (ROOT / "sfm" / "simulate.py",):
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.FunctionDef) and f"simulate:{node.name}" in KEYWORD_ONLY_API:
                assert len(node.args.args) <= 3, node.name  # (self,) scene/layout, params


def test_nothing_outside_the_engine_touches_its_private_state():
    private = {name for name in vars(Simulation) if name.startswith("_") and not name.startswith("__")}
    private |= {"_agents", "_control", "_geometry", "_scratch", "_settings", "_tally", "_fault"}
    hits = []
    for path in ROOT.rglob("*.py"):
        if path.parent.name == "sfm":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Attribute) and node.attr in private:
                hits.append(f"{path.relative_to(ROOT)}:{node.lineno} .{node.attr}")
    assert not hits, hits


if __name__ == "__main__":
    for n, f in engine_signatures()[:12]:
        print(f"{n:3d}  {f}")
