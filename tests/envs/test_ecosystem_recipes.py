"""The envs with their users' tools: PettingZoo + SuperSuit + SB3 (the documented recipe),
SB3's VecMonitor / evaluate_policy on the Pedestrians adapter, Gymnasium's RecordVideo."""

from __future__ import annotations

import numpy as np
import pytest

import evacgym  # noqa: F401  (registers the envs)


def test_supersuit_recipe_trains_ppo(monkeypatch):
    """docs/pedestrians.md's recipe, verbatim but small: black_death_v3 -> pettingzoo_env_to_vec_env_v1
    -> concat_vec_envs_v1(base_class="stable_baselines3") -> PPO("MlpPolicy").learn, over several
    whole episodes (every agent leaves, the vector env resets the evacuation)."""
    ss = pytest.importorskip("supersuit")
    sb3 = pytest.importorskip("stable_baselines3")
    from evacgym.envs.pedestrians import PedestrianEvacuationEnv, parallel_env

    resets = []
    orig = PedestrianEvacuationEnv.reset
    monkeypatch.setattr(PedestrianEvacuationEnv, "reset",
                        lambda self, seed=None, options=None: resets.append(self.sim is not None and not self.agents)
                        or orig(self, seed, options))
    env = parallel_env(n_agents=6, dt=5e-4, max_cycles=20)
    venv = ss.black_death_v3(env)
    venv = ss.pettingzoo_env_to_vec_env_v1(venv)
    venv = ss.concat_vec_envs_v1(venv, 2, num_cpus=0, base_class="stable_baselines3")
    model = sb3.PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, verbose=0)
    model.learn(total_timesteps=600)  # 600 agent-steps = 50 vector steps of 12 slots
    assert model.num_timesteps >= 600
    assert sum(resets) >= 3  # episodes ended (all agents out, or truncated at 20 cycles) and restarted
    obs = venv.reset()
    assert obs.shape == (12, env.obs_dim) and np.isfinite(obs).all()
    venv.close()


def _adapter_episodes(n_agents: int = 6):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.vec_env import VecMonitor

    from evacgym.training.train_pedestrians import make_vec_env

    raw = make_vec_env(n_envs=1, seed=0, n_agents=n_agents, dt=5e-4, max_cycles=80)
    venv = VecMonitor(raw)
    venv.reset()
    episodes, returns = [], np.zeros(n_agents)
    rng = np.random.default_rng(0)
    while raw._episode == [1]:
        obs, rew, dones, infos = venv.step(rng.uniform(-1, 1, (n_agents, 2)).astype(np.float32))
        returns += rew
        episodes += [inf["episode"] for inf in infos if "episode" in inf]
    return episodes, returns


def test_vecmonitor_counts_one_episode_per_pedestrian():
    episodes, returns = _adapter_episodes()
    assert len(episodes) == 6  # one per pedestrian of the one evacuation
    assert all(e["l"] >= 1 for e in episodes)
    assert sum(e["r"] for e in episodes) == pytest.approx(float(returns.sum()), rel=1e-5, abs=1e-5)


def test_record_video_writes_an_mp4(tmp_path):
    pytest.importorskip("moviepy")
    import gymnasium as gym

    env = gym.make("evacgym/DoorControl-v1", n_agents=20, time_limit=4.0, render_mode="rgb_array")
    env = gym.wrappers.RecordVideo(env, str(tmp_path / "videos"), episode_trigger=lambda e: True, disable_logger=True)
    env.reset(seed=0)
    done, steps = False, 0
    while not done:
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        done, steps = term or trunc, steps + 1
    env.close()
    videos = sorted((tmp_path / "videos").glob("*.mp4"))
    assert steps >= 2 and len(videos) == 1 and videos[0].stat().st_size > 1000
    assert videos[0].read_bytes()[4:8] == b"ftyp"  # an MP4 container


def test_registries_are_as_the_readme_says():
    """README: the two Gymnasium envs are in Gymnasium's registry, Pedestrians only in PettingZoo's."""
    import gymnasium
    import pettingzoo

    reg = gymnasium.envs.registration.registry
    assert "evacgym/VestibuleDesign-v1" in reg and "evacgym/DoorControl-v2" in reg  # the paper's reading
    assert "evacgym/VestibuleDesign-v0" in reg and "evacgym/DoorControl-v1" in reg  # the engine's options
    assert "evacgym/Pedestrians-v0" not in reg
    assert "evacgym/Pedestrians-v0" in pettingzoo.parallel_registry
    assert "evacgym/Pedestrians-v0" in pettingzoo.aec_registry
