"""Seeded population optimisers with one interface (paper 001, §3.4 and Fig. 6).

``minimize(algorithm, fitness, bounds, population=30, iterations=50, seed=0) -> OptimResult``: ``algorithm`` one
of :data:`ALGORITHMS` (``"bd-goa"``, ``"goa"``, ``"pso"``, ``"boa"``, ``"aco"``, ``"random"``), ``fitness`` a
function of one candidate ``x`` (D,) returning a number (``vectorized=True``: of an (N, D) array returning (N,)),
``bounds`` ``[(lo, hi), ...]``. The result holds the best point and fitness and ``history``, the best fitness after
the initial population and after each iteration (Fig. 6's curves). The same seed gives the same result.

Bad input raises :class:`lidarnav.errors.ConfigError` (bounds, sizes, unknown algorithm) or
:class:`lidarnav.errors.FitnessError` (a fitness that is empty, not one number, NaN or infinite), naming the value.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.optim.base import OptimResult, Problem, check_bounds, check_int, levy
from lidarnav.optim.baselines import aco, boa, pso, random_search
from lidarnav.optim.goa import goa


def _bd_goa(problem, population, iterations, rng, **kw):
    return goa(problem, population, iterations, rng, bayes=True, **kw)


ALGORITHMS: dict[str, Callable] = {
    "bd-goa": _bd_goa,
    "goa": goa,
    "pso": pso,
    "boa": boa,
    "aco": aco,
    "random": random_search,
}

__all__ = ["ALGORITHMS", "OptimResult", "check_bounds", "levy", "minimize"]


def minimize(
    algorithm: str,
    fitness: Callable,
    bounds,
    population: int = 30,
    iterations: int = 50,
    seed: int = 0,
    vectorized: bool = False,
    **params,
) -> OptimResult:
    """Minimise ``fitness`` over ``bounds`` with ``algorithm``; ``params`` are the algorithm's constants."""
    if algorithm not in ALGORITHMS:
        raise ConfigError(f"unknown optimiser {algorithm!r}; choose from {sorted(ALGORITHMS)}")
    population = check_int("population", population, 2)
    iterations = check_int("iterations", iterations, 1)
    seed = check_int("seed", seed, 0)
    problem = Problem(fitness, bounds, vectorized)
    rng = np.random.default_rng(seed)
    try:
        tracker = ALGORITHMS[algorithm](problem, population, iterations, rng, **params)
    except TypeError as e:
        if "unexpected keyword" in str(e) or "multiple values for keyword" in str(e):
            raise ConfigError(f"optimiser {algorithm!r}: {e}") from None
        raise
    info = {"population": population, "iterations": iterations, "seed": seed}
    if hasattr(tracker, "step_probabilities"):
        info["step_probabilities"] = [round(float(p), 4) for p in tracker.step_probabilities]
    return tracker.result(algorithm, **info)
