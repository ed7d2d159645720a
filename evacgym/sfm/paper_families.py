"""The paper's three scene families (SPEC §1): the bare room, the 1-door and the 2-doors vestibule.

Their builders are in :mod:`evacgym.sfm.layouts`; this module states their schemas: ``d`` (vestibule
width) and ``w`` (total vestibule door width, or the exit width of the bare room) in agent diameters,
the paper's design box ``d ∈ [2, 5]``, ``w ∈ [2, 14]`` on its integer lattice, and its optima at
``v_d = 6`` m/s, N = 200: ``(4, 6)`` with one door and ``(4, 8)`` with two.
"""

from __future__ import annotations

from .families import Param, SceneFamily, register_family
from .layouts import EXIT_WIDTH, ROOM_SIZE, no_vestibule, one_door_vestibule, two_door_vestibule
from .params import DIAMETER

__all__ = ["BARE_ROOM", "ONE_DOOR", "TWO_DOOR", "PAPER_FAMILIES"]

_UNIT = "agent diameters"
_D_MAX = 2 * ROOM_SIZE / DIAMETER
_W_MAX = ROOM_SIZE / DIAMETER


def _d(optimum: float) -> Param:
    return Param("d", _UNIT, 2.0, 5.0, 4.0, limits=(0.0, _D_MAX), step=1.0, paper_optimum=optimum,
                 doc="vestibule width (corridor depth)")


BARE_ROOM = SceneFamily(
    name="none",
    params=(Param("w", _UNIT, 2.0, 14.0, 4.0, limits=(0.0, _W_MAX), step=1.0,
                  doc="exit door width"),),
    builder=lambda w: no_vestibule(w),
    description="the 20 m × 20 m room with its exit and no vestibule",
    blocking_kinds=("exit",),
)

ONE_DOOR = SceneFamily(
    name="one-door",
    params=(_d(4.0), Param("w", _UNIT, 2.0, 14.0, 6.0, limits=(0.0, _W_MAX), step=1.0, paper_optimum=6.0,
                           doc="vestibule door width, centred in front of the exit")),
    builder=lambda d, w: one_door_vestibule(d, w),
    description="a closed vestibule with one door of width w in front of the exit (Fig. 1)",
    blocking_kinds=("exit", "vestibule_door"),
    density_region="inner_vestibule",
    sliding_doors=("vestibule",),
    reference=("none", {"w": 4.0}),
    paper_optimum={"d": 4.0, "w": 6.0},
)

TWO_DOOR = SceneFamily(
    name="two-door",
    params=(_d(4.0), Param("w", _UNIT, 2.0, 14.0, 8.0, limits=(0.0, (ROOM_SIZE - EXIT_WIDTH) / DIAMETER), step=1.0,
                           paper_optimum=8.0, doc="total width of the two doors beside the middle panel")),
    builder=lambda d, w: two_door_vestibule(d, w),
    description="a closed vestibule with two doors of w/2 beside a panel in front of the exit (Fig. 2)",
    blocking_kinds=("exit", "vestibule_door", "inside_vestibule"),
    density_region="inner_vestibule",
    sliding_doors=("vestibule_lower", "vestibule_upper"),
    reference=("none", {"w": 4.0}),
    paper_optimum={"d": 4.0, "w": 8.0},
)

#: The paper's families, in the order the paper presents them.
PAPER_FAMILIES = (BARE_ROOM, ONE_DOOR, TWO_DOOR)

for _f in PAPER_FAMILIES:
    register_family(_f)
