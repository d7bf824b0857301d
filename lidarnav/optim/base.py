"""What every optimiser shares: bounds, the checked fitness call, the result and the Lévy step.

All optimisers minimise. They search the unit box ``u ∈ [-1, 1]^D`` and map it to the user's bounds
``x = c + h·u`` (``c`` the centre, ``h`` the half-width per dimension), so step constants mean the same thing for
every problem. A candidate outside the box is clipped onto it before it is evaluated.

One *iteration* evaluates ``population`` new candidates, for every algorithm (the initial population is the
evaluation round 0), so equal ``population`` and ``iterations`` are equal evaluation budgets.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from lidarnav.errors import ConfigError, FitnessError


@dataclass(frozen=True)
class OptimResult:
    """``best_x`` (D,), ``best_f``; ``history`` (iterations + 1,): the best fitness found after the initial
    population (index 0) and after each iteration; ``evaluations`` the fitness calls made."""

    algorithm: str
    best_x: np.ndarray
    best_f: float
    history: np.ndarray
    evaluations: int
    info: dict = field(default_factory=dict)


def check_bounds(bounds) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) arrays from ``[(lo, hi), ...]`` or a (D, 2) array; finite and lo < hi in every dimension."""
    try:
        b = np.asarray(bounds, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(f"optimiser bounds must be numbers [(lo, hi), ...], got {bounds!r}") from None
    if b.ndim != 2 or b.shape[1] != 2 or b.shape[0] < 1:
        raise ConfigError(f"optimiser bounds must be a (D, 2) list of (lo, hi) with D >= 1, got shape {b.shape}")
    if not np.all(np.isfinite(b)):
        raise ConfigError(f"optimiser bounds must be finite, got {b.tolist()}")
    bad = np.flatnonzero(b[:, 0] >= b[:, 1])
    if bad.size:
        i = int(bad[0])
        raise ConfigError(f"optimiser bounds[{i}] needs lo < hi, got ({b[i, 0]}, {b[i, 1]})")
    return b[:, 0].copy(), b[:, 1].copy()


def check_int(name: str, value, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ConfigError(f"optimiser {name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


class Problem:
    """The fitness on the unit box: ``evaluate(U)`` maps (N, D) unit-box points to bounds, calls the fitness,
    checks that it gave one finite number per candidate and counts the calls."""

    def __init__(self, fitness: Callable, bounds, vectorized: bool = False) -> None:
        if not callable(fitness):
            raise ConfigError(f"optimiser fitness must be callable, got {fitness!r}")
        self.lo, self.hi = check_bounds(bounds)
        self.centre = 0.5 * (self.lo + self.hi)
        self.half = 0.5 * (self.hi - self.lo)
        self.dim = self.lo.shape[0]
        self.fitness = fitness
        self.vectorized = bool(vectorized)
        self.evaluations = 0

    def to_x(self, u: np.ndarray) -> np.ndarray:
        return self.centre + self.half * np.clip(u, -1.0, 1.0)

    def evaluate(self, u: np.ndarray) -> np.ndarray:
        x = self.to_x(np.atleast_2d(u))
        if self.vectorized:
            f = np.asarray(self.fitness(x), dtype=np.float64).ravel()
        else:
            f = np.array([_scalar(self.fitness(xi), xi) for xi in x], dtype=np.float64)
        if f.shape != (x.shape[0],):
            raise FitnessError(f"fitness returned {f.size} values for {x.shape[0]} candidates")
        bad = np.flatnonzero(~np.isfinite(f))
        if bad.size:
            i = int(bad[0])
            raise FitnessError(f"fitness is not finite: {float(f[i])} at x = {x[i].tolist()}")
        self.evaluations += x.shape[0]
        return f


def _scalar(value, x) -> float:
    a = np.asarray(value, dtype=np.float64) if value is not None else np.zeros(0)
    if a.size != 1:
        raise FitnessError(f"fitness must return one number, got {value!r} at x = {np.asarray(x).tolist()}")
    return float(a.reshape(()))


class Tracker:
    """Best-so-far bookkeeping and the per-iteration history."""

    def __init__(self, problem: Problem) -> None:
        self.problem = problem
        self.best_u = np.zeros(problem.dim)
        self.best_f = math.inf
        self.history: list[float] = []

    def update(self, u: np.ndarray, f: np.ndarray) -> None:
        i = int(np.argmin(f))
        if f[i] < self.best_f:
            self.best_f = float(f[i])
            self.best_u = np.clip(u[i], -1.0, 1.0).copy()

    def close_iteration(self) -> None:
        self.history.append(self.best_f)

    def result(self, name: str, **info) -> OptimResult:
        return OptimResult(
            name,
            self.problem.to_x(self.best_u),
            self.best_f,
            np.asarray(self.history),
            self.problem.evaluations,
            info,
        )


def levy(rng: np.random.Generator, shape, beta: float = 1.5) -> np.ndarray:
    """Lévy-stable steps of index ``beta`` by Mantegna's algorithm: u / |v|^(1/β), u ~ N(0, σ_u²), v ~ N(0, 1)."""
    num = math.gamma(1 + beta) * math.sin(math.pi * beta / 2)
    den = math.gamma((1 + beta) / 2) * beta * 2 ** ((beta - 1) / 2)
    sigma_u = (num / den) ** (1 / beta)
    u = rng.normal(0.0, sigma_u, shape)
    v = rng.normal(0.0, 1.0, shape)
    return u / np.abs(v) ** (1 / beta)


def initial_population(rng: np.random.Generator, n: int, dim: int) -> np.ndarray:
    """Paper 001 eq. 3, p = r (Ub − Lb) + Lb, on the unit box."""
    return rng.uniform(-1.0, 1.0, (n, dim))
