"""Perception benchmark: our filters against Open3D on a real KITTI frame (same run, ratios printed),
ground segmentation and range-image projection times, the paper-000 and paper-004 pipelines on a
simulated VLP-16 sweep, and scaling with point count (10k, 100k, 1M).

Run: ``lidarnav bench perception [--json]`` or ``python benchmarks/bench_perception.py``.
"""

from __future__ import annotations

import json
import os
import platform
import time
from datetime import UTC, datetime

import numpy as np

from lidarnav.data import data_path
from lidarnav.errors import LidarnavError
from lidarnav.pointcloud import PointCloud


def _median_ms(fn, repeats: int) -> float:
    fn()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts) * 1e3)


def kitti_frame(i: int = 1) -> PointCloud:
    from lidarnav.io.pointcloud_io import read_cloud

    p = data_path("kitti_odometry_seq00_frames", "velodyne", f"{i:06d}.bin")
    if not p.exists():
        raise LidarnavError(f"KITTI frame not found at {p}; set LIDARNAV_DATA")
    return read_cloud(p)


def simulated_sweep(seed: int = 0) -> PointCloud:
    from lidarnav.robot import RobotState
    from lidarnav.sensors import Lidar3D, packed_for
    from lidarnav.world.generators import generate

    scene = generate("warehouse", seed)
    x, y = scene.start.center
    return Lidar3D(seed=seed).read(packed_for(scene), 0, RobotState(x, y, scene.start_yaw or 0.0)).cloud


def _o3d():
    try:
        import open3d as o3d

        return o3d
    except Exception:  # ImportError, or a missing system library
        return None


def run_all(repeats: int = 7, scaling: bool = True) -> dict:
    import numba

    from lidarnav.perception.base import build_stage
    from lidarnav.perception.pipeline import Pipeline
    from lidarnav.perception.projection import range_image

    numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
    res: dict = {
        "command": "lidarnav bench perception",
        "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "machine": f"{platform.machine()} {os.cpu_count()} cpus, {platform.python_version()}",
        "numba_threads": numba.get_num_threads(),
    }
    cloud = kitti_frame(1)
    res["kitti_points"] = len(cloud)
    o3d = _o3d()
    pc = None
    if o3d is not None:
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cloud.xyz.astype(np.float64)))
        res["open3d_version"] = o3d.__version__
    ops = {
        "voxel_grid_0.2": (build_stage("voxel_grid", leaf=0.2), lambda: pc.voxel_down_sample(0.2)),
        "statistical_outlier_k20": (
            build_stage("statistical_outlier", mean_k=20, std_ratio=2.0),
            lambda: pc.remove_statistical_outlier(20, 2.0),
        ),
        "radius_outlier_0.5_5": (
            build_stage("radius_outlier", radius=0.5, min_neighbors=5),
            lambda: pc.remove_radius_outlier(5, 0.5),
        ),
    }
    table = {}
    for name, (stage, peer) in ops.items():
        ours = _median_ms(lambda s=stage: s(cloud), repeats)
        theirs = _median_ms(peer, repeats) if pc is not None else None
        table[name] = {
            "ours_ms": round(ours, 3),
            "open3d_ms": None if theirs is None else round(theirs, 3),
            "ratio_open3d_over_ours": None if theirs is None else round(theirs / ours, 2),
        }
    ground = build_stage("ground_linefit", sensor_height=1.73)
    table["ground_linefit"] = {"ours_ms": round(_median_ms(lambda: ground(cloud), repeats), 3)}
    table["range_image_64x2048"] = {
        "ours_ms": round(_median_ms(lambda: range_image(cloud, n_rings=64, n_azimuth=2048), repeats), 3)
    }
    res["kitti"] = table
    sweep = simulated_sweep()
    res["sweep_points"] = len(sweep)
    for name in ("paper000", "paper004"):
        pipe = Pipeline.preset(name)
        res[f"{name}_pipeline_ms"] = round(_median_ms(lambda p=pipe: p(sweep), repeats), 3)
        res[f"{name}_stages"] = [r.to_dict() for r in pipe.last_report]
    if scaling:
        rng = np.random.default_rng(0)
        rows = []
        for n in (10_000, 100_000, 1_000_000):
            idx = rng.integers(len(cloud), size=n)
            xyz = cloud.xyz[idx] + rng.normal(0, 0.02, (n, 3)).astype(np.float32)
            c = PointCloud(xyz, {"intensity": cloud.fields["intensity"][idx]})
            row = {"points": n}
            for key, stage in (
                ("voxel_grid_ms", build_stage("voxel_grid", leaf=0.2)),
                ("statistical_outlier_ms", build_stage("statistical_outlier", mean_k=20, std_ratio=2.0)),
                ("ground_linefit_ms", ground),
            ):
                row[key] = round(_median_ms(lambda s=stage, c=c: s(c), 3), 3)
            if o3d is not None:
                p3 = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz.astype(np.float64)))
                row["open3d_voxel_ms"] = round(_median_ms(lambda p=p3: p.voxel_down_sample(0.2), 3), 3)
                row["open3d_statistical_ms"] = round(
                    _median_ms(lambda p=p3: p.remove_statistical_outlier(20, 2.0), 3), 3
                )
            rows.append(row)
        res["scaling"] = rows
    return res


def table(res: dict) -> str:
    out = [
        f"KITTI frame {res['kitti_points']:,} points; Open3D {res.get('open3d_version', 'absent')}",
        f"{'operation':<26} {'ours ms':>9} {'Open3D ms':>10} {'O3D/ours':>9}",
    ]
    for k, v in res["kitti"].items():
        o = v.get("open3d_ms")
        r = v.get("ratio_open3d_over_ours")
        out.append(f"{k:<26} {v['ours_ms']:>9} {('-' if o is None else o):>10} {('-' if r is None else r):>9}")
    out.append(
        f"simulated VLP-16 sweep ({res['sweep_points']:,} points): paper000 {res['paper000_pipeline_ms']} ms, "
        f"paper004 {res['paper004_pipeline_ms']} ms"
    )
    for row in res.get("scaling", []):
        out.append("  " + ", ".join(f"{k}={v}" for k, v in row.items()))
    return "\n".join(out)


def main(json_only: bool = False, repeats: int = 7, scaling: bool = True) -> dict:
    res = run_all(repeats, scaling)
    if not json_only:
        print(table(res))
    print(json.dumps(res))
    return res
