"""A test scene family in one file: the paper's bare room with a round pillar in front of the exit.

Registering it (``register_family(PILLAR)``) is all it takes for it to run in ``simulate``, sweeps,
the design env and ``compare``: nothing else in the project names it.
"""

from __future__ import annotations

import math

from evacgym.sfm import Param, Region, SceneFamily, Segment, no_vestibule
from evacgym.sfm.layouts import ROOM_SIZE

#: Segments of the pillar's polygon (a regular polygon circumscribing the circle).
SIDES = 12


def pillar_room(distance: float, offset: float, radius: float):
    """The bare room (exit 4 diameters wide at ``x = 20``) with a pillar of ``radius`` [m] whose centre
    is ``distance`` [m] in front of the exit wall and ``offset`` [m] from the exit's axis. Agents
    start behind the pillar (``x < 20 − distance − radius``)."""
    if distance - radius < 0.5:
        raise ValueError(f"distance - radius must be >= 0.5 m (a gap an agent fits through), got {distance - radius:g}")
    base = no_vestibule(4.0)
    cx, cy = ROOM_SIZE - distance, ROOM_SIZE / 2 + offset
    rc = radius / math.cos(math.pi / SIDES)
    pts = [(cx + rc * math.cos(2 * math.pi * (k + 0.5) / SIDES), cy + rc * math.sin(2 * math.pi * (k + 0.5) / SIDES))
           for k in range(SIDES)]
    pillar = tuple(Segment(*pts[k], *pts[(k + 1) % SIDES]) for k in range(SIDES))
    spawn = Region(0.0, cx - rc - 0.05, 0.0, ROOM_SIZE)
    return type(base)(name="pillar", walls=base.walls + pillar, doors=base.doors, spawn=spawn,
                      regions={"room": Region(0.0, ROOM_SIZE, 0.0, ROOM_SIZE)}, blocking_sites=base.blocking_sites,
                      w=4.0, exit_width=base.exit_width)


PILLAR = SceneFamily(
    name="pillar-test",
    params=(Param("distance", "m", 1.5, 4.0, 2.5, doc="pillar centre to the exit wall"),
            Param("offset", "m", -2.0, 2.0, 0.0, doc="pillar centre from the exit's axis"),
            Param("radius", "m", 0.2, 0.8, 0.5, doc="pillar radius")),
    builder=pillar_room,
    description="the bare room with a round pillar in front of the exit",
    blocking_kinds=("exit",),
    reference=("none", {"w": 4.0}),
)
