"""``evacgym stress``: numerical stability stress tests.

Each case either stays physical — finite state, speeds under the guard, every agent still inside
on its side of the walls (inside the building's bounding box grown by ``R``), every pair overlap
below ``MAX_OVERLAP`` — or stops with the engine's :class:`~evacgym.sfm.SimulationError`.
A case that ends unphysical *without* an error is a ``VIOLATION`` (a silent wrong number), which
must never happen. A case whose state stays physical but whose largest one-step displacement
(``Simulation.stats()["max_step_m"]``) exceeds the accuracy guard's bound
(:func:`evacgym.sfm.validation.max_step_bound`, a fraction of the force length ``B``) is
``coarse``: the engine flags such a run ``validated: false``, so it is not filed as physical.
Every row also says whether its setting is in the validated table (``validated``, ``validation``). Cases: desired speeds 1–10 m/s; near-jamming initial density (≥ 5 agents/m²,
overlapping); agents driven into a corner and a door jamb; a door panel closing onto agents; time
steps too large for the integrator.

The module is split as every study is: :class:`Config` (the command's options, checked),
:func:`run_study` (the cases, nothing written) returning a :class:`Result`, :func:`write` (the JSON)
and the CLI glue :func:`add_arguments` / :func:`run` (``run`` is :mod:`evacgym.cli`'s entry point,
so the study function is ``run_study``).
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ...sfm.paper_families import ONE_DOOR
from ...sfm.params import RADIUS
from .argtypes import bounded_float

__all__ = ["MAX_OVERLAP", "EXPECT", "Config", "Result", "check_physical", "max_pair_overlap", "jammed_positions",
           "cases", "run_study", "write", "add_arguments", "run"]

#: Largest overlap of one pair ``R_ij − r_ij`` [m] counted as physical (1.5 agent radii: a centre
#: inside the inner half of the other body means bodies passing through each other). The engine
#: raises ``SimulationError`` (kind ``"overlap"``) above its ``max_overlap``, by default the same
#: bound, so this independent O(N²) check can only catch a bug in that guard. The per-agent total
#: ``o_i`` (a sum over up to ~6 contacts) is reported too but not bounded.
MAX_OVERLAP = 1.5 * RADIUS


#: Longest simulated time per case [s] (``--duration``).
MAX_DURATION = 600.0


@dataclass(frozen=True)
class Config:
    """One ``evacgym stress`` invocation: the integrators to stress, the simulated time per case
    [s] (``quick`` runs fewer cases and at most 1 s each) and the JSON file written."""

    integrators: tuple[str, ...] = ("velocity_verlet", "split")
    duration: float = 3.0
    quick: bool = False
    out: Path = Path("results/stress.json")

    def __post_init__(self) -> None:
        from ...sfm.integrate import INTEGRATORS

        names = (self.integrators.split(",") if isinstance(self.integrators, str) else list(self.integrators))
        names = [str(n).strip() for n in names if str(n).strip()]
        if not names:
            raise ValueError(f"--integrators: no integrator given (among {', '.join(INTEGRATORS)})")
        bad = [n for n in names if n not in INTEGRATORS]
        if bad:
            raise ValueError(f"--integrators: unknown integrator {bad[0]!r}; known: {', '.join(INTEGRATORS)}")
        object.__setattr__(self, "integrators", tuple(dict.fromkeys(names)))
        d = self.duration
        if isinstance(d, bool) or not isinstance(d, (int, float)) or not 0 < d <= MAX_DURATION:
            raise ValueError(f"--duration must be in (0, {MAX_DURATION:g}] s, got {d}")
        if str(self.out) == "":
            raise ValueError("--out must name a file, got ''")
        object.__setattr__(self, "out", Path(self.out))

    @property
    def case_duration(self) -> float:
        """The simulated time of each case [s]: ``duration``, at most 1 s with ``quick``."""
        return min(self.duration, 1.0) if self.quick else self.duration

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> "Config":
        """The config of parsed ``evacgym stress`` arguments; one-line ``ValueError`` naming the flag."""
        integrators = args.integrators if isinstance(args.integrators, list) else _integrators(args.integrators)
        return cls(integrators=tuple(integrators), duration=args.duration, quick=bool(args.quick), out=Path(args.out))


@dataclass
class Result:
    """The cases' rows (one dict per case, see :func:`_run_case`) and the bounds they were judged by."""

    duration_s: float
    rows: list[dict] = field(default_factory=list)

    @property
    def violations(self) -> int:
        return sum(r["outcome"] == "VIOLATION" for r in self.rows)

    @property
    def all_pass(self) -> bool:
        return all(r["pass"] for r in self.rows)

    def to_dict(self) -> dict[str, Any]:
        """The content of the JSON file (``stress.json``)."""
        from ...sfm.validation import MAX_STEP_FRACTION, max_step_bound

        return {"duration_s": self.duration_s, "max_overlap_bound_m": MAX_OVERLAP,
                "max_step_fraction_of_B": MAX_STEP_FRACTION, "max_step_bound_m": max_step_bound(),
                "cases": self.rows, "violations": self.violations, "all_pass": self.all_pass}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--integrators", type=_integrators, default=list(Config.integrators),
                   help="comma-separated integrators (default velocity_verlet,split)")
    p.add_argument("--duration", type=bounded_float(0.0, MAX_DURATION, lo_open=True), default=Config.duration,
                   help="simulated seconds per case, in (0, 600] (default 3)")
    p.add_argument("--quick", action="store_true", help="fewer, shorter cases (for tests)")
    p.add_argument("--out", default=str(Config.out))


def _integrators(text: str) -> list[str]:
    """argparse ``type``: a non-empty comma-separated list of known integrators (one-line error)."""
    from ...sfm.integrate import INTEGRATORS

    names = [s.strip() for s in text.split(",") if s.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"expected a comma-separated list of integrators among {INTEGRATORS}, "
                                         f"got {text!r}")
    bad = [n for n in names if n not in INTEGRATORS]
    if bad:
        raise argparse.ArgumentTypeError(f"unknown integrator {bad[0]!r}; known: {', '.join(INTEGRATORS)}")
    return list(dict.fromkeys(names))


def _default_dt(integrator: str) -> float:
    """The step of the ordinary cases: the paper's for velocity Verlet, the engine default otherwise [s]."""
    from ...sfm import DEFAULT_DT, DEFAULT_INTEGRATOR, PAPER_DT

    if integrator == "velocity_verlet":
        return PAPER_DT
    return DEFAULT_DT if integrator == DEFAULT_INTEGRATOR else 1e-3


def check_physical(sim) -> tuple[bool, str, dict]:
    """Whether the state is physical; a reason if not; the measured maxima."""
    n = sim.n_active
    x, y, vx, vy = sim.x[:n], sim.y[:n], sim.vx[:n], sim.vy[:n]
    if not (np.isfinite(x).all() and np.isfinite(y).all() and np.isfinite(vx).all() and np.isfinite(vy).all()):
        return False, "non-finite state", {}
    vmax = float(np.hypot(vx, vy).max()) if n else 0.0
    o = sim.overlaps()
    pair = max_pair_overlap(x, y, sim.rad[:n])
    peaks = {"speed": vmax, "pair_overlap": pair, "total_overlap": float(o.max()) if len(o) else 0.0}
    if vmax > sim.params.speed_limit:
        return False, f"speed {vmax:.3g} m/s above {sim.params.speed_limit:g}", peaks
    inside = sim.inside_mask()
    xmin, xmax, ymin, ymax = sim.layout.bounds()
    R = sim.params.radius
    xi, yi = x[inside], y[inside]
    if len(xi) and ((xi < xmin - R).any() or (xi > xmax + R).any() or (yi < ymin - R).any() or (yi > ymax + R).any()):
        return False, "an agent left the building without evacuating", peaks
    if pair > MAX_OVERLAP:
        return False, f"pair overlap {pair:.3g} m above {MAX_OVERLAP:.3g} m", peaks
    return True, "", peaks


def max_pair_overlap(x: np.ndarray, y: np.ndarray, rad: np.ndarray) -> float:
    """Largest ``R_i + R_j − r_ij`` over all pairs [m] (0 without contact); O(N²), N ≤ a few 1000."""
    if len(x) < 2:
        return 0.0
    best = 0.0
    for s in range(0, len(x), 512):
        dx = x[s:s + 512, None] - x[None, :]
        dy = y[s:s + 512, None] - y[None, :]
        g = rad[s:s + 512, None] + rad[None, :] - np.hypot(dx, dy)
        idx = np.arange(s, min(s + 512, len(x)))
        g[idx - s, idx] = -np.inf
        best = max(best, float(g.max()))
    return max(best, 0.0)


#: Expectations: ``physical``; ``error`` (the engine's SimulationError); ``rejected`` (an error or
#: ``coarse``: never filed as physical); ``either`` (anything but a VIOLATION).
EXPECT = {"physical": ("physical",), "error": ("error",), "rejected": ("error", "coarse"),
          "either": ("physical", "error", "coarse")}


def _run_case(name: str, expect: str, build, duration: float) -> dict:
    """``build()`` returns ``(sim, hook)``; ``hook(sim, t)`` may change the scene while running."""
    import warnings

    from ...sfm import SimulationError
    from ...sfm.validation import AccuracyWarning, check_run, family_of, max_step_bound, run_reading

    t0 = time.perf_counter()
    row = {"case": name, "expect": expect}
    try:
        with warnings.catch_warnings():  # the row says whether the setting is validated
            warnings.simplefilter("ignore", AccuracyWarning)
            sim, hook = build()
    except ValueError as exc:  # refused input is a clear error too
        row.update(outcome="error", kind="ValueError", detail=str(exc)[:200], wall_s=time.perf_counter() - t0)
        row["pass"] = "error" in EXPECT[expect]
        return row
    row.update(integrator=sim.integrator, dt=sim.dt, far_every=sim.far_every, n=sim.n_agents)
    chunk = max(1, int(round(0.1 / sim.dt)))
    total = int(round(duration / sim.dt))
    ok, detail = True, ""
    peak = {"speed": 0.0, "pair_overlap": 0.0, "total_overlap": 0.0}
    try:
        while sim.steps < total:
            if hook is not None:
                hook(sim, sim.time)
            sim.step(min(chunk, total - sim.steps))
            ok, detail, now = check_physical(sim)
            peak = {k: max(v, now.get(k, 0.0)) for k, v in peak.items()}
            if not ok:
                break
        outcome = "physical" if ok else "VIOLATION"
        max_step = sim.stats()["max_step_m"]
        bound = max_step_bound(sim.params.B)
        if ok:  # peaks over the checks, every 0.1 s of simulated time
            detail = (f"max speed {peak['speed']:.2f} m/s, max pair overlap {peak['pair_overlap']:.3f} m, "
                      f"max total o_i {peak['total_overlap']:.3f} m, max step {max_step:.3g} m")
            if not max_step <= bound:
                outcome = "coarse"
                detail = f"step too coarse: {max_step:.3g} m > {bound:.3g} m; " + detail
        row.update(outcome=outcome, detail=detail, peaks=peak)
    except SimulationError as exc:
        row.update(outcome="error", kind=exc.kind, detail=str(exc)[:200], t_error=exc.time)
    max_step = sim.stats()["max_step_m"]
    # the run's domain, as evacgym.sfm.simulate.Evacuation gives it (stress cases keep uniform initial speeds)
    reading = run_reading(sim.reading, sim.params, sim.removal_distance,
                          sim.reading.initial_speed if sim.reading is not None else "uniform",
                          sim.layout.placement if sim.layout.d is not None else None)
    validated, why = check_run(sim.integrator, sim.dt, sim.params.social_cutoff, max_step, sim.params.B,
                               mts=sim.far_every, reading=reading, family=family_of(sim.layout),
                               n_agents=sim.n_agents, v_d=sim.params.v_d)
    row.update(max_step_m=max_step, step_bound_m=max_step_bound(sim.params.B), step_check=max_step <= max_step_bound(
        sim.params.B), validated=validated and row["outcome"] == "physical", validation=why)
    row["wall_s"] = time.perf_counter() - t0
    row["t_end"] = sim.time
    row["pass"] = row["outcome"] != "VIOLATION" and row["outcome"] in EXPECT[expect]
    return row


def jammed_positions(rng, density: float, box: tuple[float, float, float, float], radius: float = 0.23,
                     jitter: float = 0.03) -> np.ndarray:
    """A jittered triangular lattice at ``density`` agents/m² in ``box = (xmin, xmax, ymin, ymax)``;
    above ≈ 5.46 agents/m² (touching discs) neighbours overlap."""
    xmin, xmax, ymin, ymax = box
    a = math.sqrt(2.0 / (math.sqrt(3.0) * density))  # lattice spacing
    pts = []
    row = 0
    y = ymin + radius
    while y <= ymax - radius:
        x = xmin + radius + (0.5 * a if row % 2 else 0.0)
        while x <= xmax - radius:
            pts.append((x, y))
            x += a
        y += a * math.sqrt(3.0) / 2
        row += 1
    p = np.array(pts) + rng.uniform(-jitter, jitter, (len(pts), 2))
    p[:, 0] = np.clip(p[:, 0], xmin + 0.5 * radius, xmax - 0.5 * radius)
    p[:, 1] = np.clip(p[:, 1], ymin + 0.5 * radius, ymax - 0.5 * radius)
    return p


def cases(integrators: list[str], quick: bool) -> list[tuple]:
    """``(name, expect, build)`` for every case."""
    from ...sfm import Simulation, SFMParams, make_layout

    out = []
    vds = [1.0, 6.0, 10.0] if quick else [1.0, 2.0, 4.0, 6.0, 8.0, 10.0]
    n_crowd = 80 if quick else 200
    for integ in integrators:
        dt = _default_dt(integ)
        for vd in vds:
            # above the paper's range (v_d ≤ 6) crowds press pairs past the overlap guard: either
            out.append((f"v_d = {vd:g} m/s, one-door, {integ} dt {dt:g}", "physical" if vd <= 6 else "either",
                        lambda vd=vd, integ=integ, dt=dt: (Simulation(
                            make_layout(ONE_DOOR.name), SFMParams.paper(v_d=vd), seed=1, n_agents=n_crowd, dt=dt,
                            integrator=integ), None)))
        for dens in ([5.5] if quick else [5.0, 6.0]):
            def build(dens=dens, integ=integ, dt=dt):
                rng = np.random.default_rng(3)
                pos = jammed_positions(rng, dens, (15.0, 20.0, 7.0, 13.0) if not quick else (17.0, 20.0, 8.0, 12.0))
                return Simulation(make_layout(ONE_DOOR.name), SFMParams.paper(v_d=6.0), positions=pos,
                                  velocities=np.zeros_like(pos), dt=dt, integrator=integ), None
            out.append((f"near jamming {dens:g} /m^2 with overlaps, {integ}", "physical", build))

        def corner(integ=integ, dt=dt):
            rng = np.random.default_rng(4)
            pos = jammed_positions(rng, 4.0, (0.0, 2.5, 0.0, 2.5))
            sim = Simulation(make_layout(ONE_DOOR.name), SFMParams.paper(v_d=6.0), positions=pos,
                             velocities=np.zeros_like(pos), dt=dt, integrator=integ)
            sim.set_desire(heading=np.full(len(pos), -3 * math.pi / 4), absolute=True)  # into (0, 0)
            return sim, None
        out.append((f"pushed into a corner, {integ}", "physical", corner))

        def jamb(integ=integ, dt=dt):
            rng = np.random.default_rng(5)
            lay = make_layout(ONE_DOOR.name, 4, 6)
            pos = jammed_positions(rng, 4.0, (17.5, 20.0, 11.0, 14.0))
            sim = Simulation(lay, SFMParams.paper(v_d=6.0), positions=pos, velocities=np.zeros_like(pos), dt=dt,
                             integrator=integ)
            # head for the upper jamb of the vestibule door (20, 10 + 3D/2... w = 6 D)
            jx, jy = 20.0, 10.0 + 3 * 0.46
            h = np.arctan2(jy - pos[:, 1], jx - pos[:, 0])
            sim.set_desire(heading=h, speed_factor=np.full(len(pos), 1.5), absolute=True)
            return sim, None
        out.append((f"pushed into a door jamb (v 9 m/s), {integ}", "physical", jamb))

        def closing(integ=integ, dt=dt):
            lay = make_layout(ONE_DOOR.name, 4, 6)
            sim = Simulation(lay, SFMParams.paper(v_d=6.0), seed=2, n_agents=n_crowd, dt=dt, integrator=integ)
            base = sim.walls.copy()
            lo, hi = 10.0 - 3 * 0.46, 10.0 + 3 * 0.46
            state = {"done": -1}

            def hook(s, t):
                # from t = 1 s a panel slides down over the vestibule door in 0.5 s, closing it
                if t < 1.0:
                    return
                frac = min(1.0, (t - 1.0) / 0.5)
                k = int(frac * 10)
                if k == state["done"]:
                    return
                state["done"] = k
                y_end = hi - frac * (hi - lo)
                s.set_walls(np.vstack([base, [[20.0, hi, 20.0, y_end]]]) if frac > 0 else base)
                s.set_door(0, (20.0, lo, 20.0, max(y_end, lo + 1e-3)))
            return sim, hook
        out.append((f"door panel closing onto agents, {integ}", "either", closing))

    # steps too large for the integrator: must raise (or stay physical), never silently wrong
    for integ, dts in (("velocity_verlet", [2e-3, 1e-2]), ("split", [2e-3, 5e-3, 1e-2, 5e-2])):
        if integ not in integrators:
            continue
        for dt in dts:
            # 2e-3 may survive a short case (VV) or pass the step check at low speed (split);
            # 5e-3 and above must never be filed as physical
            expect = "either" if dt <= 2e-3 else "rejected"
            out.append((f"dt = {dt:g} too large, {integ}", expect,
                        lambda dt=dt, integ=integ: (Simulation(make_layout(ONE_DOOR.name), SFMParams.paper(v_d=6.0),
                                                               seed=1, n_agents=n_crowd, dt=dt, integrator=integ),
                                                    None)))
    return out


def run_study(config: Config, executor: Any = None, *,
              on_case: Callable[[dict], None] | None = None) -> Result:
    """Run every case of ``config`` in this process (``executor`` is not used: the cases step one
    simulation each and check it between chunks) and return their rows; writes nothing.
    ``on_case(row)`` is called after each case (the CLI prints it)."""
    from ...sfm.integrate import integrator_code

    for i in config.integrators:
        integrator_code(i)
    duration = config.case_duration
    rows = []
    for name, expect, build in cases(list(config.integrators), config.quick):
        r = _run_case(name, expect, build, duration)
        rows.append(r)
        if on_case is not None:
            on_case(r)
    return Result(duration_s=duration, rows=rows)


def write(result: Result, out: str | Path) -> Path:
    """Write ``result`` as JSON to ``out`` atomically; returns the path."""
    from ..._fileio import atomic_write_json

    return atomic_write_json(out, result.to_dict())


def _print_case(r: dict) -> None:
    kind = f"({r.get('kind')})" if r["outcome"] == "error" else ""
    ms = r.get("max_step_m")
    print(f"{r['case']:<52}{r['expect']:>9}{r['outcome'] + kind:>11}{'yes' if r['pass'] else 'NO':>6}"
          f"{(f'{ms:.3g}' if ms is not None else '-'):>9}{('yes' if r.get('validated') else 'no'):>6}  "
          f"{r['detail'][:90]}", flush=True)


def run(args: argparse.Namespace) -> int:
    from ..._fileio import check_writable

    config = Config.from_args(args)
    check_writable(config.out, "--out")  # before the cases, not after
    print(f"{'case':<52}{'expect':>9}{'outcome':>11}{'pass':>6}{'max step':>9}{'valid':>6}  detail")
    result = run_study(config, on_case=_print_case)
    write(result, args.out)
    print(f"{sum(r['pass'] for r in result.rows)}/{len(result.rows)} cases as expected, {result.violations} silent "
          f"violations; wrote {args.out}")
    return 0 if result.all_pass else 1
