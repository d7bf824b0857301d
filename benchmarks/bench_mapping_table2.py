"""Paper 004 Table 2 (issue 22): offline mapping time with and without the downsampling filter on three very
different warehouses, plus map quality. One command::

    nice -n 15 python benchmarks/bench_mapping_table2.py [--seed 0] [--reps 3] [--scenes small,medium,large]
        [--json out/table2.json]

Each scene is driven once (:func:`lidarnav.eval.mapbuild.record`: the crawler on the scripted aisle route); the
recording is then mapped offline ``reps`` times with the voxel filter on and off, alternating (on, off, on, ...)
so that a change in the machine's load hits both; the time is the median, the quality (IoU, ATE, rotation error,
deterministic) is that of the first run. Prints a table, then one JSON object as the last line.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from lidarnav.eval.mapbuild import MapBuildConfig, build_map, record  # noqa: E402
from lidarnav.fileio import atomic_write_text  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--scenes", default="small,medium,large")
    ap.add_argument("--json", type=Path, default=None, help="also write the rows here")
    a = ap.parse_args(argv)
    rows = []
    for scene in a.scenes.split(","):
        cfg = MapBuildConfig(scene=scene, seed=a.seed)
        t0 = time.perf_counter()
        rec = record(cfg)
        t_rec = time.perf_counter() - t0
        times: dict[bool, list[float]] = {True: [], False: []}
        first: dict[bool, dict] = {}
        for _ in range(a.reps):
            for ds in (True, False):
                s = build_map(rec, replace(cfg, downsample=ds)).summary()
                times[ds].append(s["seconds"])
                first.setdefault(ds, s)
                print(f"  {scene} downsample={ds}: {s['seconds']:.1f} s", file=sys.stderr, flush=True)
        for ds in (False, True):
            s = first[ds]
            rows.append({
                "scene": scene, "downsample": ds, "seconds_median": round(statistics.median(times[ds]), 2),
                "seconds_all": times[ds], "map_iou": s["map_iou"], "map_iou_lidar_only": s["map_iou_lidar_only"],
                "precision_1cell": s["precision_1cell"], "recall_1cell": s["recall_1cell"], "ate_m": s["ate_m"],
                "rot_err_deg": s["rot_err_deg"], "yaw_err_deg": s["yaw_err_deg"],
                "ate_odometry_m": s["ate_odometry_m"], "loops": s["loops"], "keyframes": s["keyframes"],
                "route_m": s["route_m"], "points_per_keyframe": s["points_per_keyframe"], "world": s["world"],
                "record_wall_s": round(t_rec, 1),
            })
    hdr = (f"{'scene':<7} {'filter':<10} {'time s':>7} {'IoU':>6} {'IoU L':>6} {'prec1':>6} {'rec1':>6} "
           f"{'ATE m':>7} {'rot °':>6} {'odom m':>7} {'loops':>5} {'KF':>4} {'pts/KF':>7}")
    print(hdr)
    for r in rows:
        print(f"{r['scene']:<7} {'voxel' if r['downsample'] else 'none':<10} {r['seconds_median']:>7.1f} "
              f"{r['map_iou']:>6.3f} {r['map_iou_lidar_only']:>6.3f} {r['precision_1cell']:>6.3f} "
              f"{r['recall_1cell']:>6.3f} {r['ate_m']:>7.3f} {r['rot_err_deg']:>6.2f} {r['ate_odometry_m']:>7.2f} "
              f"{r['loops']:>5} {r['keyframes']:>4} {r['points_per_keyframe']:>7}")
    out = {"rows": rows, "reps": a.reps, "seed": a.seed}
    if a.json is not None:
        atomic_write_text(a.json, json.dumps(out, indent=2) + "\n")
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
