"""Contextual design policies: a crowd (``v_d``, ``N``) in, a vestibule design ``(d, w)`` out.

A *contextual design policy* is trained once, on simulations at many contexts, and then chooses a
design for any context of its training box **without simulating** (``act(context)``).

* :class:`SurrogatePolicy` — numpy only. It fits a ridge regression on polynomial features of the
  four inputs normalised onto ``[-1, 1]`` (``v_d`` over ``vd_range``, ``N`` over ``n_range``, ``d``
  over ``d_bounds``, ``w`` over ``w_bounds``) to a target ``y`` to maximise (the study passes
  ``log J`` of each simulation). The polynomial's total degree and the ridge penalty are chosen by
  K-fold cross-validation (mean squared error, folds from ``seed``). ``act(context)`` is the argmax
  of the fitted model over a dense design grid (``design_grid`` points per axis, box edges
  included), ties to the first grid point. ``to_dict()`` / ``from_dict()`` round-trip through JSON.
* :class:`ContextualPPO` — SB3 PPO on the contextual design bandit: the observation is the context
  normalised as ``VestibuleDesign-v0`` does (``v_d_bounds`` / ``n_agents_bounds`` set to the
  training box), the action the env's normalised design, each episode one step whose context is
  drawn uniformly from the box. The rewards come from a callback ``request(items) -> rewards``
  (items ``(v_d, n, d, w, seed)``), so the caller decides how simulations run; the study passes
  the env's raw reward with ``overlap_weight = 0`` (``reference=None``: the flow ``J``), which
  costs one simulation per env step.

* :class:`ContextualSurrogate` — :class:`SurrogatePolicy` for any number of context and design
  numbers (the building benchmark: 7 context numbers, 10 design numbers): the same ridge regression
  on polynomial features of the inputs normalised onto ``[-1, 1]`` over named boxes, degree and
  penalty by K-fold cross-validation; ``act(context)`` maximises the model over a fixed candidate
  set of designs (``n_candidates`` uniform points of the design box from the policy's seed, plus
  the box centre) and then refines the best few by coordinate search with halving steps, inside
  the box. No simulation at ``act``.

Simulations are the caller's (the study runs them through :class:`evacgym.runs.cache.CachedRuns`).
"""

from __future__ import annotations

import itertools
import math
from typing import Any, Callable, Mapping, Sequence

import numpy as np

__all__ = ["SurrogatePolicy", "ContextualSurrogate", "ContextualPPO", "poly_exponents", "normalise", "denormalise"]


def normalise(x, lo: float, hi: float) -> np.ndarray:
    """Affine map of ``[lo, hi]`` onto ``[-1, 1]`` (``lo == hi`` maps to 0)."""
    x = np.asarray(x, dtype=float)
    if hi == lo:
        return np.zeros_like(x)
    return 2.0 * (x - lo) / (hi - lo) - 1.0


def denormalise(a, lo: float, hi: float) -> np.ndarray:
    """Inverse of :func:`normalise`."""
    return lo + (np.asarray(a, dtype=float) + 1.0) / 2.0 * (hi - lo)


def poly_exponents(n_vars: int, degree: int) -> list[tuple[int, ...]]:
    """Exponent tuples of every monomial of total degree ``<= degree`` in ``n_vars`` variables,
    the constant first, then by degree (deterministic order)."""
    out = []
    for deg in range(degree + 1):
        for combo in itertools.combinations_with_replacement(range(n_vars), deg):
            e = [0] * n_vars
            for i in combo:
                e[i] += 1
            out.append(tuple(e))
    return out


def _features(z: np.ndarray, exps: Sequence[Sequence[int]]) -> np.ndarray:
    z = np.atleast_2d(np.asarray(z, dtype=float))
    e = np.asarray(exps, dtype=int)  # (m, n_vars)
    return np.prod(z[:, None, :] ** e[None, :, :], axis=2)


def _pair(name: str, v) -> tuple[float, float]:
    try:
        lo, hi = (float(x) for x in v)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair (low, high), got {v!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
        raise ValueError(f"{name} must be finite with low <= high, got {v!r}")
    return lo, hi


class _RidgeSurrogate:
    """Ridge regression on polynomial features of the normalised inputs ``_z(context, design)``
    (``n_inputs`` columns, given by the subclass), degree and penalty chosen by K-fold
    cross-validation; the shared part of :class:`SurrogatePolicy` and :class:`ContextualSurrogate`."""

    n_inputs: int

    def _init_fit(self, degrees: Sequence[int], alphas: Sequence[float], folds: int, seed: int,
                  max_degree: int) -> None:
        """Check and keep the fit's settings; no model yet."""
        self.degrees = tuple(int(x) for x in degrees)
        if not self.degrees or any(x < 0 or x > max_degree for x in self.degrees):
            raise ValueError(f"degrees must be integers in [0, {max_degree}], got {degrees!r}")
        self.alphas = tuple(float(a) for a in alphas)
        if not self.alphas or any(not (a >= 0 and math.isfinite(a)) for a in self.alphas):
            raise ValueError(f"alphas must be finite and >= 0, got {alphas!r}")
        if int(folds) < 2:
            raise ValueError(f"folds must be >= 2, got {folds!r}")
        self.folds, self.seed = int(folds), int(seed)
        self.degree: int | None = None
        self.alpha: float | None = None
        self.exponents: list[tuple[int, ...]] = []
        self.coef: np.ndarray | None = None
        self.mu: np.ndarray | None = None
        self.sd: np.ndarray | None = None
        self.cv: list[dict] = []
        self.n_train = 0
        self.train_rmse: float | None = None
        self.cov: np.ndarray | None = None  # (G^T G + P)^-1 of the final fit (standardised features)
        self.noise: float | None = None  # the chosen fit's cross-validated MSE: the variance of one prediction

    def _z(self, X_context, X_design) -> np.ndarray:  # pragma: no cover - each subclass has its own
        raise NotImplementedError

    @staticmethod
    def _standardised(F: np.ndarray, mu, sd) -> np.ndarray:
        G = (F - mu) / sd
        G[:, 0] = 1.0
        return G

    @staticmethod
    def _normal_matrix(G: np.ndarray, alpha: float) -> np.ndarray:
        """``GᵀG + P``, the penalty ``P`` on every column but the constant."""
        P = alpha * np.eye(G.shape[1])
        P[0, 0] = 0.0
        return G.T @ G + P

    @classmethod
    def _solve(cls, F: np.ndarray, y: np.ndarray, alpha: float):
        """Ridge on standardised non-constant columns; returns (coef, mu, sd) in raw-feature terms."""
        mu = F.mean(axis=0)
        sd = F.std(axis=0)
        mu[0], sd[0] = 0.0, 1.0  # the constant column
        sd = np.where(sd > 0, sd, 1.0)
        G = cls._standardised(F, mu, sd)
        coef = np.linalg.lstsq(cls._normal_matrix(G, alpha), G.T @ y, rcond=None)[0]
        return coef, mu, sd

    @classmethod
    def _apply(cls, F: np.ndarray, coef, mu, sd) -> np.ndarray:
        return cls._standardised(F, mu, sd) @ coef

    def fit(self, X_context, X_design, y):
        """Fit to ``y`` (to be maximised) at rows of context numbers ``X_context`` and design numbers
        ``X_design`` (the subclass's order); degree and penalty by K-fold cross-validation (mean
        squared error). Returns ``self``."""
        z = self._z(X_context, X_design)
        y = np.asarray(y, dtype=float).ravel()
        if y.shape[0] != z.shape[0]:
            raise ValueError(f"y must have one value per row, got {y.shape[0]} values for {z.shape[0]} rows")
        if not np.all(np.isfinite(y)) or not np.all(np.isfinite(z)):
            raise ValueError("X_context, X_design and y must be finite")
        n = len(y)
        if n < 3:
            raise ValueError(f"fit needs at least 3 samples, got {n}")
        k = min(self.folds, n)
        order = np.random.default_rng([self.seed, 0xCF]).permutation(n)
        fold_of = np.empty(n, dtype=int)
        fold_of[order] = np.arange(n) % k
        self.cv = []
        best = None
        for deg in self.degrees:
            exps = poly_exponents(self.n_inputs, deg)
            F = _features(z, exps)
            for a in self.alphas:
                if a == 0 and F.shape[1] > n * (k - 1) / k:
                    continue  # unpenalised and under-determined
                sse = 0.0
                for f in range(k):
                    tr, te = fold_of != f, fold_of == f
                    coef, mu, sd = self._solve(F[tr], y[tr], a)
                    sse += float(np.sum((self._apply(F[te], coef, mu, sd) - y[te]) ** 2))
                mse = sse / n
                self.cv.append({"degree": deg, "alpha": a, "cv_mse": mse, "n_features": len(exps)})
                if best is None or mse < best[0] - 1e-15:
                    best = (mse, deg, a)
        if best is None:
            raise ValueError("no (degree, alpha) candidate could be fitted; add alphas > 0")
        _, self.degree, self.alpha = best
        self.exponents = poly_exponents(self.n_inputs, self.degree)
        F = _features(z, self.exponents)
        self.coef, self.mu, self.sd = self._solve(F, y, self.alpha)
        self.cov = np.linalg.pinv(self._normal_matrix(self._standardised(F, self.mu, self.sd), self.alpha))
        self.noise = float(best[0])
        self.n_train = n
        self.train_rmse = float(np.sqrt(np.mean((self._apply(F, self.coef, self.mu, self.sd) - y) ** 2)))
        return self

    @property
    def fitted(self) -> bool:
        return self.coef is not None

    def predict(self, X_context, X_design) -> np.ndarray:
        """The fitted ``y`` at (context, design) rows (a single context row is broadcast)."""
        if not self.fitted:
            raise RuntimeError(f"{type(self).__name__}: fit() first")
        F = _features(self._z(X_context, X_design), self.exponents)
        return self._apply(F, self.coef, self.mu, self.sd)

    def predict_sd(self, X_context, X_design) -> np.ndarray:
        """The standard deviation of the fitted mean at (context, design) rows, in ``y``'s units: the
        ridge posterior ``sqrt(s² gᵀ (GᵀG + P)⁻¹ g)`` with ``s²`` the fit's cross-validated MSE. It
        grows away from the training rows (the model's own uncertainty, not the run-to-run noise)."""
        if not self.fitted or self.cov is None or self.noise is None:
            raise RuntimeError(f"{type(self).__name__}: fit() first (a policy loaded from version 1 has no covariance)")
        G = self._standardised(_features(self._z(X_context, X_design), self.exponents), self.mu, self.sd)
        return np.sqrt(np.maximum(self.noise * np.einsum("ij,jk,ik->i", G, self.cov, G), 0.0))


class SurrogatePolicy(_RidgeSurrogate):
    """Ridge regression on polynomial features of (context, design); acts by argmax over designs.

    Args:
        vd_range, n_range: the context box (desired speed [m/s], agents); inputs are normalised over it.
        d_bounds, w_bounds: the design box [agent diameters].
        degrees: candidate total degrees of the polynomial (cross-validated).
        alphas: candidate ridge penalties (on standardised features; the constant is not penalised).
        folds: cross-validation folds (at most the number of samples).
        seed: shuffles the folds (the only randomness; same seed and data, same policy).
        design_grid: points per design axis for ``act`` (``(n_d, n_w)``).
    """

    def __init__(self, vd_range=(1.0, 6.0), n_range=(100, 600), d_bounds=(2.0, 5.0), w_bounds=(2.0, 14.0), *,
                 degrees: Sequence[int] = (1, 2, 3, 4), alphas: Sequence[float] = (1e-3, 1e-2, 1e-1, 1.0, 10.0),
                 folds: int = 5, seed: int = 0, design_grid: tuple[int, int] = (31, 121)) -> None:
        self.vd_range = _pair("vd_range", vd_range)
        self.n_range = _pair("n_range", n_range)
        self.d_bounds = _pair("d_bounds", d_bounds)
        self.w_bounds = _pair("w_bounds", w_bounds)
        self._init_fit(degrees, alphas, folds, seed, max_degree=8)
        self.design_grid = (int(design_grid[0]), int(design_grid[1]))
        if min(self.design_grid) < 2:
            raise ValueError(f"design_grid must have >= 2 points per axis, got {design_grid!r}")

    n_inputs = 4  # (v_d, n, d, w)

    # -------------------------------------------------------------------------- inputs
    def _z(self, X_context, X_design) -> np.ndarray:
        c = np.atleast_2d(np.asarray(X_context, dtype=float))
        x = np.atleast_2d(np.asarray(X_design, dtype=float))
        if c.shape[1] != 2 or x.shape[1] != 2:
            raise ValueError(f"X_context and X_design must have 2 columns ((v_d, n) and (d, w)), got shapes "
                             f"{c.shape} and {x.shape}")
        if c.shape[0] != x.shape[0]:
            if c.shape[0] == 1:
                c = np.repeat(c, x.shape[0], axis=0)
            else:
                raise ValueError(f"X_context and X_design must have as many rows, got {c.shape[0]} and {x.shape[0]}")
        return np.column_stack([normalise(c[:, 0], *self.vd_range), normalise(c[:, 1], *self.n_range),
                                normalise(x[:, 0], *self.d_bounds), normalise(x[:, 1], *self.w_bounds)])

    def designs(self) -> np.ndarray:
        """The dense design grid ``act`` maximises over (rows ``(d, w)``, ``d`` major)."""
        d = np.linspace(*self.d_bounds, self.design_grid[0])
        w = np.linspace(*self.w_bounds, self.design_grid[1])
        return np.array([(a, b) for a in d for b in w], dtype=float)

    def act(self, context) -> tuple[float, float]:
        """The design ``(d, w)`` maximising the fitted model at ``context = (v_d, n)``; no simulation.

        Raises ``ValueError`` for a context outside the training box (the model would extrapolate)."""
        v, n = (float(x) for x in context)
        for name, val, (lo, hi) in (("v_d", v, self.vd_range), ("n_agents", n, self.n_range)):
            if not (math.isfinite(val) and lo - 1e-9 <= val <= hi + 1e-9):
                raise ValueError(f"context {name}={val:g} is outside the training range [{lo:g}, {hi:g}]")
        grid = self.designs()
        pred = self.predict([[v, n]], grid)
        i = int(np.argmax(pred))
        return float(grid[i, 0]), float(grid[i, 1])

    # -------------------------------------------------------------------------- JSON
    def to_dict(self) -> dict:
        """Everything needed to act again (JSON-ready)."""
        return {"kind": "SurrogatePolicy", "version": 1, "vd_range": list(self.vd_range), "n_range": list(self.n_range),
                "d_bounds": list(self.d_bounds), "w_bounds": list(self.w_bounds), "degrees": list(self.degrees),
                "alphas": list(self.alphas), "folds": self.folds, "seed": self.seed,
                "design_grid": list(self.design_grid), "degree": self.degree, "alpha": self.alpha,
                "exponents": [list(e) for e in self.exponents],
                "coef": None if self.coef is None else [float(x) for x in self.coef],
                "mu": None if self.mu is None else [float(x) for x in self.mu],
                "sd": None if self.sd is None else [float(x) for x in self.sd],
                "cv": self.cv, "n_train": self.n_train, "train_rmse": self.train_rmse}

    @classmethod
    def from_dict(cls, data: dict) -> "SurrogatePolicy":
        if data.get("kind") != "SurrogatePolicy":
            raise ValueError(f"not a SurrogatePolicy dict (kind={data.get('kind')!r})")
        p = cls(data["vd_range"], data["n_range"], data["d_bounds"], data["w_bounds"], degrees=data["degrees"],
                alphas=data["alphas"], folds=data["folds"], seed=data["seed"], design_grid=tuple(data["design_grid"]))
        p.degree, p.alpha = data["degree"], data["alpha"]
        p.exponents = [tuple(int(x) for x in e) for e in data["exponents"]]
        for name in ("coef", "mu", "sd"):
            v = data.get(name)
            setattr(p, name, None if v is None else np.asarray(v, dtype=float))
        p.cv, p.n_train, p.train_rmse = list(data.get("cv") or []), int(data.get("n_train") or 0), data.get("train_rmse")
        return p


# ------------------------------------------------------------------------- n-dim surrogate
def _box(name: str, box: Mapping[str, Sequence[float]]) -> dict[str, tuple[float, float]]:
    if not isinstance(box, Mapping) or not box:
        raise ValueError(f"{name} must be a non-empty mapping {{name: (low, high)}}, got {box!r}")
    return {str(k): _pair(f"{name}[{k!r}]", v) for k, v in box.items()}


class ContextualSurrogate(_RidgeSurrogate):
    """Ridge regression on polynomial features of (context, design) for named boxes; acts by
    maximising the model over designs (see the module doc).

    Args:
        context_box: ``{name: (low, high)}`` of the context numbers (the training box; inputs are
            normalised over it; ``act`` refuses a context outside it).
        design_box: ``{name: (low, high)}`` of the design numbers (the order of a design vector).
        degrees, alphas, folds, seed: as :class:`SurrogatePolicy` (the seed also draws the candidates).
        n_candidates: random designs ``act`` scores before refining (>= 16).
        refine: how many of the best candidates are refined; ``refine_steps`` halvings of the
            coordinate step (from 1/4 of the box) each.
        pessimism: ``act`` maximises ``predict − pessimism · predict_sd`` (``>= 0``; 0: the model's
            mean). A positive value keeps the design where the model was trained instead of where it
            extrapolates (a lower confidence bound).
    """

    def __init__(self, context_box: Mapping[str, Sequence[float]], design_box: Mapping[str, Sequence[float]], *,
                 degrees: Sequence[int] = (1, 2), alphas: Sequence[float] = (1e-2, 1e-1, 1.0, 10.0, 100.0),
                 folds: int = 5, seed: int = 0, n_candidates: int = 4096, refine: int = 4,
                 refine_steps: int = 8, pessimism: float = 0.0) -> None:
        self.context_box = _box("context_box", context_box)
        self.design_box = _box("design_box", design_box)
        clash = set(self.context_box) & set(self.design_box)
        if clash:
            raise ValueError(f"context_box and design_box must not share names, got {sorted(clash)} in both")
        self._init_fit(degrees, alphas, folds, seed, max_degree=4)
        if not 16 <= int(n_candidates) <= 1_000_000:
            raise ValueError(f"n_candidates must be in [16, 1000000], got {n_candidates!r}")
        if not 1 <= int(refine) <= int(n_candidates) or not 0 <= int(refine_steps) <= 30:
            raise ValueError(f"refine must be in [1, n_candidates] and refine_steps in [0, 30], got "
                             f"{refine!r}, {refine_steps!r}")
        self.n_candidates, self.refine, self.refine_steps = int(n_candidates), int(refine), int(refine_steps)
        if isinstance(pessimism, bool) or not isinstance(pessimism, (int, float)) or not (
                math.isfinite(pessimism) and 0 <= pessimism <= 10):
            raise ValueError(f"pessimism must be a number in [0, 10], got {pessimism!r}")
        self.pessimism = float(pessimism)
        self._cand: np.ndarray | None = None

    @property
    def n_inputs(self) -> int:
        return len(self.context_box) + len(self.design_box)

    def _z(self, X_context, X_design) -> np.ndarray:
        c = np.atleast_2d(np.asarray(X_context, dtype=float))
        x = np.atleast_2d(np.asarray(X_design, dtype=float))
        nc, nd = len(self.context_box), len(self.design_box)
        if c.shape[1] != nc or x.shape[1] != nd:
            raise ValueError(f"X_context and X_design must have {nc} and {nd} columns ({tuple(self.context_box)} and "
                             f"{tuple(self.design_box)}), got shapes {c.shape} and {x.shape}")
        if c.shape[0] != x.shape[0]:
            if c.shape[0] != 1:
                raise ValueError(f"X_context and X_design must have as many rows, got {c.shape[0]} and {x.shape[0]}")
            c = np.repeat(c, x.shape[0], axis=0)
        cols = [normalise(c[:, i], *b) for i, b in enumerate(self.context_box.values())]
        cols += [normalise(x[:, i], *b) for i, b in enumerate(self.design_box.values())]
        return np.column_stack(cols)

    def candidates(self) -> np.ndarray:
        """The designs ``act`` scores first: the box centre, then ``n_candidates - 1`` uniform points
        (stream ``[seed, 0xAC7]``)."""
        if self._cand is None:
            lo = np.array([b[0] for b in self.design_box.values()])
            hi = np.array([b[1] for b in self.design_box.values()])
            u = np.random.default_rng([self.seed, 0xAC7]).random((self.n_candidates - 1, len(lo)))
            self._cand = np.vstack([(lo + hi) / 2, lo + u * (hi - lo)])
        return self._cand

    def act(self, context) -> tuple[float, ...]:
        """The design maximising the model at ``context`` (numbers in ``context_box`` order, or a
        mapping by name); no simulation. A context outside the training box raises ``ValueError``."""
        if isinstance(context, Mapping):
            missing = [n for n in self.context_box if n not in context]
            if missing:
                raise ValueError(f"context must give {tuple(self.context_box)}, missing {missing}")
            context = [context[n] for n in self.context_box]
        c = [float(x) for x in context]
        if len(c) != len(self.context_box):
            raise ValueError(f"context must have {len(self.context_box)} numbers {tuple(self.context_box)}, got {len(c)}")
        for name, val, (lo, hi) in zip(self.context_box, c, self.context_box.values()):
            if not (math.isfinite(val) and lo - 1e-9 <= val <= hi + 1e-9):
                raise ValueError(f"context {name}={val:g} is outside the training range [{lo:g}, {hi:g}]")
        lo = np.array([b[0] for b in self.design_box.values()])
        hi = np.array([b[1] for b in self.design_box.values()])
        score = self.predict if self.pessimism == 0 else (
            lambda cc, xx: self.predict(cc, xx) - self.pessimism * self.predict_sd(cc, xx))
        cand = self.candidates()
        pred = score([c], cand)
        starts = cand[np.argsort(-pred, kind="stable")[:self.refine]]
        best_x, best_y = None, -np.inf
        P = len(lo)
        for x in starts:
            x = x.copy()
            fx = float(score([c], x[None, :])[0])
            step = 0.25 * (hi - lo)
            for _ in range(self.refine_steps):
                moved = True
                while moved:
                    moved = False
                    nb = np.repeat(x[None, :], 2 * P, axis=0)
                    nb[np.arange(P), np.arange(P)] += step
                    nb[P + np.arange(P), np.arange(P)] -= step
                    nb = np.clip(nb, lo, hi)
                    pv = score([c], nb)
                    j = int(np.argmax(pv))
                    if pv[j] > fx + 1e-12:
                        x, fx, moved = nb[j], float(pv[j]), True
                step = step / 2
            if fx > best_y:
                best_x, best_y = x, fx
        return tuple(float(v) for v in best_x)

    def to_dict(self) -> dict:
        """Everything needed to act again (JSON-ready)."""
        keep_cov = self.pessimism > 0 and self.cov is not None  # only a pessimistic act needs it
        return {"kind": "ContextualSurrogate", "version": 2, "pessimism": self.pessimism,
                "cov": self.cov.tolist() if keep_cov else None, "noise": self.noise,
                "context_box": {k: list(v) for k, v in self.context_box.items()},
                "design_box": {k: list(v) for k, v in self.design_box.items()}, "degrees": list(self.degrees),
                "alphas": list(self.alphas), "folds": self.folds, "seed": self.seed,
                "n_candidates": self.n_candidates, "refine": self.refine, "refine_steps": self.refine_steps,
                "degree": self.degree, "alpha": self.alpha, "exponents": [list(e) for e in self.exponents],
                "coef": None if self.coef is None else [float(x) for x in self.coef],
                "mu": None if self.mu is None else [float(x) for x in self.mu],
                "sd": None if self.sd is None else [float(x) for x in self.sd],
                "cv": self.cv, "n_train": self.n_train, "train_rmse": self.train_rmse}

    @classmethod
    def from_dict(cls, data: dict) -> "ContextualSurrogate":
        if data.get("kind") != "ContextualSurrogate":
            raise ValueError(f"not a ContextualSurrogate dict (kind={data.get('kind')!r})")
        p = cls(data["context_box"], data["design_box"], degrees=data["degrees"], alphas=data["alphas"],
                folds=data["folds"], seed=data["seed"], n_candidates=data["n_candidates"], refine=data["refine"],
                refine_steps=data["refine_steps"], pessimism=float(data.get("pessimism", 0.0)))
        p.degree, p.alpha = data["degree"], data["alpha"]
        p.cov = None if data.get("cov") is None else np.asarray(data["cov"], dtype=float)
        p.noise = data.get("noise")
        p.exponents = [tuple(int(x) for x in e) for e in data["exponents"]]
        for name in ("coef", "mu", "sd"):
            v = data.get(name)
            setattr(p, name, None if v is None else np.asarray(v, dtype=float))
        p.cv, p.n_train, p.train_rmse = list(data.get("cv") or []), int(data.get("n_train") or 0), data.get("train_rmse")
        return p


# ------------------------------------------------------------------------------- PPO baseline
class ContextualPPO:
    """SB3 PPO on the contextual design bandit (see the module doc).

    Args:
        problem: a :class:`~evacgym.agents.design_problem.DesignProblem` (layout, design box, dt,
            time limit; its ``v_d`` / ``n_agents`` are ignored: contexts are drawn from the box).
        vd_range, n_range: the context box (uniform draws; the observation's normalisation).
        seed: PPO's seed and the context stream's (``numpy.random.default_rng([seed, 0xC0])``).
        n_envs: episodes per rollout step (simulations requested together).
        hyper: PPO settings (defaults for tiny budgets, as :class:`~evacgym.agents.sb3_design.PPOSearcher`).
    """

    def __init__(self, problem, vd_range=(1.0, 6.0), n_range=(100, 600), *, seed: int = 0, n_envs: int = 4,
                 **hyper: Any) -> None:
        self.problem = problem
        self.vd_range = _pair("vd_range", vd_range)
        self.n_range = _pair("n_range", n_range)
        self.seed = int(seed)
        self.n_envs = int(n_envs)
        if self.n_envs < 1:
            raise ValueError(f"n_envs must be >= 1, got {n_envs!r}")
        self.hyper = {"n_steps": 4, "batch_size": 8, "n_epochs": 10, "learning_rate": 1e-3, "ent_coef": 0.0,
                      "log_std_init": -0.5, "net_arch": [32, 32]}
        unknown = set(hyper) - set(self.hyper)
        if unknown:
            raise ValueError(f"ContextualPPO: unknown hyper-parameters {sorted(unknown)}; known: {sorted(self.hyper)}")
        self.hyper.update(hyper)
        self.model = None
        self.steps = 0
        self.history: list[dict] = []

    def env_kwargs(self) -> dict:
        """Keyword arguments of the equivalent ``VestibuleDesign-v0`` (contexts drawn per episode)."""
        lo_n, hi_n = int(round(self.n_range[0])), int(round(self.n_range[1]))
        return self.problem.env_kwargs(context={"v_d": ("uniform", *self.vd_range), "n_agents": ("uniform", lo_n, hi_n)},
                                       v_d_bounds=self.vd_range, n_agents_bounds=(lo_n, hi_n),
                                       n_agents=lo_n, v_d=self.vd_range[0], reference=None)

    def observe(self, v_d: float, n: float) -> np.ndarray:
        """The env's observation of a context (normalised over the box)."""
        return np.array([normalise(v_d, *self.vd_range), normalise(n, *self.n_range)], dtype=np.float32)

    def train(self, request: Callable[[list[tuple]], Sequence[float]], total_steps: int,
              seed_of: Callable[[int], int] = lambda i: i) -> "ContextualPPO":
        """Train for ``total_steps`` env steps (one simulation each), rewards from ``request``.

        ``request(items)``: items ``(v_d, n_agents, d, w, seed)``, returns one reward per item;
        ``seed_of(i)``: the initial condition of the ``i``-th step."""
        import torch
        from stable_baselines3 import PPO
        from stable_baselines3.common.vec_env.base_vec_env import VecEnv

        from ..envs.design import VestibuleDesignEnv

        env = VestibuleDesignEnv(**self.env_kwargs())
        obs_space, act_space = env.observation_space, env.action_space
        env.close()
        outer = self
        rng = np.random.default_rng([self.seed, 0xC0])
        lo_n, hi_n = int(round(self.n_range[0])), int(round(self.n_range[1]))

        def draw():
            return float(round(rng.uniform(*self.vd_range), 3)), int(rng.integers(lo_n, hi_n + 1))

        class _Bandit(VecEnv):
            render_mode = None

            def __init__(self):
                super().__init__(outer.n_envs, obs_space, act_space)
                self.ctx = [draw() for _ in range(outer.n_envs)]
                self._a = None

            def _obs(self):
                return np.stack([outer.observe(*c) for c in self.ctx])

            def reset(self):
                return self._obs()

            def step_async(self, actions):
                self._a = np.clip(np.asarray(actions).reshape(outer.n_envs, -1), -1, 1)

            def step_wait(self):
                items = []
                for c, a in zip(self.ctx, self._a):
                    d, w = outer.problem.to_design(a)
                    items.append((c[0], c[1], d, w, int(seed_of(outer.steps + len(items)))))
                rewards = np.asarray(request(items), dtype=np.float32)
                for it, r in zip(items, rewards):
                    outer.history.append({"v_d": it[0], "n_agents": it[1], "d": it[2], "w": it[3], "seed": it[4],
                                          "reward": float(r)})
                outer.steps += len(items)
                term = [c for c in self.ctx]
                self.ctx = [draw() for _ in range(outer.n_envs)]
                infos = [{"terminal_observation": outer.observe(*c), "TimeLimit.truncated": False} for c in term]
                return self._obs(), rewards, np.ones(outer.n_envs, dtype=bool), infos

            def close(self):
                pass

            def get_attr(self, name, indices=None):
                return [getattr(self, name)] * outer.n_envs

            def set_attr(self, name, value, indices=None):
                setattr(self, name, value)

            def env_method(self, name, *args, indices=None, **kwargs):
                return [None] * outer.n_envs

            def env_is_wrapped(self, wrapper_class, indices=None):
                return [False] * outer.n_envs

            def seed(self, seed=None):
                return [None] * outer.n_envs

        h = self.hyper
        torch.set_num_threads(1)
        rollout = h["n_steps"] * self.n_envs
        if total_steps < rollout:
            raise ValueError(f"total_steps must be >= n_steps * n_envs = {rollout}, got {total_steps}")
        self.model = PPO("MlpPolicy", _Bandit(), n_steps=h["n_steps"], batch_size=min(h["batch_size"], rollout),
                         n_epochs=h["n_epochs"], learning_rate=h["learning_rate"], gamma=0.0, gae_lambda=1.0,
                         ent_coef=h["ent_coef"], normalize_advantage=True,
                         policy_kwargs={"net_arch": dict(pi=list(h["net_arch"]), vf=list(h["net_arch"])),
                                        "log_std_init": h["log_std_init"]},
                         seed=self.seed, device="cpu", verbose=0)
        # whole rollouts only: PPO collects n_steps * n_envs steps per update
        self.model.learn(total_timesteps=(int(total_steps) // rollout) * rollout, progress_bar=False)
        return self

    def act(self, context) -> tuple[float, float]:
        """The deterministic action at ``context = (v_d, n)`` as a design; no simulation."""
        if self.model is None:
            raise RuntimeError("ContextualPPO: train() first")
        a, _ = self.model.predict(self.observe(*context), deterministic=True)
        return self.problem.clip(*self.problem.to_design(np.clip(a, -1, 1)))
