"""Range-image and planar-scan projection time on a real KITTI frame (perception/projection.py).

    python benchmarks/bench_projection.py [--frame PATH] [--json]

The goal these operations were written to (≤ 5 ms thread CPU each on a 124 k-point HDL-64E frame, median of 7,
best of 3 tries) was once a unit test; a speed goal belongs here (house rule), where the machine is named with the
figure. Prints a table, then one JSON object (wall and thread-CPU ms per operation, the goal, met or not).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from lidarnav.eval.bench_perception import median_ms  # noqa: E402
from lidarnav.perception.projection import front_range_image, range_image, scan_from_cloud  # noqa: E402
from lidarnav.pointcloud import PointCloud  # noqa: E402

HDL64_FOV = (math.radians(-24.9), math.radians(2.0))
GOAL_CPU_MS = 5.0


def main() -> None:
    data = Path(os.environ.get("LIDARNAV_DATA", Path(__file__).resolve().parents[2] / "shared" / "data"))
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frame", type=Path, default=data / "kitti_odometry_seq00_frames" / "velodyne" / "000001.bin")
    ap.add_argument("--json", action="store_true", help="print only the JSON line")
    args = ap.parse_args()
    a = np.fromfile(args.frame, dtype=np.float32).reshape(-1, 4)
    cloud = PointCloud(a[:, :3], {"intensity": a[:, 3]})
    ops = {
        "range_image 64x2048": lambda: range_image(cloud, n_rings=64, n_azimuth=2048, fov=HDL64_FOV),
        "range_image 16x1800": lambda: range_image(cloud),
        "front_range_image 1x900x16": lambda: front_range_image(cloud),
        "scan_from_cloud": lambda: scan_from_cloud(cloud, (-0.5, 0.5)),
    }
    rows = []
    for name, fn in ops.items():
        cpu = min(median_ms(fn, clock=time.thread_time) for _ in range(3))
        rows.append({"op": name, "wall_ms": round(median_ms(fn), 3), "cpu_ms": round(cpu, 3),
                     "goal_met": cpu <= GOAL_CPU_MS})  # fmt: skip
    if not args.json:
        print(f"KITTI {len(cloud)} points, {platform.machine()} {os.cpu_count()} CPUs; median of 7 (CPU: best of 3)")
        for r in rows:
            print(f"  {r['op']:28s} wall {r['wall_ms']:7.2f} ms  thread CPU {r['cpu_ms']:7.2f} ms  "
                  f"{'≤' if r['goal_met'] else '>'} {GOAL_CPU_MS} ms")  # fmt: skip
    print(json.dumps({"points": len(cloud), "goal_cpu_ms": GOAL_CPU_MS, "ops": rows}))


if __name__ == "__main__":
    main()
