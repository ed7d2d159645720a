"""Parameter-shared PPO for the pedestrians env: the SB3 VecEnv adapter and `evacgym train`."""

import json

import numpy as np

from evacgym.agents import sfm_policy
from evacgym.cli import main
from evacgym.training.train_pedestrians import EVAL_SEED_BASE, make_vec_env

ENV = dict(n_agents=12, dt=2e-4, control_dt=0.1, max_cycles=400)


def test_vec_env_slots_end_when_their_pedestrian_leaves():
    venv = make_vec_env(n_envs=2, seed=3, **ENV)
    assert venv.num_envs == 24
    obs = venv.reset()
    assert obs.shape == (24, venv.observation_space.shape[0]) and (np.abs(obs).sum(axis=1) > 0).all()
    ends = np.zeros(24, dtype=int)
    dead_seen = np.zeros(24, dtype=bool)
    for _ in range(200):
        obs, rew, dones, infos = venv.step(sfm_policy(obs))
        for i, inf in enumerate(infos):
            if inf.get("dead"):
                assert not dones[i] and rew[i] == 0
                dead_seen[i] = True
            elif dones[i]:
                ends[i] += 1
                assert "terminal_observation" in inf and inf["TimeLimit.truncated"] is False
                assert inf["episode"]["l"] >= 1
        if venv._episode == [2, 2]:
            break
    # every pedestrian of the first episode of both copies ended once, then its slot was dead or reset
    assert (ends >= 1).all() and dead_seen.any()
    assert venv._episode == [2, 2] and sorted(venv.seeds_used) == [3, 4, 5, 6]
    assert venv.get_attr("n_agents") == [12] * 24 and venv.env_is_wrapped(object) == [False] * 24
    venv.close()


def test_vec_env_truncation_is_flagged_for_bootstrapping():
    venv = make_vec_env(n_envs=1, seed=0, **{**ENV, "max_cycles": 2})
    obs = venv.reset()
    venv.step(sfm_policy(obs))
    _, _, dones, infos = venv.step(sfm_policy(obs))
    assert dones.all() and all(i["TimeLimit.truncated"] for i in infos)


def test_train_tiny_budget_end_to_end(tmp_path, capsys):
    from stable_baselines3 import PPO

    out = tmp_path / "run"
    rc = main(["train", "pedestrians", "--out", str(out), "--n-agents", "10", "--timesteps", "640",
               "--n-steps", "32", "--batch-size", "160", "--n-epochs", "1", "--max-cycles", "150",
               "--checkpoint-every", "320", "--eval-seeds", "2", "--no-progress"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "trained" in text and "sfm_policy" in text
    assert (out / "model.zip").exists() and (out / "progress.csv").exists()
    assert sorted(p.name for p in (out / "checkpoints").iterdir())
    summary = json.loads((out / "eval.json").read_text())
    ev = summary["evaluation"]
    assert ev["seeds"] == [EVAL_SEED_BASE, EVAL_SEED_BASE + 1]
    assert not set(ev["seeds"]) & set(summary["training_seeds"])
    for name in ("trained", "sfm_policy"):
        assert ev[name]["overlap"] is not None and len(ev[name]["runs"]) == 2
    assert ev["sfm_policy"]["J"] > 0
    model = PPO.load(out / "model.zip", device="cpu")
    obs = np.zeros((3, model.observation_space.shape[0]), dtype=np.float32)
    act, _ = model.predict(obs, deterministic=True)
    assert act.shape == (3, 2)


def test_train_cli_without_trainer_prints_help(capsys):
    assert main(["train"]) == 2
    assert "pedestrians" in capsys.readouterr().out
    assert main(["train", "pedestrians", "--timesteps", "0", "--out", "/nonexistent/x", "--no-progress"]) == 2
