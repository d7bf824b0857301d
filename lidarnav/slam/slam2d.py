"""Full 2D pose-graph SLAM over a :class:`~lidarnav.io.laserlog.LaserLog`: front end, loop closure, GTSAM back end.

Pipeline (:func:`run_slam`), one pass over the log:

1. **Front end** — every scan is matched with PL-ICP (:mod:`lidarnav.slam.icp2d`) against a *local map*: the
   points of the last ``local_map_keyframes`` keyframes in the frame of the current keyframe. The initial guess
   is the wheel-odometry increment (or a constant-velocity prediction for logs without odometry). When ICP fails,
   a small correlative search (:class:`~lidarnav.slam.loop_closure.CorrelativeMatcher`) against the same local
   map is tried before falling back to the prediction.
2. **Keyframes** — a scan becomes a keyframe (a graph node) after ``kf_dist_linear`` / ``kf_dist_angular`` of
   motion; its odometry edge to the previous keyframe is the ICP pose with the ICP covariance (floored), or the
   wheel-odometry increment with a large covariance when matching failed.
3. **Loop closure** (:mod:`lidarnav.slam.loop_closure`) — earlier keyframes near the new one in the current
   estimate are verified by correlative scan-to-submap matching + PL-ICP; accepted closures become loop edges
   with a robust kernel (Cauchy by default), and the graph is re-optimised (batch Levenberg–Marquardt).
4. **Final** batch optimisation (the periodic ones are batch LM every ``optimize_every`` keyframes, or iSAM2);
   every scan's pose is its anchor keyframe's optimised pose composed with the scan's matched pose relative to
   that keyframe (non-keyframe scans "ride" on their keyframe).
5. **Motion hypotheses** — the wheel-odometry increment, a constant-velocity prediction and the odometry since the
   keyframe are all tried when they disagree (mit-csail's odometry stalls and then jumps); the best match wins.

Poses are of the robot base, in the frame of the first scan's odometry pose (or the origin without odometry).
"""

from __future__ import annotations

import copy
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.geometry import se2_between, se2_compose, se2_transform_points, wrap_angle
from lidarnav.io.laserlog import LaserLog
from lidarnav.slam.icp2d import IcpConfig, ReferenceScan, match_scans
from lidarnav.slam.loop_closure import CorrelativeMatcher, LoopClosureConfig, find_candidates, verify_loop
from lidarnav.slam.posegraph import KERNELS, PoseGraph2D


def _default_loop() -> LoopClosureConfig:
    return LoopClosureConfig(resolution=0.1, sigma=0.1, linear_window=3.0, angular_window_deg=30.0, depth=5,
                             max_scan_points=150)


@dataclass(frozen=True)
class SlamConfig:
    """Parameters of :func:`run_slam` (metres, radians unless the name says deg)."""

    icp: IcpConfig = field(default_factory=lambda: IcpConfig(
        max_correspondence_dist=0.3, max_linear_correction=0.5, max_angular_correction_deg=30.0, epsilon_xy=1e-3,
        epsilon_theta=1e-3))
    keyframe_epsilon_scale: float = 0.1  # a scan that becomes a keyframe is re-matched with epsilons scaled by this
    kf_dist_linear: float = 0.3  # motion since the last keyframe that makes a new keyframe ...
    kf_dist_angular: float = math.radians(15.0)  # ... or rotation
    max_match_points: int = 200  # scans thinned evenly to this many points for per-scan matching (keyframes: all)
    local_map_keyframes: int = 6  # keyframes merged into the front end's local map
    local_map_range: float = 25.0  # points farther than this from the keyframe are left out of the local map
    use_wheel_odometry: bool = True  # initial guesses from wheel odometry when the log has it
    min_inlier_ratio: float = 0.4  # a front-end match with fewer inliers is treated as failed
    hypothesis_gap: float = 0.05  # m; motion hypotheses closer than this (and hypothesis_gap_deg) count as one
    hypothesis_gap_deg: float = 2.0
    recovery_window: float = 0.5  # ± m of the correlative search when front-end ICP fails (0 disables)
    recovery_angle_deg: float = 20.0  # ± deg of that search
    odom_sigma_floor: tuple[float, float, float] = (0.01, 0.01, math.radians(0.25))  # ICP odometry edge floor
    odom_cov_scale: float = 1.0  # ICP covariance multiplier on odometry edges
    fallback_sigma: tuple[float, float, float] = (0.1, 0.1, math.radians(5.0))  # edge when matching failed
    loop: LoopClosureConfig = field(default_factory=_default_loop)
    loop_closure: bool = True  # False: scan-matching odometry + graph without loops
    loop_every: int = 1  # try loop closure on every n-th keyframe
    loop_cooldown: int = 3  # after an accepted loop, skip this many keyframes before trying again
    loop_kernel: str | None = "cauchy"  # robust kernel of loop edges (None: plain Gaussian)
    loop_kernel_param: float = 1.0
    optimizer: str = "batch"  # periodic optimisation: "batch" (LM every optimize_every keyframes) or "isam2"
    optimize_every: int = 25  # batch-optimise at most every n keyframes when a loop was added since
    optimize_iterations: int = 10  # LM iterations of the periodic optimisations
    final_iterations: int = 100  # LM iterations of the final optimisation

    def __post_init__(self) -> None:
        checks = [
            ("kf_dist_linear", self.kf_dist_linear >= 0),
            ("kf_dist_angular", self.kf_dist_angular >= 0),
            ("local_map_keyframes", self.local_map_keyframes >= 1),
            ("max_match_points", self.max_match_points >= 10),
            ("local_map_range", self.local_map_range > 0),
            ("min_inlier_ratio", 0 <= self.min_inlier_ratio <= 1),
            ("recovery_window", self.recovery_window >= 0),
            ("odom_cov_scale", self.odom_cov_scale > 0),
            ("loop_every", self.loop_every >= 1),
            ("loop_cooldown", self.loop_cooldown >= 0),
            ("keyframe_epsilon_scale", 0 < self.keyframe_epsilon_scale <= 1),
            ("loop_kernel_param", self.loop_kernel_param > 0),
            ("optimize_every", self.optimize_every >= 1),
            ("optimize_iterations", self.optimize_iterations >= 1),
            ("final_iterations", self.final_iterations >= 1),
        ]
        for name, ok in checks:
            if not ok:
                raise ConfigError(f"SlamConfig.{name} is out of range: {getattr(self, name)!r}")
        for name in ("odom_sigma_floor", "fallback_sigma"):
            v = getattr(self, name)
            if len(v) != 3 or not all(x > 0 for x in v):
                raise ConfigError(f"SlamConfig.{name} must be 3 positive sigmas, got {v!r}")
        if self.optimizer not in ("batch", "isam2"):
            raise ConfigError(f"SlamConfig.optimizer must be 'batch' or 'isam2', got {self.optimizer!r}")
        if self.loop_kernel is not None and self.loop_kernel not in KERNELS:
            raise ConfigError(f"SlamConfig.loop_kernel must be one of {KERNELS} or None, got {self.loop_kernel!r}")

    def replace(self, **kw) -> SlamConfig:
        from dataclasses import replace

        return replace(self, **kw)


@dataclass
class LoopEdge:
    kf_from: int  # keyframe index of the older (submap) keyframe
    kf_to: int  # keyframe index of the new keyframe
    scan_from: int  # scan indices of the same
    scan_to: int
    pose: np.ndarray  # kf_to in the frame of kf_from
    score: float
    inlier_ratio: float
    mean_error: float


@dataclass
class SlamResult:
    poses: np.ndarray  # (N, 3) base pose of every scan of the log
    keyframes: np.ndarray  # (K,) scan indices of the keyframes (graph node k = keyframes[k])
    graph: PoseGraph2D
    loops: list[LoopEdge]
    valid: np.ndarray  # (N,) bool: the scan's front-end match succeeded (scan 0: True)
    timing: dict  # seconds: total, frontend, loop_closure, optimisation; per_scan_ms; realtime_factor
    loop_attempts: int = 0
    anchors: np.ndarray | None = None  # (N,) keyframe index each scan's pose is relative to
    relative: np.ndarray | None = None  # (N, 3) scan pose in its anchor keyframe's frame

    @property
    def keyframe_poses(self) -> np.ndarray:
        return self.graph.poses()

    @property
    def realtime_factor(self) -> float:
        return float(self.timing.get("realtime_factor", float("nan")))


def _has_odometry(log: LaserLog) -> bool:
    if "has_odometry" in log.meta:
        return bool(log.meta["has_odometry"])
    odo = log.odometry
    return bool(len(odo) > 1 and np.ptp(odo, axis=0).max() > 0)


class _Progress:
    def __init__(self, progress, n: int) -> None:
        self.cb: Callable[[int, int], None] | None = None
        self.bar = None
        if callable(progress):
            self.cb = progress
        elif progress:
            try:
                from tqdm import tqdm

                self.bar = tqdm(total=n, desc="slam", unit="scan", file=sys.stderr, mininterval=1.0)
            except ImportError:  # pragma: no cover
                self.bar = None

    def __call__(self, k: int, n: int) -> None:
        if self.cb is not None:
            self.cb(k, n)
        elif self.bar is not None:
            self.bar.update(1)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def run_slam(log: LaserLog, config: SlamConfig | None = None, progress=False) -> SlamResult:
    """Pose-graph SLAM over ``log``; ``progress``: True for a progress bar, or a callable ``(k, n)``."""
    cfg = config or SlamConfig()
    n = len(log.scans)
    graph = PoseGraph2D()
    if n == 0:
        return SlamResult(np.zeros((0, 3)), np.zeros(0, np.int64), graph, [], np.zeros(0, bool),
                          {"total_s": 0.0, "per_scan_ms": 0.0, "realtime_factor": float("nan")}, 0)
    t_start = time.perf_counter()
    c_start = time.process_time()
    t_loop = t_opt = 0.0
    use_odo = cfg.use_wheel_odometry and _has_odometry(log)
    bar = _Progress(progress, n)

    kf_scan: list[int] = []  # scan index of each keyframe
    kf_points: list[np.ndarray] = []  # base-frame points of each keyframe scan
    kf_times: list[float] = []
    anchors = np.zeros(n, np.int64)
    relative = np.zeros((n, 3))
    valid = np.zeros(n, bool)
    est = np.zeros((n, 3))  # running (online) estimate, for predictions
    loops: list[LoopEdge] = []
    matchers: dict[int, tuple[CorrelativeMatcher, ReferenceScan]] = {}
    attempts = 0
    last_loop_kf = -(10**9)
    pending_loops = 0
    icp_fine = cfg.icp.replace(epsilon_xy=cfg.icp.epsilon_xy * cfg.keyframe_epsilon_scale,
                               epsilon_theta=cfg.icp.epsilon_theta * cfg.keyframe_epsilon_scale)
    last_opt_kf = 0

    def add_keyframe(k: int, pose: np.ndarray, pts: np.ndarray) -> int:
        idx = len(kf_scan)
        graph.add_node(idx, pose)
        kf_scan.append(k)
        kf_points.append(pts)
        kf_times.append(log.scans[k].t)
        return idx

    def local_map(kf: int) -> tuple[ReferenceScan, np.ndarray]:
        base = graph.pose(kf)
        chunks = []
        for j in range(max(0, kf - cfg.local_map_keyframes + 1), kf + 1):
            p = kf_points[j]
            if j != kf:
                p = se2_transform_points(p, se2_between(base, graph.pose(j)))
            chunks.append(p[np.hypot(p[:, 0], p[:, 1]) < cfg.local_map_range])
        pts = np.concatenate(chunks) if chunks else np.zeros((0, 2))
        return ReferenceScan(pts, cfg.icp), pts

    pts0 = log.scans[0].points("base")
    p0 = np.asarray(log.scans[0].odom, float) if use_odo else np.zeros(3)
    est[0] = p0
    cur_kf = add_keyframe(0, p0, pts0)
    graph.add_prior(0, p0, sigmas=(1e-4, 1e-4, 1e-5))
    valid[0] = True
    ref, ref_pts = local_map(cur_kf)
    recovery: CorrelativeMatcher | None = None
    rec_cfg = None
    if cfg.recovery_window > 0:
        rec_cfg = cfg.loop.replace(linear_window=cfg.recovery_window, angular_window_deg=cfg.recovery_angle_deg,
                                   depth=max(0, min(cfg.loop.depth, int(math.log2(max(
                                       cfg.recovery_window / cfg.loop.resolution, 1.0))))))
    bar(0, n)
    for k in range(1, n):
        sc = log.scans[k]
        # motion hypotheses: wheel-odometry increment, constant velocity, odometry since the keyframe (robust to
        # odometry messages that stall and then catch up); distinct ones are all tried, the best match wins
        hyps = []
        if k >= 2:
            dt_prev = log.scans[k - 1].t - log.scans[k - 2].t
            ratio = (sc.t - log.scans[k - 1].t) / dt_prev if dt_prev > 0 else 1.0
            v = se2_between(est[k - 2], est[k - 1]) * min(max(ratio, 0.0), 3.0)
            g_cv = se2_compose(est[k - 1], v)
        else:
            g_cv = est[k - 1].copy()
        if use_odo:
            hyps.append(se2_compose(est[k - 1], se2_between(log.scans[k - 1].odom, sc.odom)))
            hyps.append(g_cv)
            kf_k = kf_scan[cur_kf]
            hyps.append(se2_compose(est[kf_k], se2_between(log.scans[kf_k].odom, sc.odom)))
        else:
            hyps.append(g_cv)
        kf_pose = graph.pose(cur_kf)
        pts = sc.points("base")
        mpts = pts
        if pts.shape[0] > cfg.max_match_points:
            mpts = pts[np.linspace(0, pts.shape[0] - 1, cfg.max_match_points).round().astype(np.int64)]
        init = se2_between(kf_pose, hyps[0])
        r = match_scans(ref, mpts, init, cfg.icp)
        ok = r.valid and r.inlier_ratio >= cfg.min_inlier_ratio
        tried = [hyps[0]]
        for h in hyps[1:]:
            if any(math.hypot(h[0] - t[0], h[1] - t[1]) < cfg.hypothesis_gap and
                   abs(wrap_angle(h[2] - t[2])) < math.radians(cfg.hypothesis_gap_deg) for t in tried):
                continue
            tried.append(h)
            r2 = match_scans(ref, mpts, se2_between(kf_pose, h), cfg.icp)
            ok2 = r2.valid and r2.inlier_ratio >= cfg.min_inlier_ratio
            if ok2 and (not ok or (r2.inlier_ratio, -r2.mean_error) > (r.inlier_ratio, -r.mean_error)):
                r, ok = r2, True
        if not ok and rec_cfg is not None and len(pts) >= 10 and len(ref_pts) >= 10:
            if recovery is None:
                recovery = CorrelativeMatcher(ref_pts, rec_cfg)
            cs = recovery.match(pts, init)
            if cs.found:
                r = match_scans(ref, pts, cs.pose, cfg.icp)
                ok = r.valid and r.inlier_ratio >= cfg.min_inlier_ratio
        if ok:
            rel = r.pose.copy()
            valid[k] = True
        else:
            rel = init
        est[k] = se2_compose(kf_pose, rel)
        anchors[k] = cur_kf
        relative[k] = rel
        new_kf = (not ok) or math.hypot(rel[0], rel[1]) > cfg.kf_dist_linear or abs(rel[2]) > cfg.kf_dist_angular
        if new_kf and len(pts) >= 10:
            if ok and cfg.keyframe_epsilon_scale < 1:
                ref_fine = copy.copy(ref)  # same normals and grid; only the stopping epsilons differ
                ref_fine.config = icp_fine
                r2 = match_scans(ref_fine, pts, rel, icp_fine)
                if r2.valid and r2.inlier_ratio >= cfg.min_inlier_ratio:
                    r, rel = r2, r2.pose.copy()
                    est[k] = se2_compose(kf_pose, rel)
            idx = add_keyframe(k, est[k], pts)
            if ok:
                cov = cfg.odom_cov_scale * r.cov if np.all(np.isfinite(r.cov)) else np.zeros((3, 3))
                cov = 0.5 * (cov + cov.T) + np.diag(np.asarray(cfg.odom_sigma_floor) ** 2)
                graph.add_odometry(cur_kf, idx, rel, cov=cov)
            else:
                graph.add_odometry(cur_kf, idx, rel, sigmas=cfg.fallback_sigma)
            anchors[k] = idx
            relative[k] = 0.0
            cur_kf = idx
            # ---------------------------------------------------------------- loop closure
            if cfg.loop_closure and idx % cfg.loop_every == 0 and idx - last_loop_kf > cfg.loop_cooldown:
                t0 = time.perf_counter()
                kfp = graph.poses()
                for c in find_candidates(kfp, np.asarray(kf_times), idx, cfg.loop):
                    attempts += 1
                    if c not in matchers:
                        matchers[c] = _submap(c, kfp, kf_points, cfg, idx)
                    m, sref = matchers[c]
                    if m is None:
                        continue
                    guess_l = se2_between(kfp[c], kfp[idx])
                    res = verify_loop(None, pts, guess_l, cfg.loop, matcher=m, reference=sref)
                    if res.accepted:
                        graph.add_loop(c, idx, res.pose, cov=res.cov, kernel=cfg.loop_kernel,
                                       kernel_param=cfg.loop_kernel_param)
                        loops.append(LoopEdge(c, idx, kf_scan[c], k, res.pose, res.score, res.inlier_ratio,
                                              res.mean_error))
                        pending_loops += 1
                        last_loop_kf = idx
                t_loop += time.perf_counter() - t0
            if cfg.optimizer == "isam2":
                t0 = time.perf_counter()
                graph.update_incremental(extra_iterations=1 if pending_loops else 0)
                t_opt += time.perf_counter() - t0
                pending_loops = 0
                est[k] = graph.pose(idx)
            elif pending_loops and idx - last_opt_kf >= cfg.optimize_every:
                t0 = time.perf_counter()
                graph.optimize(iterations=cfg.optimize_iterations)
                t_opt += time.perf_counter() - t0
                pending_loops = 0
                last_opt_kf = idx
                est[k] = graph.pose(idx)
            ref, ref_pts = local_map(cur_kf)
            recovery = None
        bar(k, n)
    bar.close()
    t0 = time.perf_counter()
    if len(graph) > 1:
        graph.optimize(iterations=cfg.final_iterations)
    t_opt += time.perf_counter() - t0
    kfp = graph.poses()
    poses = np.empty((n, 3))
    for k in range(n):
        poses[k] = se2_compose(kfp[anchors[k]], relative[k])
    total = time.perf_counter() - t_start
    cpu = time.process_time() - c_start
    timing = {
        "total_s": total,
        "cpu_s": cpu,
        "realtime_factor_cpu": log.duration / cpu if cpu > 0 else float("nan"),
        "frontend_s": total - t_loop - t_opt,
        "loop_closure_s": t_loop,
        "optimisation_s": t_opt,
        "per_scan_ms": 1e3 * total / n,
        "log_duration_s": log.duration,
        "realtime_factor": log.duration / total if total > 0 else float("nan"),
    }
    return SlamResult(poses, np.asarray(kf_scan, np.int64), graph, loops, valid, timing, attempts, anchors, relative)


def _submap(c: int, kfp: np.ndarray, kf_points: list[np.ndarray], cfg: SlamConfig, newest: int):
    """Matcher + ICP reference for the submap around keyframe ``c`` (in its frame), from keyframes older than
    ``newest - min_keyframe_gap``."""
    lc = cfg.loop
    hi = min(c + lc.submap_keyframes, newest - lc.min_keyframe_gap)
    chunks = []
    for j in range(max(0, c - lc.submap_keyframes), hi + 1):
        p = se2_transform_points(kf_points[j], se2_between(kfp[c], kfp[j])) if j != c else kf_points[j]
        chunks.append(p[np.hypot(p[:, 0], p[:, 1]) < lc.max_range])
    pts = np.concatenate(chunks)
    if pts.shape[0] < 10:
        return None, None
    return CorrelativeMatcher(pts, lc), ReferenceScan(pts, lc.icp)
