"""Train RL agents: ``evacgym train <trainer> [options]``.

Each trainer lives in its own module with ``add_arguments(parser)`` and ``run(args) -> int``
and is listed in :data:`TRAINERS`; add ``design`` or ``door-control`` by adding a line there.
Trainer modules must import torch and stable-baselines3 inside functions only, so that building
the ``evacgym`` parser stays cheap.

Many seeds (every trainer): ``--seeds SEEDS`` runs one training per seed, each with ``--seed S``
and ``--out OUT/seed_S`` (so each seed's model, checkpoints, ``config.json`` and results are its
own; a rerun resumes each where its trainer resumes). ``SEEDS`` is read as sweeps read it: a
count ``n`` (seeds ``0 .. n-1``), a list ``1,5,9`` or an inclusive range ``0:4`` (seeds 0 to 4).
Without ``--scheduler`` the seeds run one after the other in this process; with
``--scheduler ADDRESS`` (``tcp://host:8786``, or ``local`` for a ``LocalCluster`` of one
single-threaded worker process per seed, at most one per core) each seed is one Dask task, so the
trainings run side by side, one per worker. Dask workers must import ``evacgym`` with the trainer's
extras (``pip install torch==2.13.0 && pip install "evacgym[rl,dist]"``) and see ``OUT`` at the
same path (a shared filesystem for a remote cluster). A seed's training is the same on a worker as
in this process (the trainers fix torch to one thread and seed everything). ``OUT/seeds.json``
lists each seed, its folder and its outcome.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import time
import traceback
from pathlib import Path
from typing import Any

from .._cliargs import MAX_SEED

__all__ = ["TRAINERS", "MAX_SEEDS", "add_arguments", "run", "parse_seeds", "seed_out", "run_seeds", "train_one"]

#: trainer -> (module, one-line help)
TRAINERS: dict[str, tuple[str, str]] = {
    "pedestrians": ("evacgym.training.train_pedestrians",
                    "parameter-shared PPO where every pedestrian is an agent (PettingZoo env)"),
    "design": ("evacgym.training.train_design", "PPO or SAC choosing the vestibule design (VestibuleDesign-v1)"),
    "door-control": ("evacgym.training.train_door_control", "PPO opening and closing the vestibule doors (DoorControl-v2)"),
}

#: Most seeds one ``--seeds`` may ask for.
MAX_SEEDS = 1000


def parse_seeds(text: str) -> list[int]:
    """``--seeds``: a count ``n`` (``0 .. n-1``), or comma-separated seeds and inclusive ranges
    ``start:stop[:step]`` (``0:4`` is 0, 1, 2, 3, 4), as in ``evacgym sweep``; duplicates dropped,
    order kept. Seeds are integers in ``[0, 2**63 - 1]``, at most :data:`MAX_SEEDS` of them."""
    t = str(text).strip()
    if t.isdigit():
        n = int(t)
        if not 1 <= n <= MAX_SEEDS:
            raise argparse.ArgumentTypeError(f"a count of seeds must be in [1, {MAX_SEEDS}], got {text!r}")
        return list(range(n))
    seeds: list[int] = []
    parts = [p.strip() for p in t.split(",")]
    if not t or any(not p for p in parts):
        raise argparse.ArgumentTypeError(f"expected a count, a list 1,5,9 or a range 0:4[:step], got {text!r}")
    for part in parts:
        bits = [b.strip() for b in part.split(":")]
        if len(bits) > 3 or not all(b.isdigit() for b in bits):
            raise argparse.ArgumentTypeError(f"expected non-negative integers, a list 1,5,9 or a range 0:4[:step], "
                                             f"got {part!r}")
        if len(bits) == 1:
            new = [int(bits[0])]
        else:
            lo, hi, step = int(bits[0]), int(bits[1]), int(bits[2]) if len(bits) == 3 else 1
            if hi < lo or step < 1:
                raise argparse.ArgumentTypeError(f"a range is start:stop[:step] with stop >= start and step >= 1, "
                                                 f"got {part!r}")
            if (hi - lo) // step + 1 > MAX_SEEDS:
                raise argparse.ArgumentTypeError(f"at most {MAX_SEEDS} seeds, got {part!r}")
            new = list(range(lo, hi + 1, step))
        for s in new:
            if s > MAX_SEED:
                raise argparse.ArgumentTypeError(f"seeds must be integers in [0, 2**63 - 1], got {s}")
            if s not in seeds:
                seeds.append(s)
        if len(seeds) > MAX_SEEDS:
            raise argparse.ArgumentTypeError(f"at most {MAX_SEEDS} seeds, got {text!r}")
    return seeds


def seed_out(out: str | os.PathLike, seed: int) -> Path:
    """The output folder of ``seed`` under ``--out``: ``OUT/seed_<seed>``."""
    return Path(out) / f"seed_{int(seed)}"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="trainer", metavar="TRAINER", parser_class=type(parser))
    for name, (module, help_) in TRAINERS.items():
        try:
            mod = importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name and exc.name.startswith("evacgym"):
                continue  # trainer not built yet
            raise
        p = sub.add_parser(name, help=help_, description=help_)
        mod.add_arguments(p)
        _add_seed_arguments(p)
        p.set_defaults(_train=mod.run, _trainer=name)
    parser.set_defaults(_train_parser=parser)


def _add_seed_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("many seeds (one training per seed)")
    g.add_argument("--seeds", type=parse_seeds, default=None, metavar="SEEDS",
                   help="one training per seed into OUT/seed_S: a count n (0..n-1), a list 1,5,9 or an inclusive "
                        "range 0:4 (instead of --seed)")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="with --seeds: run the seeds as Dask tasks, one per worker: a scheduler address "
                        "(tcp://host:8786) or 'local' for a LocalCluster on this machine (default: one after another "
                        "in this process)")
    # --seed's own default is restored in run(); None here tells "--seed given" from "not given".
    p.set_defaults(_seed_default=p.get_default("seed"), seed=None)


def run(args: argparse.Namespace) -> int:
    train = getattr(args, "_train", None)
    if train is None:
        args._train_parser.print_help()
        return 2
    seeds = getattr(args, "seeds", None)
    if seeds is not None and args.seed is not None:
        raise ValueError("give --seed or --seeds, not both")
    if args.scheduler and seeds is None:
        raise ValueError("--scheduler runs the seeds of --seeds; give --seeds too (e.g. --seeds 0:3)")
    if seeds is None:
        if args.seed is None:
            args.seed = args._seed_default
        return int(train(args) or 0)
    return run_seeds(args._trainer, _plain(args), seeds, scheduler=args.scheduler)


def _plain(args: argparse.Namespace) -> dict:
    """The trainer's arguments as plain data (no parser internals), to send to a worker."""
    skip = {"_train", "_train_parser", "_run", "_trainer", "_seed_default", "seeds", "scheduler", "command", "trainer"}
    return {k: v for k, v in vars(args).items() if k not in skip}


def train_one(trainer: str, kwargs: dict) -> int:
    """Run ``trainer``'s ``run`` on the arguments ``kwargs`` (a Dask task; also the local path)."""
    if trainer not in TRAINERS:
        raise ValueError(f"trainer must be one of {sorted(TRAINERS)}, got {trainer!r}")
    mod = importlib.import_module(TRAINERS[trainer][0])
    return int(mod.run(argparse.Namespace(**kwargs)) or 0)


def _seed_kwargs(kwargs: dict, seed: int, out: Path) -> dict:
    return {**kwargs, "seed": int(seed), "out": str(seed_out(out, seed))}


def _connect(scheduler: str, n_workers: int) -> tuple[Any, list]:
    """A Dask client for ``scheduler`` and what to close after (the sweeps' connection)."""
    from ..runs.executors import connect_dask

    return connect_dask(scheduler, n_workers, flag="--scheduler")


def run_seeds(trainer: str, kwargs: dict, seeds: list[int], *, scheduler: str | None = None,
              client: Any = None) -> int:
    """One training of ``trainer`` per seed, into ``OUT/seed_S`` (``OUT`` is ``kwargs["out"]``).

    Locally one after the other (``scheduler`` and ``client`` ``None``), or as Dask tasks on
    ``client`` or on a client of ``scheduler`` (see the module doc). Writes ``OUT/seeds.json`` and
    returns 0 when every seed's training returned 0, else 1. A seed that fails does not stop the
    others; when *every* seed fails with a ``ValueError`` (bad input) that error is raised.
    """
    from .._fileio import atomic_write_json, check_writable

    if trainer not in TRAINERS:
        raise ValueError(f"trainer must be one of {sorted(TRAINERS)}, got {trainer!r}")
    if not seeds:
        raise ValueError("--seeds: no seeds given")
    out = Path(kwargs["out"]).resolve()  # workers may run in another folder
    check_writable(out / "seeds.json", "--out")
    on_dask = client is not None or bool(scheduler)
    where = "this process" if not on_dask else (f"Dask ({scheduler})" if scheduler else "Dask")
    print(f"train {trainer}: {len(seeds)} seeds ({seeds[0]}..{seeds[-1]}) into {out}/seed_S on {where}",
          file=sys.stderr, flush=True)
    outcomes: dict[int, dict] = {}
    t0 = time.perf_counter()
    if not on_dask:
        for s in seeds:
            try:
                rc = train_one(trainer, _seed_kwargs(kwargs, s, out))
                outcomes[s] = {"rc": rc, "error": None}
            except Exception as exc:  # noqa: BLE001 - reported per seed
                if len(seeds) == 1:
                    raise
                outcomes[s] = {"rc": 1, "error": f"{type(exc).__name__}: {exc}", "value_error": isinstance(exc, ValueError)}
                print(f"seed {s} failed: {outcomes[s]['error']}", file=sys.stderr, flush=True)
    else:
        from dask.distributed import as_completed

        # On a worker no progress bar (nobody sees it); the training is the same.
        kwargs = {**kwargs, "no_progress": True} if "no_progress" in kwargs else kwargs
        owned: list = []
        if client is None:
            client, owned = _connect(scheduler, min(len(seeds), os.cpu_count() or 1))
        futs = []
        try:
            token = f"{os.getpid()}-{time.time_ns()}"
            futs = [client.submit(train_one, trainer, _seed_kwargs(kwargs, s, out), key=f"evacgym-train-{trainer}-{s}-{token}",
                                  pure=False, retries=0) for s in seeds]
            seed_of = {f.key: s for f, s in zip(futs, seeds)}
            for fut in as_completed(futs):
                s = seed_of[fut.key]
                if fut.status == "finished":
                    outcomes[s] = {"rc": int(fut.result()), "error": None}
                else:
                    exc = fut.exception()
                    outcomes[s] = {"rc": 1, "error": f"{type(exc).__name__}: {exc}",
                                   "value_error": isinstance(exc, ValueError)}
                    tb = "".join(traceback.format_tb(fut.traceback(), limit=4)) if fut.traceback() else ""
                    print(f"seed {s} failed: {outcomes[s]['error']}\n{tb}", file=sys.stderr, flush=True)
                fut.release()
        finally:
            try:
                client.cancel([f for f in futs if not f.done()])
            except Exception:  # noqa: BLE001 - best effort on the way out
                pass
            for obj in owned:
                obj.close()
    wall = time.perf_counter() - t0
    failed = [s for s in seeds if outcomes[s]["rc"] != 0]
    if failed and all(outcomes[s].get("value_error") for s in seeds):
        raise ValueError(outcomes[seeds[0]]["error"].split(": ", 1)[-1])
    runs = [{"seed": s, "out": seed_out(out, s).name, "rc": outcomes[s]["rc"], "error": outcomes[s]["error"]}
            for s in seeds]
    atomic_write_json(out / "seeds.json", {"trainer": trainer, "seeds": list(seeds), "scheduler": scheduler,
                                           "wall_s": wall, "runs": runs}, indent=2)
    print(f"train {trainer}: {len(seeds) - len(failed)} of {len(seeds)} seeds trained ({wall:.1f} s); "
          f"{out / 'seeds.json'}")
    for s in failed:
        print(f"  seed {s}: {outcomes[s]['error'] or 'exit status ' + str(outcomes[s]['rc'])}")
    return 0 if not failed else 1
