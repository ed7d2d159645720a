"""numba's on-disk kernel cache, kept in step with evacgym's sources.

numba keys a cached kernel (``cache=True``) on the stamp of the file that defines it, and of no other
file. evacgym's kernels call and inline kernels of other modules (``simulate._field_arrays`` compiles
``floor_field._march`` into itself), so a change in one module can leave another module's cached
kernel compiled with the old code: after a ``git checkout`` or an edit, a silently stale kernel and
wrong numbers, with the tests that would catch it passing on the stale cache.

:func:`sync` (called once when the engine is imported, before any kernel is compiled or loaded)
hashes every ``.py`` file of the package that uses numba and compares the hash with the one stored beside the caches
(``evacgym/__pycache__/numba-sources.sha256``). When they differ, evacgym's own cache files
(``*.nbi``, ``*.nbc`` in its ``__pycache__`` folders) are removed, and numba compiles afresh on
first use. Nothing else is touched: not another package's caches, nor a cache under
``NUMBA_CACHE_DIR`` (set it and keep that folder in step yourself). A package folder that is not
writable (an installed wheel, whose sources do not change) is left as it is.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from ._fileio import atomic_write_text

__all__ = ["sync", "source_hash", "STAMP"]

_ROOT = Path(__file__).resolve().parent
#: The file holding the hash of the sources the cache files were compiled from.
STAMP = _ROOT / "__pycache__" / "numba-sources.sha256"


def source_hash(root: Path = _ROOT) -> str:
    """SHA-256 over the relative path and bytes of every ``.py`` file under ``root`` that mentions
    numba (a kernel only calls kernels), in sorted order: editing a module without kernels keeps
    the caches."""
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        text = path.read_bytes()
        if b"numba" not in text:
            continue
        h.update(path.relative_to(root).as_posix().encode())
        h.update(b"\0")
        h.update(text)
        h.update(b"\0")
    return h.hexdigest()


def sync(root: Path = _ROOT) -> int:
    """Remove ``root``'s numba cache files if its sources changed since they were written; returns
    how many were removed (0 when in step, when ``NUMBA_CACHE_DIR`` is set, or when not writable)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return 0
    stamp = root / "__pycache__" / STAMP.name
    try:
        digest = source_hash(root)
        if stamp.is_file() and stamp.read_text().strip() == digest:
            return 0
        removed = 0
        for cache in root.rglob("__pycache__"):
            for f in list(cache.glob("*.nbi")) + list(cache.glob("*.nbc")):
                try:
                    f.unlink()
                    removed += 1
                except FileNotFoundError:  # another process removed it first
                    pass
        stamp.parent.mkdir(exist_ok=True)
        atomic_write_text(stamp, digest + "\n")
        return removed
    except OSError:  # a read-only install: its sources and caches do not change under it
        return 0
