"""The engine's own pedestrian as a policy for :mod:`evacgym.envs.pedestrians`.

``sfm_policy(obs)`` chooses exactly the Social Force Model's desired velocity: walk at ``v_d``
along the routed direction ``ê_d``. With the default relative-heading actions that is the
constant action ``(0, 1)`` (heading 0 from ``ê_d``, full speed), so an episode played with it is
the single-agent engine run, step for step: the same seed gives the same evacuation times as
:func:`evacgym.sfm.simulate`, bit for bit (the env does not even touch the engine's desire
arrays while the actions equal the engine's defaults).

With ``heading="absolute"`` the policy turns the observed target vector into an angle: the same
direction to rounding, held for a whole control interval instead of re-evaluated at every engine
step, so it follows the engine closely but not exactly (the crowd is chaotic; small differences
grow). With discrete actions it picks the middle heading (relative, exact) or the nearest of
the ``n_headings`` absolute headings (approximate).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["sfm_policy"]


def _config(env: Any) -> tuple[str, str, int]:
    if env is None:
        return "continuous", "relative", 7
    base = getattr(env, "unwrapped", env)
    try:
        return base.action_type, base.heading, base.n_headings
    except AttributeError as exc:
        raise ValueError("env must be an evacgym pedestrians env (ParallelEnv or its AEC form)") from exc


def _actions(o: np.ndarray, action_type: str, heading: str, n_headings: int) -> np.ndarray:
    o = np.asarray(o, dtype=np.float64)
    if o.ndim not in (1, 2) or o.shape[-1] < 2:
        raise ValueError(f"obs must be an observation vector or a (M, obs_dim) batch, got shape {o.shape}")
    batch = o.reshape(-1, o.shape[-1])
    m = len(batch)
    if action_type == "continuous":
        act = np.zeros((m, 2), dtype=np.float32)
        act[:, 1] = 1.0
        if heading == "absolute":
            act[:, 0] = np.arctan2(batch[:, 1], batch[:, 0]) / math.pi
    else:
        if heading == "relative":
            act = np.full(m, n_headings // 2, dtype=np.int64)
        else:
            ang = np.arctan2(batch[:, 1], batch[:, 0])
            act = np.round(ang / (2 * math.pi / n_headings)).astype(np.int64) % n_headings
    return act[0] if o.ndim == 1 else act


def sfm_policy(obs: Any, env: Any = None) -> Any:
    """Actions that reproduce the engine's pedestrians.

    Args:
        obs: one agent's observation ``(obs_dim,)``, a batch ``(M, obs_dim)``, or the dict
            ``{agent: observation}`` returned by the env.
        env: the env the actions are for (its ``action_type`` and ``heading`` decide the action
            format); ``None`` means the defaults (continuous, relative heading).

    Returns:
        An action, a batch of actions, or a dict ``{agent: action}``, matching ``obs``.
    """
    cfg = _config(env)
    if isinstance(obs, dict):
        if not obs:
            return {}
        names = list(obs)
        acts = _actions(np.stack([np.asarray(obs[a]) for a in names]), *cfg)
        return {a: acts[i] for i, a in enumerate(names)}
    return _actions(obs, *cfg)
