"""Pedestrians as agents: a PettingZoo ``ParallelEnv`` over the Social Force Model engine.

| | |
| --- | --- |
| Creation | ``pettingzoo.make("parallel", "evacgym/Pedestrians-v0")`` (after ``import evacgym``), or ``evacgym.envs.pedestrians.parallel_env(**kwargs)``; AEC: ``env(**kwargs)`` |
| Parallel API | yes |
| Agents | ``pedestrian_0`` … ``pedestrian_{N-1}`` (``N = n_agents``, default 200) |
| Actions | continuous ``Box(-1, 1, (2,))`` (heading, speed fraction) or ``Discrete(n_headings + 1)`` |
| Observation | ``Box((6 + 5 K + 3 L,), float32)``, ego-centric, bounded (default 48) |
| State | ``Box((5 N,), float32)`` (positions, velocities, inside flags) |

The physics is the engine's (:class:`evacgym.sfm.Simulation`, the closed-vestibules SFM of Sticco,
Frank & Dorso); each pedestrian only chooses its *desired velocity* for the next control interval.
"""

from __future__ import annotations

import warnings

import math
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec

from .. import _checks as _c
from .._seeds import MAX_SEED
from ..sfm import DEFAULT_DT, LAYOUT_KINDS, ROUTING_RULES, Layout, SFMParams, Simulation, make_layout
from ..sfm.numerics import Numerics, given_numerics
from ..sfm.routing import routing_code
from ..sfm.paper_families import BARE_ROOM
from . import _checks
from . import _pedestrian_obs as _obs
from ._config import Crowd, PedestrianEpisode, PedestrianReward, Sensing, Steering, fold

__all__ = ["PedestrianEvacuationEnv", "parallel_env", "env", "ACTION_TYPES", "HEADING_MODES", "INFO_KEYS"]

ACTION_TYPES = ("continuous", "discrete")
HEADING_MODES = ("relative", "absolute")
#: The keys of every ``infos[agent]``, at reset and at every step (see the env's Rewards section).
INFO_KEYS = ("r_evac", "r_time", "r_overlap", "overlap", "stage", "t_evac")


def _real(name: str, value: Any, low: float, high: float, *, low_open: bool = True, high_open: bool = False) -> float:
    """A finite real number in ``(low, high]`` by default (:func:`evacgym._checks.real`)."""
    return _c.real(name, value, low, high, low_open=low_open, high_open=high_open)


_int = _c.integer
_choice = _c.choice


class PedestrianEvacuationEnv(ParallelEnv):
    r"""Every pedestrian of an SFM evacuation is an agent that sets its own desired velocity.

    ## Description

    ``N`` pedestrians start at random non-overlapping positions in the 20 m × 20 m room of one of
    the paper's layouts (no vestibule, 1-door or 2-doors vestibule) and must leave through the
    exit. The dynamics are the engine's Social Force Model: desire, social, body and sliding
    friction forces, velocity Verlet at the engine's step ``dt``. Each pedestrian's action sets
    its desired velocity ``v_d · s · ê`` for the next control interval of ``control_dt`` seconds;
    social and contact forces act as usual, so an action is a wish, not a velocity.

    With ``heading="relative"`` (default) the heading rotates the engine's routed direction
    ``ê_d`` (nearest point of the target door, re-evaluated at every engine step), so the action
    "heading 0, full speed" *is* the engine's pedestrian: :func:`evacgym.agents.sfm_policy` plays
    it and reproduces :func:`evacgym.sfm.simulate`'s evacuation times for the same seed exactly.
    With ``heading="absolute"`` the heading is an angle in the room's axes (0 = +x, towards the
    exit), held fixed for the interval.

    ## Action Space

    ``action_type="continuous"``: ``Box(-1, 1, (2,), float32)``; finite out-of-range values are
    clipped to the box; NaN or ``±inf``, a wrong shape or a non-numeric dtype (strings, booleans,
    complex, objects) raises ``ValueError``. Discrete actions must be integers in range.

    | Num | Action | -1 | +1 |
    | --- | --- | --- | --- |
    | 0 | heading: relative ``a·max_turn`` [rad] from ``ê_d``, or absolute ``a·π`` [rad] | ``-max_turn`` / ``-π`` | ``+max_turn`` / ``+π`` |
    | 1 | speed fraction ``s = (a + 1)/2`` of ``v_d`` | 0 (stand) | 1 (``v_d``) |

    ``action_type="discrete"``: ``Discrete(n_headings + 1)``: action ``k < n_headings`` walks at
    ``v_d`` with heading ``-max_turn + 2 max_turn k/(n_headings-1)`` (relative; ``n_headings`` must
    be odd so that the middle action ``n_headings // 2`` is exactly ``ê_d``) or ``2πk/n_headings``
    (absolute); action ``n_headings`` stands still (desired speed 0).

    Actions are read from the dict passed to :meth:`step`:

    * an action for an agent that already left (not in ``agents``) is **ignored** (PettingZoo
      convention; vectorised trainers pass full batches); an unknown agent name raises
      ``ValueError``;
    * a live agent missing from the dict follows its route at full speed (the engine's default).

    Evacuated pedestrians keep walking along the exit normal at ``v_d`` until the engine removes
    them (they still push the agents around them until then, as in the engine).

    ## Observation Space

    ``Box((6 + 5K + 3L,), float32)`` with ``K = k_neighbours`` (default 6) and ``L = n_walls``
    (default 4), ego-centric: every vector is relative to the agent and, with
    ``heading="relative"``, rotated into the *route frame* (``ê_d`` along +x); with
    ``heading="absolute"`` the room's axes are kept. ``r_s = sensing_radius`` (default 5 m).

    | Num | Observation | Min | Max |
    | --- | --- | --- | --- |
    | 0-1 | target point on the target door, relative, / 10 m | -4 | 4 |
    | 2-3 | own velocity / ``v_d`` | ``-v_max/v_d`` | ``v_max/v_d`` |
    | 4 | stage / number of stages (0 room, 0.5 vestibule for vestibule layouts) | 0 | 1 |
    | 5 | own overlap ``o_i`` (sum of ``R_ij - d_ij`` over contacts) / ``R`` | 0 | 8 |
    | 6+5q | neighbour ``q`` (nearest first, within ``r_s``) present: 1, absent: 0 | 0 | 1 |
    | 7+5q, 8+5q | its relative position / ``r_s`` | -1 | 1 |
    | 9+5q, 10+5q | its relative velocity ``v_j - v_i`` / ``v_d`` | ``-2v_max/v_d`` | ``2v_max/v_d`` |
    | 6+5K+3l | wall segment ``l`` (nearest first, within ``r_s``) present | 0 | 1 |
    | 7+5K+3l, 8+5K+3l | closest point of that segment, relative, / ``r_s`` | -1 | 1 |

    ``v_max`` is the engine's speed guard, ``max(10, 3 v_d)`` m/s by default. Absent neighbours
    and walls are zeros. The final observation of an agent already removed by the engine (more
    than 1.46 m past the exit) is all zeros. Observations are built by numba kernels over all
    agents at once (:mod:`evacgym.envs._pedestrian_obs`).

    ## Rewards

    Per agent and control interval, with ``τ_i`` the time it spent inside during the interval
    (``control_dt``, or up to its evacuation time):

    * ``r_evac = evac_bonus`` in the interval it crosses the exit line (default 1);
    * ``r_time = -time_penalty · τ_i`` (default 0.1 per second);
    * ``r_overlap = -overlap_penalty · o_i · τ_i``, ``o_i`` [m] at the end of the interval
      (default 1 per metre-second).

    ``infos[agent]`` holds the three terms (``r_evac``, ``r_time``, ``r_overlap``), ``overlap``
    [m], ``stage`` and ``t_evac`` [s], its evacuation time (0 until it left: evacuation times are
    > 0; not NaN, so that infos compare equal across identical runs, as PettingZoo's seed test
    checks). ``reward = r_evac + r_time + r_overlap``. Every info dict has these six keys
    (:data:`INFO_KEYS`), from :meth:`reset` on (where the three terms and ``t_evac`` are 0) to the
    last step, so that wrappers that fix their specs at reset (TorchRL's ``PettingZooWrapper``) see
    one key set.

    ## Starting State

    The engine's initial condition for ``seed``: positions uniformly random in the room without
    overlaps, velocities in a random direction with speed uniform in ``[0, v_d]``.
    ``reset(seed=s)`` gives exactly ``Simulation(layout, seed=s)``'s agents;
    ``reset()`` without a seed draws the engine seed from the env's generator. ``seed`` must be an
    integer in ``[0, 2**63 - 1]`` (a float, even ``3.0``, raises ``ValueError`` rather than being
    truncated); there are no reset ``options`` (unknown keys are ignored, with one warning).

    ## Episode End

    1. Termination (per agent): the agent's centre crosses the exit line; it is reported once
       with ``terminations[a] = True`` and then leaves ``agents``.
    2. Truncation (all remaining agents): ``max_cycles`` control intervals have passed (default
       3000, i.e. 300 s), or ``evac_fraction`` of the agents have left (default 1.0: everyone).

    The episode is over when ``agents`` is empty; a further :meth:`step` (with actions only for
    agents that left, or none) returns five empty dicts, as SuperSuit's ``black_death_v3`` expects
    (see docs/pedestrians.md for the SuperSuit + SB3 recipe). A numerical failure of the engine (a
    :class:`~evacgym.sfm.SimulationError`) propagates; the env must then be reset.

    ## Arguments

    ```python
    >>> import evacgym, pettingzoo
    >>> env = pettingzoo.make("parallel", "evacgym/Pedestrians-v0", n_agents=20, dt=2e-4)
    >>> obs, infos = env.reset(seed=0)
    >>> len(env.agents), env.observation_space("pedestrian_0").shape
    (20, (48,))

    ```

    | Parameter | Type | Default | Description |
    | --- | --- | --- | --- |
    | ``layout`` | str or Layout | ``"none"`` | a registered scene family (the paper's ``"none"``, ``"one-door"``, ``"two-door"``, …) or any :class:`~evacgym.sfm.Layout` |
    | ``d``, ``w`` | float | layout's | vestibule width and door width in agent diameters (``make_layout``) |
    | ``design`` | dict | None | the other parameters of a registered scene family (``layout`` names any family) |
    | ``control_dt`` | float | 0.1 | control interval [s], a multiple of ``dt`` |
    | ``action_type`` | str | ``"continuous"`` | ``"continuous"`` or ``"discrete"`` |
    | ``crowd`` | Crowd or dict | None | ``Crowd(v_d, n_agents, params=...)`` (``evacgym.envs``): the crowd (options below) |
    | ``steering`` | Steering or dict | None | ``Steering(routing, heading, max_turn, n_headings)``: how an action becomes a heading (options below) |
    | ``sensing`` | Sensing or dict | None | ``Sensing(k_neighbours, n_walls, sensing_radius)``: what an agent observes (options below) |
    | ``reward`` | PedestrianReward or dict | None | ``PedestrianReward(evac_bonus, time_penalty, overlap_penalty)`` (options below) |
    | ``episode`` | PedestrianEpisode or dict | None | ``PedestrianEpisode(max_cycles, evac_fraction)``: truncation (options below) |
    | ``numerics`` | Numerics or dict | None | the engine's numerical choices (``evacgym.sfm.Numerics`` or a dict of its fields: ``integrator``, ``skin``, ...); its ``dt`` is the step when given (a Numerics always gives one), and the option ``dt`` contradicting it is an error |
    | ``render_mode`` | str | None | ``"rgb_array"`` (numpy picture) or ``"human"`` (matplotlib window) |

    ``**options``: the flat keywords below, each folded into its group above (an unknown keyword
    raises ``TypeError``; one that contradicts the group object given raises ``ValueError``):

    | Option | Group | Type | Default | Description |
    | --- | --- | --- | --- | --- |
    | ``v_d`` | crowd | float | 6.0 | desired speed [m/s], in (0, 50] |
    | ``n_agents`` | crowd | int | 200 | pedestrians, in [1, 2000] |
    | ``params`` | crowd | SFMParams | paper's at ``v_d`` | full model parameters (overrides ``v_d``) |
    | ``routing`` | steering | str | the family's | the engine's routing rule (with ``"field"`` the desired direction follows the floor field; the observed target stays the stage's nearest door) |
    | ``heading`` | steering | str | ``"relative"`` | ``"relative"`` (to ``ê_d``, route-frame observations) or ``"absolute"`` |
    | ``max_turn`` | steering | float | π/2 | largest relative heading [rad], in (0, π] |
    | ``n_headings`` | steering | int | 7 | discrete headings (odd when relative) |
    | ``k_neighbours``, ``n_walls`` | sensing | int | 6, 4 | neighbours and wall segments observed |
    | ``sensing_radius`` | sensing | float | 5.0 | how far neighbours and walls are seen [m] |
    | ``evac_bonus``, ``time_penalty``, ``overlap_penalty`` | reward | float | 1, 0.1, 1 | reward weights (≥ 0) |
    | ``max_cycles`` | episode | int | 3000 | control intervals before truncation |
    | ``evac_fraction`` | episode | float | 1.0 | truncate once this fraction left, in (0, 1] |
    | ``dt`` | numerics | float | engine default | engine step [s]; by default the engine's, shrunk if needed so that ``control_dt`` is a whole number of steps |

    ## Version History

    * v0: initial version.
    """

    metadata = {
        "name": "evacgym_pedestrians_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 10,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        layout: str | Layout = BARE_ROOM.name,
        d: float | None = None,
        w: float | None = None,
        *,
        control_dt: float = 0.1,
        action_type: str = "continuous",
        crowd: "Crowd | dict | None" = None,
        steering: "Steering | dict | None" = None,
        sensing: "Sensing | dict | None" = None,
        reward: "PedestrianReward | dict | None" = None,
        episode: "PedestrianEpisode | dict | None" = None,
        numerics: "Numerics | dict | None" = None,
        design: dict | None = None,
        render_mode: str | None = None,
        **options: Any,
    ) -> None:
        dt = options.pop("dt", None)
        groups = fold("PedestrianEvacuationEnv", options, {
            "crowd": (crowd, Crowd, ("v_d", "n_agents", "params")),
            "steering": (steering, Steering, ("routing", "heading", "max_turn", "n_headings")),
            "sensing": (sensing, Sensing, ("k_neighbours", "n_walls", "sensing_radius")),
            "reward": (reward, PedestrianReward, ("evac_bonus", "time_penalty", "overlap_penalty")),
            "episode": (episode, PedestrianEpisode, ("max_cycles", "evac_fraction")),
        }, extra=("dt",))
        #: the grouped settings (``crowd=``, ``steering=``, ``sensing=``, ``reward=``, ``episode=``), options folded in
        self.crowd, self.steering, self.sensing = groups["crowd"], groups["steering"], groups["sensing"]
        self.reward_settings, self.episode = groups["reward"], groups["episode"]
        if self.crowd.sfm_params is not None:
            raise ValueError("crowd.sfm_params applies to DoorControl and Design; Pedestrians-v0 takes crowd.params "
                             "(an SFMParams)")
        v_d, n_agents, params = self.crowd.v_d, self.crowd.n_agents, self.crowd.params
        routing, heading = self.steering.routing, self.steering.heading
        max_turn, n_headings = self.steering.max_turn, self.steering.n_headings
        k_neighbours, n_walls, sensing_radius = self.sensing.k_neighbours, self.sensing.n_walls, self.sensing.sensing_radius
        evac_bonus, time_penalty = self.reward_settings.evac_bonus, self.reward_settings.time_penalty
        overlap_penalty = self.reward_settings.overlap_penalty
        max_cycles, evac_fraction = self.episode.max_cycles, self.episode.evac_fraction

        if isinstance(layout, Layout):  # any engine geometry
            if design:
                raise ValueError("design applies to a scene family by name, not to a Layout")
            self.layout = layout
        else:
            from ..sfm.families import family_names

            self.layout = make_layout(_choice("layout", layout, family_names()), d, w, **dict(design or {}))
        self.layout_kind = self.layout.name
        if params is None:
            params = SFMParams.paper(v_d=_real("v_d", v_d, 0.0, 50.0))
        elif not isinstance(params, SFMParams):
            raise ValueError(f"params must be an SFMParams, got {type(params).__name__}")
        self.params = params
        self.v_d = params.v_d
        self.n_agents = _int("n_agents", n_agents, 1, 2000)
        # the numerical choices: numerics= and dt=, one Numerics; its step is the env's default
        # (below) unless dt= or numerics (a Numerics, or a dict naming "dt") sets it
        num = given_numerics(numerics, "PedestrianEvacuationEnv", dt=dt)
        dt_given = dt is not None or isinstance(numerics, Numerics) or (isinstance(numerics, dict) and "dt" in numerics)
        self.dt = num.dt if dt_given else None
        self.control_dt = _real("control_dt", control_dt, 0.0, 60.0)
        self.max_cycles = _int("max_cycles", max_cycles, 1, 10**9)
        self.evac_fraction = _real("evac_fraction", evac_fraction, 0.0, 1.0)
        self.action_type = _choice("action_type", action_type, ACTION_TYPES)
        self.heading = _choice("heading", heading, HEADING_MODES)
        self.max_turn = _real("max_turn", max_turn, 0.0, math.pi)
        self.n_headings = _int("n_headings", n_headings, 1, 360)
        if self.action_type == "discrete" and self.heading == "relative" and self.n_headings % 2 == 0:
            raise ValueError(f"n_headings must be odd with heading='relative' (so that one action is ê_d), got {n_headings}")
        self.k_neighbours = _int("k_neighbours", k_neighbours, 0, 64)
        self.n_walls = _int("n_walls", n_walls, 0, 64)
        self.sensing_radius = _real("sensing_radius", sensing_radius, 0.0, 100.0)
        self.evac_bonus = _real("evac_bonus", evac_bonus, 0.0, 1e6, low_open=False)
        self.time_penalty = _real("time_penalty", time_penalty, 0.0, 1e6, low_open=False)
        self.overlap_penalty = _real("overlap_penalty", overlap_penalty, 0.0, 1e6, low_open=False)
        if routing is None:  # the scene family's rule (the paper's: "nearest")
            from ..sfm.families import routing_of

            routing = routing_of(self.layout)
        self.routing = _choice("routing", routing, ROUTING_RULES)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.render_mode = render_mode

        # Engine step and substeps per control interval.
        if self.dt is None:  # the engine's default step, shrunk if needed to divide control_dt
            default_dt = DEFAULT_DT
            k = max(1, math.ceil(self.control_dt / default_dt - 1e-9))
            self.dt = self.control_dt / k if abs(k * default_dt - self.control_dt) > 1e-9 * self.control_dt else default_dt
        k = round(self.control_dt / self.dt)
        if k < 1 or abs(k * self.dt - self.control_dt) > 1e-9 * self.control_dt:
            raise ValueError(f"control_dt ({control_dt} s) must be a positive multiple of dt ({self.dt} s)")
        self.substeps = int(k)
        self.numerics = num.replace(dt=self.dt)

        self.possible_agents = [f"pedestrian_{i}" for i in range(self.n_agents)]
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self._n_target = max(1, math.ceil(self.evac_fraction * self.n_agents - 1e-9))
        self._n_flow = max(1, math.ceil(0.9 * self.n_agents - 1e-9))  # the paper's J: 90 % out

        self.v_bound = float(params.speed_limit / params.v_d)
        self.target_bound = 4.0
        self.overlap_bound = 8.0
        low, high = _obs.obs_bounds(self.k_neighbours, self.n_walls, self.v_bound, self.target_bound, self.overlap_bound)
        self.obs_dim = len(low)
        self.obs_slices = _obs.obs_layout(self.k_neighbours, self.n_walls)
        self.observation_spaces = {a: spaces.Box(low, high, dtype=np.float32) for a in self.possible_agents}
        if self.action_type == "continuous":
            self.action_spaces = {a: spaces.Box(-1.0, 1.0, (2,), dtype=np.float32) for a in self.possible_agents}
        else:
            self.action_spaces = {a: spaces.Discrete(self.n_headings + 1) for a in self.possible_agents}
            if self.heading == "relative":
                h = np.linspace(-self.max_turn, self.max_turn, self.n_headings) if self.n_headings > 1 else np.zeros(1)
                h[self.n_headings // 2] = 0.0
            else:
                h = 2.0 * np.pi * np.arange(self.n_headings) / self.n_headings
            self.discrete_headings = np.append(h, 0.0)
            self.discrete_speeds = np.append(np.ones(self.n_headings), 0.0)
        bx0, bx1, by0, by1 = self.layout.bounds()
        self._state_bounds = (bx0 - 5.0, bx1 + 5.0, by0 - 5.0, by1 + 5.0)
        slo = np.tile(np.array([self._state_bounds[0], self._state_bounds[2], -params.speed_limit, -params.speed_limit, 0.0],
                               dtype=np.float32), self.n_agents)
        shi = np.tile(np.array([self._state_bounds[1], self._state_bounds[3], params.speed_limit, params.speed_limit, 1.0],
                               dtype=np.float32), self.n_agents)
        self.state_space = spaces.Box(slo, shi, dtype=np.float32)

        _, nrm, stg, _ = self.layout.door_arrays()
        self._door_nrm, self._door_stage = nrm, stg
        self._rule = routing_code(self.routing)
        self._np_random, _ = seeding.np_random(None)
        self.sim: Simulation | None = None
        self.agents: list[str] = []
        self._fig = None

    # ------------------------------------------------------------------ PettingZoo API
    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        return self.action_spaces[agent]

    def reset(self, seed: int | None = None, options: dict | None = None):
        """Start a new evacuation.

        Args:
            seed: the engine's seed of the initial condition, an integer in ``[0, 2**63 - 1]``
                (``None`` draws one from the env's generator). A float (even ``3.0``), a bool or a
                negative number raises ``ValueError``.
            options: no reset options exist. As in Gymnasium and PettingZoo, unknown keys are
                ignored (with one ``UserWarning`` per env); a non-dict raises ``ValueError``.
        """
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed <= MAX_SEED:
                raise ValueError(f"seed must be None or an integer in [0, 2**63 - 1], got {seed!r}")
            self._np_random, _ = seeding.np_random(int(seed))
            sim_seed = int(seed)
        else:
            sim_seed = int(self._np_random.integers(2**31 - 1))
        if options is not None:
            if not isinstance(options, dict):
                raise ValueError(f"options must be None or a dict, got {type(options).__name__}")
            if options and not getattr(self, "_warned_options", False):
                self._warned_options = True
                warnings.warn(f"Pedestrians-v0 takes no reset options; ignoring {sorted(map(str, options))}",
                              UserWarning, stacklevel=2)
        self.seed_used = sim_seed
        self.sim = self._make_sim(sim_seed, n_agents=self.n_agents)
        n = self.n_agents
        self._alive = np.ones(n, dtype=np.bool_)
        self._heading = np.zeros(n)
        self._speed = np.ones(n)
        self._absolute = np.zeros(n, dtype=np.bool_)
        self.num_cycles = 0
        self._overlap_samples: list[float] = []
        self.agents = self.possible_agents[:]
        obs_mat, over = self._observe()
        self._record_overlap(over)
        obs = {a: obs_mat[i] for i, a in enumerate(self.agents)}
        stage = self._stage_by_id()
        infos = {a: {"r_evac": 0.0, "r_time": 0.0, "r_overlap": 0.0, "overlap": float(over[i]), "stage": int(stage[i]),
                     "t_evac": 0.0} for i, a in enumerate(self.agents)}
        if self.render_mode == "human":
            self.render()
        return obs, infos

    def step(self, actions: dict):
        if self.sim is None:
            raise RuntimeError("call reset() before step()")
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict agent -> action, got {type(actions).__name__}")
        if not self.agents:
            # PettingZoo convention: actions of agents that left are ignored, so a step of a finished
            # episode with no live agent is a no-op with empty dicts (SuperSuit's black_death_v3 does
            # this step to detect the end of the episode). Any other action is an error.
            for name in actions:
                if name not in self._index:
                    raise ValueError(f"unknown agent {name!r}: agents are 'pedestrian_0' .. "
                                     f"'pedestrian_{self.n_agents - 1}'")
            return {}, {}, {}, {}, {}
        sim = self.sim
        self._apply_actions(actions)
        t0 = sim.time
        sim.step(self.substeps)
        self.num_cycles += 1
        t1 = sim.time

        live = np.flatnonzero(self._alive)
        t_ev = sim.t_evac[live]
        left = np.isfinite(t_ev)
        tau = np.where(left, np.clip(t_ev - t0, 0.0, t1 - t0), t1 - t0)
        obs_full, over_full = self._observe()
        over = over_full[live]
        r_evac = np.where(left, self.evac_bonus, 0.0)
        r_time = -self.time_penalty * tau
        r_over = -self.overlap_penalty * over * tau
        reward = r_evac + r_time + r_over
        stage = self._stage_by_id()[live]
        if sim.n_evacuated < self._n_flow:
            self._record_overlap(over_full)

        truncate = self.num_cycles >= self.max_cycles or sim.n_evacuated >= self._n_target
        names = [self.possible_agents[i] for i in live]
        obs, rewards, terms, truncs, infos = {}, {}, {}, {}, {}
        for k, a in enumerate(names):
            obs[a] = obs_full[live[k]]
            rewards[a] = float(reward[k])
            terms[a] = bool(left[k])
            truncs[a] = bool(truncate and not left[k])
            infos[a] = {"r_evac": float(r_evac[k]), "r_time": float(r_time[k]), "r_overlap": float(r_over[k]),
                        "overlap": float(over[k]), "stage": int(stage[k]),
                        "t_evac": float(t_ev[k]) if left[k] else 0.0}
        if truncate:
            self._alive[:] = False
        else:
            self._alive[live[left]] = False
        self.agents = [a for a in names if not (terms[a] or truncs[a])]
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terms, truncs, infos

    def state(self) -> np.ndarray:
        """Global state ``(5 N,)``: per agent id ``x, y`` [m], ``vx, vy`` [m/s], inside (1/0);
        zeros for agents the engine has removed."""
        if self.sim is None:
            raise RuntimeError("call reset() before state()")
        a = self.sim.active()
        st = np.zeros((self.n_agents, 5), dtype=np.float32)
        b = self._state_bounds
        st[a["id"], 0] = np.clip(a["x"], b[0], b[1])
        st[a["id"], 1] = np.clip(a["y"], b[2], b[3])
        vmax = self.params.speed_limit
        st[a["id"], 2] = np.clip(a["vx"], -vmax, vmax)
        st[a["id"], 3] = np.clip(a["vy"], -vmax, vmax)
        st[a["id"], 4] = (a["stage"] < self.layout.n_stages).astype(np.float32)
        return st.reshape(-1)

    def render(self) -> np.ndarray | None:
        """The current scene: an ``(H, W, 3)`` uint8 picture (``"rgb_array"``), a matplotlib window
        (``"human"``), or ``None`` with a warning (no ``render_mode``). Raises ``RuntimeError``
        before the first :meth:`reset`."""
        if self.sim is None:
            raise RuntimeError("call reset() before render(): there is no scene yet")
        if self.render_mode is None:
            import gymnasium

            gymnasium.logger.warn("You are calling render without specifying a render_mode (rgb_array or human).")
            return None
        img = self._picture()
        if self.render_mode == "rgb_array":
            return img
        try:
            import matplotlib.pyplot as plt
        except ImportError as exc:  # pragma: no cover
            from gymnasium.error import DependencyNotInstalled

            raise DependencyNotInstalled('render_mode="human" needs matplotlib: pip install "evacgym[plot]"') from exc
        if self._fig is None:
            self._fig, ax = plt.subplots(figsize=(6, 6 * img.shape[0] / img.shape[1]))
            ax.set_axis_off()
            self._im = ax.imshow(img)
            self._fig.tight_layout()
        else:
            self._im.set_data(img)
        self._fig.canvas.draw_idle()
        if "agg" not in plt.get_backend().lower():
            plt.pause(1.0 / self.metadata["render_fps"])
        return None

    def close(self) -> None:
        if self._fig is not None:
            import matplotlib.pyplot as plt

            plt.close(self._fig)
            self._fig = None

    # ----------------------------------------------------------------- measurements
    def episode_stats(self) -> dict:
        """The engine's measurements of the episode so far: ``flow`` J = n/t_n with n = 90 % of the
        agents (``None`` until that many left), ``mean_overlap`` (mean over control intervals,
        while fewer than 90 % had left, of the mean ``o_i`` [m] over agents still inside),
        ``evacuated``, ``time`` [s]."""
        sim = self.sim
        if sim is None:
            raise RuntimeError("call reset() before episode_stats()")
        t = np.sort(sim.t_evac[np.isfinite(sim.t_evac)])
        flow = float(self._n_flow / t[self._n_flow - 1]) if len(t) >= self._n_flow else None
        return {
            "flow": flow,
            "mean_overlap": float(np.mean(self._overlap_samples)) if self._overlap_samples else None,
            "evacuated": int(sim.n_evacuated),
            "time": float(sim.time),
            "seed": self.seed_used,
        }

    # ------------------------------------------------------------------- internals
    def _make_sim(self, seed: int, *, n_agents: int) -> Simulation:
        return Simulation(self.layout, self.params, seed=seed, n_agents=n_agents, routing=self.routing,
                          numerics=self.numerics)

    def _stage_by_id(self) -> np.ndarray:
        st = np.full(self.n_agents, self.layout.n_stages, dtype=np.int64)
        a = self.sim.active()
        st[a["id"]] = a["stage"]
        return st

    def _record_overlap(self, over_by_id: np.ndarray) -> None:
        inside = self._stage_by_id() < self.layout.n_stages
        if inside.any():
            self._overlap_samples.append(float(over_by_id[inside].mean()))

    def _observe(self) -> tuple[np.ndarray, np.ndarray]:
        """Observations ``(N, obs_dim)`` float32 and overlaps ``(N,)`` [m] by agent id
        (zeros for agents the engine removed)."""
        sim = self.sim
        a = sim.active()
        n = len(a["id"])
        over_slot = sim.overlaps()
        route = np.empty((n, 4))
        _obs.route_targets(a["x"], a["y"], a["stage"], sim.door_segments, self._door_nrm, self._door_stage,
                           self.layout.n_stages, self.params.radius, self._rule, route)
        out = np.empty((n, self.obs_dim), dtype=np.float32)
        agents = _obs.ObsAgents(a["x"], a["y"], a["vx"], a["vy"], a["stage"], over_slot)
        sizes = _obs.ObsSizes(int(self.layout.n_stages), self.k_neighbours, self.n_walls,
                              1 if self.heading == "relative" else 0)
        scales = _obs.ObsScales(float(self.sensing_radius), float(self.v_d), float(self.params.radius),
                                float(self.v_bound), float(self.target_bound), float(self.overlap_bound))
        _obs.build_observations(agents, route, sim.walls, sizes, scales, out)
        obs = np.zeros((self.n_agents, self.obs_dim), dtype=np.float32)
        obs[a["id"]] = out
        over = np.zeros(self.n_agents)
        over[a["id"]] = over_slot
        return obs, over

    def _apply_actions(self, actions: dict) -> None:
        """Map the actions of live agents to per-id desire arrays; call the engine only if they changed."""
        n = self.n_agents
        ids, acts = [], []
        for name, act in actions.items():
            i = self._index.get(name)
            if i is None:
                raise ValueError(f"unknown agent {name!r}: agents are 'pedestrian_0' .. 'pedestrian_{n - 1}'")
            if self._alive[i]:  # actions of agents that already left are ignored
                ids.append(i)
                acts.append(act)
        heading = np.zeros(n)
        speed = np.ones(n)
        absolute = np.zeros(n, dtype=np.bool_)
        if ids:
            idx = np.asarray(ids, dtype=np.int64)
            if self.action_type == "continuous":
                for name_, act in zip((self.possible_agents[i] for i in ids), acts):
                    a = np.asarray(act) if not isinstance(act, np.ndarray) else act
                    if a.dtype.kind not in "iuf" or a.shape != (2,):
                        raise ValueError(f"action of {name_} must be an array of shape (2,) of numbers in [-1, 1], "
                                         f"got {_checks.show(act)}")
                arr = np.asarray(acts, dtype=np.float64)
                if arr.shape != (len(ids), 2):
                    raise ValueError(f"continuous actions must have shape (2,), got {arr.shape[1:]}")
                if not np.isfinite(arr).all():
                    bad = self.possible_agents[ids[int(np.flatnonzero(~np.isfinite(arr).all(axis=1))[0])]]
                    raise ValueError(f"action of {bad} is not finite: actions must be in [-1, 1]")
                arr = np.clip(arr, -1.0, 1.0)
                scale = self.max_turn if self.heading == "relative" else math.pi
                heading[idx] = arr[:, 0] * scale
                speed[idx] = 0.5 * (arr[:, 1] + 1.0)
            else:
                for name_, act in zip((self.possible_agents[i] for i in ids), acts):
                    if isinstance(act, (bool, np.bool_)) or not isinstance(act, (int, np.integer, np.ndarray)) \
                            or (isinstance(act, np.ndarray) and (act.shape != () or act.dtype.kind not in "iu")) \
                            or not 0 <= int(act) <= self.n_headings:
                        raise ValueError(f"discrete action of {name_} must be an integer in [0, {self.n_headings}], got {_checks.show(act)}")
                arr = np.asarray([int(a) for a in acts], dtype=np.int64)
                heading[idx] = self.discrete_headings[arr]
                speed[idx] = self.discrete_speeds[arr]
            if self.heading == "absolute":
                absolute[idx] = True
        if (np.array_equal(heading, self._heading) and np.array_equal(speed, self._speed)
                and np.array_equal(absolute, self._absolute)):
            return  # unchanged: leave the engine alone (keeps sfm_policy bit-identical to simulate())
        self._heading, self._speed, self._absolute = heading, speed, absolute
        self.sim.set_desire(heading=heading, speed_factor=speed, absolute=absolute)

    def _picture(self) -> np.ndarray:
        sim = self.sim
        a = sim.active()
        inside = a["stage"] < self.layout.n_stages
        over = sim.overlaps()
        level = np.clip(over / (0.5 * self.params.radius), 0.0, 1.0)
        col = np.empty((len(level), 3), dtype=np.uint8)
        col[:, 0] = (40 + 215 * level).astype(np.uint8)
        col[:, 1] = (90 * (1 - level)).astype(np.uint8)
        col[:, 2] = (220 * (1 - level)).astype(np.uint8)
        col[~inside] = (160, 160, 160)
        b = self.layout.bounds()
        bounds = (b[0] - 0.5, b[1] + 2.0, b[2] - 0.5, b[3] + 0.5)
        return _obs.rasterise(sim.walls, sim.door_segments, a["x"], a["y"], col, bounds, 20.0, self.params.radius)


def parallel_env(**kwargs) -> PedestrianEvacuationEnv:
    """The ``ParallelEnv`` (entry point of ``evacgym/Pedestrians-v0``); see :class:`PedestrianEvacuationEnv`."""
    return PedestrianEvacuationEnv(**kwargs)


def env(**kwargs):
    """The AEC form: ``parallel_to_aec(parallel_env(**kwargs))``."""
    return parallel_to_aec(parallel_env(**kwargs))
