"""Global-planner benchmark: ``python benchmarks/bench_planning.py [--all] [--step N] [--quick] [--no-python]``.

1. MovingAI 512 x 512 maps: median wall time per scenario of our numba A* (lidarnav.planning.astar), of
   pyastar2d (C++, timing only: its moves cost the weight of the entered cell, diagonals included, so a
   diagonal costs 1 and corners may be cut; its paths are not the MovingAI optimum) and of a pure-Python A*
   written here in the PythonRobotics style (dict open / closed sets, linear scan for the best node), all
   in the same run. Our A* lengths are checked against the published optima. Target: ours within 2x of
   pyastar2d. By default every 10th scenario (``--all``: every one); the pure-Python A* runs on a few
   short problems of each map only (it takes seconds on the long ones), and ours is timed on that subset
   too.
2. Paper-004 Table 1 style: improved (bidirectional, no closed set) vs standard A* on a costmap
   (TurtleBot3 radius, 5 cm cells) of an office, a gas-station-like forecourt (open area, pump islands, a
   shop; built here from boxes) and a narrow road (straight corridor), several seeds each: median planning
   time, expansions and path length.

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
from lidarnav.world.scene import Region, Scene, Solid

MAPS_512 = ("mazes/maze512-1-0", "mazes/maze512-32-0", "random10/random512-10-0", "rooms/8room_000")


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


def bench_movingai(step: int, with_python: bool, python_per_map: int, python_max_len: float) -> list[dict]:
    import pyastar2d

    root = data_path("movingai")
    rows = []
    for rel in MAPS_512:
        mp = root / f"{rel}.map"
        if not mp.is_file():
            print(f"skip {rel}: not found", file=sys.stderr)
            continue
        grid = load_movingai_grid(mp)
        scens = load_movingai_scen(mp.with_name(mp.name + ".scen"))
        weights = np.where(grid, np.inf, 1.0).astype(np.float32)
        idx = select_indices(len(scens), None, step)
        astar(grid, (0, 0), (0, 0))
        ours, theirs, matches = [], [], 0
        for i in idx:  # interleaved, so both see the same machine load
            s = scens[int(i)]
            t = time.perf_counter()
            r = astar(grid, (s["sx"], s["sy"]), (s["gx"], s["gy"]))
            ours.append(time.perf_counter() - t)
            matches += is_match(r.length, s["optimal_length"])
            t = time.perf_counter()
            pyastar2d.astar_path(weights, (s["sy"], s["sx"]), (s["gy"], s["gx"]), allow_diagonal=True)
            theirs.append(time.perf_counter() - t)
        row = {
            "map": mp.stem,
            "problems": len(idx),
            "optimal_matches": int(matches),
            "ours_median_ms": float(np.median(ours) * 1e3),
            "pyastar2d_median_ms": float(np.median(theirs) * 1e3),
            "ours_total_s": float(np.sum(ours)),
            "pyastar2d_total_s": float(np.sum(theirs)),
        }
        row["ratio_vs_pyastar2d"] = row["ours_median_ms"] / row["pyastar2d_median_ms"]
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


def gas_station(seed: int) -> Scene:
    """A 30 x 20 m forecourt: outer kerb walls, a shop building on the north side, two or three rows of
    pump islands (each with a canopy pillar at both ends), a few bollards and parked cars; start at the
    west entrance, goal at the south-east corner (the exit lane)."""
    rng = np.random.default_rng(seed)
    w, h, t = 30.0, 20.0, 0.2
    s = Scene(bounds=(0.0, 0.0, w, h), name=f"gas_station_{seed}")
    for x0, y0, x1, y1 in ((0, 0, w, t), (0, h - t, w, h), (0, t, t, 8.0), (0, 12.0, t, h - t), (w - t, t, w, h - t)):
        s.add(Solid.rect(x0, y0, x1, y1, 0.0, 1.0, "wall", "kerb"))
    s.add(Solid.rect(8.0, 15.5, 22.0, h - t, 0.0, 3.5, "wall", "shop"))
    rows = int(rng.integers(2, 4))
    for r in range(rows):
        y = 4.0 + r * (9.0 / max(rows - 1, 1)) if rows > 1 else 8.0
        for k in range(3):
            x = 9.0 + 6.0 * k + float(rng.uniform(-0.5, 0.5))
            s.add(Solid.box(x, y, 4.0, 1.0, 0.0, 0.0, 1.6, "metal", f"island_{r}_{k}"))
            for dx in (-2.4, 2.4):
                s.add(Solid.circle(x + dx, y, 0.25, 0.0, 5.0, "pillar", f"canopy_{r}_{k}"))
    for k in range(int(rng.integers(3, 7))):
        x, y = float(rng.uniform(3.0, 27.0)), float(rng.uniform(2.0, 14.0))
        if (abs(x - 2.0) < 3.0 and abs(y - 10.0) < 3.0) or (x > 24.0 and y < 5.0):
            continue  # keep the entrance and the exit clear
        if rng.uniform() < 0.5:
            s.add(Solid.circle(x, y, 0.15, 0.0, 1.0, "metal", f"bollard_{k}"))
        else:
            s.add(Solid.box(x, y, 4.2, 1.8, float(rng.uniform(-0.3, 0.3)), 0.0, 1.5, "obstacle", f"car_{k}"))
    s.start = Region(1.0, 9.5, 2.0, 10.5)
    s.goal = Region(27.0, 1.0, 28.0, 2.0)
    return s


def _worlds(seeds: int) -> list[tuple[str, Scene]]:
    out = []
    for seed in range(seeds):
        out.append(("office", generate("office", seed)))
        out.append(("gas_station", gas_station(seed)))
        out.append(("narrow_road", generate("corridor", seed, layout="straight", width=1.5, arm_length=12.0)))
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

        mv = bench_movingai(step, not a.no_python, a.python_per_map, 120.0)
    except ImportError:
        print("pyastar2d is not installed (pip install pyastar2d); MovingAI timing skipped", file=sys.stderr)
        mv = []
    res["movingai"] = mv
    if mv:
        print(f"MovingAI 512x512, every {step}th scenario (wall ms per problem, medians)")
        print(f"{'map':16s} {'probs':>6s} {'optimal':>7s} {'ours':>8s} {'pyastar2d':>9s} {'ratio':>6s}  pure-Python")
        for r in mv:
            py = (
                f"{r['python_median_ms']:9.1f} ms vs ours {r['ours_on_python_subset_median_ms']:.3f} ms "
                f"({r['python_problems']} short problems, x{r['python_speedup']:.0f})"
                if "python_median_ms" in r
                else "-"
            )
            print(
                f"{r['map']:16s} {r['problems']:6d} {r['optimal_matches']:7d} {r['ours_median_ms']:8.3f} "
                f"{r['pyastar2d_median_ms']:9.3f} {r['ratio_vs_pyastar2d']:6.2f}  {py}"
            )
        worst = max(r["ratio_vs_pyastar2d"] for r in mv)
        res["worst_ratio_vs_pyastar2d"] = worst
        res["within_2x_of_pyastar2d"] = bool(worst <= 2.0)
        print(f"worst ours / pyastar2d: {worst:.2f} (target <= 2)\n")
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
