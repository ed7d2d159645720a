"""Stable-Baselines3 PPO and SAC as design searchers (ask/tell) for ``VestibuleDesign-v1`` (or ``-v0``) and
``Design-v0`` (any scene family: the action is the problem env's ``Box(-1, 1, (P,))``).

SB3 owns its training loop (``model.learn``); to use it under the ask/tell interface of
:mod:`evacgym.agents.searchers`, ``learn`` runs in a helper thread on a :class:`DesignBridgeVecEnv`:
``n_envs`` copies of the design env's observation and action spaces whose ``step`` hands the
actions (designs) to the searcher and blocks until their evaluations are told. Only one of the two
threads runs at a time (the caller of ``ask`` waits while the learner computes), so runs are
deterministic; the torch and numpy global RNG states are private to each searcher.

Each env step is one design decision (one-step episodes, a contextual bandit with a fixed
context): the observation is the env's normalised context, the reward the env's reward
(:class:`~evacgym.agents.design_problem.DesignEvaluator` computes it exactly as
:class:`~evacgym.envs.design.VestibuleDesignEnv` does), ``done`` after every step.
The recommendation is the policy's deterministic action.

To train on the env itself (``gymnasium.make``, vectorised, with evaluation callbacks and
checkpoints) use :mod:`evacgym.training.train_design`. ``evacgym compare`` trains these searchers
from scratch within each budget, because a pre-trained model has already spent its training
simulations.

Defaults are chosen for tiny budgets (tens to hundreds of evaluations): PPO with ``n_steps = 4``
per env (``4 · n_envs`` evaluations per update), 10 epochs, minibatch 8, learning rate 1e-3,
initial log-std -0.5; SAC with 8 random evaluations first, 8 gradient steps per env step,
``gamma = 0`` (one-step episodes: the target is the reward).

torch and stable-baselines3 are imported inside the classes
(``pip install torch==2.13.0 stable-baselines3 rich``).
"""

from __future__ import annotations

import queue
import threading
from typing import Any

import numpy as np

from .design_problem import DesignProblem, Evaluation
from .searcher_base import DesignSearcher, _private_rng

__all__ = ["SB3Searcher", "PPOSearcher", "SACSearcher", "DesignBridgeVecEnv"]


class _Stop(BaseException):
    """Raised inside the learner thread to end ``learn`` (BaseException: SB3 must not swallow it)."""


def _bridge_class():
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv

    class DesignBridgeVecEnv(VecEnv):
        """``n_envs`` one-step design episodes whose rewards come from ``request(designs) -> rewards``."""

        def __init__(self, problem: DesignProblem, n_envs: int, request) -> None:
            env = problem.make_env()
            obs, _ = env.reset(seed=0)
            self._obs1 = np.asarray(obs, dtype=np.float32)
            self.problem = problem
            self._request = request
            self.render_mode = None
            super().__init__(n_envs, env.observation_space, env.action_space)
            env.close()
            self._actions = None
            self.episodes = 0

        def reset(self):
            return np.tile(self._obs1, (self.num_envs, 1))

        def step_async(self, actions) -> None:
            self._actions = np.asarray(actions)

        def step_wait(self):
            a = np.clip(self._actions.reshape(self.num_envs, -1), -1.0, 1.0)
            designs = [self.problem.to_design(x) for x in a]
            rewards = np.asarray(self._request(designs), dtype=np.float32)
            obs = np.tile(self._obs1, (self.num_envs, 1))
            infos = []
            for i in range(self.num_envs):
                self.episodes += 1
                infos.append({"terminal_observation": self._obs1.copy(), "TimeLimit.truncated": False,
                              "episode": {"r": float(rewards[i]), "l": 1, "t": 0.0},
                              "design": dict(zip(self.problem.names, designs[i])),
                              **self.problem.values(designs[i])})
            return obs, rewards, np.ones(self.num_envs, dtype=bool), infos

        def close(self) -> None:
            pass

        def get_attr(self, attr_name, indices=None):
            return [getattr(self, attr_name)] * len(self._idx(indices))

        def set_attr(self, attr_name, value, indices=None) -> None:
            setattr(self, attr_name, value)

        def env_method(self, method_name, *args, indices=None, **kwargs):
            return [None] * len(self._idx(indices))

        def env_is_wrapped(self, wrapper_class, indices=None):
            return [False] * len(self._idx(indices))

        def seed(self, seed=None):
            return [None] * self.num_envs

        def _idx(self, indices):
            if indices is None:
                return range(self.num_envs)
            return [indices] if isinstance(indices, int) else list(indices)

    return DesignBridgeVecEnv


def DesignBridgeVecEnv(problem: DesignProblem, n_envs: int, request):  # noqa: N802 - a class factory
    """The bridge VecEnv (built lazily so that importing this module does not import SB3)."""
    return _bridge_class()(problem, n_envs, request)


class SB3Searcher(DesignSearcher):
    """Base of the SB3 searchers: ``learn`` in a thread, one generation = one step of ``n_envs`` envs."""

    algo = "base"

    def __init__(self, problem: DesignProblem, seed: int = 0, batch: int = 4, **hyper: Any) -> None:
        super().__init__(problem, seed, batch)
        self.hyper = self.default_hyper()
        unknown = set(hyper) - set(self.hyper)
        if unknown:
            raise ValueError(f"{self.name}: unknown hyper-parameters {sorted(unknown)}; known: {sorted(self.hyper)}")
        self.hyper.update(hyper)
        self._to_learner: queue.Queue = queue.Queue(maxsize=1)
        self._from_learner: queue.Queue = queue.Queue(maxsize=1)
        self._thread: threading.Thread | None = None
        self._rewards: list[float] | None = None
        self.model = None
        self._error: BaseException | None = None

    # -- hyper-parameters and model, overridden
    def default_hyper(self) -> dict:
        return {}

    def build_model(self, venv):  # pragma: no cover - abstract
        raise NotImplementedError

    # -- learner thread
    def _request(self, designs):
        """Called in the learner thread by the VecEnv: hand designs over, wait for rewards."""
        self._from_learner.put(("designs", designs))
        msg = self._to_learner.get()
        if msg is None:
            raise _Stop()
        return msg

    def _learner(self) -> None:
        try:
            import torch

            torch.set_num_threads(1)
            venv = DesignBridgeVecEnv(self.problem, self.batch, self._request)
            self.model = self.build_model(venv)
            self.model.learn(total_timesteps=10**12, progress_bar=False)
        except _Stop:
            return
        except BaseException as exc:  # noqa: BLE001 - handed to the caller of ask()
            self._error = exc
            self._from_learner.put(("error", None))

    def _receive(self) -> list:
        kind, payload = self._from_learner.get()
        if kind == "error":
            raise RuntimeError(f"{self.name}: the SB3 learner failed: {self._error!r}") from self._error
        return payload

    def _generation(self):
        if self._thread is None:
            self._thread = threading.Thread(target=self._learner, name=f"evacgym-{self.name}-{self.seed}", daemon=True)
            self._thread.start()
        else:
            self._to_learner.put(self._rewards)
        return list(self._receive())

    def _update(self, evaluations: list[Evaluation]) -> None:
        self._rewards = [e.reward for e in evaluations]

    def recommend(self):
        if self.model is None:
            raise RuntimeError(f"{self.name}: nothing learnt yet")
        with _private_rng(self._rng_state):
            env = self.problem.make_env()
            obs, _ = env.reset(seed=0)
            env.close()
            a, _ = self.model.predict(np.asarray(obs, dtype=np.float32), deterministic=True)
        return self.problem.clip(*self.problem.to_design(np.clip(a, -1, 1)))

    def close(self) -> None:
        t = self._thread
        if t is not None and t.is_alive():
            # The learner waits in _request (after a step) for rewards: stop it there.
            try:
                self._to_learner.put_nowait(None)
            except queue.Full:
                pass
            with _private_rng(self._rng_state):
                t.join(timeout=60)
        self._thread = None

    def info(self) -> dict:
        return {**super().info(), "algo": self.algo, "hyper": dict(self.hyper)}


class PPOSearcher(SB3Searcher):
    """SB3 PPO on the design bandit (``n_envs = batch``)."""

    name = "ppo"
    algo = "PPO"

    def default_hyper(self) -> dict:
        return {"n_steps": 4, "batch_size": 8, "n_epochs": 10, "learning_rate": 1e-3, "ent_coef": 0.0,
                "log_std_init": -0.5, "net_arch": [32, 32]}

    def build_model(self, venv):
        from stable_baselines3 import PPO

        h = self.hyper
        return PPO("MlpPolicy", venv, n_steps=h["n_steps"], batch_size=min(h["batch_size"], h["n_steps"] * self.batch),
                   n_epochs=h["n_epochs"], learning_rate=h["learning_rate"], gamma=0.0, gae_lambda=1.0,
                   ent_coef=h["ent_coef"],
                   policy_kwargs={"net_arch": dict(pi=list(h["net_arch"]), vf=list(h["net_arch"])),
                                  "log_std_init": h["log_std_init"]},
                   seed=self.seed, device="cpu", verbose=0)


class SACSearcher(SB3Searcher):
    """SB3 SAC on the design bandit (``n_envs = batch``)."""

    name = "sac"
    algo = "SAC"

    def default_hyper(self) -> dict:
        return {"learning_starts": 8, "gradient_steps": 8, "batch_size": 32, "learning_rate": 3e-3,
                "net_arch": [64, 64], "buffer_size": 100_000}

    def build_model(self, venv):
        from stable_baselines3 import SAC

        h = self.hyper
        model = SAC("MlpPolicy", venv, learning_starts=h["learning_starts"], gradient_steps=h["gradient_steps"],
                    batch_size=h["batch_size"], learning_rate=h["learning_rate"], gamma=0.0, train_freq=1,
                    buffer_size=h["buffer_size"], policy_kwargs={"net_arch": list(h["net_arch"])},
                    seed=self.seed, device="cpu", verbose=0)
        return model
