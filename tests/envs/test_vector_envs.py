"""Native vector envs: Gymnasium's vector API and autoreset, the same numbers as SyncVectorEnv,
and an SB3 VecEnv that PPO trains on."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from gymnasium.utils.env_checker import data_equivalence

import evacgym  # noqa: F401  (registers the ids)
from evacgym.envs.vector import DoorControlVectorEnv, VestibuleDesignVectorEnv


def _infos_equal(a: dict, b: dict) -> bool:
    """Gymnasium's own comparison of nested env data (Gymnasium has no vector-env checker)."""
    return data_equivalence(a, b, exact=True)


@pytest.mark.parametrize("env_id", ["evacgym/DoorControl-v1", "evacgym/DoorControl-v0"])
def test_door_control_native_equals_sync_through_autoresets(env_id):
    kw = dict(n_agents=30)
    nat = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point", **kw)
    syn = gym.make_vec(env_id, num_envs=3, vectorization_mode="sync", **kw)
    assert isinstance(nat.unwrapped, DoorControlVectorEnv)
    assert nat.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    o1, i1 = nat.reset(seed=5)
    o2, i2 = syn.reset(seed=5)
    assert np.array_equal(o1, o2) and _infos_equal(i1, i2)
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(40):
        a = rng.uniform(-1, 1, nat.action_space.shape).astype(np.float32)
        r1, r2 = nat.step(a), syn.step(a)
        for x, y in zip(r1[:4], r2[:4]):
            assert np.array_equal(x, y)
        assert _infos_equal(r1[4], r2[4])
        assert nat.observation_space.contains(r1[0])
        ends += int(r1[2].sum() + r1[3].sum())
    assert ends >= 2  # episodes ended and were reset on the next step
    nat.close()
    syn.close()


@pytest.mark.parametrize("layout, kw", [
    ("two-door", dict(initial_opening=[0.1, 0.7], n_agents=40)),
    ("building", dict(initial_opening=0.4, n_agents=24)),  # routing="field"
])
def test_door_control_native_on_threads_equals_sync_with_doors_moving(layout, kw):
    """Whole env steps on two threads (leaf moves, chunks, observation in the batch's threads):
    the observations, rewards and infos of SyncVectorEnv, bit for bit, while the leaves move."""
    nat = DoorControlVectorEnv(3, threads=2, layout=layout, **kw)
    syn = gym.make_vec("evacgym/DoorControl-v1", num_envs=3, vectorization_mode="sync", layout=layout, **kw)
    o1, i1 = nat.reset(seed=11)
    o2, i2 = syn.reset(seed=11)
    assert np.array_equal(o1, o2) and _infos_equal(i1, i2)
    rng = np.random.default_rng(4)
    moves = 0
    for _ in range(8):
        a = rng.uniform(-1, 1, nat.action_space.shape).astype(np.float32)
        r1, r2 = nat.step(a), syn.step(a)
        for x, y in zip(r1[:4], r2[:4]):
            assert np.array_equal(x, y)
        assert _infos_equal(r1[4], r2[4])
        moves += int(np.any(r1[4]["openings"] != i1["openings"]))
        i1 = r1[4]
    assert moves >= 4  # the leaves moved on most steps
    nat.close()
    syn.close()


def test_door_control_native_error_of_one_env_is_raised():
    """An env whose step fails raises from the vector step (the batch's threads hand it over)."""
    nat = DoorControlVectorEnv(2, threads=2, n_agents=10)
    nat.reset(seed=0)

    def boom(action):
        raise RuntimeError("env 1 failed")

    nat.envs[1].step = boom
    with pytest.raises(RuntimeError, match="env 1 failed"):
        nat.step(np.zeros((2, 1), dtype=np.float32))
    nat.close()


def test_design_native_equals_sync():
    kw = dict(n_agents=30, k=2, seed_pool=4, time_limit=60.0)
    nat = gym.make_vec("evacgym/VestibuleDesign-v0", num_envs=2, vectorization_mode="vector_entry_point", **kw)
    syn = gym.make_vec("evacgym/VestibuleDesign-v0", num_envs=2, vectorization_mode="sync", **kw)
    assert isinstance(nat.unwrapped, VestibuleDesignVectorEnv)
    assert np.array_equal(nat.reset(seed=1)[0], syn.reset(seed=1)[0])
    for a in ([[0.2, -0.4], [0.9, 0.1]], [[0.0, 0.0], [0.0, 0.0]], [[-0.5, 0.5], [0.3, 0.3]]):
        a = np.array(a, dtype=np.float32)
        r1, r2 = nat.step(a), syn.step(a)
        for x, y in zip(r1[:4], r2[:4]):
            assert np.array_equal(x, y)


def test_bad_arguments():
    with pytest.raises(ValueError, match="num_envs"):
        DoorControlVectorEnv(0)
    with pytest.raises(ValueError, match="parallel"):
        DoorControlVectorEnv(2, parallel=True)
    with pytest.raises(RuntimeError, match="reset"):
        DoorControlVectorEnv(2, n_agents=10).step(np.zeros((2, 1), dtype=np.float32))


def test_sb3_vecenv_adapter_trains_ppo_and_matches_dummyvecenv():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

    from evacgym.envs.door_control import DoorControlEnv
    from evacgym.envs.sb3_vec import to_sb3

    kw = dict(n_agents=20)
    venv = to_sb3(gym.make_vec("evacgym/DoorControl-v1", num_envs=2, vectorization_mode="vector_entry_point", **kw))
    ref = DummyVecEnv([lambda: DoorControlEnv(**kw) for _ in range(2)])
    venv.seed(3)
    ref.seed(3)
    assert np.array_equal(venv.reset(), ref.reset())
    rng = np.random.default_rng(1)
    dones = 0
    for _ in range(30):
        a = rng.uniform(-1, 1, (2,) + venv.action_space.shape).astype(np.float32)
        o1, r1, d1, i1 = venv.step(a)
        o2, r2, d2, i2 = ref.step(a)
        assert np.array_equal(o1, o2) and np.array_equal(r1, r2) and np.array_equal(d1, d2)
        for x, y in zip(i1, i2):
            if "terminal_observation" in y:
                assert np.array_equal(x["terminal_observation"], y["terminal_observation"])
                assert x["TimeLimit.truncated"] == y["TimeLimit.truncated"]
        dones += int(d1.sum())
    assert dones >= 1
    mon = VecMonitor(venv)
    model = PPO("MlpPolicy", mon, n_steps=16, batch_size=16, n_epochs=1, seed=0)
    model.learn(total_timesteps=32)
    assert model.num_timesteps >= 32
    mon.close()
