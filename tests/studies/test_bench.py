"""`evacgym bench` runs end to end on tiny sizes and writes its JSON (never asserts wall time)."""

import json

import pytest

from evacgym.cli import main
from evacgym.sfm import DEFAULT_DT, DEFAULT_INTEGRATOR


def test_bench_tiny(tmp_path):
    out = tmp_path / "bench.json"
    rc = main(["bench", "--sizes", "200,400", "--threads", "1", "--steps", "20", "--repeat", "1", "--warmup", "0.2",
               "--integrator", "split", "--dt", "2e-3", "--skips", "--skip-dt", "2e-3", "--peers", "--tts-n", "30",
               "--tts-seeds", "2", "--out", str(out)])
    assert rc == 0
    data = json.loads(out.read_text())
    # the headline first: one whole evacuation at the default and at the paper's setting
    assert list(data)[3] == "time_to_solution"
    tts = data["time_to_solution"]
    assert tts["n"] == 30 and tts["scene"] == "one-door d=4 w=6"
    assert (tts["default"]["integrator"], tts["default"]["dt"]) == (DEFAULT_INTEGRATOR, DEFAULT_DT)
    assert (tts["paper"]["integrator"], tts["paper"]["dt"], tts["paper"]["far_every"]) == ("velocity_verlet", 1e-4, 1)
    assert (tts["default"]["far_every"], tts["engine_0_2"]["far_every"]) == (4, 1)
    assert tts["seeds"] == [0, 1]
    for r in (tts["default"], tts["engine_0_2"], tts["paper"]):
        assert r["finished"] and r["wall_s"] > 0 and r["agent_steps"] > 0 and r["ns_per_agent_step"] > 0
        assert len(r["wall_s_per_seed"]) == 2 and r["wall_s"] == pytest.approx(sum(r["wall_s_per_seed"]) / 2)
        assert not r["validated"]  # N = 30 lies outside the validated domain (N = 200): extrapolated
    # far_every changes the run, not only its cost: the default's seeds are other runs than 0.2's
    assert tts["default"]["flow_per_seed"] != tts["engine_0_2"]["flow_per_seed"]
    assert tts["speedup"] > 0 and tts["speedup_vs_engine_0_2"] > 0 and len(tts["load_avg"]) == 3
    assert [r["n"] for r in data["sizes"]] == [200, 400]
    for r in data["sizes"]:
        assert r["ns_per_agent_step"] > 0 and r["memory_bytes_per_agent"] > 0
        # split at 2e-3 runs the far social forces every 4 steps (engine 0.3.0): their pass has its own phase
        assert r["far_every"] == data["setting"]["far_every"] == 4
        assert set(r["phases_ns"]) == {"neighbour_list", "agent_forces", "walls_routing_desire", "dissipative_step",
                                       "far_social", "integration_other"}
        assert r["phases_ns"]["far_social"] > 0
    items = {r["item"] for r in data["skips"]}
    assert any("compacted" in i for i in items) and any("cutoff" in i for i in items)
    assert all(r["speedup"] > 0 for r in data["skips"])
    assert {p["engine"] for p in data["peers"]["engines"]} == {"jupedsim", "pysocialforce"}
    assert all("status" in p for p in data["peers"]["engines"])


@pytest.mark.parametrize("argv, flag", [
    (["--dt", "0"], "--dt"), (["--steps", "-5"], "--steps"), (["--steps", "0"], "--steps"),
    (["--repeat", "0"], "--repeat"), (["--sizes", "1"], "--sizes"), (["--warmup", "-1"], "--warmup"),
    (["--threads", "0"], "--threads"), (["--dt", "inf"], "--dt"), (["--tts-n", "1"], "--tts-n")])
def test_bench_rejects_bad_arguments(argv, flag, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["bench", *argv])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert flag in err and (" in [" in err or " in (" in err)  # the flag and its range
    assert len(err.splitlines()) == 1
