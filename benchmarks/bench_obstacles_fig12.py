"""Paper 004 Fig. 12 (issue 22): floor-level obstacles, the 3D pipeline against a 2D LiDAR, static and with moving
people and forklifts — side by side on the same episodes. One command::

    nice -n 15 python benchmarks/bench_obstacles_fig12.py --seed 2000 --episodes 100 --dynamic-episodes 60 \
        --out out/p22 [--workers 1] [--safety]

Each set is ``lidarnav eval obstacles`` (:mod:`lidarnav.eval.obstacles`) with its records in
``OUT/obst_s<seed>_<sensor>_<static|dynamic>[_safety].jsonl`` (resumable: a rerun only drives the missing episodes;
``--report`` only reads what is there). Rates are over the episodes each set has; the pairing table counts the
episodes both sensors have. Prints a table, then one JSON object as the last line.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def read(path: Path) -> list[dict]:
    if not path.is_file():
        return []
    lines = [json.loads(x) for x in path.read_text().splitlines() if x.strip()]
    return [r for r in lines if "outcome" in r]


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    if n == 0:
        return (float("nan"), float("nan"))
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * ((p * (1 - p) / n + z * z / (4 * n * n)) ** 0.5) / d
    return (round(max(0.0, c - h), 3), round(min(1.0, c + h), 3))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=2000)
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--dynamic-episodes", type=int, default=60)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", type=Path, default=Path("out/p22"))
    ap.add_argument("--safety", action="store_true", help="the 3D sets with the collision monitor")
    ap.add_argument("--report", action="store_true", help="only read the record files")
    a = ap.parse_args(argv)
    from lidarnav.eval.obstacles import evaluate

    sets = {}
    for sensor in ("3d", "2d"):
        for dyn in (False, True):
            safety = a.safety and sensor == "3d"
            name = f"obst_s{a.seed}_{sensor}_{'dynamic' if dyn else 'static'}{'_safety' if safety else ''}.jsonl"
            path = a.out / name
            if not a.report:
                n = a.dynamic_episodes if dyn else a.episodes
                evaluate(sensor, n, a.seed, dyn, a.workers, path, progress=True, safety=safety)
            sets[(sensor, dyn)] = read(path)
    out = {"seed": a.seed, "sets": []}
    print("| set | sensor | episodes | success | (95 % Wilson) | collision | timeout | collided with |")
    print("|---|---|---:|---:|---|---:|---:|---|")
    for (sensor, dyn), recs in sets.items():
        n = len(recs)
        c = Counter(r["outcome"] for r in recs)
        hits = Counter(_kind(r["hit"]) for r in recs if r["hit"])
        ci = wilson(c["success"], n)
        row = {
            "sensor": sensor,
            "dynamic": dyn,
            "episodes": n,
            "success": c["success"],
            "collision": c["collision"],
            "timeout": c["timeout"],
            "success_ci95": ci,
            "hits": dict(hits),
        }
        out["sets"].append(row)
        rate = f"{c['success'] / n:.1%}" if n else "-"
        print(
            f"| {'dynamic' if dyn else 'static'} | {sensor} | {n} | {c['success']} ({rate}) | {ci[0]}–{ci[1]} | "
            f"{c['collision']} | {c['timeout']} | {dict(hits)} |"
        )
    for dyn in (False, True):
        s3 = {r["world_seed"]: r for r in sets[("3d", dyn)]}
        s2 = {r["world_seed"]: r for r in sets[("2d", dyn)]}
        both = sorted(set(s3) & set(s2))
        tab = Counter((s3[k]["outcome"], s2[k]["outcome"]) for k in both)
        print(f"paired {'dynamic' if dyn else 'static'} ({len(both)} episodes, 3d outcome / 2d outcome): {dict(tab)}")
        out[f"paired_{'dynamic' if dyn else 'static'}"] = {f"{k[0]}/{k[1]}": v for k, v in tab.items()}
    print(json.dumps(out))
    return 0


def _kind(hit: str) -> str:
    """'low1_fork0' → 'fork', 'person2' → 'person', 'pallet_3' (the warehouse's own) → 'pallet (warehouse)'."""
    if hit.startswith("low"):
        part = hit.split("_", 1)[1] if "_" in hit else hit
        return part.rstrip("0123456789")
    base = hit.rstrip("0123456789").rstrip("_")
    return f"{base} (warehouse)" if base in ("pallet", "crate", "shelf", "wall", "clutter") else base


if __name__ == "__main__":
    raise SystemExit(main())
