"""evacgym frontier: front and hypervolume geometry, a tiny study end to end, resume, errors."""

import json

import numpy as np
import pytest

from evacgym.cli import main
from evacgym.studies.frontier import study as frontier
from evacgym.studies.frontier.report import family_markdown

TINY = ["--family", "free-vestibule", "--n-agents", "20", "--dt", "5e-4", "--time-limit", "30", "--k", "1",
        "--seed-pool", "6", "--budgets", "6,12", "--sampler-seeds", "2", "--reeval-seeds", "2", "--batch", "3",
        "--population", "4", "--workers", "0", "--no-progress"]


def _brute_front(pts):
    """Non-dominated indices; of equal points (a design proposed twice, same seeds) the first."""
    return sorted(i for i, (j, o) in enumerate(pts)
                  if not any((j2 >= j and o2 <= o and (j2 > j or o2 < o)) for j2, o2 in pts)
                  and (j, o) not in pts[:i])


def test_front_and_hypervolume_against_brute_force_and_optuna():
    hv_ref = pytest.importorskip("optuna._hypervolume").compute_hypervolume
    rng = np.random.default_rng(0)
    for n in (1, 2, 5, 30):
        pts = [(float(a), float(b)) for a, b in zip(rng.uniform(0, 10, n), rng.uniform(0, 1, n))]
        pts += pts[:2]  # repeated points count once
        assert sorted(frontier.front_of(pts)) == _brute_front(pts)
        ref = (0.0, 1.2)
        loss = np.array([[-j, o] for j, o in pts])  # optuna minimises: -J and O
        assert frontier.hypervolume_2d(pts, ref) == pytest.approx(hv_ref(loss, np.array([-ref[0], ref[1]])))
    assert frontier.hypervolume_2d([(1.0, 2.0)], (0.0, 1.0)) == 0.0  # worse than the reference: nothing
    assert frontier.hypervolume_2d([(2.0, 0.5), (1.0, 0.25)], (0.0, 1.0)) == pytest.approx(2 * 0.5 + 1 * 0.25)


def test_frontier_end_to_end_and_resume(tmp_path, capsys):
    out = tmp_path / "fr"
    assert main(["frontier", "--out", str(out), *TINY]) == 0
    text = capsys.readouterr().out
    assert "| sampler | budget (designs) |" in text and "Weighted-sum optimum" in text
    for name in ("frontier.json", "frontier.md", "frontier.png", "runs.sqlite"):
        assert (out / name).exists(), name
    res = json.loads((out / "frontier.json").read_text())["families"]["free-vestibule"]
    fresh = set(res["reeval"]["seeds"])
    rp = res["reference_point"]
    assert rp["J"] == 0.0 and rp["overlap"] > 0
    assert {(r["sampler"], r["designs"]) for r in res["table"]} == {(s, b) for s in ("nsga2", "motpe") for b in (6, 12)}
    for run in res["runs"]:
        assert len(run["history"]) == 12
        assert not fresh & {s for h in run["history"] for s in h["seeds"]}
        for b in ("6", "12"):
            pts = [(p["J"], p["overlap"]) for p in run["front"][b]]
            assert run["hypervolume"][b] == pytest.approx(frontier.hypervolume_2d(pts, (0.0, rp["overlap"])))
            # the front at a budget is the in-search non-dominated set of the first b designs
            first = [(h["J"], h["overlap"]) for h in run["history"][:int(b)]]
            assert len(run["front"][b]) == len(_brute_front(first))
    # the pooled front is non-dominated; the weighted-sum optimum is marked against it
    pf = [(p["J"], p["overlap"]) for p in res["pooled_front"]]
    assert _brute_front(pf) == list(range(len(pf)))
    assert len(res["weighted"]["points"]) == 2 and all("dominated_by_front" in p for p in res["weighted"]["points"])
    assert family_markdown(res).splitlines()[0].startswith("### Flow–overlap front (free-vestibule")
    # a rerun resumes from the store: nothing simulated, the same hypervolumes
    assert main(["frontier", "--out", str(out), *TINY]) == 0
    res2 = json.loads((out / "frontier.json").read_text())["families"]["free-vestibule"]
    assert res2["simulations_executed"] == 0
    assert [r["hypervolume"] for r in res2["table"]] == [r["hypervolume"] for r in res["table"]]


@pytest.mark.parametrize("argv,flag", [(["--budgets", "0.5"], "--budgets"), (["--budgets", "1.5"], "--budgets"),
                                       (["--samplers", "nsga3"], "--samplers"), (["--weighted", "ppo"], "--weighted"),
                                       (["--family", "nowhere"], "--family"), (["--population", "1"], "--population")])
def test_frontier_errors_are_one_line(argv, flag, tmp_path, capsys):
    assert main(["frontier", "--out", str(tmp_path / "x"), *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and flag in err[0]
