"""Paper 001 Fig. 3a-like: LiDAR odometry on a street drive with and without the BD-GOA deskew correction.

``python benchmarks/bench_deskew_trajectory.py`` records ``--sweeps`` (30) VLP-16 sweeps while the p3dx weaves down
a generated ``street`` (0.9 m/s, yaw rate 0.4 sin(2π t / 3 s) rad/s) with the uncalibrated gyro of
:mod:`lidarnav.sim.deskew_record`, selects the gyro bias / scale / clock offset with BD-GOA on the first
``--select-sweeps`` (8) sweeps (population 15, 40 iterations), and runs the sweep-to-local-map ICP odometry
(:class:`lidarnav.slam.odometry3d.SweepOdometry`, defaults) on the sweeps as recorded (no deskew), deskewed with the
uncalibrated gyro, deskewed with the BD-GOA parameters and deskewed with the true parameters. The odometry uses the
sweeps only (its motion prior is constant velocity), so the differences are the deskew's. Prints ATE (RMSE of the
positions, first frame anchored, no alignment) and RPE (mean per-sweep translation and rotation error) per variant,
writes ``out/deskew_trajectory/trajectory.png`` and ``.json``, and one JSON object as the last line.
"""

from __future__ import annotations

import argparse
import io
import json
import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from lidarnav.fileio import atomic_write_bytes, atomic_write_text
from lidarnav.perception.deskew_fit import DistortionFitness, distortion_error, select_parameters
from lidarnav.sim.deskew_record import record_sequence
from lidarnav.slam.odometry3d import OdometryConfig, SweepOdometry, relative_pose_errors


def _planar(pose, z: float) -> np.ndarray:
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    return np.array([[c, -s, 0, x], [s, c, 0, y], [0, 0, 1, z], [0, 0, 0, 1.0]])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sweeps", type=int, default=30)
    ap.add_argument("--scenario", type=int, default=0)
    ap.add_argument("--seed", type=int, default=0, help="BD-GOA seed")
    ap.add_argument("--select-sweeps", type=int, default=8, help="the first N sweeps select the parameters")
    ap.add_argument("--out", type=Path, default=Path("out/deskew_trajectory"))
    a = ap.parse_args()
    t0 = time.perf_counter()
    seq, truth = record_sequence("street", a.scenario, n_sweeps=a.sweeps, yaw_rate=(0.0, 0.4, 3.0))
    head = replace(seq, clouds=seq.clouds[: a.select_sweeps])
    x_bd, res = select_parameters(head, "bd-goa", 15, 40, seed=a.seed, fitness=DistortionFitness(head, stride=6))
    full = DistortionFitness(seq, stride=1, column_step=1)
    variants = {
        "no deskew": None,
        "deskew, uncalibrated gyro": np.zeros(3),
        "deskew, BD-GOA parameters": x_bd,
        "deskew, true parameters": truth.params,
    }
    mz = seq.mount[2]
    gt = np.stack([_planar(p, mz) for p in truth.poses])
    gt = np.linalg.inv(gt[0])[None] @ gt  # the odometry's world: the first sweep's LiDAR frame
    rows, trajs = {}, {}
    for name, x in variants.items():
        clouds = full._xyz if x is None else full.corrected(x)
        est = SweepOdometry(OdometryConfig()).run(clouds)
        err = np.linalg.norm(est[:, :3, 3] - gt[:, :3, 3], axis=1)
        rt, rr = relative_pose_errors(est, gt)
        rows[name] = {
            "ate_m": float(np.sqrt(np.mean(err**2))),
            "final_error_m": float(err[-1]),
            "rpe_trans_m": float(rt.mean()),
            "rpe_rot_deg": float(rr.mean()),
            "distortion_m": distortion_error(seq, x, truth.twists),
        }
        trajs[name] = est[:, :2, 3].tolist()
        print(f"  {name}: ATE {rows[name]['ate_m']:.3f} m", flush=True)
    out = {
        "settings": vars(a) | {"out": str(a.out)},
        "true_params": truth.params.tolist(),
        "bd_goa_params": [float(v) for v in x_bd],
        "bd_goa_fitness": res.best_f,
        "path_length_m": float(np.sum(np.linalg.norm(np.diff(gt[:, :2, 3], axis=0), axis=1))),
        "variants": rows,
        "wall_s": round(time.perf_counter() - t0, 1),
    }
    print(f"\n{a.sweeps} sweeps, {out['path_length_m']:.2f} m; true (b, k, δ) {np.round(truth.params, 4).tolist()}, "
          f"BD-GOA {np.round(x_bd, 4).tolist()}\n")  # fmt: skip
    print("| sweeps | ATE m | final error m | RPE trans m | RPE rot deg | distortion left mm |")
    print("|---|---:|---:|---:|---:|---:|")
    for name, r in rows.items():
        print(f"| {name} | {r['ate_m']:.3f} | {r['final_error_m']:.3f} | {r['rpe_trans_m']:.4f} | "
              f"{r['rpe_rot_deg']:.3f} | {1e3 * r['distortion_m']:.1f} |")  # fmt: skip
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.2))
    ax.plot(gt[:, 0, 3], gt[:, 1, 3], "k-", lw=2.5, label="ground truth")
    for name, xy in trajs.items():
        xy = np.asarray(xy)
        ax.plot(xy[:, 0], xy[:, 1], ".-", ms=3, lw=1, label=f"{name} (ATE {rows[name]['ate_m']:.3f} m)")
        bx.plot(np.arange(len(xy)), np.linalg.norm(xy - gt[:, :2, 3], axis=1), label=name)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m, first LiDAR frame)")
    ax.set_ylabel("y (m)")
    ax.set_title("ICP odometry on a street drive (paper 001 Fig. 3a-like)", fontsize=9)
    ax.legend(fontsize=7)
    bx.set_xlabel("sweep")
    bx.set_ylabel("position error (m)")
    bx.set_title("position error vs ground truth", fontsize=9)
    bx.grid(alpha=0.3)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(a.out / "trajectory.png", buf.getvalue())
    atomic_write_text(a.out / "trajectory.json", json.dumps(out | {"trajectories": trajs}, indent=1))
    print(f"\nwall {out['wall_s']} s; wrote {a.out / 'trajectory.png'}")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
