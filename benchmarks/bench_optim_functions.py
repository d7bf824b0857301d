"""The optimisers of paper 001 (BD-GOA, GOA, PSO, BOA, ACO_R) and random search on standard test functions with
optima away from the centre of the bounds (a centre-biased update gets no free win) and, for comparison, centred.

``python benchmarks/bench_optim_functions.py`` (defaults: D = 10, population 20, 100 iterations, 10 seeds; well
under a minute on 2 CPU cores) prints a Markdown table of the final best fitness (median and mean ± std over the
seeds) and one JSON object as the last line.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from lidarnav.optim import ALGORITHMS, minimize
from lidarnav.optim.testfuncs import rastrigin, rosenbrock, sphere


def problems(dim: int) -> dict:
    shift = np.linspace(-0.55, 0.55, dim) * np.where(np.arange(dim) % 2, 1.0, -1.0)  # fraction of the half-width
    return {
        "sphere (shifted)": (lambda x: sphere(x, 5.12 * shift), 5.12),
        "rastrigin (shifted)": (lambda x: rastrigin(x, 5.12 * shift), 5.12),
        "rosenbrock (shifted)": (lambda x: rosenbrock(x, 2.0 * shift), 5.0),
        "sphere (centred)": (lambda x: sphere(x), 5.12),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dim", type=int, default=10)
    ap.add_argument("--population", type=int, default=20)
    ap.add_argument("--iterations", type=int, default=100)
    ap.add_argument("--seeds", type=int, default=10)
    a = ap.parse_args()
    out: dict = {}
    t0 = time.perf_counter()
    variants = {a: (a, {}) for a in ("bd-goa", "goa", "pso", "boa", "aco", "random")}
    variants["goa (eq. 8 as printed)"] = ("goa", {"chase": "paper001"})
    algs = list(variants)
    assert all(v[0] in ALGORITHMS for v in variants.values())
    print(f"D = {a.dim}, population {a.population}, {a.iterations} iterations, {a.seeds} seeds (final best fitness)\n")
    print("| function | " + " | ".join(algs) + " |")
    print("|---|" + "---:|" * len(algs))
    for name, (fn, b) in problems(a.dim).items():
        row = {}
        for alg in algs:
            name_, kw = variants[alg]
            f = [
                minimize(name_, fn, [(-b, b)] * a.dim, a.population, a.iterations, seed=s, vectorized=True, **kw).best_f
                for s in range(a.seeds)
            ]
            row[alg] = {"median": float(np.median(f)), "mean": float(np.mean(f)), "std": float(np.std(f))}
        out[name] = row
        print(f"| {name} | " + " | ".join(f"{row[x]['median']:.3g} ({row[x]['mean']:.3g} ± {row[x]['std']:.2g})"
                                           for x in algs) + " |")  # fmt: skip
    print(f"\nwall {time.perf_counter() - t0:.1f} s")
    print(json.dumps({"settings": vars(a), "results": out}))


if __name__ == "__main__":
    main()
