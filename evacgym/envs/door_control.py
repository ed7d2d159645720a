"""``evacgym/DoorControl-v2`` (``-v1`` under the engine's options): open and close the doors of a closed vestibule during an evacuation.

The crowd model is the Social Force Model of Sticco, Frank & Dorso, "Faster and safer evacuations
induced by closed vestibules" (:mod:`evacgym.sfm`); the vestibule geometry is fixed and the
controller moves sliding door leaves (:mod:`evacgym.envs._doors`).
"""

from __future__ import annotations

import math
from dataclasses import fields as dataclass_fields
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..sfm import DIAMETER, SFMParams, Simulation, make_layout
from ..sfm.geometry import Region
from ..sfm.numerics import Numerics, given_numerics
from ..sfm.measure import BLOCK_KINDS, sites_arrays
from ..sfm.paper_families import ONE_DOOR
from . import _checks
from .render import FrameRendering
from ..sfm.simulate import slide_grids
from ._doors import (VestibuleDoors, approach, leaf_door_lines, leaf_walls, misplaced_agents, misplaced_count,
                     run_interval)
from ._config import Crowd, DoorMotion, Episode, EvacuatedReward, TimeReward, _merge, fold

__all__ = ["DoorControlEnv", "DENSITY_SCALE", "FLOW_SCALE", "REWARDS"]

#: The rewards of ``reward=`` (see the env's Rewards section).
REWARDS = ("time", "evacuated")

#: Densities are observed divided by this [agents/m²] and clipped to 1 (close packing of discs of
#: diameter 0.46 m is 5.5 agents/m²; pressed crowds overlap beyond it).
DENSITY_SCALE = 8.0
#: The flow of the last interval is observed divided by this [agents/s] and clipped to 1.
FLOW_SCALE = 20.0


#: The option keywords of the rewards (folded into ``reward=``).
_REWARD_OPTIONS = ("time_scale", "evac_weight", "overlap_weight", "time_weight")


def _reward_of(reward, options: dict) -> "TimeReward | EvacuatedReward":
    """The reward object of ``reward=`` (a name of :data:`REWARDS` or an object) with the reward
    keywords of ``options`` (removed from it) folded in. A keyword of the other reward is accepted
    at its default only (a training CLI passes every weight)."""
    given = {k: options.pop(k) for k in _REWARD_OPTIONS if k in options}
    if isinstance(reward, (TimeReward, EvacuatedReward)):
        cls, obj = type(reward), reward
    else:
        kind = _checks.choice("reward", reward, REWARDS)
        cls, obj = (TimeReward if kind == "time" else EvacuatedReward), None
    own = {f.name for f in dataclass_fields(cls)}
    foreign = {k: v for k, v in given.items() if k not in own}
    defaults = {f.name: f.default for c in (TimeReward, EvacuatedReward) for f in dataclass_fields(c)}
    wrong = sorted(k for k, v in foreign.items() if v != defaults[k])
    if wrong:
        keep = ", ".join(f"{k}={defaults[k]!r}" for k in wrong)
        raise ValueError(f"{' and '.join(wrong)} apply to reward={'evacuated' if cls is TimeReward else 'time'!r} only; "
                         f"with reward={cls.name!r} leave {keep}, got "
                         + ", ".join(f"{k}={given[k]!r}" for k in wrong))
    mine = {k: v for k, v in given.items() if k in own}
    return _merge("DoorControlEnv", "reward", obj, cls, mine)


def _multiple(name: str, value: float, dt: float) -> int:
    k = round(value / dt)
    if k < 1 or abs(k * dt - value) > 1e-9 * max(value, 1.0):
        raise ValueError(f"{name} ({value!r} s) must be a positive multiple of dt ({dt!r} s)")
    return k


class DoorControlEnv(FrameRendering, gym.Env):
    """
    ## Description

    A crowd of ``n_agents`` pedestrians evacuates a 20 m × 20 m room through a closed vestibule
    (the paper's "1-door" or "2-doors" layout, fixed ``d`` and ``w``). Each vestibule door has
    sliding leaves; every ``control_interval`` seconds of simulated time (0.5 s, the paper's sampling
    interval) the agent sets a target opening for each door, and the leaves slide towards it at
    ``panel_speed`` m/s. At constant full openings the scene is exactly the static layout, and at
    constant openings ``f`` it is the static layout of door width ``f·w``: door control generalises
    the design problem of ``VestibuleDesign-v0`` in time.

    Geometry of the leaves: with one door, two leaves part at the door centre; with two doors, each
    door has one leaf that slides from its outer jamb towards the middle panel. Leaves are wall
    segments: the engine's walls cannot be crossed, so a door closing onto agents pushes them back
    or through (they are never tunnelled or lost). The wall arrays are replaced every ``panel_update``
    seconds while a leaf moves; a move is deferred (``info["panel_stalls"]``) while any agent is
    pressed past a wall line, because the engine forgets wall sides when walls are replaced.
    Pedestrians aim at the open part of the nearest door; a fully closed door is ignored by the
    routing while another vestibule door is open at all (people see a shut door).

    ## Action Space

    ``action_type="continuous"`` (default): ``Box(-1, 1, (n_doors,), float32)``, the target opening of
    each door mapped affinely, ``opening = (a + 1) / 2`` (``-1`` closed, ``1`` fully open); values
    outside the box are clipped, NaN raises ``ValueError``. Helpers: :meth:`openings_from_action`,
    :meth:`action_from_openings`.

    ``action_type="discrete"``: ``Discrete(2 ** n_doors)``; bit ``k`` of the action opens door ``k``
    (doors in layout order: ``vestibule`` for one door; ``vestibule_lower``, ``vestibule_upper`` for
    two), e.g. with two doors ``0`` closes both, ``3`` opens both. Actions outside the space raise
    ``ValueError``.

    ## Observation Space

    ``Box(0, 1, (4 + 2 * n_doors + n_sites,), float32)`` (8 values for one door, 13 for two):

    | Num | Observation | Min | Max |
    |-----|-------------|-----|-----|
    | 0 | elapsed time / ``time_limit`` | 0 | 1 |
    | 1 | fraction of the agents still inside | 0 | 1 |
    | 2 | inner-vestibule density / ``DENSITY_SCALE`` (8 agents/m²), clipped | 0 | 1 |
    | 3 … 2+n_doors | density in the ``front_depth`` m in front of each door / ``DENSITY_SCALE`` | 0 | 1 |
    | … n_doors values | current opening of each door | 0 | 1 |
    | next | flow over the last interval / ``FLOW_SCALE`` (20 agents/s), clipped | 0 | 1 |
    | last n_sites | blocking cluster present at each of the layout's blocking sites (0/1) | 0 | 1 |

    Blocking sites: ``exit``, ``vestibule`` (one door); ``exit``, ``vestibule_lower``,
    ``vestibule_upper``, ``inside_upper``, ``inside_lower`` (two doors), evaluated at the static
    door jambs (see :mod:`evacgym.sfm.measure`).

    ``info`` (every step and at reset): ``time`` [s], ``evacuated``, ``n_target``, ``inside``,
    ``evacuated_in_interval``, ``interval`` [s], ``openings``, ``targets``, ``inner_density`` and
    ``front_density`` [agents/m²], ``mean_overlap`` [m], ``panel_stalls``, ``sim_seed``, and

    * ``blocking``: per blocking *kind* of the engine (``exit``, ``vestibule_door``,
      ``inside_vestibule``: the keys of the engine's ``p_block`` and of ``VestibuleDesign-v0``'s
      ``info["p_block"]``), the size of the largest blocking cluster now at a site of that kind
      [agents] (0: none);
    * ``blocking_sites``: the same per site, by the engine's site name (above);

    and on the last step ``t_e`` [s] and ``flow`` [agents/s] when the episode terminated.

    ## Rewards

    ``reward="time"`` (the default): the return is minus the evacuation time and the crowd pressure,
    in units of ``time_scale`` (default 10 s), with no constant part. Per interval of length ``Δt``
    [s] (``control_interval``, shorter for the last one):

    ``r = −(Δt + overlap_weight · Δt · ō / D) / time_scale``

    with ``ō`` the mean overlap [m] of the agents inside at the interval's end and ``D = 0.46 m``
    (so ``Δt·ō/D`` is the overlap in agent diameters integrated over the interval, and
    ``overlap_weight`` is dimensionless: one second of a mean overlap of one diameter costs as much as
    ``overlap_weight`` seconds of evacuation). The undiscounted return of an episode that finishes
    is therefore

    ``G = −(t_e + overlap_weight · ∫ ō/D dt) / time_scale``

    with ``t_e`` [s] the time at which ``evac_fraction`` of the agents have left: since the flow is
    ``J = n_target / t_e``, the return orders episodes as their flows do (up to the overlap cost) and
    spreads as much (``CV(t_e) ≈ CV(J)``). An episode truncated at ``time_limit`` is also charged
    ``(1 − evacuated/n_target) · time_limit / time_scale`` on its last step (the agents short of the
    target counted as if they needed another ``time_limit``), so it ranks below the episodes that
    finish. ``info["reward_terms"]`` holds ``time``, ``overlap`` and ``unfinished``.

    ``reward="evacuated"`` (the reward of ``DoorControl-v0`` before the ``reward`` argument):

    ``r = evac_weight · ΔN − overlap_weight · Δt · ō / D − time_weight · Δt``

    with ``ΔN`` the agents evacuated in the interval. Its undiscounted sum of ``ΔN`` is the same for
    every episode that reaches the target (``n_target``), so its return is nearly a constant: speed
    only counts through discounting, the overlap accumulated over a longer evacuation and the
    optional ``time_weight`` [1/s]. ``info["reward_terms"]`` holds ``evacuated``, ``overlap`` and
    ``time``. ``evac_weight`` and ``time_weight`` apply to this reward only.

    ## Starting State

    ``n_agents`` agents at uniformly random non-overlapping positions in the room with random
    velocities (speed uniform in ``[0, v_d]``), drawn from a simulation seed that comes from
    ``self.np_random`` (``info["sim_seed"]``; ``reset(options={"sim_seed": s})`` forces it). The
    doors start at ``initial_opening`` (``reset(options={"openings": [...]})`` overrides it).

    ## Episode End

    1. Termination: ``evac_fraction`` (90 %) of the agents have left (the paper's stopping rule);
       ``info["flow"]`` is then the flow ``J = n / t_e``.
    2. Truncation: ``time_limit`` seconds of simulated time have passed (all doors kept closed
       always end this way). The limit is simulated time, enforced by the environment itself because
       the number of steps it takes depends on ``control_interval``; pass ``max_episode_steps`` to
       ``gymnasium.make`` for an extra cap in steps.

    ## Arguments

    ```python
    >>> import gymnasium as gym
    >>> import evacgym
    >>> env = gym.make("evacgym/DoorControl-v2", n_agents=20, dt=5e-4, time_limit=10.0)
    >>> env
    <OrderEnforcing<PassiveEnvChecker<DoorControlEnv<evacgym/DoorControl-v2>>>>

    ```

    | Parameter | Type | Default | Description |
    |-----------|------|---------|-------------|
    | ``layout`` | str | ``"one-door"`` | a scene family with sliding doors: ``"one-door"``, ``"two-door"``, ``"building"`` (its three room doors) or one registered |
    | ``d`` | float | 4 | vestibule width [agent diameters] |
    | ``w`` | float | 6 / 8 | total vestibule door width [agent diameters] (paper optimum per layout) |
    | ``design`` | dict | None | other parameters of the scene family (any registered family with sliding doors) |
    | ``control_interval`` | float | 0.5 | simulated seconds per env step |
    | ``action_type`` | str | ``"continuous"`` | ``"continuous"`` or ``"discrete"`` |
    | ``initial_opening`` | float or sequence | 1.0 | openings at reset, in ``[0, 1]`` |
    | ``reward`` | str or object | ``"time"`` | ``"time"`` / ``TimeReward(time_scale, overlap_weight)`` (evacuation time and overlap) or ``"evacuated"`` / ``EvacuatedReward(evac_weight, overlap_weight, time_weight)`` (see Rewards; ``evacgym.envs``) |
    | ``crowd`` | Crowd or dict | None | ``Crowd(v_d, n_agents, sfm_params)``: the crowd (options ``v_d``, ``n_agents``, ``sfm_params`` below) |
    | ``panels`` | DoorMotion or dict | None | ``DoorMotion(panel_speed, panel_update, front_depth, reroute_closed)``: the door leaves (options below) |
    | ``episode`` | Episode or dict | None | ``Episode(time_limit, evac_fraction)``: when the episode ends (options below) |
    | ``reading`` | str | ``"auto"`` (v2), None (v0, v1) | a reading of the paper's unstated choices (``evacgym.sfm.readings``: ``"spec"``, ``"paper-literal"``, ``"exit-slip"`` or a reading JSON path); None: the engine's options; ``"auto"``: ``PAPER_READING`` on the paper's layouts, None on other families (``evacgym.sfm.readings.task_reading``); ``env.reading`` is the resolved value |
    | ``numerics`` | Numerics or dict | None | the engine's numerical choices (``evacgym.sfm.Numerics`` or a dict of its fields: ``integrator``, ``dt``, ``skin``, ``far_every``, ...); the options ``dt`` and ``parallel`` below are its fields too, and one that contradicts it is an error |
    | ``render_mode`` | str | None | ``"rgb_array"`` or ``"human"`` |

    ``**options``: the flat keywords below, each folded into its group above (an unknown keyword
    raises ``TypeError``; one that contradicts the group object given raises ``ValueError``):

    | Option | Group | Type | Default | Description |
    |--------|-------|------|---------|-------------|
    | ``v_d`` | crowd | float | 6 | desired speed [m/s] |
    | ``n_agents`` | crowd | int | 200 | agents in the room |
    | ``sfm_params`` | crowd | dict | None | overrides of ``SFMParams.paper()`` (e.g. ``{"kappa_w": 0}``) |
    | ``panel_speed`` | panels | float | 0.5 | speed of a leaf edge [m/s] |
    | ``panel_update`` | panels | float | auto | how often moving leaves are updated [s]; ``panel_speed·panel_update ≤ 0.05 m``; default ``min(0.1, 0.05 m / panel_speed, control_interval)`` in whole steps |
    | ``front_depth`` | panels | float | 1.0 | depth of the region observed in front of each door [m] |
    | ``reroute_closed`` | panels | bool | True | pedestrians ignore fully closed doors while another is open |
    | ``time_limit`` | episode | float | 120 | truncation time [s] |
    | ``evac_fraction`` | episode | float | 0.9 | fraction of agents whose exit terminates the episode |
    | ``time_scale`` | reward | float | 10.0 | seconds of evacuation per unit of return (``reward="time"``) [s] |
    | ``evac_weight`` | reward | float | 1.0 | reward per evacuated agent (``reward="evacuated"``) |
    | ``overlap_weight`` | reward | float | 5.0 | penalty per agent-diameter-second of mean overlap (``"time"``: in seconds of evacuation) |
    | ``time_weight`` | reward | float | 0.0 | penalty per second (``reward="evacuated"``) [1/s] |
    | ``dt`` | numerics | float | engine default | integration step [s] |
    | ``parallel`` | numerics | bool | False | numba-threaded forces (faster for large crowds) |

    A weight of the other reward is accepted at its default only.

    ## Vectorized environment

    ``gymnasium.make_vec("evacgym/DoorControl-v2", num_envs=8, vectorization_mode="vector_entry_point")``
    gives :class:`evacgym.envs.vector.DoorControlVectorEnv`: all scenes advance as one batch of the
    engine, on all cores, in this process (the same numbers as ``SyncVectorEnv``);
    ``evacgym.envs.sb3_vec.to_sb3`` makes it an SB3 ``VecEnv``. ``vectorization_mode="async"`` runs
    one simulation per process (numba kernels are cached on disk, so workers do not recompile).

    ## Version History

    * v2: the paper's reading by default on the paper's layouts (``reading="auto"``:
      :data:`evacgym.sfm.readings.PAPER_READING` = ``exit-slip``, removal at the exit line and one wall
      friction per wall group, the reading that meets the most of the paper's statements,
      docs/fidelity.md §7; other families, e.g. ``building``, keep the engine's options, as the
      trainers and ``evacgym compare`` run them); everything else as v1. ``reading="spec"`` (or
      ``DoorControl-v1``) gives v1's engine options.
    * v1: the default reward is ``reward="time"`` (minus the time and the overlap cost, see Rewards).
    * v0: initial version; reward ``"evacuated"`` (agents out per step). ``evacgym/DoorControl-v0``
      stays registered with ``reward="evacuated"`` so that old results can be reproduced.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 4}
    _window_title = "evacgym DoorControl"

    def __init__(
        self,
        layout: str = ONE_DOOR.name,
        d: float | None = 4.0,
        w: float | None = None,
        *,
        control_interval: float = 0.5,
        action_type: str = "continuous",
        initial_opening: float | list[float] = 1.0,
        reward: "str | TimeReward | EvacuatedReward" = "time",
        crowd: "Crowd | dict | None" = None,
        panels: "DoorMotion | dict | None" = None,
        episode: "Episode | dict | None" = None,
        design: dict | None = None,
        reading=None,
        numerics: "Numerics | dict | None" = None,
        render_mode: str | None = None,
        **options: Any,
    ) -> None:
        from ..sfm.families import families, get_family
        from ..sfm.readings import get_reading

        self.reward_settings = _reward_of(reward, options)
        num_options = {k: options.pop(k) for k in ("dt", "parallel") if k in options}
        groups = fold("DoorControlEnv", options, {
            "crowd": (crowd, Crowd, ("v_d", "n_agents", "sfm_params")),
            "panels": (panels, DoorMotion, tuple(f.name for f in dataclass_fields(DoorMotion))),
            "episode": (episode, Episode, ("time_limit", "evac_fraction")),
        }, extra=(*_REWARD_OPTIONS, "dt", "parallel"))
        #: the grouped settings (``crowd=``, ``panels=``, ``episode=``, ``reward=``), options folded in
        crowd, doors, episode = groups["crowd"], groups["panels"], groups["episode"]
        self.crowd, self.panels, self.episode = crowd, doors, episode
        if crowd.params is not None:
            raise ValueError("crowd.params applies to Pedestrians-v0 only; DoorControl takes crowd.sfm_params (a dict)")
        v_d, n_agents, sfm_params = crowd.v_d, crowd.n_agents, crowd.sfm_params
        panel_speed, panel_update = doors.panel_speed, doors.panel_update
        front_depth, reroute_closed = doors.front_depth, doors.reroute_closed
        time_limit, evac_fraction = episode.time_limit, episode.evac_fraction

        controllable = tuple(f.name for f in families() if f.sliding_doors)
        self.layout_kind = _checks.choice("layout", layout, controllable)
        self.family = get_family(layout)
        # a name of evacgym.sfm.readings.READINGS, a Reading or a JSON path (None: the engine's options);
        # "auto" (DoorControl-v2): the paper's reading on the paper's layouts, the engine's options on others
        if isinstance(reading, str) and reading == "auto":
            from ..sfm.readings import task_reading

            reading = task_reading(self.family.name)
        self.reading = reading
        r = get_reading(reading)
        if r is not None and r.placement != "appended":
            raise ValueError(f"reading {r.name!r}: DoorControl supports only placement='appended' (its door "
                             f"panels are laid out on the appended vestibule), got {r.placement!r}")
        values = dict(design or {})
        names = self.family.param_names
        for k, v in (("d", d), ("w", w)):
            if k in names and v is not None:
                values.setdefault(k, v)
        self.design = self.family.values(values)  # the family's defaults (the paper's optima) fill in
        self.layout = make_layout(layout, **self.design)
        self.d, self.w = self.design.get("d"), self.design.get("w")
        self.v_d = _checks.number("v_d", v_d, 0.0, 20.0, low_open=True)
        self.n_agents = _checks.integer("n_agents", n_agents, 1, 1000)
        self.params = SFMParams.paper(v_d=self.v_d, **(sfm_params or {}))
        # the numerical choices: numerics= and the env's own dt / parallel, one Numerics
        self.numerics = given_numerics(numerics, "DoorControlEnv", dt=num_options.get("dt"),
                                       parallel=bool(num_options.get("parallel")) or None)
        self.dt = self.numerics.dt
        self.control_interval = _checks.number("control_interval", control_interval, 0.0, 60.0, low_open=True)
        self.panel_speed = _checks.number("panel_speed", panel_speed, 0.0, 5.0, low_open=True)
        if panel_update is None:
            auto = min(0.1, 0.05 / self.panel_speed, self.control_interval)
            panel_update = max(1, math.floor(auto / self.dt + 1e-9)) * self.dt
        self.panel_update = _checks.number("panel_update", panel_update, 0.0, self.control_interval, low_open=True)
        if self.panel_speed * self.panel_update > 0.05 + 1e-12:
            raise ValueError(
                f"panel_speed * panel_update must be <= 0.05 m (a leaf moves at most 5 cm per wall update), "
                f"got {self.panel_speed:g} m/s * {self.panel_update:g} s"
            )
        self._interval_steps = _multiple("control_interval", self.control_interval, self.dt)
        self._panel_steps = _multiple("panel_update", self.panel_update, self.dt)
        self.time_limit = _checks.number("time_limit", time_limit, 0.0, 1e4, low_open=True)
        if self.time_limit <= self.control_interval:
            raise ValueError(f"time_limit must be > control_interval ({self.control_interval:g} s), got {time_limit!r}")
        self._max_steps = int(math.ceil(self.time_limit / self.dt - 1e-9))
        self.evac_fraction = _checks.number("evac_fraction", evac_fraction, 0.0, 1.0, low_open=True)
        self.n_target = max(1, math.ceil(self.evac_fraction * self.n_agents - 1e-9))
        self.action_type = _checks.choice("action_type", action_type, ("continuous", "discrete"))
        rw = self.reward_settings
        self.reward_kind = rw.name
        self.time_scale = _checks.number("time_scale", getattr(rw, "time_scale", 10.0), 0.0, 1e6, low_open=True)
        self.evac_weight = _checks.number("evac_weight", getattr(rw, "evac_weight", 1.0), 0.0)
        self.overlap_weight = _checks.number("overlap_weight", rw.overlap_weight, 0.0)
        self.time_weight = _checks.number("time_weight", getattr(rw, "time_weight", 0.0), 0.0)
        self.front_depth = _checks.number("front_depth", front_depth, 0.0, 20.0, low_open=True)
        self.reroute_closed = bool(reroute_closed)
        self.parallel = self.numerics.parallel
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode

        # a floor plan's sliding inner doors are openings in walls only: the family places them
        place = getattr(self.family, "sliding_openings", None)
        self.doors = VestibuleDoors(self.layout, names=self.family.sliding_doors,
                                    modes=getattr(self.family, "sliding_modes", None),
                                    openings=place(self.layout) if place is not None else None)
        n = self.doors.n
        self.n_doors = n
        self._tables = self.doors.tables()
        # the room and vestibule boxes of the misplaced-agent check (compiled for rectangles)
        room, vest = self.layout.regions.get("room"), self.layout.regions.get("vestibule")
        if room is None or vest is None:
            self._stage_boxes = None
        elif type(room) is Region and type(vest) is Region:
            self._stage_boxes = tuple(np.array([r.xmin, r.xmax, r.ymin, r.ymax], dtype=np.float64)
                                      for r in (room, vest))
        else:
            self._stage_boxes = "regions"
        self.initial_opening = self._openings_arg("initial_opening", initial_opening)
        # Opening fraction per second of each door: both leaves move (centre) or one (from a jamb).
        self._rate = np.array([float(lv) * self.panel_speed / wd
                               for lv, wd in zip(self.doors.leaf_counts, self.doors.widths)])
        if self.family.density_region is not None:
            self._inner = self.layout.regions[self.family.density_region]
        else:  # no density region named (a floor plan): the whole scene
            xmin, xmax, ymin, ymax = self.layout.bounds()
            self._inner = Region(xmin, xmax, ymin, ymax)
        self._fronts = self.doors.front_regions(self.front_depth)
        self._sites = self.layout.blocking_sites
        # the measurements' regions and sites as arrays for one compiled call (rectangles only)
        regions = (self._inner, *self._fronts)
        self._obs_boxes = None
        if all(type(r) is Region for r in regions):
            self._obs_boxes = np.array([[r.xmin, r.xmax, r.ymin, r.ymax] for r in regions], dtype=np.float64)
            self._obs_sites = sites_arrays(self._sites)
        self.site_names = tuple(s.name for s in self._sites)
        #: the engine's blocking kinds present in the layout (``evacgym.sfm.measure.BLOCK_KINDS`` order)
        self.site_kinds = tuple(k for k in BLOCK_KINDS if any(s.kind == k for s in self._sites))
        n_obs = 4 + 2 * n + len(self._sites)
        self.observation_space = spaces.Box(0.0, 1.0, (n_obs,), dtype=np.float32)
        if self.action_type == "continuous":
            self.action_space = spaces.Box(-1.0, 1.0, (n,), dtype=np.float32)
        else:
            self.action_space = spaces.Discrete(2**n)

        self._sim: Simulation | None = None
        self._done = True
        self._renderer = None
        self._window = None

    # ------------------------------------------------------------------ action helpers
    def _openings_arg(self, name: str, value) -> np.ndarray:
        if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool):
            value = [value] * self.n_doors
        try:
            vals = [float(v) for v in value]
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be a number or {self.n_doors} numbers in [0, 1], got {value!r}") from None
        if len(vals) != self.n_doors or not all(0.0 <= v <= 1.0 for v in vals):
            raise ValueError(f"{name} must be a number or {self.n_doors} numbers in [0, 1], got {value!r}")
        return np.array(vals)

    def openings_from_action(self, action) -> np.ndarray:
        """Target openings in ``[0, 1]`` for an action of this env's action space."""
        if self.action_type == "continuous":
            return 0.5 * (_checks.vector_action(action, self.n_doors) + 1.0)
        a = action
        if isinstance(a, np.ndarray) and a.shape == () and np.issubdtype(a.dtype, np.integer):
            a = int(a)
        if isinstance(a, bool) or not isinstance(a, (int, np.integer)) or not 0 <= a < 2**self.n_doors:
            raise ValueError(f"action must be an integer in [0, {2**self.n_doors - 1}] (bit k opens door k), got {action!r}")
        return np.array([float((int(a) >> k) & 1) for k in range(self.n_doors)])

    def action_from_openings(self, openings) -> np.ndarray | int:
        """The action whose targets are ``openings`` (discrete: rounded to open/closed)."""
        op = self._openings_arg("openings", openings)
        if self.action_type == "continuous":
            return (2.0 * op - 1.0).astype(np.float32)
        return int(sum((1 << k) for k, f in enumerate(op) if f >= 0.5))

    # ------------------------------------------------------------------------ geometry
    def _apply(self, openings: np.ndarray) -> None:
        """Put the leaves at ``openings``: the walls and door lines of ``self.doors.walls`` /
        ``door_lines``, built and installed in compiled code (``Simulation.slide_walls``: the
        state is bit for bit that of ``set_walls`` then ``set_door``, with the GIL released)."""
        sim = self._sim
        op = np.array(openings, dtype=np.float64)
        walls = leaf_walls(op, self._tables)
        doors = sim.door_segments
        leaf_door_lines(op, self._tables, self.reroute_closed, doors)
        sim.slide_walls(walls, doors)
        self._openings = op

    def _misplaced(self) -> bool:
        """Whether an agent is pressed past a wall line (:func:`~evacgym.envs._doors.misplaced_agents`)."""
        boxes = self._stage_boxes
        if boxes is None:
            return False
        sim = self._sim
        if isinstance(boxes, tuple):
            return misplaced_count(sim.n_active, sim.x, sim.y, sim.stage, *boxes) > 0
        return len(misplaced_agents(sim, self.layout)) > 0

    def _move_leaves(self) -> None:
        if np.array_equal(self._openings, self._targets):
            return
        new = approach(self._openings, self._targets, self._rate * self.panel_update)
        if self._misplaced():
            self._stalls += 1
            return
        self._apply(new)

    # ------------------------------------------------------------------------- gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - {"sim_seed", "openings"}
        if unknown:
            raise ValueError(f"reset options must be among ('sim_seed', 'openings'), got {sorted(unknown)}")
        sim_seed = options.get("sim_seed")
        if sim_seed is None:
            sim_seed = int(self.np_random.integers(0, 2**31 - 1))
        sim_seed = _checks.integer("sim_seed", sim_seed, 0)
        openings = self._openings_arg("openings", options.get("openings", self.initial_opening))
        self._sim = Simulation(self.layout, self.params, seed=sim_seed, n_agents=self.n_agents,
                               reading=self.reading, numerics=self.numerics)
        self._openings = np.ones(self.n_doors)
        if not np.all(openings >= 1.0):
            self._apply(openings)
        self._targets = openings.copy()
        self.sim_seed = sim_seed
        self._stalls = 0
        self._done = False
        self._last_flow = 0.0
        obs, info = self._observe(0, 0.0)
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action):
        self.begin_step(action)
        sim = self._sim
        if sim.parallel or sim.routing == "field" or self._stage_boxes == "regions":
            # numba-threaded forces, a floor field rebuilt with the walls or polygon stage regions:
            # the interval in parts, from Python
            while (k := self.next_chunk()) > 0:
                self.advanced(sim.step(k, stop_at_evacuated=self.n_target))
        else:  # the whole interval in one compiled call (the same numbers; the GIL released)
            state = np.array([self._step_done, self._stalls, 0, 0], dtype=np.int64)
            check = self._stage_boxes is not None
            room, vest = self._stage_boxes if check else (np.zeros(4), np.zeros(4))
            grids = slide_grids(sim.grid, sim.wall_grid, sim.params.wall_cutoff)
            try:
                leaves = (self._tables, self._openings, np.asarray(self._targets, dtype=np.float64),
                          self._rate * self.panel_update, self.reroute_closed)
                sim.step_compiled(run_interval, state, leaves, (check, room, vest), grids,
                                  sim.wall_lookup == "cells", (self._panel_steps, self._step_todo, self.n_target))
            finally:
                self._step_done, self._stalls = int(state[0]), int(state[1])
        return self.end_step()

    # The step in parts: ``begin_step``, then while ``next_chunk()`` gives ``k > 0`` steps, advance
    # the simulation by up to ``k`` steps (stopping at ``n_target`` evacuated) and report them to
    # ``advanced``, then ``end_step``. ``step`` runs the middle part as one compiled call
    # (``_doors.run_interval``, the same numbers) unless the scene needs Python between chunks
    # (numba-threaded forces, a floor field rebuilt with the walls, polygon stage regions).
    def begin_step(self, action) -> None:
        """Check the env can step and set the doors' targets from ``action``."""
        if self._sim is None:
            raise RuntimeError("call reset() before step()")
        if self._done:
            raise RuntimeError("the episode is over (terminated or truncated): call reset()")
        self._targets = self.openings_from_action(action)
        sim = self._sim
        self._step_start = (sim.n_evacuated, sim.time)
        self._step_todo = min(self._interval_steps, self._max_steps - sim.steps)
        self._step_done = 0

    def next_chunk(self) -> int:
        """Steps to advance next (after moving the door leaves), 0 when the interval is over."""
        if self._step_done < self._step_todo and self._sim.n_evacuated < self.n_target:
            self._move_leaves()
            return min(self._panel_steps, self._step_todo - self._step_done)
        return 0

    def advanced(self, steps: int) -> None:
        """Record ``steps`` steps taken by the simulation."""
        self._step_done += int(steps)

    def end_step(self):
        """Observation, reward, termination, truncation and info of the step."""
        sim = self._sim
        evac0, t0 = self._step_start
        dn = sim.n_evacuated - evac0
        span = sim.time - t0
        self._last_flow = dn / span if span > 0 else 0.0
        obs, info = self._observe(dn, span)
        terminated = sim.n_evacuated >= self.n_target
        truncated = (not terminated) and sim.steps >= self._max_steps
        reward, info["reward_terms"] = self._reward(dn, span, info["mean_overlap"], truncated)
        if terminated:
            t = np.sort(sim.t_evac[np.isfinite(sim.t_evac)])
            info["t_e"] = float(t[self.n_target - 1])
            info["flow"] = self.n_target / info["t_e"]
        self._done = terminated or truncated
        if self.render_mode == "human":
            self.render()
        return obs, float(reward), bool(terminated), bool(truncated), info

    @property
    def simulation(self) -> Simulation | None:
        """The episode's engine simulation (``None`` before the first reset)."""
        return self._sim

    def _reward(self, dn: int, span: float, ov: float, truncated: bool) -> tuple[float, dict[str, float]]:
        """The reward of one interval of ``span`` s with ``dn`` agents out and mean overlap ``ov`` [m]."""
        overlap = self.overlap_weight * span * ov / DIAMETER  # agent-diameter-seconds, weighted
        if self.reward_kind == "evacuated":
            terms = {"evacuated": self.evac_weight * dn, "overlap": -overlap, "time": -self.time_weight * span}
        else:
            short = 1.0 - min(self._sim.n_evacuated, self.n_target) / self.n_target if truncated else 0.0
            terms = {"time": -span / self.time_scale, "overlap": -overlap / self.time_scale,
                     "unfinished": -short * self.time_limit / self.time_scale}
        return float(sum(terms.values())), terms

    def _measure(self) -> tuple[float, float, list[float], list[int]]:
        """Mean overlap of the agents inside [m], inner and front densities [1/m²] and the blocking
        clusters per site: one compiled call (``Simulation.measure_boxes``, the GIL released) where
        the density regions are rectangles, else the Simulation's measurements (the same numbers)."""
        sim = self._sim
        if self._obs_boxes is None:
            a = sim.active()
            inside = a["stage"] < sim.n_stages
            ov = sim.overlaps()[inside]
            return (float(ov.mean()) if len(ov) else 0.0, sim.density(self._inner),
                    [sim.density(r) for r in self._fronts], [sim.blocking(s) for s in self._sites])
        ov, counts, blocks = sim.measure_boxes(self._obs_boxes, self._obs_sites)
        dens = [float(c) / r.area for c, r in zip(counts.tolist(), (self._inner, *self._fronts))]
        return float(ov.mean()) if len(ov) else 0.0, dens[0], dens[1:], [int(b) for b in blocks]

    def _observe(self, dn: int, span: float) -> tuple[np.ndarray, dict]:
        sim = self._sim
        mean_ov, inner, fronts, blocks = self._measure()
        n_inside = self.n_agents - sim.n_evacuated
        obs = np.concatenate([
            [min(sim.time / self.time_limit, 1.0), n_inside / self.n_agents, min(inner / DENSITY_SCALE, 1.0)],
            np.minimum(np.array(fronts) / DENSITY_SCALE, 1.0),
            self._openings,
            [min(self._last_flow / FLOW_SCALE, 1.0)],
            [1.0 if b > 0 else 0.0 for b in blocks],
        ]).astype(np.float32)
        info = {
            "time": sim.time,
            "evacuated": sim.n_evacuated,
            "n_target": self.n_target,
            "inside": n_inside,
            "evacuated_in_interval": int(dn),
            "interval": span,
            "openings": self._openings.tolist(),
            "targets": self._targets.tolist() if hasattr(self, "_targets") else self._openings.tolist(),
            "inner_density": inner,
            "front_density": fronts,
            "mean_overlap": mean_ov,
            "blocking": {k: max(b for st, b in zip(self._sites, blocks) if st.kind == k) for k in self.site_kinds},
            "blocking_sites": dict(zip(self.site_names, blocks)),
            "panel_stalls": self._stalls,
            "sim_seed": self.sim_seed,
        }
        return obs, info

    # ---------------------------------------------------------------------- rendering
    def _frame(self) -> np.ndarray:
        from .render import SceneRenderer

        if self._renderer is None:
            xmin, xmax, ymin, ymax = self.layout.bounds()
            self._renderer = SceneRenderer((xmin - 0.5, xmax + 1.5, ymin - 0.5, ymax + 0.5), radius=self.params.radius)
        sim = self._sim
        a = sim.active()
        ov = sim.overlaps()
        lines = [seg for _, seg in self.doors.door_lines(self._openings, reroute=False)
                 if math.hypot(seg[2] - seg[0], seg[3] - seg[1]) > 1e-3]
        controlled = {k for k in self.doors.indices if k is not None}
        lines += [tuple(d.segment.as_array()) for k, d in enumerate(self.layout.doors)
                  if d.role == "exit" and k not in controlled]
        r = self._inner
        title = (f"t = {sim.time:5.1f} s   evacuated {sim.n_evacuated}/{self.n_agents}   "
                 f"open {' '.join(f'{f:.2f}' for f in self._openings)}")
        return self._renderer.frame(sim.walls, a["x"], a["y"], ov, doors=lines,
                                    leaves=self.doors.leaves(self._openings),
                                    regions=[(r.xmin, r.xmax, r.ymin, r.ymax)], title=title)

    def _render_ready(self) -> bool:
        return self._sim is not None
