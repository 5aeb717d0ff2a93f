"""Guidance force (potential hybrid control), SPEC section 5.

All positions are in the haptic device's normalized workspace (each axis in [0, 1],
device axes x right, y up, z toward the operator); the target is mapped into the same
space (see :mod:`app.controller.workspace`).

- ``W = exp(-1/2 (p_j - p_g)^T Sigma^-1 (p_j - p_g))`` with ``Sigma = diag(sigma^2)``
  (the paper prints ``Sigma^-1 = diag(sigma^2)``, a typo; SPEC 5);
- ``c = p_j * (1 - W d) + p_g * W d`` elementwise, ``d`` a per-axis weight in [0, 1];
- ``gf = (c - p_j) / gf_max`` with ``gf_max`` the largest ``|c - p_j|`` over the unit
  cube, so ``|gf| <= 1``.

``sigma`` and ``d`` are scalars or 3-vectors.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache

import numpy as np

ArrayLike3 = Sequence[float] | np.ndarray


def _vec3(value: float | ArrayLike3, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(3, float(arr))
    if arr.shape != (3,):
        raise ValueError(f"{name} must be a scalar or a 3-vector, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} = {arr.tolist()!r}: must be finite")
    return arr


def _sigma3(sigma: float | ArrayLike3) -> np.ndarray:
    s = _vec3(sigma, "sigma")
    if np.any(s <= 0.0):
        raise ValueError(f"sigma = {s.tolist()!r}: must be > 0 on every axis")
    return s


def _d3(d: float | ArrayLike3) -> np.ndarray:
    dd = _vec3(d, "d")
    if np.any(dd < 0.0) or np.any(dd > 1.0):
        raise ValueError(f"d = {dd.tolist()!r}: must be in [0, 1] on every axis")
    return dd


def potential_weight(p_j: ArrayLike3, p_g: ArrayLike3, sigma: float | ArrayLike3) -> float:
    """Potential weight W in (0, 1]: 1 at the target, falling off as a Gaussian with
    per-axis standard deviation ``sigma`` (normalized workspace units)."""
    diff = _vec3(p_j, "p_j") - _vec3(p_g, "p_g")
    z = diff / _sigma3(sigma)
    return float(np.exp(-0.5 * float(z @ z)))


def combined_point(
    p_j: ArrayLike3, p_g: ArrayLike3, sigma: float | ArrayLike3, d: float | ArrayLike3
) -> np.ndarray:
    """Combined point ``c = p_j (1 - W d) + p_g W d`` (normalized workspace)."""
    pj = _vec3(p_j, "p_j")
    pg = _vec3(p_g, "p_g")
    wd = potential_weight(pj, pg, sigma) * _d3(d)
    return pj * (1.0 - wd) + pg * wd


@lru_cache(maxsize=64)
def _gf_max_cached(sigma: tuple[float, float, float], d: tuple[float, float, float]) -> float:
    s = np.asarray(sigma)
    dd = np.asarray(d)
    if not np.any(dd > 0.0):
        return 0.0

    # |c - p_j| = W(delta) |d * delta| with delta = p_g - p_j in [-1, 1]^3; by symmetry
    # delta >= 0 suffices. Coarse grid, then a few zooming refinements around the best.
    def f(delta: np.ndarray) -> np.ndarray:
        z = delta / s
        w = np.exp(-0.5 * np.sum(z * z, axis=-1))
        return w * np.sqrt(np.sum((dd * delta) ** 2, axis=-1))

    lo = np.zeros(3)
    hi = np.ones(3)
    n = 33
    best_val = 0.0
    best = np.zeros(3)
    for _ in range(12):
        axes = [np.linspace(lo[i], hi[i], n) for i in range(3)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        vals = f(grid)
        k = int(np.argmax(vals))
        if vals[k] >= best_val:
            best_val = float(vals[k])
            best = grid[k]
        step = (hi - lo) / (n - 1)
        lo = np.clip(best - 2.0 * step, 0.0, 1.0)
        hi = np.clip(best + 2.0 * step, 0.0, 1.0)
    return best_val


def gf_max(sigma: float | ArrayLike3, d: float | ArrayLike3) -> float:
    """Largest ``|c - p_j|`` over every ``p_j`` and ``p_g`` in the unit cube, computed
    numerically (grid search with refinement, relative accuracy ~1e-10). For isotropic
    ``sigma <= 1`` it equals ``sigma * exp(-1/2) * max(d)``. 0 when ``d`` is all zero."""
    s = _sigma3(sigma)
    dd = _d3(d)
    return _gf_max_cached(tuple(float(v) for v in s), tuple(float(v) for v in dd))


def gf_max_isotropic(sigma: float, d: float | ArrayLike3) -> float:
    """Closed form of :func:`gf_max` for isotropic ``sigma <= 1``."""
    return float(sigma) * math.exp(-0.5) * float(np.max(_d3(d)))


def guidance_strength(
    p_j: ArrayLike3, p_g: ArrayLike3, sigma: float | ArrayLike3, d: float | ArrayLike3
) -> np.ndarray:
    """Normalized guidance ``gf = (c - p_j) / gf_max`` (normalized workspace axes,
    dimensionless, ``|gf| <= 1``). Zero everywhere when ``d`` is all zero."""
    pj = _vec3(p_j, "p_j")
    c = combined_point(pj, p_g, sigma, d)
    m = gf_max(sigma, d)
    if m <= 0.0:
        return np.zeros(3)
    return (c - pj) / m
