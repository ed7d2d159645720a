"""evacgym.envs — Gymnasium environments (and the PettingZoo pedestrians environment).

* ``evacgym/VestibuleDesign-v1`` (``-v0``: the engine's options) — :class:`~evacgym.envs.design.VestibuleDesignEnv`: choose a
  closed vestibule's geometry ``(d, w)``, one evacuation per step;
* ``evacgym/DoorControl-v2`` (``-v1``: the engine's options) — :class:`~evacgym.envs.door_control.DoorControlEnv`: slide the
  vestibule doors open and shut every 0.5 s of an evacuation;
* :mod:`evacgym.envs.render` — frames coloured by overlap, a window, GIF/MP4 saving;
* the grouped settings the environments take (``reward=``, ``crowd=``, ``episode=``, ...):
  :class:`Crowd`, :class:`CrowdContext`, :class:`Episode`, :class:`TimeReward`,
  :class:`EvacuatedReward`, :class:`DesignReward`, :class:`DoorMotion`, :class:`PedestrianReward`,
  :class:`PedestrianEpisode`, :class:`Steering`, :class:`Sensing` (small frozen dataclasses; every
  field is also a flat keyword option of the envs that use it).

Names are resolved lazily, so importing this package loads neither the engine's numba kernels
nor matplotlib.
"""

from __future__ import annotations

import importlib

_LAZY = {
    "VestibuleDesignEnv": "evacgym.envs.design",
    "PAPER_D_GRID": "evacgym.envs.design",
    "PAPER_W_GRID": "evacgym.envs.design",
    "PAPER_OPTIMUM": "evacgym.envs.design",
    "DoorControlEnv": "evacgym.envs.door_control",
    "save_video": "evacgym.envs.render",
    "record_episode": "evacgym.envs.render",
    "SceneRenderer": "evacgym.envs.render",
    **{name: "evacgym.envs._config" for name in (
        "Crowd", "CrowdContext", "Episode", "TimeReward", "EvacuatedReward", "DesignReward", "DoorMotion",
        "PedestrianReward", "PedestrianEpisode", "Steering", "Sensing")},
}

__all__ = sorted(_LAZY)


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
