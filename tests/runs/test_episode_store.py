"""The door-episode store: a comparison that is killed resumes where it stopped, stored episodes are
the episodes a fresh run plays, and a key changes with anything the episode depends on."""

import json

import pytest

from evacgym.agents import door_controllers as dc
from evacgym.runs.episodes import EpisodeStore, episode_key

TINY = dict(layout="one-door", d=4.0, w=14.0, n_agents=20, dt=5e-4, time_limit=15.0)
JOBS = [(TINY, ("always-open", {}), s) for s in (1_000_000, 1_000_001)] + [
    (TINY, ("static", {"opening": 0.5}), 1_000_000)]


def _counting(monkeypatch):
    played = []
    real = dc._episode_job

    def job(j):
        played.append(j[2])
        return real(j)

    monkeypatch.setattr(dc, "_episode_job", job)
    return played


def test_stored_episodes_are_the_played_ones_and_are_not_played_again(tmp_path, monkeypatch):
    fresh = dc.evaluate_episodes(JOBS)  # no store
    played = _counting(monkeypatch)
    path = tmp_path / "eps.sqlite"
    first = dc.evaluate_episodes(JOBS, store=path)
    assert first == fresh and len(played) == 3
    with EpisodeStore(path) as st:
        assert len(st) == 3
    seen = []
    again = dc.evaluate_episodes(JOBS, store=path, on_episode=seen.append)
    assert again == fresh and len(played) == 3  # read back, nothing played
    assert len(seen) == 3


def test_a_killed_evaluation_resumes_with_the_missing_episodes_only(tmp_path, monkeypatch):
    path = tmp_path / "eps.sqlite"
    dc.evaluate_episodes(JOBS[:1], store=path)  # what a killed run left: one episode
    played = _counting(monkeypatch)
    out = dc.evaluate_episodes(JOBS, store=path)
    assert sorted(played) == [1_000_000, 1_000_001] and len(out) == 3  # the two missing ones
    assert [e["seed"] for e in out] == [1_000_000, 1_000_001, 1_000_000]
    assert out[2]["mean_opening"] == pytest.approx(0.5)


def test_an_episode_with_an_error_is_not_kept(tmp_path):
    with EpisodeStore(tmp_path / "e.sqlite") as st:
        assert not st.put("k", JOBS[0], {"seed": 1, "error": "boom"})
        assert st.put("k2", JOBS[0], {"seed": 1, "error": None})
        assert len(st) == 1 and st.get_many(["k", "k2"]) == {"k2": {"seed": 1, "error": None}}


def test_the_key_follows_env_controller_seed_and_the_model_contents(tmp_path):
    base = episode_key(TINY, ("static", {"opening": 0.5}), 3)
    assert base == episode_key(dict(reversed(list(TINY.items()))), ("static", {"opening": 0.5}), 3)
    assert base != episode_key({**TINY, "n_agents": 21}, ("static", {"opening": 0.5}), 3)
    assert base != episode_key(TINY, ("static", {"opening": 0.6}), 3)
    assert base != episode_key(TINY, ("static", {"opening": 0.5}), 4)
    a, b = tmp_path / "a.zip", tmp_path / "b.zip"
    a.write_bytes(b"model one")
    b.write_bytes(b"model one")
    ka = episode_key(TINY, ("ppo", {"model": str(a)}), 3)
    assert ka == episode_key(TINY, ("ppo", {"model": str(b)}), 3)  # same contents, another path
    b.write_bytes(b"model two, retrained")
    assert ka != episode_key(TINY, ("ppo", {"model": str(b)}), 3)
    with pytest.raises(ValueError, match="model"):
        episode_key(TINY, ("ppo", {"model": str(tmp_path / "missing.zip")}), 3)


def test_bad_store_paths_are_one_line_errors(tmp_path):
    with pytest.raises(ValueError, match="is a folder"):
        EpisodeStore(tmp_path)
    junk = tmp_path / "junk.sqlite"
    junk.write_bytes(b"not sqlite at all" * 100)
    with pytest.raises(ValueError, match="not an SQLite file"):
        EpisodeStore(junk)


def test_stored_rows_say_what_ran(tmp_path):
    path = tmp_path / "eps.sqlite"
    dc.evaluate_episodes(JOBS[2:], store=path)
    import sqlite3

    con = sqlite3.connect(path)
    (job,) = [json.loads(r[0]) for r in con.execute("SELECT job FROM episodes")]
    con.close()
    assert job["controller"] == ["static", {"opening": 0.5}] and job["seed"] == 1_000_000
    assert job["env"]["layout"] == "one-door"


@pytest.mark.parametrize("where", [dict(workers=2), dict(scheduler="local", workers=2)], ids=["processes", "dask"])
def test_episodes_are_in_job_order_and_the_same_on_any_executor(tmp_path, where):
    serial = dc.evaluate_episodes(JOBS)
    assert dc.evaluate_episodes(JOBS, store=tmp_path / "eps.sqlite", **where) == serial
    assert dc.evaluate_episodes(JOBS, **where) == serial


def test_the_key_follows_the_readings_contents_not_its_name_or_path(tmp_path):
    from evacgym.sfm.readings import get_reading

    r = get_reading("exit-slip").to_dict()
    f = tmp_path / "mine.json"
    f.write_text(json.dumps(r))
    by_name = episode_key({**TINY, "reading": "exit-slip"}, ("always-open", {}), 3)
    assert by_name == episode_key({**TINY, "reading": str(f)}, ("always-open", {}), 3)
    changed = dict(r)
    number = next(k for k, v in r.items() if isinstance(v, float) and not isinstance(v, bool))
    changed[number] = r[number] * 1.5 + 0.1
    f.write_text(json.dumps(changed))
    assert by_name != episode_key({**TINY, "reading": str(f)}, ("always-open", {}), 3)


def test_a_duplicated_job_is_played_once_and_reported_per_job(tmp_path, monkeypatch):
    played = _counting(monkeypatch)
    seen = []
    out = dc.evaluate_episodes([JOBS[0], JOBS[0]], store=tmp_path / "e.sqlite", on_episode=seen.append)
    assert len(played) == 1 and len(seen) == 2 and out[0] == out[1]
