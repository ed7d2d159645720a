"""``evacgym train ... --seeds`` runs one training per seed into ``OUT/seed_S``, one after another or
as Dask tasks (one per worker), and a seed trained on a worker equals the same seed trained here."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

from evacgym.cli import main
from evacgym.training import cli as train_cli

# The smallest door-control training the trainer allows a real PPO update with: 2 envs x 8 steps.
DOOR = ["--layout", "one-door", "--n-agents", "20", "--dt", "5e-4", "--time-limit", "10", "--timesteps", "16",
        "--n-envs", "2", "--eval-freq", "0", "--eval-episodes", "1", "--checkpoint-every", "16", "--no-progress",
        "--hyper", '{"n_steps": 8, "batch_size": 16, "n_epochs": 2}']


@pytest.mark.parametrize("text,seeds", [("3", [0, 1, 2]), ("0:4", [0, 1, 2, 3, 4]), ("1,5,9", [1, 5, 9]),
                                        ("2:8:3", [2, 5, 8]), ("4,1:3,4", [4, 1, 2, 3]), ("7:7", [7])])
def test_seeds_are_read_as_sweeps_read_them(text: str, seeds: list[int]) -> None:
    from evacgym.runs.sweep import parse_seeds

    assert train_cli.parse_seeds(text) == seeds
    assert parse_seeds(text) == seeds  # the same reading as `evacgym sweep --seeds`


@pytest.mark.parametrize("text", ["0", "-1", "4:2", "0:4:0", "a", "1,,2", "", "1.5", "0:5000", "1:2:3:4"])
def test_bad_seeds_are_one_line_errors(text: str) -> None:
    with pytest.raises(argparse.ArgumentTypeError) as exc:
        train_cli.parse_seeds(text)
    assert "\n" not in str(exc.value)


@pytest.mark.parametrize("extra,word", [(["--seed", "1", "--seeds", "2"], "not both"),
                                        (["--scheduler", "local"], "--seeds"),
                                        (["--seeds", "0:x"], "--seeds")])
def test_seed_flag_conflicts_exit_2_with_one_line(tmp_path: Path, capsys, extra: list[str], word: str) -> None:
    rc = None
    try:
        rc = main(["train", "door-control", *DOOR, "--out", str(tmp_path / "x"), *extra])
    except SystemExit as exc:  # argparse's usage errors
        rc = exc.code
    err = capsys.readouterr().err.strip()
    assert rc == 2 and word in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "x").exists()  # nothing ran


def _policy(path: Path) -> dict:
    from stable_baselines3.common.save_util import load_from_zip_file

    _, params, _ = load_from_zip_file(path, device="cpu")
    return params["policy"]


def _same_policy(a: Path, b: Path) -> bool:
    import torch

    pa, pb = _policy(a), _policy(b)
    return pa.keys() == pb.keys() and all(torch.equal(pa[k], pb[k]) for k in pa)


@pytest.fixture(scope="module")
def local_runs(tmp_path_factory) -> Path:
    """Seeds 0 and 1 trained one after another in this process (``--seeds 0:1``, no scheduler)."""
    pytest.importorskip("stable_baselines3")
    out = tmp_path_factory.mktemp("seeds") / "local"
    assert main(["train", "door-control", *DOOR, "--seeds", "0:1", "--out", str(out)]) == 0
    return out


def test_local_seeds_each_get_their_own_folder(local_runs: Path) -> None:
    summary = json.loads((local_runs / "seeds.json").read_text())
    assert summary["seeds"] == [0, 1] and summary["scheduler"] is None
    assert [r["rc"] for r in summary["runs"]] == [0, 0]
    for s in (0, 1):
        folder = local_runs / f"seed_{s}"
        assert (folder / "model.zip").is_file() and (folder / "result.json").is_file()
        assert json.loads((folder / "config.json").read_text())["seed"] == s
    # different seeds, different trainings
    assert not _same_policy(local_runs / "seed_0" / "model.zip", local_runs / "seed_1" / "model.zip")


def test_seeds_on_a_dask_cluster_equal_the_local_runs(local_runs: Path, tmp_path: Path) -> None:
    distributed = pytest.importorskip("dask.distributed")
    out = tmp_path / "dask"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        rc = main(["train", "door-control", *DOOR, "--seeds", "0:1", "--scheduler", cluster.scheduler_address,
                   "--out", str(out)])
    assert rc == 0
    summary = json.loads((out / "seeds.json").read_text())
    assert summary["scheduler"].startswith("tcp://") and [r["rc"] for r in summary["runs"]] == [0, 0]
    for s in (0, 1):
        here, there = local_runs / f"seed_{s}", out / f"seed_{s}"
        assert _same_policy(here / "model.zip", there / "model.zip"), f"seed {s}: the policies differ"
        a, b = (json.loads((d / "result.json").read_text())["heldout"] for d in (here, there))
        assert a["ppo"] == b["ppo"] and a["episodes"] == b["episodes"]


def test_a_failing_seed_is_reported_and_the_others_run(tmp_path: Path, monkeypatch, capsys) -> None:
    calls: list[int] = []

    def fake_train_one(trainer: str, kwargs: dict) -> int:
        calls.append(kwargs["seed"])
        Path(kwargs["out"]).mkdir(parents=True)
        if kwargs["seed"] == 1:
            raise RuntimeError("boom")
        return 0

    monkeypatch.setattr(train_cli, "train_one", fake_train_one)
    rc = train_cli.run_seeds("design", {"out": str(tmp_path / "o"), "seed": None}, [0, 1, 2])
    assert rc == 1 and calls == [0, 1, 2]
    runs = json.loads((tmp_path / "o" / "seeds.json").read_text())["runs"]
    assert [r["rc"] for r in runs] == [0, 1, 0] and "boom" in runs[1]["error"]
    assert "seed 1: RuntimeError: boom" in capsys.readouterr().out


def test_bad_input_in_every_seed_is_a_value_error(tmp_path: Path) -> None:
    pytest.importorskip("stable_baselines3")
    with pytest.raises(ValueError, match="hyper"):
        train_cli.run(train_cli_args(tmp_path, ["--seeds", "2", "--hyper", "[1]"]))


def train_cli_args(tmp_path: Path, extra: list[str]) -> argparse.Namespace:
    from evacgym.cli import build_parser

    return build_parser().parse_args(["train", "door-control", *DOOR, "--out", str(tmp_path / "bad"), *extra])
