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
   estimate are verified by correlative scan-to-submap matching + PL-ICP (correlative score, ICP inlier ratio,
   mean residual, degeneracy). The search radius and windows widen with the front end's drift since the
   candidate (or since the last accepted closure), up to ``loop_max_*``. A closure that passes the match scores
   must then pass :class:`_ClosureGate`: its correction must be plausible under that drift, and it must agree
   with recent accepted closures or, in a new area, with at least ``min_cluster - 1`` other pending closures
   (cycle chi² of each pair). Accepted closures become loop edges with their ICP covariance and a robust kernel
   (Cauchy by default), and the graph is re-optimised (batch Levenberg–Marquardt).
4. **Final** batch optimisation (the periodic ones are batch LM every ``optimize_every`` keyframes, or iSAM2),
   then :func:`_final_check`: loop edges that stay far off after optimisation, and loops whose acceptance
   strains the front-end edges beyond their covariance, are dropped. Every scan's pose is its anchor keyframe's
   optimised pose composed with the scan's matched pose relative to that keyframe (non-keyframe scans "ride" on
   their keyframe). :attr:`SlamResult.closures` keeps every verified candidate with its scores and the stage that
   refused it; :attr:`SlamResult.diagnosis` the counts, the edge chi² after optimisation and warnings (e.g. when
   the optimised graph disagrees with the front end by more than its covariance).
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
from lidarnav.slam.loop_closure import (
    CorrelativeMatcher,
    LoopClosureConfig,
    chain_covariance,
    find_candidates,
    mahalanobis2,
    pair_consistency,
    se2_residual,
    verify_loop,
)
from lidarnav.slam.posegraph import KERNELS, PoseGraph2D


def _default_loop() -> LoopClosureConfig:
    return LoopClosureConfig(resolution=0.1, sigma=0.1, linear_window=3.0, angular_window_deg=30.0, depth=5,
                             max_scan_points=150, min_score=0.5, min_inlier_ratio=0.6)


@dataclass(frozen=True)
class SlamConfig:
    """Parameters of :func:`run_slam` (metres, radians unless the name says deg)."""

    icp: IcpConfig = field(default_factory=lambda: IcpConfig(
        max_correspondence_dist=0.3, max_linear_correction=0.5, max_angular_correction_deg=30.0, epsilon_xy=1e-3,
        epsilon_theta=1e-3, outliers_maxPerc=0.7))  # 30 % trimmed: people, glass, clutter (fr-clinic)
    keyframe_epsilon_scale: float = 0.1  # a scan that becomes a keyframe is re-matched with epsilons scaled by this
    kf_dist_linear: float = 0.3  # motion since the last keyframe that makes a new keyframe ...
    kf_dist_angular: float = math.radians(15.0)  # ... or rotation
    max_match_points: int = 200  # scans thinned evenly to this many points for per-scan matching (keyframes: all)
    local_map_keyframes: int = 6  # keyframes merged into the front end's local map
    local_map_range: float = 25.0  # points farther than this from the keyframe are left out of the local map
    max_range: float = 25.0  # returns farther than this from the laser are not matched (sparse, no partner in the map)
    use_wheel_odometry: bool = True  # initial guesses from wheel odometry when the log has it
    min_inlier_ratio: float = 0.3  # a front-end match with fewer inliers is treated as failed
    hypothesis_gap: float = 0.05  # m; motion hypotheses closer than this (and hypothesis_gap_deg) count as one
    hypothesis_gap_deg: float = 2.0
    recovery_window: float = 0.5  # ± m of the correlative search when front-end ICP fails (0 disables)
    recovery_angle_deg: float = 20.0  # ± deg of that search
    odom_sigma_floor: tuple[float, float, float] = (0.01, 0.01, math.radians(0.25))  # ICP odometry edge floor
    odom_cov_scale: float = 1.0  # ICP covariance multiplier on odometry edges
    fallback_sigma: tuple[float, float, float] = (0.1, 0.1, math.radians(5.0))  # edge when matching failed
    # wheel odometry as a second edge beside the ICP edge of every keyframe pair (when the log has odometry):
    # sigma_xy = odom_sigma_xy[0] + odom_sigma_xy[1] * distance, sigma_theta = odom_sigma_theta[0] +
    # odom_sigma_theta[1] * |turn| + odom_sigma_theta[2] * distance (rad/m); dropped when it disagrees with the ICP
    # edge by more than odom_gate_chi2 (Mahalanobis, both covariances): stale or slipping odometry
    odom_edges: bool = False
    odom_sigma_xy: tuple[float, float] = (0.01, 0.05)
    odom_sigma_theta: tuple[float, float, float] = (math.radians(0.25), 0.05, math.radians(1.0))
    odom_gate_chi2: float = 16.27
    loop: LoopClosureConfig = field(default_factory=_default_loop)
    loop_closure: bool = True  # False: scan-matching odometry + graph without loops
    loop_every: int = 1  # try loop closure on every n-th keyframe
    loop_cooldown: int = 3  # after an accepted loop, skip this many keyframes before trying again
    loop_kernel: str | None = "cauchy"  # robust kernel of loop edges (None: plain Gaussian)
    loop_kernel_param: float = 1.0
    # loop search widened by the front end's drift since the candidate (since the last accepted closure at most):
    # radius = loop.search_radius + loop_window_sigmas * sigma_xy, windows = loop_window_sigmas * sigma (xy, theta),
    # never below the loop config's and capped here (caps equal to the loop config's: fixed search as before)
    loop_window_sigmas: float = 3.0
    loop_max_radius: float = 30.0
    loop_max_window: float = 15.0
    loop_max_angle_deg: float = 45.0
    # closure verification beyond the match scores (see :class:`_ClosureGate`) and the final residual check
    loop_odom_chi2: float = 30.0  # correction vs front-end drift (Mahalanobis², drift covariance x drift_scale)
    drift_scale: float = 4.0  # the front end's chained covariance is inflated this much (ICP covariances are tight)
    pair_chi2: float = 11.34  # cycle chi² of two closures below this: consistent (3 dof, 99 %)
    min_cluster: int = 2  # mutually consistent closures needed before the first is accepted in a new area
    cluster_window: int = 40  # keyframes a closure waits for a consistent partner; also "recent" for accepted ones
    final_check: bool = True  # after the final optimisation, drop closures that strain the front-end edges
    frontend_chi2: float = 16.27  # a front-end edge above this chi² (3 dof, 99.9 %) disagrees with the graph
    final_loop_chi2: float = 100.0  # a loop edge above this chi² after the final optimisation is dropped
    final_rounds: int = 20  # at most this many closures dropped (one re-optimisation each)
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
            ("max_range", self.max_range > 0),
            ("min_inlier_ratio", 0 <= self.min_inlier_ratio <= 1),
            ("recovery_window", self.recovery_window >= 0),
            ("odom_cov_scale", self.odom_cov_scale > 0),
            ("odom_gate_chi2", self.odom_gate_chi2 > 0),
            ("loop_odom_chi2", self.loop_odom_chi2 > 0),
            ("loop_window_sigmas", self.loop_window_sigmas >= 0),
            ("loop_max_radius", self.loop_max_radius > 0),
            ("loop_max_window", self.loop_max_window >= 0),
            ("loop_max_angle_deg", 0 <= self.loop_max_angle_deg <= 180),
            ("drift_scale", self.drift_scale > 0),
            ("pair_chi2", self.pair_chi2 > 0),
            ("min_cluster", self.min_cluster >= 1),
            ("cluster_window", self.cluster_window >= 1),
            ("frontend_chi2", self.frontend_chi2 > 0),
            ("final_loop_chi2", self.final_loop_chi2 > 0),
            ("final_rounds", self.final_rounds >= 0),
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
        if len(self.odom_sigma_xy) != 2 or len(self.odom_sigma_theta) != 3 or self.odom_sigma_xy[0] <= 0 or \
                self.odom_sigma_theta[0] <= 0 or min(*self.odom_sigma_xy, *self.odom_sigma_theta) < 0:
            raise ConfigError("SlamConfig.odom_sigma_xy must be (floor > 0, per metre >= 0) and odom_sigma_theta "
                              "(floor > 0, per rad >= 0, per metre >= 0)")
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
    score: float  # correlative score (mean likelihood of the scan points, 0..1)
    inlier_ratio: float  # ICP inlier ratio
    mean_error: float  # ICP mean residual (m)
    cov: np.ndarray | None = None  # (3, 3) covariance of ``pose`` (the ICP match's, floored)
    t_from: float = 0.0  # scan times of the two keyframes
    t_to: float = 0.0
    correction: tuple[float, float] = (0.0, 0.0)  # (m, deg) the closure moves kf_to against the running estimate
    odom_chi2: float = math.nan  # Mahalanobis² of that correction under the front end's drift since kf_from
    pair_chi2: float = math.nan  # smallest cycle chi² with another closure (nan: none to compare with)
    status: str = "pending"  # "accepted" | "refused" | "pending"
    stage: str = ""  # where it was refused: match | odometry | consistency | unconfirmed | final
    reason: str = ""

    def to_dict(self) -> dict:
        cov = self.cov if self.cov is not None and np.all(np.isfinite(self.cov)) else None
        return {
            "status": self.status, "stage": self.stage, "reason": self.reason,
            "kf_from": self.kf_from, "kf_to": self.kf_to, "scan_from": self.scan_from, "scan_to": self.scan_to,
            "t_from": self.t_from, "t_to": self.t_to,
            "pose": [round(float(v), 5) for v in self.pose],
            "sigma": None if cov is None else [round(float(v), 5) for v in np.sqrt(np.diag(cov))],
            "score": round(float(self.score), 4), "inlier_ratio": round(float(self.inlier_ratio), 4),
            "mean_error_m": round(float(self.mean_error), 5) if math.isfinite(self.mean_error) else None,
            "correction_m": round(self.correction[0], 4), "correction_deg": round(self.correction[1], 3),
            "odom_chi2": _r(self.odom_chi2), "pair_chi2": _r(self.pair_chi2),
        }


def _r(v: float, nd: int = 3):
    return round(float(v), nd) if math.isfinite(v) else None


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
    closures: list[LoopEdge] = field(default_factory=list)  # every verified candidate, accepted and refused
    diagnosis: dict = field(default_factory=dict)  # see :func:`_diagnose`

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
    n_odo_edges = [0, 0]  # wheel-odometry edges added, refused by the gate
    kf_edge: list[tuple[np.ndarray, np.ndarray]] = [(np.zeros(3), np.zeros((3, 3)))]  # front-end edge into kf k
    closures: list[LoopEdge] = []  # every verified candidate, accepted or refused
    gate = _ClosureGate(cfg)
    drift = _Drift()

    def chain_cov(i: int, j: int) -> np.ndarray:
        return chain_covariance([kf_edge[q][0] for q in range(i + 1, j + 1)],
                                [kf_edge[q][1] for q in range(i + 1, j + 1)])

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

    pts0 = _scan_points(log.scans[0], cfg)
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
        pts = _scan_points(sc, cfg)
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
                cov = np.diag(np.asarray(cfg.fallback_sigma) ** 2)
                graph.add_odometry(cur_kf, idx, rel, sigmas=cfg.fallback_sigma)
            if use_odo and cfg.odom_edges:
                n_odo_edges[0 if _add_wheel_edge(graph, cfg, cur_kf, idx, log.scans[kf_scan[cur_kf]].odom, sc.odom,
                                                 rel, cov) else 1] += 1
            anchors[k] = idx
            relative[k] = 0.0
            cur_kf = idx
            # ---------------------------------------------------------------- loop closure
            kf_edge.append((rel.copy(), cov.copy()))
            drift.add(rel, cov)
            if cfg.loop_closure and idx % cfg.loop_every == 0 and idx - last_loop_kf > cfg.loop_cooldown:
                t0 = time.perf_counter()
                kfp = graph.poses()
                since = gate.accepted[-1].kf_to if gate.accepted else None
                sxy, sth = drift.sigmas(idx, since, cfg.drift_scale)
                radius = np.minimum(cfg.loop.search_radius + cfg.loop_window_sigmas * sxy,
                                    max(cfg.loop_max_radius, cfg.loop.search_radius))
                for c in find_candidates(kfp, np.asarray(kf_times), idx, cfg.loop, radius=radius):
                    attempts += 1
                    if c not in matchers:
                        matchers[c] = _submap(c, kfp, kf_points, cfg, idx)
                    m, sref = matchers[c]
                    if m is None:
                        continue
                    guess_l = se2_between(kfp[c], kfp[idx])
                    lw = float(np.clip(cfg.loop_window_sigmas * sxy[c], cfg.loop.linear_window,
                                       max(cfg.loop_max_window, cfg.loop.linear_window)))
                    aw = float(np.clip(cfg.loop_window_sigmas * sth[c], math.radians(cfg.loop.angular_window_deg),
                                       math.radians(max(cfg.loop_max_angle_deg, cfg.loop.angular_window_deg))))
                    res = verify_loop(None, pts, guess_l, cfg.loop, matcher=m, reference=sref, linear_window=lw,
                                      angular_window=aw)
                    cand = LoopEdge(c, idx, kf_scan[c], k, res.pose, res.score, res.inlier_ratio, res.mean_error,
                                    cov=res.cov, t_from=kf_times[c], t_to=kf_times[idx])
                    corr = se2_residual(guess_l, res.pose)
                    cand.correction = (float(math.hypot(corr[0], corr[1])), float(math.degrees(abs(corr[2]))))
                    closures.append(cand)
                    if not res.accepted:
                        cand.status, cand.stage, cand.reason = "refused", "match", res.reason
                        continue
                    for q in gate.offer(cand, kfp, chain_cov):
                        graph.add_loop(q.kf_from, q.kf_to, q.pose, cov=q.cov, kernel=cfg.loop_kernel,
                                       kernel_param=cfg.loop_kernel_param)
                        loops.append(q)
                        pending_loops += 1
                        last_loop_kf = idx
                gate.expire(idx)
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
    gate.expire(10**9)
    if len(graph) > 1:
        graph.optimize(iterations=cfg.final_iterations)
    if cfg.final_check and loops:
        loops = _final_check(graph, loops, cfg)
    diagnosis = _diagnose(graph, closures, loops, cfg, n_odo_edges)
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
    return SlamResult(poses, np.asarray(kf_scan, np.int64), graph, loops, valid, timing, attempts, anchors, relative,
                      closures, diagnosis)


def _refuse(c: LoopEdge, stage: str, reason: str) -> None:
    c.status, c.stage, c.reason = "refused", stage, reason


def _accept(c: LoopEdge, reason: str) -> None:
    c.status, c.stage, c.reason = "accepted", "", reason


class _Drift:
    """Prefix sums over the front-end chain for the drift of keyframe ``j`` relative to every earlier keyframe
    ``i`` in O(1) each: var_xy(i, j) = sum_q sxy_q² + sth_q² (S_j - S_q)², var_th(i, j) = sum_q sth_q² over the
    edges q in (i, j], with S the path length (a heading error at edge q moves keyframe j sideways by its lever)."""

    def __init__(self) -> None:
        self.s = [0.0]
        self.a = [0.0]
        self.b = [0.0]
        self.c = [0.0]
        self.d = [0.0]

    def add(self, rel: np.ndarray, cov: np.ndarray) -> None:
        sxy2 = float(np.linalg.eigvalsh(0.5 * (cov[:2, :2] + cov[:2, :2].T))[-1])
        sth2 = float(cov[2, 2])
        s = self.s[-1] + math.hypot(rel[0], rel[1])
        self.s.append(s)
        self.a.append(self.a[-1] + sth2)
        self.b.append(self.b[-1] + sth2 * s)
        self.c.append(self.c[-1] + sth2 * s * s)
        self.d.append(self.d[-1] + sxy2)

    def var(self, i, j: int) -> tuple[np.ndarray, np.ndarray]:
        i = np.asarray(i)
        s, a, b, c, d = (np.asarray(v) for v in (self.s, self.a, self.b, self.c, self.d))
        sj = s[j]
        vxy = (d[j] - d[i]) + sj * sj * (a[j] - a[i]) - 2 * sj * (b[j] - b[i]) + (c[j] - c[i])
        return np.maximum(vxy, 0.0), np.maximum(a[j] - a[i], 0.0)

    def sigmas(self, j: int, since: int | None, scale: float) -> tuple[np.ndarray, np.ndarray]:
        """(j+1,) sigmas (m, rad) of keyframe ``j`` relative to each keyframe 0..j, inflated by ``scale`` (variance)
        and, after a closure accepted at keyframe ``since``, at most the drift since then."""
        vxy, vth = self.var(np.arange(j + 1), j)
        if since is not None and since < j:
            lxy, lth = self.var(since, j)
            vxy, vth = np.minimum(vxy, lxy), np.minimum(vth, lth)
        return np.sqrt(scale * vxy), np.sqrt(scale * vth)


class _ClosureGate:
    """Geometric verification of closures that passed the match scores (a closure is cheap to refuse and costly
    to accept wrongly):

    1. **Odometry consistency** — the correction the closure applies to the running estimate must be plausible
       under the front end's drift since the old keyframe: Mahalanobis² of the correction under ``drift_scale`` x
       the chained front-end covariance (+ the closure's own) at most ``loop_odom_chi2``.
    2. **Pairwise consistency** (in the spirit of pairwise consistency maximisation, Mangelson et al. 2018) — two
       closures ``a -> b`` and ``c -> d`` with the estimated motions ``a -> c`` and ``d -> b`` form a cycle that
       must be the identity within its covariance (:func:`~lidarnav.slam.loop_closure.pair_consistency`). A closure
       near recently accepted ones (within ``cluster_window`` keyframes) must agree with at least one of them; in a
       new area it waits (``pending``) until ``min_cluster`` mutually consistent closures exist, or is refused as
       unconfirmed after ``cluster_window`` keyframes.
    """

    def __init__(self, cfg: SlamConfig) -> None:
        self.cfg = cfg
        self.pending: list[LoopEdge] = []
        self.accepted: list[LoopEdge] = []

    def offer(self, cand: LoopEdge, kfp: np.ndarray, chain_cov) -> list[LoopEdge]:
        """The closures to add to the graph now (``cand`` and pending partners it confirms), possibly none."""
        cfg = self.cfg
        guess = se2_between(kfp[cand.kf_from], kfp[cand.kf_to])
        r = se2_residual(guess, cand.pose)
        cand.odom_chi2 = mahalanobis2(r, cfg.drift_scale * chain_cov(cand.kf_from, cand.kf_to) + cand.cov)
        if not cand.odom_chi2 <= cfg.loop_odom_chi2:
            _refuse(cand, "odometry", f"correction {cand.correction[0]:.2f} m / {cand.correction[1]:.1f} deg has chi2 "
                    f"{cand.odom_chi2:.1f} > {cfg.loop_odom_chi2} under the front end's drift")
            return []

        def chi(o: LoopEdge) -> float:
            return pair_consistency(cand.pose, cand.cov, cand.kf_from, cand.kf_to, o.pose, o.cov, o.kf_from, o.kf_to,
                                    kfp, chain_cov)

        recent = [o for o in self.accepted if cand.kf_to - o.kf_to <= cfg.cluster_window]
        if recent:
            vals = [chi(o) for o in recent]
            cand.pair_chi2 = min(vals)
            if cand.pair_chi2 <= cfg.pair_chi2:
                _accept(cand, f"consistent with {sum(v <= cfg.pair_chi2 for v in vals)} of {len(recent)} recent "
                        "accepted closures")
                self.accepted.append(cand)
                return [cand]
            _refuse(cand, "consistency", f"contradicts the {len(recent)} recent accepted closure(s): cycle chi2 "
                    f"{cand.pair_chi2:.1f} > {cfg.pair_chi2}")
            return []
        vals = [(chi(o), o) for o in self.pending]
        cand.pair_chi2 = min((v for v, _ in vals), default=math.nan)
        cons = [o for v, o in vals if v <= cfg.pair_chi2]
        if len(cons) + 1 >= cfg.min_cluster:
            for o in cons:
                self.pending.remove(o)
                o.pair_chi2 = min(o.pair_chi2, cand.pair_chi2) if math.isfinite(o.pair_chi2) else cand.pair_chi2
                _accept(o, f"confirmed by a consistent closure at keyframe {cand.kf_to}")
            _accept(cand, f"consistent with {len(cons)} pending closure(s)" if cons else "accepted alone")
            self.accepted += cons + [cand]
            return cons + [cand]
        self.pending.append(cand)
        return []

    def expire(self, newest: int) -> None:
        for o in list(self.pending):
            if newest - o.kf_to > self.cfg.cluster_window or newest >= 10**9:
                self.pending.remove(o)
                _refuse(o, "unconfirmed", f"no consistent second closure within {self.cfg.cluster_window} keyframes")


def _frontend_errors(graph: PoseGraph2D):
    return graph.edge_errors(("odometry", "wheel"))


def _drop(kept: list[LoopEdge], e, why: str) -> None:
    for lp in kept:
        if lp.kf_from == e.i and lp.kf_to == e.j and np.allclose(lp.pose, e.measurement):
            _refuse(lp, "final", why)
            kept.remove(lp)
            return


def _final_check(graph: PoseGraph2D, loops: list[LoopEdge], cfg: SlamConfig) -> list[LoopEdge]:
    """Drop closures that the optimised graph cannot reconcile with the front end:

    1. loop edges whose chi² after the optimisation exceeds ``final_loop_chi2`` (outliers that the robust kernel
       already all but ignores) are removed together and the graph re-optimised (up to three times);
    2. while front-end edges exceed ``frontend_chi2``, the loops whose cycle contains such an edge are tried in
       order of decreasing chi²: the loop is removed and the graph re-optimised; the removal stands when it at
       least halves the front-end excess chi² (the strain was the loop's), otherwise the loop is put back.

    At most ``final_rounds`` re-optimisations in step 2. Returns the loops kept; dropped ones are marked refused
    (stage ``final``)."""
    kept = list(loops)
    for _ in range(3):
        lerr, ledges = graph.edge_errors(("loop",))
        out = [(e, v) for e, v in zip(ledges, lerr, strict=True) if v > cfg.final_loop_chi2]
        if not out:
            break
        for e, v in out:
            graph.edges.remove(e)
            _drop(kept, e, f"loop chi2 {v:.1f} > {cfg.final_loop_chi2} after the optimisation (an outlier)")
        graph.optimize(iterations=cfg.final_iterations)
    tried: set[tuple[int, int]] = set()
    for _ in range(cfg.final_rounds):
        ferr, fedges = _frontend_errors(graph)
        j0 = float(np.clip(ferr - cfg.frontend_chi2, 0, None).sum())
        bad = [fedges[q] for q in np.flatnonzero(ferr > cfg.frontend_chi2)]
        lerr, ledges = graph.edge_errors(("loop",))
        sus = [q for q, e in enumerate(ledges) if (e.i, e.j) not in tried and any(e.i <= b.i and b.j <= e.j
                                                                                   for b in bad)]
        if j0 <= 0 or not sus:
            break
        q = max(sus, key=lambda q: lerr[q])
        e = ledges[q]
        tried.add((e.i, e.j))
        before = graph.poses()
        graph.edges.remove(e)
        graph.optimize(iterations=cfg.final_iterations)
        ferr1, _ = _frontend_errors(graph)
        j1 = float(np.clip(ferr1 - cfg.frontend_chi2, 0, None).sum())
        if j1 <= 0.5 * j0:
            _drop(kept, e, f"removing it cut the front-end excess chi2 from {j0:.1f} to {j1:.1f} ({len(bad)} "
                  f"edges above {cfg.frontend_chi2}; its own chi2 {lerr[q]:.1f})")
        else:
            graph.edges.append(e)
            graph.set_poses(before)
    return kept


def _diagnose(graph: PoseGraph2D, closures: list[LoopEdge], loops: list[LoopEdge], cfg: SlamConfig,
              n_odo_edges) -> dict:
    """Counts of closures by outcome, front-end and loop edge chi² after the final optimisation, warnings."""
    ferr, fedges = _frontend_errors(graph)
    lerr, _ = graph.edge_errors(("loop",))
    refused: dict[str, int] = {}
    for c in closures:
        if c.status == "refused":
            refused[c.stage] = refused.get(c.stage, 0) + 1
    over = np.flatnonzero(ferr > cfg.frontend_chi2)
    out = {
        "closures_verified": len(closures),
        "closures_accepted": len(loops),
        "closures_refused": refused,
        "wheel_edges": int(n_odo_edges[0]),
        "wheel_edges_gated": int(n_odo_edges[1]),
        "frontend_chi2_median": _r(float(np.median(ferr))) if ferr.size else None,
        "frontend_chi2_p99": _r(float(np.percentile(ferr, 99))) if ferr.size else None,
        "frontend_chi2_max": _r(float(ferr.max())) if ferr.size else None,
        "frontend_edges_over": int(over.size),
        "loop_chi2_max": _r(float(lerr.max())) if lerr.size else None,
        "warnings": [],
    }
    if over.size:
        w = fedges[int(over[np.argmax(ferr[over])])]
        out["warnings"].append(
            f"the optimised graph disagrees with the front end beyond its covariance on {over.size} of {ferr.size} "
            f"edges (chi2 > {cfg.frontend_chi2}); worst chi2 {ferr.max():.1f} between keyframes {w.i} and {w.j}")
    n_unconf = refused.get("unconfirmed", 0) + refused.get("consistency", 0) + refused.get("final", 0)
    if n_unconf > max(3, len(loops)):
        out["warnings"].append(f"{n_unconf} closures passed the match scores but failed the consistency checks "
                               f"({len(loops)} accepted): self-similar places or a drifting front end")
    return out


def wheel_odometry_sigmas(cfg: SlamConfig, delta: np.ndarray) -> np.ndarray:
    """(3,) sigmas of a wheel-odometry increment ``delta`` under the noise model of ``cfg``."""
    dist = math.hypot(delta[0], delta[1])
    sxy = cfg.odom_sigma_xy[0] + cfg.odom_sigma_xy[1] * dist
    sth = cfg.odom_sigma_theta[0] + cfg.odom_sigma_theta[1] * abs(delta[2]) + cfg.odom_sigma_theta[2] * dist
    return np.array([sxy, sxy, sth])


def _add_wheel_edge(graph: PoseGraph2D, cfg: SlamConfig, i: int, j: int, odo_i, odo_j, rel: np.ndarray,
                    rel_cov: np.ndarray) -> bool:
    """Add the wheel-odometry edge i -> j unless it disagrees with the scan-matching edge ``rel`` (cov ``rel_cov``)
    by more than ``cfg.odom_gate_chi2``; True when added."""
    d = se2_between(np.asarray(odo_i, float), np.asarray(odo_j, float))
    sig = wheel_odometry_sigmas(cfg, d)
    cov = np.diag(sig**2)
    e = d - rel
    e[2] = wrap_angle(e[2])
    try:
        m2 = float(e @ np.linalg.solve(cov + rel_cov, e))
    except np.linalg.LinAlgError:
        return False
    if not m2 <= cfg.odom_gate_chi2:
        return False
    graph.add_edge(i, j, d, sigmas=sig, kind="wheel")
    return True


def _scan_points(sc, cfg: SlamConfig) -> np.ndarray:
    """Base-frame points of a scan's valid returns nearer than ``cfg.max_range`` to the laser."""
    r = sc.ranges
    keep = sc.valid_mask() & (r < cfg.max_range)
    if keep.all():
        return sc.points("base")
    sub = copy.copy(sc)
    sub.ranges = np.where(keep, r, np.inf)
    return sub.points("base")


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
