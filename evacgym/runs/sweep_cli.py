"""``evacgym sweep``: run a grid of evacuations into a results store (resumable), locally or on Dask.

Examples::

    evacgym sweep --layout one-door,two-door --d 2:5 --w 2:12 --vd 3,6 --seeds 30 --store runs.sqlite
    evacgym sweep --file sweep.toml --workers 2
    evacgym sweep --file sweep.toml --scheduler tcp://10.0.0.5:8786
    evacgym sweep --store runs.sqlite --export runs.parquet       # export only

Re-running the same command skips the runs already in the store.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .._fileio import check_link, check_writable, is_read_only
from .._cliargs import MAX_SEED, int_arg, real_arg
from .sweep import MAX_TASKS

_GRID_FLAGS = ("layout", "family", "param", "d", "w", "none_w", "vd", "n", "seeds", "seed_base", "dt", "time_limit",
               "option")


def add_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("grid (or --file)")
    g.add_argument("--file", help="sweep file (.toml or .json) with the grid; see evacgym.runs.sweep")
    g.add_argument("--layout", help="layouts: none, one-door, two-door, comma-separated (default none)")
    g.add_argument("--family", help="scene families by name, comma-separated (any registered family; same as "
                                    "--layout, whose axes --param names)")
    g.add_argument("--param", action="append", metavar="NAME=VALUES",
                   help="a family parameter's values: list '0.3,0.5' or range 'lo:hi[:step]' (repeat per parameter; "
                        "the others take the family's defaults)")
    g.add_argument("--d", help="vestibule widths [agent diameters]: list '2,4' or range '2:5[:step]' (default 4)")
    g.add_argument("--w", help="vestibule door widths [agent diameters] (exit width for layout none)")
    g.add_argument("--none-w", dest="none_w", help="exit widths for layout none when vestibule layouts share the grid "
                                                   "(default 4)")
    g.add_argument("--vd", help="desired speeds v_d [m/s] (default 6)")
    g.add_argument("--n", help="numbers of agents (default 200)")
    g.add_argument("--seeds", help="an integer n (n seeds from --seed-base) or a list/range of seeds (default 1)")
    g.add_argument("--seed-base", dest="seed_base", type=int_arg(0, MAX_SEED),
                   help="first seed when --seeds is a count (default 0)")
    g.add_argument("--dt", help="time steps [s] (default: the engine's default step)")
    g.add_argument("--time-limit", dest="time_limit", type=real_arg(0, 1e5, low_open=True, unit="s"),
                   help="simulated time limit [s] (default 300)")
    g.add_argument("--option", action="append", metavar="KEY=VALUE",
                   help="engine option passed to simulate or SFMParams (repeatable), e.g. routing=centre, kappa_w=1e5; "
                        "booleans are true/false/1/0; all options are checked before anything runs")
    g.add_argument("--max-tasks", dest="max_tasks", type=int_arg(1, 2_000_000), default=MAX_TASKS,
                   help=f"refuse plans of more tasks than this (default {MAX_TASKS})")
    r = p.add_argument_group("running")
    r.add_argument("--store", help="results store (SQLite; default: the file's 'store' or sweep.sqlite)")
    r.add_argument("--workers", type=int_arg(0, 4096), default=None,
                   help="local worker processes (default all cores; 0 runs in this process)")
    r.add_argument("--scheduler", help="Dask scheduler address (tcp://host:port), or 'local' for a LocalCluster")
    r.add_argument("--allow-mixed", dest="allow_mixed", action="store_true",
                   help="accept rows of another engine version or dt in the store")
    r.add_argument("--dry-run", dest="dry_run", action="store_true", help="list what would run, run nothing")
    r.add_argument("--no-progress", dest="no_progress", action="store_true", help="no progress bar")
    r.add_argument("--export", help="after the sweep, write the store to this .csv or .parquet file")
    r.add_argument("--table", type=int_arg(0, 10**6), default=40, help="print at most this many points in the summary (default 40)")


def _options(items: list[str] | None) -> dict:
    """``--option KEY=VALUE`` items as a dict (values parsed as JSON where they are JSON, else kept
    as strings), checked by :func:`~evacgym.runs.sweep.check_options` (names and types)."""
    from .sweep import check_options

    out = {}
    for item in items or []:
        if "=" not in item:
            raise ValueError(f"--option: expected KEY=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        k = k.strip()
        if not k:
            raise ValueError(f"--option: empty KEY in {item!r}")
        try:
            out[k] = json.loads(v)
        except json.JSONDecodeError:
            out[k] = v
        if isinstance(out[k], float) and not (out[k] == out[k] and abs(out[k]) != float("inf")):
            raise ValueError(f"--option {k}: expected a finite number, got {v!r}")
    try:
        check_options(out)
    except ValueError as exc:
        raise ValueError(f"--option: {exc}") from None
    return out


def build_spec(args: argparse.Namespace):
    """The :class:`~evacgym.runs.sweep.SweepSpec` and store path the arguments describe
    (``(None, store)`` when no grid is given)."""
    from .sweep import SweepSpec, grid_from_mapping, load_spec

    given = [f for f in _GRID_FLAGS if getattr(args, f, None) is not None]
    store = args.store
    if args.file:
        if given:
            raise ValueError(f"give the grid either in --file or with flags, not both (got --{given[0].replace('_', '-')})")
        spec, raw = load_spec(args.file)
        return spec, store or raw.get("store") or "sweep.sqlite"

    if not given:
        return None, store or "sweep.sqlite"
    if args.layout is not None and args.family is not None:
        raise ValueError("give --layout or --family, not both (they name the same axis)")
    m = {"layout": args.family if args.family is not None else args.layout, "d": args.d, "w": args.w,
         "none_w": args.none_w, "v_d": args.vd, "n": args.n,
         "seeds": args.seeds, "seed_base": args.seed_base, "dt": args.dt, "time_limit": args.time_limit,
         "options": _options(args.option), "params": _params(args.param)}
    try:
        spec = SweepSpec([grid_from_mapping({k: v for k, v in m.items() if v is not None})])
        spec.tasks(max_tasks=getattr(args, "max_tasks", None) or MAX_TASKS)  # the grid's own checks, by flag
    except ValueError as exc:
        raise ValueError(_name_flag(str(exc))) from None
    return spec, store or "sweep.sqlite"


def _params(items: list[str] | None) -> dict[str, str] | None:
    """``--param NAME=VALUES`` flags as ``{name: values}`` (values parsed by the grid)."""
    if not items:
        return None
    out: dict[str, str] = {}
    for it in items:
        name, sep, values = it.partition("=")
        name = name.strip()
        if not sep or not name.isidentifier() or not values.strip():
            raise ValueError(f"--param must be NAME=VALUES (e.g. radius=0.3:0.7:0.2), got {it!r}")
        if name in out:
            raise ValueError(f"--param {name} is given twice")
        if name in ("d", "w"):
            raise ValueError(f"--param {name}: give it as --{name}")
        out[name] = values.strip()
    return out


#: Leading parameter name of a grid error -> the flag that sets it.
_FLAG_OF = {"layout": "--layout", "params": "--param", "--param": "--param", "d": "--d", "w": "--w", "door_width": "--w", "none_w": "--none-w",
            "v_d": "--vd", "n_agents": "--n", "seeds": "--seeds", "seed_base": "--seed-base", "dt": "--dt",
            "time_limit": "--time-limit"}


def _name_flag(msg: str) -> str:
    """Prefix a grid error with the flag its parameter comes from (``"--vd: v_d must be ..."``)."""
    import re

    m = re.match(r"([a-z_]+)", msg)
    flag = _FLAG_OF.get(m.group(1)) if m else None
    return f"{flag}: {msg}" if flag else msg


def _open_store(path: str, allow_mixed: bool):
    """The store for a sweep: writable, or read-only when the file is (then nothing may run)."""
    from .store import ResultStore

    p = Path(path)
    check_link(p, "--store")
    if p.is_dir():
        raise ValueError(f"--store {path!r} is a folder, not a results store file")
    if p.is_file() and is_read_only(p):
        return ResultStore(p, readonly=True, allow_mixed=allow_mixed)
    if not p.exists():
        check_writable(p, "--store")
    return ResultStore(p, allow_mixed=allow_mixed)


def _dry_run(tasks: list, store_path: str) -> int:
    """``--dry-run``: list what would run; creates nothing (no store, no folder): an existing store
    is only read, a missing one only checked to be creatable."""
    from .store import ResultStore
    from .sweep import preflight

    p = Path(store_path)
    check_link(p, "--store")
    if p.is_dir():
        raise ValueError(f"--store {store_path!r} is a folder, not a results store file")
    if p.exists():
        with ResultStore(p, readonly=True) as store:
            done = store.done_keys()
        where = f"already in {store_path}"
    else:
        check_writable(p, "--store", create=False)
        done = set()
        where = f"already in {store_path} (it does not exist yet; a run creates it)"
    todo = [t for t in tasks if t.key not in done]
    if todo:
        preflight(todo)  # every option value, as a real run checks it first
    print(f"{len(tasks)} tasks, {len(tasks) - len(todo)} {where}, {len(todo)} to run")
    for t in todo[:20]:
        print("  " + t.label() + f" dt={t.dt:g}")
    if len(todo) > 20:
        print(f"  ... {len(todo) - 20} more")
    return 0


def run(args: argparse.Namespace) -> int:
    """Run (or plan, with ``--dry-run``) the sweep. Everything is checked before any task runs:
    the grid and its size, every engine option (:func:`~evacgym.runs.sweep.preflight`), the
    store (a folder, a corrupt or read-only file) and the ``--export`` path."""
    from .executors import make_executor
    from .stats import aggregate, format_table
    from .store import ResultStore
    from .sweep import preflight, run_sweep

    if args.export:
        if Path(args.export).suffix.lower() not in (".csv", ".parquet"):
            raise ValueError(f"--export must end in .csv or .parquet, got {args.export!r}")
        check_writable(args.export, "--export", create=not args.dry_run)
    spec, store_path = build_spec(args)
    if args.dry_run and spec is not None:
        return _dry_run(spec.tasks(max_tasks=args.max_tasks), store_path)
    if spec is None:
        if not args.export:
            raise ValueError("nothing to do: give a grid (--layout/--w/... or --file) or --export")
        with ResultStore(store_path, readonly=True) as store:
            out = store.export(args.export)
            print(f"wrote {len(store)} rows of {store_path} to {out}")
        return 0
    tasks = spec.tasks(max_tasks=args.max_tasks)
    executor = make_executor(args.workers, args.scheduler)
    with _open_store(store_path, args.allow_mixed) as store:
        if len(store) and not store.readonly:
            store.check_tasks(tasks)
        done = store.done_keys()
        todo = [t for t in tasks if t.key not in done]
        if todo:
            preflight(todo)  # every option value, before anything runs
        if store.readonly and todo:
            raise ValueError(f"--store {store_path!r} is a read-only file and {len(todo)} of the {len(tasks)} "
                             "tasks are not in it; make it writable or use another store")
        if not todo:
            from .sweep import SweepReport

            report = SweepReport(total=len(tasks), skipped=len(tasks))
        else:
            print(f"sweep: {len(tasks)} tasks into {store_path} on {type(executor).__name__}"
                  + (f" ({args.scheduler})" if args.scheduler else ""), file=sys.stderr)
            try:
                report = run_sweep(tasks, store, executor, progress=not args.no_progress)
            except KeyboardInterrupt:
                print(f"interrupted: {len(store)} rows are safe in {store_path}; re-run the command to resume",
                      file=sys.stderr)
                return 130
        keys = {t.key for t in tasks}
        rows = [r for r in store.rows() if r["key"] in keys]
        print(report.line())
        if rows and args.table > 0:
            print(format_table(aggregate(rows), limit=args.table))
        for label, err in report.failures[:5]:
            print(f"failed: {label}: {err.splitlines()[0] if err else ''}", file=sys.stderr)
        if args.export:
            out = store.export(args.export)
            print(f"wrote {len(store)} rows to {out}")
    return 0 if report.complete else 1
