"""The Gazelle Optimization Algorithm (GOA) and paper 001's Bayes-distributed variant (BD-GOA, §3.4).

GOA (Agushaka, Ezugwu & Abualigah, 2023), with paper 001's equation numbers, on the unit box
(:mod:`lidarnav.optim.base`):

* **exploitation** (grazing, eq. 5): ``g ← g + k · R ∘ B ∘ (E − B ∘ g)``, ``k`` the grazing speed (one draw in
  [0, 1] per run), ``R`` uniform in [0, 1], ``B`` the Brownian value (standard normal), ``E`` the elite (the best
  gazelle so far, in every row);
* **exploration**, the gazelle runs (eq. 7): ``g ← g + K · u · R ∘ L ∘ (E − L ∘ g)``, ``K`` = 0.88 the top
  speed, ``u`` = ±1 the sudden change of direction (alternating every iteration), ``L`` = 0.05 × Lévy(1.5)
  steps (Mantegna);
* the predator chases (eq. 8) with the schedule ``cf = (1 − it/it_max)^(2 it/it_max)`` (1 at the start, 0 at the
  end). Paper 001 prints it as ``g ← g + K · u · cf · B ∘ (E − L ∘ g)``; the authors' reference implementation
  of GOA anchors the chased gazelle at the elite, ``g ← E + K · u · cf · B ∘ (L ∘ E − g)``. ``chase="reference"``
  (the default) is the latter, ``chase="paper001"`` the equation as printed;
* each coordinate of each gazelle takes the exploitation move with probability ½, otherwise exploration: the
  first half of the herd runs (eq. 7), the second half is chased (eq. 8);
* the predator success rate ``PSRs`` = 0.34: with probability PSRs a random ``PSRs`` share of the coordinates
  jumps by ``cf · U(box)`` (a predator's successful attack scatters the herd); otherwise every gazelle moves by
  ``(PSRs (1 − r) + r) · (g_a − g_b)``, the difference of two random herd members;
* memory: after every evaluation a gazelle keeps its previous position when the new one is worse (greedy).

A GOA iteration evaluates the herd twice, after the moves and after the PSRs step. Here each of those is one
*evaluation round* (one entry of the history, ``population`` evaluations, like one iteration of the other
algorithms), so ``iterations`` rounds are ``iterations / 2`` GOA iterations, and ``cf`` and ``u`` follow the GOA
iteration.

**BD-GOA.** The paper replaces the Brownian step length by one drawn through Bayes' rule, eq. 6,
``Pb(St | L) = Pb(L | St) Pb(St) / Pb(L)``, without saying what ``St`` and ``L`` are. Our reading: ``St`` is one
of ``K`` step lengths (standard deviations of the Brownian value ``B``, geometric from ``bd_min`` to ``bd_max``),
``L`` the event "the exploitation step improved the gazelle". The prior ``Pb(St)`` is uniform; the likelihood
``Pb(L | St)`` is the posterior-mean success rate of step length ``St`` under a Beta(1, 1) prior, counted from
the herd's own moves (each gazelle draws one step length per move round; success or failure is credited to it
after evaluation) with an exponential forgetting ``bd_forget`` per iteration so the choice follows the search as
it narrows; ``Pb(L)`` normalises. Each gazelle draws its step length from ``Pb(St | L)``, so lengths that keep
failing (the "unequal step lengths" the paper blames for false convergence) are drawn less and less.
Everything else is GOA's.

The exploitation rule pulls toward the origin of the box (``E[B ∘ (E − B ∘ g)] = −g`` for unit-variance ``B``),
so on a problem whose optimum is at the centre of the bounds GOA has a head start; the tests and benchmarks use
optima away from the centre.
"""

from __future__ import annotations

import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.optim.base import Problem, Tracker, initial_population, levy


def _positive(name: str, value: float, upper: float | None = None) -> float:
    v = float(value)
    if not (np.isfinite(v) and v > 0 and (upper is None or v <= upper)):
        rng = f"(0, {upper}]" if upper is not None else "> 0"
        raise ConfigError(f"GOA {name} must be {rng}, got {value!r}")
    return v


CHASE = ("reference", "paper001")


class StepPosterior:
    """Bayes' rule over ``K`` Brownian step lengths (BD-GOA, eq. 6): Beta success counts per length."""

    def __init__(self, scales: np.ndarray, forget: float) -> None:
        self.scales = scales
        self.forget = forget
        self.succ = np.zeros(scales.shape[0])
        self.fail = np.zeros(scales.shape[0])

    def probabilities(self) -> np.ndarray:
        likelihood = (1.0 + self.succ) / (2.0 + self.succ + self.fail)  # Pb(L | St), Beta(1, 1) prior
        prior = np.full(self.scales.shape[0], 1.0 / self.scales.shape[0])  # Pb(St)
        joint = likelihood * prior
        return joint / joint.sum()  # / Pb(L)

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return rng.choice(self.scales.shape[0], size=n, p=self.probabilities())

    def update(self, which: np.ndarray, improved: np.ndarray) -> None:
        self.succ *= self.forget
        self.fail *= self.forget
        np.add.at(self.succ, which, improved.astype(float))
        np.add.at(self.fail, which, (~improved).astype(float))


def goa(
    problem: Problem,
    population: int,
    iterations: int,
    rng: np.random.Generator,
    *,
    bayes: bool = False,
    chase: str = "reference",
    psrs: float = 0.34,
    top_speed: float = 0.88,
    levy_scale: float = 0.05,
    bd_min: float = 0.02,
    bd_max: float = 2.0,
    bd_steps: int = 7,
    bd_forget: float = 0.8,
) -> Tracker:
    psrs = _positive("psrs", psrs, 1.0)
    top_speed = _positive("top_speed", top_speed)
    levy_scale = _positive("levy_scale", levy_scale)
    if chase not in CHASE:
        raise ConfigError(f"GOA chase must be one of {CHASE}, got {chase!r}")
    n, dim = population, problem.dim
    tr = Tracker(problem)
    g = initial_population(rng, n, dim)
    f = problem.evaluate(g)
    tr.update(g, f)
    tr.close_iteration()
    grazing = rng.random()  # k of eq. 5
    post = None
    if bayes:
        if not (0 < bd_min < bd_max) or not isinstance(bd_steps, int) or bd_steps < 2:
            raise ConfigError(f"BD-GOA needs 0 < bd_min < bd_max and bd_steps >= 2, got {bd_min}, {bd_max}, {bd_steps}")
        post = StepPosterior(np.geomspace(bd_min, bd_max, bd_steps), _positive("bd_forget", bd_forget, 1.0))
    runs = (np.arange(n) < n / 2)[:, None]  # the first half runs (eq. 7), the rest is chased (eq. 8)
    cycles = (iterations + 1) // 2  # GOA iterations: a move round and a PSRs round each
    for rnd in range(iterations):
        it = rnd // 2
        cf = (1.0 - it / cycles) ** (2.0 * it / cycles)
        if rnd % 2 == 0:  # the herd moves: grazing, running, being chased
            u = -1.0 if it % 2 == 0 else 1.0
            elite = tr.best_u[None, :]
            R = rng.random((n, dim))
            L = levy_scale * levy(rng, (n, dim))
            if post is not None:
                which = post.draw(rng, n)
                B = post.scales[which][:, None] * rng.standard_normal((n, dim))
            else:
                B = rng.standard_normal((n, dim))
            graze = g + grazing * R * B * (elite - B * g)  # eq. 5
            run = g + top_speed * u * R * L * (elite - L * g)  # eq. 7
            if chase == "reference":
                chased = elite + top_speed * u * cf * B * (L * elite - g)
            else:  # eq. 8 as paper 001 prints it
                chased = g + top_speed * u * cf * B * (elite - L * g)
            exploit = rng.random((n, dim)) > 0.5
            new = np.where(exploit, graze, np.where(runs, run, chased))
        else:  # predator success: scatter (probability PSRs) or a differential move through the herd
            if rng.random() < psrs:
                hit = rng.random((n, dim)) < psrs
                new = g + cf * rng.uniform(-1.0, 1.0, (n, dim)) * hit
            else:
                r = rng.random()
                new = g + (psrs * (1 - r) + r) * (g[rng.permutation(n)] - g[rng.permutation(n)])
        new = np.clip(new, -1.0, 1.0)
        fn = problem.evaluate(new)
        better = fn < f
        if post is not None and rnd % 2 == 0:
            post.update(which, better)
        g = np.where(better[:, None], new, g)
        f = np.where(better, fn, f)
        tr.update(new, fn)
        tr.close_iteration()
    if post is not None:
        tr.step_probabilities = post.probabilities()
    return tr
