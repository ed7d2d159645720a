"""`evacgym accuracy` runs end to end on a tiny study and writes its JSON and plot."""

import json

import numpy as np

from evacgym.cli import main
from evacgym.evaluation.accuracy import _ci, summarise_ensemble


def test_accuracy_tiny(tmp_path):
    out, png = tmp_path / "acc.json", tmp_path / "acc.png"
    rc = main(["accuracy", "--layout", "none", "--n", "30", "--seeds", "2", "--traj-seeds", "1", "--dts", "2e-4",
               "--split-dts", "2e-3", "--traj-dts", "1e-3", "--traj-ref-dt", "2e-4", "--cutoffs", "1.0",
               "--t-start", "0.5", "--horizon", "0.2", "--time-limit", "40", "--out", str(out), "--plot", str(png)])
    assert rc == 0
    data = json.loads(out.read_text())
    assert png.stat().st_size > 1000
    keys = [r["key"] for r in data["ensemble"]]
    assert keys[0] == "velocity_verlet|dt=0.0001|cut=1" and len(keys) == 3
    ref = data["ensemble"][0]
    assert ref["failures"] == 0 and ref["flow"]["paired_diff"] == 0.0
    for r in data["trajectory"]:
        assert r["failures"] > 0 or r["rms_position_error_m"] >= 0


def test_ci_and_paired_summary():
    m, h = _ci(np.array([1.0, 2.0, 3.0]))
    assert m == 2.0 and abs(h - 4.303 * 1.0 / np.sqrt(3)) < 1e-9
    runs = {"ref": [{"seed": s, "failed": None, "wall_s": 1.0, "agent_steps": 10, "flow": 5.0 + s,
                     "mean_inner_density": 2.0, "mean_overlap": 0.05} for s in range(4)],
            "b": [{"seed": s, "failed": None, "wall_s": 0.1, "agent_steps": 1, "flow": 5.1 + s,
                   "mean_inner_density": 2.0, "mean_overlap": 0.05} for s in range(3)]
                 + [{"seed": 3, "failed": "speed", "wall_s": 0.1}]}
    settings = [{"integrator": "velocity_verlet", "dt": 1e-4, "cutoff": 1.0},
                {"integrator": "split", "dt": 1e-3, "cutoff": 1.0}]
    import evacgym.evaluation.accuracy as acc

    keys = {acc._key(settings[0]): "ref", acc._key(settings[1]): "b"}
    rows = summarise_ensemble(settings, {k: runs[v] for k, v in keys.items()}, acc._key(settings[0]))
    b = rows[1]
    assert b["failures"] == 1 and not b["accurate"]  # a failure is never "accurate"
    assert abs(b["flow"]["paired_diff"] - 0.1) < 1e-12
