"""The costmap's distance transform: lidarnav's numba EDT (lidarnav/world/edt.py) against scipy's, same grids.

    python benchmarks/bench_edt.py [--repeats 9] [--json]

Grids: the obstacle masks of generated worlds at the costmap resolution (0.05 m) — a street (the 3D-mapping
missions), an office, a warehouse — rasterised from the true scene. Median wall ms of ``--repeats`` calls each
(after one warm call), thread-CPU ms too (the machine is shared), the ratio, and whether the values are identical.
Prints a table, then one JSON object.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from scipy import ndimage  # noqa: E402

from lidarnav.world.edt import distance_to  # noqa: E402
from lidarnav.world.generators import generate  # noqa: E402
from lidarnav.world.grid import rasterize  # noqa: E402


def _times(fn, repeats: int) -> tuple[float, float]:
    fn()
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.thread_time()
        fn()
        wall.append(1e3 * (time.perf_counter() - t0))
        cpu.append(1e3 * (time.thread_time() - c0))
    return float(np.median(wall)), float(np.median(cpu))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--json", action="store_true", help="print only the JSON line")
    args = ap.parse_args()
    rows = []
    for kind, seed in (("street", 1001000000), ("office", 1000000001), ("warehouse", 1000000002)):
        scene = generate(kind, seed)
        mask = rasterize(scene, 0.05, (scene.ground_z + 0.02, scene.ground_z + 0.5)).data
        ours = distance_to(mask, 0.05)
        peer = ndimage.distance_transform_edt(~mask) * 0.05
        w_ours, c_ours = _times(lambda m=mask: distance_to(m, 0.05), args.repeats)
        w_peer, c_peer = _times(lambda m=mask: ndimage.distance_transform_edt(~m) * 0.05, args.repeats)
        rows.append({"world": kind, "cells": int(mask.size), "shape": list(mask.shape),
                     "identical": bool(np.array_equal(ours, peer)), "lidarnav_ms": round(w_ours, 2),
                     "scipy_ms": round(w_peer, 2), "lidarnav_cpu_ms": round(c_ours, 2),
                     "scipy_cpu_ms": round(c_peer, 2), "speedup": round(w_peer / max(w_ours, 1e-9), 2)})
    if not args.json:
        print("| world | grid | identical | lidarnav ms | scipy ms | speed-up |\n|---|---|---|---:|---:|---:|")
        for r in rows:
            print(f"| {r['world']} | {r['shape'][0]} × {r['shape'][1]} | {r['identical']} | {r['lidarnav_ms']} | "
                  f"{r['scipy_ms']} | {r['speedup']}× |")
    print(json.dumps({"machine": platform.node(), "python": platform.python_version(), "repeats": args.repeats,
                      "rows": rows}))


if __name__ == "__main__":
    main()
