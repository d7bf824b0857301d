"""Global-planner benchmark: ``python benchmarks/bench_planning.py [--all] [--step N] [--quick] [--no-python]``.

1. MovingAI, every map found under ``<data>/movingai`` (``--maps`` to pick some): median wall time per
   scenario of our numba A* (lidarnav.planning.astar), of pyastar2d (C++, timing only: its moves cost the
   weight of the entered cell, diagonals included, so a diagonal costs 1 and corners may be cut; its paths
   are not the MovingAI optimum) and of a pure-Python A* written here in the PythonRobotics style (dict open
   / closed sets, linear scan for the best node), all in the same run, interleaved; and the improved A* of
   paper 004 on the same problems (its length ratio to the optimum and its time ratio to our A*). Our A*
   lengths are checked against the published optima on the problems run. Target: ours within 2x of
   pyastar2d on the 512 x 512 maps. By default every 10th scenario of each map (``--all``: every one; the
   correctness check on every scenario of every map is ``lidarnav plan movingai MAP --json``); the
   pure-Python A* runs on a few short problems of each map only (it takes seconds on the long ones), and
   ours is timed on that subset too.
2. Paper-004 Table 1 style: improved (bidirectional, no closed set) vs standard A* on a costmap
   (TurtleBot3 radius, 5 cm cells) of generated office, gas-station and narrow-road worlds
   (:mod:`lidarnav.world.generators`), several seeds each: median planning time, expansions and path
   length. ``benchmarks/bench_astar_table.py`` is the fuller version (random start-goal pairs, the paper's
   layout).

Prints tables, then one JSON object as the last line.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from datetime import UTC, datetime

import numpy as np

from lidarnav.data import data_path
from lidarnav.eval.movingai import is_match, select_indices
from lidarnav.planning.astar import astar, improved_astar
from lidarnav.planning.costmap import Costmap
from lidarnav.robot import preset
from lidarnav.world.generators import generate
from lidarnav.world.importers import load_movingai_grid, load_movingai_scen
from lidarnav.world.scene import Scene

MAPS_512 = ("mazes/maze512-1-0", "mazes/maze512-32-0", "random10/random512-10-0", "rooms/8room_000")


def all_maps(root) -> list[str]:
    """Every ``*.map`` with a ``.scen`` beside it under ``root``, as paths relative to it without suffix."""
    return sorted(
        str(p.relative_to(root).with_suffix("")) for p in root.rglob("*.map") if p.with_name(p.name + ".scen").is_file()
    )


# ---------------------------------------------------------------------------------------------------------
# pure-Python A*, PythonRobotics style (dict-based open and closed sets)
# ---------------------------------------------------------------------------------------------------------


class PyNode:
    def __init__(self, x: int, y: int, cost: float, parent_index: int) -> None:
        self.x = x
        self.y = y
        self.cost = cost
        self.parent_index = parent_index


class PurePythonAStar:
    """Grid A* in plain Python: nodes in dicts keyed by grid index, the next node found by a linear scan of
    the open set (cost + heuristic), 8 moves, no corner cutting, octile heuristic — the same search problem
    as ours, so its lengths are the MovingAI optima too."""

    def __init__(self, blocked: np.ndarray) -> None:
        self.blocked = blocked.tolist()
        self.height = len(self.blocked)
        self.width = len(self.blocked[0])
        r2 = math.sqrt(2.0)
        self.motion = [(1, 0, 1.0), (0, 1, 1.0), (-1, 0, 1.0), (0, -1, 1.0), (1, 1, r2), (-1, 1, r2), (1, -1, r2)]
        self.motion.append((-1, -1, r2))

    def index(self, node: PyNode) -> int:
        return node.y * self.width + node.x

    @staticmethod
    def heuristic(a: PyNode, b: PyNode) -> float:
        dx, dy = abs(a.x - b.x), abs(a.y - b.y)
        return max(dx, dy) + (math.sqrt(2.0) - 1.0) * min(dx, dy)

    def free(self, x: int, y: int) -> bool:
        return 0 <= x < self.width and 0 <= y < self.height and not self.blocked[y][x]

    def planning(self, sx: int, sy: int, gx: int, gy: int):
        """(path length, expansions); length inf when there is no path."""
        start = PyNode(sx, sy, 0.0, -1)
        goal = PyNode(gx, gy, 0.0, -1)
        open_set = {self.index(start): start}
        closed_set: dict[int, PyNode] = {}
        while open_set:
            c_id = min(open_set, key=lambda o: open_set[o].cost + self.heuristic(open_set[o], goal))
            current = open_set.pop(c_id)
            closed_set[c_id] = current
            if current.x == goal.x and current.y == goal.y:
                return current.cost, len(closed_set)
            for dx, dy, step in self.motion:
                nx, ny = current.x + dx, current.y + dy
                if not self.free(nx, ny):
                    continue
                if dx and dy and not (self.free(current.x + dx, current.y) and self.free(current.x, current.y + dy)):
                    continue
                node = PyNode(nx, ny, current.cost + step, c_id)
                n_id = self.index(node)
                if n_id in closed_set:
                    continue
                if n_id not in open_set or open_set[n_id].cost > node.cost:
                    open_set[n_id] = node
        return math.inf, len(closed_set)


# ---------------------------------------------------------------------------------------------------------
# 1. MovingAI timing
# ---------------------------------------------------------------------------------------------------------


def bench_movingai(
    step: int, with_python: bool, python_per_map: int, python_max_len: float, maps: list[str] | None = None
) -> list[dict]:
    import pyastar2d

    root = data_path("movingai")
    rows = []
    for rel in maps if maps is not None else all_maps(root):
        mp = root / f"{rel}.map"
        if not mp.is_file():
            print(f"skip {rel}: not found", file=sys.stderr)
            continue
        grid = load_movingai_grid(mp)
        scens = load_movingai_scen(mp.with_name(mp.name + ".scen"))
        weights = np.where(grid, np.inf, 1.0).astype(np.float32)
        idx = select_indices(len(scens), None, step)
        astar(grid, (0, 0), (0, 0))
        improved_astar(grid, (0, 0), (0, 0))
        ours, theirs, imp, imp_ratio, matches, imp_matches = [], [], [], [], 0, 0
        for i in idx:  # interleaved, so all see the same machine load
            s = scens[int(i)]
            t = time.perf_counter()
            r = astar(grid, (s["sx"], s["sy"]), (s["gx"], s["gy"]))
            ours.append(time.perf_counter() - t)
            matches += is_match(r.length, s["optimal_length"])
            t = time.perf_counter()
            pyastar2d.astar_path(weights, (s["sy"], s["sx"]), (s["gy"], s["gx"]), allow_diagonal=True)
            theirs.append(time.perf_counter() - t)
            t = time.perf_counter()
            ri = improved_astar(grid, (s["sx"], s["sy"]), (s["gx"], s["gy"]))
            imp.append(time.perf_counter() - t)
            imp_matches += is_match(ri.length, s["optimal_length"])
            if s["optimal_length"] > 0:
                imp_ratio.append(ri.length / s["optimal_length"] if ri.success else math.inf)
        row = {
            "map": mp.stem,
            "size": f"{grid.shape[1]}x{grid.shape[0]}",
            "scenarios_in_file": len(scens),
            "problems": len(idx),
            "optimal_matches": int(matches),
            "ours_median_ms": float(np.median(ours) * 1e3),
            "pyastar2d_median_ms": float(np.median(theirs) * 1e3),
            "ours_total_s": float(np.sum(ours)),
            "pyastar2d_total_s": float(np.sum(theirs)),
            "improved_median_ms": float(np.median(imp) * 1e3),
            "improved_optimal_matches": int(imp_matches),
            "improved_mean_length_ratio": float(np.mean(imp_ratio)) if imp_ratio else math.nan,
            "improved_max_length_ratio": float(np.max(imp_ratio)) if imp_ratio else math.nan,
        }
        row["ratio_vs_pyastar2d"] = row["ours_median_ms"] / row["pyastar2d_median_ms"]
        row["improved_time_ratio"] = row["improved_median_ms"] / row["ours_median_ms"]
        row["is_512"] = rel in MAPS_512
        if with_python:
            short = [int(i) for i in range(len(scens)) if 0 < scens[i]["optimal_length"] <= python_max_len]
            sub = [short[int(k)] for k in select_indices(len(short), python_per_map)] if short else []
            pp = PurePythonAStar(grid)
            tp, to, pm = [], [], 0
            for i in sub:
                s = scens[i]
                t = time.perf_counter()
                length, _ = pp.planning(s["sx"], s["sy"], s["gx"], s["gy"])
                tp.append(time.perf_counter() - t)
                pm += is_match(length, s["optimal_length"])
                t = time.perf_counter()
                astar(grid, (s["sx"], s["sy"]), (s["gx"], s["gy"]))
                to.append(time.perf_counter() - t)
            row["python_problems"] = len(sub)
            row["python_optimal_matches"] = int(pm)
            row["python_median_ms"] = float(np.median(tp) * 1e3) if tp else math.nan
            row["ours_on_python_subset_median_ms"] = float(np.median(to) * 1e3) if to else math.nan
            row["python_speedup"] = row["python_median_ms"] / row["ours_on_python_subset_median_ms"] if to else math.nan
        rows.append(row)
    return rows


# ---------------------------------------------------------------------------------------------------------
# 2. paper-004 Table 1: improved vs standard A*
# ---------------------------------------------------------------------------------------------------------


def _worlds(seeds: int) -> list[tuple[str, Scene]]:
    out = []
    for seed in range(seeds):
        out.append(("office", generate("office", seed)))
        out.append(("gas_station", generate("gas_station", seed)))
        out.append(("narrow_road", generate("narrow_road", seed)))
    return out


def bench_table1(seeds: int, repeats: int) -> list[dict]:
    robot = preset("turtlebot3")
    per: dict[str, dict[str, list]] = {}
    for kind, scene in _worlds(seeds):
        cm = Costmap.from_scene(scene, 0.05, (0.02, max(0.3, robot.height)), robot)
        s = cm.world_to_cell(*scene.start.center)
        g = cm.world_to_cell(*scene.goal.center)
        s, g = (int(s[0]), int(s[1])), (int(g[0]), int(g[1]))
        d = per.setdefault(kind, {})
        for name, fn in (("astar", astar), ("improved_astar", improved_astar)):
            fn(cm, s, s)
            ts, res = [], None
            for _ in range(repeats):
                t = time.perf_counter()
                res = fn(cm, s, g)
                ts.append(time.perf_counter() - t)
            d.setdefault(name + "_ms", []).append(float(np.median(ts) * 1e3))
            d.setdefault(name + "_expansions", []).append(res.expansions)
            d.setdefault(name + "_length", []).append(res.length if res.success else math.nan)
            d.setdefault(name + "_failures", []).append(0 if res.success else 1)
    rows = []
    for kind, d in per.items():
        row = {"scene": kind, "worlds": len(d["astar_ms"])}
        for name in ("astar", "improved_astar"):
            row[name + "_median_ms"] = float(np.median(d[name + "_ms"]))
            row[name + "_mean_expansions"] = float(np.mean(d[name + "_expansions"]))
            row[name + "_mean_length_m"] = float(np.nanmean(d[name + "_length"]))
            row[name + "_failures"] = int(sum(d[name + "_failures"]))
        la, lb = np.asarray(d["astar_length"]), np.asarray(d["improved_astar_length"])
        row["length_ratio"] = float(np.nanmean(lb / la))
        row["time_ratio"] = row["improved_astar_median_ms"] / row["astar_median_ms"]
        rows.append(row)
    return rows


# ---------------------------------------------------------------------------------------------------------


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description="lidarnav global-planner benchmark")
    ap.add_argument("--all", action="store_true", help="every MovingAI scenario (default: every --step-th)")
    ap.add_argument("--step", type=int, default=10)
    ap.add_argument("--quick", action="store_true", help="every 40th scenario, fewer worlds and repeats")
    ap.add_argument("--no-python", action="store_true", help="skip the pure-Python A*")
    ap.add_argument("--python-per-map", type=int, default=6)
    ap.add_argument("--maps", default=None, help="comma-separated maps relative to <data>/movingai (default: all)")
    a = ap.parse_args(argv)
    step = 1 if a.all else (40 if a.quick else a.step)
    wall = time.perf_counter()
    import numba

    res: dict = {
        "command": "python benchmarks/bench_planning.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "machine": f"{platform.machine()} {os.cpu_count()} cpus, {platform.python_version()}",
        "numba": numba.__version__,
        "step": step,
    }
    try:
        import pyastar2d  # noqa: F401

        mv = bench_movingai(step, not a.no_python, a.python_per_map, 120.0, a.maps.split(",") if a.maps else None)
    except ImportError:
        print("pyastar2d is not installed (pip install pyastar2d); MovingAI timing skipped", file=sys.stderr)
        mv = []
    res["movingai"] = mv
    if mv:
        print(f"MovingAI, every {step}th scenario of each map (wall ms per problem, medians)")
        print(
            f"{'map':18s} {'size':>8s} {'probs':>6s} {'optimal':>7s} {'ours':>8s} {'pyastar2d':>9s} {'ratio':>6s} "
            f"{'impr ms':>8s} {'impr/A*':>7s} {'impr len':>8s} {'impr opt':>8s}  pure-Python"
        )
        for r in mv:
            py = (
                f"{r['python_median_ms']:9.1f} ms vs ours {r['ours_on_python_subset_median_ms']:.3f} ms "
                f"({r['python_problems']} short problems, x{r['python_speedup']:.0f})"
                if "python_median_ms" in r
                else "-"
            )
            print(
                f"{r['map']:18s} {r['size']:>8s} {r['problems']:6d} {r['optimal_matches']:7d} "
                f"{r['ours_median_ms']:8.3f} "
                f"{r['pyastar2d_median_ms']:9.3f} {r['ratio_vs_pyastar2d']:6.2f} {r['improved_median_ms']:8.3f} "
                f"{r['improved_time_ratio']:7.2f} {r['improved_mean_length_ratio']:8.4f} "
                f"{r['improved_optimal_matches']:8d}  {py}"
            )
        big = [r for r in mv if r["is_512"]] or mv
        worst = max(r["ratio_vs_pyastar2d"] for r in big)
        res["worst_ratio_vs_pyastar2d"] = worst
        res["within_2x_of_pyastar2d"] = bool(worst <= 2.0)
        print(f"worst ours / pyastar2d on the 512 x 512 maps: {worst:.2f} (target <= 2)\n")
    seeds, repeats = (2, 3) if a.quick else (5, 5)
    t1 = bench_table1(seeds, repeats)
    res["table1"] = t1
    print(f"Paper-004 Table 1 style: improved vs standard A* (costmap 5 cm, TurtleBot3; {seeds} seeds each)")
    print(
        f"{'scene':12s} {'A* ms':>8s} {'imp ms':>8s} {'imp/A*':>7s} {'A* exp':>8s} {'imp exp':>8s} "
        f"{'A* m':>7s} {'imp m':>7s} {'len ratio':>9s}"
    )
    for r in t1:
        print(
            f"{r['scene']:12s} {r['astar_median_ms']:8.2f} {r['improved_astar_median_ms']:8.2f} "
            f"{r['time_ratio']:7.2f} {r['astar_mean_expansions']:8.0f} {r['improved_astar_mean_expansions']:8.0f} "
            f"{r['astar_mean_length_m']:7.2f} {r['improved_astar_mean_length_m']:7.2f} {r['length_ratio']:9.3f}"
        )
    res["wall_s"] = time.perf_counter() - wall
    print(f"wall time {res['wall_s']:.1f} s")
    print(json.dumps(res))
    return res


if __name__ == "__main__":
    main()
