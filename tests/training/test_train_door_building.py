"""``evacgym train door-control --layout building``: the layout choices come from the registry, a
training on building runs, its checkpoints hold every update, and a killed or extended training
continues from the newest checkpoint (tiny sizes: N = 24, a 10 s time limit)."""

import json

import numpy as np
import pytest

from evacgym.cli import main
from evacgym.training import train_door_control

BUILD_ENV = dict(layout="building", n_agents=24, time_limit=10.0)
HYPER = {"n_steps": 8, "batch_size": 16, "n_epochs": 1}


def _params(path):
    from stable_baselines3 import PPO

    return {k: v.detach().numpy().copy() for k, v in PPO.load(path, device="cpu").policy.state_dict().items()}


def test_layout_choices_are_the_registry_families_with_sliding_doors():
    from evacgym.sfm.families import families

    want = tuple(f.name for f in families() if f.sliding_doors)
    assert train_door_control.door_layouts() == want and "building" in want
    with pytest.raises(SystemExit):
        main(["train", "door-control", "--layout", "no-such-family", "--timesteps", "1"])


def test_checkpoint_holds_the_update_and_a_killed_training_resumes(tmp_path):
    kw = dict(n_envs=2, seed=3, hyper=HYPER, eval_freq=0, eval_episodes=1, progress=False, quiet=True)
    # reference: 16 control steps, uninterrupted
    short = train_door_control.train(tmp_path / "short", BUILD_ENV, timesteps=16, checkpoint_every=16, **kw)
    assert short["timesteps"] == 16
    # the same seed to 32 steps: its checkpoint at 16 is the policy after the first update
    out = tmp_path / "long"
    train_door_control.train(out, BUILD_ENV, timesteps=32, checkpoint_every=16, **kw)
    ck = out / "checkpoints" / "ppo_16_steps.zip"
    assert ck.is_file()
    a, b = _params(ck), _params(tmp_path / "short" / "model.zip")
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    # killed after that checkpoint: no model.zip / result.json; the rerun continues from step 16
    (out / "model.zip").unlink()
    (out / "result.json").unlink()
    res = train_door_control.train(out, BUILD_ENV, timesteps=32, checkpoint_every=16, **kw)
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["resumed_from"] == {"checkpoint": str(ck), "steps": 16}
    assert res["timesteps"] == 32


def test_cli_building_seeds_run_and_extend(tmp_path, capsys):
    args = ["train", "door-control", "--layout", "building", "--n-agents", "24", "--time-limit", "10",
            "--n-envs", "2", "--eval-freq", "0", "--eval-episodes", "1", "--checkpoint-every", "16",
            "--hyper", json.dumps(HYPER), "--no-progress", "--seeds", "0:0", "--out", str(tmp_path)]
    assert main([*args, "--timesteps", "16"]) == 0
    seed0 = tmp_path / "seed_0"
    cfg = json.loads((seed0 / "config.json").read_text())
    assert cfg["env"]["layout"] == "building" and cfg["resumed_from"] is None
    assert cfg["env"]["id"] == "evacgym/DoorControl-v2" and cfg["env"]["reading"] is None  # auto: not a paper layout
    # a longer budget continues the finished 16 steps (model.zip) instead of starting again
    assert main([*args, "--timesteps", "32"]) == 0
    cfg = json.loads((seed0 / "config.json").read_text())
    assert cfg["resumed_from"] == {"checkpoint": str(seed0 / "model.zip"), "steps": 16}
    assert json.loads((seed0 / "result.json").read_text())["timesteps"] == 32
    assert json.loads((tmp_path / "seeds.json").read_text())["runs"][0]["rc"] == 0
    # the same budget again: nothing left to train
    assert main([*args, "--timesteps", "32"]) == 0
    assert json.loads((seed0 / "config.json").read_text())["resumed_from"]["steps"] == 32
    capsys.readouterr()


def test_resume_point_prefers_the_newer_of_checkpoint_and_model(tmp_path):
    assert train_door_control.resume_point(tmp_path) is None
    (tmp_path / "checkpoints").mkdir()
    (tmp_path / "checkpoints" / "ppo_64_steps.zip").write_bytes(b"")
    (tmp_path / "checkpoints" / ".ppo_128_steps.tmp.zip").write_bytes(b"")  # a save in progress
    assert train_door_control.resume_point(tmp_path)[1] == 64
    (tmp_path / "model.zip").write_bytes(b"")
    (tmp_path / "result.json").write_text(json.dumps({"timesteps": 100}))
    assert train_door_control.resume_point(tmp_path) == (tmp_path / "model.zip", 100)
    (tmp_path / "result.json").write_text(json.dumps({"timesteps": 32}))
    assert train_door_control.resume_point(tmp_path)[1] == 64
