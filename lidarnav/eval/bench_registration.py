"""3D LiDAR odometry benchmark: ours against KISS-ICP and small_gicp on the same sequences, in one process.

``python benchmarks/bench_registration.py [--json [PATH]]`` or ``lidarnav bench registration [--json]``.

Sequences: the KITTI 00 frames in the shared data (``kitti_odometry_seq00_frames``, frames 1–10, ground truth
converted with calib ``Tr``) and simulated VLP-16 sequences (:mod:`lidarnav.eval.odometry_sim`, default four
held-out worlds of 500 sweeps; ``--tuning`` runs the six the defaults were chosen on).

Methods, every one single-threaded (KISS-ICP ``max_num_threads=1``, small_gicp ``num_threads=1``, numba
kernels serial, ``NUMBA_NUM_THREADS`` / ``OMP_NUM_THREADS`` set to 1 by the script):

* ``lidarnav``: :class:`lidarnav.slam.voxel_odometry.VoxelOdometry` with its defaults;
* ``kiss_icp``: KISS-ICP 1.3's ``KissICP`` with its default config (raw frames, no time stamps);
* ``small_gicp``: small_gicp 1.0.1 VGICP frame-to-model (its odometry example: 0.25 m downsampling, 1 m
  Gaussian voxel map with LRU horizon 100, constant-velocity guess); ``small_gicp_gicp_f2f``: its GICP
  frame to frame;
* ``lidarnav_sweep``: the older :class:`lidarnav.slam.odometry3d.SweepOdometry` (point-to-plane against a k-d
  tree of the last ten sweeps), on KITTI only unless ``--old-on-sims`` (it is 5–10× slower).

Timing: ``--repeats`` rounds; in each, every sequence is run by every method in an order that rotates from
round to round; the registration loop is timed (everything from the raw float64 sweep to the pose; each
method's own downsampling included). Reported: median over rounds of ms per frame, and per sequence the
median of the paired ratio ours / KISS-ICP. Accuracy (the methods are deterministic; the script checks):
per-pair relative pose error (RPE, m and deg), KITTI-devkit segment drift (% and deg per 100 m, segment lengths
10–50 m on the ~50 m simulated runs; the 10 KITTI frames are too short for any), ATE after rigid alignment.

The last line printed is one JSON object: per method (``lidarnav``, ``kiss_icp``, ``small_gicp``, …)
``ms_per_frame`` and ``rpe_trans`` over all sequences (frame-weighted), then per sequence and the ratios.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from lidarnav.errors import ConfigError

HELD_OUT = ("gas_station-7", "hall-8", "office-9", "warehouse-10")
TUNING = ("warehouse-1", "office-2", "hall-3", "corridor-4", "maze-5", "narrow_road-6")
SIM_LENGTHS = (10.0, 20.0, 30.0, 40.0, 50.0)
PEERS = ("kiss_icp", "small_gicp", "small_gicp_gicp_f2f")


# ---------------------------------------------------------------------------------------------------------
# methods: list of (N, 3) float64 sweeps -> (n, 4, 4) poses
# ---------------------------------------------------------------------------------------------------------
def run_lidarnav(clouds, **kw):
    from lidarnav.slam.voxel_odometry import VoxelOdometry, VoxelOdometryConfig

    return VoxelOdometry(VoxelOdometryConfig(**kw)).run(clouds)


def run_lidarnav_sweep(clouds):
    from lidarnav.slam.odometry3d import OdometryConfig, SweepOdometry

    return SweepOdometry(OdometryConfig()).run(clouds)


def run_kiss(clouds):
    from kiss_icp.config import load_config
    from kiss_icp.kiss_icp import KissICP

    cfg = load_config(None)
    cfg.registration.max_num_threads = 1
    k = KissICP(cfg)
    empty = np.array([])
    poses = []
    for c in clouds:
        k.register_frame(c, empty)
        poses.append(k.last_pose.copy())
    return np.stack(poses)


def run_small_gicp_vgicp(clouds):
    import small_gicp

    vmap = small_gicp.GaussianVoxelMap(1.0)
    vmap.set_lru(horizon=100, clear_cycle=10)
    T = np.eye(4)
    last = np.eye(4)
    poses = []
    for i, c in enumerate(clouds):
        pc, _ = small_gicp.preprocess_points(c, downsampling_resolution=0.25, num_neighbors=10, num_threads=1)
        if i:
            guess = T @ (np.linalg.inv(last) @ T) if i > 1 else T
            r = small_gicp.align(vmap, pc, guess, max_correspondence_distance=1.0, num_threads=1)
            last, T = T, r.T_target_source
        poses.append(T)
        vmap.insert(pc, T)
    return np.stack(poses)


def run_small_gicp_f2f(clouds):
    import small_gicp

    T = np.eye(4)
    poses = [T]
    prev = None
    delta = np.eye(4)
    for c in clouds:
        pc, tree = small_gicp.preprocess_points(c, downsampling_resolution=0.25, num_neighbors=10, num_threads=1)
        if prev is not None:
            r = small_gicp.align(
                prev[0],
                pc,
                prev[1],
                init_T_target_source=delta,
                registration_type="GICP",
                max_correspondence_distance=1.0,
                num_threads=1,
            )
            delta = r.T_target_source
            T = T @ delta
            poses.append(T)
        prev = (pc, tree)
    return np.stack(poses)


METHODS = {
    "lidarnav": run_lidarnav,
    "kiss_icp": run_kiss,
    "small_gicp": run_small_gicp_vgicp,
    "small_gicp_gicp_f2f": run_small_gicp_f2f,
    "lidarnav_sweep": run_lidarnav_sweep,
}


def available(names) -> list[str]:
    out = []
    for n in names:
        mod = {"kiss_icp": "kiss_icp", "small_gicp": "small_gicp", "small_gicp_gicp_f2f": "small_gicp"}.get(n)
        if mod is not None:
            try:
                __import__(mod)
            except ImportError:
                print(f"{n}: skipped ({mod} not installed)", file=sys.stderr)
                continue
        out.append(n)
    return out


# ---------------------------------------------------------------------------------------------------------
# sequences
# ---------------------------------------------------------------------------------------------------------
def load_sequences(sims, n_sweeps: int, frames: int, cache_dir) -> dict[str, tuple[list[np.ndarray], np.ndarray]]:
    """{name: (float64 sweeps, ground truth (n, 4, 4))}: the KITTI frames (if present) and the simulations."""
    from lidarnav.data import data_path
    from lidarnav.eval.odometry_sim import SimSequenceConfig, load_or_simulate

    seqs: dict[str, tuple[list[np.ndarray], np.ndarray]] = {}
    root = data_path("kitti_odometry_seq00_frames")
    if frames > 0 and (root / "velodyne").is_dir():
        from lidarnav.io.kitti import KittiSequence

        ks = KittiSequence.open(root)
        fr = ks.frames[: max(2, frames)]
        seqs[f"kitti00-{fr[0]}-{fr[-1]}"] = ([ks.cloud(f).xyz.astype(np.float64) for f in fr], ks.gt_velodyne(fr))
    elif frames > 0:
        print(f"KITTI frames: skipped ({root} not found)", file=sys.stderr)
    for name in sims:
        kind, _, seed = name.rpartition("-")
        if not kind or not seed.isdigit():
            raise ConfigError(f"bench registration: a simulated sequence is KIND-SEED (e.g. office-9), got {name!r}")
        seq = load_or_simulate(SimSequenceConfig(kind=kind, seed=int(seed), n_sweeps=n_sweeps), cache_dir)
        seqs[name] = ([c.astype(np.float64) for c in seq.clouds], seq.gt)
    return seqs


# ---------------------------------------------------------------------------------------------------------
# the run
# ---------------------------------------------------------------------------------------------------------
def _finite(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_finite(v) for v in x]
    return x


def run_benchmark(seqs, methods, repeats: int = 3, old_on_sims: bool = False, log=print) -> dict:
    from lidarnav.eval.odometry_metrics import trajectory_report

    def runs_on(m, name):
        return m != "lidarnav_sweep" or old_on_sims or name.startswith("kitti")

    for name, (clouds, _) in seqs.items():  # warm-up: numba compilation and caches out of the timings
        run_lidarnav(clouds[:3])
        if "lidarnav_sweep" in methods and runs_on("lidarnav_sweep", name):
            run_lidarnav_sweep(clouds[:2])
    secs = {m: {s: [] for s in seqs} for m in methods}
    poses: dict[str, dict[str, np.ndarray]] = {m: {} for m in methods}
    nondet: dict[str, float] = {}
    for r in range(repeats):
        order = list(methods[r % len(methods) :]) + list(methods[: r % len(methods)])
        for name, (clouds, _) in seqs.items():
            for m in order:
                if not runs_on(m, name):
                    continue
                t0 = time.perf_counter()
                P = METHODS[m](clouds)
                secs[m][name].append((time.perf_counter() - t0) / len(clouds))
                if name in poses[m]:
                    nondet[m] = max(nondet.get(m, 0.0), float(np.abs(P - poses[m][name]).max()))
                else:
                    poses[m][name] = P
        log(f"round {r + 1}/{repeats} done")
    per_seq: dict[str, dict] = {}
    for name, (clouds, gt) in seqs.items():
        lengths = SIM_LENGTHS if not name.startswith("kitti") else (100.0,)
        row = {}
        for m in methods:
            if name not in poses[m]:
                continue
            rep = trajectory_report(gt, poses[m][name], lengths)
            rep["ms_per_frame"] = 1000 * float(np.median(secs[m][name]))
            rep["ms_per_frame_rounds"] = [round(1000 * v, 2) for v in secs[m][name]]
            row[m] = rep
        if "kiss_icp" in row and "lidarnav" in row:
            ratio = np.median(np.array(secs["lidarnav"][name]) / np.array(secs["kiss_icp"][name]))
            row["ratio_lidarnav_over_kiss"] = {
                "ms_per_frame": float(ratio),
                **{
                    k: row["lidarnav"][k] / row["kiss_icp"][k] if row["kiss_icp"][k] else None
                    for k in ("rpe_trans", "rpe_rot_deg", "drift_pct", "ate_trans")
                },
            }
        row["frames"] = len(clouds)
        per_seq[name] = row
    out: dict = {}
    for m in methods:
        names = [s for s in seqs if s in poses[m]]
        if not names:
            continue
        frames = np.array([len(seqs[s][0]) for s in names])
        tot = np.array([[secs[m][s][r] * len(seqs[s][0]) for s in names] for r in range(repeats)]).sum(axis=1)
        pairs = frames - 1
        rpe = np.array([per_seq[s][m]["rpe_trans"] for s in names])
        rot = np.array([per_seq[s][m]["rpe_rot_deg"] for s in names])
        out[m] = {
            "ms_per_frame": 1000 * float(np.median(tot)) / int(frames.sum()),
            "rpe_trans": float((rpe * pairs).sum() / pairs.sum()),
            "rpe_rot_deg": float((rot * pairs).sum() / pairs.sum()),
            "sequences": names,
        }
    sims = [s for s in seqs if not s.startswith("kitti")]
    summary = {}
    if "kiss_icp" in out and "lidarnav" in out:
        faster = [per_seq[s]["ratio_lidarnav_over_kiss"]["ms_per_frame"] <= 1.0 for s in seqs]
        rpe_ok = [per_seq[s]["lidarnav"]["rpe_trans"] <= per_seq[s]["kiss_icp"]["rpe_trans"] for s in seqs]
        drift_ok = [per_seq[s]["lidarnav"]["drift_pct"] <= per_seq[s]["kiss_icp"]["drift_pct"] for s in sims]
        summary = {
            "faster_than_kiss_on": int(sum(faster)),
            "rpe_not_worse_on": int(sum(rpe_ok)),
            "drift_not_worse_on": int(sum(drift_ok)),
            "sequences": len(seqs),
            "simulated": len(sims),
            "ratio_ms_per_frame": out["lidarnav"]["ms_per_frame"] / out["kiss_icp"]["ms_per_frame"],
            "ratio_rpe_trans": out["lidarnav"]["rpe_trans"] / out["kiss_icp"]["rpe_trans"],
            "target_met": bool(all(faster) and all(rpe_ok)),
        }
    return {**out, "per_sequence": per_seq, "summary": summary, "nondeterminism_max_abs": nondet, "repeats": repeats}


# ---------------------------------------------------------------------------------------------------------
# the small_gicp scan pair (unchanged from the first benchmark)
# ---------------------------------------------------------------------------------------------------------
def scan_pair() -> dict:
    from lidarnav.data import data_path
    from lidarnav.io.pointcloud_io import read_cloud
    from lidarnav.slam.icp3d import RegistrationConfig, register, rotation_angle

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
        out[f"ours_{m}"] = {
            "trans_err_m": et,
            "rot_err_deg": er,
            "ms": ms,
            "fitness": r.fitness,
            "converged": r.converged,
        }
    try:
        import small_gicp

        t0 = time.perf_counter()
        r = small_gicp.align(tgt, src, registration_type="GICP", downsampling_resolution=0.25, num_threads=1)
        ms = 1000 * (time.perf_counter() - t0)
        et, er = err(r.T_target_source)
        out["small_gicp_gicp"] = {"trans_err_m": et, "rot_err_deg": er, "ms": ms, "converged": bool(r.converged)}
    except ImportError:
        out["small_gicp_gicp"] = {"skipped": "small_gicp not installed"}
    return out


def _table(res: dict, log) -> None:
    for name, row in res["per_sequence"].items():
        log(f"{name} ({row['frames']} frames)")
        log(
            f"  {'method':22s} {'ms/frame':>9s} {'RPE cm':>7s} {'RPE deg':>8s} {'drift %':>8s} {'deg/100m':>9s} "
            f"{'ATE m':>7s}"
        )
        for m, r in row.items():
            if not isinstance(r, dict) or "rpe_trans" not in r or m.startswith("ratio"):
                continue
            drift = "-" if not math.isfinite(r["drift_pct"]) else f"{r['drift_pct']:.2f}"
            drot = "-" if not math.isfinite(r["drift_rot_deg_per_100m"]) else f"{r['drift_rot_deg_per_100m']:.2f}"
            log(
                f"  {m:22s} {r['ms_per_frame']:9.1f} {100 * r['rpe_trans']:7.2f} {r['rpe_rot_deg']:8.3f} {drift:>8s} "
                f"{drot:>9s} {r['ate_trans']:7.3f}"
            )
        q = row.get("ratio_lidarnav_over_kiss")
        if q:
            log(f"  lidarnav / kiss_icp: time {q['ms_per_frame']:.2f}, RPE {q['rpe_trans']:.2f}")
    s = res.get("summary", {})
    if s:
        log(
            f"lidarnav / kiss_icp over all: time {s['ratio_ms_per_frame']:.2f}, RPE {s['ratio_rpe_trans']:.2f}; faster "
            f"on {s['faster_than_kiss_on']}/{s['sequences']}, RPE not worse on {s['rpe_not_worse_on']}/"
            f"{s['sequences']}, drift not worse on {s['drift_not_worse_on']}/{s['simulated']}"
        )


def main(argv=None) -> dict:
    from lidarnav.fileio import atomic_write_text

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--json",
        nargs="?",
        const=True,
        default=None,
        metavar="PATH",
        help="print only the JSON line (and write it to PATH when given)",
    )
    ap.add_argument("--out", type=Path, default=None, help="also write the JSON (indented) here")
    ap.add_argument("--frames", type=int, default=10, help="KITTI frames (2..10; 0 = none)")
    ap.add_argument("--sims", default=",".join(HELD_OUT), help="simulated sequences KIND-SEED,... ('' = none)")
    ap.add_argument("--tuning", action="store_true", help="the six sequences the defaults were chosen on")
    ap.add_argument("--sweeps", type=int, default=500, help="sweeps per simulated sequence")
    ap.add_argument("--repeats", type=int, default=3, help="timing rounds (median reported)")
    ap.add_argument("--methods", default="lidarnav,kiss_icp,small_gicp,small_gicp_gicp_f2f,lidarnav_sweep")
    ap.add_argument("--old-on-sims", action="store_true", help="also run lidarnav_sweep on the simulations")
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a VoxelOdometryConfig field of the lidarnav method (repeatable; tuning runs)",
    )
    ap.add_argument("--no-scan-pair", action="store_true")
    ap.add_argument("--cache", default="out/bench_registration_cache", help="simulated sequences cache ('' = none)")
    a = ap.parse_args(argv)
    quiet = a.json is not None

    def log(*x):
        if not quiet:
            print(*x, flush=True)

    methods = [m.strip() for m in a.methods.split(",") if m.strip()]
    unknown = [m for m in methods if m not in METHODS]
    if unknown or a.repeats < 1 or a.sweeps < 2:
        raise ConfigError(f"bench registration: unknown methods {unknown} or repeats < 1 or sweeps < 2")
    methods = available(methods)
    overrides = {}
    for kv in a.set:
        key, eq, val = kv.partition("=")
        if not eq:
            raise ConfigError(f"bench registration: --set wants KEY=VALUE, got {kv!r}")
        try:
            overrides[key] = json.loads(val)
        except json.JSONDecodeError:
            overrides[key] = val
    if overrides:
        from lidarnav.slam.voxel_odometry import VoxelOdometryConfig

        VoxelOdometryConfig(**overrides)  # refuse bad fields before any sequence is simulated
        METHODS["lidarnav"] = lambda clouds: run_lidarnav(clouds, **overrides)
    sims = TUNING if a.tuning else tuple(s for s in a.sims.split(",") if s)
    seqs = load_sequences(sims, a.sweeps, a.frames, a.cache or None)
    if not seqs:
        raise ConfigError("bench registration: no sequences (KITTI frames missing and no simulations asked for)")
    log(f"sequences: {', '.join(f'{k} ({len(v[0])})' for k, v in seqs.items())}; methods: {', '.join(methods)}")
    res = run_benchmark(seqs, methods, a.repeats, a.old_on_sims, log)
    _table(res, log)
    res = {"benchmark": "registration", "threads": 1, "lidarnav_overrides": overrides, **res}
    if not a.no_scan_pair:
        res["scan_pair"] = scan_pair()
    res = _finite(res)
    line = json.dumps(res)
    for path in (a.json if isinstance(a.json, str) else None, a.out):
        if path is not None:
            atomic_write_text(Path(path), json.dumps(res, indent=2))
    print(line)
    return res
