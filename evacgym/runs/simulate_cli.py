"""``evacgym simulate``: run one evacuation and print its measurements (a table, or JSON).

The output includes ``validated`` (the setting is in :data:`evacgym.sfm.validation.VALIDATED`, the
largest one-step displacement ``max_step_m`` passed the step check and the run lies in the domain the
setting was validated in: reading, family, N, v_d) and ``validation`` (``"ok"``, ``"extrapolated"``
outside that domain, or the failure reasons); an unvalidated result also prints a one-line warning
on stderr (for an extrapolated one, the domain its setting was validated in).

``--trajectory out.sqlite`` also writes the run's trajectory (all agents every ``1/--fps`` s, with
the walkable area) in JuPedSim's SQLite format, which PedPy loads
(``pedpy.load_trajectory_from_jupedsim_sqlite``, ``pedpy.load_walkable_area_from_jupedsim_sqlite``);
see :mod:`evacgym.sfm.trajectory_io`. The trajectory is recorded by a second pass with the same seed
(identical, checked through the agents' exit times), so it costs one more run.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from .._fileio import check_writable
from .._cliargs import MAX_SEED, int_arg, real_arg
from ..sfm import LAYOUT_KINDS, ROUTING_RULES, Scenario, SFMParams, make_layout, simulate
from ..sfm.initial import max_agents
from ..sfm.integrate import INTEGRATORS
from ..sfm.paper_families import BARE_ROOM
from ..sfm.simulate import DEFAULT_DT, DEFAULT_INTEGRATOR


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--layout", choices=LAYOUT_KINDS, default=BARE_ROOM.name, help="scene (default: none)")
    p.add_argument("--d", type=real_arg(0, 1e3, low_open=True), default=None, help="vestibule width, agent diameters (default 4)")
    p.add_argument("--w", type=real_arg(0, 1e3, low_open=True), default=None,
                   help="vestibule door width, agent diameters (default 6 one-door, 8 two-door; exit width for none, 4)")
    p.add_argument("--vd", type=real_arg(0, 50, low_open=True, unit="m/s"), default=6.0, help="desired speed v_d [m/s] (default 6)")
    p.add_argument("--n", type=int_arg(1, 100_000), default=200, help="number of agents (default 200)")
    p.add_argument("--seed", type=int_arg(0, MAX_SEED), default=0, help="seed of the initial condition (default 0)")
    p.add_argument("--dt", type=real_arg(1e-6, 0.05, unit="s"), default=DEFAULT_DT,
                   help=f"time step [s] (default {DEFAULT_DT:g}; the paper's is 1e-4 with --integrator velocity_verlet)")
    p.add_argument("--integrator", choices=INTEGRATORS, default=DEFAULT_INTEGRATOR,
                   help=f"integrator (default {DEFAULT_INTEGRATOR}, validated against the paper's velocity_verlet)")
    p.add_argument("--far-every", type=int_arg(1, 64), default=None,
                   help="evaluate the far social forces every K steps (default: the integrator's validated choice, "
                        "4 for split and 1 for velocity_verlet; 1: engine 0.2's scheme)")
    p.add_argument("--time-limit", type=real_arg(0, 1e5, low_open=True, unit="s"), default=300.0, help="simulated time limit [s] (default 300)")
    p.add_argument("--routing", choices=ROUTING_RULES, default="nearest", help="desired-direction rule")
    p.add_argument("--kappa-w", type=real_arg(0, 1e12), default=None, help="wall friction [kg/(m s)] (default kappa_t)")
    p.add_argument("--reading", default=None,
                   help="reading of the paper's unstated choices: spec, paper-literal, ... or a reading JSON "
                        "file (docs/fidelity.md; default: the engine's options as given)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--progress", action="store_true", help="show a progress bar")
    p.add_argument("--trajectory", metavar="OUT.sqlite", default=None,
                   help="also write the trajectory in JuPedSim's SQLite format (readable by PedPy)")
    p.add_argument("--fps", type=real_arg(0, 1e4, low_open=True), default=10.0, help="frames per second of --trajectory (default 10)")


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}" if math.isfinite(v) else str(v)
    if isinstance(v, dict):
        return ", ".join(f"{k}={_fmt(x)}" for k, x in v.items()) or "-"
    return str(v)


def run(args: argparse.Namespace) -> int:
    """Run the evacuation; inputs (the geometry, ``--trajectory``'s path) are checked before it."""
    try:
        layout = make_layout(args.layout, args.d, args.w)
    except ValueError as exc:
        raise ValueError(f"--d/--w: {exc}") from None
    cap = max_agents(layout.spawn, SFMParams.paper().radius)
    if args.n > cap:
        raise ValueError(f"--n must be at most {cap} (the agents the {args.layout!r} spawn area holds at random), "
                         f"got {args.n}")
    if args.trajectory:
        if not str(args.trajectory).endswith((".sqlite", ".db", ".sqlite3")):
            raise ValueError(f"--trajectory must end in .sqlite (JuPedSim format), got {args.trajectory!r}")
        check_writable(args.trajectory, "--trajectory")  # before the run, so a bad path loses nothing
    scenario = Scenario(layout=args.layout, d=args.d, w=args.w, v_d=args.vd, n_agents=args.n)
    params = SFMParams.paper(v_d=args.vd, kappa_w=args.kappa_w)
    far = {} if args.far_every is None else {"far_every": args.far_every}
    result = simulate(scenario, seed=args.seed, params=params, dt=args.dt, integrator=args.integrator,
                      time_limit=args.time_limit, **far,
                      routing=args.routing, progress=args.progress, reading=args.reading)
    out = result.summary()
    if args.reading is not None:
        out["reading"] = args.reading
    if out["validation"] == "extrapolated":
        from ..sfm.validation import domain_text

        print(f"evacgym simulate: warning: result extrapolated: its setting was validated only for "
              f"{domain_text(out['integrator'], out['dt'], out['social_cutoff'], out.get('far_every', 1))}",
              file=sys.stderr)
    elif not out["validated"]:
        print(f"evacgym simulate: warning: result not validated ({out['validation']})", file=sys.stderr)
    if args.trajectory:
        out["trajectory"] = _write_trajectory(args, scenario, params, result)
    if args.json:
        print(json.dumps(out))
        return 0
    rows = [
        ("layout", out["layout"]), ("d [diameters]", out["d"]), ("w [diameters]", out["w"]),
        ("v_d [m/s]", out["v_d"]), ("agents", out["n_agents"]), ("seed", out["seed"]), ("dt [s]", out["dt"]),
        ("numerics", f'{out["integrator"]}, far social forces every {out.get("far_every", 1)} step(s)'),
        ("reading", args.reading if args.reading is not None else "none (the engine's options, spec)"),
        ("finished", out["finished"]), ("flow J [p/s]", out["flow"]),
        ("evacuated", f'{out["evacuated"]} (target {out["n_target"]})'), ("t_e [s]", out["t_evac"]),
        ("inner-vestibule density [p/m^2]", out["mean_inner_density"]), ("mean overlap [m]", out["mean_overlap"]),
        ("P(blocking cluster)", out["p_block"]), ("steps", out["steps"]), ("agent-steps", out["agent_steps"]),
        ("wall time [s]", out["wall_time_s"]), ("ns per agent-step", out["ns_per_agent_step"]),
        ("max step [m]", out["max_step_m"]), ("validated", out["validated"]), ("validation", out["validation"]),
    ]
    if args.trajectory:
        rows.append(("trajectory", out["trajectory"]))
    width = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"{k:<{width}}  {_fmt(v)}")
    return 0


def _write_trajectory(args: argparse.Namespace, scenario: Scenario, params: SFMParams, result) -> str:
    import numpy as np

    from .. import ENGINE_VERSION
    from ..sfm.trajectory_io import record_trajectory, write_jupedsim_sqlite

    traj = record_trajectory(scenario, seed=args.seed, fps=args.fps, dt=args.dt, time_limit=args.time_limit,
                             params=params, routing=args.routing, integrator=args.integrator,
                             **({} if args.far_every is None else {"far_every": args.far_every}))
    left = np.isfinite(result.t_evac)  # the recording runs one frame longer: compare who left in both
    if not (np.isfinite(traj.t_evac[left]).all() and np.allclose(traj.t_evac[left], result.t_evac[left], rtol=0,
                                                                 atol=1e-9)):
        raise RuntimeError("the recorded trajectory differs from the measured run (exit times disagree)")
    write_jupedsim_sqlite(args.trajectory, traj, metadata={"evacgym_engine_version": ENGINE_VERSION,
                                                           "evacgym_flow": result.flow})
    return str(args.trajectory)
