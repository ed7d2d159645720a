"""Native vector environments: ``n`` scenes stepped by one batched engine call.

``gymnasium.make_vec("evacgym/DoorControl-v2", num_envs=n, vectorization_mode="vector_entry_point")``
returns a :class:`DoorControlVectorEnv`; the same for ``evacgym/VestibuleDesign-v1``
(:class:`VestibuleDesignVectorEnv`). Each holds ``n`` ordinary single envs and advances their
simulations together (:class:`evacgym.sfm.batch.Batch`: in this process, on ``threads`` threads,
no pickling), so the observations, rewards and infos are exactly those of ``n`` separate envs
with the same seeds (``SyncVectorEnv``), only faster. The door control env runs whole env steps
on the threads (``Batch.map``): its leaf moves, engine chunks and observation are compiled code
that releases the GIL (:func:`evacgym.envs._doors.run_interval`, :func:`evacgym.sfm.measure.observe`).

Semantics are Gymnasium's own vector envs':

* ``reset(seed=s)`` seeds env ``i`` with ``s + i`` (a list gives one seed per env); ``options`` go to
  every env.
* Autoreset ``NEXT_STEP`` (``metadata["autoreset_mode"]``): the step after an env terminated or was
  truncated resets it instead of stepping it (its reward is 0, its flags False, its info the reset
  info).
* ``info`` is a dict of arrays with a boolean ``_key`` mask per key, as ``SyncVectorEnv`` builds it
  (nested dicts are nested).
* ``max_episode_steps`` is ``gymnasium.make``'s: an env is truncated after that many steps since its
  reset (``truncated=True``, as ``TimeLimit`` does, also on a step that terminated), then autoreset as
  above. ``gymnasium.make_vec`` passes the registered limit (``DoorControl-v*``: 240 steps, the
  default 120 s at 0.5 s per step) unless given; ``None`` or ``-1``: no step limit.

The concrete classes name :class:`gymnasium.vector.VectorEnv` among their direct bases, so that
libraries that detect an env by its direct base classes (skrl's ``wrap_env``) see a Gymnasium
vector env.

For Stable-Baselines3, :func:`evacgym.envs.sb3_vec.to_sb3` turns one into an SB3 ``VecEnv``.
"""

from __future__ import annotations

import time
from typing import Any, Sequence

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space, concatenate, create_empty_array, iterate

from ..sfm.batch import Batch
from .design import VestibuleDesignEnv
from .door_control import DoorControlEnv

__all__ = ["DoorControlVectorEnv", "VestibuleDesignVectorEnv"]


def _seeds(seed: int | Sequence[int | None] | None, n: int) -> list[int | None]:
    if seed is None:
        return [None] * n
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
        return [int(seed) + i for i in range(n)]
    seeds = list(seed)
    if len(seeds) != n:
        raise ValueError(f"seed must be an int, None or a list of {n} seeds, got {len(seeds)} seeds")
    return seeds


class _NativeVectorEnv(VectorEnv):
    """The Gymnasium side shared by the two vector envs: spaces, reset, autoreset, infos."""

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}
    _env_class: type = None  # set by subclasses

    def __init__(self, num_envs: int = 1, *, threads: int | None = None, max_episode_steps: int | None = None,
                 **env_kwargs: Any) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if max_episode_steps is not None and (isinstance(max_episode_steps, bool)
                                              or not isinstance(max_episode_steps, (int, np.integer))
                                              or (max_episode_steps < 1 and max_episode_steps != -1)):
            raise ValueError(f"max_episode_steps must be None, -1 (no limit) or an integer >= 1, "
                             f"got {max_episode_steps!r}")
        #: steps after which an env is truncated (``None``: none), as ``gymnasium.make``'s ``TimeLimit``
        self.max_episode_steps = None if max_episode_steps in (None, -1) else int(max_episode_steps)
        if env_kwargs.get("render_mode") is not None:
            raise ValueError("render_mode is not supported by the native vector env; use vectorization_mode='sync'")
        if env_kwargs.get("parallel"):
            raise ValueError("parallel must be False in a native vector env (it is parallel over envs)")
        env_kwargs.pop("render_mode", None)
        self.num_envs = int(num_envs)
        self.envs = [self._env_class(**env_kwargs) for _ in range(self.num_envs)]
        num = self.envs[0].numerics
        if num.parallel:
            raise ValueError("numerics.parallel must be False in a native vector env (it is parallel over envs)")
        if threads is not None and num.threads is not None and threads != num.threads:
            raise ValueError(f"threads={threads!r} conflicts with numerics.threads={num.threads!r}; give threads in "
                             "one place")
        #: threads advancing the batch: ``threads=``, else the envs' ``numerics.threads`` (None: numba's)
        self.threads = threads if threads is not None else num.threads
        self.render_mode = None
        self.single_observation_space = self.envs[0].observation_space
        self.single_action_space = self.envs[0].action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._autoreset = np.zeros(self.num_envs, dtype=np.bool_)
        self._elapsed = np.zeros(self.num_envs, dtype=np.int64)  # steps since each env's reset
        self._obs = create_empty_array(self.single_observation_space, self.num_envs)
        self._started = False

    def reset(self, *, seed: int | Sequence[int | None] | None = None, options: dict | None = None):
        super().reset(seed=None if seed is None or not isinstance(seed, (int, np.integer)) else int(seed))
        infos: dict[str, Any] = {}
        obs = []
        for i, s in enumerate(_seeds(seed, self.num_envs)):
            o, info = self._reset_env(i, seed=s, options=options)
            obs.append(o)
            infos = self._add_info(infos, info, i)
        self._autoreset[:] = False
        self._started = True
        return concatenate(self.single_observation_space, obs, self._obs).copy(), infos

    def step(self, actions):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        acts = list(iterate(self.action_space, actions))
        if len(acts) != self.num_envs:
            raise ValueError(f"actions must hold {self.num_envs} actions, got {len(acts)}")
        stepping = [i for i in range(self.num_envs) if not self._autoreset[i]]
        results = dict(zip(stepping, self._step_envs(stepping, [acts[i] for i in stepping])))
        obs, infos = [], {}
        rewards = np.zeros(self.num_envs, dtype=np.float64)
        terminated = np.zeros(self.num_envs, dtype=np.bool_)
        truncated = np.zeros(self.num_envs, dtype=np.bool_)
        for i in range(self.num_envs):
            if self._autoreset[i]:
                o, info = self._reset_env(i)
            else:
                o, rewards[i], terminated[i], truncated[i], info = results[i]
            obs.append(o)
            infos = self._add_info(infos, info, i)
        self._autoreset = terminated | truncated
        return (concatenate(self.single_observation_space, obs, self._obs).copy(), rewards, terminated, truncated,
                infos)

    def _reset_env(self, i: int, *, seed: int | None = None, options: dict | None = None) -> tuple:
        """Reset env ``i`` (and its step count); ``(obs, info)``."""
        self._elapsed[i] = 0
        return self.envs[i].reset(seed=seed, options=options)

    def _step_envs(self, which: list[int], actions: list) -> list[tuple]:
        """Step the envs ``which`` as one batch: their ``(obs, reward, terminated, truncated, info)``
        with ``max_episode_steps`` applied (what the vector env and the SB3 adapter both call)."""
        results = self._step_many(which, actions)
        if self.max_episode_steps is None:
            return results
        out = []
        for i, (obs, reward, terminated, truncated, info) in zip(which, results):
            self._elapsed[i] += 1
            out.append((obs, reward, terminated, bool(truncated or self._elapsed[i] >= self.max_episode_steps), info))
        return out

    def _step_many(self, which: list[int], actions: list) -> list[tuple]:  # pragma: no cover - abstract
        raise NotImplementedError

    def close_extras(self, **kwargs: Any) -> None:
        for env in self.envs:
            env.close()


# VectorEnv is named again among the direct bases (see the module doc: skrl's detection).
class DoorControlVectorEnv(_NativeVectorEnv, VectorEnv):
    """``num_envs`` :class:`~evacgym.envs.door_control.DoorControlEnv` scenes in one batch.

    Args:
        num_envs: number of envs.
        threads: threads advancing the scenes (default numba's thread count, i.e. the cores).
        max_episode_steps: steps after which an env is truncated (``None`` or ``-1``: the env's own
            ``time_limit`` only); ``gymnasium.make_vec`` passes the registered 240.
        env_kwargs: the arguments of ``DoorControlEnv`` (``parallel`` and ``render_mode`` excepted;
            ``numerics=`` is every env's, its ``threads`` the batch's when ``threads`` is not given).
    """

    _env_class = DoorControlEnv

    def __init__(self, num_envs: int = 1, *, threads: int | None = None, max_episode_steps: int | None = None,
                 **env_kwargs: Any) -> None:
        super().__init__(num_envs, threads=threads, max_episode_steps=max_episode_steps, **env_kwargs)
        self._batch: Batch | None = None
        self._spent = np.zeros(self.num_envs)  # seconds of each env's last step: the costliest go first

    def _batch_of(self, sims: list) -> Batch:
        if self._batch is None or len(self._batch) != len(sims):
            if self._batch is not None:
                self._batch.close()
            self._batch = Batch(sims, threads=self.threads)
        else:  # all slots at once: a scene may move to another slot (one Simulation never in two)
            self._batch.assign(sims)
        return self._batch

    def _step_many(self, which: list[int], actions: list) -> list[tuple]:
        # Whole env steps on the batch's threads: the leaf moves (Simulation.slide_walls), the engine
        # chunks between them and the observation's kernels release the GIL, so the envs run in
        # parallel; each env touches only its own state, so the numbers are those of env.step.
        envs = [self.envs[i] for i in which]
        if not envs:
            return []
        batch = self._batch_of([env.simulation for env in envs])
        spent = self._spent

        def one(b: int) -> tuple:
            t0 = time.perf_counter()
            out = envs[b].step(actions[b])
            spent[which[b]] = time.perf_counter() - t0  # the next step's cost estimate (scheduling only)
            return out

        return batch.map(one, costs=[spent[i] for i in which])

    def close_extras(self, **kwargs: Any) -> None:
        if getattr(self, "_batch", None) is not None:  # absent when __init__ failed
            self._batch.close()
            self._batch = None
        super().close_extras(**kwargs)


class VestibuleDesignVectorEnv(_NativeVectorEnv, VectorEnv):
    """``num_envs`` :class:`~evacgym.envs.design.VestibuleDesignEnv` s whose evacuations (``k`` per
    env and step, plus the uncached no-vestibule references) run as one batch.

    Args:
        num_envs: number of envs.
        threads: threads running the evacuations (default numba's thread count).
        max_episode_steps: steps after which an env is truncated (``None`` or ``-1``: none; an
            episode is one step).
        env_kwargs: the arguments of ``VestibuleDesignEnv`` (``parallel`` and ``render_mode`` excepted;
            ``numerics=`` is every env's, its ``threads`` the batch's when ``threads`` is not given).
    """

    _env_class = VestibuleDesignEnv

    def _step_many(self, which: list[int], actions: list) -> list[tuple]:
        envs = [self.envs[i] for i in which]
        if not envs:
            return []
        plans = [env.plan_step(a) for env, a in zip(envs, actions)]
        results = envs[0].run_plans(plans, threads=self.threads)
        return [env.finish_step(p, r) for env, p, r in zip(envs, plans, results)]
