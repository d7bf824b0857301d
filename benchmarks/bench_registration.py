"""3D registration benchmark (one command): ``python benchmarks/bench_registration.py [--frames N] [--json PATH]``.

On ``kitti_odometry_seq00_frames`` (KITTI 00, frames 1..10, ground truth converted with calib ``Tr``), in one
run: our sweep-to-local-map odometry with point-to-point, point-to-plane and GICP ICP and the feature-based
(edge-to-line / planar-to-plane) variant, KISS-ICP (its ``KissICP`` odometry with its default config, raw frames,
no time stamps, as its KITTI loader gives them minus its scan correction) and small_gicp (GICP frame-to-frame
and VGICP frame-to-model, as in its odometry example). For each: mean / max relative pose error per consecutive
frame pair against the ground truth (translation m, rotation deg), the same against KISS-ICP's trajectory
(agreement with a peer), and milliseconds per frame (numba warmed up first; single-threaded peers).
Then the small_gicp scan pair: our GICP and point-to-plane, and small_gicp's GICP, against its reference.
Prints a table, then one JSON object as the last line.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from lidarnav.data import data_path  # noqa: E402
from lidarnav.fileio import atomic_write_text  # noqa: E402
from lidarnav.io.kitti import KittiSequence  # noqa: E402
from lidarnav.io.pointcloud_io import read_cloud  # noqa: E402
from lidarnav.slam.icp3d import RegistrationConfig, register, rotation_angle  # noqa: E402
from lidarnav.slam.odometry3d import OdometryConfig, SweepOdometry, relative_pose_errors  # noqa: E402


def _ours(clouds, cfg: OdometryConfig):
    odo = SweepOdometry(cfg)
    t0 = time.perf_counter()
    est = odo.run(clouds)
    return est, (time.perf_counter() - t0) / len(clouds)


def _kiss(clouds):
    from kiss_icp.config import load_config
    from kiss_icp.kiss_icp import KissICP

    cfg = load_config(None)
    cfg.registration.max_num_threads = 1
    k = KissICP(cfg)
    poses = []
    t0 = time.perf_counter()
    for c in clouds:
        k.register_frame(c, np.array([]))
        poses.append(k.last_pose.copy())
    return np.stack(poses), (time.perf_counter() - t0) / len(clouds)


def _small_gicp_f2f(clouds):
    import small_gicp

    T = np.eye(4)
    poses = [T]
    prev = None
    delta = np.eye(4)
    t0 = time.perf_counter()
    for c in clouds:
        pc, tree = small_gicp.preprocess_points(c, downsampling_resolution=0.25, num_neighbors=10)
        if prev is not None:
            r = small_gicp.align(prev[0], pc, prev[1], init_T_target_source=delta, registration_type="GICP",
                                 max_correspondence_distance=1.0)
            delta = r.T_target_source
            T = T @ delta
            poses.append(T)
        prev = (pc, tree)
    return np.stack(poses), (time.perf_counter() - t0) / len(clouds)


def _small_gicp_vgicp(clouds):
    import small_gicp

    vmap = small_gicp.GaussianVoxelMap(1.0)
    vmap.set_lru(horizon=100, clear_cycle=10)
    T = np.eye(4)
    poses = []
    last = np.eye(4)
    t0 = time.perf_counter()
    for i, c in enumerate(clouds):
        pc, _ = small_gicp.preprocess_points(c, downsampling_resolution=0.25, num_neighbors=10)
        if i:
            guess = T @ (np.linalg.inv(last) @ T) if i > 1 else T
            r = small_gicp.align(vmap, pc, guess, max_correspondence_distance=1.0)
            last, T = T, r.T_target_source
        poses.append(T)
        vmap.insert(pc, T)
    return np.stack(poses), (time.perf_counter() - t0) / len(clouds)


def _stats(est, gt, ref):
    tr, rot = relative_pose_errors(est, gt)
    kt, kr = relative_pose_errors(est, ref)
    return {
        "rpe_trans_mean_m": float(tr.mean()), "rpe_trans_max_m": float(tr.max()),
        "rpe_rot_mean_deg": float(rot.mean()), "rpe_rot_max_deg": float(rot.max()),
        "vs_kiss_trans_mean_m": float(kt.mean()), "vs_kiss_rot_mean_deg": float(kr.mean()),
    }


def scan_pair() -> dict:
    d = data_path("small_gicp_scan_pair")
    files = [d / "source.ply", d / "target.ply", d / "T_target_source.txt"]
    if not all(f.is_file() for f in files):
        return {"skipped": f"{d} not found"}
    src = read_cloud(files[0]).xyz.astype(np.float64)
    tgt = read_cloud(files[1]).xyz.astype(np.float64)
    ref = np.loadtxt(files[2])
    out = {}

    def err(T):
        E = np.linalg.inv(ref) @ T
        return float(np.linalg.norm(E[:3, 3])), math.degrees(rotation_angle(E))

    for m in ("gicp", "point_to_plane"):
        cfg = RegistrationConfig(method=m, voxel_size=0.25, k_neighbors=10, max_correspondence_distance=1.0)
        t0 = time.perf_counter()
        r = register(src, tgt, config=cfg)
        ms = 1000 * (time.perf_counter() - t0)
        et, er = err(r.T)
        out[f"ours_{m}"] = {"trans_err_m": et, "rot_err_deg": er, "ms": ms, "fitness": r.fitness,
                            "converged": r.converged}
    try:
        import small_gicp

        t0 = time.perf_counter()
        r = small_gicp.align(tgt, src, registration_type="GICP", downsampling_resolution=0.25)
        ms = 1000 * (time.perf_counter() - t0)
        et, er = err(r.T_target_source)
        out["small_gicp_gicp"] = {"trans_err_m": et, "rot_err_deg": er, "ms": ms, "converged": bool(r.converged)}
    except ImportError:
        out["small_gicp_gicp"] = {"skipped": "small_gicp not installed"}
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=10, help="number of frames to use (2..10)")
    ap.add_argument("--json", type=Path, default=None, help="also write the JSON result here")
    args = ap.parse_args(argv)
    root = data_path("kitti_odometry_seq00_frames")
    if not (root / "velodyne").is_dir():
        print(json.dumps({"skipped": f"{root} not found"}))
        return {}
    seq = KittiSequence.open(root)
    frames = seq.frames[: max(2, args.frames)]
    clouds = [seq.cloud(f) for f in frames]
    raw = [c.xyz.astype(np.float64) for c in clouds]
    gt = seq.gt_velodyne(frames)

    base = OdometryConfig()
    ours = {
        "ours_point_to_point": replace(base, registration=replace(base.registration, method="point_to_point")),
        "ours_point_to_plane": base,
        "ours_gicp": replace(base, registration=replace(base.registration, method="gicp")),
        "ours_features": replace(base, mode="features"),
    }
    for cfg in ours.values():  # warm-up: numba compilation and caches out of the timings
        SweepOdometry(cfg).run(clouds[:2])

    runs = {}
    for name, cfg in ours.items():
        runs[name] = _ours(clouds, cfg)
    peers = {"kiss_icp": _kiss, "small_gicp_gicp_f2f": _small_gicp_f2f, "small_gicp_vgicp_model": _small_gicp_vgicp}
    for name, fn in peers.items():
        try:
            runs[name] = fn(raw)
        except ImportError as e:
            print(f"{name}: skipped ({e})", file=sys.stderr)
    ref = runs["kiss_icp"][0] if "kiss_icp" in runs else gt
    results = {}
    for name, (est, sec) in runs.items():
        results[name] = {**_stats(est, gt, ref), "ms_per_frame": 1000 * sec}

    hdr = (f"{'method':24s} {'RPE t mean':>10s} {'t max':>7s} {'R mean':>7s} {'R max':>7s}   "
           f"{'vs KISS t':>9s} {'vs KISS R':>9s} {'ms/frame':>9s}")
    print(f"KITTI 00 frames {frames[0]}..{frames[-1]}: relative pose error per frame pair (m, deg)")
    print(hdr)
    print("-" * len(hdr))
    for name, r in results.items():
        print(f"{name:24s} {r['rpe_trans_mean_m']:10.4f} {r['rpe_trans_max_m']:7.4f} {r['rpe_rot_mean_deg']:7.4f} "
              f"{r['rpe_rot_max_deg']:7.4f}   {r['vs_kiss_trans_mean_m']:9.4f} {r['vs_kiss_rot_mean_deg']:9.4f} "
              f"{r['ms_per_frame']:9.1f}")
    peer_names = [n for n in results if not n.startswith("ours_")]
    summary = {}
    if peer_names:
        for key in ("rpe_trans_mean_m", "rpe_rot_mean_deg"):
            best_peer = min(results[n][key] for n in peer_names)
            best_ours = min(results[n][key] for n in results if n.startswith("ours_"))
            summary[f"ratio_{key}"] = best_ours / best_peer
        summary["target_met_1p5x"] = all(v <= 1.5 for k, v in summary.items() if k.startswith("ratio_"))
        print(f"best ours / best peer: translation {summary['ratio_rpe_trans_mean_m']:.2f}, "
              f"rotation {summary['ratio_rpe_rot_mean_deg']:.2f} (target <= 1.5)")
    pair = scan_pair()
    print("small_gicp scan pair vs its reference T_target_source:")
    for name, r in pair.items():
        if isinstance(r, dict) and "trans_err_m" in r:
            print(f"  {name:22s} {r['trans_err_m']:.4f} m  {r['rot_err_deg']:.3f} deg  {r['ms']:.0f} ms")
        else:
            print(f"  {name:22s} {r}")
    out = {"benchmark": "registration", "frames": list(frames), "kitti": results, "summary": summary,
           "scan_pair": pair}
    if args.json is not None:
        atomic_write_text(args.json, json.dumps(out, indent=2))
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
