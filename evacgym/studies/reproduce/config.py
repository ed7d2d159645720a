"""What ``evacgym reproduce`` runs: the :class:`Plan` (grid, seeds, crowd sizes), its presets, and
the command's :class:`Config` (plan plus output folder, executor and mode).

Nothing here simulates or writes; :meth:`Config.from_args` turns the parsed command line into a
checked config (one-line ``ValueError`` naming the flag), so a bad argument fails before any run.
"""

from __future__ import annotations

import argparse
import math
import shlex
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from ..._checks import integer, real
from ...sfm.readings import PAPER_READING

__all__ = ["Plan", "PRESETS", "Config", "plan_from_args", "command_line"]


@dataclass
class Plan:
    """What ``reproduce`` runs. Lengths in agent diameters, v_d in m/s, times in s."""

    name: str
    d: list[float]
    w_one: list[float]
    w_two: list[float]
    v_d: list[float]
    seeds: int
    n: int = 200
    none_w: list[float] = field(default_factory=lambda: [2.0, 3.0, 4.0, 5.0, 6.0])
    none_vd: list[float] = field(default_factory=lambda: [6.0])
    n_large: int = 600
    d_large: list[float] = field(default_factory=lambda: [4.0])
    w_large: list[float] = field(default_factory=lambda: [6.0, 8.0])
    seeds_large: int = 2
    dt: float | None = None
    time_limit: float = 300.0
    time_limit_large: float = 600.0
    seed_base: int = 0
    main_vd: float = 6.0
    #: a reading of :mod:`evacgym.sfm.readings` (default: the paper's reading, ``PAPER_READING``;
    #: None: the engine's options)
    reading: str | None = PAPER_READING

    def to_dict(self) -> dict:
        return asdict(self)


PRESETS: dict[str, Plan] = {
    "quick": Plan(name="quick", d=[2.0, 4.0], w_one=[4.0, 6.0, 7.0, 8.0, 11.0], w_two=[4.0, 6.0, 8.0, 10.0],
                  v_d=[3.0, 6.0], seeds=3, none_w=[2.0, 3.0, 4.0, 5.0, 6.0], none_vd=[6.0], d_large=[4.0],
                  w_large=[6.0, 8.0], seeds_large=2),
    "full": Plan(name="full", d=[2.0, 3.0, 4.0, 5.0], w_one=[float(w) for w in range(2, 13)],
                 w_two=[float(w) for w in range(2, 15)], v_d=[3.0, 6.0], seeds=30,
                 none_w=[float(w) for w in range(2, 13)], none_vd=[2.0, 3.0, 4.0, 6.0], d_large=[3.0, 4.0, 5.0],
                 w_large=[4.0, 6.0, 8.0, 10.0, 12.0], seeds_large=30),
}

#: Plan field -> the flag that sets it (for error messages).
_FLAGS = {"d": "--d", "w_one": "--w-one", "w_two": "--w-two", "v_d": "--vd", "none_w": "--none-w",
          "none_vd": "--none-vd", "d_large": "--d-large", "w_large": "--w-large", "seeds": "--seeds",
          "seed_base": "--seed-base", "n": "--n", "n_large": "--n-large", "seeds_large": "--seeds-large",
          "dt": "--dt", "time_limit": "--time-limit", "time_limit_large": "--time-limit-large", "reading": "--reading"}


def _check_plan(plan: Plan) -> None:
    """One-line ``ValueError`` naming the flag of the first bad field of ``plan``."""
    integer(_FLAGS["seeds"], plan.seeds, 1)
    integer(_FLAGS["seeds_large"], plan.seeds_large, 0)
    integer(_FLAGS["seed_base"], plan.seed_base, 0)
    integer(_FLAGS["n"], plan.n, 1)
    integer(_FLAGS["n_large"], plan.n_large, 0)
    real(_FLAGS["time_limit"], plan.time_limit, 0.0, math.inf, low_open=True, high_open=True, unit="s")
    real(_FLAGS["time_limit_large"], plan.time_limit_large, 0.0, math.inf, low_open=True, high_open=True, unit="s")
    for name in ("d", "w_one", "w_two", "v_d", "none_w", "none_vd", "d_large", "w_large"):
        if not list(getattr(plan, name)):
            raise ValueError(f"{_FLAGS[name]}: no values given")


@dataclass(frozen=True)
class Config:
    """One ``evacgym reproduce`` invocation.

    ``plan`` is the grid (a preset with the overrides applied), ``out`` the folder of the store
    (``runs.sqlite``), figures and ``REPORT.md``; ``workers``/``scheduler`` choose the executor
    (:func:`evacgym.runs.executors.make_executor`); ``report_only`` runs nothing; ``estimate``
    (a fraction in (0, 1]) runs only that share of the plan and extrapolates its cost;
    ``max_runs`` (``--max-runs``) runs at most that many of the plan's missing runs, then stops
    (one piece of a plan that resumes: run the same command again for the next piece).
    """

    out: Path
    plan: Plan = field(default_factory=lambda: replace(PRESETS["quick"]))
    workers: int | None = None
    scheduler: str | None = None
    allow_mixed: bool = False
    progress: bool = True
    report_only: bool = False
    estimate: float | None = None
    max_runs: int | None = None
    command: str = "evacgym reproduce"

    def __post_init__(self) -> None:
        if str(self.out) == "":
            raise ValueError("--out must name a folder, got ''")
        object.__setattr__(self, "out", Path(self.out))
        if not isinstance(self.plan, Plan):
            raise ValueError(f"plan must be a Plan, got {type(self.plan).__name__}")
        _check_plan(self.plan)
        if self.workers is not None:
            integer("--workers", self.workers, 0)
        if self.estimate is not None:
            real("--estimate", self.estimate, 0.0, 1.0, low_open=True)
        if self.max_runs is not None:
            integer("--max-runs", self.max_runs, 1)

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> "Config":
        """The config of parsed ``evacgym reproduce`` arguments (see :func:`add_arguments
        <evacgym.studies.reproduce.cli.add_arguments>`); one-line ``ValueError`` naming the flag."""
        return cls(out=Path(args.out), plan=plan_from_args(args), workers=args.workers, scheduler=args.scheduler,
                   allow_mixed=bool(args.allow_mixed), progress=not args.no_progress,
                   report_only=bool(args.report_only), estimate=args.estimate,
                   max_runs=getattr(args, "max_runs", None), command=command_line(args))


def plan_from_args(args: argparse.Namespace) -> Plan:
    """The preset (``--full`` or the default ``--quick``) with the command line's overrides."""
    from ...runs.sweep import parse_values

    plan = replace(PRESETS["full" if args.full else "quick"])
    lists = {"d": "d", "w_one": "w_one", "w_two": "w_two", "v_d": "vd", "none_w": "none_w", "none_vd": "none_vd",
             "d_large": "d_large", "w_large": "w_large"}
    ch: dict[str, Any] = {}
    if args.w is not None:
        ch["w_one"] = ch["w_two"] = parse_values("w", args.w)
    for field_, arg in lists.items():
        v = getattr(args, arg)
        if v is not None:
            ch[field_] = parse_values(arg, v)
    if getattr(args, "reading", None) is not None:
        from ...sfm.paper_families import ONE_DOOR
        from ...sfm.readings import get_reading, task_reading

        reading = task_reading(ONE_DOOR.name, args.reading)  # "auto": PAPER_READING; "none": the engine's options
        get_reading(reading)  # unknown names fail here, before any run
        ch["reading"] = reading
    for field_ in ("seeds", "seed_base", "n", "n_large", "seeds_large", "dt", "time_limit", "time_limit_large"):
        v = getattr(args, field_)
        if v is not None:
            ch[field_] = v
    plan = replace(plan, **ch)
    _check_plan(plan)
    if plan.main_vd not in plan.v_d:
        plan = replace(plan, main_vd=max(plan.v_d))
    return plan


def command_line(args: argparse.Namespace) -> str:
    """The command line that ``args`` came from (for the report)."""
    parts = ["evacgym", "reproduce", "--full" if args.full else "--quick"]
    for k, v in sorted(vars(args).items()):
        if k.startswith("_") or k in ("command", "quick", "full") or v is None or v is False:
            continue
        flag = "--" + k.replace("_", "-")
        parts += [flag] if v is True else [flag, shlex.quote(str(v))]
    return " ".join(parts)
