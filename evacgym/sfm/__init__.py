"""evacgym.sfm — the Social Force Model engine of Sticco, Frank & Dorso (closed vestibules).

Modules, one concern each: ``params`` (model constants), ``state`` (the typed containers the
kernels take), ``geometry`` (walls, doors, regions), ``families`` (scene families: parameter schemas and the
registry), ``layouts`` and ``paper_families`` (the paper's three scenes),
``neighbours`` and ``verlet_list`` (cell and neighbour lists), ``forces`` (Eqs. 2–4, one function
per term), ``routing`` (desired direction), ``crossing`` (door crossings, removal), ``integrate``
(the integrators and the step loop), ``measure`` (flow, density, overlap, blocking clusters),
``initial`` (initial conditions), ``readings`` (named readings of the paper's unstated choices),
``numerics`` (the numerical choices: integrator, step, lists, threads), ``simulate`` (the stepped
simulation and ``simulate()``), ``batch`` (many scenes per call).
The engine knows nothing of Gymnasium.
"""

from .._kernel_cache import sync as _sync_kernel_cache

_sync_kernel_cache()  # before any kernel is loaded: a cache compiled from other sources is removed

from .errors import SimulationError
from .geometry import BlockingSite, Door, Layout, Region, Segment
from .families import Param, SceneFamily, family_names, get_family, register_family
from .layouts import EXIT_WIDTH, LAYOUT_KINDS, ROOM_SIZE, make_layout, no_vestibule, one_door_vestibule, two_door_vestibule
from .numerics import Numerics
from .params import DIAMETER, RADIUS, SFMParams
from .readings import PAPER_READING, READINGS, Reading, get_reading
from .routing import ROUTING_RULES
from .simulate import (ACCURATE_FAST, DEFAULT_DT, DEFAULT_INTEGRATOR, MEASUREMENTS, PAPER_DT, EvacuationResult,
                       Scenario, Simulation, Trajectory, simulate, simulate_options)

__all__ = [
    "SFMParams", "DIAMETER", "RADIUS", "Segment", "Door", "Region", "BlockingSite", "Layout",
    "no_vestibule", "one_door_vestibule", "two_door_vestibule", "make_layout", "LAYOUT_KINDS",
    "ROOM_SIZE", "EXIT_WIDTH", "ROUTING_RULES", "Scenario", "Simulation", "EvacuationResult",
    "Trajectory", "simulate", "MEASUREMENTS", "SimulationError", "ACCURATE_FAST", "DEFAULT_DT",
    "DEFAULT_INTEGRATOR", "PAPER_DT", "READINGS", "PAPER_READING", "Reading", "get_reading", "Batch", "simulate_many",
    "Param", "SceneFamily", "register_family", "get_family", "family_names", "Numerics", "simulate_options",
]

from .batch import Batch, simulate_many  # noqa: E402  (after simulate, which it builds on)
