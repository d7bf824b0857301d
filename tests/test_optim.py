"""Optimisers of paper 001 (§3.4, Fig. 6): GOA, BD-GOA, PSO, BOA, ACO_R on standard functions, one interface,
seeded, with clear errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lidarnav.errors import ConfigError, FitnessError
from lidarnav.optim import ALGORITHMS, minimize
from lidarnav.optim.base import levy
from lidarnav.optim.goa import StepPosterior
from lidarnav.optim.testfuncs import rastrigin, sphere

D = 5
BOUNDS = [(-5.12, 5.12)] * D
SHIFT = np.array([1.7, -2.1, 0.9, 2.6, -1.4])  # optimum away from the centre of the bounds
PAPER = ["bd-goa", "goa", "pso", "boa", "aco"]


def _median_best(alg, fn, seeds=range(5), pop=20, iters=40):
    return float(np.median([minimize(alg, fn, BOUNDS, pop, iters, seed=s, vectorized=True).best_f for s in seeds]))


@pytest.mark.parametrize("alg", ["bd-goa", "goa", "pso", "aco"])
@pytest.mark.parametrize("fname", ["sphere", "rastrigin"])
def test_beats_random_search_at_equal_evaluations(alg, fname):
    fn = {"sphere": lambda x: sphere(x, SHIFT), "rastrigin": lambda x: rastrigin(x, SHIFT * 0.5)}[fname]
    rand = _median_best("random", fn)
    best = _median_best(alg, fn)
    factor = 5.0 if fname == "sphere" else 1.5
    assert best * factor < rand, (alg, fname, best, rand)


def test_boa_beats_random_search_with_the_optimum_at_the_centre():
    """BOA's global move x + (r² g* − x) f pulls toward the origin: it wins on the centred sphere (and, as
    published, not on the shifted one: docs/BENCHMARKS.md)."""
    assert _median_best("boa", sphere) * 100 < _median_best("random", sphere)


def test_bd_goa_adapts_its_step_lengths_and_beats_plain_goa_on_the_shifted_sphere():
    fn = lambda x: sphere(x, SHIFT)  # noqa: E731
    bd = _median_best("bd-goa", fn, range(6))
    plain = _median_best("goa", fn, range(6))
    assert bd < plain
    r = minimize("bd-goa", fn, BOUNDS, 20, 40, seed=0, vectorized=True)
    p = np.array(r.info["step_probabilities"])
    assert p.shape == (7,) and math.isclose(p.sum(), 1.0, abs_tol=1e-3)
    assert p.max() > 1.2 / 7 > 0.8 / 7 > p.min()  # the posterior moved away from the uniform prior
    assert p[0] > p[-1]  # near the optimum the short Brownian steps succeed more often than the long ones


def test_step_posterior_is_bayes_rule_over_success_counts():
    post = StepPosterior(np.array([0.1, 1.0, 10.0]), forget=1.0)
    assert np.allclose(post.probabilities(), 1 / 3)
    post.update(np.array([0, 0, 0, 2, 2, 2]), np.array([True, True, True, False, False, False]))
    # likelihoods (1 + s) / (2 + s + f): 4/5, 1/2, 1/5 → normalised
    assert np.allclose(post.probabilities(), np.array([0.8, 0.5, 0.2]) / 1.5)
    post.forget = 0.5
    post.update(np.array([1]), np.array([True]))
    assert np.allclose(post.succ, [1.5, 1.0, 0.0]) and np.allclose(post.fail, [0.0, 0.0, 1.5])


@pytest.mark.parametrize("alg", sorted(ALGORITHMS))
def test_result_contract_and_reproducible_seeds(alg):
    calls = []

    def fn(x):
        calls.append(x.copy())
        return float(sphere(x, SHIFT)[0])

    a = minimize(alg, fn, BOUNDS, 8, 6, seed=3)
    b = minimize(alg, lambda x: float(sphere(x, SHIFT)[0]), BOUNDS, 8, 6, seed=3)
    c = minimize(alg, lambda x: float(sphere(x, SHIFT)[0]), BOUNDS, 8, 6, seed=4)
    assert a.history.shape == (7,) and a.evaluations == 8 * 7 == len(calls)
    assert np.all(np.diff(a.history) <= 0) and a.history[-1] == a.best_f
    assert np.array_equal(a.history, b.history) and np.array_equal(a.best_x, b.best_x)
    assert not np.array_equal(a.history, c.history)
    assert math.isclose(float(sphere(a.best_x, SHIFT)[0]), a.best_f, rel_tol=1e-12)
    X = np.array(calls)
    assert np.all(X >= -5.12) and np.all(X <= 5.12)
    assert min(float(sphere(x, SHIFT)[0]) for x in X) == a.best_f


def test_levy_steps_are_heavy_tailed():
    s = levy(np.random.default_rng(0), 200_000, 1.5)
    g = np.random.default_rng(0).standard_normal(200_000)
    scale = np.median(np.abs(s)) / np.median(np.abs(g))
    tail = np.mean(np.abs(s) > 6 * scale)
    assert tail > 0.01 > np.mean(np.abs(g) > 6)  # a Gaussian has ~2e-9 mass there


@pytest.mark.parametrize(
    "bounds, match",
    [
        ([(1.0, 1.0)], r"bounds\[0\] needs lo < hi, got \(1.0, 1.0\)"),
        ([(0.0, 1.0), (2.0, -2.0)], r"bounds\[1\] needs lo < hi"),
        ([(0.0, math.nan)], "finite"),
        ([(0.0, math.inf)], "finite"),
        ([], "shape"),
        ([1.0, 2.0], "shape"),
        ("abc", "numbers"),
    ],
)
def test_bad_bounds_name_the_value(bounds, match):
    with pytest.raises(ConfigError, match=match):
        minimize("goa", lambda x: 0.0, bounds)


@pytest.mark.parametrize("alg", PAPER)
def test_non_finite_fitness_names_the_value_and_the_point(alg):
    with pytest.raises(FitnessError, match=r"not finite: nan at x = \["):
        minimize(alg, lambda x: math.nan, BOUNDS, 4, 2)
    with pytest.raises(FitnessError, match="inf"):
        minimize(alg, lambda x: math.inf if x[0] > 0 else 1.0, BOUNDS, 6, 3)


def test_empty_or_wrong_sized_fitness():
    with pytest.raises(FitnessError, match=r"one number, got \[\]"):
        minimize("pso", lambda x: [], BOUNDS, 4, 2)
    with pytest.raises(FitnessError, match="one number, got None"):
        minimize("pso", lambda x: None, BOUNDS, 4, 2)
    with pytest.raises(FitnessError, match="returned 0 values for 4 candidates"):
        minimize("aco", lambda X: np.zeros(0), BOUNDS, 4, 2, vectorized=True)


def test_bad_settings():
    with pytest.raises(ConfigError, match="unknown optimiser 'gwo'"):
        minimize("gwo", lambda x: 0.0, BOUNDS)
    with pytest.raises(ConfigError, match="population must be an integer >= 2, got 1"):
        minimize("goa", lambda x: 0.0, BOUNDS, population=1)
    with pytest.raises(ConfigError, match="iterations"):
        minimize("goa", lambda x: 0.0, BOUNDS, iterations=0)
    with pytest.raises(ConfigError, match="psrs must be"):
        minimize("goa", lambda x: 0.0, BOUNDS, psrs=1.5)
    with pytest.raises(ConfigError, match="unexpected keyword"):
        minimize("pso", lambda x: 0.0, BOUNDS, psrs=0.3)
    with pytest.raises(ConfigError, match="multiple values for keyword argument 'bayes'"):
        minimize("bd-goa", lambda x: 0.0, BOUNDS, bayes=False)
    with pytest.raises(ConfigError, match="fitness must be callable"):
        minimize("pso", 3.0, BOUNDS)


def test_chase_as_printed_in_paper_001_is_an_option():
    fn = lambda x: sphere(x, SHIFT)  # noqa: E731
    a = minimize("goa", fn, BOUNDS, 8, 6, seed=1, vectorized=True)
    b = minimize("goa", fn, BOUNDS, 8, 6, seed=1, vectorized=True, chase="paper001")
    assert a.history[0] == b.history[0] and not np.array_equal(a.history, b.history)
    with pytest.raises(ConfigError, match=r"chase must be one of \('reference', 'paper001'\), got 'eq8'"):
        minimize("goa", fn, BOUNDS, 8, 6, chase="eq8")
