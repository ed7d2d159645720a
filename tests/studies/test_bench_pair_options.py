"""`evacgym bench --pair-options` (issue 23) runs end to end on tiny sizes and writes every setting's
timings and ratios (never asserts wall time)."""

import json

from evacgym.cli import main
from evacgym.studies.verify.bench import PAIR_OPTIONS


def test_bench_pair_options_tiny(tmp_path):
    out = tmp_path / "bench.json"
    rc = main(["bench", "--sizes", "200", "--threads", "1", "--steps", "10", "--repeat", "1", "--warmup", "0.2",
               "--integrator", "split", "--dt", "2e-3", "--no-time-to-solution", "--pair-options", "--tts-n", "30",
               "--out", str(out)])
    assert rc == 0
    po = json.loads(out.read_text())["pair_options"]
    labels = [lab for lab, _, _ in PAIR_OPTIONS]
    assert labels[0] == "engine 0.2 default" and len(set(labels)) == len(labels)
    assert dict((lab, kw) for lab, kw, _ in PAIR_OPTIONS)["far_every=4 far_list inline (default)"] == {}
    assert [r["label"] for r in po["sizes"][0]["rows"]] == labels
    assert [r["label"] for r in po["evacuation"]] == labels
    for r in po["sizes"][0]["rows"]:
        assert r["cpu_ns_per_agent_step"] > 0 and r["wall_ns_per_agent_step"] > 0 and r["ratio"] > 0
    assert po["sizes"][0]["rows"][0]["ratio"] == 1.0
    for r in po["evacuation"]:
        assert r["finished"] and r["agent_steps"] > 0 and r["wall_s"] > 0 and r["ratio"] > 0
    assert len(po["load_avg_start"]) == 3 and len(po["load_avg_end"]) == 3
