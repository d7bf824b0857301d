"""``lidarnav bench optimizers``: paper 001's Fig. 6 on our deskew parameter selection (§3.4).

One recorded sequence (:func:`lidarnav.sim.deskew_record.record_sequence`: VLP-16 sweeps while the robot drives
and turns, an uncalibrated gyro with a clock offset); one fitness (:class:`lidarnav.perception.deskew_fit.
DistortionFitness`); BD-GOA, GOA, PSO, BOA and ACO each run with the same population and iterations (equal
evaluations) from ``seeds`` optimiser seeds. Reported per algorithm: the final fitness (mean, std over the seeds),
the distortion left after correcting with the selected parameters against ground truth, and the iterations to
come within 5 % of the fitness at the true parameters; Fig. 6 as a PNG (best fitness vs iteration, mean and ±1 std
over the seeds). The last printed line is the JSON object.
"""

from __future__ import annotations

import io
import json
import math
import os
import time
from pathlib import Path

import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.fileio import atomic_write_bytes, atomic_write_text

PAPER = ("bd-goa", "goa", "pso", "boa", "aco")
REACH = 0.005  # "converged": within 0.5 % of the best fitness found by any run
COLOURS = {"bd-goa": "tab:red", "goa": "tab:orange", "pso": "tab:blue", "boa": "tab:green", "aco": "tab:purple"}


def run(
    seeds: int = 10,
    population: int = 15,
    iterations: int = 40,
    kind: str = "street",
    scenario: int = 0,
    sweeps: int = 4,
    stride: int = 6,
    algorithms=PAPER,
    progress=None,
) -> dict:
    from lidarnav.optim import ALGORITHMS, minimize
    from lidarnav.perception.deskew_fit import DEFAULT_BOUNDS, PARAM_NAMES, DistortionFitness, distortion_error
    from lidarnav.sim.deskew_record import record_sequence

    if not (isinstance(seeds, int) and seeds >= 1):
        raise ConfigError(f"bench optimizers needs seeds >= 1, got {seeds!r}")
    unknown = [a for a in algorithms if a not in ALGORITHMS]
    if unknown:
        raise ConfigError(f"bench optimizers: unknown algorithm(s) {unknown}; choose from {sorted(ALGORITHMS)}")
    t0 = time.perf_counter()
    load_before = [round(v, 2) for v in os.getloadavg()]
    seq, truth = record_sequence(kind, scenario, n_sweeps=sweeps)
    fit = DistortionFitness(seq, stride=stride)
    f_true, f_zero = fit(truth.params), fit(np.zeros(3))
    ref = {
        "true_params": dict(zip(PARAM_NAMES, [round(float(v), 5) for v in truth.params], strict=True)),
        "fitness_at_truth": f_true,
        "fitness_uncalibrated": f_zero,
        "distortion_raw_m": distortion_error(seq, None, truth.twists),
        "distortion_uncalibrated_m": distortion_error(seq, np.zeros(3), truth.twists),
        "distortion_true_params_m": distortion_error(seq, truth.params, truth.twists),
        "query_points": fit.n_query,
        "record_s": round(time.perf_counter() - t0, 2),
    }
    per = {}
    for alg in algorithms:
        hist, final, dist, xs, secs = [], [], [], [], []
        for s in range(seeds):
            t1 = time.perf_counter()
            r = minimize(alg, fit, DEFAULT_BOUNDS, population, iterations, seed=s)
            secs.append(time.perf_counter() - t1)
            hist.append(r.history)
            final.append(r.best_f)
            xs.append(r.best_x)
            dist.append(distortion_error(seq, r.best_x, truth.twists))
            if progress is not None:
                progress(alg, s, r.best_f, secs[-1])
        h = np.array(hist)
        per[alg] = {
            "final": [float(v) for v in final],
            "mean": float(np.mean(final)),
            "std": float(np.std(final)),
            "distortion_m": float(np.mean(dist)),
            "distortion_std_m": float(np.std(dist)),
            "params_mean": [float(v) for v in np.mean(xs, axis=0)],
            "histories": h.tolist(),
            "history_mean": h.mean(axis=0).tolist(),
            "history_std": h.std(axis=0).tolist(),
            "seconds_per_run": float(np.mean(secs)),
        }
    # convergence: the first iteration each run comes within 0.5 % of the best fitness any run found (f*)
    f_star = min(min(p["final"]) for p in per.values())
    ref["best_found"] = f_star
    for p in per.values():
        reach = []
        for h in p["histories"]:
            hit = np.flatnonzero(np.asarray(h) <= f_star * (1 + REACH))
            reach.append(int(hit[0]) if hit.size else None)
        p["runs_within_reach"] = sum(v is not None for v in reach)
        p["median_iterations_to_reach"] = _median_or_none(reach)
    return {
        "settings": {
            "seeds": seeds,
            "population": population,
            "iterations": iterations,
            "evaluations_per_run": population * (iterations + 1),
            "kind": kind,
            "scenario": scenario,
            "sweeps": sweeps,
            "stride": stride,
            "bounds": [list(b) for b in DEFAULT_BOUNDS],
        },
        "reference": ref,
        "algorithms": per,
        "wall_s": round(time.perf_counter() - t0, 1),
        "machine": {
            "cpus": os.cpu_count(),
            "load_avg_1_5_15_before": load_before,
            "load_avg_1_5_15_after": [round(v, 2) for v in os.getloadavg()],
        },
    }


def _median_or_none(v):
    got = [x for x in v if x is not None]
    return float(np.median(got)) if len(got) * 2 > len(v) else None


def summary(res: dict) -> dict:
    """The JSON line: the mean final fitness per algorithm under its own key, plus ``mean``/``std`` maps."""
    per = res["algorithms"]
    out: dict = {a: round(p["mean"], 6) for a, p in per.items()}
    out["mean"] = {a: round(p["mean"], 6) for a, p in per.items()}
    out["std"] = {a: round(p["std"], 6) for a, p in per.items()}
    out["distortion_m"] = {a: round(p["distortion_m"], 5) for a, p in per.items()}
    ref = res["reference"]
    out["fitness_at_truth"] = round(ref["fitness_at_truth"], 6)
    out["distortion_uncalibrated_m"] = round(ref["distortion_uncalibrated_m"], 5)
    out["distortion_raw_m"] = round(ref["distortion_raw_m"], 5)
    out["seeds"] = res["settings"]["seeds"]
    out["iterations"] = res["settings"]["iterations"]
    out["population"] = res["settings"]["population"]
    return out


def table(res: dict) -> str:
    ref = res["reference"]
    lines = [
        f"deskew parameter selection, {res['settings']['kind']} scenario {res['settings']['scenario']}, "
        f"{res['settings']['sweeps']} sweeps, {ref['query_points']} query points; true (b, k, δ) = "
        f"{ref['true_params']}",
        f"fitness at the true parameters {1e3 * ref['fitness_at_truth']:.3f} mm, uncalibrated "
        f"{1e3 * ref['fitness_uncalibrated']:.3f} mm; distortion vs ground truth: raw "
        f"{1e3 * ref['distortion_raw_m']:.1f} mm, uncalibrated {1e3 * ref['distortion_uncalibrated_m']:.2f} mm, "
        f"true parameters {1e3 * ref['distortion_true_params_m']:.2f} mm; best fitness found f* "
        f"{1e3 * ref['best_found']:.3f} mm",
        "",
        "| algorithm | final fitness mm (mean ± std) | distortion left mm (mean ± std) | runs within 0.5 % of f* "
        "| median iterations to 0.5 % of f* | s / run |",
        "|---|---|---|---:|---:|---:|",
    ]
    n = res["settings"]["seeds"]
    for a, p in res["algorithms"].items():
        it = p["median_iterations_to_reach"]
        lines.append(
            f"| {a} | {1e3 * p['mean']:.3f} ± {1e3 * p['std']:.3f} | {1e3 * p['distortion_m']:.2f} ± "
            f"{1e3 * p['distortion_std_m']:.2f} | {p['runs_within_reach']}/{n} | "
            f"{'–' if it is None else f'{it:.0f}'} | {p['seconds_per_run']:.1f} |"
        )
    m = res.get("machine")
    if m:
        lines.append(
            f"\n{m['cpus']} CPUs, load average (1, 5, 15 min) {m['load_avg_1_5_15_before']} before, "
            f"{m['load_avg_1_5_15_after']} after; wall {res['wall_s']} s"
        )
    return "\n".join(lines)


def figure(res: dict) -> bytes:
    """Fig. 6: best fitness (mm) vs iteration, mean line and ±1 std band over the seeds, per algorithm."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, lx) = plt.subplots(1, 2, figsize=(11.0, 4.2))
    f_star = 1e3 * res["reference"]["best_found"]
    for a, p in res["algorithms"].items():
        m = 1e3 * np.array(p["history_mean"])
        s = 1e3 * np.array(p["history_std"])
        h = 1e3 * np.array(p["histories"]) - f_star
        it = np.arange(m.shape[0])
        c = COLOURS.get(a)
        ax.plot(it, m, color=c, label=a.upper(), lw=1.6)
        ax.fill_between(it, m - s, m + s, color=c, alpha=0.15, lw=0)
        floor = 1e-4  # mm: runs that reached f* exactly
        lx.plot(it, np.maximum(h.mean(axis=0), floor), color=c, label=a.upper(), lw=1.6)
        lx.fill_between(it, np.maximum(h.min(axis=0), floor), np.maximum(h.max(axis=0), floor), color=c, alpha=0.12)
    ax.axhline(1e3 * res["reference"]["fitness_at_truth"], color="k", ls="--", lw=0.8, label="true parameters")
    st = res["settings"]
    ax.set_xlabel("iteration")
    ax.set_ylabel("distortion fitness Ds (mm, point-to-plane)")
    ax.set_title(
        f"Fitness vs iteration (paper 001 Fig. 6): mean ± std, {st['seeds']} seeds, population {st['population']}",
        fontsize=9,
    )
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    lx.set_yscale("log")
    lx.set_xlabel("iteration")
    lx.set_ylabel("Ds − f* (mm), f* the best any run found")
    lx.set_title("gap to the best found: mean, min–max over the seeds", fontsize=9)
    lx.grid(alpha=0.3, which="both")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


def main(
    seeds: int = 10,
    population: int = 15,
    iterations: int = 40,
    kind: str = "street",
    scenario: int = 0,
    sweeps: int = 4,
    out: Path | None = None,
    json_only: bool = False,
) -> dict:
    def progress(alg, s, f, secs):
        if not json_only:
            print(f"  {alg} seed {s}: {1e3 * f:.3f} mm ({secs:.1f} s)", flush=True)

    res = run(seeds, population, iterations, kind, scenario, sweeps, progress=progress)
    if out is not None:
        out = Path(out)
        atomic_write_bytes(out / "fig6_fitness_vs_iteration.png", figure(res))
        atomic_write_text(out / "bench_optimizers.json", json.dumps(res, indent=1))
    if not json_only:
        print(table(res))
        if out is not None:
            print(f"wrote {out / 'fig6_fitness_vs_iteration.png'} and {out / 'bench_optimizers.json'}")
    line = summary(res)
    assert all(math.isfinite(v) for v in line["mean"].values())
    print(json.dumps(line))
    return res
