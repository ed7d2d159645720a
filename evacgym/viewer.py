"""See a plan and its evacuation in a browser: one self-contained HTML page.

:func:`plan_html` draws scene plans (walls, doors with the exits marked, the spawn area, the
measurement regions) with their design parameters as a table; :func:`run_html` adds recorded
evacuations: play/pause, a time slider shared by all runs, a frame counter (``id="frame"``),
agents coloured by their overlap (with a colour bar), a density heat map toggle (agents per m² on
a coarse grid, per frame) and the flow curve (cumulative evacuated agents against time, the
current time marked). Two designs side by side share the slider and the metre-to-pixel scale.

The page is one file: inline CSS and JavaScript (canvas), the data embedded as JSON in a
``<script type="application/json" id="evac-data">`` element, nothing fetched from the network.
Coordinates are rounded to centimetres, overlaps to millimetres, times to 10 ms, and frames are
taken at ``fps`` frames per second (2 by default), so a 200-agent run is a few hundred kB.

The module is pure (data in, HTML string out); :func:`add_arguments` and :func:`run` make the
``evacgym view`` command, which writes the page atomically::

    evacgym view --family one-door --param d=4 --param w=6 --out plan.html
    evacgym view --family one-door --param d=4 --param w=6 --compare-param w=8 --run --n 200 --out page.html
"""

from __future__ import annotations

import argparse
import html
import json
import math
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from ._cliargs import MAX_SEED, int_arg, real_arg
from ._fileio import atomic_write_text, check_writable
from .sfm.geometry import Layout
from .sfm.params import RADIUS

__all__ = ["plan_html", "run_html", "Frames", "frames_of", "page_data", "extract_data", "add_arguments", "run",
           "WALL_COLOUR", "DEFAULT_FPS", "DEFAULT_CELL", "DENSITY_MAX", "OVERLAP_MAX"]

#: Colour of the walls on the page (RGB); nothing else on the page uses it (the browser test
#: counts its pixels in a screenshot).
WALL_COLOUR = (30, 58, 138)
#: Frames per second embedded by default.
DEFAULT_FPS = 2.0
#: Side of the density heat map's cells [m].
DEFAULT_CELL = 1.0
#: Density at the top of the heat map's scale [agents/m²].
DENSITY_MAX = 4.0
#: Overlap at the top of the agents' colour scale [m] (the env renderer's scale).
OVERLAP_MAX = 0.15
_MARGIN = 1.6  # metres around the drawing (room for the exit label)


# ------------------------------------------------------------------------------------ frames
@dataclass
class Frames:
    """A run reduced to what the page shows.

    Attributes:
        t: frame times [s], increasing, shape ``(F,)``.
        count: agents drawn in each frame, shape ``(F,)``.
        x, y: agent centres [m], all frames one after another (``count.sum()`` rows).
        overlap: each agent's overlap with agents and walls [m], same rows.
        t_evac: evacuation time of each agent [s] (NaN: did not leave), shape ``(N,)``.
        n_target: agents that had to leave (the run's stop rule).
        summary: scalars for the table (seed, evacuated, flow ...).
    """

    t: np.ndarray
    count: np.ndarray
    x: np.ndarray
    y: np.ndarray
    overlap: np.ndarray
    t_evac: np.ndarray
    n_target: int
    summary: dict = field(default_factory=dict)

    @property
    def n_agents(self) -> int:
        return len(self.t_evac)


def _check_fps(fps: float | None) -> float | None:
    if fps is None:
        return None
    if isinstance(fps, bool) or not isinstance(fps, (int, float, np.number)) or not (0 < fps <= 1000) \
            or not math.isfinite(fps):
        raise ValueError(f"fps must be a number in (0, 1000] frames/s, got {fps!r}")
    return float(fps)


def _pick_times(times: np.ndarray, fps: float | None) -> np.ndarray:
    """Indices into the sorted unique ``times`` of the frames to keep: for each ``k / fps`` up to the
    last time, the latest sample at or before it (all samples when ``fps`` is None)."""
    if fps is None or len(times) == 0:
        return np.arange(len(times))
    grid = np.arange(0, math.floor(times[-1] * fps + 1e-6) + 1) / fps
    idx = np.searchsorted(times, grid + 1e-6, side="right") - 1
    idx = idx[idx >= 0]
    if len(idx) == 0 or idx[0] != 0:
        idx = np.concatenate([[0], idx])  # the first sample, even when it lies after 0
    return np.unique(idx)


def frames_of(source: Any, layout: Layout, *, fps: float | None = DEFAULT_FPS, radius: float = RADIUS) -> Frames:
    """The frames of a run for :func:`run_html`.

    Args:
        source: an :class:`~evacgym.sfm.simulate.EvacuationResult` of ``simulate(..., record=True)``
            (samples every ``sample_interval``), a :class:`~evacgym.sfm.trajectory_io.RecordedTrajectory`
            of ``record_trajectory`` (frames at its ``fps``), or a :class:`Frames` (returned as is).
        layout: the run's scene (its walls enter the overlaps).
        fps: frames per second to keep (the latest sample at or before each ``k / fps``); ``None``
            keeps every sample.
        radius: agent radius [m] for the overlaps.
    """
    from .envs.render import agent_overlaps
    from .sfm.simulate import EvacuationResult
    from .sfm.trajectory_io import RecordedTrajectory

    if isinstance(source, Frames):
        return source
    fps = _check_fps(fps)
    if not (isinstance(radius, (int, float)) and 0 < radius < 5):
        raise ValueError(f"radius must be in (0, 5) m, got {radius!r}")
    if isinstance(source, EvacuationResult):
        tr = source.trajectory
        if tr is None:
            raise ValueError("the EvacuationResult has no trajectory: run simulate(..., record=True)")
        time, x, y = np.asarray(tr.time, float), np.asarray(tr.x, float), np.asarray(tr.y, float)
        t_evac, n_target = np.asarray(source.t_evac, float), int(source.n_target)
        summary = {"seed": source.seed, "n_agents": source.n_agents, "evacuated": source.evacuated,
                   "finished": source.finished, "flow": source.flow, "t_e": source.t_e}
    elif isinstance(source, RecordedTrajectory):
        time = np.asarray(source.frame, float) / source.fps
        x, y = np.asarray(source.x, float), np.asarray(source.y, float)
        t_evac, n_target = np.asarray(source.t_evac, float), int(source.n_target)
        done = np.sort(t_evac[np.isfinite(t_evac)])
        finished = len(done) >= n_target
        t_e = float(done[n_target - 1]) if finished else None
        summary = {"seed": source.meta.get("seed"), "n_agents": len(t_evac), "evacuated": int(len(done)),
                   "finished": finished, "flow": n_target / t_e if t_e else None, "t_e": t_e}
    else:
        raise TypeError(f"a run must be an EvacuationResult (record=True), a RecordedTrajectory or Frames, "
                        f"got {type(source).__name__}")
    if len(time) == 0:
        raise ValueError("the run has no recorded frames (no agent was inside at any sample)")
    order = np.argsort(time, kind="stable")
    time, x, y = time[order], x[order], y[order]
    times, starts = np.unique(time, return_index=True)
    ends = np.append(starts[1:], len(time))
    walls = np.array([[s.x0, s.y0, s.x1, s.y1] for s in layout.walls], dtype=np.float64).reshape(-1, 4)
    keep = _pick_times(times, fps)
    xs, ys, os_, counts = [], [], [], []
    for i in keep:
        a, b = starts[i], ends[i]
        xs.append(x[a:b])
        ys.append(y[a:b])
        os_.append(agent_overlaps(x[a:b], y[a:b], walls, radius))
        counts.append(b - a)
    cat = (lambda parts: np.concatenate(parts) if parts else np.zeros(0))
    return Frames(t=times[keep], count=np.asarray(counts, dtype=np.int64), x=cat(xs), y=cat(ys),
                  overlap=cat(os_), t_evac=t_evac, n_target=n_target, summary=summary)


# -------------------------------------------------------------------------------------- data
def _r(v: float, nd: int = 2) -> float:
    return round(float(v), nd)


def _seg(s) -> list[float]:
    return [_r(s.x0), _r(s.y0), _r(s.x1), _r(s.y1)]


def _rect(r) -> list[float]:
    return [_r(r.xmin), _r(r.xmax), _r(r.ymin), _r(r.ymax)]


def _extent(layout: Layout, frames: Frames | None) -> list[float]:
    xs = [c for s in layout.walls for c in (s.x0, s.x1)] + [c for d in layout.doors for c in (d.segment.x0, d.segment.x1)]
    ys = [c for s in layout.walls for c in (s.y0, s.y1)] + [c for d in layout.doors for c in (d.segment.y0, d.segment.y1)]
    xs += [layout.spawn.xmin, layout.spawn.xmax]
    ys += [layout.spawn.ymin, layout.spawn.ymax]
    if frames is not None and len(frames.x):
        xs += [float(frames.x.min()), float(frames.x.max())]
        ys += [float(frames.y.min()), float(frames.y.max())]
    return [_r(min(xs) - _MARGIN), _r(max(xs) + _MARGIN), _r(min(ys) - _MARGIN), _r(max(ys) + _MARGIN)]


def layout_data(layout: Layout) -> dict:
    """The layout as JSON-ready data (coordinates in metres, rounded to cm)."""
    return {
        "name": layout.name,
        "walls": [_seg(s) + [s.group] for s in layout.walls],
        "doors": [{"name": d.name, "role": d.role, "stage": d.stage, "seg": _seg(d.segment),
                   "normal": [_r(d.normal[0], 4), _r(d.normal[1], 4)]} for d in layout.doors],
        "spawn": _rect(layout.spawn),
        "regions": {k: _rect(r) for k, r in layout.regions.items()},
        "design": {k: float(v) for k, v in layout.design.items()},
    }


def _scalar(v: Any) -> Any:
    """A JSON scalar: numpy numbers as Python ones, non-finite floats as None."""
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    return v if v is None or isinstance(v, str) else str(v)


def _frames_data(fr: Frames) -> dict:
    done = np.sort(fr.t_evac[np.isfinite(fr.t_evac)])
    summ = {str(k): _scalar(v) for k, v in fr.summary.items()}
    return {
        "t": [_r(v) for v in fr.t],
        "n": [int(c) for c in fr.count],
        "x": np.rint(fr.x * 100).astype(np.int64).tolist(),  # cm
        "y": np.rint(fr.y * 100).astype(np.int64).tolist(),
        "o": np.rint(fr.overlap * 1000).astype(np.int64).tolist(),  # mm
        "tEvac": [_r(v) for v in done],
        "nAgents": fr.n_agents,
        "nTarget": fr.n_target,
        "summary": summ,
    }


def page_data(panels: Sequence[tuple[str, Layout, Frames | None]], *, step: float | None = None,
              cell: float = DEFAULT_CELL, radius: float = RADIUS) -> dict:
    """The JSON the page embeds: one entry per panel (title, layout, run or ``None``) and the
    drawing settings. ``step`` is the time between frames of the shared slider [s]."""
    out_panels = []
    for title, layout, fr in panels:
        p = {"title": str(title), "layout": layout_data(layout), "extent": _extent(layout, fr)}
        if fr is not None:
            p["run"] = _frames_data(fr)
        out_panels.append(p)
    return {"version": 1, "panels": out_panels, "step": step, "cell": float(cell), "radius": _r(radius, 4),
            "overlapMax": OVERLAP_MAX, "densityMax": DENSITY_MAX,
            "wallColour": "#%02x%02x%02x" % WALL_COLOUR}


def _json_script(data: dict) -> str:
    text = json.dumps(data, separators=(",", ":"), allow_nan=False)
    # No "<", ">" or "&" inside the <script> element (a title could otherwise close it).
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def extract_data(page: str) -> dict:
    """The JSON a page of this module embeds (for tests and tools)."""
    tag = '<script type="application/json" id="evac-data">'
    a = page.index(tag) + len(tag)
    return json.loads(page[a:page.index("</script>", a)])


# ----------------------------------------------------------------------------------- tables
def _fmt(v: Any) -> str:
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (float, np.floating)):
        return f"{float(v):.4g}"
    return str(v)


def _units(name: str) -> dict[str, str]:
    from .sfm.families import get_family

    try:
        fam = get_family(name)
    except ValueError:
        return {}
    return {p.name: p.unit for p in fam.params}


def _table(panels: Sequence[tuple[str, Layout, Frames | None]]) -> str:
    rows: list[tuple[str, list[str]]] = [("family", [lay.name for _, lay, _ in panels])]
    keys: list[str] = []
    for _, lay, _ in panels:
        keys += [k for k in lay.design if k not in keys]
    for k in keys:
        unit = next((u for _, lay, _ in panels for kk, u in _units(lay.name).items() if kk == k), "")
        label = f"{k} [{unit}]" if unit else k
        rows.append((label, [_fmt(lay.design.get(k)) for _, lay, _ in panels]))
    if any(fr is not None for _, _, fr in panels):
        for key, label in (("n_agents", "agents"), ("seed", "seed"), ("evacuated", "evacuated"),
                           ("finished", "finished (target left)"), ("t_e", "t_e [s]"), ("flow", "flow J [agents/s]")):
            rows.append((label, [_fmt(fr.summary.get(key)) if fr is not None else "–" for _, _, fr in panels]))
    head = "".join(f"<th>{html.escape(str(t))}</th>" for t, _, _ in panels)
    body = "".join(f"<tr><th>{html.escape(label)}</th>" + "".join(f"<td>{html.escape(v)}</td>" for v in vals)
                   + "</tr>" for label, vals in rows)
    return f'<table id="design"><thead><tr><th>design</th>{head}</tr></thead><tbody>{body}</tbody></table>'


# ------------------------------------------------------------------------------------- pages
_CSS = """
body{font-family:system-ui,sans-serif;margin:16px;color:#333;background:#fff}
h1{font-size:1.25em;margin:0 0 8px}
#controls{display:flex;gap:10px;align-items:center;flex-wrap:wrap;margin:6px 0}
#slider{width:360px}
#panels{display:flex;gap:16px;flex-wrap:wrap;align-items:flex-start}
figure{margin:0}
figcaption{font-weight:600;margin:4px 0}
canvas{display:block}
#legend{display:flex;gap:24px;margin:8px 0;font-size:.85em;flex-wrap:wrap}
table{border-collapse:collapse;margin-top:12px;font-size:.9em}
th,td{border:1px solid #ccc;padding:3px 8px;text-align:left}
thead th{background:#f3f3f3}
.note{font-size:.8em;color:#666}
"""

_JS = r"""
(function () {
"use strict";
const D = JSON.parse(document.getElementById("evac-data").textContent);
const P = D.panels, WALL = D.wallColour, R = D.radius;
const RUN_COLOURS = ["#c2410c", "#6d28d9"];
const YLORRD = [[255,255,204],[254,217,118],[253,141,60],[227,26,28],[128,0,38]];
const MAXW = 560, MAXH = 460;
let scale = Infinity;
for (const p of P) {
  const e = p.extent;
  scale = Math.min(scale, MAXW / (e[1] - e[0]), MAXH / (e[3] - e[2]));
}
function setup(canvas, w, h) {
  const r = window.devicePixelRatio || 1;
  canvas.width = Math.round(w * r); canvas.height = Math.round(h * r);
  canvas.style.width = w + "px"; canvas.style.height = h + "px";
  const ctx = canvas.getContext("2d");
  ctx.setTransform(r, 0, 0, r, 0, 0);
  return ctx;
}
function ramp(stops, v) {
  v = Math.max(0, Math.min(1, v)) * (stops.length - 1);
  const i = Math.min(stops.length - 2, Math.floor(v)), f = v - i, a = stops[i], b = stops[i + 1];
  return "rgb(" + [0, 1, 2].map(k => Math.round(a[k] + f * (b[k] - a[k]))).join(",") + ")";
}
const views = P.map((p, i) => {
  const e = p.extent, w = (e[1] - e[0]) * scale, h = (e[3] - e[2]) * scale;
  const ctx = setup(document.getElementById("view" + i), w, h);
  const run = p.run || null;
  let off = null;
  if (run) {  // where each frame starts in the flat arrays
    off = new Int32Array(run.n.length + 1);
    for (let k = 0; k < run.n.length; k++) off[k + 1] = off[k] + run.n[k];
  }
  return {p, e, w, h, ctx, run, off,
          sx: x => (x - e[0]) * scale, sy: y => (e[3] - y) * scale};
});
function line(ctx, v, s, colour, width, dash) {
  ctx.strokeStyle = colour; ctx.lineWidth = width; ctx.setLineDash(dash || []); ctx.lineCap = "butt";
  ctx.beginPath(); ctx.moveTo(v.sx(s[0]), v.sy(s[1])); ctx.lineTo(v.sx(s[2]), v.sy(s[3])); ctx.stroke();
  ctx.setLineDash([]);
}
function rectPath(ctx, v, r) {
  ctx.beginPath();
  ctx.rect(v.sx(r[0]), v.sy(r[3]), (r[1] - r[0]) * scale, (r[3] - r[2]) * scale);
}
// Agents per m² on a grid of D.cell-metre cells over the panel's extent, for one frame.
function density(i, f) {
  const v = views[i], run = v.run, c = D.cell, e = v.e;
  const nx = Math.ceil((e[1] - e[0]) / c - 1e-9), ny = Math.ceil((e[3] - e[2]) / c - 1e-9);
  const values = new Float64Array(nx * ny);
  if (!run) return {nx, ny, x0: e[0], y0: e[2], cell: c, values: Array.from(values)};
  for (let j = v.off[f]; j < v.off[f + 1]; j++) {
    const gx = Math.floor((run.x[j] / 100 - e[0]) / c), gy = Math.floor((run.y[j] / 100 - e[2]) / c);
    if (gx >= 0 && gx < nx && gy >= 0 && gy < ny) values[gy * nx + gx] += 1 / (c * c);
  }
  return {nx, ny, x0: e[0], y0: e[2], cell: c, values: Array.from(values)};
}
// The run's frame shown at time t: the latest at or before t (the first before it starts).
function frameAt(run, t) {
  let lo = 0, hi = run.t.length - 1;
  if (t < run.t[0]) return 0;
  while (lo < hi) { const m = (lo + hi + 1) >> 1; if (run.t[m] <= t + 1e-6) lo = m; else hi = m - 1; }
  return lo;
}
function evacuatedAt(run, t) {
  let n = 0; for (const te of run.tEvac) { if (te <= t + 1e-9) n++; else break; } return n;
}
const heatBox = document.getElementById("heat");
function drawPanel(i, t) {
  const v = views[i], ctx = v.ctx, L = v.p.layout;
  ctx.clearRect(0, 0, v.w, v.h);
  ctx.fillStyle = "#e0f2fe"; rectPath(ctx, v, L.spawn); ctx.fill();
  ctx.font = "11px sans-serif"; ctx.fillStyle = "#0369a1";
  ctx.fillText("spawn", v.sx(L.spawn[0]) + 4, v.sy(L.spawn[3]) + 13);
  for (const [name, r] of Object.entries(L.regions)) {
    ctx.strokeStyle = "#9ca3af"; ctx.lineWidth = 1; ctx.setLineDash([4, 3]); rectPath(ctx, v, r); ctx.stroke();
    ctx.setLineDash([]);
  }
  let f = -1;
  if (v.run) {
    f = frameAt(v.run, t);
    if (heatBox && heatBox.checked) {
      const g = density(i, f);
      for (let k = 0; k < g.values.length; k++) {
        if (g.values[k] <= 0) continue;
        const gx = k % g.nx, gy = Math.floor(k / g.nx);
        ctx.fillStyle = "rgba(124,58,237," + (0.12 + 0.78 * Math.min(1, g.values[k] / D.densityMax)).toFixed(3) + ")";
        ctx.fillRect(v.sx(g.x0 + gx * g.cell), v.sy(g.y0 + (gy + 1) * g.cell), g.cell * scale, g.cell * scale);
      }
    }
  }
  for (const s of L.walls) line(ctx, v, s, WALL, 3);
  for (const d of L.doors) {
    if (d.role === "exit") {
      line(ctx, v, d.seg, "#16a34a", 4);
      ctx.fillStyle = "#15803d"; ctx.font = "bold 11px sans-serif";
      ctx.fillText("EXIT", v.sx(0.5 * (d.seg[0] + d.seg[2])) + 4, v.sy(0.5 * (d.seg[1] + d.seg[3])) - 4);
    } else {
      line(ctx, v, d.seg, "#0d9488", 2, [5, 3]);
    }
  }
  if (v.run) {
    const run = v.run, rr = Math.max(1, R * scale);
    for (let j = v.off[f]; j < v.off[f + 1]; j++) {
      ctx.fillStyle = ramp(YLORRD, run.o[j] / 1000 / D.overlapMax);
      ctx.beginPath(); ctx.arc(v.sx(run.x[j] / 100), v.sy(run.y[j] / 100), rr, 0, 2 * Math.PI); ctx.fill();
      ctx.strokeStyle = "#555"; ctx.lineWidth = 0.5; ctx.stroke();
    }
    const st = document.getElementById("status" + i);
    if (st) st.textContent = "t = " + run.t[f].toFixed(1) + " s, " + run.n[f] + " inside, "
      + evacuatedAt(run, t) + " / " + run.nAgents + " out" + (t > run.t[run.t.length - 1] + 1e-6 ? " (run ended)" : "");
  }
}
function colourBars() {
  const c1 = document.getElementById("bar-overlap"), c2 = document.getElementById("bar-density");
  if (c1) {
    const ctx = setup(c1, 200, 14);
    for (let k = 0; k < 200; k++) { ctx.fillStyle = ramp(YLORRD, k / 199); ctx.fillRect(k, 0, 1, 14); }
  }
  if (c2) {
    const ctx = setup(c2, 200, 14);
    for (let k = 0; k < 200; k++) {
      ctx.fillStyle = "rgba(124,58,237," + (0.12 + 0.78 * k / 199).toFixed(3) + ")"; ctx.fillRect(k, 0, 1, 14);
    }
  }
}
const runs = views.filter(v => v.run);
let nframes = 1, step = D.step || 1, tMax = 0;
for (const v of runs) tMax = Math.max(tMax, v.run.t[v.run.t.length - 1]);
if (runs.length) nframes = Math.floor(tMax / step + 1e-6) + 1;
const flowCanvas = document.getElementById("flow");
let flowCtx = null, FW = 0, FH = 200;
if (flowCanvas) {
  FW = Math.max(420, views.reduce((a, v) => a + v.w, 0) + 16 * (views.length - 1));
  flowCtx = setup(flowCanvas, FW, FH);
}
function drawFlow(t) {
  if (!flowCtx) return;
  const ctx = flowCtx, m = {l: 46, r: 12, t: 10, b: 30};
  let T = tMax, N = 1;
  for (const v of runs) { N = Math.max(N, v.run.nAgents); if (v.run.tEvac.length) T = Math.max(T, v.run.tEvac[v.run.tEvac.length - 1]); }
  T = Math.max(T, step);
  const X = s => m.l + s / T * (FW - m.l - m.r), Y = n => FH - m.b - n / N * (FH - m.t - m.b);
  ctx.clearRect(0, 0, FW, FH);
  ctx.strokeStyle = "#888"; ctx.lineWidth = 1; ctx.beginPath();
  ctx.moveTo(m.l, m.t); ctx.lineTo(m.l, FH - m.b); ctx.lineTo(FW - m.r, FH - m.b); ctx.stroke();
  ctx.fillStyle = "#333"; ctx.font = "11px sans-serif";
  ctx.fillText(String(N), m.l - 28, Y(N) + 4);
  ctx.save(); ctx.translate(12, FH / 2 + 24); ctx.rotate(-Math.PI / 2); ctx.fillText("evacuated", 0, 0); ctx.restore();
  ctx.fillText("t [s]", FW - m.r - 28, FH - 4); ctx.fillText("0", m.l - 3, FH - m.b + 13);
  ctx.fillText(T.toFixed(0), X(T) - 14, FH - m.b + 13);
  runs.forEach((v, k) => {
    const run = v.run, col = RUN_COLOURS[k % RUN_COLOURS.length];
    ctx.strokeStyle = col; ctx.lineWidth = 2; ctx.beginPath(); ctx.moveTo(X(0), Y(0));
    run.tEvac.forEach((te, j) => { ctx.lineTo(X(te), Y(j)); ctx.lineTo(X(te), Y(j + 1)); });
    ctx.lineTo(X(T), Y(run.tEvac.length)); ctx.stroke();
    ctx.setLineDash([3, 3]); ctx.lineWidth = 1; ctx.beginPath();
    ctx.moveTo(X(0), Y(run.nTarget)); ctx.lineTo(X(T), Y(run.nTarget)); ctx.stroke(); ctx.setLineDash([]);
    ctx.fillStyle = col; ctx.beginPath(); ctx.arc(X(Math.min(t, T)), Y(evacuatedAt(run, t)), 4, 0, 2 * Math.PI); ctx.fill();
    ctx.fillText(v.p.title + (run.summary.flow ? "  (J = " + run.summary.flow.toFixed(2) + " /s)" : ""),
                 FW - m.r - 260, FH - m.b - 12 - 14 * (runs.length - 1 - k));
  });
  ctx.strokeStyle = "#111"; ctx.lineWidth = 1; ctx.beginPath();
  ctx.moveTo(X(Math.min(t, T)), m.t); ctx.lineTo(X(Math.min(t, T)), FH - m.b); ctx.stroke();
}
let frame = 0, playing = false, tSim = 0, last = 0, timer = null;
const slider = document.getElementById("slider"), frameEl = document.getElementById("frame");
const timeEl = document.getElementById("time"), playBtn = document.getElementById("play");
const speedSel = document.getElementById("speed");
function show(k) {
  frame = Math.max(0, Math.min(nframes - 1, k));
  const t = frame * step;
  views.forEach((v, i) => drawPanel(i, t));
  drawFlow(t);
  if (slider) slider.value = String(frame);
  if (frameEl) frameEl.textContent = String(frame);
  if (timeEl) timeEl.textContent = t.toFixed(1);
}
function tick() {
  const now = performance.now();
  tSim += (now - last) / 1000 * Number(speedSel ? speedSel.value : 1);
  last = now;
  const k = Math.floor(tSim / step + 1e-9);
  if (k >= nframes - 1) { show(nframes - 1); pause(); return; }
  if (k !== frame) show(k);
}
function play() {
  if (playing || !runs.length) return;
  if (frame >= nframes - 1) show(0);
  playing = true; tSim = frame * step; last = performance.now();
  timer = setInterval(tick, 40);
  if (playBtn) playBtn.textContent = "Pause";
}
function pause() {
  playing = false; if (timer !== null) clearInterval(timer); timer = null;
  if (playBtn) playBtn.textContent = "Play";
}
if (slider) {
  slider.max = String(nframes - 1);
  slider.addEventListener("input", () => { show(Number(slider.value)); tSim = frame * step; last = performance.now(); });
}
if (playBtn) playBtn.addEventListener("click", () => (playing ? pause() : play()));
if (heatBox) heatBox.addEventListener("change", () => show(frame));
document.addEventListener("keydown", ev => {
  if (ev.key === " " && runs.length) { ev.preventDefault(); playing ? pause() : play(); }
});
const nf = document.getElementById("nframes"); if (nf) nf.textContent = String(nframes - 1);
colourBars();
show(0);
window.evacView = {data: D, density, frameAt, evacuatedAt, show, play, pause,
                   frame: () => frame, nframes: () => nframes, playing: () => playing};
})();
"""


def _page(title: str, panels: Sequence[tuple[str, Layout, Frames | None]], data: dict, with_run: bool) -> str:
    figs = "".join(
        f'<figure><figcaption>{html.escape(str(t))}</figcaption><canvas id="view{i}"></canvas>'
        + (f'<div class="note" id="status{i}"></div>' if with_run else "") + "</figure>"
        for i, (t, _, _) in enumerate(panels))
    controls = legend = flow = ""
    if with_run:
        controls = ('<div id="controls"><button id="play" type="button">Play</button>'
                    '<input id="slider" type="range" min="0" max="0" step="1" value="0" aria-label="time">'
                    '<span>frame <span id="frame">0</span> / <span id="nframes">0</span></span>'
                    '<span>t = <span id="time">0.0</span> s</span>'
                    '<label>speed <select id="speed"><option value="1">1×</option><option value="2" selected>2×</option>'
                    '<option value="4">4×</option><option value="8">8×</option></select></label>'
                    '<label><input id="heat" type="checkbox"> density heat map</label></div>')
        legend = ('<div id="legend"><span>overlap 0 <canvas id="bar-overlap" style="display:inline-block;'
                  f'vertical-align:middle"></canvas> ≥ {OVERLAP_MAX * 100:g} cm</span>'
                  '<span>density 0 <canvas id="bar-density" style="display:inline-block;vertical-align:middle">'
                  f'</canvas> ≥ {DENSITY_MAX:g} agents/m² (cells of {data["cell"]:g} m)</span></div>')
        flow = ('<h2 style="font-size:1em;margin:12px 0 4px">Flow: agents evacuated against time '
                '(dashed: the target, 90 %)</h2><canvas id="flow"></canvas>')
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>"
            f"<h1>{html.escape(title)}</h1>{controls}<div id=\"panels\">{figs}</div>{legend}{flow}"
            f"{_table(panels)}"
            '<p class="note">Walls dark blue, exits green, inner doors dashed teal, spawn area light blue, '
            "measurement regions dashed grey. Written by evacgym.viewer.</p>"
            f'<script type="application/json" id="evac-data">{_json_script(data)}</script>'
            f"<script>{_JS}</script></body></html>\n")


def _check_panels(items: Sequence, n_fields: int, what: str) -> None:
    if isinstance(items, (str, bytes)) or not isinstance(items, Sequence) or not 1 <= len(items) <= 2:
        raise ValueError(f"{what}: give one or two ({'title, layout' if n_fields == 2 else 'title, layout, run'}) "
                         f"tuples, got {type(items).__name__} of length {len(items) if hasattr(items, '__len__') else '?'}")
    for i, it in enumerate(items):
        if not (isinstance(it, (tuple, list)) and len(it) == n_fields):
            raise ValueError(f"{what}[{i}]: expected a tuple of {n_fields}, got {it!r:.80}")
        if not isinstance(it[1], Layout):
            raise ValueError(f"{what}[{i}]: the layout must be an evacgym.sfm.geometry.Layout, got {type(it[1]).__name__}")


def plan_html(layouts: Sequence[tuple[str, Layout]], *, title: str = "evacgym plan") -> str:
    """One self-contained HTML page drawing one or two plans side by side (same scale) with
    their design parameters as a table."""
    _check_panels(layouts, 2, "layouts")
    panels = [(t, lay, None) for t, lay in layouts]
    return _page(title, panels, page_data(panels), with_run=False)


def run_html(runs: Sequence[tuple[str, Layout, Any]], *, fps: float | None = DEFAULT_FPS,
             cell: float = DEFAULT_CELL, radius: float = RADIUS, title: str = "evacgym evacuation") -> str:
    """One self-contained HTML page playing one or two evacuations side by side.

    Args:
        runs: ``(title, layout, run)`` tuples, one or two; ``run`` is an ``EvacuationResult`` of
            ``simulate(..., record=True)``, a ``RecordedTrajectory`` or :class:`Frames`.
        fps: frames per second embedded (``None``: every recorded sample).
        cell: side of the density heat map's cells [m], in (0, 10].
        radius: agent radius [m] (drawn to scale; enters the overlaps).
    """
    _check_panels(runs, 3, "runs")
    if isinstance(cell, bool) or not isinstance(cell, (int, float)) or not 0 < cell <= 10:
        raise ValueError(f"cell must be in (0, 10] m, got {cell!r}")
    fps = _check_fps(fps)
    panels = [(t, lay, frames_of(src, lay, fps=fps, radius=radius)) for t, lay, src in runs]
    if fps is not None:
        step = 1.0 / fps
    else:
        diffs = [np.diff(fr.t) for _, _, fr in panels if len(fr.t) > 1]
        step = float(min(d.min() for d in diffs)) if diffs else 1.0
    return _page(title, panels, page_data(panels, step=step, cell=cell, radius=radius), with_run=True)


# ---------------------------------------------------------------------------------------- CLI
def add_arguments(p: argparse.ArgumentParser) -> None:
    """The ``evacgym view`` flags."""
    from .sfm.paper_families import ONE_DOOR

    p.add_argument("--family", default=ONE_DOOR.name, help="scene family by name (default one-door)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="a family parameter (repeat; the others take the family's defaults)")
    p.add_argument("--compare-param", dest="compare_param", action="append", default=[], metavar="NAME=VALUE",
                   help="a second design, side by side: these parameters changed from --param (repeat)")
    p.add_argument("--run", action="store_true", help="simulate each design and show its evacuation "
                                                      "(without it: the plan only)")
    p.add_argument("--n", type=int_arg(1, 100_000), default=200, help="agents (default 200)")
    p.add_argument("--seed", type=int_arg(0, MAX_SEED), default=0, help="seed of the initial condition (default 0)")
    p.add_argument("--fps", type=real_arg(0, 1000, low_open=True, unit="frames/s"), default=DEFAULT_FPS,
                   help="frames per second embedded in the page (default 2; 1/fps must be a multiple of the step)")
    p.add_argument("--time-limit", dest="time_limit", type=real_arg(0, 3600, low_open=True, unit="s"), default=300.0,
                   help="simulated time limit [s] (default 300)")
    p.add_argument("--cell", type=real_arg(0, 10, low_open=True, unit="m"), default=DEFAULT_CELL,
                   help="density heat map cell side [m] (default 1)")
    p.add_argument("--out", required=True, help="the HTML file to write")


def _params(items: Sequence[str], flag: str) -> dict[str, float]:
    out: dict[str, float] = {}
    for it in items:
        name, eq, value = it.partition("=")
        name = name.strip()
        if not eq or not name:
            raise ValueError(f"{flag} must be NAME=VALUE (e.g. w=6), got {it!r}")
        if name in out:
            raise ValueError(f"{flag} {name} is given twice")
        try:
            v = float(value)
        except ValueError:
            raise ValueError(f"{flag} {name}: expected a number, got {value!r}") from None
        if not math.isfinite(v):
            raise ValueError(f"{flag} {name}: expected a finite number, got {value!r}")
        out[name] = v
    return out


def _title(family: str, values: Mapping[str, float]) -> str:
    return family + " " + " ".join(f"{k}={v:g}" for k, v in values.items())


def run(args: argparse.Namespace) -> int:
    """Build the design(s), check ``--out``, simulate when ``--run``, write the page atomically."""
    from .sfm.families import get_family

    family = get_family(args.family)  # ValueError naming the registered families
    base = _params(args.param, "--param")
    designs = [family.values(base)]  # ValueError naming a bad parameter and its range
    if args.compare_param:
        designs.append(family.values({**base, **_params(args.compare_param, "--compare-param")}))
    if not str(args.out).lower().endswith((".html", ".htm")):
        raise ValueError(f"--out must end in .html, got {args.out!r}")
    layouts = [family.build(v) for v in designs]
    check_writable(args.out, "--out")
    titles = [_title(family.name, v) for v in designs]
    if len(titles) == 2 and titles[0] == titles[1]:
        titles = [titles[0] + " (A)", titles[1] + " (B)"]
    if not args.run:
        page = plan_html(list(zip(titles, layouts)), title=" vs ".join(titles))
    else:
        from .sfm.simulate import Scenario
        from .sfm.trajectory_io import record_trajectory

        recs = []
        for v in designs:
            scene = Scenario(layout=family.name, d=v.get("d"), w=v.get("w"), n_agents=args.n,
                             design={k: x for k, x in v.items() if k not in ("d", "w")})
            recs.append(record_trajectory(scene, seed=args.seed, fps=args.fps, time_limit=args.time_limit,
                                          routing=family.routing))
        page = run_html([(t, lay, r) for t, lay, r in zip(titles, layouts, recs)], fps=args.fps,
                        cell=args.cell, title=" vs ".join(titles))
    atomic_write_text(args.out, page)
    print(f"view: wrote {args.out} ({len(page.encode()) / 1024:.0f} kB)")
    return 0
