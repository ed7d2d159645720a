"""Worker processes that end with the process that started them.

A ``ProcessPoolExecutor`` worker whose parent is killed (``kill``, a cluster's job limit, a closed
terminal) would otherwise go on simulating for nobody, holding the cores. :func:`die_with_parent`
is a pool ``initializer``: a daemon thread polls the parent's id and ends the worker once the
parent is gone (the worker is re-parented, so ``os.getppid()`` changes).
"""

from __future__ import annotations

import os
import threading
import time

__all__ = ["die_with_parent"]


def die_with_parent(parent_pid: int, interval: float = 1.0) -> None:
    """Start a daemon thread that ends this process (exit code 1) when ``parent_pid`` is no longer
    its parent; polls every ``interval`` seconds."""

    def watch() -> None:
        while True:
            if os.getppid() != parent_pid:
                os._exit(1)
            time.sleep(interval)

    threading.Thread(target=watch, name="die-with-parent", daemon=True).start()
