"""Paper 004 Table 1, reproduced: ``python benchmarks/bench_astar_table.py [--seeds N] [--pairs K] [--repeats R]``.

Paper 004 §5 (Table 1) reports the planning time of its improved A* (bidirectional, no closed set,
Manhattan heuristic between the two frontiers, f = g + t·h with t = 1 + 1/(l_map + w_map), eqs. 3-5)
against standard A* in three simulated scenes: an office, a gas station and a narrow road (TurtleBot3,
ROS move_base). Here the same comparison runs on generated worlds of the three kinds
(:mod:`lidarnav.world.generators` ``office``, ``gas_station``, ``narrow_road``), ``--seeds`` worlds each, on
the Nav2-style costmap a TurtleBot3 would plan on (5 cm cells, its radius inscribed): per world the
generator's own start / goal plus ``--pairs`` random start-goal pairs of free cells of the start's
component, at least 40 % of the map diagonal apart (seeded). Both planners run on the same
problems, interleaved, ``--repeats`` times each (median per problem, grid preparation included: what a
``GridPlanner.plan`` call costs before smoothing).

Reported per scene: median planning time (ms), median expansions, median path length (m), and the
ratios improved / standard of the median times and expansions and the mean per-problem length ratio.
Standard A* is optimal on the 8-connected grid, so the length ratio is what the improvement costs.
Prints the table in the paper's layout (with the paper's own figures beside it), then one JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from datetime import UTC, datetime

import numpy as np
from scipy import ndimage

from lidarnav.planning.astar import astar, improved_astar
from lidarnav.planning.costmap import Costmap
from lidarnav.robot import preset
from lidarnav.world.generators import generate

SCENES = ("gas_station", "office", "narrow_road")  # the paper's row order
LABELS = {"gas_station": "Gas station", "office": "Office", "narrow_road": "Narrow road"}
PAPER_S = {"gas_station": (3.0, 5.0), "office": (6.0, 9.2), "narrow_road": (2.0, 3.9)}  # (improved, standard) s
RESOLUTION = 0.05


def costmap_of(scene, robot) -> Costmap:
    return Costmap.from_scene(scene, RESOLUTION, (0.02, max(0.3, robot.height)), robot)


def problems(cm: Costmap, scene, pairs: int, rng: np.random.Generator) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    """The world's start / goal cells and ``pairs`` random far-apart free pairs in the start's component."""
    s = tuple(int(v) for v in cm.world_to_cell(*scene.start.center))
    g = tuple(int(v) for v in cm.world_to_cell(*scene.goal.center))
    out = [(s, g)]
    labels, _ = ndimage.label(cm.passable, structure=np.ones((3, 3), bool))
    lab = labels[s[1], s[0]]
    if lab == 0 or pairs <= 0:
        return out
    iy, ix = np.nonzero(labels == lab)
    diag = float(np.hypot(cm.width, cm.height))
    for _ in range(pairs):
        for _try in range(200):
            a, b = rng.integers(ix.size, size=2)
            if np.hypot(ix[a] - ix[b], iy[a] - iy[b]) >= 0.4 * diag:
                out.append(((int(ix[a]), int(iy[a])), (int(ix[b]), int(iy[b]))))
                break
    return out


def run(seeds: int, pairs: int, repeats: int, seed: int = 0) -> dict:
    robot = preset("turtlebot3")
    rng = np.random.default_rng(seed)
    per: dict[str, dict[str, list]] = {k: {} for k in SCENES}
    warm = costmap_of(generate("narrow_road", 0), robot)
    for fn in (astar, improved_astar):  # load the numba kernels before timing
        fn(warm, (0, 0), (0, 0))
    for kind in SCENES:
        for w in range(seeds):
            scene = generate(kind, w)
            cm = costmap_of(scene, robot)
            for s, g in problems(cm, scene, pairs, rng):
                times: dict[str, list[float]] = {"astar": [], "improved_astar": []}
                res = {}
                for _ in range(repeats):  # interleaved: both see the same machine load
                    for name, fn in (("astar", astar), ("improved_astar", improved_astar)):
                        t = time.perf_counter()
                        res[name] = fn(cm, s, g)
                        times[name].append(time.perf_counter() - t)
                if not res["astar"].success:
                    continue  # a start or goal cell the inflation closed: not a problem for either
                d = per[kind]
                d.setdefault("world", []).append(w)
                for name in times:
                    r = res[name]
                    d.setdefault(name + "_ms", []).append(float(np.median(times[name]) * 1e3))
                    d.setdefault(name + "_expansions", []).append(int(r.expansions))
                    d.setdefault(name + "_length", []).append(float(r.length) if r.success else float("nan"))
                    d.setdefault(name + "_failed", []).append(0 if r.success else 1)
    rows = []
    for kind in SCENES:
        d = per[kind]
        if not d:
            continue
        row: dict = {"scene": kind, "worlds": seeds, "problems": len(d["world"])}
        for name in ("astar", "improved_astar"):
            row[name + "_median_ms"] = round(float(np.median(d[name + "_ms"])), 4)
            row[name + "_median_expansions"] = float(np.median(d[name + "_expansions"]))
            row[name + "_median_length_m"] = round(float(np.nanmedian(d[name + "_length"])), 3)
            row[name + "_failures"] = int(sum(d[name + "_failed"]))
        la, lb = np.asarray(d["astar_length"]), np.asarray(d["improved_astar_length"])
        ok = np.isfinite(lb) & (la > 0)
        row["time_ratio"] = round(row["improved_astar_median_ms"] / row["astar_median_ms"], 4)
        row["median_time_ratio"] = round(
            float(np.median(np.asarray(d["improved_astar_ms"]) / np.asarray(d["astar_ms"]))), 4
        )
        row["expansion_ratio"] = round(row["improved_astar_median_expansions"] / row["astar_median_expansions"], 4)
        row["length_ratio_mean"] = round(float(np.mean(lb[ok] / la[ok])), 4) if ok.any() else None
        row["length_ratio_max"] = round(float(np.max(lb[ok] / la[ok])), 4) if ok.any() else None
        row["paper_improved_s"], row["paper_standard_s"] = PAPER_S[kind]
        row["paper_time_ratio"] = round(PAPER_S[kind][0] / PAPER_S[kind][1], 3)
        rows.append(row)
    return {"rows": rows}


def print_table(rows: list[dict], seeds: int, pairs: int, repeats: int) -> None:
    print(
        f"Table 1. Planning time (paper 004) - generated worlds, TurtleBot3 costmap {RESOLUTION * 100:.0f} cm, "
        f"{seeds} worlds x (1 + {pairs}) start-goal pairs per scene, median of {repeats} runs per problem"
    )
    head = (
        f"{'Scene':12s} {'After Improvement (ms)':>22s} {'Standard A* Algorithm (ms)':>26s} {'ratio':>6s} "
        f"{'exp. impr.':>10s} {'exp. A*':>8s} {'len impr. m':>11s} {'len A* m':>9s} {'len ratio':>9s} "
        f"{'paper (s)':>11s} {'paper ratio':>11s}"
    )
    print(head)
    print("-" * len(head))
    for r in rows:
        print(
            f"{LABELS[r['scene']]:12s} {r['improved_astar_median_ms']:22.3f} {r['astar_median_ms']:26.3f} "
            f"{r['time_ratio']:6.2f} {r['improved_astar_median_expansions']:10.0f} {r['astar_median_expansions']:8.0f} "
            f"{r['improved_astar_median_length_m']:11.2f} {r['astar_median_length_m']:9.2f} "
            f"{r['length_ratio_mean']:9.3f} {r['paper_improved_s']:5.1f}/{r['paper_standard_s']:<5.1f} "
            f"{r['paper_time_ratio']:11.2f}"
        )
    print(
        "ratio = improved / standard median time; len ratio = mean per-problem improved / standard length "
        "(standard A* is optimal); paper: ROS move_base on an i5-10210U, seconds"
    )


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5, help="worlds per scene (generator seeds 0..N-1)")
    ap.add_argument("--pairs", type=int, default=3, help="random start-goal pairs per world, besides its own")
    ap.add_argument("--repeats", type=int, default=5, help="timed runs per planner and problem")
    ap.add_argument("--seed", type=int, default=0, help="seed of the random start-goal pairs")
    a = ap.parse_args(argv)
    wall = time.perf_counter()
    out = run(a.seeds, a.pairs, a.repeats, a.seed)
    print_table(out["rows"], a.seeds, a.pairs, a.repeats)
    out = {
        "benchmark": "astar_table1",
        "command": "python benchmarks/bench_astar_table.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "machine": f"{platform.machine()} {os.cpu_count()} cpus, python {platform.python_version()}",
        "seeds": a.seeds,
        "pairs": a.pairs,
        "repeats": a.repeats,
        **out,
        "wall_s": round(time.perf_counter() - wall, 1),
    }
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
