"""A VLP-16 sweep cast two ways: the per-ray kernel and the column kernel (lidarnav/sensors/raycast_columns.py).

    NUMBA_NUM_THREADS=1 python benchmarks/bench_raycast_columns.py [--sweeps 20] [--json]

Generated worlds (street, office, warehouse, cluttered; one evaluation seed each), ``--sweeps`` random poses of a
moving robot (per-column origins, the sensor's motion distortion), partial-visibility draws where the world has
glass. Median wall ms per sweep of each kernel (after a warm call), the ratio, and whether every hit (range,
primitive, face) is identical. Prints a table, then one JSON object.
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

from lidarnav.robot import RobotState  # noqa: E402
from lidarnav.sensors.lidar import Lidar3D  # noqa: E402
from lidarnav.sensors.raycast import cast_fan, packed_for  # noqa: E402
from lidarnav.world.generators import generate  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sweeps", type=int, default=20)
    ap.add_argument("--json", action="store_true", help="print only the JSON line")
    args = ap.parse_args()
    lidar = Lidar3D()
    rows = []
    for kind, ws in (("street", 1001000000), ("office", 1000000001), ("warehouse", 1000000002),
                     ("cluttered", 1000000003)):
        sc = generate(kind, ws)
        pk = packed_for(sc)
        rng = np.random.default_rng(0)
        x0, y0, x1, y1 = sc.bounds
        t_ray, t_col, same = [], [], True
        for k in range(args.sweeps + 1):
            st = RobotState(rng.uniform(x0, x1), rng.uniform(y0, y1), rng.uniform(-3, 3), v=0.5, omega=0.8)
            o = lidar.origins(st)
            u = rng.random((o.shape[0], len(lidar.fan))) if pk.has_partial else None
            t0 = time.perf_counter()
            a = cast_fan(pk, 0, o, lidar.fan, u, columns=False)
            t1 = time.perf_counter()
            b = cast_fan(pk, 0, o, lidar.fan, u, columns=True)
            t2 = time.perf_counter()
            same &= all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
            if k:  # the first is the warm call
                t_ray.append(1e3 * (t1 - t0))
                t_col.append(1e3 * (t2 - t1))
        r, c = float(np.median(t_ray)), float(np.median(t_col))
        rows.append({"world": kind, "rays": int(lidar.n_rays), "identical": bool(same), "per_ray_ms": round(r, 2),
                     "columns_ms": round(c, 2), "speedup": round(r / max(c, 1e-9), 2)})
    if not args.json:
        print("| world | rays per sweep | identical | per-ray ms | columns ms | speed-up |")
        print("|---|---:|---|---:|---:|---:|")
        for x in rows:
            print(f"| {x['world']} | {x['rays']} | {x['identical']} | {x['per_ray_ms']} | {x['columns_ms']} | "
                  f"{x['speedup']}× |")
    print(json.dumps({"machine": platform.node(), "sweeps": args.sweeps, "rows": rows}))


if __name__ == "__main__":
    main()
