"""Training scripts run end to end on a tiny budget; saved models load and act; runs resume."""

import json

import gymnasium as gym
import numpy as np
import pytest

import evacgym  # noqa: F401
from evacgym.cli import main
from evacgym.training import train_design, train_door_control

DESIGN_ENV = dict(n_agents=20, dt=5e-4, time_limit=30.0, k=1, seed_pool=8)
DOOR_ENV = dict(layout="one-door", d=4.0, w=14.0, n_agents=20, dt=5e-4, time_limit=10.0)


@pytest.mark.parametrize("algo,hyper", [("ppo", {"n_steps": 4, "batch_size": 8}),
                                        ("sac", {"learning_starts": 4, "batch_size": 8, "gradient_steps": 1})])
def test_train_design_end_to_end_and_resume(tmp_path, algo, hyper):
    from stable_baselines3 import PPO, SAC

    out = tmp_path / algo
    res = train_design.train(out, DESIGN_ENV, algo=algo, timesteps=8, n_envs=2, seed=1, hyper=hyper, eval_freq=4,
                             eval_episodes=2, checkpoint_every=4, progress=False, quiet=True)
    assert res["timesteps"] == 8 and res["simulations"] == 8
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["algo"] == algo and cfg["resumed_from"] is None
    assert not set(cfg["eval_seeds"]) & set(range(DESIGN_ENV["seed_pool"]))  # held out
    assert (out / "best" / "best_model.zip").exists() and (out / "eval" / "evaluations.npz").exists()
    assert train_design.latest_checkpoint(out / "checkpoints", algo)[1] == 8
    model = (PPO if algo == "ppo" else SAC).load(out / "model.zip")
    env = gym.make(**cfg["env"])  # the env it trained on (train_design.ENV_ID, the reading recorded)
    assert cfg["env"]["id"] == train_design.ENV_ID and cfg["env"]["reading"] == env.unwrapped.reading == "exit-slip"
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(np.asarray(action, dtype=np.float32))
    d, w = env.unwrapped.design_from_action(action)
    assert (d, w) == pytest.approx((res["design"]["d"], res["design"]["w"]))
    # resume: 8 more steps (one PPO rollout) on top of the checkpoint at 8
    res2 = train_design.train(out, DESIGN_ENV, algo=algo, timesteps=16, n_envs=2, seed=1, hyper=hyper, eval_freq=4,
                              eval_episodes=2, checkpoint_every=4, progress=False, quiet=True)
    assert res2["timesteps"] == 16
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["resumed_from"]["steps"] == 8
    with pytest.raises(ValueError, match="cannot resume"):
        train_design.train(out, DESIGN_ENV, algo=algo, timesteps=24, n_envs=2, seed=2, hyper=hyper, eval_freq=0,
                           progress=False, quiet=True)


def test_train_door_control_end_to_end(tmp_path):
    from stable_baselines3 import PPO

    from evacgym.agents.door_controllers import PolicyController, run_episode

    out = tmp_path / "door"
    res = train_door_control.train(out, DOOR_ENV, timesteps=16, n_envs=2, seed=0,
                                   hyper={"n_steps": 8, "batch_size": 16, "n_epochs": 2}, eval_freq=8,
                                   eval_episodes=1, checkpoint_every=8, progress=False, quiet=True)
    assert res["timesteps"] == 16
    assert res["heldout"]["ppo"]["n"] == 1
    model = PPO.load(out / "model.zip")
    env = gym.make("evacgym/DoorControl-v2", **DOOR_ENV)
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(np.asarray(action, dtype=np.float32))
    from evacgym.training.config import env_kwargs_of

    trained = env_kwargs_of(json.loads((out / "config.json").read_text()))  # the env it trained on
    assert trained["reading"] == env.unwrapped.reading == "exit-slip"  # a paper layout: the paper's reading
    ep = run_episode(trained, PolicyController(str(out / "model.zip")), 1_000_000)
    assert ep == res["heldout"]["episodes"][0]


def test_cli_train_design_help_and_run(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["train", "design", "--help"])
    assert "--algo" in capsys.readouterr().out
    rc = main(["train", "design", "--algo", "ppo", "--n-agents", "20", "--dt", "5e-4", "--time-limit", "30",
               "--seed-pool", "8", "--timesteps", "4", "--n-envs", "2", "--eval-freq", "0", "--no-progress",
               "--hyper", '{"n_steps": 2, "batch_size": 4, "n_epochs": 1}', "--out", str(tmp_path / "cli")])
    out = capsys.readouterr().out
    assert rc == 0 and "config:" in out and "held-out reward" in out
    assert (tmp_path / "cli" / "config.json").exists()
    assert main(["train", "design", "--hyper", "[1]", "--out", str(tmp_path / "x")]) == 2
