"""Atomic output files with the mode the umask implies, and writability checks.

Every results file evacgym writes (trajectories, exports, reports, JSON results) goes through
:func:`atomic_path`: the content is written to a temporary file in the target's folder, which is
then given the permissions a plain ``open(path, "w")`` would give (``0o666 & ~umask``, e.g. 0644
under umask 022; :func:`tempfile.mkstemp` alone gives 0600) and renamed over the target with
:func:`os.replace`. A reader sees either the old file or the complete new one, never a part.

:func:`check_writable` tells up front (before an expensive run) whether a path can be written,
with a one-line reason.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any, Callable, Iterator

__all__ = ["current_umask", "file_mode", "atomic_path", "atomic_write_text", "atomic_write_json",
           "check_writable", "check_link", "is_read_only"]


def is_read_only(path: str | os.PathLike) -> bool:
    """Whether an existing file is read-only: this process may not write it, or no write
    permission bit is set at all (a ``chmod a-w`` file counts as read-only even for root)."""
    p = Path(path)
    return not os.access(p, os.W_OK) or not (p.stat().st_mode & 0o222)


def current_umask() -> int:
    """The process's umask, read without changing it where the OS allows (``/proc/self/status``
    on Linux; elsewhere by setting and restoring it)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except OSError:
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def file_mode(base: int = 0o666) -> int:
    """The mode a new file gets from ``open()``: ``base & ~umask`` (0644 under umask 022)."""
    return base & ~current_umask()


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, *, suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on a clean exit give it the umask's mode and
    rename it over ``path`` (atomic); on an exception remove it and re-raise.

    The parent folder is created if missing. ``suffix`` is the temporary file's ending (some
    writers choose the format from it, e.g. ``".png"``).
    """
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{out.name}.", suffix=suffix, dir=out.parent)
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        os.chmod(tmp, file_mode())
        os.replace(tmp, out)
    finally:
        if tmp.exists():
            tmp.unlink()


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (see :func:`atomic_path`); returns the path."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def atomic_write_json(path: str | os.PathLike, obj: Any, *, indent: int | None = 1,
                      default: Callable[[Any], Any] | None = None) -> Path:
    """Write ``obj`` as JSON (with a final newline) to ``path`` atomically; returns the path."""
    return atomic_write_text(path, json.dumps(obj, indent=indent, default=default) + "\n")


def check_link(path: str | os.PathLike, what: str = "output") -> Path:
    """Refuse (``ValueError``, one line) a ``path`` that is a symbolic link (dangling or not) to a
    place outside the folder the path names: writing through it would put the file (a database,
    a report) somewhere the user did not ask for. A link within that folder is accepted."""
    p = Path(path)
    if p.is_symlink():
        folder = Path(os.path.realpath(p.parent if str(p.parent) else "."))
        target = Path(os.path.realpath(p))
        if folder != target.parent and folder not in target.parents:
            raise ValueError(f"{what} {str(p)!r} is a link to {str(target)!r}, outside its folder {str(folder)!r}; "
                             "refusing to write through it (remove the link or name the target)")
    return p


def check_writable(path: str | os.PathLike, what: str = "output", *, create: bool = True) -> Path:
    """Check that a file can be created or replaced at ``path`` (before a long run), creating
    missing parent folders; raise ``ValueError`` with a one-line reason otherwise.

    The check writes and removes a probe file in the target's folder, so it finds read-only
    folders, folders in the way and full disks (where a 1-byte write already fails) alike. A link
    leaving the path's folder is refused (:func:`check_link`). ``create=False`` (a dry run)
    creates nothing: missing folders are only checked to be creatable (the nearest existing one
    is a writable folder) and no probe is written.
    """
    p = Path(path)
    check_link(p, what)
    if p.is_dir():
        raise ValueError(f"{what} {str(p)!r} is a folder, not a file")
    if p.exists() and is_read_only(p):
        raise ValueError(f"{what} {str(p)!r} is not writable (read-only file)")
    if not create:
        up = Path(os.path.abspath(p)).parent
        while not up.exists() and up != up.parent:
            up = up.parent
        if not up.is_dir():
            raise ValueError(f"{what} {str(p)!r}: its folder cannot be created (a file is in the way)")
        if not os.access(up, os.W_OK | os.X_OK):
            raise ValueError(f"{what} {str(p)!r} is not writable: {str(up)!r} is a read-only folder")
        return p
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise ValueError(f"{what} {str(p)!r}: its folder cannot be created (a file is in the way)") from None
    except OSError as exc:
        raise ValueError(f"{what} {str(p)!r}: cannot create its folder: {exc.strerror or exc}") from None
    try:
        fd, probe = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".probe", dir=p.parent)
    except OSError as exc:
        raise ValueError(f"{what} {str(p)!r} is not writable: {exc.strerror or exc}") from None
    try:
        try:
            os.write(fd, b"0")
            os.fsync(fd)
        except OSError as exc:
            raise ValueError(f"{what} {str(p)!r} is not writable: {exc.strerror or exc}") from None
    finally:
        os.close(fd)
        os.unlink(probe)
    return p


def atomic_savefig(fig, path: str | os.PathLike, *, dpi: int = 110) -> None:
    """Save a matplotlib figure to ``path`` atomically (:func:`atomic_path`), then close it."""
    import matplotlib.pyplot as plt

    try:
        with atomic_path(path, suffix=Path(path).suffix) as tmp:
            fig.savefig(tmp, dpi=dpi)
    finally:
        plt.close(fig)
