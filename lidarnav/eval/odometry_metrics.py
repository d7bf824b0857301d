"""Trajectory error metrics of LiDAR odometry in the KITTI / KISS-ICP conventions.

* :func:`relative_pose_errors` (per consecutive frame pair, re-exported from :mod:`lidarnav.slam.odometry3d`):
  translation (m) and rotation (deg) of ``(gt_i⁻¹ gt_{i+1})⁻¹ (est_i⁻¹ est_{i+1})``.
* :func:`kitti_segment_errors` (the KITTI odometry devkit's measure, which KISS-ICP also reports): for every
  10th first frame and each segment length ``L``, the first frame whose ground-truth path length from it
  exceeds ``L``; the error ``(est_a⁻¹ est_b)⁻¹ (gt_a⁻¹ gt_b)``'s translation divided by ``L`` (drift, %) and its
  rotation angle divided by ``L`` (deg / 100 m here; KITTI writes deg / m), averaged over all segments. The
  devkit's lengths are 100 … 800 m; short simulated sequences use shorter ones (the caller says which).
* :func:`absolute_trajectory_error`: the estimate rigidly aligned to the ground truth (least squares on the
  positions, no scale, as KISS-ICP's ``absolute_trajectory_error``), then the RMS of the position error (m)
  and of the rotation angle error (deg).

All take ``(n, 4, 4)`` pose arrays; mismatched shapes raise :class:`~lidarnav.errors.MatchError`.
"""

from __future__ import annotations

import math

import numpy as np

from lidarnav.errors import MatchError
from lidarnav.slam.odometry3d import relative_pose_errors

KITTI_LENGTHS = (100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0)

__all__ = [
    "KITTI_LENGTHS",
    "absolute_trajectory_error",
    "kitti_segment_errors",
    "path_length",
    "relative_pose_errors",
    "trajectory_report",
]


def _check(gt: np.ndarray, est: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    gt = np.asarray(gt, dtype=np.float64)
    est = np.asarray(est, dtype=np.float64)
    if gt.shape != est.shape or gt.ndim != 3 or gt.shape[1:] != (4, 4) or gt.shape[0] < 2:
        raise MatchError(f"trajectory metrics: shapes {gt.shape} and {est.shape} must both be (n >= 2, 4, 4)")
    if not (np.isfinite(gt).all() and np.isfinite(est).all()):
        raise MatchError("trajectory metrics: poses must be finite")
    return gt, est


def _angles(R: np.ndarray) -> np.ndarray:
    c = (np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.arccos(np.clip(c, -1.0, 1.0))


def path_length(gt: np.ndarray) -> np.ndarray:
    """Cumulative path length (m) at each pose."""
    gt = np.asarray(gt, dtype=np.float64)
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(gt[:, :3, 3], axis=0), axis=1))])


def kitti_segment_errors(gt, est, lengths=KITTI_LENGTHS, step: int = 10) -> dict:
    """KITTI devkit segment errors: ``{"trans_pct", "rot_deg_per_100m", "segments", "lengths"}`` (NaN errors when
    the sequence is shorter than every length)."""
    gt, est = _check(gt, est)
    dist = path_length(gt)
    t_err, r_err = [], []
    for a in range(0, gt.shape[0], max(1, int(step))):
        for L in lengths:
            b = int(np.searchsorted(dist, dist[a] + L, side="right"))
            if b >= gt.shape[0]:
                continue
            E = np.linalg.inv(np.linalg.inv(est[a]) @ est[b]) @ (np.linalg.inv(gt[a]) @ gt[b])
            t_err.append(np.linalg.norm(E[:3, 3]) / L)
            r_err.append(float(_angles(E[:3, :3])) / L)
    n = len(t_err)
    return {
        "trans_pct": 100.0 * float(np.mean(t_err)) if n else float("nan"),
        "rot_deg_per_100m": 100.0 * math.degrees(float(np.mean(r_err))) if n else float("nan"),
        "segments": n,
        "lengths": [float(v) for v in lengths],
    }


def absolute_trajectory_error(gt, est) -> tuple[float, float]:
    """(RMS position error m, RMS rotation error deg) after the rigid least-squares alignment of the positions."""
    gt, est = _check(gt, est)
    p, q = est[:, :3, 3], gt[:, :3, 3]
    mp, mq = p.mean(axis=0), q.mean(axis=0)
    U, _, Vt = np.linalg.svd((p - mp).T @ (q - mq))
    D = np.eye(3)
    D[2, 2] = 1.0 if np.linalg.det(Vt.T @ U.T) >= 0 else -1.0
    R = Vt.T @ D @ U.T
    A = np.eye(4)
    A[:3, :3] = R
    A[:3, 3] = mq - R @ mp
    E = np.linalg.inv(gt) @ (A @ est)
    trans = float(np.sqrt(np.mean(np.sum(E[:, :3, 3] ** 2, axis=1))))
    rot = float(np.degrees(np.sqrt(np.mean(_angles(E[:, :3, :3]) ** 2))))
    return trans, rot


def trajectory_report(gt, est, lengths=KITTI_LENGTHS) -> dict:
    """Every measure at once: RPE mean / max (m, deg), KITTI drift (%, deg / 100 m), ATE (m, deg), length (m)."""
    gt, est = _check(gt, est)
    tr, rot = relative_pose_errors(est, gt)
    seg = kitti_segment_errors(gt, est, lengths)
    ate_t, ate_r = absolute_trajectory_error(gt, est)
    return {
        "rpe_trans": float(tr.mean()),
        "rpe_trans_max": float(tr.max()),
        "rpe_rot_deg": float(rot.mean()),
        "rpe_rot_max_deg": float(rot.max()),
        "drift_pct": seg["trans_pct"],
        "drift_rot_deg_per_100m": seg["rot_deg_per_100m"],
        "segments": seg["segments"],
        "ate_trans": ate_t,
        "ate_rot_deg": ate_r,
        "length_m": float(path_length(gt)[-1]),
    }
