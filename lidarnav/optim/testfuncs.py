"""Standard test functions (vectorised: (N, D) → (N,)), with optional shifted optima so that an optimiser that
drifts to the centre of its bounds gets no free win."""

from __future__ import annotations

import numpy as np


def sphere(x: np.ndarray, shift=0.0) -> np.ndarray:
    z = np.atleast_2d(x) - shift
    return np.sum(z * z, axis=1)


def rastrigin(x: np.ndarray, shift=0.0) -> np.ndarray:
    """10 D + Σ (z² − 10 cos 2πz), z = x − shift; minimum 0 at x = shift; bounds usually ±5.12."""
    z = np.atleast_2d(x) - shift
    return 10.0 * z.shape[1] + np.sum(z * z - 10.0 * np.cos(2.0 * np.pi * z), axis=1)


def rosenbrock(x: np.ndarray, shift=0.0) -> np.ndarray:
    z = np.atleast_2d(x) - shift + 1.0
    return np.sum(100.0 * (z[:, 1:] - z[:, :-1] ** 2) ** 2 + (1.0 - z[:, :-1]) ** 2, axis=1)
