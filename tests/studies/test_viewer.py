"""evacgym.viewer: the self-contained HTML page of a plan and its evacuation.

Pure tests read the HTML and its embedded JSON; the browser tests load the page from a file://
URL in Debian's headless chromium through Selenium (system chromedriver, no network): no console
errors, the frame counter advances while playing, the heat map's densities and the flow curve's
counts equal numpy's, and a screenshot holds the walls' colour along their length.

``python tests/test_viewer.py docs/img/view.png`` remakes the docs screenshot.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import re
import shutil
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from evacgym import viewer
from evacgym.envs.render import agent_overlaps
from evacgym.sfm import Scenario, simulate
from evacgym.sfm.families import get_family
from evacgym.sfm.layouts import make_layout
from evacgym.sfm.params import RADIUS
from evacgym.sfm.trajectory_io import record_trajectory

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
INSTALL = ("apt-get install -y chromium chromium-driver && pip install 'evacgym[view]' "
           "(.ci/run installs them)")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser()
    viewer.add_arguments(p)
    return p


@pytest.fixture(scope="module")
def result():
    """A short recorded run (40 agents, samples every 0.5 s)."""
    return simulate(Scenario(layout="one-door", d=4, w=6, n_agents=40), seed=0, record=True)


@pytest.fixture(scope="module")
def recorded():
    """A short run recorded at 2 fps with record_trajectory, in a wider door design."""
    return record_trajectory(Scenario(layout="one-door", d=4, w=8, n_agents=40), seed=1, fps=2)


# ------------------------------------------------------------------------------- pure: HTML
def test_plan_page_is_self_contained_and_its_data_round_trips():
    a, b = make_layout("one-door", 4, 6), get_family("two-door").build({})
    page = viewer.plan_html([("A", a), ("B", b)])
    assert not re.search(r"""(src|href)\s*=\s*["']?\s*(https?:)?//""", page, re.IGNORECASE)
    assert "<link" not in page.lower() and not re.search(r"<script[^>]*\bsrc\s*=", page, re.IGNORECASE)
    assert "http://" not in page and "https://" not in page
    data = viewer.extract_data(page)
    assert json.loads(json.dumps(data)) == data
    for panel, lay in zip(data["panels"], (a, b)):
        L = panel["layout"]
        assert len(L["walls"]) == len(lay.walls)
        got = np.array([w[:4] for w in L["walls"]])
        want = np.array([[s.x0, s.y0, s.x1, s.y1] for s in lay.walls])
        np.testing.assert_allclose(got, want, atol=0.005)  # rounded to cm
        assert [w[4] for w in L["walls"]] == [s.group for s in lay.walls]
        assert [d["role"] for d in L["doors"]] == [d.role for d in lay.doors]
        assert "exit" in [d["role"] for d in L["doors"]]
        np.testing.assert_allclose(L["spawn"], [lay.spawn.xmin, lay.spawn.xmax, lay.spawn.ymin, lay.spawn.ymax],
                                   atol=0.005)
        assert set(L["regions"]) == set(lay.regions)
        assert L["design"] == lay.design
        e = panel["extent"]  # the whole plan is inside the drawing
        assert e[0] < want[:, [0, 2]].min() and e[1] > want[:, [0, 2]].max()
        assert e[2] < want[:, [1, 3]].min() and e[3] > want[:, [1, 3]].max()
        assert "run" not in panel
    assert 'id="frame"' not in page  # a plan has no player
    # the design table names every parameter of both families
    table = page[page.index('<table id="design">'):]
    for name in ("d", "w", "A", "B"):
        assert f">{name}" in table


def test_a_title_cannot_break_out_of_the_data_script():
    lay = make_layout("one-door", 4, 6)
    title = '</script><script>alert("x")</script> & <b>'
    page = viewer.plan_html([(title, lay)], title=title)
    assert page.count("<script") == 2 and page.count("</script>") == 2
    assert viewer.extract_data(page)["panels"][0]["title"] == title
    assert "<b>" not in page


def test_run_frames_hold_the_trajectory_rounded(result):
    lay = make_layout("one-door", 4, 6)
    page = viewer.run_html([("run", lay, result)], fps=None)
    data = viewer.extract_data(page)
    run = data["panels"][0]["run"]
    tr = result.trajectory
    times = np.unique(tr.time)
    np.testing.assert_allclose(run["t"], times, atol=0.005)
    assert run["n"] == [int((tr.time == t).sum()) for t in times]
    assert len(run["x"]) == len(run["y"]) == len(run["o"]) == sum(run["n"]) == len(tr.time)
    order = np.argsort(tr.time, kind="stable")
    np.testing.assert_allclose(np.array(run["x"]) / 100, tr.x[order], atol=0.005 + 1e-9)
    np.testing.assert_allclose(np.array(run["y"]) / 100, tr.y[order], atol=0.005 + 1e-9)
    # the overlaps of a frame are agent_overlaps' of its agents, in mm
    walls = np.array([[s.x0, s.y0, s.x1, s.y1] for s in lay.walls])
    k = int(np.argmax(run["n"]))
    a = sum(run["n"][:k])
    sel = order[a:a + run["n"][k]]
    want = np.rint(agent_overlaps(tr.x[sel], tr.y[sel], walls, RADIUS) * 1000)
    assert run["o"][a:a + run["n"][k]] == want.astype(int).tolist()
    assert max(run["o"]) > 0  # a jam at the door: some agents touch
    done = np.sort(result.t_evac[np.isfinite(result.t_evac)])
    np.testing.assert_allclose(run["tEvac"], done, atol=0.005)
    assert run["nAgents"] == 40 and run["nTarget"] == result.n_target
    assert run["summary"]["evacuated"] == result.evacuated


def test_same_input_same_page(result, recorded):
    lay = make_layout("one-door", 4, 6)
    assert viewer.run_html([("a", lay, result), ("b", lay, recorded)]) == \
        viewer.run_html([("a", lay, result), ("b", lay, recorded)])


def test_fps_keeps_the_latest_sample_at_or_before_each_tick(result):
    lay = make_layout("one-door", 4, 6)
    data = viewer.extract_data(viewer.run_html([("run", lay, result)], fps=1))
    t = np.array(data["panels"][0]["run"]["t"])
    times = np.unique(result.trajectory.time)
    want = [times[0]] + [times[times <= k + 1e-6].max() for k in range(1, int(times[-1]) + 1)]
    np.testing.assert_allclose(t, np.unique(want), atol=0.005)
    assert data["step"] == 1.0
    assert len(t) < len(times)


def test_two_runs_share_one_page(result, recorded):
    a, b = make_layout("one-door", 4, 6), make_layout("one-door", 4, 8)
    data = viewer.extract_data(viewer.run_html([("w=6", a, result), ("w=8", b, recorded)]))
    assert [p["title"] for p in data["panels"]] == ["w=6", "w=8"]
    rb = data["panels"][1]["run"]
    assert rb["t"][0] == 0.0 and np.allclose(np.diff(rb["t"]), 0.5)  # record_trajectory: frame 0 at t = 0
    assert sum(rb["n"]) == len(recorded.frame)
    assert data["panels"][1]["layout"]["design"] == {"d": 4.0, "w": 8.0}


@pytest.mark.parametrize("call, match", [
    (lambda lay, r: viewer.run_html([("a", lay, r)] * 3), "one or two"),
    (lambda lay, r: viewer.run_html([("a", lay)]), r"runs\[0\]"),
    (lambda lay, r: viewer.run_html([("a", "one-door", r)]), "Layout"),
    (lambda lay, r: viewer.run_html([("a", lay, r)], fps=0), "fps"),
    (lambda lay, r: viewer.run_html([("a", lay, r)], cell=0), "cell"),
    (lambda lay, r: viewer.plan_html([]), "one or two"),
])
def test_bad_input_is_one_line(result, call, match):
    with pytest.raises(ValueError, match=match) as exc:
        call(make_layout("one-door", 4, 6), result)
    assert "\n" not in str(exc.value)


def test_a_result_without_frames_is_refused(result):
    import dataclasses

    from evacgym.sfm.simulate import Trajectory

    r = simulate(Scenario(layout="one-door", d=4, w=6, n_agents=10), seed=0)
    with pytest.raises(ValueError, match="record=True"):
        viewer.run_html([("a", make_layout("one-door", 4, 6), r)])
    empty = dataclasses.replace(result, trajectory=Trajectory(*(np.zeros(0) for _ in range(6))))
    with pytest.raises(ValueError, match="no recorded frames"):
        viewer.run_html([("a", make_layout("one-door", 4, 6), empty)])


# ---------------------------------------------------------------------------------------- CLI
def test_cli_plan_only(tmp_path):
    out = tmp_path / "plan.html"
    assert viewer.run(_parser().parse_args(["--family", "one-door", "--param", "d=3", "--param", "w=5",
                                            "--compare-param", "w=9", "--out", str(out)])) == 0
    data = viewer.extract_data(out.read_text())
    assert [p["layout"]["design"] for p in data["panels"]] == [{"d": 3.0, "w": 5.0}, {"d": 3.0, "w": 9.0}]
    assert all("run" not in p for p in data["panels"])
    assert [p["title"] for p in data["panels"]] == ["one-door d=3 w=5", "one-door d=3 w=9"]


def test_cli_run_simulates_each_design(tmp_path):
    out = tmp_path / "run.html"
    viewer.run(_parser().parse_args(["--param", "d=4", "--param", "w=6", "--compare-param", "w=8", "--run",
                                     "--n", "30", "--seed", "2", "--fps", "1", "--out", str(out)]))
    data = viewer.extract_data(out.read_text())
    ref = record_trajectory(Scenario(layout="one-door", d=4, w=8, n_agents=30), seed=2, fps=1)
    rb = data["panels"][1]["run"]
    assert sum(rb["n"]) == len(ref.frame)  # the same run as record_trajectory's (same seed, same frames)
    np.testing.assert_allclose(np.array(rb["x"]) / 100, ref.x, atol=0.005 + 1e-9)
    assert data["step"] == 1.0 and rb["summary"]["seed"] == 2 and rb["nAgents"] == 30


def test_cli_checks_out_before_simulating(tmp_path, monkeypatch):
    import evacgym.sfm.trajectory_io as tio

    def boom(*a, **k):
        raise AssertionError("simulated before checking --out")

    monkeypatch.setattr(tio, "record_trajectory", boom)
    ro = tmp_path / "ro"
    ro.mkdir()
    (ro / "page.html").write_text("old")
    (ro / "page.html").chmod(0o444)
    with pytest.raises(ValueError, match="--out .*not writable"):
        viewer.run(_parser().parse_args(["--run", "--out", str(ro / "page.html")]))
    assert (ro / "page.html").read_text() == "old"
    (tmp_path / "dir.html").mkdir()
    with pytest.raises(ValueError, match="--out .*is a folder"):
        viewer.run(_parser().parse_args(["--run", "--out", str(tmp_path / "dir.html")]))


@pytest.mark.parametrize("argv, match", [
    (["--param", "w6"], "--param must be NAME=VALUE"),
    (["--param", "w=six"], "--param w: expected a number"),
    (["--param", "w=6", "--param", "w=7"], "given twice"),
    (["--param", "q=1"], "no parameter"),
    (["--param", "w=-3"], "w must be in"),
    (["--compare-param", "w=1e9"], "w must be in"),
    (["--family", "nope"], "nope"),
])
def test_cli_bad_values_are_one_line(tmp_path, argv, match):
    with pytest.raises(ValueError, match=match) as exc:
        viewer.run(_parser().parse_args(argv + ["--out", str(tmp_path / "p.html")]))
    assert "\n" not in str(exc.value)
    assert not (tmp_path / "p.html").exists()


def test_cli_out_must_be_html(tmp_path):
    with pytest.raises(ValueError, match=r"--out must end in \.html"):
        viewer.run(_parser().parse_args(["--out", str(tmp_path / "p.png")]))


# ------------------------------------------------------------------------------------ browser
def _driver(width: int = 1280, height: int = 1100):
    missing = [p for p in (CHROMIUM, CHROMEDRIVER) if not shutil.which(p)]
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        missing.append("selenium")
    if missing:
        pytest.fail(f"the browser test needs {', '.join(missing)}: {INSTALL}")
    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
              f"--window-size={width},{height}", "--force-device-scale-factor=1", "--disable-extensions",
              "--no-first-run", "--disable-background-networking"):
        opts.add_argument(a)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)


@pytest.fixture(scope="module")
def driver():
    d = _driver()
    yield d
    d.quit()


def _severe(driver) -> list:
    return [e for e in driver.get_log("browser") if e.get("level") == "SEVERE"]


def _wall_pixels(png: bytes, tol: int = 10) -> int:
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    return int((np.abs(img - np.array(viewer.WALL_COLOUR)).max(axis=2) <= tol).sum())


def _wall_length_px(driver, layout) -> float:
    scale = driver.execute_script(
        "const e = window.evacView.data.panels[0].extent; return document.getElementById('view0').clientWidth"
        " / (e[1] - e[0]);")
    return sum(s.length for s in layout.walls) * scale


def test_browser_plan_page_shows_the_walls(driver, tmp_path):
    lay = make_layout("one-door", 4, 6)
    page = tmp_path / "plan.html"
    page.write_text(viewer.plan_html([("plan", lay)]))
    driver.get(page.as_uri())
    assert _severe(driver) == []
    n = _wall_pixels(driver.get_screenshot_as_png())
    # lines 3 px wide: at least 2 solid pixels per pixel of wall length (corners overlap a little)
    assert n >= 2 * _wall_length_px(driver, lay) * 0.9


def test_browser_run_page_plays(driver, tmp_path, result, recorded):
    a, b = make_layout("one-door", 4, 6), make_layout("one-door", 4, 8)
    page = tmp_path / "run.html"
    page.write_text(viewer.run_html([("w=6", a, result), ("w=8", b, recorded)]))
    t0 = time.perf_counter()
    driver.get(page.as_uri())
    assert _severe(driver) == []
    frame = driver.find_element("id", "frame")
    assert frame.text == "0"
    driver.find_element("id", "play").click()
    deadline = time.perf_counter() + 10  # ~1 s normally; generous on a loaded machine
    time.sleep(1.0)
    while int(frame.text) == 0 and time.perf_counter() < deadline:
        time.sleep(0.2)
    assert int(frame.text) > 0, "the frame counter did not advance while playing"
    assert driver.execute_script("return window.evacView.playing()")
    driver.find_element("id", "play").click()  # pause
    shown = int(frame.text)
    time.sleep(0.5)
    assert int(frame.text) == shown and not driver.execute_script("return window.evacView.playing()")
    # scrub: the slider sets the frame and the time
    driver.execute_script("const s = document.getElementById('slider'); s.value = '6';"
                          "s.dispatchEvent(new Event('input'));")
    assert frame.text == "6" and driver.find_element("id", "time").text == "3.0"
    # the heat map toggle draws without errors; its densities are numpy's histogram of the frame
    driver.find_element("id", "heat").click()
    data = viewer.extract_data(page.read_text())
    for i in (0, 1):
        run, e = data["panels"][i]["run"], data["panels"][i]["extent"]
        f = driver.execute_script(f"return window.evacView.frameAt(window.evacView.data.panels[{i}].run, 3.0)")
        assert run["t"][f] <= 3.0 + 1e-6 and (f + 1 == len(run["t"]) or run["t"][f + 1] > 3.0)
        g = driver.execute_script(f"return window.evacView.density({i}, {f})")
        a0 = sum(run["n"][:f])
        x = np.array(run["x"][a0:a0 + run["n"][f]]) / 100
        y = np.array(run["y"][a0:a0 + run["n"][f]]) / 100
        gx, gy = np.floor((x - e[0]) / 1.0).astype(int), np.floor((y - e[2]) / 1.0).astype(int)
        want = np.zeros((g["ny"], g["nx"]))
        np.add.at(want, (gy, gx), 1.0)
        np.testing.assert_allclose(np.array(g["values"]).reshape(g["ny"], g["nx"]), want)
        assert np.array(g["values"]).sum() == run["n"][f] > 0
        out = driver.execute_script(f"return window.evacView.evacuatedAt(window.evacView.data.panels[{i}].run, 3.0)")
        assert out == sum(1 for te in run["tEvac"] if te <= 3.0)
    assert _severe(driver) == []
    png = driver.get_screenshot_as_png()
    assert _wall_pixels(png) >= _wall_length_px(driver, a)  # both panels' walls, partly under agents
    print(f"browser run page: {time.perf_counter() - t0:.1f} s")


def screenshot(out: str | os.PathLike) -> None:
    """The docs picture: two 200-agent designs side by side at t = 15 s with the heat map on."""
    from evacgym._fileio import atomic_path

    runs = [(f"one-door d=4 w={w}", make_layout("one-door", 4, w),
             record_trajectory(Scenario(layout="one-door", d=4, w=w, n_agents=200), seed=0, fps=2)) for w in (6, 8)]
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        page = Path(tmp) / "view.html"
        page.write_text(viewer.run_html(runs, title="one-door: vestibule door w = 6 vs 8 agent diameters"))
        d = _driver(1180, 1120)
        try:
            d.get(page.as_uri())
            d.find_element("id", "heat").click()
            d.execute_script("window.evacView.show(30)")
            assert _severe(d) == []
            with atomic_path(out, suffix=".png") as tmp_png:
                tmp_png.write_bytes(d.get_screenshot_as_png())
        finally:
            d.quit()


if __name__ == "__main__":
    screenshot(sys.argv[1] if len(sys.argv) > 1 else "docs/img/view.png")
