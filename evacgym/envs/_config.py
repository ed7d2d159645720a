"""Small frozen settings objects of the environments (exported by :mod:`evacgym.envs`), and the
folding of keyword options into them.

An environment takes a few grouped settings (``reward=``, ``crowd=``, ``episode=``, ...) instead of
a long flat list of keywords, as Jumanji's environments take a ``reward_fn``. Every flat keyword of
the earlier signatures is still accepted through the env's ``**options`` and folded into its group
(:func:`fold`), so ``gymnasium.make(id, n_agents=20, dt=5e-4, time_limit=10.0)`` works as before:

* a keyword no group knows raises one ``TypeError`` line naming it and listing the options;
* a keyword that contradicts the group object it belongs to (``reward=TimeReward(time_scale=5)``
  with ``time_scale=10``) raises one ``ValueError`` line naming both.

The objects hold values; each environment checks their ranges when it is built (the errors name
the keyword, e.g. ``n_agents``).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, Mapping, Sequence

__all__ = ["Crowd", "CrowdContext", "Episode", "TimeReward", "EvacuatedReward", "DesignReward", "DoorMotion",
           "PedestrianReward", "PedestrianEpisode", "Steering", "Sensing", "fold"]


@dataclass(frozen=True)
class Crowd:
    """The crowd: ``n_agents`` pedestrians of desired speed ``v_d`` [m/s]; ``sfm_params`` overrides
    ``SFMParams.paper()`` by name (a dict), ``params`` is a full :class:`~evacgym.sfm.SFMParams`
    (``Pedestrians-v0`` only; it overrides ``v_d``)."""

    v_d: float = 6.0
    n_agents: int = 200
    sfm_params: Mapping[str, float] | None = None
    params: Any = None


@dataclass(frozen=True)
class CrowdContext(Crowd):
    """The crowd of a design step and how it varies per episode: ``context`` draws ``v_d`` /
    ``n_agents`` (``{"v_d": ("uniform", lo, hi)}`` or ``("choice", [...])``), the bounds normalise
    the observation (``v_d_bounds`` [m/s], ``n_agents_bounds`` [agents])."""

    context: Mapping[str, Any] | None = None
    v_d_bounds: Sequence[float] = (1.0, 6.0)
    n_agents_bounds: Sequence[int] = (10, 600)


@dataclass(frozen=True)
class Episode:
    """When an evacuation ends: ``evac_fraction`` of the agents left (terminates), or
    ``time_limit`` [s] of simulated time passed (truncates, or counts as unfinished)."""

    time_limit: float = 120.0
    evac_fraction: float = 0.9


@dataclass(frozen=True)
class TimeReward:
    """``DoorControl`` reward ``"time"``: minus the evacuation time and the overlap cost, per
    ``time_scale`` [s] (see the env's Rewards section); ``overlap_weight`` is dimensionless."""

    time_scale: float = 10.0
    overlap_weight: float = 5.0
    name = "time"


@dataclass(frozen=True)
class EvacuatedReward:
    """``DoorControl`` reward ``"evacuated"``: ``evac_weight`` per agent out, minus
    ``overlap_weight`` per agent-diameter-second of mean overlap and ``time_weight`` [1/s]."""

    evac_weight: float = 1.0
    overlap_weight: float = 5.0
    time_weight: float = 0.0
    name = "evacuated"


@dataclass(frozen=True)
class DesignReward:
    """The design reward (:func:`evacgym.envs.rewards.design_reward`): ``reference="paired"``
    normalises by the family's reference scene with the same seeds, ``None`` is raw."""

    reference: str | None = "paired"
    flow_weight: float = 1.0
    overlap_weight: float = 0.5


@dataclass(frozen=True)
class DoorMotion:
    """The sliding door leaves of ``DoorControl``: leaf speed ``panel_speed`` [m/s], wall update
    period ``panel_update`` [s] (None: automatic), observed depth ``front_depth`` [m] in front of
    each door, and ``reroute_closed`` (pedestrians ignore fully closed doors)."""

    panel_speed: float = 0.5
    panel_update: float | None = None
    front_depth: float = 1.0
    reroute_closed: bool = True


@dataclass(frozen=True)
class PedestrianReward:
    """The per-agent reward weights of ``Pedestrians-v0`` (each >= 0): ``evac_bonus`` once,
    ``time_penalty`` [1/s], ``overlap_penalty`` [1/(m·s)]."""

    evac_bonus: float = 1.0
    time_penalty: float = 0.1
    overlap_penalty: float = 1.0


@dataclass(frozen=True)
class PedestrianEpisode:
    """When ``Pedestrians-v0`` truncates: after ``max_cycles`` control intervals, or once
    ``evac_fraction`` of the agents left."""

    max_cycles: int = 3000
    evac_fraction: float = 1.0


@dataclass(frozen=True)
class Steering:
    """How a pedestrian's action becomes a heading: ``routing`` (the engine's rule; None: the
    family's), ``heading`` ``"relative"`` / ``"absolute"``, ``max_turn`` [rad], ``n_headings``
    (discrete actions)."""

    routing: str | None = None
    heading: str = "relative"
    max_turn: float = 1.5707963267948966
    n_headings: int = 7


@dataclass(frozen=True)
class Sensing:
    """What a pedestrian observes: ``k_neighbours`` neighbours and ``n_walls`` wall segments within
    ``sensing_radius`` [m]."""

    k_neighbours: int = 6
    n_walls: int = 4
    sensing_radius: float = 5.0


def _names(cls) -> tuple[str, ...]:
    return tuple(f.name for f in fields(cls))


def _merge(where: str, group: str, given: Any, cls: type, values: Mapping[str, Any]) -> Any:
    """``given`` (None, a ``cls``, or a dict of its fields) with the option ``values`` folded in."""
    if given is None:
        return cls(**values)
    if isinstance(given, Mapping):
        unknown = sorted(set(given) - set(_names(cls)))
        if unknown:
            raise ValueError(f"{where}(): {group} has no field(s) {', '.join(map(repr, unknown))}; "
                             f"{cls.__name__} has {', '.join(_names(cls))}")
        for k, v in values.items():
            if k in given and given[k] != v:
                raise ValueError(f"{where}(): {k}={v!r} conflicts with {group}[{k!r}]={given[k]!r}; give {k} in one place")
        return cls(**{**given, **values})
    if not isinstance(given, cls):
        raise TypeError(f"{where}(): {group} must be {cls.__name__}(...), a dict of its fields or None, "
                        f"got {type(given).__name__}")
    for k, v in values.items():
        if getattr(given, k) != v:
            raise ValueError(f"{where}(): {k}={v!r} conflicts with {group}.{k}={getattr(given, k)!r}; "
                             f"give {k} in one place")
    return given


def fold(where: str, options: Mapping[str, Any], groups: Mapping[str, tuple[Any, type, Sequence[str]]],
         extra: Sequence[str] = ()) -> dict:
    """The group objects of an environment, with its flat keyword ``options`` folded in.

    ``groups`` maps a group argument's name to ``(given, cls, keywords)``: the value passed for it
    (None, a ``cls`` or a dict of its fields), its class, and the option keywords that are fields of
    it (``extra``: option keywords the caller already took, named in the error). Returns
    ``{group: cls instance}``. An option no group lists raises ``TypeError``; one that
    contradicts its given group raises ``ValueError`` (both one line, naming the keyword).
    """
    owner = {kw: g for g, (_, _, kws) in groups.items() for kw in kws}
    unknown = sorted(set(options) - set(owner))
    if unknown:
        raise TypeError(f"{where}() got unknown keyword(s) {', '.join(map(repr, unknown))}; "
                        f"its options are {', '.join(sorted({*owner, *extra}))}")
    out = {}
    for g, (given, cls, kws) in groups.items():
        out[g] = _merge(where, g, given, cls, {k: options[k] for k in kws if k in options})
    return out
