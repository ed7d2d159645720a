"""Imports run one way: ``sfm ← envs ← agents ← training ← evaluation`` (``cli`` may import anything).

Every module of ``evacgym`` is parsed with ``ast`` and every import is checked, including imports
inside functions, so a cycle cannot be hidden by a lazy import. The layers, strictest that the code
allows:

* ``sfm``: the engine, nothing else of evacgym (it knows nothing of Gymnasium);
* ``envs``: ``sfm``;
* ``agents``: ``sfm``, ``envs`` (executors, stores and evaluators are passed in as arguments);
* ``training``: ``sfm``, ``envs``, ``agents``;
* ``evaluation``: ``sfm``, ``envs``, ``agents``, ``training`` (``evacgym compare`` reuses the
  trainers' env options and JSON writer; training never imports evaluation, so there is no cycle);
* ``evacgym/__init__.py``, ``evacgym/cli.py``: anything (entry points are strings).

The package root (``import evacgym``, ``from .. import __version__``) is allowed from every layer
but ``sfm``: it only registers the environments by name and holds the version.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "evacgym"

ALLOWED: dict[str, set[str]] = {
    "util": {"util"},  # evacgym/_fileio.py, _cliargs.py, _procs.py: import no other evacgym module
    "sfm": {"sfm", "util"},
    "envs": {"envs", "sfm", "root", "util"},
    "agents": {"agents", "envs", "sfm", "root", "util"},
    "training": {"training", "agents", "envs", "sfm", "root", "util"},
    "evaluation": {"evaluation", "training", "agents", "envs", "sfm", "root", "util"},
}


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _modules() -> list[Path]:
    return sorted(ROOT.rglob("*.py"))


def _imports(path: Path) -> list[tuple[int, str]]:
    """``(line, absolute module name)`` of every import in the file, at any depth."""
    return _imports_of(path.read_text(encoding="utf-8"), _module_name(path), path.name == "__init__.py")


def _imports_of(text: str, mod: str, is_package: bool) -> list[tuple[int, str]]:
    tree = ast.parse(text)
    package = mod if is_package else mod.rpartition(".")[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if node.module is None or (node.level and not node.module):
                # ``from . import x`` / ``from .. import x``: each name may be a submodule
                out += [(node.lineno, f"{target}.{a.name}") for a in node.names]
            else:
                out.append((node.lineno, target))
    return out


def _layer(module: str) -> str | None:
    """The layer of an evacgym module (``None`` for a third-party module)."""
    parts = module.split(".")
    if parts[0] != "evacgym":
        return None
    if len(parts) == 1 or parts[1] == "__version__":
        return "root"
    if parts[1] in ALLOWED:
        return parts[1]
    if parts[1] in ("cli", "_register"):
        return parts[1]
    if parts[1] in ("_fileio", "_cliargs", "_procs"):
        return "util"
    raise AssertionError(f"unknown evacgym module {module!r}: add it to a layer")


def test_every_module_is_in_a_layer():
    mods = [_module_name(p) for p in _modules()]
    assert len(mods) > 40
    for m in mods:
        _layer(m)


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(ROOT.parent)))
def test_imports_follow_the_layers(path):
    src = _layer(_module_name(path))
    if src in ("root", "cli"):
        return
    bad = []
    for line, target in _imports(path):
        dst = _layer(target)
        if dst is not None and dst not in ALLOWED[src]:
            bad.append(f"{path.relative_to(ROOT.parent)}:{line} ({src}) imports {target} ({dst})")
    assert not bad, "layer rule broken:\n" + "\n".join(bad)


def test_the_import_walker_sees_lazy_and_relative_imports():
    text = ("import numpy\n"
            "class C:\n    def f(self):\n        from ..evaluation.sweep import Task\n"
            "def g():\n    from . import sb3_design\n    import evacgym.training.cli\n")
    found = [t for _, t in _imports_of(text, "evacgym.agents.searchers", False)]
    assert sorted(found) == ["evacgym.agents.sb3_design", "evacgym.runs.sweep", "evacgym.training.cli", "numpy"]
    assert [t for _, t in _imports_of("from .. import sfm\n", "evacgym.envs", True)] == ["evacgym.sfm"]
    assert _layer(found[0]) not in ALLOWED["agents"]


def test_agents_import_nothing_dynamically():
    """No agents module reaches another layer through importlib (the old forwarders are gone)."""
    for path in sorted((ROOT / "agents").glob("*.py")):
        text = path.read_text(encoding="utf-8")
        assert "import_module" not in text and "__import__" not in text, path.name


def test_agents_confidence_interval_matches_evaluation_stats():
    from evacgym.agents._ci import mean_ci as agents_ci
    from evacgym.runs.stats import mean_ci as eval_ci

    for values in ([1.0], [1.0, 2.0], [3.0, 1.0, 4.0, 1.0, 5.0], list(range(40)), [None, 2.0, float("nan"), 4.0]):
        assert agents_ci(values) == pytest.approx(eval_ci(values))
