"""evacgym: reinforcement learning and optimisation for safer, faster building evacuations.

Importing the package registers its environments:

* Gymnasium: ``evacgym/VestibuleDesign-v1`` and ``evacgym/DoorControl-v2``, the paper's design and
  door tasks under the paper's reading (:data:`evacgym.sfm.readings.PAPER_READING`, ``exit-slip``:
  the reading that meets the most of the paper's statements, docs/fidelity.md §7);
  ``evacgym/Design-v0`` (any scene family: ``gymnasium.make("evacgym/Design-v0",
  family="free-vestibule")``; the engine's options unless ``reading=`` is given);
  ``gymnasium.make("evacgym:evacgym/DoorControl-v2")`` works without an import. The same envs under
  the engine's own options (reading ``spec``) stay registered, so old results stay reproducible:
  ``evacgym/VestibuleDesign-v0``, ``evacgym/DoorControl-v1`` and ``evacgym/DoorControl-v0`` (v1 with
  its first reward, ``reward="evacuated"``); ``reading=`` overrides the id's reading in every one;
* PettingZoo: ``evacgym/Pedestrians-v0`` (``pettingzoo.make("parallel", "evacgym/Pedestrians-v0")``,
  or its AEC form ``pettingzoo.make("aec", "evacgym/Pedestrians-v0")``).

Each Gymnasium id also has a native batched vector env (``gymnasium.make_vec(id, num_envs=n,
vectorization_mode="vector_entry_point")``, :mod:`evacgym.envs.vector`). Entry points are strings, so no environment module (nor the engine's numba kernels) is imported
until an environment is made.

Scene families (:mod:`evacgym.sfm.families`) are registered with :func:`register_family`, as
environments are with ``gymnasium.register``; the paper's three are built in.

Step limits (``EnvSpec.max_episode_steps``, the ``TimeLimit`` of ``gymnasium.make`` and the
``max_episode_steps`` of ``make_vec``): ``DoorControl-v0``/``-v1``/``-v2`` have :data:`DOOR_CONTROL_STEPS`
(240 = the default ``time_limit`` of 120 s at the default 0.5 s per step, so at the defaults the
env's own time limit and the step limit coincide); with a longer ``time_limit`` or a shorter
``control_interval``, pass ``max_episode_steps`` (or ``-1``: none) as well. ``VestibuleDesign-v0``/``-v1``
and ``Design-v0`` have none: an episode is one step that terminates, and a ``TimeLimit`` of 1 would
also flag every episode as truncated (``gymnasium.make(..., max_episode_steps=1)`` gives it where a
wrapper needs one).
"""

from __future__ import annotations

__version__ = "0.4.0"

#: The version of the engine's numbers, recorded in every stored row (``evacgym.runs.sweep.engine_version``):
#: rows of one engine version are comparable, rows of two are never mixed. It changes when a default of
#: the engine changes what a run gives (its step, its numerics); the package version also changes when
#: only a study's or an env's default does (package 0.3.0: the paper's tasks run under
#: ``evacgym.sfm.readings.PAPER_READING``, which left every engine run as it was). Engine 0.3.0 (package
#: 0.4.0): the split integrator's far social forces every 4 steps (``evacgym.sfm.numerics.DEFAULT_FAR_EVERY``).
ENGINE_VERSION = "0.3.0"

__all__ = ["register_family", "get_family", "family_names", "DOOR_CONTROL_STEPS", "ENGINE_VERSION", "__version__"]

#: ``evacgym.sfm.readings.PAPER_READING``, spelled here so that registering the envs imports no engine
#: module (``tests/envs/test_registered_envs.py`` checks that the two agree).
_PAPER_READING = "exit-slip"

#: The registered ``max_episode_steps`` of ``evacgym/DoorControl-v0``, ``-v1`` and ``-v2``: the default
#: ``time_limit`` (120 s) over the default ``control_interval`` (0.5 s).
DOOR_CONTROL_STEPS = 240


def __getattr__(name: str):
    # The scene-family registry lives in the engine; import it only when asked (no numba on import).
    if name in ("register_family", "get_family", "family_names"):
        from .sfm import families

        return getattr(families, name)
    raise AttributeError(f"module 'evacgym' has no attribute {name!r}")


def _register() -> None:
    import gymnasium

    registered = gymnasium.envs.registration.registry
    if "evacgym/VestibuleDesign-v0" not in registered:
        gymnasium.register(id="evacgym/VestibuleDesign-v0", entry_point="evacgym.envs.design:VestibuleDesignEnv",
                           vector_entry_point="evacgym.envs.vector:VestibuleDesignVectorEnv")
    if "evacgym/VestibuleDesign-v1" not in registered:  # v0 under the paper's reading (PAPER_READING)
        gymnasium.register(id="evacgym/VestibuleDesign-v1", entry_point="evacgym.envs.design:VestibuleDesignEnv",
                           vector_entry_point="evacgym.envs.vector:VestibuleDesignVectorEnv",
                           kwargs={"reading": _PAPER_READING})
    if "evacgym/Design-v0" not in registered:  # the design task of any scene family
        gymnasium.register(id="evacgym/Design-v0", entry_point="evacgym.envs.design:DesignEnv")
    if "evacgym/DoorControl-v0" not in registered:  # the first reward (agents evacuated per step)
        gymnasium.register(id="evacgym/DoorControl-v0", entry_point="evacgym.envs.door_control:DoorControlEnv",
                           vector_entry_point="evacgym.envs.vector:DoorControlVectorEnv", kwargs={"reward": "evacuated"},
                           max_episode_steps=DOOR_CONTROL_STEPS)
    if "evacgym/DoorControl-v1" not in registered:  # reward: minus the time and overlap cost (see the env)
        gymnasium.register(id="evacgym/DoorControl-v1", entry_point="evacgym.envs.door_control:DoorControlEnv",
                           vector_entry_point="evacgym.envs.vector:DoorControlVectorEnv",
                           max_episode_steps=DOOR_CONTROL_STEPS)
    if "evacgym/DoorControl-v2" not in registered:  # v1 under the paper's reading on the paper's layouts
        gymnasium.register(id="evacgym/DoorControl-v2", entry_point="evacgym.envs.door_control:DoorControlEnv",
                           vector_entry_point="evacgym.envs.vector:DoorControlVectorEnv",
                           kwargs={"reading": "auto"}, max_episode_steps=DOOR_CONTROL_STEPS)
    try:
        import pettingzoo
    except ImportError:  # pragma: no cover - pettingzoo is a core dependency
        return
    if hasattr(pettingzoo, "register"):  # PettingZoo >= 1.27 has a registry
        if "evacgym/Pedestrians-v0" not in pettingzoo.parallel_registry:  # re-import: no override warning
            pettingzoo.register("parallel", "evacgym/Pedestrians-v0", entry_point="evacgym.envs.pedestrians:parallel_env",
                                max_cycles=3000)
        if "evacgym/Pedestrians-v0" not in pettingzoo.aec_registry:
            pettingzoo.register("aec", "evacgym/Pedestrians-v0", entry_point="evacgym.envs.pedestrians:env",
                                max_cycles=3000)


_register()
