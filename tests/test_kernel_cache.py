"""numba's cache kept in step with the sources (``evacgym._kernel_cache``): a cache compiled from
other sources of a kernel module is removed, one compiled from these is kept, and modules without
kernels do not count."""

from pathlib import Path

from evacgym import _kernel_cache as kc


def _package(root: Path) -> Path:
    (root / "sub" / "__pycache__").mkdir(parents=True)
    (root / "__pycache__").mkdir()
    (root / "kernels.py").write_text("import numba\n")
    (root / "sub" / "more.py").write_text("from numba import njit\n")
    (root / "report.py").write_text("print('no kernels here')\n")
    return root


def test_a_cache_of_other_sources_is_removed_and_one_of_these_kept(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    root = _package(tmp_path / "pkg")
    stale = [root / "__pycache__" / "kernels.f-3.py311.nbi", root / "sub" / "__pycache__" / "more.g-1.py311.1.nbc"]
    for f in stale:
        f.write_bytes(b"old")
    other = root / "sub" / "__pycache__" / "more.cpython-311.pyc"
    other.write_bytes(b"pyc")
    assert kc.sync(root) == 2  # no stamp yet: the caches' sources are unknown
    assert not any(f.exists() for f in stale) and other.exists()
    stamp = root / "__pycache__" / kc.STAMP.name
    assert stamp.read_text().strip() == kc.source_hash(root)
    for f in stale:
        f.write_bytes(b"new")
    assert kc.sync(root) == 0 and all(f.exists() for f in stale)  # in step: kept
    (root / "report.py").write_text("print('edited')\n")  # a module without kernels
    assert kc.sync(root) == 0 and all(f.exists() for f in stale)
    (root / "sub" / "more.py").write_text("from numba import njit  # a callee changed\n")
    assert kc.sync(root) == 2 and not any(f.exists() for f in stale)


def test_numba_cache_dir_is_left_to_the_user(tmp_path, monkeypatch):
    root = _package(tmp_path / "pkg")
    f = root / "__pycache__" / "kernels.f-3.py311.nbi"
    f.write_bytes(b"old")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "elsewhere"))
    assert kc.sync(root) == 0 and f.exists()


def test_the_engine_import_leaves_the_package_in_step():
    import evacgym.sfm  # noqa: F401 - its import runs sync()

    assert kc.STAMP.read_text().strip() == kc.source_hash()
