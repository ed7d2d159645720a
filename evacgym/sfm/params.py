"""Model parameters of the Social Force Model (paper Sec. 2.1, SPEC §3).

All quantities are SI: metres, seconds, kilograms, newtons.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace

from .._checks import is_real, plain_real, real

__all__ = ["SFMParams", "DIAMETER", "RADIUS"]

#: Agent diameter (shoulder width) in metres; ``d`` and ``w`` are given in these units.
DIAMETER: float = 0.46
#: Agent radius in metres.
RADIUS: float = DIAMETER / 2


#: Lower bound of ``social_cutoff`` [m] (open): the multiple-time-stepping switch (``far_gap``,
#: :class:`~evacgym.sfm.simulate.Simulation`) needs its 0.1 m band below the cutoff, and a cutoff
#: near 0 drops the social force ``A`` [N] of touching agents (2000 N, twice the desire force).
SOCIAL_CUTOFF_MIN: float = 0.1


def _check(name: str, value: float, low: float, high: float = math.inf, *, low_open: bool = True) -> None:
    """Raise ``ValueError`` naming ``name`` unless ``value`` is a finite real number in the range
    (:func:`evacgym._checks.real`; an infinite ``high`` is an open end)."""
    real(name, value, low, high, low_open=low_open, high_open=math.isinf(high), fmt="")


@dataclass(frozen=True, kw_only=True)
class SFMParams:
    """Parameters of the Social Force Model, SI units.

    Attributes:
        A: social-force intensity ``A`` [N].
        B: social-force fall-off length ``B`` [m].
        kappa_t: agent–agent sliding friction ``κ_t`` [kg/(m s)].
        k_n: body (normal contact) stiffness ``k_n`` [N/m].
        kappa_w: agent–wall sliding friction ``κ_w`` [kg/(m s)] of the room walls (wall group
            ``"room"``: the outer shell); ``None`` means ``kappa_t``.
        kappa_w_exit: ``κ_w`` of the exit-door wall (group ``"exit"``) [kg/(m s)]; ``None`` means
            ``kappa_w``'s effective value (one κ_w for every wall, the default).
        kappa_w_panel: ``κ_w`` of the vestibule panels (group ``"panel"``: the inner wall with the
            vestibule door(s), and walls added later by door control) [kg/(m s)]; ``None`` means
            ``kappa_w``'s effective value.
        wall_ends: ``True`` (default): a segment's end points (the door jambs) act on agents as
            point obstacles; ``False``: only a segment's interior acts (an agent whose centre
            projects outside the segment feels nothing from it).
        coulomb_mu: ``None`` (default, off) or a Coulomb coefficient ``μ >= 0`` capping the sliding
            friction of every contact (agents and walls) at ``|f_t| <= μ |f_n|``, ``f_n`` the
            contact's normal force (social + body). Velocity Verlet only (see ``docs/fidelity.md``).
        initial_sigma: standard deviation of each velocity component for
            ``initial_speed="gaussian"`` (null mean) [m/s].
        tau: relaxation (reaction) time ``τ`` [s].
        mass: agent mass ``m`` [kg].
        radius: agent radius ``R`` [m].
        v_d: desired speed ``v_d`` [m/s].
        social_cutoff: the social force is dropped when the surface gap ``r − R_ij`` exceeds this [m],
            in ``(0.1, 20]`` (:data:`SOCIAL_CUTOFF_MIN`). At 1 m the neglected force is 7.5e-3 N (8e-6
            of the desire force at v_d = 6).
        max_speed: a speed above this raises :class:`~evacgym.sfm.errors.SimulationError` [m/s];
            ``None`` means ``max(10, 3 v_d)``.
        max_overlap: an overlap ``R_ij − r_ij`` of one pair above this raises
            :class:`~evacgym.sfm.errors.SimulationError` [m]; ``None`` means ``1.5 radius`` (a centre
            inside the inner half of the other body: bodies passing through each other). Crowd
            pressure alone stays below it: the largest pair overlaps seen (``evacgym stress``, peaks over
            3 s) are 0.20 m in the paper's scene at ``v_d = 6``, 0.25 m at ``v_d = 10``, and 0.23 m in
            a 1 000-agent scene at ``v_d = 6``.
    """

    A: float = 2000.0
    B: float = 0.08
    kappa_t: float = 3.05e5
    k_n: float = 3600.0
    kappa_w: float | None = None
    kappa_w_exit: float | None = None
    kappa_w_panel: float | None = None
    wall_ends: bool = True
    coulomb_mu: float | None = None
    initial_sigma: float = 1.0
    tau: float = 0.5
    mass: float = 80.0
    radius: float = RADIUS
    v_d: float = 6.0
    social_cutoff: float = 1.0
    max_speed: float | None = None
    max_overlap: float | None = None

    def __post_init__(self) -> None:
        for f in fields(self):  # numpy scalars are accepted and stored as Python numbers
            v = getattr(self, f.name)
            if is_real(v):
                object.__setattr__(self, f.name, plain_real(v))
        _check("A", self.A, 0.0, low_open=False)
        _check("B", self.B, 0.0)
        _check("kappa_t", self.kappa_t, 0.0, low_open=False)
        _check("k_n", self.k_n, 0.0, low_open=False)
        if self.kappa_w is not None:
            _check("kappa_w", self.kappa_w, 0.0, low_open=False)
        for name in ("kappa_w_exit", "kappa_w_panel"):
            if getattr(self, name) is not None:
                _check(name, getattr(self, name), 0.0, low_open=False)
        if not isinstance(self.wall_ends, bool):
            raise ValueError(f"wall_ends must be True or False, got {self.wall_ends!r}")
        if self.coulomb_mu is not None:
            _check("coulomb_mu", self.coulomb_mu, 0.0, 100.0, low_open=False)
        _check("initial_sigma", self.initial_sigma, 0.0, 50.0, low_open=False)
        _check("tau", self.tau, 0.0)
        _check("mass", self.mass, 0.0)
        _check("radius", self.radius, 0.0, 5.0)
        _check("v_d", self.v_d, 0.0, 50.0)
        _check("social_cutoff", self.social_cutoff, SOCIAL_CUTOFF_MIN, 20.0)
        if self.max_speed is not None:
            _check("max_speed", self.max_speed, 0.0)
        if self.max_overlap is not None:
            _check("max_overlap", self.max_overlap, 0.0, 2.0 * self.radius)

    @classmethod
    def paper(cls, v_d: float = 6.0, **overrides: float) -> "SFMParams":
        """The paper's values (Sticco, Frank & Dorso): A = 2000 N, B = 0.08 m,
        κ_t = 3.05e5 kg/(m s), k_n = 3600 N/m, τ = 0.5 s, m = 80 kg, R = 0.23 m."""
        return cls(v_d=v_d, **overrides)

    @property
    def wall_friction(self) -> float:
        """Effective ``κ_w`` [kg/(m s)]."""
        return self.kappa_t if self.kappa_w is None else self.kappa_w

    @property
    def wall_friction_groups(self) -> tuple[float, float, float]:
        """Effective ``κ_w`` of the wall groups ``(room, exit, panel)`` [kg/(m s)]."""
        kw = self.wall_friction
        return (kw, kw if self.kappa_w_exit is None else self.kappa_w_exit,
                kw if self.kappa_w_panel is None else self.kappa_w_panel)

    @property
    def speed_limit(self) -> float:
        """Effective speed guard [m/s]."""
        return max(10.0, 3.0 * self.v_d) if self.max_speed is None else self.max_speed

    @property
    def overlap_limit(self) -> float:
        """Effective pair-overlap guard [m]."""
        return 1.5 * self.radius if self.max_overlap is None else self.max_overlap

    @property
    def agent_cutoff(self) -> float:
        """Centre-to-centre distance beyond which two agents do not interact [m]."""
        return 2.0 * self.radius + self.social_cutoff

    @property
    def wall_cutoff(self) -> float:
        """Centre-to-wall distance beyond which a wall does not act on an agent [m]."""
        return self.radius + self.social_cutoff

    def replace(self, **changes: float) -> "SFMParams":
        """A copy with some fields changed (validated)."""
        return replace(self, **changes)

    def to_dict(self) -> dict:
        return asdict(self)
