"""LiDAR odometry over a :class:`~lidarnav.io.laserlog.LaserLog`, as ``laser_scan_matcher`` does it.

Every scan is matched (PL-ICP, :mod:`lidarnav.slam.icp2d`) against the last *keyframe*; the initial guess is the
wheel-odometry increment since the last *fresh* odometry reading (or a constant-velocity prediction when the log has
no odometry, or when a scan repeats the previous scan's odometry reading - stale odometry).
A new keyframe is taken when the robot has moved more than ``kf_dist_linear`` or turned more than
``kf_dist_angular`` since the last one, and after a failed match (unless the scan itself has too few points).
When a match is invalid (degenerate, too few points, too large a correction, too low an inlier ratio) the pose
falls back to the prediction. Poses are of the robot base; scans are used in the base frame (laser offset applied).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.geometry import se2_between as between
from lidarnav.geometry import se2_compose as compose
from lidarnav.io.laserlog import LaserLog
from lidarnav.slam.icp2d import IcpConfig, ReferenceScan, match_scans


@dataclass(frozen=True)
class OdometryConfig:
    """LiDAR-odometry parameters (``kf_*`` as in laser_scan_matcher)."""

    icp: IcpConfig = field(default_factory=IcpConfig)
    kf_dist_linear: float = 0.1  # m moved since the keyframe before a new keyframe
    kf_dist_angular: float = math.radians(10.0)  # rad turned since the keyframe before a new keyframe
    use_wheel_odometry: bool = True  # initial guess from wheel odometry when the log has it
    min_inlier_ratio: float = 0.3  # a match with fewer inliers than this is treated as failed

    def __post_init__(self) -> None:
        if not self.kf_dist_linear >= 0:
            raise ConfigError(f"OdometryConfig.kf_dist_linear must be >= 0, got {self.kf_dist_linear}")
        if not self.kf_dist_angular >= 0:
            raise ConfigError(f"OdometryConfig.kf_dist_angular must be >= 0, got {self.kf_dist_angular}")
        if not 0 <= self.min_inlier_ratio <= 1:
            raise ConfigError(f"OdometryConfig.min_inlier_ratio must be in [0, 1], got {self.min_inlier_ratio}")


@dataclass
class OdometryResult:
    poses: np.ndarray  # (N, 3) base poses aligned with log.scans (frame: the first scan's odometry frame)
    valid: np.ndarray  # (N,) bool, the match of scan k succeeded (scan 0: True)
    keyframe: np.ndarray  # (N,) bool, scan k became a keyframe
    iterations: np.ndarray  # (N,) int
    inlier_ratio: np.ndarray  # (N,) float
    mean_error: np.ndarray  # (N,) float, m
    reasons: dict[int, str]  # scan index -> why its match failed
    process_time_s: float = 0.0
    stale_odometry: int = 0  # scans whose odometry repeated the previous reading (constant velocity used)

    @property
    def per_scan_ms(self) -> float:
        return 1e3 * self.process_time_s / max(len(self.poses), 1)


def has_wheel_odometry(log: LaserLog) -> bool:
    if "has_odometry" in log.meta:
        return bool(log.meta["has_odometry"])
    odo = log.odometry
    return bool(len(odo) > 1 and np.ptp(odo, axis=0).max() > 0)


def run_odometry(
    log: LaserLog,
    config: OdometryConfig | None = None,
    progress: Callable[[int, np.ndarray], None] | None = None,
) -> OdometryResult:
    """Scan-matching odometry over ``log``; ``progress(k, pose_k)`` is called after every scan when given."""
    cfg = config or OdometryConfig()
    n = len(log.scans)
    poses = np.zeros((n, 3))
    valid = np.zeros(n, dtype=bool)
    kf_flag = np.zeros(n, dtype=bool)
    iters = np.zeros(n, dtype=np.int64)
    inl = np.zeros(n)
    merr = np.full(n, np.nan)
    reasons: dict[int, str] = {}
    if n == 0:
        return OdometryResult(poses, valid, kf_flag, iters, inl, merr, reasons)
    use_odo = cfg.use_wheel_odometry and has_wheel_odometry(log)
    t0 = time.perf_counter()
    poses[0] = log.scans[0].odom if use_odo else np.zeros(3)
    valid[0] = kf_flag[0] = True
    kf_pose = poses[0].copy()
    kf_ref = ReferenceScan(log.scans[0].points("base"), cfg.icp)
    if progress:
        progress(0, poses[0])
    fresh = 0  # last scan whose odometry reading was new (differs from the one before)
    n_stale = 0
    for k in range(1, n):
        sc = log.scans[k]
        stale = use_odo and bool(np.array_equal(sc.odom, log.scans[k - 1].odom))
        if use_odo and not stale:
            # from the last fresh reading, so stale stretches (mit-csail repeats a reading for several scans, then
            # jumps) are neither lost nor counted twice
            guess = compose(poses[fresh], between(log.scans[fresh].odom, sc.odom))
            fresh = k
        elif k >= 2:
            n_stale += int(stale)
            dt_prev = log.scans[k - 1].t - log.scans[k - 2].t
            ratio = (sc.t - log.scans[k - 1].t) / dt_prev if dt_prev > 0 else 1.0
            v = between(poses[k - 2], poses[k - 1]) * min(max(ratio, 0.0), 3.0)
            guess = compose(poses[k - 1], v)
        else:
            guess = poses[k - 1].copy()
        cur = sc.points("base")
        r = match_scans(kf_ref, cur, between(kf_pose, guess), cfg.icp)
        ok = r.valid and r.inlier_ratio >= cfg.min_inlier_ratio
        iters[k], inl[k], merr[k] = r.iterations, r.inlier_ratio, r.mean_error
        if ok:
            poses[k] = compose(kf_pose, r.pose)
            valid[k] = True
        else:
            poses[k] = guess
            reasons[k] = r.reason or f"inlier ratio {r.inlier_ratio:.2f} < {cfg.min_inlier_ratio}"
        d = between(kf_pose, poses[k])
        moved = math.hypot(d[0], d[1]) > cfg.kf_dist_linear or abs(d[2]) > cfg.kf_dist_angular
        # after a failed match start afresh from this scan, unless it is itself unusable (blind, too few points)
        if (moved or not ok) and cur.shape[0] >= cfg.icp.min_points:
            kf_pose = poses[k].copy()
            kf_ref = ReferenceScan(cur, cfg.icp)
            kf_flag[k] = True
        if progress:
            progress(k, poses[k])
    dt = time.perf_counter() - t0
    return OdometryResult(poses, valid, kf_flag, iters, inl, merr, reasons, dt, n_stale)


def wheel_odometry(log: LaserLog) -> np.ndarray:
    """(N, 3) wheel-odometry poses of the log (zeros when it has none)."""
    return log.odometry.copy()
