"""Stable-Baselines3 ``VecEnv`` over a native batched vector env (needs the ``rl`` extra).

``to_sb3(gymnasium.make_vec("evacgym/DoorControl-v2", num_envs=8,
vectorization_mode="vector_entry_point"))`` gives a ``DummyVecEnv`` whose ``step_wait`` advances
all ``n`` scenes as one batch, with SB3's own semantics: same-step reset,
``infos[i]["terminal_observation"]`` and ``infos[i]["TimeLimit.truncated"]``, seeds from
``venv.seed(s)`` (env ``i`` gets ``s + i``), the native env's ``max_episode_steps``.
``PPO("MlpPolicy", venv)`` trains on it directly; wrap it in ``VecMonitor`` for episode statistics.

Gymnasium *vector wrappers* (``gymnasium.wrappers.vector.NormalizeObservation``, ...) are refused
(``TypeError``): the adapter steps the scenes itself with SB3's same-step reset, which Gymnasium's
``NEXT_STEP`` wrappers cannot see, so they would be skipped silently. Use SB3's own ``VecEnv``
wrappers on the result instead (``VecNormalize``, ``VecMonitor``, ``VecFrameStack``, ...).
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

    def reset(self):
        obs = super().reset()  # resets every single env itself (seeds and options of SB3's seed()/set_options())
        self.native._elapsed[:] = 0
        return obs

    def step_wait(self):
        results = self.native._step_envs(list(range(self.num_envs)), [self.actions[i] for i in range(self.num_envs)])
        for i, (obs, reward, terminated, truncated, info) in enumerate(results):
            self.buf_rews[i] = reward
            self.buf_dones[i] = terminated or truncated
            info["TimeLimit.truncated"] = truncated and not terminated
            self.buf_infos[i] = info
            if self.buf_dones[i]:
                info["terminal_observation"] = obs
                obs, self.reset_infos[i] = self.native._reset_env(i)
            self._save_obs(i, obs)
        return self._obs_from_buf(), np.copy(self.buf_rews), np.copy(self.buf_dones), [dict(i) for i in self.buf_infos]

    def close(self) -> None:
        self.native.close()


def _wrapper_names(env) -> list[str]:
    names = []
    while env is not getattr(env, "unwrapped", env):
        names.append(type(env).__name__)
        env = env.env
    return names


def to_sb3(native) -> BatchedVecEnv:
    """An SB3 ``VecEnv`` over ``native``, the unwrapped result of ``gymnasium.make_vec(...,
    vectorization_mode="vector_entry_point")``.

    Raises:
        TypeError: ``native`` is wrapped in Gymnasium vector wrappers (they would be skipped: use
            SB3's ``VecNormalize``/``VecMonitor``/... on the result), or is not a native vector env.
    """
    wrappers = _wrapper_names(native)
    if wrappers:
        raise TypeError(f"to_sb3: native must be an unwrapped evacgym native vector env, got it inside Gymnasium vector "
                        f"wrapper(s) {wrappers} (SB3 steps the scenes itself and would skip them): pass "
                        f"venv.unwrapped and wrap the result in SB3's VecNormalize/VecMonitor/... instead")
    return BatchedVecEnv(native)
