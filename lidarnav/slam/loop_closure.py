"""Loop closure for 2D pose-graph SLAM: candidates, a correlative scan-to-submap matcher, PL-ICP verification.

1. **Candidates** (:func:`find_candidates`): earlier keyframes whose current estimate lies within
   ``search_radius`` of the new keyframe and that are at least ``min_keyframe_gap`` keyframes (and
   ``min_time_gap`` seconds) older, nearest first.
2. **Correlative scan matching** (Olson 2009, "Real-time correlative scan matching"; Cartographer's branch and
   bound, Hess et al. 2016): the submap (several keyframe scans around the candidate, in the candidate's frame)
   is rasterised into a likelihood field ``exp(-d² / 2σ²)`` (``d`` distance to the nearest submap point,
   from ``scipy.ndimage.distance_transform_edt``). A pyramid of max-pooled grids (level ``h`` holds the maximum
   over a ``2^h × 2^h`` window of the finest cells) gives admissible upper bounds, so a depth-first branch and
   bound over (angle, x-offset, y-offset) finds the *exact* best discrete pose in a window of ± several metres
   and ± tens of degrees while scoring only a small part of it (numba kernel ``_bnb_search``). The angular
   step is Cartographer's ``acos(1 - r² / 2 d_max²)`` (``r`` the resolution, ``d_max`` the scan's far range).
   Score = mean likelihood of the scan points (0…1).
3. **Refinement and acceptance** (:func:`verify_loop`): PL-ICP (``lidarnav.slam.icp2d.match_scans``) from the
   correlative pose; the closure is accepted when the correlative score, the ICP inlier ratio and mean error
   pass their thresholds. The edge covariance is the ICP covariance, floored.

Frames: submap points are in the candidate keyframe's base frame, scan points in the new keyframe's base frame;
every returned pose is the new keyframe expressed in the candidate keyframe's frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from scipy import ndimage

from lidarnav.errors import ConfigError, MatchError
from lidarnav.slam.icp2d import IcpConfig, ReferenceScan, match_scans


@dataclass(frozen=True)
class LoopClosureConfig:
    """Loop-closure parameters (metres, radians unless the name says deg)."""

    search_radius: float = 8.0  # candidate keyframes within this distance of the current estimate
    min_keyframe_gap: int = 40  # a candidate is at least this many keyframes older ...
    min_time_gap: float = 20.0  # ... and this many seconds older
    max_candidates: int = 2  # verified per new keyframe (nearest first)
    submap_keyframes: int = 5  # keyframes on each side of the candidate in its submap
    resolution: float = 0.05  # likelihood-field cell (m)
    sigma: float = 0.07  # likelihood-field spread (m)
    linear_window: float = 3.0  # ± search window in x and y (m)
    angular_window_deg: float = 30.0  # ± search window in theta (deg)
    depth: int = 6  # branch-and-bound pyramid levels (top cells span 2^depth cells)
    max_range: float = 25.0  # scan points farther than this are not used for matching
    max_scan_points: int = 250  # scan subsampled to at most this many points for the correlative search
    min_score: float = 0.55  # correlative score needed (mean likelihood of the scan points)
    min_inlier_ratio: float = 0.7  # ICP inlier ratio needed
    max_mean_error: float = 0.05  # ICP mean residual allowed (m)
    cov_floor: tuple[float, float, float] = (0.02, 0.02, math.radians(0.5))  # sigma floor of a loop edge
    icp: IcpConfig = field(default_factory=lambda: IcpConfig(max_correspondence_dist=0.3, max_linear_correction=0.5,
                                                             max_angular_correction_deg=10.0))

    def __post_init__(self) -> None:
        checks = [
            ("search_radius", self.search_radius > 0),
            ("min_keyframe_gap", self.min_keyframe_gap >= 1),
            ("min_time_gap", self.min_time_gap >= 0),
            ("max_candidates", self.max_candidates >= 1),
            ("submap_keyframes", self.submap_keyframes >= 0),
            ("resolution", self.resolution > 0),
            ("sigma", self.sigma > 0),
            ("linear_window", self.linear_window >= 0),
            ("angular_window_deg", 0 <= self.angular_window_deg <= 180),
            ("depth", 0 <= self.depth <= 12),
            ("max_range", self.max_range > 0),
            ("max_scan_points", self.max_scan_points >= 10),
            ("min_score", 0 <= self.min_score <= 1),
            ("min_inlier_ratio", 0 <= self.min_inlier_ratio <= 1),
            ("max_mean_error", self.max_mean_error > 0),
        ]
        for name, ok in checks:
            if not ok:
                raise ConfigError(f"LoopClosureConfig.{name} is out of range: {getattr(self, name)!r}")

    def replace(self, **kw) -> LoopClosureConfig:
        from dataclasses import replace

        return replace(self, **kw)


# --------------------------------------------------------------------------------------------- kernels
@njit(cache=True)
def _node_score(grid, cx, cy, x0, y0):
    ny, nx = grid.shape
    s = 0.0
    for k in range(cx.shape[0]):
        ix = cx[k] + x0
        iy = cy[k] + y0
        if 0 <= ix < nx and 0 <= iy < ny:
            s += grid[iy, ix]
    return s


@njit(cache=True)
def _bnb_search(pyr, cxs, cys, wx, wy, depth, min_total):
    """Depth-first branch and bound. pyr (depth+1, ny, nx); cxs/cys (A, M) cell indices at zero offset.

    Returns (angle index, dx, dy, total score) of the best leaf above ``min_total``, or angle -1.
    """
    A = cxs.shape[0]
    top = 1 << depth
    nxs = (2 * wx) // top + 1
    nys = (2 * wy) // top + 1
    ntop = A * nxs * nys
    cap = ntop + 4 * (depth + 1) + 8
    sa = np.empty(cap, np.int64)
    sx = np.empty(cap, np.int64)
    sy = np.empty(cap, np.int64)
    sh = np.empty(cap, np.int64)
    ss = np.empty(cap, np.float64)
    # top level, scored and pushed in ascending order so the best is popped first
    ta = np.empty(ntop, np.int64)
    tx = np.empty(ntop, np.int64)
    ty = np.empty(ntop, np.int64)
    tsc = np.empty(ntop, np.float64)
    n = 0
    for a in range(A):
        for i in range(nxs):
            for j in range(nys):
                x0 = -wx + i * top
                y0 = -wy + j * top
                ta[n] = a
                tx[n] = x0
                ty[n] = y0
                tsc[n] = _node_score(pyr[depth], cxs[a], cys[a], x0, y0)
                n += 1
    order = np.argsort(tsc)
    sp = 0
    for q in range(ntop):
        k = order[q]
        sa[sp] = ta[k]
        sx[sp] = tx[k]
        sy[sp] = ty[k]
        sh[sp] = depth
        ss[sp] = tsc[k]
        sp += 1
    best = min_total
    ba, bx, by = -1, 0, 0
    csc = np.empty(4, np.float64)
    cxx = np.empty(4, np.int64)
    cyy = np.empty(4, np.int64)
    while sp > 0:
        sp -= 1
        a, x0, y0, h, s = sa[sp], sx[sp], sy[sp], sh[sp], ss[sp]
        if s <= best:
            continue
        if h == 0:
            best = s
            ba, bx, by = a, x0, y0
            continue
        w = 1 << (h - 1)
        m = 0
        for ox in range(2):
            for oy in range(2):
                xc = x0 + ox * w
                yc = y0 + oy * w
                if xc > wx or yc > wy:
                    continue
                cs = _node_score(pyr[h - 1], cxs[a], cys[a], xc, yc)
                if cs > best:
                    csc[m] = cs
                    cxx[m] = xc
                    cyy[m] = yc
                    m += 1
        # push children in ascending score order (simple insertion sort on <= 4 items)
        for i in range(1, m):
            v, vx, vy = csc[i], cxx[i], cyy[i]
            j = i - 1
            while j >= 0 and csc[j] > v:
                csc[j + 1], cxx[j + 1], cyy[j + 1] = csc[j], cxx[j], cyy[j]
                j -= 1
            csc[j + 1], cxx[j + 1], cyy[j + 1] = v, vx, vy
        for i in range(m):
            sa[sp] = a
            sx[sp] = cxx[i]
            sy[sp] = cyy[i]
            sh[sp] = h - 1
            ss[sp] = csc[i]
            sp += 1
    return ba, bx, by, best


# --------------------------------------------------------------------------------------------- matcher
@dataclass
class CsmResult:
    pose: np.ndarray  # (3,) scan frame in submap frame
    score: float  # mean likelihood of the scan points at the best pose (0 when nothing beat min_score)
    found: bool
    angles_searched: int = 0


class CorrelativeMatcher:
    """A submap prepared for correlative matching: likelihood field + max-pooled pyramid."""

    def __init__(self, points, config: LoopClosureConfig | None = None) -> None:
        self.config = cfg = config or LoopClosureConfig()
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise MatchError(f"CorrelativeMatcher: points must be (N, 2), got {pts.shape}")
        pts = pts[np.isfinite(pts).all(axis=1)]
        if pts.shape[0] < 10:
            raise MatchError(f"CorrelativeMatcher: need >= 10 finite submap points, got {pts.shape[0]}")
        self.points = pts
        r = cfg.resolution
        pad = (1 << cfg.depth) + int(math.ceil(3 * cfg.sigma / r)) + 2
        lo = pts.min(axis=0)
        hi = pts.max(axis=0)
        self.origin = lo - pad * r
        nx = int(math.ceil((hi[0] - lo[0]) / r)) + 2 * pad + 1
        ny = int(math.ceil((hi[1] - lo[1]) / r)) + 2 * pad + 1
        occ = np.zeros((ny, nx), dtype=bool)
        ij = np.floor((pts - self.origin) / r).astype(np.int64)
        occ[ij[:, 1], ij[:, 0]] = True
        d = ndimage.distance_transform_edt(~occ) * r
        field_ = np.exp(-0.5 * (d / cfg.sigma) ** 2).astype(np.float32)
        field_[d > 3 * cfg.sigma] = 0.0
        self.field = field_
        self.pyramid = self._pyramid(field_, cfg.depth)

    @staticmethod
    def _pyramid(g: np.ndarray, depth: int) -> np.ndarray:
        levels = [g]
        for h in range(1, depth + 1):
            prev = levels[-1]
            w = 1 << (h - 1)
            cur = prev.copy()
            cur[:, :-w] = np.maximum(cur[:, :-w], prev[:, w:])
            tmp = cur.copy()
            cur[:-w, :] = np.maximum(cur[:-w, :], tmp[w:, :])
            levels.append(cur)
        return np.ascontiguousarray(np.stack(levels))

    def score(self, scan_points, pose) -> float:
        """Mean likelihood of the scan points at ``pose`` (nearest cell)."""
        p = _transform(np.asarray(scan_points, float), pose)
        ij = np.floor((p - self.origin) / self.config.resolution).astype(np.int64)
        ny, nx = self.field.shape
        ok = (ij[:, 0] >= 0) & (ij[:, 0] < nx) & (ij[:, 1] >= 0) & (ij[:, 1] < ny)
        s = np.zeros(p.shape[0])
        s[ok] = self.field[ij[ok, 1], ij[ok, 0]]
        return float(s.mean()) if s.size else 0.0

    def match(self, scan_points, guess, linear_window: float | None = None,
              angular_window: float | None = None) -> CsmResult:
        """Best pose of the scan in the submap frame within the window around ``guess`` (exact on the lattice)."""
        cfg = self.config
        lw = cfg.linear_window if linear_window is None else float(linear_window)
        aw = math.radians(cfg.angular_window_deg) if angular_window is None else float(angular_window)
        g = np.asarray(guess, float).reshape(3)
        pts = prepare_scan(scan_points, cfg)
        if pts.shape[0] < 10:
            return CsmResult(g.copy(), 0.0, False)
        r = cfg.resolution
        dmax = float(np.percentile(np.hypot(pts[:, 0], pts[:, 1]), 90))
        dmax = max(dmax, 3 * r)
        step = math.acos(max(-1.0, 1.0 - r * r / (2.0 * dmax * dmax)))
        na = int(math.ceil(aw / step)) if aw > 0 else 0
        angles = g[2] + step * np.arange(-na, na + 1)
        c, s = np.cos(angles)[:, None], np.sin(angles)[:, None]
        X = c * pts[None, :, 0] - s * pts[None, :, 1] + g[0]
        Y = s * pts[None, :, 0] + c * pts[None, :, 1] + g[1]
        cxs = np.ascontiguousarray(np.floor((X - self.origin[0]) / r).astype(np.int64))
        cys = np.ascontiguousarray(np.floor((Y - self.origin[1]) / r).astype(np.int64))
        w = int(round(lw / r))
        m = pts.shape[0]
        a, dx, dy, tot = _bnb_search(self.pyramid, cxs, cys, w, w, cfg.depth, cfg.min_score * m)
        if a < 0:
            return CsmResult(g.copy(), 0.0, False, len(angles))
        pose = np.array([g[0] + dx * r, g[1] + dy * r, _wrap(angles[a])])
        return CsmResult(pose, float(tot) / m, True, len(angles))


def prepare_scan(scan_points, cfg: LoopClosureConfig) -> np.ndarray:
    """Finite points within ``max_range``, thinned evenly to at most ``max_scan_points``."""
    p = np.asarray(scan_points, float)
    p = p[np.isfinite(p).all(axis=1)]
    p = p[np.hypot(p[:, 0], p[:, 1]) < cfg.max_range]
    if p.shape[0] > cfg.max_scan_points:
        idx = np.linspace(0, p.shape[0] - 1, cfg.max_scan_points).round().astype(np.int64)
        p = p[idx]
    return np.ascontiguousarray(p)


def _transform(p: np.ndarray, pose) -> np.ndarray:
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.stack([c * p[:, 0] - s * p[:, 1] + pose[0], s * p[:, 0] + c * p[:, 1] + pose[1]], axis=1)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


# --------------------------------------------------------------------------------------------- verification
@dataclass
class LoopResult:
    accepted: bool
    pose: np.ndarray  # (3,) scan frame in submap frame (refined when accepted)
    cov: np.ndarray  # (3, 3)
    score: float  # correlative score
    inlier_ratio: float = 0.0
    mean_error: float = math.inf
    reason: str = ""
    csm_pose: np.ndarray | None = None


def verify_loop(submap_points, scan_points, guess, config: LoopClosureConfig | None = None,
                matcher: CorrelativeMatcher | None = None, reference: ReferenceScan | None = None,
                linear_window: float | None = None, angular_window: float | None = None) -> LoopResult:
    """Correlative search around ``guess`` (windows: the config's unless given, m and rad) then PL-ICP; accept or
    reject with a reason."""
    cfg = config or LoopClosureConfig()
    g = np.asarray(guess, float).reshape(3)
    nan3 = np.full((3, 3), np.nan)
    try:
        m = matcher or CorrelativeMatcher(submap_points, cfg)
    except MatchError as e:
        return LoopResult(False, g, nan3, 0.0, reason=str(e))
    cs = m.match(scan_points, g, linear_window, angular_window)
    if not cs.found:
        return LoopResult(False, g, nan3, 0.0, reason=f"correlative score below {cfg.min_score}")
    ref = reference if reference is not None else ReferenceScan(submap_points, cfg.icp)
    scan = np.asarray(scan_points, float)
    scan = scan[np.hypot(scan[:, 0], scan[:, 1]) < cfg.max_range]
    r = match_scans(ref, scan, cs.pose, cfg.icp)
    out = LoopResult(False, r.pose.copy(), nan3, cs.score, r.inlier_ratio, r.mean_error, csm_pose=cs.pose)
    if not r.valid:
        out.reason = f"ICP refinement failed: {r.reason}"
        return out
    if r.inlier_ratio < cfg.min_inlier_ratio:
        out.reason = f"ICP inlier ratio {r.inlier_ratio:.2f} < {cfg.min_inlier_ratio}"
        return out
    if r.mean_error > cfg.max_mean_error:
        out.reason = f"ICP mean error {r.mean_error:.3f} m > {cfg.max_mean_error}"
        return out
    floor = np.diag(np.asarray(cfg.cov_floor, float) ** 2)
    cov = r.cov if np.all(np.isfinite(r.cov)) else floor
    out.cov = 0.5 * (cov + cov.T) + floor
    out.accepted = True
    return out


def find_candidates(poses, times, current: int, config: LoopClosureConfig | None = None,
                    exclude: set[int] | None = None, radius=None) -> list[int]:
    """Indices (into ``poses``) of earlier keyframes near keyframe ``current``, nearest first; ``radius`` (a number,
    or one per earlier keyframe) replaces ``config.search_radius``."""
    cfg = config or LoopClosureConfig()
    poses = np.asarray(poses, float)
    times = np.asarray(times, float)
    last = current - cfg.min_keyframe_gap
    if last < 0:
        return []
    d = np.hypot(poses[: last + 1, 0] - poses[current, 0], poses[: last + 1, 1] - poses[current, 1])
    rad = cfg.search_radius if radius is None else np.broadcast_to(np.asarray(radius, float), (len(poses),))[: last + 1]
    ok = (d <= rad) & (times[current] - times[: last + 1] >= cfg.min_time_gap)
    idx = np.flatnonzero(ok)
    idx = idx[np.argsort(d[idx], kind="stable")]
    out: list[int] = []
    for k in idx:
        k = int(k)
        if exclude and k in exclude:
            continue
        # spread the candidates: skip ones right next to an already chosen candidate
        if any(abs(k - o) < max(cfg.submap_keyframes, 1) for o in out):
            continue
        out.append(k)
        if len(out) >= cfg.max_candidates:
            break
    return out


# --------------------------------------------------------------------------------------------- consistency
def se2_adjoint(pose) -> np.ndarray:
    """Adjoint of an SE(2) pose (x, y, theta) acting on tangents ordered (x, y, theta)."""
    x, y, th = float(pose[0]), float(pose[1]), float(pose[2])
    c, s = math.cos(th), math.sin(th)
    return np.array([[c, -s, y], [s, c, -x], [0.0, 0.0, 1.0]])


def chain_covariance(rels, covs) -> np.ndarray:
    """Covariance of the composition ``rels[0] (+) rels[1] (+) ...`` (right perturbations, in the frame of the
    chain's end) from the independent edge covariances ``covs``."""
    sig = np.zeros((3, 3))
    for z, s in zip(rels, covs, strict=True):
        a = se2_adjoint(_se2_inv(np.asarray(z, float)))
        sig = a @ sig @ a.T + s
    return sig


def _se2_inv(p: np.ndarray) -> np.ndarray:
    c, s = math.cos(p[2]), math.sin(p[2])
    return np.array([-c * p[0] - s * p[1], s * p[0] - c * p[1], -p[2]])


def se2_residual(measured, predicted) -> np.ndarray:
    """``measured^-1 (+) predicted`` as (dx, dy, dtheta) with the angle wrapped."""
    m, p = np.asarray(measured, float), np.asarray(predicted, float)
    c, s = math.cos(m[2]), math.sin(m[2])
    dx, dy = p[0] - m[0], p[1] - m[1]
    return np.array([c * dx + s * dy, -s * dx + c * dy, _wrap(p[2] - m[2])])


def mahalanobis2(r, cov) -> float:
    """``r^T cov^-1 r`` (inf when ``cov`` is singular)."""
    try:
        return float(np.asarray(r) @ np.linalg.solve(np.asarray(cov, float), np.asarray(r)))
    except np.linalg.LinAlgError:
        return math.inf


def isotropic_bound(cov, lever: float = 0.0) -> np.ndarray:
    """A diagonal covariance that bounds ``cov`` in any planar rotation: the larger translational eigenvalue on
    both axes, plus the rotation's variance times ``lever``² (a rotation error moved ``lever`` metres away)."""
    c = np.asarray(cov, float)
    lam = float(np.linalg.eigvalsh(0.5 * (c[:2, :2] + c[:2, :2].T))[-1])
    lam += float(c[2, 2]) * lever * lever
    return np.diag([lam, lam, float(c[2, 2])])


def pair_consistency(z1, cov1, a: int, b: int, z2, cov2, c: int, d: int, poses, chain_cov) -> float:
    """Chi² of the cycle of two loop closures (``a -> b`` measured ``z1``, ``c -> d`` measured ``z2``) closed by the
    estimated motion ``a -> c`` on the old side and ``d -> b`` on the new side; ``chain_cov(i, j)`` gives the front
    end's covariance of the motion between keyframes ``i`` and ``j``. Small (≲ 11.3, 3 dof 99 %) when both closures
    agree on where the new part of the trajectory lies in the old one."""
    P = np.asarray(poses, float)

    def between(i, j):
        return se2_residual(P[i], P[j]) if i != j else np.zeros(3)

    t_ac, t_db = between(a, c), between(d, b)
    z2 = np.asarray(z2, float)
    pred = _compose(_compose(t_ac, z2), t_db)
    r = se2_residual(z1, pred)
    lever = math.hypot(z2[0], z2[1]) + math.hypot(t_db[0], t_db[1])
    sig = isotropic_bound(cov1) + isotropic_bound(cov2, math.hypot(t_db[0], t_db[1]))
    if a != c:
        sig = sig + isotropic_bound(chain_cov(min(a, c), max(a, c)), lever)
    if b != d:
        sig = sig + isotropic_bound(chain_cov(min(b, d), max(b, d)))
    return mahalanobis2(r, sig)


def _compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], _wrap(a[2] + b[2])])
