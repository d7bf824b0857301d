"""Time budgets that used to be timed unit tests, measured here where the machine is named with the figure.

    python benchmarks/bench_budgets.py [--json] [--repeats N]

House rule: a speed goal lives in a benchmark, never in a unit test (a test that fails because another process
took the second core says nothing about the code). Each row is one operation with the budget it was written to;
the unit tests that carried these bounds now check only what the operation returns.

- ``read_carmen intel.clf.bz2``: parse the 13,631-scan Intel log (budget 20 s wall, "a few seconds").
- ``read_cloud binary PCD``: read a KITTI frame written as binary PCD (budget 100 ms wall, best of 3).
- ``generate <kind>``: one world of each generator kind (budget 1 s wall, median of seeds 21-23).
- ``DWA.act p3dx``: one DWA step on a 360-beam scan (budget 25 ms wall median; the controller goal is 5 ms).
- ``ground_linefit`` / ``ground_ransac``: ground segmentation of a KITTI frame (budget 30 ms thread CPU).

Data come from ``LIDARNAV_DATA`` (default ``../shared/data``); a row whose file is absent says so and is skipped.
Prints a table, then one JSON object as the last line.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from lidarnav.data import data_root  # noqa: E402
from lidarnav.eval.bench_perception import median_ms  # noqa: E402

KITTI_HEIGHT = 1.73


def _once(fn) -> float:
    """Wall seconds of one cold call (file reads and world generation are timed cold; warm ones by median_ms)."""
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def _row(op: str, seconds: float, budget_s: float, stat: str, clock: str = "wall") -> dict:
    return {"op": op, "ms": round(seconds * 1e3, 3), "budget_ms": round(budget_s * 1e3, 3), "stat": stat,
            "clock": clock, "met": bool(seconds <= budget_s)}  # fmt: skip


def _skipped(op: str, why: str) -> dict:
    return {"op": op, "skipped": why}


def carmen(data: Path) -> list[dict]:
    from lidarnav.io.carmen import read_carmen

    p = data / "radish" / "intel.clf.bz2"
    if not p.is_file():
        return [_skipped("read_carmen intel.clf.bz2", f"{p} not present")]
    t = _once(lambda: read_carmen(p))
    return [_row("read_carmen intel.clf.bz2", t, 20.0, "one run")]


def kitti_cloud(data: Path):
    from lidarnav.io.pointcloud_io import read_cloud

    f = data / "kitti_odometry_seq00_frames" / "velodyne" / "000001.bin"
    return read_cloud(f) if f.is_file() else None


def pcd_read(cloud) -> list[dict]:
    from lidarnav.io.pointcloud_io import read_cloud, write_cloud

    op = "read_cloud binary PCD (KITTI frame)"
    if cloud is None:
        return [_skipped(op, "KITTI frame not present")]
    with tempfile.TemporaryDirectory() as d:
        p = write_cloud(Path(d) / "frame.pcd", cloud, format="binary")
        t = min(_once(lambda: read_cloud(p)) for _ in range(3))
    return [_row(op, t, 0.1, "best of 3")]


def generators() -> list[dict]:
    from lidarnav.world.generators import GENERATORS, generate

    rows = []
    for kind in sorted(GENERATORS):
        ts = [_once(lambda k=kind, s=seed: generate(k, s)) for seed in (21, 22, 23)]
        rows.append(_row(f"generate {kind}", statistics.median(ts), 1.0, "median of seeds 21-23"))
    return rows


def dwa_step(repeats: int) -> list[dict]:
    from lidarnav.planning.base import Goal, Observation
    from lidarnav.planning.dwa import DWA
    from lidarnav.sensors.lidar import LaserScan

    d = DWA(robot="p3dx")
    rng = np.random.default_rng(0)
    angles = np.linspace(-math.pi, math.pi, 360, endpoint=False)
    scan = LaserScan(rng.uniform(0.6, 4.0, 360).astype(np.float32), angles.astype(np.float32), 0.05, 12.0)
    obs = Observation(0.0, (0.0, 0.0, 0.0), (0.8, 0.2), scan)
    goal = Goal(6.0, 1.0)
    n = max(repeats, 30)
    return [_row("DWA.act p3dx, 360 beams", median_ms(lambda: d.act(obs, goal), n) / 1e3, 0.025, f"median of {n}")]


def ground(cloud, repeats: int) -> list[dict]:
    from lidarnav.perception.ground import GroundLineFit, GroundRansac

    if cloud is None:
        return [_skipped("ground segmentation (KITTI frame)", "KITTI frame not present")]
    rows = []
    stages = {"ground_linefit": GroundLineFit(sensor_height=KITTI_HEIGHT),
              "ground_ransac": GroundRansac(sensor_height=KITTI_HEIGHT, distance_threshold=0.2)}  # fmt: skip
    for name, stage in stages.items():
        cpu = min(median_ms(lambda s=stage: s(cloud), repeats, time.thread_time) for _ in range(3)) / 1e3
        rows.append(_row(f"{name} (KITTI {len(cloud)} points)", cpu, 0.030, f"median of {repeats}, best of 3",
                         "thread CPU"))  # fmt: skip
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true", help="print only the JSON line")
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    data = data_root()
    cloud = kitti_cloud(data)
    rows = carmen(data) + pcd_read(cloud) + generators() + dwa_step(args.repeats) + ground(cloud, args.repeats)
    if not args.json:
        print(f"{platform.machine()} {os.cpu_count()} CPUs, python {platform.python_version()}")
        for r in rows:
            if "skipped" in r:
                print(f"  {r['op']:44s} skipped: {r['skipped']}")
            else:
                print(f"  {r['op']:44s} {r['ms']:9.2f} ms {r['clock']:10s} {'≤' if r['met'] else '>'} "
                      f"{r['budget_ms']:8.1f} ms  ({r['stat']})")  # fmt: skip
    print(json.dumps({"rows": rows, "all_met": all(r.get("met", True) for r in rows)}))


if __name__ == "__main__":
    main()
