"""Where a 2D SLAM run's relation error comes from (issue 21): the error budget of one Radish log.

Runs the log's own wheel odometry and :func:`lidarnav.slam.slam2d.run_slam` (frozen defaults, or ``--set
key=value`` overrides as in ``bench_slam2d_loo.py``) and splits the Kuemmerle relation error (translation, m)
into what users need to know before tuning anything:

- percentiles (median, p90, p99) next to the mean, so a few failures are told apart from a broad error;
- the share of the mean that comes from relations above 0.2 / 0.5 / 1.0 m (missed or wrong loop closures);
- the error by the relation's rotation (turning is where scan matching and odometry differ);
- the length ratio of straight relations (|rotation| < 0.05 rad, > 1 m): a median away from 1 is a scale
  error (of the ranges, or of the odometry);
- the relations with the largest error, with their times (seconds into the log) — where to look in the map
  that ``lidarnav slam eval ... --diagnose DIR`` draws.

Example (2 cores shared: niced)::

    nice -n 10 python benchmarks/slam_error_budget.py fr-clinic --json out/fr-clinic_budget.json
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_slam2d_loo import LOGS, make_config  # noqa: E402


def budget(poses: np.ndarray, rels, times: np.ndarray, worst: int = 8) -> dict:
    from lidarnav.geometry import se2_between
    from lidarnav.slam.relations import relation_errors

    err = relation_errors(poses, rels)
    tr = err[:, 0]
    n = len(tr)
    rot = np.abs(rels.rel[:, 2])
    dist = np.hypot(rels.rel[:, 0], rels.rel[:, 1])
    bins = [(0.0, 0.05), (0.05, 0.2), (0.2, 0.5), (0.5, 1.0), (1.0, 4.0)]
    by_rot = []
    for lo, hi in bins:
        m = (rot >= lo) & (rot < hi)
        by_rot.append({"rot_rad": [lo, hi], "relations": int(m.sum()),
                       "median_m": float(np.median(tr[m])) if m.any() else None})
    straight = (rot < 0.05) & (dist > 1.0)
    ratio = None
    if straight.any():
        est = se2_between(poses[rels.i[straight]], poses[rels.j[straight]])
        q = np.hypot(est[:, 0], est[:, 1]) / dist[straight]
        ratio = {"relations": int(straight.sum()), "median": float(np.median(q)),
                 "p10": float(np.percentile(q, 10)), "p90": float(np.percentile(q, 90))}
    t0 = float(times[0])
    top = np.argsort(-tr)[:worst]
    return {
        "relations": n,
        "mean_m": float(tr.mean()),
        "median_m": float(np.median(tr)),
        "p90_m": float(np.percentile(tr, 90)),
        "p99_m": float(np.percentile(tr, 99)),
        "rot_mean_deg": float(np.degrees(err[:, 1].mean())),
        "mean_share_above": {str(t): float(tr[tr > t].sum() / n) for t in (0.2, 0.5, 1.0)},
        "by_rotation": by_rot,
        "straight_length_ratio": ratio,
        "worst": [{"t1_s": round(float(times[rels.i[q]]) - t0, 1), "t2_s": round(float(times[rels.j[q]]) - t0, 1),
                   "error_m": round(float(tr[q]), 3), "rot_error_deg": round(float(np.degrees(err[q, 1])), 2)}
                  for q in top],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("log", choices=sorted(LOGS))
    ap.add_argument("--data", default=os.environ.get("LIDARNAV_DATA", str(Path(__file__).resolve().parents[1].parent
                                                                          / "shared" / "data")))
    ap.add_argument("--set", action="append", default=[], help="SlamConfig override key=value (repeatable)")
    ap.add_argument("--json", default=None, help="also write the result here")
    a = ap.parse_args()
    from lidarnav.eval.cli_eval import parse_sets
    from lidarnav.fileio import atomic_write_text
    from lidarnav.io.laserlog import read_laser_log
    from lidarnav.slam.relations import read_relations
    from lidarnav.slam.slam2d import run_slam

    data = Path(a.data) / "radish"
    log_file, rel_file = LOGS[a.log]
    if not (data / log_file).is_file():
        raise SystemExit(f"{data / log_file} not found (set LIDARNAV_DATA)")
    log = read_laser_log(data / log_file)
    rels = read_relations(data / rel_file, log.times)
    over = parse_sets(a.set)
    res = run_slam(log, make_config(over))
    odo = np.array([s.odom for s in log.scans], float)
    out = {"log": a.log, "overrides": over, "loops": len(res.loops),
           "odometry": budget(odo, rels, log.times), "slam": budget(res.poses, rels, log.times)}
    print(f"{'':10} {'mean':>7} {'median':>7} {'p90':>7} {'p99':>7} {'>0.2':>6} {'>0.5':>6} {'>1.0':>6} "
          f"{'straight ratio':>15}")
    for k in ("odometry", "slam"):
        b = out[k]
        s = b["mean_share_above"]
        r = b["straight_length_ratio"]
        print(f"{k:10} {b['mean_m']:7.4f} {b['median_m']:7.4f} {b['p90_m']:7.4f} {b['p99_m']:7.3f} "
              f"{s['0.2']:6.3f} {s['0.5']:6.3f} {s['1.0']:6.3f} {r['median'] if r else float('nan'):15.4f}")
    text = json.dumps(out)
    if a.json:
        atomic_write_text(Path(a.json), text + "\n")
    print(text)


if __name__ == "__main__":
    main()
