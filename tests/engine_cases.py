"""Short engine runs whose end states are stored as fixtures, one per engine version.

``tests/data/engine_0_2.npz`` was written by engine 0.2.x (commit 576b833) with its defaults;
``tests/data/engine_0_3.npz`` by engine 0.3.0 with its defaults (the split integrator's far social
forces every 4 steps), with ``python tests/engine_cases.py 0_3``; each version's defaults are given
as keywords (:data:`VERSIONS`), so a later default change leaves both fixtures meaning what they did. ``test_engine_bitwise.py`` reruns
the cases on the current engine, each version's with that version's defaults (:data:`VERSIONS`),
and compares bit for bit. Only the public API of 0.2.x is used here (constructor, ``step``,
``set_desire``, ``set_walls``, ``set_door``, ``active``, ``t_evac``) plus the numerics keywords.
"""

from __future__ import annotations

import itertools

import numpy as np

from evacgym.sfm import SFMParams, Simulation, make_layout, simulate

LAYOUTS = {"none": ("none", None, 4), "one-door": ("one-door", 4, 6), "two-door": ("two-door", 4, 8)}
INTEGRATORS = {"split": 1e-3, "velocity_verlet": 5e-4}
VARIANTS = ("plain", "sorted-removal0", "controlled")
N_AGENTS = 120
SIM_TIME = 1.6  # s
#: Each fixture's engine version -> the numerics keywords that give that version's defaults today.
VERSIONS = {"0_2": {"far_list": False, "social_exp": "libm"}, "0_3": {"far_list": True, "social_exp": "inline"}}
#: ... and each version's ``far_every`` per integrator.
FAR_EVERY = {"0_2": {"split": 1, "velocity_verlet": 1}, "0_3": {"split": 4, "velocity_verlet": 1}}


def case_names() -> list[str]:
    return [f"{lay}|{integ}|{var}" for lay, integ, var in itertools.product(LAYOUTS, INTEGRATORS, VARIANTS)]


def run_case(name: str, parallel: bool, version: str = "0_3") -> dict[str, np.ndarray]:
    lay, integ, var = name.split("|")
    kind, d, w = LAYOUTS[lay]
    layout = make_layout(kind, d, w)
    dt = INTEGRATORS[integ]
    kw = dict(VERSIONS[version], far_every=FAR_EVERY[version][integ])
    if var == "sorted-removal0":
        kw.update(reorder=True, removal_distance=0.0)
    sim = Simulation(layout, SFMParams.paper(v_d=6.0), seed=7, n_agents=N_AGENTS, dt=dt, integrator=integ,
                     parallel=parallel, **kw)
    n_steps = int(round(SIM_TIME / dt))
    if var == "controlled":
        rng = np.random.default_rng(11)
        sim.set_desire(heading=rng.uniform(-0.3, 0.3, N_AGENTS), speed_factor=rng.uniform(0.6, 1.0, N_AGENTS))
    sim.step(n_steps // 2)
    if var == "controlled":
        # a panel closing half of the first door, and that door's line shrunk to the open half
        seg = sim.door_segments[0]
        mid = 0.5 * (seg[:2] + seg[2:])
        sim.set_walls(np.vstack([sim.walls, np.concatenate([seg[:2], mid])[None, :]]))
        sim.set_door(0, tuple(np.concatenate([mid, seg[2:]])))
    sim.step(n_steps - n_steps // 2)
    a = sim.active()
    order = np.argsort(a["id"])
    return {
        "id": a["id"][order], "x": a["x"][order], "y": a["y"][order], "vx": a["vx"][order],
        "vy": a["vy"][order], "stage": a["stage"][order], "t_evac": sim.t_evac.copy(),
        "counts": np.array([sim.steps, sim.agent_steps, sim.n_active, sim.n_evacuated], dtype=np.int64),
    }


def run_measured(lay: str, version: str = "0_3") -> dict[str, np.ndarray]:
    """A whole short evacuation through :func:`simulate` (measurements included)."""
    kind, d, w = LAYOUTS[lay]
    from evacgym.sfm import Scenario

    r = simulate(Scenario(layout=kind, d=d, w=w, v_d=6.0, n_agents=60), seed=3, time_limit=4.0,
                 evac_fraction=0.5, **VERSIONS[version], far_every=FAR_EVERY[version]["split"])
    pb = [r.p_block[k] for k in sorted(r.p_block)]
    return {"t_evac": r.t_evac, "inner_density": r.inner_density, "overlap": r.overlap,
            "p_block": np.array(pb), "counts": np.array([r.steps, r.agent_steps, r.evacuated], dtype=np.int64)}


def all_results(parallel: bool = False, version: str = "0_3") -> dict[str, np.ndarray]:
    out = {}
    for name in case_names():
        for k, v in run_case(name, parallel, version).items():
            out[f"{name}|{k}"] = v
    if not parallel:
        for lay in LAYOUTS:
            for k, v in run_measured(lay, version).items():
                out[f"measured|{lay}|{k}"] = v
    return out


if __name__ == "__main__":
    import pathlib
    import sys

    ver = sys.argv[1] if len(sys.argv) > 1 else "0_3"
    res = all_results(False, ver)
    par = all_results(True, ver)
    for k, v in par.items():
        assert np.array_equal(v, res[k], equal_nan=True), k
    path = pathlib.Path(__file__).parent / "data" / f"engine_{ver}.npz"
    np.savez_compressed(path, **res)
    print(f"wrote {path} ({len(res)} arrays)")
