"""Every setting of ``evacgym compare`` in one frozen :class:`Config` (field = flag, defaults = the CLI's).

A field holds what the flag takes: the comma-separated lists (``layout``, ``searchers``, ``budgets``,
``controllers``, ``door_layout``, ``door_ppo``) are strings as on the command line (a sequence of
items works too), so that the JSON's ``config.args`` records what was asked for. ``Config(...)``
checks every field, and builds each door layout's ``DoorControl-v2`` once (its own checks), before
anything runs; an error is one line naming the flag.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

from ..._checks import choice, integer, real
from ..._cliargs import check_step
from ...sfm.paper_families import ONE_DOOR, TWO_DOOR

__all__ = ["Config", "SEARCHER_NAMES", "ALL_SEARCHERS", "parse_budgets", "CONTROLLER_NAMES", "ALL_CONTROLLERS", "LAYOUTS", "PARTS"]

#: The searchers that run when ``--searchers`` is not given.
SEARCHER_NAMES = ("grid", "random", "cma", "tpe", "ppo", "sac")
#: Every searcher ``--searchers`` takes: the defaults and the opt-in Gaussian process ``gp`` (it needs
#: torch and scipy, and its bookkeeping grows with the cube of the trials).
ALL_SEARCHERS = SEARCHER_NAMES + ("gp",)
CONTROLLER_NAMES = ("always-open", "best-static", "density-threshold", "ppo")
#: Every controller ``--controllers`` takes: the defaults and the opt-in ``schedule`` (the best open-loop
#: release schedule, searched on the selection seeds; scenes without a single door width only).
ALL_CONTROLLERS = CONTROLLER_NAMES + ("schedule",)
#: The paper's vestibules (the default layouts of both parts).
LAYOUTS = (ONE_DOOR.name, TWO_DOOR.name)
PARTS = ("all", "design", "doors")
#: Options added after the paper's compare JSON fixture: recorded in ``config.args`` only when given,
#: so that a compare of the paper's scene writes the JSON it always did.
_LATER_ARGS = ("lattice", "door_static_levels", "best_static_openings")
#: What ``reading`` / ``door_reading`` take besides a reading's name or JSON file: ``auto`` (the
#: paper's reading on the paper's families, the engine's options on others) and ``none``.
READING_WORDS = ("auto", "none")
#: The openings of each door that the best static opening of a scene with several doors and no single
#: door width (``building``) is selected among: ``len(levels) ** n_doors`` designs (64 for three doors).
#: No 0.25: a quarter of building's 1.8 m room door (0.45 m) is narrower than an agent (0.46 m), so
#: that room never empties and such designs only run to the time limit.
DEFAULT_STATIC_LEVELS = (0.4, 0.6, 0.8, 1.0)
_NOT_SETTINGS = ("command_line",)


def _text(value: Any) -> str:
    """A comma-separated flag value: the string itself, or the items of a sequence joined by commas."""
    return value if isinstance(value, str) else ",".join(str(x) for x in value)


def parse_list(name: str, text: Any, allowed: Sequence[str]) -> list[str]:
    """The items of a comma-separated subset of ``allowed`` (``ValueError`` naming ``name`` otherwise)."""
    text = _text(text)
    items = [x.strip() for x in text.split(",") if x.strip()]
    bad = [x for x in items if x not in allowed]
    if not items or bad:
        raise ValueError(f"{name} must be a comma-separated subset of {', '.join(allowed)}, got {text!r}")
    return items


def parse_floats(name: str, text: Any) -> list[float]:
    """The numbers of a comma-separated list (``ValueError`` naming ``name`` otherwise)."""
    text = _text(text)
    try:
        vals = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise ValueError(f"{name} must be comma-separated numbers, got {text!r}") from None
    if not vals:
        raise ValueError(f"{name} must not be empty")
    return vals


def parse_budgets(text: Any) -> tuple[str, list[float]]:
    """``--budgets``: ``("fraction", [f, …])`` for fractions in (0, 1] of the full grid's simulations
    (the paper's study), or ``("designs", [n, …])`` for whole numbers of designs >= 2, each evaluated
    on ``k`` initial conditions (``n · k`` simulations). Mixing the two, or anything else, is a
    ``ValueError`` naming the flag."""
    vals = parse_floats("--budgets", text)
    allowed = ("--budgets must be fractions in (0, 1] of the full grid's simulations or whole numbers of "
               "designs >= 2")
    bad = [v for v in vals if not (math.isfinite(v) and (0 < v <= 1 or (v >= 2 and v == int(v))))]
    if bad:
        raise ValueError(f"{allowed}, got {bad[0]:g}")
    fractional = [v for v in vals if v <= 1]
    if fractional and len(fractional) != len(vals):
        raise ValueError(f"{allowed}, not both; got {_text(text)!r}")
    return ("fraction", vals) if fractional else ("designs", [float(int(v)) for v in vals])


def design_families() -> tuple[str, ...]:
    """The registered scene families with design parameters (what ``--layout``/``--family`` takes)."""
    from ...sfm.families import families

    return tuple(f.name for f in families() if f.params)


def door_families() -> tuple[str, ...]:
    """The registered scene families with sliding doors (what ``--door-layout`` takes)."""
    from ...sfm.families import families

    return tuple(f.name for f in families() if f.sliding_doors)


def parse_lattices(items: Sequence[str] | None, layouts: Sequence[str]) -> dict[str, dict[str, list[float]]]:
    """``--lattice NAME=VALUES`` per family: ``{family: {parameter: values}}`` (a family without the
    parameter keeps its lattice; a parameter that no family has is an error)."""
    from ...runs.sweep import parse_values
    from ...sfm import get_family

    given: dict[str, list[float]] = {}
    for item in items or []:
        name, sep, spec = str(item).partition("=")
        name = name.strip()
        if not sep or not name:
            raise ValueError(f"--lattice must be NAME=VALUES, e.g. radius=0.3,0.6, got {item!r}")
        given[name] = [float(v) for v in parse_values(f"--lattice {name}", spec)]
    out = {}
    for layout in layouts:
        fam = get_family(layout)
        out[layout] = {n: v for n, v in given.items() if n in fam.param_names}
    unused = [n for n in given if not any(n in out[lay] for lay in layouts)]
    if unused:
        raise ValueError(f"--lattice: no family of --family {','.join(layouts)} has parameter(s) {unused}")
    return out


def check_ppo_config(model: str, env_kwargs: Mapping[str, Any]) -> None:
    """``ValueError`` unless the model is a finished training's ``model.zip`` on this env: its
    ``config.json`` (next to it) names this env configuration, and its ``result.json`` has the
    config's ``timesteps`` (a model without them, such as ``best/best_model.zip`` or one of an
    unfinished training, could have been chosen on any crowds and is refused)."""
    from ...training.config import env_kwargs_of

    cfg = Path(model).parent / "config.json"
    res = Path(model).parent / "result.json"
    if not cfg.is_file():
        raise ValueError(f"--door-ppo {model}: no config.json next to it; give the model.zip of a training "
                         "folder (evacgym train door-control --out ...)")
    try:
        saved = json.loads(cfg.read_text())
        done = json.loads(res.read_text()) if res.is_file() else None
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"--door-ppo {model}: cannot read its config.json or result.json: {exc}") from None
    if done is None or done.get("timesteps") != saved.get("timesteps"):
        got = "no result.json" if done is None else f"result.json at {done.get('timesteps')} steps"
        raise ValueError(f"--door-ppo {model}: its training is not finished ({got}, config.json asks for "
                         f"{saved.get('timesteps')}); rerun the training command to finish it")
    trained_env = env_kwargs_of(saved) if "env" in saved else saved.get("env_kwargs", {})
    diff = {k: (trained_env.get(k), v) for k, v in env_kwargs.items() if trained_env.get(k) != v}
    if diff:
        raise ValueError(f"--door-ppo {model} was trained on another DoorControl configuration: "
                         f"{diff} (trained, here); a model trained before 0.3.0 ran the engine's options: "
                         f"add --door-reading none")


@dataclass(frozen=True)
class Config:
    """The settings of ``evacgym compare`` (see :mod:`evacgym.studies.compare.study`); each field is
    the flag of the same name (``door_d`` is ``--door-d``). Units: ``vd``/``door_vd`` m/s, ``dt``,
    ``time_limit`` s, ``resolution`` agent diameters, door widths agent diameters."""

    part: str = "all"
    out: str = "runs/compare"
    workers: int | None = None
    scheduler: str | None = None
    store: str | None = None
    no_progress: bool = False
    # design problem
    layout: str = ",".join(LAYOUTS)
    lattice: tuple[str, ...] | None = None
    n_agents: int = 200
    vd: float = 6.0
    dt: float | None = None
    time_limit: float = 60.0
    k: int = 2
    seed_pool: int = 10
    resolution: float = 1.0
    overlap_weight: float = 0.5
    flow_weight: float = 1.0
    reading: str = "auto"
    # searchers
    searchers: str = ",".join(SEARCHER_NAMES)
    budgets: str = "0.05,0.1,0.25,0.5,1"
    searcher_seeds: int = 3
    seed: int = 0
    batch: int = 4
    reeval_seeds: int = 10
    reference_seeds: int = 10
    # door env (DoorControl-v2; the options of evacgym.training.train_door_control.add_env_arguments)
    door_layout: str = ",".join(LAYOUTS)
    door_d: float = 4.0
    door_w: float = 14.0
    door_n_agents: int = 200
    door_vd: float = 6.0
    door_dt: float | None = None
    door_time_limit: float = 60.0
    door_action_type: str = "continuous"
    door_reward: str = "time"
    door_time_scale: float = 10.0
    door_overlap_weight: float = 5.0
    door_time_weight: float = 0.0
    door_reading: str = "auto"
    # door controllers
    controllers: str = ",".join(CONTROLLER_NAMES)
    door_seeds: int = 10
    door_select_seeds: int = 5
    best_static_w: float | None = None
    door_static_levels: str | None = None
    best_static_openings: str | None = None
    door_ppo: str | None = None
    door_schedule_trials: int = 60
    door_schedule_max_delay: float | None = None
    rho_target: float = 2.5
    rho_band: float = 0.5
    threshold_step: float = 0.25
    threshold_min: float = 0.2
    threshold_initial: str = "best-static"
    #: The shell command recorded in the JSON and the markdown (not a setting).
    command_line: str | None = None
    _door_plan: dict = field(default=None, init=False, repr=False, compare=False)  # type: ignore[assignment]

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_args(cls, args: argparse.Namespace, command_line: str | None = None) -> "Config":
        """The config of parsed ``evacgym compare`` arguments (see :func:`evacgym.studies.compare.cli.add_arguments`)."""
        given = vars(args)
        kw = {f.name: given[f.name] for f in dataclasses.fields(cls) if f.init and f.name in given}
        if kw.get("lattice") is not None:
            kw["lattice"] = tuple(kw["lattice"])
        return cls(**kw, command_line=command_line)

    def __post_init__(self) -> None:
        choice("--part", self.part, PARTS)
        if self.workers is not None:
            integer("--workers", self.workers, 0)
        if self.dt is not None:
            check_step(self.dt, "--dt")
        for name, low in (("n_agents", 1), ("k", 1), ("seed_pool", 1), ("seed", 0)):
            integer(_flag(name), getattr(self, name), low)
        for name in ("vd", "time_limit"):
            real(_flag(name), getattr(self, name), 0, math.inf, low_open=True, high_open=True)
        for name in ("reading", "door_reading"):
            _check_reading(_flag(name), getattr(self, name))
        if self.part in ("all", "design"):
            parse_lattices(self.lattice, self.layouts)
            parse_budgets(self.budgets)
        if self.part in ("all", "doors"):
            object.__setattr__(self, "_door_plan", self._make_door_plan())
        parse_list("--searchers", self.searchers, ALL_SEARCHERS)
        parse_list("--controllers", self.controllers, ALL_CONTROLLERS)
        if self.door_schedule_max_delay is not None:
            real("--door-schedule-max-delay", self.door_schedule_max_delay, 0, 60, low_open=True)
        if self.part in ("all", "doors") and "schedule" in self.controller_list:
            import importlib.util

            if importlib.util.find_spec("optuna") is None:
                raise ValueError("--controllers schedule needs optuna (pip install 'evacgym[opt]')")
        for name in ("searcher_seeds", "reeval_seeds", "door_seeds", "door_select_seeds", "batch",
                     "door_schedule_trials"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{_flag(name)} must be >= 1, got {value}")
        if isinstance(self.reference_seeds, bool) or not isinstance(self.reference_seeds, int) \
                or self.reference_seeds < 0:
            raise ValueError(f"--reference-seeds must be >= 0, got {self.reference_seeds}")
        r = self.resolution
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not (r == 0 or 0 < r <= 12):
            raise ValueError(f"--resolution must be 0 (continuous) or a number in (0, 12] agent diameters, "
                             f"got {self.resolution}")

    # ------------------------------------------------------------------ parsed views
    @property
    def layouts(self) -> list[str]:
        """The design part's scene families (``--layout``)."""
        return parse_list("--layout", self.layout, design_families())

    def reading_of(self, family: str) -> str | None:
        """The reading the design part runs ``family`` under (``--reading``, ``auto`` resolved by
        :func:`evacgym.sfm.readings.task_reading`; ``None``: the engine's options)."""
        from ...sfm.readings import task_reading

        return task_reading(family, self.reading)

    @property
    def lattices(self) -> dict[str, dict[str, list[float]]]:
        """``{family: {parameter: values}}`` of ``--lattice``."""
        return parse_lattices(self.lattice, self.layouts)

    @property
    def budget_fractions(self) -> list[float]:
        """``--budgets``: fractions of the full grid's simulations (``ValueError`` for absolute budgets)."""
        unit, vals = parse_budgets(self.budgets)
        if unit != "fraction":
            raise ValueError(f"--budgets {self.budgets!r} are numbers of designs, not fractions")
        return vals

    @property
    def budget_spec(self) -> tuple[str, list[float]]:
        """``--budgets`` as ``(unit, values)``: ``"fraction"`` of the full grid or ``"designs"`` (see
        :func:`parse_budgets`)."""
        return parse_budgets(self.budgets)

    @property
    def searcher_list(self) -> list[str]:
        return parse_list("--searchers", self.searchers, ALL_SEARCHERS)

    def schedule_max_delay(self, time_limit: float) -> float:
        """``--door-schedule-max-delay`` [s]; unset: 10 s or half the time limit, the smaller."""
        if self.door_schedule_max_delay is not None:
            return float(self.door_schedule_max_delay)
        return min(10.0, 0.5 * float(time_limit))

    @property
    def controller_list(self) -> list[str]:
        return parse_list("--controllers", self.controllers, ALL_CONTROLLERS)

    @property
    def threshold(self) -> dict[str, Any]:
        """The density-threshold controller's settings."""
        return {"target": self.rho_target, "band": self.rho_band, "step": self.threshold_step,
                "f_min": self.threshold_min, "initial": self.threshold_initial}

    @property
    def static_levels(self) -> list[float]:
        """``--door-static-levels`` (default :data:`DEFAULT_STATIC_LEVELS`): each door's openings in the
        per-door grid of the best static opening."""
        if self.door_static_levels is None:
            return list(DEFAULT_STATIC_LEVELS)
        vals = parse_floats("--door-static-levels", self.door_static_levels)
        bad = [v for v in vals if not 0 < v <= 1]
        if bad:
            raise ValueError(f"--door-static-levels must be openings in (0, 1], got {bad[0]:g}")
        return sorted(set(vals))

    @property
    def static_openings(self) -> list[float] | None:
        """``--best-static-openings``: one opening in (0, 1] per door (skips the selection), or ``None``."""
        if self.best_static_openings is None:
            return None
        vals = parse_floats("--best-static-openings", self.best_static_openings)
        bad = [v for v in vals if not 0 < v <= 1]
        if bad:
            raise ValueError(f"--best-static-openings must be openings in (0, 1], got {bad[0]:g}")
        return vals

    @property
    def door_plan(self) -> dict[str, tuple[dict, list[str]]]:
        """``{door layout: (DoorControl-v2 kwargs, PPO model files)}``, checked at construction; the
        kwargs always say their ``reading`` (``--door-reading``; its default ``auto`` follows ``--reading``,
        and ``auto`` there is resolved per layout)."""
        return self._door_plan if self._door_plan is not None else self._make_door_plan()

    def settings(self) -> dict[str, Any]:
        """Every setting by field name (not ``command_line``)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                if f.init and f.name not in _NOT_SETTINGS}

    def record(self) -> dict[str, Any]:
        """The JSON's ``config``: the command line and the settings (``lattice`` only when given)."""
        args = {"command": "compare"}
        for k, v in self.settings().items():
            if k in _LATER_ARGS and v is None:
                continue
            args[k] = list(v) if isinstance(v, tuple) else v
        return {"command": self.command_line, "args": args}

    # ------------------------------------------------------------------ doors
    def _make_door_plan(self) -> dict[str, tuple[dict, list[str]]]:
        """Each door layout's DoorControl-v2 built once (its own checks, one-line errors naming the
        value); the PPO models must exist and fit that env."""
        from ...envs.door_control import DoorControlEnv
        from ...training.train_door_control import env_kwargs_from

        door_layouts = parse_list("--door-layout", self.door_layout, door_families())
        init = self.threshold_initial
        if init not in ("best-static", "open"):
            try:
                f = float(init)
            except (TypeError, ValueError):
                f = math.nan
            if not 0.0 <= f <= 1.0:
                raise ValueError(f"--threshold-initial must be 'best-static', 'open' or a number in [0, 1], "
                                 f"got {init!r}")
        levels, given = self.static_levels, self.static_openings  # their one-line checks
        plan = {}
        # --door-reading auto (the default) follows an explicit --reading, so that one flag sets both parts
        door_reading = self.reading if self.door_reading == "auto" else self.door_reading
        for layout in door_layouts:  # one layout per env (its reading resolved for that layout)
            env_kwargs = env_kwargs_from(argparse.Namespace(**{**self.settings(), "door_layout": layout,
                                                               "door_reading": door_reading}), prefix="door-")
            try:
                env = DoorControlEnv(**env_kwargs)
            except (ValueError, TypeError) as exc:
                raise ValueError(f"door options ({layout}): {exc}") from None
            full = {**env_kwargs, "dt": env.dt}
            per_door = env.w is None
            n_doors = env.n_doors
            env.close()
            if per_door and self.best_static_w is not None:
                raise ValueError(f"--best-static-w: {layout} has no single door width; give --best-static-openings "
                                 f"({n_doors} openings in (0, 1]) instead")
            if per_door and given is not None and len(given) != n_doors:
                raise ValueError(f"--best-static-openings must be {n_doors} openings in (0, 1] for {layout} "
                                 f"(one per door), got {len(given)}")
            if not per_door and given is not None:
                raise ValueError(f"--best-static-openings applies to scenes without a single door width; "
                                 f"{layout} has one: give --best-static-w")
            if not per_door and "schedule" in self.controller_list:
                raise ValueError(f"--controllers schedule applies to scenes without a single door width "
                                 f"(building); {layout} has one")
            if "schedule" in self.controller_list and self.door_schedule_max_delay is not None \
                    and self.door_schedule_max_delay >= full["time_limit"]:
                raise ValueError(f"--door-schedule-max-delay must be below --door-time-limit "
                                 f"({full['time_limit']:g} s), got {self.door_schedule_max_delay:g}")
            if per_door and len(levels) ** n_doors > 4096:
                raise ValueError(f"--door-static-levels: {len(levels)} levels ** {n_doors} doors = "
                                 f"{len(levels) ** n_doors} designs; at most 4096")
            models = [m.strip().replace("{layout}", layout) for m in _text(self.door_ppo or "").split(",")
                      if m.strip()]
            for m in models:
                if not Path(m).is_file():
                    raise ValueError(f"--door-ppo: no model file {m}")
                check_ppo_config(m, full)
            plan[layout] = (env_kwargs, models)
        return plan


def _check_reading(flag: str, value: Any) -> None:
    """``ValueError`` naming ``flag`` unless ``value`` is ``auto``, ``none``, a reading's name or a reading JSON file."""
    if value in READING_WORDS:
        return
    from ...sfm.readings import get_reading

    try:
        get_reading(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{flag} must be {' or '.join(READING_WORDS)}, a reading name or a reading JSON file: "
                         f"{exc}") from None


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")
