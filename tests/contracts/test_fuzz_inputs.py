"""Property-based fuzzing of the inputs users type: the three envs' actions (out of range, NaN,
±inf, wrong shape, wrong dtype, junk objects) and the numeric flags of ``evacgym simulate`` and
``evacgym sweep``. Every input must give either a clear error (``ValueError`` naming the action;
exit status 2 with one line naming the flag; the engine's ``SimulationError`` as one line with
exit status 1) or a physical run (finite rewards, observations and results): never a traceback,
a hang or a NaN in a result. Clipping of finite out-of-box continuous actions is documented.

Example counts are small (``max_examples`` below) so the suite stays fast; ``deadline=None``
because a valid input runs a (tiny) simulation.
"""

from __future__ import annotations

import contextlib
import io
import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import evacgym  # noqa: F401
from evacgym.cli import main
from evacgym.sfm import SimulationError

ENV_EXAMPLES = 50
CLI_EXAMPLES = 80
FUZZ = settings(max_examples=ENV_EXAMPLES, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
FUZZ_CLI = settings(FUZZ, max_examples=CLI_EXAMPLES)

any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)
odd_dtypes = st.sampled_from([np.float32, np.float64, np.int64, np.int8, np.uint16, np.bool_, np.complex128,
                              np.dtype("U3"), np.dtype("O")])


def actions(n: int):
    """Continuous actions for an ``n``-vector box, mostly malformed."""
    return st.one_of(
        st.lists(any_float, min_size=n, max_size=n).map(np.array),                          # right shape
        st.lists(st.floats(-1, 1), min_size=n, max_size=n).map(lambda x: np.array(x, np.float32)),  # valid
        hnp.arrays(dtype=st.sampled_from([np.float32, np.float64, np.int64, np.bool_, np.complex128]),
                   shape=hnp.array_shapes(min_dims=0, max_dims=3, max_side=4)),               # any shape/dtype
        st.lists(any_float, max_size=5),
        st.lists(st.one_of(st.none(), st.text(max_size=2), any_float), min_size=n, max_size=n),
        st.sampled_from([None, "0.5", "abc", b"x", {"a": 1}, object(), [[0.1, 0.2]], ()]),
        any_float, st.integers(-10**30, 10**30),
    )


def finite_tree(x) -> bool:
    if isinstance(x, float):
        return math.isfinite(x)
    if isinstance(x, dict):
        return all(finite_tree(v) for v in x.values())
    if isinstance(x, (list, tuple)):
        return all(finite_tree(v) for v in x)
    if isinstance(x, np.ndarray) and x.dtype.kind == "f":
        return bool(np.isfinite(x).all())
    return True


def gym_step(env, action) -> str:
    """Step a Gymnasium env; the outcome must be a clear error or a physical transition."""
    try:
        obs, reward, term, trunc, info = env.step(action)
    except ValueError as exc:
        assert "action" in str(exc) and "\n" not in str(exc), str(exc)
        return "error"
    except SimulationError:
        return "simulation error"
    assert math.isfinite(float(reward)) and np.isfinite(np.asarray(obs, dtype=float)).all()
    assert env.observation_space.contains(obs)
    assert finite_tree({k: v for k, v in info.items() if k not in ("reference",)})
    return "ran"


# ---------------------------------------------------------------------------------------- envs
@pytest.fixture(scope="module")
def design_env():
    from evacgym.envs.design import VestibuleDesignEnv

    return VestibuleDesignEnv(n_agents=20, k=1, reference=None, time_limit=30.0, dt=1e-3)


@pytest.fixture(scope="module")
def door_env():
    from evacgym.envs.door_control import DoorControlEnv

    return DoorControlEnv(layout="two-door", n_agents=20, time_limit=10.0)


@given(action=actions(2))
@FUZZ
def test_fuzz_vestibule_design_actions(design_env, action):
    design_env.reset(seed=0)
    event(gym_step(design_env, action))


@given(action=actions(2))
@FUZZ
def test_fuzz_door_control_actions(door_env, action):
    door_env.reset(seed=0)
    event(gym_step(door_env, action))


@pytest.fixture(scope="module")
def ped_envs():
    from evacgym.envs.pedestrians import parallel_env

    return {"continuous": parallel_env(n_agents=5, dt=5e-4),
            "discrete": parallel_env(n_agents=5, dt=5e-4, action_type="discrete")}


def ped_step(env, acts) -> str:
    try:
        obs, rew, term, trunc, info = env.step(acts)
    except ValueError as exc:
        assert ("action" in str(exc) or "agent" in str(exc)) and "\n" not in str(exc), str(exc)
        return "error"
    except SimulationError:
        return "simulation error"
    for a in obs:
        assert math.isfinite(rew[a]) and env.observation_space(a).contains(obs[a])
    assert finite_tree(info)
    return "ran"


@given(action=actions(2), others=st.lists(st.floats(-1, 1), min_size=2, max_size=2))
@FUZZ
def test_fuzz_pedestrians_continuous_actions(ped_envs, action, others):
    env = ped_envs["continuous"]
    env.reset(seed=0)
    acts = {a: np.array(others, np.float32) for a in env.agents}
    acts["pedestrian_0"] = action
    event(ped_step(env, acts))


@given(action=st.one_of(st.integers(-1, 8), st.integers(-10**20, 10**20), any_float, st.booleans(), st.none(), st.text(max_size=3),
                        hnp.arrays(dtype=odd_dtypes, shape=hnp.array_shapes(min_dims=0, max_dims=2, max_side=3))))
@FUZZ
def test_fuzz_pedestrians_discrete_actions(ped_envs, action):
    env = ped_envs["discrete"]
    env.reset(seed=0)
    acts = {a: 3 for a in env.agents}
    acts["pedestrian_1"] = action
    event(ped_step(env, acts))


# ----------------------------------------------------------------------------------------- CLI
number_text = st.one_of(
    st.integers(-10**25, 10**25).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.floats(0, 60).map(lambda x: f"{x:g}"),
    st.integers(0, 3000).map(str),
    st.sampled_from(["nan", "inf", "-inf", "1e400", "", "abc", "0x10", "1_0", " 3 ", "-0", "1e-7", "2:5", "1,2"]),
)


def run_cli(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(argv)
        except SystemExit as exc:  # argparse usage errors
            rc = exc.code
    return int(rc or 0), out.getvalue(), err.getvalue()


def check_cli(rc: int, out: str, err: str, flag: str) -> str:
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("sweep:")]
    if rc == 2:
        assert len(lines) == 1 and flag in lines[0], (flag, err)
        return "usage error"
    if rc == 1:
        assert len(lines) == 1 and "simulation failed" in lines[0], err
        return "simulation error"
    assert rc == 0, (rc, err)
    return "ran"


SIM_FLAGS = ["--n", "--vd", "--dt", "--time-limit", "--seed", "--fps", "--d", "--w", "--kappa-w"]


@given(flag=st.sampled_from(SIM_FLAGS), value=number_text, layout=st.sampled_from(["none", "one-door"]))
@FUZZ_CLI
def test_fuzz_simulate_numeric_flags(flag, value, layout):
    base = {"--n": "10", "--time-limit": "0.5", "--dt": "1e-3"}
    base[flag] = value
    argv = ["simulate", "--json", "--layout", layout] + [x for kv in base.items() for x in kv]
    rc, out, err = run_cli(argv)
    outcome = check_cli(rc, out, err, flag)
    event(outcome)
    if outcome == "ran":
        res = json.loads(out)
        assert finite_tree({k: v for k, v in res.items() if k not in ("flow", "t_evac")})
        assert res["flow"] is None or (math.isfinite(res["flow"]) and res["flow"] > 0)


SWEEP_FLAGS = ["--n", "--vd", "--d", "--w", "--dt", "--time-limit", "--seeds", "--seed-base", "--max-tasks",
               "--none-w"]


@given(flag=st.sampled_from(SWEEP_FLAGS), value=number_text)
@FUZZ_CLI
def test_fuzz_sweep_numeric_flags(tmp_path_factory, flag, value):
    store = tmp_path_factory.mktemp("fuzz") / "s.sqlite"
    base = {"--layout": "none,one-door", "--n": "10", "--time-limit": "0.5", "--dt": "1e-3"}
    base[flag] = value
    argv = ["sweep", "--dry-run", "--store", str(store)] + [x for kv in base.items() for x in kv]
    rc, out, err = run_cli(argv)
    outcome = check_cli(rc, out, err, flag)
    event(outcome)
    assert outcome != "simulation error"  # a dry run runs nothing
    if outcome == "ran":
        assert "tasks," in out and "to run" in out
