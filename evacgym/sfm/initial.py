"""Initial conditions (SPEC §1): random non-overlapping positions and random velocities."""

from __future__ import annotations

import math

import numpy as np

from .geometry import PolygonArea, Region, SpawnAreas

__all__ = ["INITIAL_SPEEDS", "MAX_COVERAGE", "max_agents", "random_positions", "random_velocities", "split_agents"]

#: ``"uniform"``: random direction, speed uniform in ``[0, v_d]`` (default); ``"zero"``: at rest;
#: ``"gaussian"``: each component normal with null mean and s.d. ``sigma`` (the group's phrase in
#: related papers, "random velocities resembling a Gaussian distribution with null mean value";
#: this paper only says "random positions and velocities").
INITIAL_SPEEDS = ("uniform", "zero", "gaussian")

#: Largest fraction of a spawn area that random placement fills: well below random sequential
#: adsorption's jamming coverage (≈ 0.547), where the last agents would need unbounded tries.
MAX_COVERAGE: float = 0.45


def _usable(region: Region, radius: float) -> tuple[float, float, float, float]:
    """Bounds of the centres ``radius`` inside ``region`` [m]."""
    return region.xmin + radius, region.xmax - radius, region.ymin + radius, region.ymax - radius


def split_agents(n: int, weights) -> list[int]:
    """``n`` agents shared among areas in proportion to ``weights`` (largest remainder, ties to the
    first area): the counts sum to ``n``."""
    w = np.asarray(weights, dtype=np.float64)
    quota = n * w / w.sum()
    counts = np.floor(quota).astype(np.int64)
    rest = int(n - counts.sum())
    if rest:
        order = np.argsort(-(quota - counts), kind="stable")
        counts[order[:rest]] += 1
    return [int(c) for c in counts]


def max_agents(region: Region, radius: float) -> int:
    """The largest number of agents of ``radius`` [m] that :func:`random_positions` places in
    ``region``: a coverage of :data:`MAX_COVERAGE` (1 083 agents in the paper's 20 m × 20 m room).
    For :class:`~evacgym.sfm.geometry.SpawnAreas`, the largest ``n`` whose share
    (:func:`split_agents`) fits every part."""
    if isinstance(region, SpawnAreas):
        caps = [max_agents(p, radius) for p in region.parts]
        w = np.asarray(region.weights, dtype=np.float64)
        live = w > 0
        n = int(min(math.floor(c * w.sum() / wi) for c, wi in zip(caps, w) if wi > 0)) + len(caps)
        while n > 0 and any(c > cap for c, cap, ok in zip(split_agents(n, w), caps, live) if ok):
            n -= 1
        return n
    if isinstance(region, PolygonArea):
        return int(MAX_COVERAGE * region.area / (math.pi * radius**2))
    xmin, xmax, ymin, ymax = _usable(region, radius)
    if xmax <= xmin or ymax <= ymin:
        return 0
    area = (xmax - xmin + 2 * radius) * (ymax - ymin + 2 * radius)
    return int(MAX_COVERAGE * area / (math.pi * radius**2))


def random_positions(rng: np.random.Generator, n: int, region: Region, radius: float,
                     max_tries: int = 2000) -> np.ndarray:
    """``(n, 2)`` uniformly random centres in ``region``, at least ``radius`` from its sides and
    ``2 radius`` from each other (sequential rejection sampling with a grid) [m].

    :class:`~evacgym.sfm.geometry.SpawnAreas`: each part gets its share (:func:`split_agents`),
    placed part after part with the same generator; a :class:`~evacgym.sfm.geometry.PolygonArea`
    keeps centres inside the polygon and at least ``radius`` from its edges."""
    if isinstance(region, SpawnAreas):
        cap = max_agents(region, radius)
        if n > cap:
            raise ValueError(f"n_agents={n} is more than the {cap} agents the {len(region.parts)} spawn areas "
                             f"({region.area:.4g} m²) hold at random (coverage <= {MAX_COVERAGE})")
        counts = split_agents(n, region.weights)
        return np.concatenate([random_positions(rng, c, p, radius, max_tries) if c else np.empty((0, 2))
                               for c, p in zip(counts, region.parts)])
    polygon = region if isinstance(region, PolygonArea) else None
    xmin, xmax, ymin, ymax = _usable(region, radius)
    if xmax <= xmin or ymax <= ymin:
        raise ValueError("spawn region is smaller than one agent")
    cap = max_agents(region, radius)
    if n > cap:
        raise ValueError(
            f"n_agents={n} is more than the {cap} agents a {region.xmax - region.xmin:g} × "
            f"{region.ymax - region.ymin:g} m spawn area holds at random (coverage <= {MAX_COVERAGE}); "
            "pass explicit positions"
        )
    cell = 2 * radius
    grid: dict[tuple[int, int], list[int]] = {}
    pos = np.empty((n, 2))
    min_d2 = (2 * radius) ** 2
    for i in range(n):
        for _ in range(max_tries):
            px = rng.uniform(xmin, xmax)
            py = rng.uniform(ymin, ymax)
            if polygon is not None and not (polygon.contains(px, py) and polygon.edge_distance(px, py) >= radius):
                continue
            gx, gy = int(px // cell), int(py // cell)
            ok = True
            for ox in (-1, 0, 1):
                for oy in (-1, 0, 1):
                    for j in grid.get((gx + ox, gy + oy), ()):
                        if (pos[j, 0] - px) ** 2 + (pos[j, 1] - py) ** 2 < min_d2:
                            ok = False
                            break
                    if not ok:
                        break
                if not ok:
                    break
            if ok:
                pos[i] = px, py
                grid.setdefault((gx, gy), []).append(i)
                break
        else:
            # Near the cap a free spot is rare: place the rest on the free points of a fine lattice
            # (only runs that failed before reach this, so earlier results are unchanged).
            _fill_from_lattice(rng, pos, i, (xmin, xmax, ymin, ymax), radius, polygon)
            break
    return pos


def _fill_from_lattice(rng: np.random.Generator, pos: np.ndarray, start: int,
                       bounds: tuple[float, float, float, float], radius: float,
                       polygon: PolygonArea | None = None) -> None:
    """Place agents ``start..`` at uniformly chosen free points of a lattice of spacing ``R/5``
    (inside ``polygon``, at least ``radius`` from its edges, when one is given)."""
    xmin, xmax, ymin, ymax = bounds
    h = radius / 5
    xs = np.linspace(xmin, xmax, max(2, int((xmax - xmin) / h) + 1))
    ys = np.linspace(ymin, ymax, max(2, int((ymax - ymin) / h) + 1))
    free = np.ones((len(xs), len(ys)), dtype=bool)
    reach = 2 * radius
    if polygon is not None:
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        free &= polygon.contains(gx, gy) & (polygon.edge_distance(gx, gy) >= radius)

    def occupy(px: float, py: float) -> None:
        i0, i1 = np.searchsorted(xs, px - reach), np.searchsorted(xs, px + reach, side="right")
        j0, j1 = np.searchsorted(ys, py - reach), np.searchsorted(ys, py + reach, side="right")
        dx2 = (xs[i0:i1, None] - px) ** 2
        dy2 = (ys[None, j0:j1] - py) ** 2
        free[i0:i1, j0:j1] &= dx2 + dy2 >= reach**2

    for k in range(start):
        occupy(pos[k, 0], pos[k, 1])
    for k in range(start, len(pos)):
        cand = np.flatnonzero(free)
        if len(cand) == 0:
            raise ValueError(f"could not place agent {k} of {len(pos)} without overlap; pass explicit positions")
        gi, gj = np.unravel_index(cand[rng.integers(len(cand))], free.shape)
        pos[k] = xs[gi], ys[gj]
        occupy(pos[k, 0], pos[k, 1])


def random_velocities(rng: np.random.Generator, n: int, v_d: float, kind: str = "uniform",
                      sigma: float = 1.0) -> np.ndarray:
    """``(n, 2)`` initial velocities [m/s]: random direction, speed uniform in ``[0, v_d]``; zero;
    or Gaussian components with null mean and s.d. ``sigma`` [m/s]."""
    if kind == "zero":
        return np.zeros((n, 2))
    if kind == "gaussian":
        if isinstance(sigma, bool) or not isinstance(sigma, (int, float)) or not (0.0 <= sigma <= 50.0):
            raise ValueError(f"initial_sigma must be in [0, 50] m/s, got {sigma!r}")
        return rng.normal(0.0, float(sigma), (n, 2))
    if kind != "uniform":
        raise ValueError(f"initial_speed must be one of {INITIAL_SPEEDS}, got {kind!r}")
    angle = rng.uniform(0.0, 2 * math.pi, n)
    speed = rng.uniform(0.0, v_d, n)
    return np.column_stack([speed * np.cos(angle), speed * np.sin(angle)])
