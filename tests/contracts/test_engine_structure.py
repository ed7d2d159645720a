"""Structure of the engine core: small signatures, and no code outside the engine reaching into it."""

from __future__ import annotations

import ast
import inspect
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


#: The public entry points: their options are keyword-only with validated defaults, the
#: numerical ones gathered in one Numerics (``numerics=``, plus the historical keywords as ``**``).
ENTRY_POINTS = ("simulate:simulate", "simulate:Simulation.__init__", "simulate:Evacuation.__init__",
                "batch:simulate_many", "batch:Batch.__init__")


def _entry_point(name: str):
    import importlib

    mod, _, qual = name.partition(":")
    obj = importlib.import_module(f"evacgym.sfm.{mod}")
    for part in qual.split("."):
        obj = getattr(obj, part)
    return obj


def test_no_engine_function_takes_more_than_15_parameters():
    big = [(n, f) for n, f in engine_signatures() if n > MAX_PARAMS]  # no exemption, entry points included
    assert not big, big


def test_the_public_entry_points_take_their_options_by_keyword():
    for name in ENTRY_POINTS:
        sig = inspect.signature(_entry_point(name))
        positional = [p for p in sig.parameters.values()
                      if p.kind is p.POSITIONAL_OR_KEYWORD and p.name != "self"]
        assert len(positional) <= 2, (name, positional)  # scene/layout/sims, and params or seeds
        assert len([p for p in sig.parameters.values() if p.name != "self"]) <= MAX_PARAMS, name
        if name != "simulate:Evacuation.__init__":  # Evacuation forwards **sim_kwargs to Simulation
            assert "numerics" in sig.parameters, name


def test_every_numerics_field_stays_an_accepted_and_documented_keyword():
    from evacgym.sfm import Simulation, simulate, simulate_options
    from evacgym.sfm.numerics import NUMERICS_FIELDS

    opts = simulate_options()
    for f in NUMERICS_FIELDS:
        assert f in opts, f
        for fn in (simulate, Simulation):
            assert f"``{f}``" in fn.__doc__, (fn.__name__, f)
    # the modelling options simulate forwards to Simulation stay accepted and documented as well
    for k in ("routing", "removal_distance", "initial_speed", "positions", "velocities", "stages"):
        assert k in opts and f"``{k}``" in simulate.__doc__, k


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
