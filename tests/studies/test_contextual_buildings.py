"""``evacgym contextual --layout building``: the n-dim surrogate, the study on tiny sizes (disjoint
contexts, equal budgets, 0 test-time simulations, resume from the store), its flag errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("shapely")

from evacgym.agents.contextual import ContextualSurrogate  # noqa: E402
from evacgym.cli import main  # noqa: E402
from evacgym.studies.contextual import study as ctx_study  # noqa: E402
from evacgym.studies.contextual.buildings import parse_context_ranges  # noqa: E402
from evacgym.studies.contextual.config import Config  # noqa: E402

TINY = dict(layout="building", workers=0, no_progress=True, contexts="n_agents=20:30,width_total=8:10",
            train_contexts=4, test_contexts=2, budget=8, reeval_seeds=2, time_limit=20.0, dt=0.01, seed_pool=4,
            bootstrap=200, methods="surrogate,surrogate-lcb,default,cma,random")


def test_the_surrogate_finds_the_context_dependent_optimum_and_round_trips():
    rng = np.random.default_rng(0)
    cb, db = {"a": (0.0, 1.0), "b": (-1.0, 1.0)}, {f"x{i}": (0.0, 1.0) for i in range(4)}
    C, X = rng.random((300, 2)), rng.random((300, 4))
    y = -(X[:, 0] - C[:, 0]) ** 2 - (X[:, 1] - 0.3) ** 2 + 0.1 * X[:, 2]
    pol = ContextualSurrogate(cb, db, seed=1).fit(C, X, y + 0.01 * rng.standard_normal(300))
    for a in (0.2, 0.8):
        x = pol.act([a, 0.0])
        assert x[0] == pytest.approx(a, abs=0.05) and x[1] == pytest.approx(0.3, abs=0.05) and x[2] == 1.0
    again = ContextualSurrogate.from_dict(json.loads(json.dumps(pol.to_dict())))
    assert again.act({"a": 0.5, "b": 0.1}) == pol.act([0.5, 0.1])
    with pytest.raises(ValueError, match="context a=1.5 is outside the training range"):
        pol.act([1.5, 0.0])


def test_the_pessimistic_surrogate_stays_where_it_was_trained():
    """predict_sd grows away from the training rows; with pessimism the policy trades predicted J for
    certainty: its design has a higher lower bound and a lower s.d. than the mean-maximiser's, and a
    round trip keeps its covariance."""
    rng = np.random.default_rng(3)
    cb, db = {"a": (0.0, 1.0)}, {f"x{i}": (0.0, 1.0) for i in range(3)}
    C = rng.random((200, 1))
    X = 0.5 * rng.random((200, 3))  # trained on the lower half of the design box only
    y = 0.1 * X.sum(1) - 0.5 * (X[:, 0] - 0.5 * C[:, 0]) ** 2 + 0.05 * rng.standard_normal(200)
    mean_pol = ContextualSurrogate(cb, db, seed=1).fit(C, X, y)
    lcb_pol = ContextualSurrogate(cb, db, seed=1, pessimism=1.0).fit(C, X, y)
    inside, outside = mean_pol.predict_sd([0.5], [[0.25] * 3]), mean_pol.predict_sd([0.5], [[1.0] * 3])
    assert 0 < inside[0] < outside[0]
    xm, xl = np.array([mean_pol.act([0.5])]), np.array([lcb_pol.act([0.5])])
    lcb = lambda x: mean_pol.predict([0.5], x)[0] - mean_pol.predict_sd([0.5], x)[0]  # noqa: E731
    assert lcb(xl) >= lcb(xm) - 1e-9 and mean_pol.predict_sd([0.5], xl)[0] < mean_pol.predict_sd([0.5], xm)[0]
    assert mean_pol.predict([0.5], xm)[0] >= mean_pol.predict([0.5], xl)[0] - 1e-9
    again = ContextualSurrogate.from_dict(json.loads(json.dumps(lcb_pol.to_dict())))
    assert again.pessimism == 1.0 and again.act([0.3]) == lcb_pol.act([0.3])
    assert mean_pol.to_dict()["cov"] is None  # the mean policy needs no covariance to act
    with pytest.raises(ValueError, match=r"pessimism must be a number in \[0, 10\]"):
        ContextualSurrogate(cb, db, pessimism=-1)


def test_tiny_study_disjoint_equal_budgets_no_test_time_sims_and_resume(tmp_path):
    config = Config(out=str(tmp_path / "out"), **TINY)
    store = tmp_path / "runs.sqlite"
    res = ctx_study.run(config, store=store)
    train = {json.dumps(c, sort_keys=True) for c in res["train_contexts"]}
    test = {json.dumps(c, sort_keys=True) for c in res["test_contexts"]}
    assert len(train) == 4 and len(test) == 2 and not train & test
    ms = res["methods"]
    assert ms["surrogate"]["train_simulations"] == 8 and ms["surrogate"]["test_simulations"] == 0
    assert ms["surrogate"]["train_simulations_executed"] == 8  # the counter counts runs (and saw none at act)
    # the pessimistic policy is trained on the same runs (charged the same budget, nothing simulated again)
    lcb = ms["surrogate-lcb"]
    assert (lcb["train_simulations"], lcb["train_simulations_executed"], lcb["test_simulations"]) == (8, 0, 0)
    assert lcb["policy"]["pessimism"] == 1.0 and ms["surrogate"]["policy"]["pessimism"] == 0.0
    for name in ("cma", "random"):
        assert ms[name]["test_simulations"] == 8 == sum(ms[name]["test_simulations_per_context"])
        assert ms[name]["train_simulations"] == 0
    assert res["reference"] in ("cma", "random")
    ref = ms[res["reference"]]
    assert ref["regret"] == 0.0 and ref["regret_ci"] == [0.0, 0.0]
    for m in ms.values():
        assert len(m["flows"]) == 2 and all(len(f) == 2 for f in m["flows"])
        lo, hi = m["regret_ci"]
        assert lo <= m["regret"] <= hi
        assert m["regret_abs"] == pytest.approx(float(np.mean(np.mean(ref["flows"], 1) - np.mean(m["flows"], 1))))
    assert res["simulations_executed"] > 0
    again = ctx_study.run(config, store=store)  # resumes: nothing left to simulate, same answer
    assert again["simulations_executed"] == 0
    for name in ms:
        assert again["methods"][name]["designs"] == ms[name]["designs"]
        assert again["methods"][name]["flows"] == ms[name]["flows"]


def test_the_command_writes_its_three_files(tmp_path):
    out = tmp_path / "cli"
    argv = ["contextual", "--layout", "building", "--workers", "0", "--no-progress", "--contexts",
            "n_agents=20:24,width_total=9", "--train-contexts", "3", "--test-contexts", "2", "--budget", "6",
            "--reeval-seeds", "1", "--time-limit", "15", "--dt", "0.01", "--methods", "surrogate,random",
            "--bootstrap", "100", "--out", str(out)]
    assert main(argv) == 0
    res = json.loads((out / "contextual_buildings.json").read_text())
    assert res["config"]["args"]["layout"] == "building" and set(res["methods"]) == {"surrogate", "random"}
    assert "| surrogate |" in (out / "contextual_buildings.md").read_text()
    assert (out / "contextual_buildings.png").stat().st_size > 0
    assert {c["width_total"] for c in res["test_contexts"] + res["train_contexts"]} == {9.0}


@pytest.mark.parametrize("field,value,needle", [
    ("contexts", "depth=3:9", "--contexts: ranges['depth'] must be (low, high) with 6 <= low"),
    ("contexts", "floors=1:2", "--contexts must be NAME=LOW:HIGH"),
    ("contexts", "depth=8:x", "--contexts must be NAME=LOW:HIGH"),
    ("methods", "surrogate,ppo", "--methods must be a comma-separated subset of surrogate,surrogate-lcb,default,cma,tpe,random"),
    ("v_d", 0.0, "--v-d must be in (0, 20] m/s"),
])
def test_building_flags_errors_are_one_line_naming_the_flag(field, value, needle):
    with pytest.raises(ValueError) as e:
        Config(**dict(TINY, **{field: value}))
    assert needle in str(e.value) and "\n" not in str(e.value)


def test_default_methods_mean_all_building_methods_and_ranges_parse():
    assert Config(layout="building").method_list == ["surrogate", "surrogate-lcb", "default", "cma", "tpe", "random"]
    assert parse_context_ranges("n_agents=20:30,depth=9") == {"n_agents": (20.0, 30.0), "depth": (9.0, 9.0)}
    assert parse_context_ranges("") == {}
