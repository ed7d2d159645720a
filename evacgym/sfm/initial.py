"""Initial conditions (SPEC §1): random non-overlapping positions and random velocities."""

from __future__ import annotations

import math

import numpy as np

from .geometry import Region

__all__ = ["INITIAL_SPEEDS", "random_positions", "random_velocities"]

#: ``"uniform"``: random direction, speed uniform in ``[0, v_d]`` (default); ``"zero"``: at rest;
#: ``"gaussian"``: each component normal with null mean and s.d. ``sigma`` (the group's phrase in
#: related papers, "random velocities resembling a Gaussian distribution with null mean value";
#: this paper only says "random positions and velocities").
INITIAL_SPEEDS = ("uniform", "zero", "gaussian")


def random_positions(rng: np.random.Generator, n: int, region: Region, radius: float,
                     max_tries: int = 2000) -> np.ndarray:
    """``(n, 2)`` uniformly random centres in ``region``, at least ``radius`` from its sides and
    ``2 radius`` from each other (sequential rejection sampling with a grid) [m]."""
    xmin, xmax = region.xmin + radius, region.xmax - radius
    ymin, ymax = region.ymin + radius, region.ymax - radius
    if xmax <= xmin or ymax <= ymin:
        raise ValueError("spawn region is smaller than one agent")
    # A square lattice at spacing 2R is the densest arrangement a random sequential fill can hope
    # to approach only far below it (jamming ≈ 0.547 coverage); refuse impossible requests early.
    coverage = n * math.pi * radius**2 / ((xmax - xmin + 2 * radius) * (ymax - ymin + 2 * radius))
    if coverage > 0.5:
        raise ValueError(
            f"n_agents={n} cannot be placed at random without overlap in a "
            f"{region.xmax - region.xmin:g} × {region.ymax - region.ymin:g} m area (coverage {coverage:.2f} > 0.5); "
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
            raise ValueError(f"could not place agent {i} of {n} without overlap; pass explicit positions")
    return pos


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
