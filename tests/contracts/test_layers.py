"""Imports run one way: ``sfm ← runs ← envs ← agents ← training ← studies ← cli``.

Every module of ``evacgym`` is parsed with ``ast`` and every import is checked, including imports
inside functions, so a cycle cannot be hidden by a lazy import. A layer may import itself and the
layers below it:

* ``util`` (``evacgym/_fileio.py``, ``_cliargs.py``, ``_procs.py``, ``_checks.py``, ``_seeds.py``,
  ``_kernel_cache.py``): no other evacgym module but these;
* ``sfm``: the engine (it knows nothing of Gymnasium, sweeps or stores);
* ``runs``: many evacuations (sweep tasks, executors, the store, statistics, grid search);
* ``envs``: the Gymnasium / PettingZoo envs;
* ``agents``: searchers, controllers, policies, the design problem and its evaluator (on ``runs``);
* ``training``: the trainers;
* ``studies``: one package per study command (the paper's, the learning and the engine checks);
* ``cli`` (``evacgym/cli.py``) and ``evacgym/__init__.py``: anything (entry points are strings).

The package root (``import evacgym``, ``from .. import __version__``) is allowed from every layer
above ``sfm``: it only registers the environments by name and holds the version.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2] / "evacgym"

#: The layers, lowest first: each may import itself and those before it.
ORDER = ("util", "sfm", "runs", "envs", "agents", "training", "studies", "cli")
ALLOWED: dict[str, set[str]] = {
    layer: set(ORDER[:i + 1]) | ({"root"} if i > ORDER.index("sfm") else set()) for i, layer in enumerate(ORDER)
}
UTIL = ("_fileio", "_cliargs", "_procs", "_checks", "_seeds", "_kernel_cache")
#: Top-level modules that belong to a layer above their folder's: the HTML viewer is a command (it
#: simulates and writes a page), so it sits with the studies.
PLACED = {"viewer": "studies"}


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
    if len(parts) == 1 or parts[1] in ("__version__", "ENGINE_VERSION"):
        return "root"
    if parts[1] in ALLOWED:
        return parts[1]
    if parts[1] in UTIL:
        return "util"
    if parts[1] in PLACED:
        return PLACED[parts[1]]
    raise AssertionError(f"unknown evacgym module {module!r}: add it to a layer")


def test_every_module_is_in_a_layer():
    mods = [_module_name(p) for p in _modules()]
    assert len(mods) > 40
    for m in mods:
        _layer(m)


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(ROOT.parent)))
def test_imports_follow_the_layers(path):
    src = _layer(_module_name(path))
    if src == "root":
        return
    bad = []
    for line, target in _imports(path):
        dst = _layer(target)
        if dst is not None and dst not in ALLOWED[src]:
            bad.append(f"{path.relative_to(ROOT.parent)}:{line} ({src}) imports {target} ({dst})")
    assert not bad, "layer rule broken:\n" + "\n".join(bad)


def test_the_import_walker_sees_lazy_and_relative_imports():
    text = ("import numpy\n"
            "class C:\n    def f(self):\n        from ..studies.compare.study import run\n"
            "def g():\n    from . import sb3_design\n    import evacgym.training.cli\n")
    found = [t for _, t in _imports_of(text, "evacgym.agents.searchers", False)]
    assert sorted(found) == ["evacgym.agents.sb3_design", "evacgym.studies.compare.study", "evacgym.training.cli",
                             "numpy"]
    assert [t for _, t in _imports_of("from .. import sfm\n", "evacgym.envs", True)] == ["evacgym.sfm"]
    assert _layer("evacgym.studies.compare.study") not in ALLOWED["agents"]
    assert _layer("evacgym.training.cli") not in ALLOWED["agents"]


def test_agents_import_nothing_dynamically():
    """No agents module reaches another layer through importlib (the old forwarders are gone)."""
    for path in sorted((ROOT / "agents").glob("*.py")):
        text = path.read_text(encoding="utf-8")
        assert "import_module" not in text and "__import__" not in text, path.name


def test_the_order_is_the_stated_rule():
    assert ALLOWED["runs"] == {"util", "sfm", "runs", "root"}
    assert ALLOWED["agents"] == {"util", "sfm", "runs", "envs", "agents", "root"}
    assert "studies" not in ALLOWED["training"] and "agents" not in ALLOWED["runs"]
    assert ALLOWED["sfm"] == {"util", "sfm"} and ALLOWED["util"] == {"util"}


def test_evaluation_is_gone():
    """The old four-concern package is split into ``runs`` and ``studies``: no module may return there."""
    assert not list((ROOT / "evaluation").glob("*.py"))  # (an old checkout may keep an empty folder)
    with pytest.raises(AssertionError, match="unknown evacgym module"):
        _layer("evacgym.evaluation.sweep")


def _modules_loaded_by(argv: list[str]) -> list[str]:
    """The evacgym modules loaded by ``evacgym ARGV`` (run in a fresh interpreter)."""
    code = ("import json, sys\nfrom evacgym.cli import main\ntry:\n    main(%r)\nexcept SystemExit:\n    pass\n"
            "print(json.dumps(sorted(m for m in sys.modules if m.startswith('evacgym'))), file=sys.stderr)" % argv)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                         cwd=ROOT.parent)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stderr.strip().splitlines()[-1])


def test_simulate_help_imports_no_study():
    """``evacgym simulate --help`` builds only the simulate parser: no study, trainer or agent is imported."""
    mods = _modules_loaded_by(["simulate", "--help"])
    assert "evacgym.runs.simulate_cli" in mods
    loaded = [m for m in mods if m.partition(".")[2].split(".")[0] in ("studies", "training", "agents", "envs")]
    assert not loaded, f"evacgym simulate --help imported {loaded}"


def test_top_level_help_imports_no_command():
    mods = _modules_loaded_by(["--help"])
    assert "evacgym.cli" in mods
    loaded = [m for m in mods if m.partition(".")[2].split(".")[0] in ("runs", "studies", "training", "agents", "envs")]
    assert not loaded, f"evacgym --help imported {loaded}"


def test_cli_imports_its_commands_only_lazily():
    """``evacgym/cli.py`` names its commands as strings: it imports no layer's module itself."""
    found = {t for _, t in _imports(ROOT / "cli.py") if _layer(t) not in (None, "root")}
    assert found <= {"evacgym.sfm.errors"}, found  # the error type, imported after parsing
