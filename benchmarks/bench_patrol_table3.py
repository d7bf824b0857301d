"""Paper 004 Table 3 in a cluttered warehouse (issue 22): the two-point and the multi-point repeatability tests on the
robot's own map with map-based localisation. One command::

    nice -n 15 python benchmarks/bench_patrol_table3.py [--seed 11] [--scene medium] [--n 10] [--multi-laps 2]
        [--json out/table3.json]

The map: ``lidarnav map build --world warehouse --seed SEED --scene SCENE`` (built into
``out/maps/warehouse_<scene>_s<seed>`` unless it is there). The robot starts at its dock (the map build's start).

- **Two-point**: the paper's targets (3, 3, π), (6, 6, π), (9, 9, π) in the dock's frame (x along the dock's
  heading); where that point is not free on the map (a shelf), the nearest map cell with the robot's clearance +
  0.25 m is used and reported. ``n`` runs per target: dock → target → dock (the paper's fourth row, back to the
  origin with yaw π), the localisation carried over, as one patrol of ``n`` laps.
- **Multi-point**: four paths of six inspection points each (``auto`` routes of seeds 1..4 on the map), ``multi_laps``
  laps each.

Errors: |x|, |y| and |yaw| of the true pose against the point after the robot stopped there (lidarnav.eval.patrol).
Prints a table, then one JSON object as the last line.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from lidarnav.eval.cli_patrol import ensure_map  # noqa: E402
from lidarnav.eval.obstacles import plan_radius  # noqa: E402
from lidarnav.eval.patrol import (  # noqa: E402
    PatrolConfig,
    RoutePoint,
    _MapCheck,
    auto_route,
    dock_pose,
    load_map_dir,
    run_patrol,
)
from lidarnav.fileio import atomic_write_text  # noqa: E402

PAPER_TARGETS = ((3.0, 3.0, math.pi), (6.0, 6.0, math.pi), (9.0, 9.0, math.pi))


def snap(check: _MapCheck, x: float, y: float, clearance: float) -> tuple[float, float]:
    blocked = check.occ | check.unknown
    from scipy import ndimage

    ok = ~blocked & (ndimage.distance_transform_edt(~blocked) * check.res >= clearance + 0.25)
    cells = np.argwhere(ok)
    wx = check.origin[0] + (cells[:, 1] + 0.5) * check.res
    wy = check.origin[1] + (cells[:, 0] + 0.5) * check.res
    k = int(np.argmin(np.hypot(wx - x, wy - y)))
    return round(float(wx[k]), 3), round(float(wy[k]), 3)


def stats(arrivals) -> dict:
    r = [a for a in arrivals if a.reached]

    def m(k):
        return round(float(np.mean([getattr(a, k) for a in r])), 4) if r else float("nan")

    def mx(k):
        return round(float(np.max([getattr(a, k) for a in r])), 4) if r else float("nan")

    return {
        "legs": len(arrivals),
        "reached": len(r),
        "collisions": sum(a.collided for a in arrivals),
        "err_x": m("err_x"),
        "err_y": m("err_y"),
        "err_yaw": m("err_yaw"),
        "max_err_x": mx("err_x"),
        "max_err_y": mx("err_y"),
        "max_err_yaw": mx("err_yaw"),
        "est_err": m("estimate_error_m"),
        "reasons": sorted({a.reason for a in arrivals if not a.reached}),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--scene", default="medium")
    ap.add_argument("--n", type=int, default=10, help="two-point runs per target")
    ap.add_argument("--multi-laps", type=int, default=2)
    ap.add_argument("--planner", default="improved_astar")
    ap.add_argument("--skip-two", action="store_true")
    ap.add_argument("--skip-multi", action="store_true")
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    d = ensure_map("warehouse", a.seed, a.scene, None, False)
    grid, unknown, summary = load_map_dir(d)
    from lidarnav.eval.mapbuild import config_for, make_scene
    from lidarnav.robot import preset

    robot = preset("crawler")
    scene = make_scene(config_for("warehouse", a.seed, a.scene), robot)
    dx, dy, dyaw = dock_pose(scene, robot)
    check = _MapCheck(grid, unknown)
    dock = RoutePoint("dock", round(dx, 3), round(dy, 3), round(math.remainder(dyaw + math.pi, 2 * math.pi), 4))
    rows = []
    out: dict = {
        "seed": a.seed,
        "scene": a.scene,
        "map": {k: summary.get(k) for k in ("map_iou", "ate_m")},
        "conditions": "map built by map build; map_matching localisation; realism on; VLP-16 + depth "
        "obstacles with line-fit ground; DWA; " + a.planner,
        "two_point": [],
        "multi_point": [],
    }
    if not a.skip_two:
        c, s = math.cos(dyaw), math.sin(dyaw)
        for tx, ty, tyaw in PAPER_TARGETS:
            wx, wy = dx + c * tx - s * ty, dy + s * tx + c * ty
            sx, sy = snap(check, wx, wy, plan_radius())
            tgt = RoutePoint(f"({tx:g},{ty:g},pi)", sx, sy, round(math.remainder(dyaw + tyaw, 2 * math.pi), 4))
            pc = PatrolConfig(scene=a.scene, seed=a.seed, laps=a.n, planner=a.planner)
            res = run_patrol(pc, d, [tgt, dock])
            go = [x for x in res.arrivals if x.point == tgt.name]
            back = [x for x in res.arrivals if x.point == "dock"]
            for label, arr in ((f"{tgt.name} at ({sx}, {sy})", go), (f"back to the dock from {tgt.name}", back)):
                st = stats(arr)
                rows.append(("two-point", label, st))
                out["two_point"].append(
                    {
                        "group": label,
                        "paper_xy": [tx, ty],
                        "world_target": [sx, sy],
                        "snapped_m": round(math.hypot(sx - wx, sy - wy), 3),
                        **st,
                    }
                )
            print(f"two-point {tgt.name}: {stats(go)} / back {stats(back)}", flush=True)
    if not a.skip_multi:
        for k in range(1, 5):
            pts = auto_route(grid, unknown, (dx, dy), 6, 1000 * a.seed + k, plan_radius())
            pc = PatrolConfig(scene=a.scene, seed=a.seed, laps=a.multi_laps, planner=a.planner)
            res = run_patrol(pc, d, pts)
            st = stats(res.arrivals)
            rows.append(("multi-point", f"path {k}", st))
            out["multi_point"].append(
                {"group": f"path {k}", "points": [[p.x, p.y, p.yaw] for p in pts], "stopped": res.stopped, **st}
            )
            print(f"multi-point path {k}: {st}", flush=True)
    every = [r[2] for r in rows]
    print(
        f"\nPaper 004 Table 3, warehouse {a.scene} seed {a.seed} (map IoU {summary.get('map_iou')}, "
        f"ATE {summary.get('ate_m')} m)"
    )
    print("| test | group | legs | reached | collisions | mean err x m | y m | yaw rad | max x | max y | max yaw |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for test, g, st in rows:
        print(
            f"| {test} | {g} | {st['legs']} | {st['reached']} | {st['collisions']} | {st['err_x']} | {st['err_y']} "
            f"| {st['err_yaw']} | {st['max_err_x']} | {st['max_err_y']} | {st['max_err_yaw']} |"
        )
    out["wall_s"] = round(time.perf_counter() - t0, 1)
    out["legs"] = sum(s["legs"] for s in every)
    if a.json:
        atomic_write_text(a.json, json.dumps(out, indent=2, default=str) + "\n")
    print(json.dumps({k: out[k] for k in ("seed", "scene", "legs", "wall_s")}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
