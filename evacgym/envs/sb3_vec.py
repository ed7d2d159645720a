"""Stable-Baselines3 ``VecEnv`` over a native batched vector env (needs the ``rl`` extra).

``to_sb3(gymnasium.make_vec("evacgym/DoorControl-v1", num_envs=8,
vectorization_mode="vector_entry_point"))`` gives a ``DummyVecEnv`` whose ``step_wait`` advances
all ``n`` scenes as one batch, with SB3's own semantics: same-step reset,
``infos[i]["terminal_observation"]`` and ``infos[i]["TimeLimit.truncated"]``, seeds from
``venv.seed(s)`` (env ``i`` gets ``s + i``). ``PPO("MlpPolicy", venv)`` trains on it directly;
wrap it in ``VecMonitor`` for episode statistics.
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv

from .vector import _NativeVectorEnv

__all__ = ["BatchedVecEnv", "to_sb3"]


class BatchedVecEnv(DummyVecEnv):
    """SB3's ``DummyVecEnv`` over the single envs of a native vector env, stepped as one batch."""

    def __init__(self, native: _NativeVectorEnv) -> None:
        if not isinstance(native, _NativeVectorEnv):
            raise TypeError(f"native must be an evacgym native vector env, got {type(native).__name__}")
        self.native = native
        super().__init__([lambda e=e: e for e in native.envs])

    def step_wait(self):
        results = self.native._step_many(list(range(self.num_envs)), [self.actions[i] for i in range(self.num_envs)])
        for i, (obs, reward, terminated, truncated, info) in enumerate(results):
            self.buf_rews[i] = reward
            self.buf_dones[i] = terminated or truncated
            info["TimeLimit.truncated"] = truncated and not terminated
            self.buf_infos[i] = info
            if self.buf_dones[i]:
                info["terminal_observation"] = obs
                obs, self.reset_infos[i] = self.envs[i].reset()
            self._save_obs(i, obs)
        return self._obs_from_buf(), np.copy(self.buf_rews), np.copy(self.buf_dones), [dict(i) for i in self.buf_infos]

    def close(self) -> None:
        self.native.close()


def to_sb3(native) -> BatchedVecEnv:
    """An SB3 ``VecEnv`` over ``native`` (the result of ``gymnasium.make_vec(...,
    vectorization_mode="vector_entry_point")``, wrappers allowed)."""
    return BatchedVecEnv(getattr(native, "unwrapped", native))
