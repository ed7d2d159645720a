"""The evacgym command line."""

import json
import subprocess
import sys

import pytest

from evacgym.cli import main

KEYS = {"flow", "finished", "evacuated", "t_evac", "mean_inner_density", "mean_overlap", "p_block",
        "steps", "agent_steps", "wall_time_s"}


def test_simulate_json_has_the_keys(capsys):
    assert main(["simulate", "--layout", "one-door", "--d", "4", "--w", "6", "--n", "20", "--dt", "5e-4",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert KEYS <= set(out)
    assert out["finished"] is True and out["flow"] > 0 and out["evacuated"] == 18
    assert isinstance(out["p_block"], dict) and "vestibule_door" in out["p_block"]


def test_simulate_table(capsys):
    assert main(["simulate", "--n", "20", "--dt", "5e-4"]) == 0
    out = capsys.readouterr().out
    assert "flow J [p/s]" in out and "finished" in out
    assert "none (the engine's options, spec)" in out  # the table says which reading ran
    assert main(["simulate", "--n", "20", "--dt", "5e-4", "--time-limit", "1", "--reading", "exit-slip"]) == 0
    line = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("reading")]
    assert line and line[0].split()[-1] == "exit-slip"


def test_simulate_far_every_reaches_the_engine_and_the_table_says_it(capsys):
    """--far-every 1 gives engine 0.2's run bit for bit (the API with far_every=1); the default runs the
    split integrator's 4 and the table's numerics row names it."""
    from evacgym.sfm import Scenario, simulate

    scene = Scenario(layout="one-door", d=4, w=6, n_agents=30)
    for far, expect in ((["--far-every", "1"], 1), ([], 4)):
        assert main(["simulate", "--layout", "one-door", "--d", "4", "--w", "6", "--n", "30", "--time-limit", "3",
                     "--json", *far]) == 0
        out = json.loads(capsys.readouterr().out)
        ref = simulate(scene, seed=0, time_limit=3.0, **({"far_every": 1} if far else {}))
        assert out.get("far_every", 1) == expect and out["agent_steps"] == ref.agent_steps
        assert out["evacuated"] == ref.evacuated and out["max_step_m"] == ref.max_step_m
    assert main(["simulate", "--n", "20", "--time-limit", "1"]) == 0
    row = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("numerics")]
    assert row and row[0].split(None, 1)[1] == "split, far social forces every 4 step(s)"


@pytest.mark.parametrize("args, word", [
    (["simulate", "--far-every", "0"], "argument --far-every: must be"),
    (["simulate", "--layout", "one-door", "--d", "-1"], "argument --d: must be"),
    (["simulate", "--layout", "two-door", "--w", "45"], "--d/--w: w must be"),
    (["simulate", "--dt", "0"], "argument --dt: must be"),
    (["simulate", "--n", "0"], "argument --n: must be"),
    (["simulate", "--layout", "tunnel"], "invalid choice"),
    (["simulate", "--vd", "abc"], "argument --vd: expected a number"),
])
def test_bad_arguments_exit_2_with_one_line(args, word):
    p = subprocess.run([sys.executable, "-m", "evacgym.cli", *args], capture_output=True, text=True)
    assert p.returncode == 2
    lines = [ln for ln in p.stderr.strip().splitlines() if ln.strip()]
    assert word in lines[-1]
    assert "Traceback" not in p.stderr
