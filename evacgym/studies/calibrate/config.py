"""What ``evacgym calibrate`` does: its :class:`Config` (defaults = the CLI's), checked when made.

Every argument is checked in :meth:`Config.__post_init__` (one-line ``ValueError`` naming the
flag), before any simulation: the integer counts, the run settings against the engine's ranges,
the target list (:func:`~evacgym.studies.calibrate.study.load_targets`), the readings
(``--base``, ``--reading``, ``--compare``), the options to fit and to vary
(:func:`~evacgym.studies.calibrate.study.parse_option`). The parsed objects are kept on the config
(:attr:`Config.target_list`, :attr:`Config.base_reading`, ...). The output folder is checked by the
CLI (:func:`evacgym.studies.calibrate.cli.check_outputs`).
"""

from __future__ import annotations

import argparse
import functools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..._checks import integer

__all__ = ["Config", "SEARCHERS", "check_int"]

#: The searchers ``--searcher`` may name.
SEARCHERS = ("tpe", "random", "grid")


def check_int(name: str, v: int, lo: int) -> int:
    """``v`` if it is an integer >= ``lo``, else a one-line ``ValueError`` (:func:`evacgym._checks.integer`)."""
    return integer(name, v, lo)


@dataclass(frozen=True)
class Config:
    """One ``evacgym calibrate`` invocation (see :mod:`evacgym.studies.calibrate.study`).

    ``targets`` is ``"paper"``, ``"paper-landscape"`` or a target file; ``score_only`` scores
    ``reading`` (default ``base``) instead of searching; ``option`` / ``sens_option`` are
    ``NAME=LO:HI`` or ``NAME=A,B`` specs; ``budget`` trials of ``searcher`` (seed ``seed``,
    ``grid_points`` per continuous option for the grid), ``seeds`` per trial up to ``max_seeds``,
    ``final_seeds`` for the ``top`` best and the ``compare`` readings (comma-separated),
    ``sens_seeds`` per sensitivity point; the runs' ``n`` agents, ``vd`` [m/s], ``time_limit`` [s],
    ``dt`` [s] and ``integrator`` (``None``: the engine's); ``workers`` threads (or the local
    cluster's processes with ``scheduler``); ``out`` the output folder and run store.
    """

    targets: str = "paper"
    score_only: bool = False
    reading: str | None = None
    base: str = "paper-literal"
    option: tuple[str, ...] = ()
    searcher: str = "tpe"
    budget: int = 16
    grid_points: int = 5
    seeds: int = 4
    max_seeds: int = 12
    final_seeds: int = 20
    top: int = 1
    compare: str = "spec,paper-literal"
    sens_seeds: int = 6
    sens_option: tuple[str, ...] = ()
    name: str = "calibrated"
    n: int = 200
    vd: float = 6.0
    time_limit: float = 120.0
    dt: float | None = None
    integrator: str | None = None
    workers: int = 1
    scheduler: str | None = None
    seed: int = 0
    #: With ``score_only``: the first seed scored (``--seed-base``), e.g. above every seed a fitted
    #: reading saw.
    seed_base: int = 0
    out: Path = Path("calibration")
    # the parsed arguments (set by __post_init__)
    target_list: tuple = field(init=False, repr=False, compare=False, default=())
    base_reading: Any = field(init=False, repr=False, compare=False, default=None)
    scored_reading: Any = field(init=False, repr=False, compare=False, default=None)
    compare_readings: tuple = field(init=False, repr=False, compare=False, default=())
    space: Any = field(init=False, repr=False, compare=False, default=None)
    extra: Any = field(init=False, repr=False, compare=False, default=None)

    def __post_init__(self) -> None:
        from ...sfm.readings import Reading, get_reading
        from .study import load_targets

        set_ = functools.partial(object.__setattr__, self)
        set_("option", tuple(self.option))
        set_("sens_option", tuple(self.sens_option))
        for flag, lo in (("--budget", 0), ("--seeds", 1), ("--final-seeds", 1), ("--top", 1), ("--sens-seeds", 0),
                         ("--workers", 1), ("--grid-points", 2), ("--n", 1)):
            check_int(flag, getattr(self, flag[2:].replace("-", "_")), lo)
        if self.max_seeds < self.seeds:
            raise ValueError(f"--max-seeds must be >= --seeds ({self.seeds}), got {self.max_seeds}")
        if self.searcher not in SEARCHERS:
            raise ValueError(f"--searcher must be tpe, random or grid, got {self.searcher!r}")
        self._check_numerics()
        set_("target_list", tuple(load_targets(self.targets)))
        set_("base_reading", get_reading(self.base))
        if self.reading is not None and not self.score_only:
            raise ValueError("--reading is the reading --score-only scores; to fit, give --base")
        check_int("--seed-base", self.seed_base, 0)
        if self.seed_base and not self.score_only:
            raise ValueError("--seed-base applies to --score-only (a search draws its own seeds from 0)")
        set_("scored_reading", get_reading(self.reading) if self.reading is not None else self.base_reading)
        Reading(name=self.name, justification="")  # --name usable as a reading name
        compare = []
        for name in [c.strip() for c in self.compare.split(",") if c.strip()]:
            try:
                compare.append(get_reading(name))
            except (ValueError, TypeError, json.JSONDecodeError) as exc:
                raise ValueError(f"--compare {name!r}: {exc}") from None
        set_("compare_readings", tuple(compare))
        space = _space_of(self.option, "--option")
        extra = _space_of(self.sens_option, "--sens-option")
        if set(space.names) & set(extra.names):
            raise ValueError(f"options both fitted and in --sens-option: {sorted(set(space.names) & set(extra.names))}")
        set_("space", space)
        set_("extra", extra)
        if self.scheduler is not None and not self.scheduler.strip():
            raise ValueError("--scheduler: give a scheduler address (tcp://host:port) or 'local'")
        if str(self.out) == "":
            raise ValueError("--out must name a folder, got ''")
        set_("out", Path(self.out))

    def _check_numerics(self) -> None:
        """The runs' settings in the engine's ranges (the sweep's limits)."""
        from ...sfm.integrate import INTEGRATORS

        if not (isinstance(self.vd, (int, float)) and math.isfinite(self.vd) and 0 < self.vd <= 20):
            raise ValueError(f"--vd must be in (0, 20] m/s, got {self.vd!r}")
        if not (isinstance(self.time_limit, (int, float)) and math.isfinite(self.time_limit)
                and 0 < self.time_limit <= 1e5):
            raise ValueError(f"--time-limit must be in (0, 1e5] s, got {self.time_limit!r}")
        if self.dt is not None and not (isinstance(self.dt, (int, float)) and math.isfinite(self.dt)
                                        and 1e-6 <= self.dt <= 0.05):
            raise ValueError(f"--dt must be in [1e-06, 0.05] s, got {self.dt!r}")
        if self.integrator is not None and self.integrator not in INTEGRATORS:
            raise ValueError(f"--integrator must be one of {', '.join(INTEGRATORS)}, got {self.integrator!r}")
        if self.n > 100_000:
            raise ValueError(f"--n must be in [1, 100000], got {self.n}")

    @property
    def settings(self) -> dict:
        """The runs' settings as the outputs record them."""
        return {"n_agents": self.n, "v_d": self.vd, "time_limit": self.time_limit, "dt": self.dt,
                "integrator": self.integrator}

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> "Config":
        """The config of parsed ``evacgym calibrate`` arguments; one-line ``ValueError`` naming the flag."""
        return cls(targets=args.targets, score_only=bool(args.score_only), reading=args.reading, base=args.base,
                   option=tuple(args.option), searcher=args.searcher, budget=args.budget,
                   grid_points=args.grid_points, seeds=args.seeds, max_seeds=args.max_seeds,
                   final_seeds=args.final_seeds, top=args.top, compare=args.compare, sens_seeds=args.sens_seeds,
                   sens_option=tuple(args.sens_option), name=args.name, n=args.n, vd=args.vd,
                   time_limit=args.time_limit, dt=args.dt, integrator=args.integrator, workers=args.workers,
                   scheduler=args.scheduler, seed=args.seed, out=Path(args.out),
                   seed_base=args.seed_base)


def _space_of(opts: tuple[str, ...], flag: str) -> Any:
    """The :class:`~evacgym.studies.calibrate.study.SearchSpace` of ``NAME=...`` specs; a name given
    twice is a one-line error naming ``flag``."""
    from .study import SearchSpace, parse_option

    cont: list = []
    cat: list = []
    for o in opts:
        name, spec = parse_option(o)
        if name in [c[0] for c in cont] + [c[0] for c in cat]:
            raise ValueError(f"{flag} {name} given twice")
        (cont.append((name, *spec)) if isinstance(spec, tuple) else cat.append((name, tuple(spec))))
    return SearchSpace(tuple(cont), tuple(cat))
