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
    assert cfg["resumed_from"] == {"checkpoint": "checkpoints/ppo_16_steps.zip", "steps": 16}  # relative
    assert res["timesteps"] == 32
    # the wall time adds up both segments: the first one's to its checkpoint, then the second's
    side = json.loads((out / "checkpoints" / "ppo_16_steps.json").read_text())
    assert side["steps"] == 16 and 0 < side["wall_s"] < res["train_wall_s"]
    assert [seg["start"] for seg in cfg["segments"]] == [0, 16]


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
    assert cfg["resumed_from"] == {"checkpoint": "model.zip", "steps": 16}
    assert json.loads((seed0 / "result.json").read_text())["timesteps"] == 32
    assert json.loads((tmp_path / "seeds.json").read_text())["runs"][0] == {"seed": 0, "out": "seed_0", "rc": 0,
                                                                          "error": None}
    # the same budget again: nothing left to train; the model and its result are left as they are
    model = (seed0 / "model.zip").read_bytes()
    result = (seed0 / "result.json").read_text()
    config = (seed0 / "config.json").read_text()
    assert main([*args, "--timesteps", "32"]) == 0
    assert (seed0 / "model.zip").read_bytes() == model and (seed0 / "result.json").read_text() == result
    assert (seed0 / "config.json").read_text() == config  # no segment added for a run that trained nothing
    # --fresh removes what a rerun would resume from: it trains from step 0 again
    assert main([*args, "--timesteps", "16", "--fresh"]) == 0
    cfg = json.loads((seed0 / "config.json").read_text())
    assert cfg["resumed_from"] is None and [seg["start"] for seg in cfg["segments"]] == [0]
    assert json.loads((seed0 / "result.json").read_text())["timesteps"] == 16
    assert not list((seed0 / "checkpoints").glob("*.zip"))  # the old run's 16 and 32 are gone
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


def test_training_seeds_draw_disjoint_crowds_and_the_time_limit_is_terminal():
    """Env i of training seed s and env j of seed s' draw other crowds (a vector env hands env i the
    reset seed s + i, so keying on that would give env 1 of seed 0 the crowds of env 0 of seed 1); the
    env's time limit reaches the learner as a termination (its end cost is charged: no bootstrap)."""
    import gymnasium as gym

    import evacgym  # noqa: F401

    def crowds(seed, index, n=6):
        env = train_door_control._train_seeds_wrapper(
            gym.make(train_door_control.ENV_ID, **BUILD_ENV), seed, index=index)
        out = []
        for k in range(n):
            env.reset(seed=seed + index if k == 0 else None)
            out.append(env.unwrapped.sim_seed)
        env.close()
        return out

    draws = {(s, i): crowds(s, i) for s in (0, 1) for i in (0, 1)}
    assert draws[(0, 0)] == crowds(0, 0)  # a reseed restarts the same sequence
    flat = [c for v in draws.values() for c in v]
    assert len(set(flat)) == len(flat) and max(flat) < train_door_control.EVAL_SEED_BASE

    env = train_door_control._train_seeds_wrapper(
        gym.make(train_door_control.ENV_ID, **{**BUILD_ENV, "time_limit": 1.0}), 0)
    env.reset(seed=0)
    done = False
    while not done:
        _, _, terminated, truncated, info = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
        done = terminated or truncated
    assert terminated and not truncated and info["time_limit_reached"]
    env.close()


def test_resumed_evaluations_keep_their_history_and_schedule(tmp_path):
    """Killed after its checkpoint at 16 (evaluated at 8 and 16), the training resumes and evaluates at
    24 and 32: the history has all four, not only the last segment's."""
    kw = dict(n_envs=2, seed=1, hyper=HYPER, eval_freq=8, eval_episodes=1, progress=False, quiet=True)
    out = tmp_path / "run"
    train_door_control.train(out, BUILD_ENV, timesteps=16, checkpoint_every=16, **kw)
    with np.load(out / "eval" / "evaluations.npz") as ev:
        assert ev["timesteps"].tolist() == [8, 16]
    (out / "result.json").unlink()  # as if killed before the end: resume from the checkpoint at 16
    (out / "model.zip").unlink()
    train_door_control.train(out, BUILD_ENV, timesteps=32, checkpoint_every=16, **kw)
    with np.load(out / "eval" / "evaluations.npz") as ev:
        assert ev["timesteps"].tolist() == [8, 16, 24, 32]
