"""Executors that run sweep tasks: in this process, on local worker processes, or on Dask.

Every executor has ``run(tasks) -> iterator of (task, outcome)`` yielding in completion order, where
``outcome`` is the row of :func:`evacgym.runs.sweep.run_task` or a :class:`TaskFailure`. The row
depends only on the task (its seed is part of it), so all executors give the same rows.

* :class:`SerialExecutor` — in this process, one after the other (debugging, tiny sweeps).
* :class:`LocalExecutor` — ``K`` worker processes (``spawn``; default all cores). The parent sends
  one task at a time to each worker over its own pipe, so it always knows which task a worker holds:
  when a worker process dies mid-task (segfault, OOM kill, ``os._exit``) that task is sent to a fresh
  worker, up to ``max_attempts`` times, and the others carry on. A task that raises a Python
  exception is retried ``retries`` times. Workers exit by themselves when the parent goes away.
* :class:`PersistentLocalExecutor` — local worker processes kept alive across ``run`` calls (for the
  many small batches of a design search).
* :class:`DaskExecutor` — ``dask.distributed``: ``Client(address)`` (``"tcp://host:8786"``, a
  dask-jobqueue or Kubernetes scheduler, or ``"local"`` for a ``LocalCluster`` on this machine), or
  an existing ``client``. One task per run (``client.map`` with per-task keys, ``retries`` for
  exceptions); a dead worker's tasks are rescheduled by the scheduler (up to
  ``distributed.scheduler.allowed-failures`` deaths per task, then ``KilledWorker``). The workers
  must be able to import ``evacgym`` (install the package in their environment).
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import os
import signal
import traceback
from collections import deque
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from multiprocessing.connection import wait
from typing import Any, Callable, Iterator, Sequence

from .sweep import Task, run_task

__all__ = ["TaskFailure", "connect_dask", "SerialExecutor", "BatchExecutor", "LocalExecutor", "DaskExecutor",
           "PersistentLocalExecutor", "make_executor", "make_search_executor"]


@dataclass
class TaskFailure:
    """A task that could not produce a row (after its retries)."""

    error: str
    attempts: int


def _describe(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


class SerialExecutor:
    """Run tasks one after the other in this process."""

    def __init__(self, retries: int = 0) -> None:
        self.retries = int(retries)

    def run(self, tasks: Sequence[Task]) -> Iterator[tuple[Task, Any]]:
        for t in tasks:
            for attempt in range(1, self.retries + 2):
                try:
                    row = run_task(t)
                except Exception as exc:  # noqa: BLE001 - reported as a failure
                    if attempt > self.retries:
                        yield t, TaskFailure(_describe(exc), attempt)
                    continue
                yield t, row
                break


class BatchExecutor:
    """Run tasks in this process as batches of the batched engine (:func:`.sweep.run_tasks`), on
    ``threads`` threads (default numba's, i.e. the cores): no worker processes, no pickling, each
    row the same as :func:`run_task` gives. ``batch`` tasks go to the engine at a time (rows are
    yielded, and so can be stored, batch by batch). A batch that raises (not a simulation error,
    which is a row) is retried task by task."""

    def __init__(self, threads: int | None = None, batch: int = 64) -> None:
        if isinstance(batch, bool) or not isinstance(batch, int) or batch < 1:
            raise ValueError(f"batch must be an integer >= 1, got {batch!r}")
        self.threads = threads
        self.batch = batch

    def run(self, tasks: Sequence[Task]) -> Iterator[tuple[Task, Any]]:
        from .sweep import run_tasks

        tasks = list(tasks)
        for k in range(0, len(tasks), self.batch):
            chunk = tasks[k:k + self.batch]
            try:
                rows = run_tasks(chunk, threads=self.threads)
            except Exception:  # noqa: BLE001 - isolate the failing task
                yield from SerialExecutor().run(chunk)
                continue
            yield from zip(chunk, rows)


def _worker_main(conn: Any) -> None:
    """Worker loop: receive a task dict, send ``("ok", row)`` or ``("exc", text)``; ``None`` stops."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and stops us
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return  # the parent is gone
        if msg is None:
            return
        try:
            out = ("ok", run_task(msg))
        except Exception as exc:  # noqa: BLE001 - sent back to the parent
            out = ("exc", _describe(exc) + "\n" + traceback.format_exc(limit=8))
        try:
            conn.send(out)
        except (BrokenPipeError, OSError):
            return


class _Worker:
    def __init__(self, ctx: Any) -> None:
        parent, child = ctx.Pipe(duplex=True)
        self.proc = ctx.Process(target=_worker_main, args=(child,), daemon=True, name="evacgym-sweep-worker")
        self.proc.start()
        child.close()
        self.conn = parent
        self.task: Task | None = None

    def stop(self) -> None:
        try:
            self.conn.send(None)
        except (BrokenPipeError, OSError):
            pass

    def kill(self) -> None:
        if self.proc.is_alive():
            self.proc.terminate()
        self.proc.join(timeout=5)
        self.conn.close()


class LocalExecutor:
    """Worker processes on this machine (see the module docstring).

    Args:
        workers: number of processes (default ``os.cpu_count()``).
        max_attempts: how many times a task may be started when its worker keeps dying.
        retries: extra attempts for a task that raises a Python exception.
        start_method: ``multiprocessing`` start method (``"spawn"`` is safe with numba and threads).
    """

    def __init__(self, workers: int | None = None, *, max_attempts: int = 3, retries: int = 1,
                 start_method: str = "spawn") -> None:
        if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
            raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
        self.workers = workers or os.cpu_count() or 1
        if max_attempts < 1:
            raise ValueError(f"max_attempts must be >= 1, got {max_attempts!r}")
        self.max_attempts = int(max_attempts)
        self.retries = int(retries)
        self.start_method = start_method
        #: Worker deaths seen during the last :meth:`run`.
        self.deaths = 0

    def run(self, tasks: Sequence[Task]) -> Iterator[tuple[Task, Any]]:
        if not tasks:
            return
        ctx = mp.get_context(self.start_method)
        pending: deque[Task] = deque(tasks)
        starts: dict[str, int] = {}
        raised: dict[str, int] = {}
        pool = [_Worker(ctx) for _ in range(min(self.workers, len(tasks)))]
        self.deaths = 0
        try:
            while pending or any(w.task is not None for w in pool):
                for w in pool:
                    if w.task is None and pending:
                        t = pending.popleft()
                        starts[t.key] = starts.get(t.key, 0) + 1
                        try:
                            w.conn.send(t.to_dict())
                            w.task = t
                        except (BrokenPipeError, OSError):
                            pending.appendleft(t)  # dead already; handled below
                            starts[t.key] -= 1
                objs = [w.conn for w in pool if w.task is not None] + [w.proc.sentinel for w in pool]
                ready = set(wait(objs, timeout=1.0))
                for i, w in enumerate(pool):
                    dead = False
                    if w.task is not None and w.conn in ready:
                        try:
                            kind, payload = w.conn.recv()
                        except (EOFError, OSError):
                            dead = True
                        else:
                            t, w.task = w.task, None
                            if kind == "ok":
                                yield t, payload
                            else:
                                raised[t.key] = raised.get(t.key, 0) + 1
                                if raised[t.key] > self.retries:
                                    yield t, TaskFailure(payload, starts[t.key])
                                else:
                                    pending.appendleft(t)
                    if dead or (w.proc.sentinel in ready and not w.proc.is_alive()):
                        self.deaths += 1
                        t, w.task = w.task, None
                        w.kill()
                        if t is not None:
                            if starts[t.key] >= self.max_attempts:
                                yield t, TaskFailure(
                                    f"worker process died {starts[t.key]} times running this task "
                                    f"(last exit code {w.proc.exitcode})", starts[t.key])
                            else:
                                pending.appendleft(t)
                        pool[i] = _Worker(ctx) if pending else None  # type: ignore[call-overload]
                pool = [w for w in pool if w is not None]
                if not pool and pending:
                    pool = [_Worker(ctx)]
        finally:
            live = [w for w in pool if w is not None]
            for w in live:
                w.stop()
            for w in live:
                w.proc.join(timeout=5)
                w.kill()


class DaskExecutor:
    """Run tasks on a ``dask.distributed`` cluster (see the module docstring).

    Args:
        address: scheduler address (``"tcp://host:8786"``), or ``"local"`` for a ``LocalCluster``
            of ``workers`` single-threaded processes on this machine.
        client: an existing ``dask.distributed.Client`` (then ``address`` is ignored).
        retries: extra attempts for a task that raises.
        workers: size of the ``"local"`` cluster (default all cores).
    """

    def __init__(self, address: str | None = None, *, client: Any = None, retries: int = 1,
                 workers: int | None = None) -> None:
        if client is None and not address:
            raise ValueError("scheduler: give a scheduler address (tcp://host:port) or 'local'")
        self.address = address
        self.client = client
        self.retries = int(retries)
        self.workers = workers

    def _connect(self) -> tuple[Any, list]:
        if self.client is not None:
            return self.client, []
        return connect_dask(self.address, self.workers or os.cpu_count() or 1)

    def run(self, tasks: Sequence[Task]) -> Iterator[tuple[Task, Any]]:
        if not tasks:
            return
        from dask.distributed import as_completed

        client, owned = self._connect()
        futs = []
        try:
            keys = [f"evacgym-run-{t.key}" for t in tasks]
            futs = client.map(run_task, [t.to_dict() for t in tasks], key=keys, retries=self.retries, pure=False)
            by_key = {f.key: t for f, t in zip(futs, tasks)}
            for fut in as_completed(futs):
                t = by_key[fut.key]
                if fut.status == "finished":
                    yield t, fut.result()
                else:
                    exc = fut.exception()
                    yield t, TaskFailure(_describe(exc), self.retries + 1)
                fut.release()
        finally:
            try:
                client.cancel([f for f in futs if not f.done()])
            except Exception:  # noqa: BLE001 - best effort on the way out
                pass
            for obj in owned:
                obj.close()


def connect_dask(address: str, n_workers: int, flag: str = "scheduler") -> tuple[Any, list]:
    """A Dask client for ``address`` (``"local"``: a LocalCluster of ``n_workers`` processes, one
    thread each) and the objects to close after; errors are one line naming ``flag``."""
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ValueError(f"{flag}: dask.distributed is not installed (pip install 'evacgym[dist]')") from exc
    if address == "local":
        cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=None)
        client = Client(cluster)
        return client, [client, cluster]
    try:
        client = Client(address, timeout="30s")
    except (OSError, TimeoutError) as exc:
        raise ValueError(f"{flag}: cannot connect to {address!r}: {exc}") from None
    return client, [client]


def make_executor(workers: int | None = None, scheduler: str | None = None) -> Any:
    """The executor for CLI options: ``--scheduler ADDRESS`` -> :class:`DaskExecutor`;
    ``--workers 0`` -> :class:`BatchExecutor` (this process, batches on all cores); otherwise
    :class:`LocalExecutor` with ``workers``."""
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 0):
        raise ValueError(f"workers must be an integer >= 0, got {workers!r}")
    if scheduler:
        return DaskExecutor(scheduler, workers=workers or None)
    if workers == 0:
        return BatchExecutor()
    return LocalExecutor(workers)


class PersistentLocalExecutor:
    """Local worker processes (``spawn``) kept alive across :meth:`run` calls.

    Same ``run(tasks) -> iterator of (task, row | TaskFailure)`` contract as the executors of
    this module (rows depend only on the task). A search sends many small
    batches; :class:`LocalExecutor` starts fresh workers for each batch
    (seconds of interpreter and numba start-up), this one starts them once. A task whose worker dies
    is retried once on a fresh pool, then reported as a failure. Call :meth:`close` (or use ``with``).
    """

    def __init__(self, workers: int | None = None) -> None:
        if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
            raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
        self.workers = workers or os.cpu_count() or 1
        self._pool = None

    def _get(self) -> cf.ProcessPoolExecutor:
        """The worker pool (started on first use)."""
        if self._pool is None:
            from .._procs import die_with_parent

            # spawn: no inherited numba/thread state; workers end with this process if it is killed
            self._pool = cf.ProcessPoolExecutor(max_workers=self.workers, mp_context=mp.get_context("spawn"),
                                                initializer=die_with_parent, initargs=(os.getpid(),))
        return self._pool

    def run(self, tasks: Sequence[Task]) -> Iterator[tuple[Task, Any]]:
        todo, attempt = list(tasks), 0
        while todo:
            attempt += 1
            pool = self._get()
            futs = {pool.submit(run_task, t.to_dict()): t for t in todo}
            todo = []
            for f in cf.as_completed(futs):
                t = futs[f]
                try:
                    yield t, f.result()
                except BrokenProcessPool:
                    if attempt >= 2:
                        yield t, TaskFailure("worker process died (twice)", attempt)
                    else:
                        todo.append(t)
                except Exception as exc:  # noqa: BLE001 - reported as a failure
                    yield t, TaskFailure(f"{type(exc).__name__}: {exc}", attempt)
            if todo:
                self.close()

    def close(self) -> None:
        """Shut the worker pool down (a later :meth:`run` starts a new one)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def __enter__(self) -> "PersistentLocalExecutor":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def make_search_executor(workers: int | None = None,
                         scheduler: str | None = None) -> tuple[Any, Callable[[], None]]:
    """Executor for many small batches (a searcher's generations): by default and with ``workers=0``
    :class:`BatchExecutor` (this process, each generation one batch of the batched engine on all
    cores); ``scheduler`` a Dask executor on one client kept for the whole study (``"local"``: a
    ``LocalCluster`` of ``workers`` processes); ``workers >= 1`` :class:`PersistentLocalExecutor`
    with that many processes. Returns ``(executor, close)``."""
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 0):
        raise ValueError(f"workers must be an integer >= 0, got {workers!r}")
    if scheduler:
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise ValueError("scheduler: dask.distributed is not installed (pip install 'evacgym[dist]')") from exc
        if scheduler == "local":
            cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                                   dashboard_address=None)
            client = Client(cluster)
        else:
            cluster = None
            try:
                client = Client(scheduler, timeout="30s")
            except (OSError, TimeoutError) as exc:
                raise ValueError(f"scheduler: cannot connect to {scheduler!r}: {exc}") from None

        def close() -> None:
            client.close()
            if cluster is not None:
                cluster.close()

        return DaskExecutor(client=client), close
    if not workers:
        return BatchExecutor(), lambda: None
    ex = PersistentLocalExecutor(workers)
    return ex, ex.close
