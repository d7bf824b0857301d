"""Perception benchmark: our filters against Open3D on a real KITTI frame (same run, ratios printed),
ground segmentation and range-image projection times, the paper-000 and paper-004 pipelines on a
simulated VLP-16 sweep on 1 and 2 numba threads (total and per stage), statistical outlier removal on the
sweep against Open3D, and scaling with point count (10k, 100k, 1M; resampled KITTI points and simulated sweeps).

Run: ``lidarnav bench perception [--json]`` or ``python benchmarks/bench_perception.py``. Times are medians of
``repeats`` runs after one warm-up, wall clock (``time.perf_counter``). The machine's load average at the start
and end of the run is recorded: on a shared machine the ratios to Open3D (measured in the same run, interleaved)
mean more than the absolute times.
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

PAPER004_SOR = {"mean_k": 20, "std_ratio": 2.0}  # the preset's statistical_outlier parameters (paper 004 §3)


def median_ms(fn, repeats: int = 7, clock=time.perf_counter) -> float:
    """Median ms of ``repeats`` timed calls of ``fn`` after one warm-up call, on ``clock`` (wall by default;
    ``time.thread_time`` for this thread's CPU). The benchmarks' one timing rule."""
    fn()
    ts = []
    for _ in range(repeats):
        t = clock()
        fn()
        ts.append(clock() - t)
    return float(np.median(ts) * 1e3)


def kitti_frame(i: int = 1) -> PointCloud:
    from lidarnav.io.pointcloud_io import read_cloud

    p = data_path("kitti_odometry_seq00_frames", "velodyne", f"{i:06d}.bin")
    if not p.exists():
        raise LidarnavError(f"KITTI frame not found at {p}; set LIDARNAV_DATA")
    return read_cloud(p)


def simulated_sweep(seed: int = 0, n_rings: int | None = None, n_azimuth: int | None = None) -> PointCloud:
    """A simulated sweep from the start of a generated warehouse: a VLP-16 (16 x 1800) by default, else
    ``n_rings`` evenly spaced over -15..+15 degrees and ``n_azimuth`` columns."""
    from lidarnav.robot import RobotState
    from lidarnav.sensors import Lidar3D, packed_for
    from lidarnav.world.generators import generate

    kw = {}
    if n_rings is not None:
        kw["elevations_deg"] = [float(e) for e in np.linspace(-15.0, 15.0, n_rings)]
    if n_azimuth is not None:
        kw["n_azimuth"] = int(n_azimuth)
    scene = generate("warehouse", seed)
    x, y = scene.start.center
    return Lidar3D(seed=seed, **kw).read(packed_for(scene), 0, RobotState(x, y, scene.start_yaw or 0.0)).cloud


def _o3d():
    try:
        import open3d as o3d

        return o3d
    except Exception:  # ImportError, or a missing system library
        return None


def _o3d_cloud(o3d, cloud: PointCloud):
    return o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cloud.xyz.astype(np.float64)))


def _knn_method(cloud: PointCloud, k: int) -> str:
    """Which neighbour search ``statistical_outlier`` takes for this cloud ("grid" or "tree")."""
    from lidarnav.perception import filters as F

    xyz = np.ascontiguousarray(cloud.xyz, np.float64)
    if len(xyz) < F._SPH_MIN_POINTS:
        return "tree"
    return "grid" if F._sph_knn_means(xyz, k) is not None else "tree"


def _pipeline_times(pipe, cloud: PointCloud, repeats: int) -> tuple[float, float, list[dict]]:
    """Median total wall ms, median CPU ms of the calling thread (all of the work when numba runs one thread:
    a load-independent figure on a shared machine) and per-stage median wall ms (with point counts) of a
    pipeline over ``repeats`` runs."""
    pipe(cloud)
    totals, cpu, per = [], [], []
    for _ in range(repeats):
        c = time.thread_time()
        t = time.perf_counter()
        pipe(cloud)
        totals.append(time.perf_counter() - t)
        cpu.append(time.thread_time() - c)
        per.append([r.ms for r in pipe.last_report])
    med = np.median(np.asarray(per), axis=0)
    stages = [
        {"name": r.name, "points_in": r.points_in, "points": r.points_out, "ms": round(float(m), 3)}
        for r, m in zip(pipe.last_report, med, strict=True)
    ]
    return round(float(np.median(totals) * 1e3), 3), round(float(np.median(cpu) * 1e3), 3), stages


def run_all(repeats: int = 7, scaling: bool = True, threads: tuple[int, ...] = (1, 2)) -> dict:
    import numba

    from lidarnav.perception.base import build_stage
    from lidarnav.perception.pipeline import Pipeline
    from lidarnav.perception.projection import range_image

    threads = tuple(t for t in threads if t <= numba.config.NUMBA_NUM_THREADS) or (1,)
    top = max(threads)
    numba.set_num_threads(top)
    res: dict = {
        "command": "lidarnav bench perception",
        "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "machine": f"{platform.machine()} {os.cpu_count()} cpus, {platform.python_version()}",
        "load_avg_start": round(os.getloadavg()[0], 2),
        "numba_threads": top,
        "numba_threads_compared": list(threads),
        "repeats": repeats,
    }
    cloud = kitti_frame(1)
    res["kitti_points"] = len(cloud)
    o3d = _o3d()
    pc = None
    if o3d is not None:
        pc = _o3d_cloud(o3d, cloud)
        res["open3d_version"] = o3d.__version__
    k, ratio = PAPER004_SOR["mean_k"], PAPER004_SOR["std_ratio"]
    ops = {
        "voxel_grid_0.2": (build_stage("voxel_grid", leaf=0.2), lambda: pc.voxel_down_sample(0.2)),
        "statistical_outlier_k20": (
            build_stage("statistical_outlier", **PAPER004_SOR),
            lambda: pc.remove_statistical_outlier(k, ratio),
        ),
        "radius_outlier_0.5_5": (
            build_stage("radius_outlier", radius=0.5, min_neighbors=5),
            lambda: pc.remove_radius_outlier(5, 0.5),
        ),
    }
    table = {}
    for name, (stage, peer) in ops.items():
        ours = median_ms(lambda s=stage: s(cloud), repeats)
        theirs = median_ms(peer, repeats) if pc is not None else None
        table[name] = {
            "ours_ms": round(ours, 3),
            "open3d_ms": None if theirs is None else round(theirs, 3),
            "ratio_open3d_over_ours": None if theirs is None else round(theirs / ours, 2),
        }
    table["statistical_outlier_k20"]["knn"] = _knn_method(cloud, k)
    ground = build_stage("ground_linefit", sensor_height=1.73)
    table["ground_linefit"] = {"ours_ms": round(median_ms(lambda: ground(cloud), repeats), 3)}
    table["range_image_64x2048"] = {
        "ours_ms": round(median_ms(lambda: range_image(cloud, n_rings=64, n_azimuth=2048), repeats), 3)
    }
    res["kitti"] = table

    sweep = simulated_sweep()
    res["sweep_points"] = len(sweep)
    sor = build_stage("statistical_outlier", **PAPER004_SOR)
    sweep_sor = {"knn": _knn_method(sweep, k)}
    for t in threads:
        numba.set_num_threads(t)
        for name in ("paper000", "paper004"):
            total, cpu, stages = _pipeline_times(Pipeline.preset(name), sweep, repeats)
            res[f"{name}_pipeline_ms_{t}t"] = total
            if t == 1:
                res[f"{name}_pipeline_cpu_ms_1t"] = cpu
            res[f"{name}_stages_{t}t"] = stages
        sweep_sor[f"ours_ms_{t}t"] = round(median_ms(lambda: sor(sweep), repeats), 3)
    numba.set_num_threads(top)
    # the headline numbers: on the most threads compared
    res["paper000_pipeline_ms"] = res[f"paper000_pipeline_ms_{top}t"]
    res["paper004_pipeline_ms"] = res[f"paper004_pipeline_ms_{top}t"]
    if o3d is not None:
        ps = _o3d_cloud(o3d, sweep)
        theirs = median_ms(lambda: ps.remove_statistical_outlier(k, ratio), repeats)
        sweep_sor["open3d_ms"] = round(theirs, 3)
        sweep_sor["ratio_open3d_over_ours"] = round(theirs / sweep_sor[f"ours_ms_{top}t"], 2)
        ours_idx = np.flatnonzero(_keep_mask(sor, sweep))
        _, ref = ps.remove_statistical_outlier(k, ratio)
        sweep_sor["same_inliers_as_open3d"] = bool(np.array_equal(ours_idx, np.sort(np.asarray(ref))))
    res["sweep_statistical_outlier_k20"] = sweep_sor

    if scaling:
        res["scaling"] = _scaling(cloud, o3d, ground, k, ratio)
        res["scaling_sweeps"] = _scaling_sweeps(o3d, k, ratio)
    res["load_avg_end"] = round(os.getloadavg()[0], 2)
    return res


def _keep_mask(stage, cloud: PointCloud) -> np.ndarray:
    c = PointCloud(cloud.xyz, {"_row": np.arange(len(cloud))})
    keep = np.zeros(len(cloud), bool)
    keep[stage(c).fields["_row"]] = True
    return keep


def _scaling(cloud: PointCloud, o3d, ground, k: int, ratio: float) -> list[dict]:
    """Resampled KITTI points with 2 cm noise (an unorganised cloud around the sensor)."""
    from lidarnav.perception.base import build_stage

    rng = np.random.default_rng(0)
    rows = []
    for n in (10_000, 100_000, 1_000_000):
        idx = rng.integers(len(cloud), size=n)
        xyz = cloud.xyz[idx] + rng.normal(0, 0.02, (n, 3)).astype(np.float32)
        c = PointCloud(xyz, {"intensity": cloud.fields["intensity"][idx]})
        row: dict = {"points": n}
        for key, stage in (
            ("voxel_grid_ms", build_stage("voxel_grid", leaf=0.2)),
            ("statistical_outlier_ms", build_stage("statistical_outlier", mean_k=k, std_ratio=ratio)),
            ("ground_linefit_ms", ground),
        ):
            row[key] = round(median_ms(lambda s=stage, c=c: s(c), 3), 3)
        row["statistical_outlier_knn"] = _knn_method(c, k)
        if o3d is not None:
            p3 = _o3d_cloud(o3d, c)
            row["open3d_voxel_ms"] = round(median_ms(lambda p=p3: p.voxel_down_sample(0.2), 3), 3)
            row["open3d_statistical_ms"] = round(median_ms(lambda p=p3: p.remove_statistical_outlier(k, ratio), 3), 3)
        rows.append(row)
    return rows


def _scaling_sweeps(o3d, k: int, ratio: float) -> list[dict]:
    """Simulated sweeps of about 10k (16 x 625), 100k (64 x 1563) and 1M (128 x 7813) points."""
    from lidarnav.perception.base import build_stage
    from lidarnav.perception.pipeline import Pipeline

    rows = []
    for rings, naz in ((16, 625), (64, 1563), (128, 7813)):
        c = simulated_sweep(0, rings, naz)
        row: dict = {"points": len(c), "rings": rings, "azimuths": naz}
        sor = build_stage("statistical_outlier", mean_k=k, std_ratio=ratio)
        row["statistical_outlier_ms"] = round(median_ms(lambda s=sor, c=c: s(c), 3), 3)
        row["statistical_outlier_knn"] = _knn_method(c, k)
        row["paper004_pipeline_ms"] = round(median_ms(lambda p=Pipeline.preset("paper004"), c=c: p(c), 3), 3)
        if o3d is not None:
            p3 = _o3d_cloud(o3d, c)
            row["open3d_statistical_ms"] = round(median_ms(lambda p=p3: p.remove_statistical_outlier(k, ratio), 3), 3)
        rows.append(row)
    return rows


def table(res: dict) -> str:
    out = [
        f"KITTI frame {res['kitti_points']:,} points; Open3D {res.get('open3d_version', 'absent')}; "
        f"numba threads {res['numba_threads']}; load average {res['load_avg_start']} -> {res['load_avg_end']}",
        f"{'operation':<26} {'ours ms':>9} {'Open3D ms':>10} {'O3D/ours':>9}",
    ]
    for k, v in res["kitti"].items():
        o = v.get("open3d_ms")
        r = v.get("ratio_open3d_over_ours")
        out.append(f"{k:<26} {v['ours_ms']:>9} {('-' if o is None else o):>10} {('-' if r is None else r):>9}")
    out.append(f"simulated VLP-16 sweep ({res['sweep_points']:,} points):")
    if "paper004_pipeline_cpu_ms_1t" in res:
        out.append(
            f"  1 thread, CPU time: paper000 {res['paper000_pipeline_cpu_ms_1t']} ms, "
            f"paper004 {res['paper004_pipeline_cpu_ms_1t']} ms"
        )
    for t in res["numba_threads_compared"]:
        out.append(
            f"  {t} thread(s), wall: paper000 {res[f'paper000_pipeline_ms_{t}t']} ms, "
            f"paper004 {res[f'paper004_pipeline_ms_{t}t']} ms ("
            + ", ".join(f"{s['name']} {s['ms']}" for s in res[f"paper004_stages_{t}t"])
            + ")"
        )
    out.append("  statistical outlier removal on the sweep: " + json.dumps(res["sweep_statistical_outlier_k20"]))
    for row in res.get("scaling", []) + res.get("scaling_sweeps", []):
        out.append("  " + ", ".join(f"{k}={v}" for k, v in row.items()))
    return "\n".join(out)


def main(json_only: bool = False, repeats: int = 7, scaling: bool = True) -> dict:
    res = run_all(repeats, scaling)
    if not json_only:
        print(table(res))
    print(json.dumps(res))
    return res
