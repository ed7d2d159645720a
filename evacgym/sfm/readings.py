"""Named readings of the paper's unstated choices (``docs/fidelity.md``).

Sticco, Frank & Dorso leave several modelling choices implicit. Each is an engine option with a
default equal to the engine's historical behaviour; a :class:`Reading` freezes one value of every
option under a name, with a one-line justification:

===================  =====================================================  ==================
option               the paper's sentence it reads                          engine default
===================  =====================================================  ==================
``removal_distance``  "No re-entry of agents was allowed." / "the evacuation  1.46 m (the agent
                     finished when 90% of agents left the room"              interaction range)
``kappa_w_room``,     "The friction force between an agent and a wall/panel   1 (κ_w = κ_t for
``kappa_w_exit``,     has the same mathematical expression as the friction    every wall)
``kappa_w_panel``     between two agents."  (the *coefficient* is not given;
                     the group varies it: "the wall friction coefficient")
``wall_ends``         "first and last agents are in contact with the walls at  True (jambs act)
                     both sides of the door (... ones to each doorjamb)"
``coulomb_mu``        "The sliding friction is also linearly related to the    None (no cap)
                     difference between the tangential velocities."
``initial_speed``,    "Initially, the agents are placed in a 20 m × 20 m area  uniform speed in
``initial_sigma``     with random positions and velocities."                  [0, v_d]
``placement``         the same sentence, and "The 'vestibule' is defined as   appended
                     the room next to the exit door"
===================  =====================================================  ==================

Wall frictions are factors of ``κ_t`` (``kappa_w_exit = 0.1`` means ``κ_w = 0.1 κ_t`` on the exit
wall). ``simulate(..., reading="paper-literal")``, ``Simulation(..., reading=...)``, the CLI's
``--reading``, the environments' ``reading`` keyword and the sweep's ``--option reading=...``
accept a name of :data:`READINGS`, a :class:`Reading`, or a path to a reading's JSON file (as
``evacgym calibrate`` writes it). ``reading=None`` (the default) leaves every option as given.

A reading sets its options; an argument given explicitly that contradicts it (``removal_distance``,
``initial_speed``, or an :class:`~evacgym.sfm.SFMParams` field away from its default) is an error
rather than a silent override.
"""

from __future__ import annotations

import json
import math
import pathlib
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

from .initial import INITIAL_SPEEDS
from .layouts import VESTIBULE_PLACEMENTS
from .params import SFMParams, is_real, plain_real

__all__ = ["Reading", "READINGS", "READING_OPTIONS", "get_reading", "register_reading", "reading_names",
           "CONTINUOUS_OPTIONS", "CATEGORICAL_OPTIONS", "PAPER_READING", "task_reading"]

#: Continuous options and their valid ranges (``kappa_*`` in units of κ_t; metres; m/s).
CONTINUOUS_OPTIONS: dict[str, tuple[float, float]] = {
    "removal_distance": (0.0, 1e3),
    "kappa_w_room": (0.0, 100.0),
    "kappa_w_exit": (0.0, 100.0),
    "kappa_w_panel": (0.0, 100.0),
    "coulomb_mu": (0.0, 100.0),
    "initial_sigma": (0.0, 50.0),
}
#: Categorical options and their values (``coulomb_mu`` also accepts ``None``: no cap).
CATEGORICAL_OPTIONS: dict[str, tuple[Any, ...]] = {
    "wall_ends": (True, False),
    "initial_speed": INITIAL_SPEEDS,
    "placement": VESTIBULE_PLACEMENTS,
}
#: Every option a reading fixes.
READING_OPTIONS = ("removal_distance", "kappa_w_room", "kappa_w_exit", "kappa_w_panel", "wall_ends", "coulomb_mu",
                   "initial_speed", "initial_sigma", "placement")


@dataclass(frozen=True, kw_only=True)
class Reading:
    """A frozen set of the paper's unstated choices, with a name and a one-line justification.

    Attributes:
        name: the reading's name.
        justification: one line: why these values.
        removal_distance: an evacuated agent stops interacting this far past the exit line [m];
            ``None``: the engine's default, the agent interaction range ``2R + social_cutoff``
            (1.46 m with the paper's constants).
        kappa_w_room, kappa_w_exit, kappa_w_panel: wall friction of the room shell, the exit-door
            wall and the vestibule panels, in units of ``κ_t`` (1: ``κ_w = κ_t``).
        wall_ends: whether a segment's end points (door jambs) act on agents.
        coulomb_mu: Coulomb cap ``|f_t| <= μ |f_n|`` on the sliding friction, or ``None`` (none;
            Eq. 4 as written). A cap needs ``integrator="velocity_verlet"``.
        initial_speed: ``"uniform"`` (random direction, speed uniform in ``[0, v_d]``), ``"zero"``
            or ``"gaussian"`` (each component normal, null mean, s.d. ``initial_sigma``).
        initial_sigma: s.d. of the Gaussian initial velocity components [m/s].
        placement: ``"appended"`` (vestibule beyond the 20 × 20 m room) or ``"inside"``.
    """

    name: str
    justification: str
    removal_distance: float | None = None
    kappa_w_room: float = 1.0
    kappa_w_exit: float = 1.0
    kappa_w_panel: float = 1.0
    wall_ends: bool = True
    coulomb_mu: float | None = None
    initial_speed: str = "uniform"
    initial_sigma: float = 1.0
    placement: str = "appended"

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"reading name must be a non-empty string, got {self.name!r}")
        for k, (lo, hi) in CONTINUOUS_OPTIONS.items():
            v = getattr(self, k)
            if k in ("coulomb_mu", "removal_distance") and v is None:
                continue
            if is_real(v):  # numpy scalars are accepted and stored as Python numbers
                v = plain_real(v)
                object.__setattr__(self, k, v)
            if not is_real(v) or not math.isfinite(v) or not lo <= v <= hi:
                raise ValueError(f"reading {self.name!r}: {k} must be a number in [{lo:g}, {hi:g}], got {v!r}")
        for k, values in CATEGORICAL_OPTIONS.items():
            if getattr(self, k) not in values or (k == "wall_ends" and not isinstance(self.wall_ends, bool)):
                raise ValueError(f"reading {self.name!r}: {k} must be one of {values}, got {getattr(self, k)!r}")

    # ------------------------------------------------------------------ applying it
    def param_values(self, kappa_t: float) -> dict[str, Any]:
        """The :class:`SFMParams` fields this reading sets (absolute units)."""
        return {"kappa_w": self.kappa_w_room * kappa_t, "kappa_w_exit": self.kappa_w_exit * kappa_t,
                "kappa_w_panel": self.kappa_w_panel * kappa_t, "wall_ends": self.wall_ends,
                "coulomb_mu": self.coulomb_mu, "initial_sigma": self.initial_sigma}

    def apply(self, params: SFMParams) -> SFMParams:
        """``params`` with this reading's model options. A field of ``params`` moved away from its
        default to a value the reading contradicts raises ``ValueError`` naming it."""
        want = self.param_values(params.kappa_t)
        default = SFMParams(v_d=params.v_d, kappa_t=params.kappa_t)
        for k, v in want.items():
            have = getattr(params, k)
            eff = getattr(default, k)
            if have != eff and not _same(have, v, params, k):
                raise ValueError(f"params.{k}={have!r} contradicts reading {self.name!r} ({k}={v!r}); "
                                 "set one or the other")
        return params.replace(**want)

    def sim_kwargs(self, removal_distance: float | None, initial_speed: str | None,
                   default_removal: float) -> dict[str, Any]:
        """``removal_distance`` and ``initial_speed`` for :class:`~evacgym.sfm.Simulation`; an
        explicit value that differs from the reading's raises ``ValueError``. ``default_removal``:
        the engine's default removal distance [m]."""
        want = default_removal if self.removal_distance is None else self.removal_distance
        if removal_distance is not None and not math.isclose(float(removal_distance), want, rel_tol=0, abs_tol=1e-12):
            raise ValueError(f"removal_distance={removal_distance!r} contradicts reading {self.name!r} "
                             f"(removal_distance={want!r}); set one or the other")
        if initial_speed is not None and initial_speed != self.initial_speed:
            raise ValueError(f"initial_speed={initial_speed!r} contradicts reading {self.name!r} "
                             f"(initial_speed={self.initial_speed!r}); set one or the other")
        return {"removal_distance": want, "initial_speed": self.initial_speed}

    def options(self) -> dict[str, Any]:
        """The option values (no name, no justification)."""
        return {k: getattr(self, k) for k in READING_OPTIONS}

    def replace(self, **changes: Any) -> "Reading":
        return replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Reading":
        if not isinstance(d, dict):
            raise ValueError(f"a reading must be a dict of its fields, got {type(d).__name__} {d!r:.60}")
        known = {f.name for f in fields(cls)}
        bad = sorted(set(d) - known)
        if bad:
            raise ValueError(f"unknown reading fields {bad}; known: {sorted(known)}")
        return cls(**d)


def _same(have: Any, want: Any, params: SFMParams, k: str) -> bool:
    if isinstance(have, float) and isinstance(want, float):
        return math.isclose(have, want, rel_tol=1e-12, abs_tol=0.0)
    return have == want


_SPEC = Reading(
    name="spec",
    justification="The engine's default (SPEC §1–3): removal 1.46 m past the exit, κ_w = κ_t on every wall, "
                  "jambs act, no Coulomb cap, uniform initial speeds, vestibule appended to the room.")
_PAPER_LITERAL = Reading(
    name="paper-literal",
    justification="What the text most directly implies: removal at the exit line ('No re-entry of agents'; "
                  "agents count once they 'left the room'), wall friction of the same expression and "
                  "coefficient as agents', jambs act ('in contact with ... each doorjamb'), linear friction "
                  "without cap, random velocities, vestibule 'next to' the 20 × 20 m room.",
    removal_distance=0.0)
_EXIT_SLIP = Reading(
    name="exit-slip",
    justification="Closest reproduction found (docs/fidelity.md): removal at the exit line, a slippery "
                  "exit-door wall (κ_w = 0.15 κ_t) and rougher room walls and vestibule panels (1.5 κ_t). It keeps "
                  "the paper's wall-friction expression and reads 'related to the contacting surface materials' "
                  "as one coefficient per wall; the paper gives only κ_t, so a per-wall value is a fit, not a "
                  "statement of the paper.",
    removal_distance=0.0, kappa_w_exit=0.15, kappa_w_panel=1.5, kappa_w_room=1.5)

#: The named readings.
READINGS: dict[str, Reading] = {r.name: r for r in (_SPEC, _PAPER_LITERAL, _EXIT_SLIP)}

#: The reading of the paper's tasks: the default of ``evacgym reproduce``, of ``evacgym compare`` and
#: the trainers on the paper's layouts, and of ``evacgym/VestibuleDesign-v1`` and
#: ``evacgym/DoorControl-v2``. It is the reading that meets the most of the paper's statements on
#: seeds no calibration saw (docs/fidelity.md §7: ``exit-slip`` 41 met / 5 not met, ``spec`` 38 / 11).
#: The engine itself (``simulate``, ``Simulation``, ``Design-v0``, the older env ids) keeps its own
#: options (``spec``) unless a reading is given.
PAPER_READING = "exit-slip"


def task_reading(family: str | None, reading: Any = "auto") -> Any:
    """The reading a study or trainer runs ``family`` under: ``reading`` as given, except ``"auto"``
    (the default of ``compare`` and the trainers), which is :data:`PAPER_READING` for the paper's
    families (``none``, ``one-door``, ``two-door``) and ``None`` (the engine's options) for every
    other family, whose walls the paper's reading was never scored on. ``"none"`` is ``None``."""
    if reading == "auto":
        from .paper_families import PAPER_FAMILIES

        return PAPER_READING if family in {f.name for f in PAPER_FAMILIES} else None
    if reading == "none":  # the option value "none": no reading (not the bare room)
        return None
    return reading


def register_reading(reading: Reading) -> None:
    """Add ``reading`` to :data:`READINGS` under its name (an existing name is an error)."""
    if reading.name in READINGS and READINGS[reading.name] != reading:
        raise ValueError(f"a different reading named {reading.name!r} exists")
    READINGS[reading.name] = reading


def reading_names() -> list[str]:
    return list(READINGS)


_JSON_KINDS = {list: "array", str: "string", int: "number", float: "number", bool: "boolean", type(None): "null"}


def _read_file(path: pathlib.Path) -> Reading:
    """The reading in JSON file ``path`` (the reading's fields, or ``{"reading": {...}}``); a file
    that is not such a JSON object gives a one-line ``ValueError`` naming it."""
    try:
        d = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"reading file {str(path)!r} is not readable JSON: {str(exc).splitlines()[0]}") from None
    if isinstance(d, dict) and "reading" in d:
        d = d["reading"]
    if not isinstance(d, dict):
        raise ValueError(f"reading file {str(path)!r} must hold a JSON object (a reading's fields, or "
                         f"{{'reading': {{...}}}}), got a JSON {_JSON_KINDS.get(type(d), type(d).__name__)}")
    try:
        return Reading.from_dict(d)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"reading file {str(path)!r}: {str(exc).splitlines()[0]}") from None


def get_reading(reading: "Reading | str | dict | None") -> Reading | None:
    """A :class:`Reading` from itself, a name in :data:`READINGS`, a dict, or a JSON file path
    (a file ``evacgym calibrate`` writes: the reading itself, or ``{"reading": {...}}``)."""
    if reading is None or isinstance(reading, Reading):
        return reading
    if isinstance(reading, dict):
        return Reading.from_dict(reading)
    if isinstance(reading, str):
        if reading in READINGS:
            return READINGS[reading]
        path = pathlib.Path(reading)
        if reading.endswith(".json") and path.is_file():
            return _read_file(path)
        raise ValueError(f"reading must be one of {sorted(READINGS)} or a reading JSON file, got {reading!r}")
    raise TypeError(f"reading must be a Reading, a name or a JSON path, got {type(reading).__name__}")
