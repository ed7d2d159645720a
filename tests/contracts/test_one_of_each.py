"""One of each utility: one module of value checks (:mod:`evacgym._checks`), one place for seeds
(:mod:`evacgym._seeds`), one Student-t table (:mod:`evacgym.runs._ci`), one atomic-file writer
(:mod:`evacgym._fileio`).

The scans parse every module of ``evacgym`` with ``ast``: a second ``MAX_SEED``, a second t-table
or an ``os.replace``/``tempfile`` writer outside its module fails here.
"""

from __future__ import annotations

import argparse
import ast
import math
from pathlib import Path

import numpy as np
import pytest

from evacgym import _checks, _seeds

ROOT = Path(__file__).resolve().parents[2] / "evacgym"


def _trees() -> list[tuple[str, ast.AST]]:
    return [(p.relative_to(ROOT.parent).as_posix(), ast.parse(p.read_text(encoding="utf-8")))
            for p in sorted(ROOT.rglob("*.py"))]


def _assigned(tree: ast.AST) -> list[tuple[str, ast.AST]]:
    """``(name, value)`` of every assignment to a plain name (module level or not)."""
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign):
            out += [(t.id, node.value) for t in node.targets if isinstance(t, ast.Name)]
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and node.value is not None:
            out.append((node.target.id, node.value))
    return out


# ------------------------------------------------------------------------------------ the scans
def test_max_seed_is_defined_once():
    where = [f for f, tree in _trees() for name, _ in _assigned(tree) if name == "MAX_SEED"]
    assert where == ["evacgym/_seeds.py"], where


def test_no_second_2_pow_63_in_code():
    """``2**63 - 1`` is written once (as ``MAX_SEED``); messages may spell it in strings."""
    hits = []
    for f, tree in _trees():
        for node in ast.walk(tree):
            if (isinstance(node, ast.BinOp) and isinstance(node.op, ast.Pow) and isinstance(node.left, ast.Constant)
                    and node.left.value == 2 and isinstance(node.right, ast.Constant) and node.right.value == 63):
                hits.append(f"{f}:{node.lineno}")
    assert [h.split(":")[0] for h in hits] == ["evacgym/_seeds.py"], hits


#: Seed bases still defined in files another change owns (agents/, training/, studies/compare/):
#: each must equal ``_seeds``' constant until it imports it. Remove an entry once that file imports.
PENDING_SEED_BASES: set[tuple[str, str]] = set()  # every base now comes from evacgym/_seeds.py


def test_seed_bases_live_in_seeds():
    """A ``*_SEED_BASE`` given a number outside ``_seeds`` is new (fail) or pending (same value)."""
    new, differ = [], []
    for f, tree in _trees():
        if f == "evacgym/_seeds.py":
            continue
        for name, value in _assigned(tree):
            if name.endswith("SEED_BASE") and isinstance(value, ast.Constant):
                if (f, name) not in PENDING_SEED_BASES:
                    new.append(f"{f}: {name}")
                elif value.value != getattr(_seeds, name):
                    differ.append(f"{f}: {name} = {value.value} != _seeds.{name} = {getattr(_seeds, name)}")
    assert not new, f"define seed bases in evacgym/_seeds.py and import them: {new}"
    assert not differ, differ


def test_seed_bases_are_documented_and_unchanged_where_imported():
    from evacgym.studies.contextual import study as contextual

    assert contextual.TRAIN_SEED_BASE == _seeds.TRAIN_SEED_BASE == 1_000_000
    assert _seeds.MAX_SEED == 2**63 - 1
    text = (ROOT / "_seeds.py").read_text(encoding="utf-8")
    for name in _seeds.__all__:
        assert "#: " in text.split(f"{name}:")[0].rsplit("\n\n", 1)[-1], f"{name} has no comment"


_T_VALUES = {12.706, 4.303, 3.182, 2.776, 1.959964}


def test_one_t_table():
    """Only ``runs/_ci.py`` holds Student-t quantiles or calls a ``ppf``."""
    hits = []
    for f, tree in _trees():
        if f == "evacgym/runs/_ci.py":
            continue
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and isinstance(node.value, float) and node.value in _T_VALUES:
                hits.append(f"{f}:{node.lineno}: {node.value}")
            elif isinstance(node, ast.Attribute) and node.attr == "ppf":
                hits.append(f"{f}:{node.lineno}: .ppf")
            elif isinstance(node, ast.FunctionDef) and node.name in ("t975", "t_quantile", "student_t"):
                hits.append(f"{f}:{node.lineno}: def {node.name}")
    assert not hits, f"use evacgym.runs.stats.t975 / mean_ci: {hits}"


_TEMP = {"mkstemp", "mkdtemp", "NamedTemporaryFile", "TemporaryFile", "SpooledTemporaryFile"}


def test_files_are_written_through_fileio():
    """No ``os.replace``/``os.rename``, ``tempfile`` file, ``write_text``/``write_bytes`` outside
    ``_fileio`` (``tempfile.TemporaryDirectory`` for scratch folders is fine)."""
    hits = []
    for f, tree in _trees():
        if f == "evacgym/_fileio.py":
            continue
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
                if (node.value.id == "os" and node.attr in ("replace", "rename")) or \
                        (node.value.id == "tempfile" and node.attr in _TEMP):
                    hits.append(f"{f}:{node.lineno}: {node.value.id}.{node.attr}")
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) \
                    and node.func.attr in ("write_text", "write_bytes"):
                hits.append(f"{f}:{node.lineno}: .{node.func.attr}(")
            if isinstance(node, ast.ImportFrom) and node.module in ("os", "tempfile", "shutil"):
                bad = {a.name for a in node.names} & ({"replace", "rename", "move"} | _TEMP)
                hits += [f"{f}:{node.lineno}: from {node.module} import {b}" for b in sorted(bad)]
    assert not hits, f"write files with evacgym._fileio's atomic helpers: {hits}"


def test_scan_catches_a_second_definition(tmp_path):
    """The scans see what they look for (a guard against a scan that finds nothing)."""
    tree = ast.parse("MAX_SEED = 2**63 - 1\nimport os\nos.replace('a', 'b')\nT = (12.706, 4.303)\n")
    assert [n for n, _ in _assigned(tree)] == ["MAX_SEED", "T"]
    assert any(isinstance(n, ast.Attribute) and n.attr == "replace" for n in ast.walk(tree))
    assert any(isinstance(n, ast.Constant) and n.value in _T_VALUES for n in ast.walk(tree))


def test_checks_imports_no_evacgym_module():
    for name in ("_checks.py", "_seeds.py"):
        tree = ast.parse((ROOT / name).read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                assert node.level == 0 and not (node.module or "").startswith("evacgym"), (name, node.lineno)
            elif isinstance(node, ast.Import):
                assert not any(a.name.startswith("evacgym") for a in node.names), (name, node.lineno)


# ------------------------------------------------------------------------------- _checks.real
@pytest.mark.parametrize("value", [0.5, 1, np.float32(0.5), np.float64(1.0), np.int64(1), np.int8(1)])
def test_real_accepts_real_numbers_and_numpy_scalars(value):
    v = _checks.real("x", value, 0.0, 1.0, low_open=True)
    assert type(v) is float and v == float(value)


@pytest.mark.parametrize("value", [True, False, np.bool_(True), "0.5", None, 1j, [0.5], np.array([0.5]),
                                   math.nan, np.float64("nan")])
def test_real_refuses_non_numbers_with_the_range(value):
    with pytest.raises(ValueError) as exc:
        _checks.real("width", value, 0.0, 2.0, low_open=True, unit="m")
    msg = str(exc.value)
    assert "\n" not in msg
    assert msg.startswith("width must be a finite real number in (0, 2] m, got ")


@pytest.mark.parametrize("value, low_open, high_open", [(0.0, True, False), (-1e-12, False, False),
                                                         (2.0, False, True), (2.0000001, False, False)])
def test_real_ends(value, low_open, high_open):
    with pytest.raises(ValueError, match=r"^x must be in [\[(]0, 2[\])], got "):
        _checks.real("x", value, 0.0, 2.0, low_open=low_open, high_open=high_open)


def test_real_closed_ends_hold_their_end():
    assert _checks.real("x", 0, 0.0, 2.0) == 0.0
    assert _checks.real("x", 2, 0.0, 2.0) == 2.0


def test_real_infinity_only_in_an_interval_closed_there():
    assert _checks.real("w", math.inf, 0.0) == math.inf          # [0, inf]
    with pytest.raises(ValueError, match=r"^w must be a real number in \[0, inf\], got -inf"):
        _checks.real("w", -math.inf, 0.0)
    with pytest.raises(ValueError, match=r"^w must be a finite real number in \[0, inf\), got inf"):
        _checks.real("w", math.inf, 0.0, math.inf, high_open=True)
    with pytest.raises(ValueError, match="finite"):
        _checks.real("w", math.inf, 0.0, 5.0)


def test_real_formats():
    with pytest.raises(ValueError, match=r"^c must be in \(0\.1, 20\.0\], got 30"):
        _checks.real("c", 30, 0.1, 20.0, low_open=True, fmt="")
    with pytest.raises(ValueError, match=r"^w must be in \(0, 43\.48\) agent diameters, got 50"):
        _checks.real("w", 50, 0.0, 20 / 0.46, low_open=True, high_open=True, unit="agent diameters", fmt=".4g")
    with pytest.raises(ValueError, match=r"^w must be a finite number in "):
        _checks.real("w", "x", 0.0, 1.0, what="number")


# ---------------------------------------------------------------------- integer, choice, bounds
@pytest.mark.parametrize("value", [3, np.int64(3), np.uint8(3)])
def test_integer_accepts_ints(value):
    v = _checks.integer("n", value, 1, 10)
    assert type(v) is int and v == 3


@pytest.mark.parametrize("value", [True, np.bool_(True), 3.0, np.float64(3), "3", 0, 11, None])
def test_integer_refuses(value):
    with pytest.raises(ValueError, match=r"^n must be an integer in \[1, 10\], got "):
        _checks.integer("n", value, 1, 10)


def test_integer_without_upper_end():
    assert _checks.integer("seeds", 10**30, 1) == 10**30
    with pytest.raises(ValueError, match=r"^--seeds must be an integer >= 1, got 0$"):
        _checks.integer("--seeds", 0, 1)


def test_choice():
    assert _checks.choice("layout", "none", ("none", "one-door")) == "none"
    with pytest.raises(ValueError, match=r"^layout must be one of \('none', 'one-door'\), got 'two'$"):
        _checks.choice("layout", "two", ["none", "one-door"])
    with pytest.raises(ValueError, match="layout must be one of"):
        _checks.choice("layout", np.array(["none", "none"]), ("none",))
    with pytest.raises(ValueError, match="layout must be one of"):
        _checks.choice("layout", ["none"], ("none",))


def test_bounds():
    assert _checks.bounds("v", (1, np.float64(2.5)), 0.0, 20.0) == (1.0, 2.5)
    assert _checks.bounds("n", (np.int64(10), 20), 1, 1000, integral=True) == (10, 20)
    with pytest.raises(ValueError, match=r"^v must be a pair \(low, high\) within \[0, 20\], got 3"):
        _checks.bounds("v", 3, 0.0, 20.0)
    with pytest.raises(ValueError, match=r"^v\[1\] must be in \[0, 20\], got 30"):
        _checks.bounds("v", (1, 30), 0.0, 20.0)
    with pytest.raises(ValueError, match=r"^v must have low <= high"):
        _checks.bounds("v", (5, 1), 0.0, 20.0)
    with pytest.raises(ValueError, match=r"^n\[0\] must be an integer"):
        _checks.bounds("n", (1.5, 20), 1, 1000, integral=True)


def test_parse_real():
    assert _checks.parse_real("w", " 2.5 ") == 2.5 and _checks.parse_real("w", np.int64(2)) == 2.0
    for bad, what in (("six", "a number"), (True, "a number"), (None, "a number"), ("nan", "a finite number"),
                      ("inf", "a finite number")):
        with pytest.raises(ValueError, match=rf"^w: expected {what}, got "):
            _checks.parse_real("w", bad)


def test_plain_real():
    assert type(_checks.plain_real(np.float32(0.5))) is float and type(_checks.plain_real(np.int64(2))) is int
    assert _checks.plain_real("x") == "x"


# ----------------------------------------------------------------- the places that use the checks
def test_engine_checks_go_through_checks():
    from evacgym.sfm import SFMParams, make_layout
    from evacgym.sfm.simulate import _positive_real

    with pytest.raises(ValueError, match=r"^social_cutoff must be in \(0\.1, 20\.0\], got 30"):
        SFMParams(social_cutoff=30.0)
    with pytest.raises(ValueError, match=r"^tau must be a finite real number in \(0\.0, inf\), got inf"):
        SFMParams(tau=math.inf)
    with pytest.raises(ValueError, match=r"^A must be a finite real number in \[0\.0, inf\), got True"):
        SFMParams(A=True)
    assert SFMParams(v_d=np.float32(2.0)).v_d == 2.0
    with pytest.raises(ValueError, match=r"^w must be in \(0, 43\.48\) agent diameters, got 50"):
        make_layout("none", w=50)
    with pytest.raises(ValueError, match=r"^band must be a finite real number in \(0, 1000\], got nan"):
        _positive_real("band", math.nan, 0.0, 1e3)


def test_env_checks_go_through_checks():
    from evacgym.envs import _checks as env_checks

    assert env_checks.integer is _checks.integer and env_checks.choice is _checks.choice
    assert env_checks.number("w", math.inf, 0.0) == math.inf
    with pytest.raises(ValueError, match=r"^v_d must be in \(0, 20\], got 30"):
        env_checks.number("v_d", 30, 0.0, 20.0, low_open=True)
    with pytest.raises(ValueError, match=r"^v_d must be a finite number in \(0, 20\], got '1'"):
        env_checks.number("v_d", "1", 0.0, 20.0, low_open=True)


def test_pedestrians_checks():
    from evacgym.envs.pedestrians import _choice, _int, _real, MAX_SEED

    assert MAX_SEED is _seeds.MAX_SEED
    with pytest.raises(ValueError, match=r"^control_dt must be in \(0, 60\], got 0"):
        _real("control_dt", 0, 0.0, 60.0)
    with pytest.raises(ValueError, match=r"^n_agents must be an integer in \[1, 2000\], got True"):
        _int("n_agents", True, 1, 2000)
    with pytest.raises(ValueError, match=r"^heading must be one of"):
        _choice("heading", "up", ("relative", "absolute"))


def _argparse_error(type_, text: str) -> str:
    p = argparse.ArgumentParser(prog="x", exit_on_error=False)
    p.add_argument("--v", type=type_)
    with pytest.raises(argparse.ArgumentError) as exc:
        p.parse_args(["--v", text])
    return str(exc.value)


def test_cli_arg_types():
    from evacgym._cliargs import MAX_SEED, int_arg, real_arg
    from evacgym.studies.verify.batch_bench import _positive_int

    assert MAX_SEED is _seeds.MAX_SEED
    assert int_arg(0, MAX_SEED)(str(MAX_SEED)) == MAX_SEED
    assert "must be an integer in [0, 5], got '6'" in _argparse_error(int_arg(0, 5), "6")
    assert "expected an integer in [0, 5], got '²'" in _argparse_error(int_arg(0, 5), "²")  # int() accepts no '²', isdigit() did
    assert "must be a number in (0, 1] s, got '0'" in _argparse_error(real_arg(0, 1, low_open=True, unit="s"), "0")
    assert _positive_int(" 7 ") == 7
    assert "must be an integer >= 1, got '0'" in _argparse_error(_positive_int, "0")
    assert "expected an integer >= 1, got 'x'" in _argparse_error(_positive_int, "x")


def test_sweep_and_calibrate_checks():
    from evacgym.runs.sweep import MAX_SEED, _num, parse_seeds
    from evacgym.studies.calibrate.study import _check_int

    assert MAX_SEED is _seeds.MAX_SEED
    with pytest.raises(ValueError, match=r"^time_limit: expected a number, got 'x'"):
        _num("time_limit", "x")
    with pytest.raises(ValueError, match=r"^seeds must be integers in \[0, 2\*\*63 - 1\]"):
        parse_seeds(f"0,{MAX_SEED + 1}")
    assert _check_int("--top", 3, 1) == 3
    with pytest.raises(ValueError, match=r"^--top must be an integer >= 1, got 0$"):
        _check_int("--top", 0, 1)
