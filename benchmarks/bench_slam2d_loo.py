"""2D SLAM defaults on every Radish log at once, and leave-one-out (issue 21).

Runs :func:`lidarnav.slam.slam2d.run_slam` with each candidate configuration of ``GRID`` on the four shared logs
(intel, fr079, mit-csail, fr-clinic) one after the other, and writes every result to ``--out`` (JSON, one entry per
configuration and log, resumable: entries already there are not run again). Then:

- **all four**: the configuration with the best score over the four logs (the frozen defaults should be it);
- **leave-one-out**: for each log, the configuration with the best score over the *other three*, and that
  configuration's result on the held-out log.

Score of a configuration over a set of logs: the mean over the logs of ``log(trans_mean_m) + log(rot_mean_deg)``
(scale-free, so the logs weigh alike). Example (2 cores shared: run it niced)::

    nice -n 15 python benchmarks/bench_slam2d_loo.py --out out/slam2d_loo.json
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

LOGS = {
    "intel": ("intel.clf.bz2", "intel.relations"),
    "fr079": ("fr079.clf.bz2", "fr079.relations"),
    "mit-csail": ("mit-csail.clf.bz2", "mit-csail.relations"),
    "fr-clinic": ("fr-clinic_robotlaser.clf.bz2", "fr-clinic.relations"),
}

# name -> SlamConfig overrides ("icp" / "loop" entries replace fields of the nested configs)
GRID: dict[str, dict] = {
    "defaults": {},  # trim 0.7, drift-widened loop search, loop ICP inliers >= 0.6, score >= 0.5, all the gates
    "trim0.9": {"icp": {"outliers_maxPerc": 0.9}, "min_inlier_ratio": 0.4},
    "trim0.8": {"icp": {"outliers_maxPerc": 0.8}, "min_inlier_ratio": 0.35},
    "fixed-search": {"loop_max_radius": 8.0, "loop_max_window": 3.0, "loop_max_angle_deg": 30.0,
                     "loop": {"min_inlier_ratio": 0.7, "min_score": 0.55}},
    "adaptive-trim": {"icp": {"outliers_maxPerc": 0.9, "outliers_adaptive": 2.0}, "min_inlier_ratio": 0.4},
    "no-gates": {"min_cluster": 1, "final_check": False, "loop_odom_chi2": 1e12, "pair_chi2": 1e12},
    # a lower correlative score for loop candidates, the gates behind it (fr-clinic's missed revisits: every
    # candidate refused by the correlative score)
    "score0.4": {"loop": {"min_score": 0.4}},
}


def make_config(over: dict):
    from lidarnav.slam.slam2d import SlamConfig

    over = dict(over)
    icp = over.pop("icp", None)
    loop = over.pop("loop", None)
    cfg = SlamConfig(**over)
    if icp:
        cfg = cfg.replace(icp=cfg.icp.replace(**icp))
    if loop:
        cfg = cfg.replace(loop=cfg.loop.replace(**loop))
    return cfg


def run_one(data: Path, name: str, over: dict) -> dict:
    from lidarnav.io.laserlog import read_laser_log
    from lidarnav.slam.relations import evaluate_relations, read_relations
    from lidarnav.slam.slam2d import run_slam

    log_file, rel_file = LOGS[name]
    log = read_laser_log(data / log_file)
    rels = read_relations(data / rel_file, log.times)
    t0 = time.perf_counter()
    res = run_slam(log, make_config(over))
    dt = time.perf_counter() - t0
    ev = evaluate_relations(res.poses, rels)
    return {
        "trans_mean_m": ev["trans_mean_m"], "trans_std_m": ev["trans_std_m"],
        "rot_mean_deg": ev["rot_mean_deg"], "rot_std_deg": ev["rot_std_deg"],
        "short": [ev["short_gap"]["trans_mean_m"], ev["short_gap"]["rot_mean_deg"]],
        "long": [ev["long_gap"]["trans_mean_m"], ev["long_gap"]["rot_mean_deg"]],
        "loops": len(res.loops), "refused": res.diagnosis.get("closures_refused", {}),
        "warnings": res.diagnosis.get("warnings", []),
        "process_s": dt, "cpu_s": res.timing.get("cpu_s"), "log_duration_s": log.duration,
    }


def score(results: dict, cfg: str, logs) -> float:
    return sum(math.log(results[cfg][n]["trans_mean_m"]) + math.log(results[cfg][n]["rot_mean_deg"])
               for n in logs) / len(logs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=Path("../shared/data/radish"))
    ap.add_argument("--out", type=Path, default=Path("out/slam2d_loo.json"))
    ap.add_argument("--configs", default=",".join(GRID), help="comma-separated names of GRID")
    ap.add_argument("--logs", default=",".join(LOGS))
    a = ap.parse_args()
    names = [n for n in a.configs.split(",") if n]
    logs = [n for n in a.logs.split(",") if n]
    results: dict = json.loads(a.out.read_text()) if a.out.is_file() else {}
    a.out.parent.mkdir(parents=True, exist_ok=True)
    for cfg in names:
        for n in logs:
            if n in results.get(cfg, {}):
                continue
            r = run_one(a.data, n, GRID[cfg])
            results.setdefault(cfg, {})[n] = r
            a.out.write_text(json.dumps(results, indent=1))
            print(f"{cfg:16s} {n:10s} {r['trans_mean_m']:.4f} m {r['rot_mean_deg']:.3f} deg loops {r['loops']} "
                  f"({r['process_s']:.0f} s)", flush=True)
    done = [c for c in names if all(n in results.get(c, {}) for n in logs)]
    if not done:
        return
    best = min(done, key=lambda c: score(results, c, logs))
    print(f"\nall {len(logs)} logs: best {best} (score {score(results, best, logs):.3f})")
    print("leave-one-out (tuned on the other logs -> held-out result):")
    for held in logs:
        rest = [n for n in logs if n != held]
        pick = min(done, key=lambda c: score(results, c, rest))
        r = results[pick][held]
        print(f"  {held:10s} picked {pick:16s}: {r['trans_mean_m']:.4f} m / {r['rot_mean_deg']:.3f} deg "
              f"(short {r['short'][0]:.4f} / {r['short'][1]:.3f}, long {r['long'][0]:.4f} / {r['long'][1]:.3f})")


if __name__ == "__main__":
    main()
