"""evacgym.sfm — the Social Force Model engine of Sticco, Frank & Dorso (closed vestibules).

Modules, one concern each: ``params`` (model constants), ``geometry`` (walls, doors, regions),
``layouts`` (the paper's three scenes), ``neighbours`` (cell lists), ``forces`` (Eqs. 2–4),
``routing`` (desired direction), ``integrate`` (velocity Verlet loop), ``measure`` (flow,
density, overlap, blocking clusters), ``initial`` (initial conditions), ``simulate`` (drivers).
The engine knows nothing of Gymnasium.
"""

from .errors import SimulationError
from .geometry import BlockingSite, Door, Layout, Region, Segment
from .layouts import EXIT_WIDTH, LAYOUT_KINDS, ROOM_SIZE, make_layout, no_vestibule, one_door_vestibule, two_door_vestibule
from .params import DIAMETER, RADIUS, SFMParams
from .routing import ROUTING_RULES
from .simulate import (ACCURATE_FAST, DEFAULT_DT, DEFAULT_INTEGRATOR, MEASUREMENTS, PAPER_DT, EvacuationResult,
                       Scenario, Simulation, Trajectory, simulate)

__all__ = [
    "SFMParams", "DIAMETER", "RADIUS", "Segment", "Door", "Region", "BlockingSite", "Layout",
    "no_vestibule", "one_door_vestibule", "two_door_vestibule", "make_layout", "LAYOUT_KINDS",
    "ROOM_SIZE", "EXIT_WIDTH", "ROUTING_RULES", "Scenario", "Simulation", "EvacuationResult",
    "Trajectory", "simulate", "MEASUREMENTS", "SimulationError", "ACCURATE_FAST", "DEFAULT_DT",
    "DEFAULT_INTEGRATOR", "PAPER_DT",
]
