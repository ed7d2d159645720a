"""Trainers: defaults match the envs (dt = the engine's DEFAULT_DT), one config.json schema that rebuilds
the env, a truthful resumed summary, and pedestrians checkpoints."""

import argparse
import json

import gymnasium as gym
import pytest

import evacgym  # noqa: F401 - registers the envs
from evacgym.cli import main
from evacgym.sfm import DEFAULT_DT
from evacgym.sfm.readings import PAPER_READING
from evacgym.training import config as trainer_config
from evacgym.training import train_design, train_door_control, train_pedestrians

DESIGN_ENV = dict(n_agents=20, time_limit=30.0, k=1, seed_pool=8)  # no dt: the env's default
DOOR_ENV = dict(layout="one-door", d=4.0, w=14.0, n_agents=20, time_limit=10.0)


def _parse(add_arguments, argv=()):
    p = argparse.ArgumentParser()
    add_arguments(p)
    return p.parse_args(list(argv))


@pytest.mark.parametrize("module", [train_design, train_door_control, train_pedestrians])
def test_cli_dt_default_is_the_env_default(module):
    args = _parse(module.add_arguments)
    assert args.dt is None
    kwargs = (train_pedestrians._env_kwargs(args) if module is train_pedestrians else module.env_kwargs_from(args))
    assert "dt" not in kwargs  # so the env applies its default


def _check_schema(cfg: dict, env_id: str, algo: str) -> None:
    assert cfg["env"]["id"] == env_id and cfg["algo"] == algo and isinstance(cfg["hyper"], dict)
    assert {"timesteps", "n_envs", "seed", "versions"} <= set(cfg)


def test_design_config_rebuilds_the_env(tmp_path):
    out = tmp_path / "design"
    train_design.train(out, DESIGN_ENV, algo="ppo", timesteps=4, n_envs=2, seed=1,
                       hyper={"n_steps": 2, "batch_size": 4, "n_epochs": 1}, eval_freq=0, checkpoint_every=4,
                       progress=False, quiet=True)
    cfg = json.loads((out / "config.json").read_text())
    _check_schema(cfg, "evacgym/VestibuleDesign-v1", "ppo")
    assert cfg["env"]["dt"] == DEFAULT_DT and cfg["env"]["n_agents"] == 20
    env = gym.make(**cfg["env"])
    u = env.unwrapped
    assert (u.dt, u.n_agents, u.time_limit, u.k, u.seed_pool) == (DEFAULT_DT, 20, 30.0, 1, 8)
    assert u.reading == PAPER_READING  # the id's reading (VestibuleDesign-v1)
    env.close()
    assert trainer_config.make_env(cfg).unwrapped.n_agents == 20


def test_door_control_config_rebuilds_the_env(tmp_path):
    out = tmp_path / "door"
    train_door_control.train(out, {**DOOR_ENV, "reward": "evacuated"}, timesteps=8, n_envs=1, seed=0,
                             hyper={"n_steps": 8, "batch_size": 8, "n_epochs": 1}, eval_freq=0, eval_episodes=1,
                             checkpoint_every=8, progress=False, quiet=True)
    cfg = json.loads((out / "config.json").read_text())
    _check_schema(cfg, "evacgym/DoorControl-v2", "ppo")
    env = gym.make(**cfg["env"])
    u = env.unwrapped
    assert (u.dt, u.w, u.n_agents, u.reward_kind) == (DEFAULT_DT, 14.0, 20, "evacuated")
    assert cfg["env"]["reading"] == u.reading == PAPER_READING  # recorded: the paper's layout, the paper's reading
    env.close()
    # a default made explicit: the reward is recorded even when it was not given
    out2 = tmp_path / "door2"
    train_door_control.train(out2, DOOR_ENV, timesteps=8, n_envs=1, seed=0,
                             hyper={"n_steps": 8, "batch_size": 8, "n_epochs": 1}, eval_freq=0, eval_episodes=1,
                             checkpoint_every=8, progress=False, quiet=True)
    cfg2 = json.loads((out2 / "config.json").read_text())
    assert cfg2["env"]["reward"] == "time" and cfg2["env"]["dt"] == DEFAULT_DT


def test_pedestrians_config_rebuilds_the_env_and_checkpoints_are_written(tmp_path, capsys):
    from stable_baselines3 import PPO

    out = tmp_path / "ped"
    # the default --checkpoint-every (5000 transitions) is more than this run: a checkpoint is still written
    rc = main(["train", "pedestrians", "--out", str(out), "--n-agents", "10", "--timesteps", "320",
               "--n-steps", "32", "--batch-size", "160", "--n-epochs", "1", "--max-cycles", "100",
               "--eval-seeds", "0", "--no-progress"])
    assert rc == 0
    capsys.readouterr()
    cfg = json.loads((out / "config.json").read_text())
    _check_schema(cfg, "evacgym/Pedestrians-v0", "ppo")
    assert cfg["checkpoint_every"] == 5000
    kwargs = trainer_config.env_kwargs_of(cfg)
    from evacgym.envs.pedestrians import parallel_env

    env = parallel_env(**kwargs)
    assert (env.n_agents, env.max_cycles, env.dt) == (10, 100, DEFAULT_DT)
    assert trainer_config.make_env(cfg).n_agents == 10
    ckpts = sorted(p.name for p in (out / "checkpoints").glob("*.zip"))
    assert ckpts == [f"{train_pedestrians.CHECKPOINT_PREFIX}_320_steps.zip"]
    model = PPO.load(out / "checkpoints" / ckpts[0], device="cpu")
    assert model.num_timesteps == 320


def test_resumed_design_run_reports_simulations_now_and_in_total(tmp_path, capsys):
    out = tmp_path / "resume"
    argv = ["train", "design", "--algo", "ppo", "--n-agents", "20", "--time-limit", "30", "--seed-pool", "8",
            "--k", "2", "--n-envs", "2", "--eval-freq", "0", "--checkpoint-every", "4", "--no-progress",
            "--hyper", '{"n_steps": 2, "batch_size": 4, "n_epochs": 1}', "--out", str(out)]
    assert main(argv + ["--timesteps", "4"]) == 0
    first = capsys.readouterr().out
    assert "4 env steps and 8 training simulations in this run" in first
    assert main(argv + ["--timesteps", "8"]) == 0
    text = capsys.readouterr().out
    assert "4 env steps and 8 training simulations in this run" in text
    assert "resumed at 4" in text and "8 env steps and 16 simulations in total" in text
    res = json.loads((out / "result.json").read_text())
    assert (res["simulations_run"], res["simulations_total"], res["resumed_from_steps"]) == (8, 16, 4)


def test_resume_conflict_reads_the_former_schema():
    old = {"env_id": "evacgym/DoorControl-v1", "env_kwargs": {"n_agents": 20}, "seed": 1}
    new = {"env": trainer_config.env_section("evacgym/DoorControl-v1", {"n_agents": 20}), "seed": 1}
    assert trainer_config.resume_conflict(old, new, ("env", "seed")) is None
    assert trainer_config.resume_conflict(old, {**new, "seed": 2}, ("env", "seed")) == "seed"
    with pytest.raises(ValueError, match="id"):
        trainer_config.env_section("evacgym/DoorControl-v1", {"id": 3})
    with pytest.raises(ValueError, match="env"):
        trainer_config.make_env({"algo": "ppo"})
