"""The tools RL people use: SB3 over the native vector env, Gymnasium's step limits and time-aware
wrappers, TorchRL's PettingZoo wrapper, skrl's env detection, and the trainers' torch threads."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import evacgym  # noqa: F401  (registers the ids)
from evacgym.envs.pedestrians import INFO_KEYS, parallel_env
from evacgym.envs.vector import DoorControlVectorEnv, VestibuleDesignVectorEnv
from evacgym.training import config as trainer_config

DOOR = dict(n_agents=10, dt=1e-3)
PEDS = dict(n_agents=4, dt=2e-4)


# ------------------------------------------------------------------ 1. to_sb3 and vector wrappers
def test_to_sb3_refuses_gymnasium_vector_wrappers_by_name():
    from evacgym.envs.sb3_vec import to_sb3

    venv = gym.make_vec("evacgym/DoorControl-v1", num_envs=2, vectorization_mode="vector_entry_point", **DOOR)
    wrapped = gym.wrappers.vector.NormalizeObservation(venv)
    with pytest.raises(TypeError, match=r"NormalizeObservation.*VecNormalize") as err:
        to_sb3(wrapped)
    assert "\n" not in str(err.value)
    with pytest.raises(TypeError, match="native"):
        to_sb3(gym.make_vec("evacgym/DoorControl-v1", num_envs=2, vectorization_mode="sync", **DOOR))
    venv.close()


def test_to_sb3_on_a_plain_native_env_steps_and_applies_the_step_limit():
    from evacgym.envs.sb3_vec import BatchedVecEnv, to_sb3

    native = gym.make_vec("evacgym/DoorControl-v1", num_envs=2, vectorization_mode="vector_entry_point",
                          max_episode_steps=3, **DOOR)
    venv = to_sb3(native)
    assert isinstance(venv, BatchedVecEnv) and venv.native is native
    venv.seed(0)
    first = venv.reset()
    assert first.shape == (2, 8)
    for step in range(1, 7):
        obs, rewards, dones, infos = venv.step(np.ones((2, 1), dtype=np.float32))
        assert dones.all() == (step % 3 == 0) and dones.any() == (step % 3 == 0)  # 10 agents need > 1.5 s
        if step % 3 == 0:
            assert all(i["TimeLimit.truncated"] for i in infos)
            assert all(i["terminal_observation"].shape == (8,) for i in infos)
    venv.reset()  # SB3's own reset also restarts the step counts
    for _ in range(2):
        _, _, dones, _ = venv.step(np.ones((2, 1), dtype=np.float32))
        assert not dones.any()
    venv.close()


# ------------------------------------------------------------------ 2. step limits
def _rollout(venv, steps: int) -> list[tuple]:
    venv.reset(seed=4)
    out = []
    for _ in range(steps):
        o, r, te, tr, info = venv.step(np.ones((2, 1), dtype=np.float32))
        out.append((o, r, te, tr, info))
    return out


def test_native_max_episode_steps_is_syncs_time_limit():
    kw = dict(num_envs=2, max_episode_steps=2, **DOOR)
    nat = gym.make_vec("evacgym/DoorControl-v1", vectorization_mode="vector_entry_point", **kw)
    syn = gym.make_vec("evacgym/DoorControl-v1", vectorization_mode="sync", **kw)
    assert isinstance(nat.unwrapped, DoorControlVectorEnv) and nat.unwrapped.max_episode_steps == 2
    a, b = _rollout(nat, 7), _rollout(syn, 7)
    flags = [bool(x[3].all()) for x in a]
    assert flags == [False, True, False, False, True, False, False]  # truncated at 2, autoreset on the 3rd
    for x, y in zip(a, b):
        for u, v in zip(x[:4], y[:4]):
            assert np.array_equal(u, v)
    nat.close()
    syn.close()


def test_registered_limit_reaches_the_native_env_and_minus_one_removes_it():
    assert gym.spec("evacgym/DoorControl-v1").max_episode_steps == evacgym.DOOR_CONTROL_STEPS == 240
    assert gym.spec("evacgym/DoorControl-v0").max_episode_steps == 240
    env = gym.make("evacgym/DoorControl-v1").unwrapped
    assert trainer_config.episode_steps(env) == 240  # the env's own default length: 120 s / 0.5 s
    nat = gym.make_vec("evacgym/DoorControl-v1", num_envs=1, vectorization_mode="vector_entry_point", **DOOR)
    assert nat.unwrapped.max_episode_steps == 240
    assert DoorControlVectorEnv(1, max_episode_steps=-1, **DOOR).max_episode_steps is None
    assert VestibuleDesignVectorEnv(1, n_agents=10).max_episode_steps is None
    for bad in (0, -2, 2.5, True, "5"):
        with pytest.raises(ValueError, match="max_episode_steps"):
            DoorControlVectorEnv(1, max_episode_steps=bad, **DOOR)


def test_time_aware_observation_wraps_door_control():
    for normalize, one in ((False, 1.0), (True, 1 / 240)):  # steps, or steps / max_episode_steps
        env = gym.wrappers.TimeAwareObservation(gym.make("evacgym/DoorControl-v1", n_agents=10),
                                                normalize_time=normalize)
        obs, _ = env.reset(seed=0)
        assert obs.shape == (9,) and obs[-1] == 0.0
        obs, *_ = env.step(np.ones(1, dtype=np.float32))
        assert obs[-1] == pytest.approx(one)
        assert env.observation_space.contains(obs)
        env.close()


def test_make_env_does_not_let_the_registered_limit_cut_a_longer_time_limit():
    cfg = {"env": {"id": "evacgym/DoorControl-v1", "n_agents": 10, "time_limit": 150.0}}
    env = trainer_config.make_env(cfg)
    assert env.spec.max_episode_steps == 300 == trainer_config.episode_steps(env)
    short = trainer_config.make_env({"env": {"id": "evacgym/DoorControl-v1", "n_agents": 10, "time_limit": 10.0}})
    assert short.spec.max_episode_steps == 240  # the env's own limit ends it first
    env.close()
    short.close()


# ------------------------------------------------------------------ 3. one info key set (TorchRL)
def test_pedestrian_info_keys_are_the_same_from_reset_to_the_end():
    env = parallel_env(**PEDS)
    _, infos = env.reset(seed=3)
    assert set(infos) == set(env.possible_agents)
    seen = [infos]
    left = 0
    while env.agents:
        _, _, term, _, infos = env.step({a: np.array([0.0, 1.0], dtype=np.float32) for a in env.agents})
        seen.append(infos)
        left += sum(term.values())
    assert left == 4  # every pedestrian left, so t_evac was set for each
    for infos in seen:
        for a, info in infos.items():
            assert tuple(info) == INFO_KEYS, (a, info)
    first = seen[0]["pedestrian_0"]
    assert first["r_evac"] == first["r_time"] == first["r_overlap"] == first["t_evac"] == 0.0


def test_torchrl_pettingzoo_wrapper_runs_a_rollout_through_departures():
    import torch
    from torchrl.envs import PettingZooWrapper

    env = PettingZooWrapper(parallel_env(**PEDS), use_mask=True, done_on_any=False, categorical_actions=False,
                            seed=0)

    def sfm(td):  # the engine's pedestrian: heading 0, full speed
        td["pedestrian", "action"] = torch.tensor([[0.0, 1.0]] * 4)
        return td

    td = env.rollout(200, policy=sfm, break_when_any_done=True)
    mask = td["next", "pedestrian", "mask"]
    assert mask[0].all() and not mask[-1].any()  # all four left, one by one, within the rollout
    assert bool(td["next", "done"][-1]) and not td["next", "done"][:-1].any()
    t_evac = td["next", "pedestrian", "info", "t_evac"]
    assert (t_evac[0] == 0).all()
    departed = td["next", "pedestrian", "terminated"].squeeze(-1) & ~torch.cat([torch.zeros_like(mask[:1]), ~mask[:-1]])
    assert (t_evac[departed] > 0).all() and int(departed.sum()) == 4  # set on the step each one left


# ------------------------------------------------------------------ 4. skrl detects the native env
def test_skrl_wrap_env_detects_the_native_vector_env():
    import torch
    from skrl.envs.wrappers.torch import wrap_env
    from skrl.envs.wrappers.torch.gymnasium_envs import GymnasiumWrapper

    venv = gym.make_vec("evacgym/DoorControl-v1", num_envs=2, vectorization_mode="vector_entry_point", **DOOR)
    env = wrap_env(venv)  # wrapper="auto": skrl reads the direct base classes
    assert gym.vector.VectorEnv in type(venv).__bases__
    assert isinstance(env, GymnasiumWrapper) and env.num_envs == 2
    assert env.observation_space == venv.single_observation_space
    obs, _ = env.reset()
    assert tuple(obs.shape) == (2, 8)
    obs, reward, terminated, truncated, _ = env.step(torch.zeros(2, 1))
    assert tuple(obs.shape) == (2, 8) and tuple(reward.shape) == (2, 1) and torch.isfinite(reward).all()
    env.close()


# ------------------------------------------------------------------ 5. torch threads
def test_setup_torch_defaults_to_one_thread_and_honours_the_variable_and_the_argument(monkeypatch):
    import torch

    before = torch.get_num_threads()
    try:
        monkeypatch.delenv(trainer_config.TORCH_THREADS_ENV, raising=False)
        torch.set_num_threads(2)
        assert trainer_config.setup_torch() == trainer_config.DEFAULT_TORCH_THREADS == 1
        assert torch.get_num_threads() == 1
        monkeypatch.setenv(trainer_config.TORCH_THREADS_ENV, "2")
        assert trainer_config.setup_torch() == 2 and torch.get_num_threads() == 2
        assert trainer_config.setup_torch(1) == 1 and torch.get_num_threads() == 1  # the argument wins
        monkeypatch.setenv(trainer_config.TORCH_THREADS_ENV, "many")
        with pytest.raises(ValueError, match="EVACGYM_TORCH_THREADS must be an integer"):
            trainer_config.setup_torch()
        for bad in (0, 2.0, True):
            with pytest.raises(ValueError, match="torch_threads must be an integer"):
                trainer_config.setup_torch(bad)
    finally:
        torch.set_num_threads(before)


@pytest.mark.parametrize("module", ["train_design", "train_door_control", "train_pedestrians"])
def test_trainers_take_torch_threads_from_the_cli(module):
    import argparse
    import importlib

    mod = importlib.import_module(f"evacgym.training.{module}")
    p = argparse.ArgumentParser()
    mod.add_arguments(p)
    assert p.parse_args([]).torch_threads is None  # so setup_torch applies its default
    assert p.parse_args(["--torch-threads", "3"]).torch_threads == 3
