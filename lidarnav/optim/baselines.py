"""The baselines of paper 001's Fig. 6 (PSO, BOA, ACO) and random search, on the unit box of
:mod:`lidarnav.optim.base`, each ``population`` evaluations per iteration.

* **PSO** (Kennedy & Eberhart 1995; Shi & Eberhart's inertia weight): ``v ← w v + c1 r1 (p − x) + c2 r2 (g − x)``,
  ``w`` falling linearly from 0.9 to 0.4, ``c1 = c2 = 2``, ``|v| ≤ 0.2`` of the box width per coordinate;
  a particle that leaves the box is put back on its face and its velocity component zeroed.
* **BOA** (Arora & Singh 2019): fragrance ``f_i = c I_i^a``, ``a`` = 0.1, the sensory modality ``c`` starting at
  0.01 and growing by ``0.025 / (c · iterations)`` each iteration; switch probability 0.8 between the global move
  ``x_i ← x_i + (r² g* − x_i) f_i`` and the local move ``x_i ← x_i + (r² x_j − x_k) f_i``; greedy replacement.
  The stimulus ``I_i`` is the paper's fitness made unit-free: ``1 + (F_i − F_best) / (F_worst − F_best)`` over
  the current population, so worse butterflies move farther whatever the units of the fitness.
* **ACO** — continuous ant colony optimisation ACO_R (Socha & Dorigo 2008): an archive of the ``population``
  best solutions ranked by fitness, weights ``ω_l ∝ exp(−(l − 1)² / (2 q² k²))`` with ``q`` = 0.1 (the pheromone:
  the probability an ant builds on solution ``l``), each coordinate sampled from ``N(s_l, σ)``,
  ``σ = ξ Σ_e |s_e − s_l| / (k − 1)``, ``ξ`` = 0.85; the ants' solutions and the archive are merged and the best
  ``k`` kept.
* **random search**: ``population`` uniform draws per iteration (the floor every optimiser must beat).
"""

from __future__ import annotations

import numpy as np

from lidarnav.optim.base import Problem, Tracker, initial_population


def pso(
    problem: Problem,
    population: int,
    iterations: int,
    rng: np.random.Generator,
    *,
    w_start: float = 0.9,
    w_end: float = 0.4,
    c1: float = 2.0,
    c2: float = 2.0,
    v_max: float = 0.4,
) -> Tracker:
    n, dim = population, problem.dim
    tr = Tracker(problem)
    x = initial_population(rng, n, dim)
    v = rng.uniform(-v_max, v_max, (n, dim))
    f = problem.evaluate(x)
    tr.update(x, f)
    tr.close_iteration()
    p, pf = x.copy(), f.copy()
    for it in range(iterations):
        w = w_start + (w_end - w_start) * it / max(iterations - 1, 1)
        r1, r2 = rng.random((n, dim)), rng.random((n, dim))
        v = w * v + c1 * r1 * (p - x) + c2 * r2 * (tr.best_u[None] - x)
        v = np.clip(v, -v_max, v_max)
        x = x + v
        out = np.abs(x) > 1.0
        x = np.clip(x, -1.0, 1.0)
        v[out] = 0.0
        f = problem.evaluate(x)
        better = f < pf
        p[better], pf[better] = x[better], f[better]
        tr.update(x, f)
        tr.close_iteration()
    return tr


def boa(
    problem: Problem,
    population: int,
    iterations: int,
    rng: np.random.Generator,
    *,
    switch: float = 0.8,
    power: float = 0.1,
    modality: float = 0.01,
) -> Tracker:
    n, dim = population, problem.dim
    tr = Tracker(problem)
    x = initial_population(rng, n, dim)
    f = problem.evaluate(x)
    tr.update(x, f)
    tr.close_iteration()
    c = modality
    for _ in range(iterations):
        span = f.max() - f.min()
        stimulus = 1.0 + ((f - f.min()) / span if span > 0 else np.zeros(n))
        frag = (c * stimulus**power)[:, None]
        r = rng.random((n, 1))
        glob = rng.random(n) < switch
        j, k = rng.integers(0, n, n), rng.integers(0, n, n)
        target = np.where(glob[:, None], r * r * tr.best_u[None] - x, r * r * x[j] - x[k])
        new = np.clip(x + target * frag, -1.0, 1.0)
        fn = problem.evaluate(new)
        better = fn < f
        x[better], f[better] = new[better], fn[better]
        tr.update(new, fn)
        tr.close_iteration()
        c = c + 0.025 / (c * iterations)
    return tr


def aco(
    problem: Problem,
    population: int,
    iterations: int,
    rng: np.random.Generator,
    *,
    q: float = 0.1,
    xi: float = 0.85,
) -> Tracker:
    k, dim = population, problem.dim
    tr = Tracker(problem)
    arch = initial_population(rng, k, dim)
    af = problem.evaluate(arch)
    tr.update(arch, af)
    tr.close_iteration()
    order = np.argsort(af, kind="stable")
    arch, af = arch[order], af[order]
    rank = np.arange(k)
    weight = np.exp(-(rank**2) / (2.0 * (q * k) ** 2))
    prob = weight / weight.sum()
    for _ in range(iterations):
        guide = rng.choice(k, size=k, p=prob)
        # σ_l per coordinate: mean distance of the archive to solution l, times ξ
        sigma = xi * np.abs(arch[None, :, :] - arch[guide][:, None, :]).sum(axis=1) / max(k - 1, 1)
        ants = np.clip(arch[guide] + sigma * rng.standard_normal((k, dim)), -1.0, 1.0)
        fa = problem.evaluate(ants)
        tr.update(ants, fa)
        tr.close_iteration()
        allx, allf = np.concatenate([arch, ants]), np.concatenate([af, fa])
        keep = np.argsort(allf, kind="stable")[:k]
        arch, af = allx[keep], allf[keep]
    return tr


def random_search(problem: Problem, population: int, iterations: int, rng: np.random.Generator) -> Tracker:
    tr = Tracker(problem)
    for _ in range(iterations + 1):
        u = initial_population(rng, population, problem.dim)
        tr.update(u, problem.evaluate(u))
        tr.close_iteration()
    return tr
