"""JuPedSim-format trajectories: PedPy loads our file with its walkable area, and PedPy's flow
through the exit line (compute_n_t / compute_flow) and its classic density in the inner vestibule
agree with the engine's own measurements."""

from __future__ import annotations

import json
import math
import sqlite3

import numpy as np
import pedpy
import pytest

from evacgym.cli import main
from evacgym.sfm import EXIT_WIDTH, ROOM_SIZE, Scenario, simulate
from evacgym.sfm.trajectory_io import record_trajectory, walkable_area_wkt, write_jupedsim_sqlite

DT, FPS, N = 5e-4, 10.0, 30


def _load(path):
    traj = pedpy.load_trajectory_from_jupedsim_sqlite(trajectory_file=path)
    area = pedpy.load_walkable_area_from_jupedsim_sqlite(trajectory_file=path)
    con = sqlite3.connect(path)
    meta = dict(con.execute("SELECT key, value FROM metadata").fetchall())
    con.close()
    return traj, area, meta


@pytest.mark.parametrize("layout, holes", [("none", 0), ("one-door", 0), ("two-door", 1)])
def test_pedpy_flow_and_density_agree_with_ours(tmp_path, layout, holes):
    scene = Scenario(layout=layout, n_agents=N)
    res = simulate(scene, seed=3, dt=DT, time_limit=60)
    assert res.finished
    tr = record_trajectory(scene, seed=3, dt=DT, fps=FPS, time_limit=60)
    left = np.isfinite(res.t_evac)
    assert np.array_equal(tr.t_evac[left], res.t_evac[left])  # the recording is the measured run
    path = write_jupedsim_sqlite(tmp_path / f"{layout}.sqlite", tr)

    traj, area, meta = _load(path)
    assert meta["version"] == "2" and float(meta["fps"]) == FPS and traj.frame_rate == FPS
    assert len(area.polygon.interiors) == holes  # the 2-doors middle panel is a hole
    assert traj.data.point.apply(area.polygon.covers).all()  # every recorded point is walkable
    assert set(traj.data.id) == set(range(N))

    # Flow through the exit line: PedPy's crossing frame is the first frame after our exit time.
    (x0, y0), (x1, y1) = json.loads(meta["evacgym_exit_line"])
    nt, crossing = pedpy.compute_n_t(traj_data=traj, measurement_line=pedpy.MeasurementLine([(x0, y0), (x1, y1)]))
    assert len(crossing) >= res.n_target
    for r in crossing.itertuples():
        assert r.frame == math.ceil(res.t_evac[r.id] * FPS - 1e-9)
    t_n = np.sort(crossing.frame.to_numpy())[res.n_target - 1] / FPS
    j_pedpy = res.n_target / t_n
    assert j_pedpy <= res.flow < res.n_target / (t_n - 1 / FPS)  # equal up to PedPy's rounding to frames
    speed = pedpy.compute_individual_speed(traj_data=traj, frame_step=1,
                                           speed_calculation=pedpy.SpeedCalculation.BORDER_SINGLE_SIDED)
    flow = pedpy.compute_flow(nt=nt, crossing_frames=crossing, individual_speed=speed, delta_frame=10,
                              frame_rate=FPS)
    assert len(flow) and (flow["flow"] > 0).all() and np.isfinite(flow["mean_speed"]).all()

    if layout == "none":
        return
    # Classic density in the inner vestibule at our sample times (every 0.5 s = 5 frames).
    xd = ROOM_SIZE + scene.build_layout().d * 0.46
    c = ROOM_SIZE / 2
    inner = pedpy.MeasurementArea([(ROOM_SIZE, c - EXIT_WIDTH / 2), (xd, c - EXIT_WIDTH / 2),
                                   (xd, c + EXIT_WIDTH / 2), (ROOM_SIZE, c + EXIT_WIDTH / 2)])
    dens = pedpy.compute_classic_density(traj_data=traj, measurement_area=inner)
    frames = np.rint(res.sample_times * FPS).astype(int)
    ours = res.inner_density
    theirs = dens.loc[frames, "density"].to_numpy()
    assert np.allclose(theirs, ours, rtol=1e-9, atol=1e-9)
    assert theirs.mean() == pytest.approx(res.mean_inner_density, rel=1e-9)


def test_simulate_cli_writes_a_pedpy_readable_trajectory(tmp_path, capsys):
    out = tmp_path / "run.sqlite"
    assert main(["simulate", "--layout", "two-door", "--n", str(N), "--dt", str(DT), "--seed", "1",
                 "--trajectory", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["trajectory"] == str(out) and summary["finished"]
    traj, area, meta = _load(out)
    assert float(meta["evacgym_flow"]) == pytest.approx(summary["flow"])
    assert json.loads(meta["evacgym_scenario"])["layout"] == "two-door"
    con = sqlite3.connect(out)
    assert {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type = 'table'")} >= {
        "trajectory_data", "metadata", "geometry", "frame_data"}
    con.close()
    assert area.polygon.area > ROOM_SIZE * ROOM_SIZE


def test_walkable_area_is_a_valid_polygon_for_every_paper_layout():
    import shapely

    for lay, d, w in (("none", None, 4), ("one-door", 2, 12), ("two-door", 5, 14)):
        wkt = walkable_area_wkt(Scenario(layout=lay, d=d, w=w).build_layout())
        poly = shapely.from_wkt(wkt)
        assert poly.is_valid and poly.geom_type == "Polygon"
        pedpy.WalkableArea(wkt)


def test_bad_trajectory_options(tmp_path):
    with pytest.raises(ValueError, match="fps"):
        record_trajectory(Scenario(n_agents=5), fps=3.0, dt=2e-3)  # 1/3 s is no multiple of 2 ms
    assert main(["simulate", "--n", "5", "--dt", "5e-4", "--trajectory", str(tmp_path / "x.csv")]) == 2
