"""The one vestibule-design reward (evacgym.envs.rewards): its special cases, and env == searcher evaluation."""

import math

import pytest

from evacgym.agents import DesignProblem, evaluation_from_rows
from evacgym.envs.design import VestibuleDesignEnv
from evacgym.envs.rewards import OVERLAP_FLOOR, design_reward, effective_flow
from evacgym.sfm import DIAMETER


# ---------------------------------------------------------------------------- special cases
def test_paired_reward_is_relative_gain_minus_weighted_relative_overlap():
    ft, ot = design_reward(3.0, 0.02, 2.0, 0.01, flow_weight=1.0, overlap_weight=0.5)
    assert ft == pytest.approx(0.5) and ot == pytest.approx(-0.5)
    assert design_reward(2.0, 0.01, 2.0, 0.01) == pytest.approx((0.0, 0.0))  # as good as no vestibule


def test_zero_reference_overlap_is_floored_at_one_millimetre():
    ft, ot = design_reward(2.0, 0.004, 2.0, 0.0, overlap_weight=1.0)
    assert ot == pytest.approx(-(0.004 / OVERLAP_FLOOR - 1.0)) and math.isfinite(ot)
    assert design_reward(2.0, 0.004, 2.0, None, overlap_weight=1.0) == design_reward(2.0, 0.004, 2.0, 0.0,
                                                                                      overlap_weight=1.0)
    # below the floor, a smaller reference overlap changes nothing
    assert design_reward(2.0, 0.004, 2.0, 1e-4, overlap_weight=1.0)[1] == pytest.approx(ot)


def test_raw_reward_without_reference():
    ft, ot = design_reward(2.5, 0.046, None, None, flow_weight=2.0, overlap_weight=1.0)
    assert ft == pytest.approx(5.0) and ot == pytest.approx(-0.046 / DIAMETER)


def test_zero_weights_give_zero_terms():
    assert design_reward(7.0, 3.0, 1e-9, 0.0, flow_weight=0.0, overlap_weight=0.0) == (0.0, 0.0)


@pytest.mark.parametrize("kw, match", [
    (dict(flow=1.0, overlap=0.0, ref_flow=0.0, ref_overlap=0.0), "ref_flow"),
    (dict(flow=1.0, overlap=0.0, ref_flow=-1.0, ref_overlap=0.0), "ref_flow"),
    (dict(flow=-1.0, overlap=0.0, ref_flow=1.0, ref_overlap=0.0), "flow"),
    (dict(flow=1.0, overlap=math.nan, ref_flow=1.0, ref_overlap=0.0), "overlap"),
    (dict(flow=1.0, overlap=0.0, ref_flow=1.0, ref_overlap=-1.0), "ref_overlap"),
    (dict(flow=1.0, overlap=0.0, ref_flow=1.0, ref_overlap=0.0, flow_weight=-1.0), "flow_weight"),
    (dict(flow=1.0, overlap=0.0, ref_flow=1.0, ref_overlap=0.0, overlap_weight=math.inf), "overlap_weight"),
])
def test_bad_input_raises_naming_the_parameter(kw, match):
    with pytest.raises(ValueError, match=match):
        design_reward(**kw)


def test_effective_flow_of_unfinished_and_failed_runs():
    assert effective_flow(2.5, True, 18, 30.0) == 2.5
    assert effective_flow(None, False, 12, 30.0) == pytest.approx(0.4)  # evacuated / time_limit
    assert effective_flow(2.5, True, 18, 30.0, ok=False) == 0.0
    # an unfinished run ranks below any run that finished in time (it left fewer than the target)
    assert effective_flow(None, False, 17, 30.0) < 18 / 30.0
    with pytest.raises(ValueError, match="time_limit"):
        effective_flow(None, False, 3, 0.0)


def test_rows_with_unfinished_and_failed_runs():
    p = DesignProblem(n_agents=20, dt=5e-4, time_limit=30.0, k=2, seed_pool=8)
    rows = [{"status": "ok", "finished": False, "flow": None, "evacuated": 15, "mean_overlap": 0.01},
            {"status": "error", "finished": False}]
    refs = [{"status": "ok", "finished": True, "flow": 2.0, "evacuated": 18, "mean_overlap": 0.004},
            {"status": "ok", "finished": True, "flow": 3.0, "evacuated": 18, "mean_overlap": 0.006}]
    ev = evaluation_from_rows(p, 4.0, 6.0, [1, 2], rows, refs)
    assert ev.flows == [pytest.approx(0.5), 0.0] and ev.overlaps == [0.01, 0.006]  # failed: reference overlap
    assert ev.n_errors == 1 and not ev.finished
    assert ev.reward == pytest.approx(sum(design_reward(0.25, 0.008, 2.5, 0.005)))
    assert ev.rewards[1] == pytest.approx(sum(design_reward(0.0, 0.006, 3.0, 0.006)))
    with pytest.raises(ValueError, match="reference"):
        evaluation_from_rows(p, 4.0, 6.0, [1, 2], rows, [dict(r, status="error") for r in refs])
    with pytest.raises(ValueError, match="same length"):
        evaluation_from_rows(p, 4.0, 6.0, [1], rows, refs)


# ------------------------------------------------------------------- env == searcher, same rows
@pytest.mark.parametrize("weights", [dict(flow_weight=1.0, overlap_weight=0.5),
                                     dict(flow_weight=0.3, overlap_weight=2.0)])
def test_env_reward_equals_evaluation_from_the_env_rows(weights):
    """The env's own run summaries, fed to the searchers' evaluation, give the env's reward."""
    p = DesignProblem(n_agents=20, dt=5e-4, time_limit=30.0, k=2, seed_pool=8, **weights)
    env = VestibuleDesignEnv(**p.env_kwargs())
    env.reset(seed=0, options={"seeds": [2, 5]})
    _, r, *_, info = env.step(p.to_action(3.0, 5.0))
    ok = lambda s: dict(s, status="ok")  # noqa: E731 - the env's summaries are of runs that did not raise
    ev = evaluation_from_rows(p, info["d"], info["w"], [2, 5], [ok(s) for s in info["runs"]],
                              [ok(s) for s in info["reference"]["runs"]])
    assert ev.reward == pytest.approx(r, rel=1e-12, abs=1e-12)
    assert (ev.flow_term, ev.overlap_term) == pytest.approx((info["reward_terms"]["flow"],
                                                            info["reward_terms"]["overlap"]))
    assert r != 0.0
