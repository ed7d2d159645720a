"""`evacgym bench` runs end to end on tiny sizes and writes its JSON."""

import json

from evacgym.cli import main


def test_bench_tiny(tmp_path):
    out = tmp_path / "bench.json"
    rc = main(["bench", "--sizes", "200,400", "--threads", "1", "--steps", "20", "--repeat", "1", "--warmup", "0.2",
               "--integrator", "split", "--dt", "2e-3", "--skips", "--skip-dt", "2e-3", "--peers", "--out", str(out)])
    assert rc == 0
    data = json.loads(out.read_text())
    assert [r["n"] for r in data["sizes"]] == [200, 400]
    for r in data["sizes"]:
        assert r["ns_per_agent_step"] > 0 and r["memory_bytes_per_agent"] > 0
        assert set(r["phases_ns"]) == {"neighbour_list", "agent_forces", "walls_routing_desire", "dissipative_step",
                                       "integration_other"}
    items = {r["item"] for r in data["skips"]}
    assert any("compacted" in i for i in items) and any("cutoff" in i for i in items)
    assert all(r["speedup"] > 0 for r in data["skips"])
    assert {p["engine"] for p in data["peers"]["engines"]} == {"jupedsim", "pysocialforce"}
    assert all("status" in p for p in data["peers"]["engines"])


def test_bench_rejects_bad_arguments(capsys):
    assert main(["bench", "--dt", "0"]) == 2
    assert "--dt" in capsys.readouterr().err
