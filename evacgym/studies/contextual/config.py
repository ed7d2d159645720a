"""Every setting of ``evacgym contextual`` in one frozen :class:`Config` (field = flag, defaults = the CLI's).

``vd_range``/``n_range`` and ``methods`` hold what the flags take (``"1,6"``, ``"surrogate,ppo"``; a
pair or a sequence works too), so that the JSON's ``config.args`` records what was asked for.
``Config(...)`` checks every field; an error is one line naming the flag.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from ..._checks import choice, integer, real
from ..._cliargs import check_step
from ...sfm.paper_families import ONE_DOOR, TWO_DOOR

__all__ = ["Config", "METHODS", "LAYOUTS", "VD_LIMITS", "N_LIMITS", "BUILDING", "BUILDING_METHODS"]

METHODS = ("surrogate", "ppo", "grid", "cma", "tpe")
#: ``--layout building``: the building-instance study (:mod:`evacgym.studies.contextual.buildings`).
BUILDING = "building"
#: Its methods (``--methods``' default, the vestibule list, means all of these there).
BUILDING_METHODS = ("surrogate", "surrogate-lcb", "default", "cma", "tpe", "random")
#: The vestibules the contextual env designs, and the generated buildings.
LAYOUTS = (ONE_DOOR.name, TWO_DOOR.name, BUILDING)
VD_LIMITS = (1.0, 6.0)   # the env's v_d_bounds
N_LIMITS = (10, 600)     # the env's n_agents_bounds
#: Integer settings and their ranges (as the CLI's ``int_arg``).
INT_RANGES = {"workers": (0, 1024), "test_contexts": (1, 100), "budget": (1, 100_000), "reference_seeds": (1, 30),
              "reeval_seeds": (1, 1000), "seed": (0, 2**31 - 1), "bootstrap": (100, 1_000_000), "ppo_envs": (1, 64),
              "batch": (1, 64), "train_contexts": (1, 10_000), "seed_pool": (1, 1000)}
#: The longest simulated time limit [s].
MAX_TIME_LIMIT = 1e5


def _text(value: Any) -> str:
    return value if isinstance(value, str) else ",".join(str(x) for x in value)


def parse_range(flag: str, text: Any, limits: tuple[float, float], integral: bool) -> tuple:
    """``LOW,HIGH`` (a string or a pair) with ``limits[0] <= LOW < HIGH <= limits[1]``."""
    lo_l, hi_l = limits
    what = "integers" if integral else "numbers"
    msg = f"{flag} must be two {what} LOW,HIGH with {lo_l:g} <= LOW < HIGH <= {hi_l:g}, got {text!r}"
    parts = [x.strip() for x in _text(text).split(",")]
    if len(parts) != 2:
        raise ValueError(msg)
    try:
        vals = [int(x) if integral else float(x) for x in parts]
    except ValueError:
        raise ValueError(msg) from None
    if not all(math.isfinite(v) for v in vals) or not (lo_l <= vals[0] < vals[1] <= hi_l):
        raise ValueError(msg)
    return tuple(vals)


@dataclass(frozen=True)
class Config:
    """The settings of ``evacgym contextual`` (see :mod:`evacgym.studies.contextual.study`); each field
    is the flag of the same name (``vd_range`` is ``--vd-range``). Units: ``vd_range`` m/s, ``dt`` and
    ``time_limit`` s, ``budget`` simulations per method."""

    out: str = "runs/contextual"
    workers: int = 2
    scheduler: str | None = None
    store: str | None = None
    no_progress: bool = False
    layout: str = ONE_DOOR.name
    vd_range: str = "1,6"
    n_range: str = "100,600"
    test_contexts: int = 6
    budget: int = 240
    methods: str = ",".join(METHODS)
    reference_seeds: int = 3
    reeval_seeds: int = 5
    dt: float | None = None
    time_limit: float = 100.0
    seed: int = 0
    bootstrap: int = 2000
    ppo_envs: int = 4
    batch: int = 4
    #: ``--layout building`` only: the generator's ranges (``NAME=LOW:HIGH,...``; "" = its defaults),
    #: the training buildings, the desired speed [m/s] and the searchers' pool of initial conditions.
    contexts: str = ""
    train_contexts: int = 32
    v_d: float = 2.0
    seed_pool: int = 30
    #: The shell command recorded in the JSON and the markdown (not a setting).
    command_line: str | None = None

    @classmethod
    def from_args(cls, args: argparse.Namespace, command_line: str | None = None) -> "Config":
        """The config of parsed ``evacgym contextual`` arguments."""
        given = vars(args)
        kw = {f.name: given[f.name] for f in dataclasses.fields(cls) if f.name in given and f.name != "command_line"}
        return cls(**kw, command_line=command_line)

    def __post_init__(self) -> None:
        for name, (low, high) in INT_RANGES.items():
            integer(_flag(name), getattr(self, name), low, high)
        choice("--layout", self.layout, LAYOUTS)
        if self.dt is not None:
            check_step(self.dt, "--dt")
        real("--time-limit", self.time_limit, 0, MAX_TIME_LIMIT, low_open=True, unit="s")
        self.vd_range_values  # noqa: B018  (each property checks its flag)
        n = self.n_range_values
        self.method_list  # noqa: B018
        real("--v-d", self.v_d, 0, 20, low_open=True, unit="m/s")
        if self.layout == BUILDING:
            self.context_ranges  # noqa: B018
        if self.budget < max(self.test_contexts, 3):
            raise ValueError(f"--budget must be >= max(--test-contexts, 3) = {max(self.test_contexts, 3)} "
                             f"(each per-context search needs >= 1 simulation, the surrogate >= 3), got {self.budget}")
        if self.layout != BUILDING and self.test_contexts > n[1] - n[0] + 1:
            raise ValueError(f"--test-contexts must be <= the number of agent counts in --n-range "
                             f"({n[1] - n[0] + 1}), got {self.test_contexts}")

    @property
    def vd_range_values(self) -> tuple[float, float]:
        """``--vd-range`` as ``(low, high)`` [m/s]."""
        return parse_range("--vd-range", self.vd_range, VD_LIMITS, False)

    @property
    def n_range_values(self) -> tuple[int, int]:
        """``--n-range`` as ``(low, high)`` agents."""
        return parse_range("--n-range", self.n_range, N_LIMITS, True)

    @property
    def method_list(self) -> list[str]:
        """``--methods``: distinct names of :data:`METHODS` (of :data:`BUILDING_METHODS` with
        ``--layout building``, where the default means all of them), in the order given (the order
        they run)."""
        text = _text(self.methods)
        allowed = METHODS
        if self.layout == BUILDING:
            if text == ",".join(METHODS):
                return list(BUILDING_METHODS)
            allowed = BUILDING_METHODS
        methods = [x.strip() for x in text.split(",") if x.strip()]
        if not methods or any(m not in allowed for m in methods) or len(set(methods)) != len(methods):
            raise ValueError(f"--methods must be a comma-separated subset of {','.join(allowed)}, got {text!r}")
        return methods

    @property
    def context_ranges(self) -> dict[str, tuple[float, float]]:
        """``--contexts`` as the generator's ranges (``{}``: its defaults)."""
        from .buildings import parse_context_ranges

        return parse_context_ranges(self.contexts)

    def settings(self) -> dict[str, Any]:
        """Every setting by field name (not ``command_line``)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "command_line"}

    def record(self) -> dict[str, Any]:
        """The JSON's ``config``: the command line and the settings."""
        args = {"command": "contextual"}
        args.update({k: list(v) if isinstance(v, tuple) else v for k, v in self.settings().items()})
        return {"command": self.command_line, "args": args}


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")
