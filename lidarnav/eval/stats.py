"""Confidence intervals shared by the evaluations: Wilson intervals of rates, bootstrap over worlds."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["wilson_interval", "world_bootstrap"]


def wilson_interval(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval of a binomial rate k/n (95 % by default); (0, 1) when n = 0."""
    if n <= 0:
        return (0.0, 1.0)
    p = k / n
    den = 1 + z * z / n
    c = (p + z * z / (2 * n)) / den
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    lo = 0.0 if k <= 0 else max(0.0, c - h)  # exact ends: the float error of c - h is ~1e-18
    hi = 1.0 if k >= n else min(1.0, c + h)
    return (lo, hi)


def world_bootstrap(records: list[dict], key: str, n_boot: int = 2000, seed: int = 0) -> tuple[float, float]:
    """95 % percentile interval of the mean of ``key`` by resampling worlds (the trials of a world are not
    independent of each other: a hard world is hard in every trial)."""
    by: dict[int, list[float]] = {}
    for r in records:
        by.setdefault(int(r["world"]), []).append(float(r[key]))
    if not by:
        return (0.0, 0.0)
    sums = np.array([sum(v) for v in by.values()])
    cnts = np.array([len(v) for v in by.values()])
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(sums), size=(n_boot, len(sums)))
    means = sums[idx].sum(axis=1) / cnts[idx].sum(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return (float(lo), float(hi))
