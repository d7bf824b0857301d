"""Planar scan matching: Censi's point-to-line ICP (PL-ICP, as CSM / ``laser_scan_matcher`` do it) and point-to-point.

``match_scans(ref, cur, init, config)`` returns the pose of the *cur* scan's frame expressed in the *ref* scan's
frame, ``(x, y, theta)``: a point ``p`` of ``cur`` lies at ``R(theta) p + (x, y)`` in the ref frame.

One iteration, as in Censi (2008), "An ICP variant using a point-to-line metric":

1. **Normals of the reference** (numba): for each reference point, the contiguous run of up to
   ``normal_neighbours`` points on either side whose consecutive gaps are below ``max_neighbour_dist`` is fitted by
   a line (2x2 PCA); a point with fewer than two usable neighbours gets no normal and takes no part in point-to-line
   matching (that is "skip where neighbours are too far apart" - depth jumps, isolated returns). With
   ``normal_method="knn"`` the neighbours are the nearest points instead (for merged submaps not in beam order).
2. **Correspondences**: every current point, moved by the current estimate, takes its nearest reference point
   (a numba uniform-grid search, cell = ``max_correspondence_dist``), rejected beyond ``max_correspondence_dist``.
3. **Trimming**: the pairs are ranked by their point-to-line distance and only the best ``outliers_maxPerc``
   fraction is kept (and, with ``outliers_adaptive`` = k > 0, none whose residual exceeds k x the median residual,
   at least 1 cm: the fraction then adapts to the clutter of the scene - people, glass - instead of being fixed).
4. **Closed-form step** (numba): the cost ``sum_i (R p_i + t - q_i)^T n_i n_i^T (R p_i + t - q_i)`` is a quadratic in
   ``x = (t_x, t_y, cos th, sin th)`` under the constraint ``cos^2 + sin^2 = 1``. We solve it exactly as Censi does,
   with a Lagrange multiplier: the translation is eliminated in closed form (Schur complement), which leaves
   ``min r^T S r + h^T r`` over unit vectors ``r``; with ``S = Q diag(s) Q^T`` the stationarity condition
   ``(S + lambda I) r = -h / 2`` plus ``|r| = 1`` is Censi's quartic in ``lambda``. Instead of the four roots of the
   polynomial we take the one that is the global minimum directly: the root of the (monotone) secular equation with
   ``lambda > -min(s)``, found by bisection to machine precision, plus the trust-region "hard case". Unlike a
   linearised Gauss-Newton step this is exact for any rotation.
   Point-to-point mode uses the SVD (Kabsch) solution instead.
5. Convergence when the change of the estimate is below ``epsilon_xy`` and ``epsilon_theta``, else at most
   ``max_iterations`` iterations.

Quality: at the solution the 3x3 Gauss-Newton Hessian ``H = J^T J`` of the residuals gives the covariance
``sigma^2 H^-1`` (``sigma^2`` the residual variance) and a degeneracy test - the eigenvalues of ``H`` with the
rotation column scaled by the RMS point range (so every axis is in metres): a featureless corridor leaves the
direction along it unobservable and the match is reported ``valid=False`` instead of returning a wild pose.
Too few points (< ``min_points`` after dropping NaN), too few correspondences, or a correction larger than
``max_linear_correction`` / ``max_angular_correction_deg`` from the initial guess also give ``valid=False`` with a
``reason``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from lidarnav.errors import ConfigError, MatchError


@dataclass(frozen=True)
class IcpConfig:
    """Scan-matcher parameters (names follow CSM / ``laser_scan_matcher`` where they exist)."""

    max_iterations: int = 40  # hard cap on ICP iterations
    max_correspondence_dist: float = 0.5  # m; pairs farther apart than this are not correspondences
    outliers_maxPerc: float = 0.90  # fraction of the (distance-gated) pairs kept, the best ones by residual
    outliers_adaptive: float = 0.0  # > 0: also drop pairs whose residual exceeds this x the median one (>= 1 cm)
    epsilon_xy: float = 1e-4  # m; stop when the translation changes less than this ...
    epsilon_theta: float = 1e-4  # rad; ... and the rotation less than this
    use_point_to_line_distance: bool = True  # False: point-to-point ICP (SVD step)
    max_angular_correction_deg: float = 45.0  # a result farther than this from the initial guess is invalid
    max_linear_correction: float = 0.5  # m; likewise for the translation
    min_points: int = 10  # fewer valid points in either scan -> invalid
    min_correspondences: int = 10  # fewer trimmed pairs -> invalid
    normal_neighbours: int = 2  # points used on each side to fit a reference normal
    max_neighbour_dist: float = 0.5  # m; a gap larger than this between consecutive points ends the normal window
    normal_method: str = "scan"  # "scan": neighbours by index (ref in beam order); "knn": nearest neighbours
    # (2 * normal_neighbours + 1 of them within max_neighbour_dist) - for merged submaps that are not in beam order
    degeneracy_ratio: float = 1e-2  # min/max eigenvalue of the (metric-scaled) Hessian below this -> degenerate
    min_sigma: float = 0.005  # m; floor of the residual standard deviation used for the covariance

    def __post_init__(self) -> None:
        checks = [
            ("max_iterations", self.max_iterations >= 1, "must be >= 1"),
            ("max_correspondence_dist", self.max_correspondence_dist > 0, "must be > 0"),
            ("outliers_maxPerc", 0 < self.outliers_maxPerc <= 1, "must be in (0, 1]"),
            ("outliers_adaptive", self.outliers_adaptive >= 0, "must be >= 0"),
            ("epsilon_xy", self.epsilon_xy > 0, "must be > 0"),
            ("epsilon_theta", self.epsilon_theta > 0, "must be > 0"),
            ("max_angular_correction_deg", self.max_angular_correction_deg > 0, "must be > 0"),
            ("max_linear_correction", self.max_linear_correction > 0, "must be > 0"),
            ("min_points", self.min_points >= 3, "must be >= 3"),
            ("min_correspondences", self.min_correspondences >= 3, "must be >= 3"),
            ("normal_neighbours", self.normal_neighbours >= 1, "must be >= 1"),
            ("max_neighbour_dist", self.max_neighbour_dist > 0, "must be > 0"),
            ("degeneracy_ratio", 0 <= self.degeneracy_ratio < 1, "must be in [0, 1)"),
            ("min_sigma", self.min_sigma >= 0, "must be >= 0"),
            ("normal_method", self.normal_method in ("scan", "knn"), "must be 'scan' or 'knn'"),
        ]
        for name, ok, what in checks:
            if not ok:
                raise ConfigError(f"IcpConfig.{name} {what}, got {getattr(self, name)!r}")

    def replace(self, **kw) -> IcpConfig:
        from dataclasses import replace

        return replace(self, **kw)


@dataclass
class MatchResult:
    """Outcome of one scan match. ``pose``: cur frame in ref frame (x, y, theta)."""

    pose: np.ndarray
    cov: np.ndarray = field(default_factory=lambda: np.full((3, 3), np.nan))
    inlier_ratio: float = 0.0  # trimmed correspondences / valid current points
    mean_error: float = math.inf  # m, mean residual (point-to-line or point-to-point distance) of the inliers
    iterations: int = 0
    converged: bool = False
    valid: bool = False
    reason: str = ""  # empty when valid
    n_correspondences: int = 0
    degeneracy: float = 0.0  # min/max eigenvalue ratio of the scaled Hessian (0 = fully degenerate)


# --------------------------------------------------------------------------------------------- numba kernels


@njit(cache=True)
def _normals(p: np.ndarray, k: int, max_gap: float) -> np.ndarray:
    """Unit normals of ordered points from a PCA line fit over contiguous neighbours; NaN where not enough."""
    n = p.shape[0]
    out = np.full((n, 2), np.nan)
    g2 = max_gap * max_gap
    for i in range(n):
        lo = i
        while lo > 0 and i - lo < k:
            dx = p[lo, 0] - p[lo - 1, 0]
            dy = p[lo, 1] - p[lo - 1, 1]
            if dx * dx + dy * dy > g2:
                break
            lo -= 1
        hi = i
        while hi < n - 1 and hi - i < k:
            dx = p[hi + 1, 0] - p[hi, 0]
            dy = p[hi + 1, 1] - p[hi, 1]
            if dx * dx + dy * dy > g2:
                break
            hi += 1
        cnt = hi - lo + 1
        if cnt < 3:
            continue
        mx = 0.0
        my = 0.0
        for j in range(lo, hi + 1):
            mx += p[j, 0]
            my += p[j, 1]
        mx /= cnt
        my /= cnt
        sxx = 0.0
        sxy = 0.0
        syy = 0.0
        for j in range(lo, hi + 1):
            dx = p[j, 0] - mx
            dy = p[j, 1] - my
            sxx += dx * dx
            sxy += dx * dy
            syy += dy * dy
        phi = 0.5 * math.atan2(2.0 * sxy, sxx - syy)  # direction of the line
        nx = -math.sin(phi)
        ny = math.cos(phi)
        if nx * p[i, 0] + ny * p[i, 1] > 0.0:  # point the normal toward the sensor
            nx = -nx
            ny = -ny
        out[i, 0] = nx
        out[i, 1] = ny
    return out


@njit(cache=True)
def _grid_build(p: np.ndarray, cell: float):
    """Bucket points into a dense uniform grid (CSR: ``start`` per cell, ``order`` of point indices)."""
    n = p.shape[0]
    x0 = p[:, 0].min() - cell
    y0 = p[:, 1].min() - cell
    nx = int((p[:, 0].max() - x0) / cell) + 2
    ny = int((p[:, 1].max() - y0) / cell) + 2
    cid = np.empty(n, dtype=np.int64)
    counts = np.zeros(nx * ny + 1, dtype=np.int64)
    for i in range(n):
        cx = int((p[i, 0] - x0) / cell)
        cy = int((p[i, 1] - y0) / cell)
        cid[i] = cy * nx + cx
        counts[cid[i] + 1] += 1
    for c in range(nx * ny):
        counts[c + 1] += counts[c]
    order = np.empty(n, dtype=np.int64)
    fill = counts[:-1].copy()
    for i in range(n):
        order[fill[cid[i]]] = i
        fill[cid[i]] += 1
    return counts, order, x0, y0, nx, ny


@njit(cache=True)
def _grid_nearest(p, q, start, order, x0, y0, nx, ny, cell, dmax):
    """Nearest point of ``p`` (bucketed) to every query in ``q`` within ``dmax`` (<= cell); -1 when none."""
    m = q.shape[0]
    idx = np.full(m, -1, dtype=np.int64)
    dist = np.full(m, np.inf)
    d2max = dmax * dmax
    for k in range(m):
        fx = (q[k, 0] - x0) / cell
        fy = (q[k, 1] - y0) / cell
        if not (fx > -1.0 and fy > -1.0 and fx < nx and fy < ny):
            continue
        cx = int(math.floor(fx))
        cy = int(math.floor(fy))
        best = d2max
        bi = -1
        # own cell first, then the 8 neighbours, skipping a cell that cannot hold anything closer than the best
        for t9 in range(9):
            if t9 == 0:
                xx, yy = cx, cy
            else:
                u = t9 - 1 if t9 <= 4 else t9
                xx, yy = cx - 1 + u % 3, cy - 1 + u // 3
            if xx < 0 or yy < 0 or xx >= nx or yy >= ny:
                continue
            if t9 > 0:
                gxd = 0.0 if xx == cx else ((fx - cx) if xx < cx else (cx + 1 - fx)) * cell
                gyd = 0.0 if yy == cy else ((fy - cy) if yy < cy else (cy + 1 - fy)) * cell
                if gxd * gxd + gyd * gyd >= best:
                    continue
            c = yy * nx + xx
            for t in range(start[c], start[c + 1]):
                i = order[t]
                dx = p[i, 0] - q[k, 0]
                dy = p[i, 1] - q[k, 1]
                d2 = dx * dx + dy * dy
                if d2 <= best:
                    best = d2
                    bi = i
        if bi >= 0:
            idx[k] = bi
            dist[k] = math.sqrt(best)
    return idx, dist


@njit(cache=True)
def _normals_knn(p: np.ndarray, nb: np.ndarray, dist: np.ndarray, max_gap: float) -> np.ndarray:
    """Unit normals from a PCA of each point's k nearest neighbours (``nb``/``dist`` from a k-d tree query)."""
    n = p.shape[0]
    out = np.full((n, 2), np.nan)
    for i in range(n):
        cnt = 0
        mx = 0.0
        my = 0.0
        for t in range(nb.shape[1]):
            if dist[i, t] <= max_gap and nb[i, t] < n:
                mx += p[nb[i, t], 0]
                my += p[nb[i, t], 1]
                cnt += 1
        if cnt < 3:
            continue
        mx /= cnt
        my /= cnt
        sxx = 0.0
        sxy = 0.0
        syy = 0.0
        for t in range(nb.shape[1]):
            if dist[i, t] <= max_gap and nb[i, t] < n:
                dx = p[nb[i, t], 0] - mx
                dy = p[nb[i, t], 1] - my
                sxx += dx * dx
                sxy += dx * dy
                syy += dy * dy
        phi = 0.5 * math.atan2(2.0 * sxy, sxx - syy)
        nx = -math.sin(phi)
        ny = math.cos(phi)
        if nx * p[i, 0] + ny * p[i, 1] > 0.0:
            nx = -nx
            ny = -ny
        out[i, 0] = nx
        out[i, 1] = ny
    return out


@njit(cache=True)
def _transform(p: np.ndarray, x: float, y: float, th: float) -> np.ndarray:
    c = math.cos(th)
    s = math.sin(th)
    out = np.empty_like(p)
    for i in range(p.shape[0]):
        out[i, 0] = c * p[i, 0] - s * p[i, 1] + x
        out[i, 1] = s * p[i, 0] + c * p[i, 1] + y
    return out


@njit(cache=True)
def _solve_pl(p: np.ndarray, q: np.ndarray, nrm: np.ndarray, point_to_line: bool) -> np.ndarray:
    """Exact minimiser of sum (R p + t - q)^T C (R p + t - q), C = n n^T (or I); returns (x, y, theta, ok)."""
    M = np.zeros((4, 4))
    g = np.zeros(4)
    for i in range(p.shape[0]):
        px = p[i, 0]
        py = p[i, 1]
        if point_to_line:
            nx = nrm[i, 0]
            ny = nrm[i, 1]
            c00 = nx * nx
            c01 = nx * ny
            c11 = ny * ny
        else:
            c00 = 1.0
            c01 = 0.0
            c11 = 1.0
        # Mi = [[1, 0, px, -py], [0, 1, py, px]];  Mi^T C Mi and -2 Mi^T C q
        m0 = (1.0, 0.0, px, -py)
        m1 = (0.0, 1.0, py, px)
        cq0 = c00 * q[i, 0] + c01 * q[i, 1]
        cq1 = c01 * q[i, 0] + c11 * q[i, 1]
        for a in range(4):
            ca0 = c00 * m0[a] + c01 * m1[a]
            ca1 = c01 * m0[a] + c11 * m1[a]
            g[a] += -2.0 * (m0[a] * cq0 + m1[a] * cq1)
            for b in range(4):
                M[a, b] += ca0 * m0[b] + ca1 * m1[b]
    res = np.zeros(4)
    # translation block; a tiny ridge keeps a rank-1 block (corridor) solvable - degeneracy is judged elsewhere
    a00 = M[0, 0]
    a01 = M[0, 1]
    a11 = M[1, 1]
    ridge = 1e-9 * (a00 + a11) + 1e-12
    a00 += ridge
    a11 += ridge
    det = a00 * a11 - a01 * a01
    if not det > 0.0:
        return res
    i00 = a11 / det
    i01 = -a01 / det
    i11 = a00 / det
    # B = M[0:2, 2:4]; Ainv B
    ab00 = i00 * M[0, 2] + i01 * M[1, 2]
    ab01 = i00 * M[0, 3] + i01 * M[1, 3]
    ab10 = i01 * M[0, 2] + i11 * M[1, 2]
    ab11 = i01 * M[0, 3] + i11 * M[1, 3]
    s00 = M[2, 2] - (M[0, 2] * ab00 + M[1, 2] * ab10)
    s01 = M[2, 3] - (M[0, 2] * ab01 + M[1, 2] * ab11)
    s11 = M[3, 3] - (M[0, 3] * ab01 + M[1, 3] * ab11)
    ag0 = i00 * g[0] + i01 * g[1]
    ag1 = i01 * g[0] + i11 * g[1]
    h0 = g[2] - (M[0, 2] * ag0 + M[1, 2] * ag1)
    h1 = g[3] - (M[0, 3] * ag0 + M[1, 3] * ag1)
    # eigen-decomposition of the symmetric 2x2 S
    phi = 0.5 * math.atan2(2.0 * s01, s00 - s11)
    e0x = math.cos(phi)
    e0y = math.sin(phi)
    e1x = -e0y
    e1y = e0x
    w0 = s00 * e0x * e0x + 2.0 * s01 * e0x * e0y + s11 * e0y * e0y
    w1 = s00 * e1x * e1x + 2.0 * s01 * e1x * e1y + s11 * e1y * e1y
    hp0 = e0x * h0 + e0y * h1
    hp1 = e1x * h0 + e1y * h1
    # min r^T S r + h^T r over |r| = 1: r = -(S + l I)^-1 h / 2 with the secular equation
    # hp0^2 / (4 (w0 + l)^2) + hp1^2 / (4 (w1 + l)^2) = 1 (the quartic of Censi 2008 after clearing denominators).
    # The global minimum is its unique root with l > -min(w) (trust-region theory: S + l I must be PSD); there the
    # left side falls monotonically from +inf, and at l = -min(w) + |h| / 2 it is <= 1, so bisection on that
    # bracket finds it to machine precision. The "hard case" (h orthogonal to the lowest eigenvector) is handled
    # apart: l = -min(w) and the missing length goes along that eigenvector.
    if w1 < w0:  # order so that w0 <= w1
        w0, w1 = w1, w0
        hp0, hp1 = hp1, hp0
        e0x, e0y, e1x, e1y = e1x, e1y, e0x, e0y
    hn = math.hypot(hp0, hp1)
    if hn < 1e-300:
        r0, r1 = 1.0, 0.0
    else:
        gap = w1 - w0
        tiny = 1e-12 * hn
        hard = abs(hp0) <= tiny and (gap <= 0.0 or hp1 * hp1 / (4.0 * gap * gap) <= 1.0)
        if hard:
            r1 = -hp1 / (2.0 * gap) if gap > 0.0 else 0.0
            r0 = math.sqrt(max(0.0, 1.0 - r1 * r1))
        else:
            lo = -w0
            hi = -w0 + 0.5 * hn
            for _ in range(200):
                mid = 0.5 * (lo + hi)
                if mid <= lo or mid >= hi:
                    break
                d0 = w0 + mid
                d1 = w1 + mid
                sec = hp0 * hp0 / (4.0 * d0 * d0) + (hp1 * hp1 / (4.0 * d1 * d1) if d1 != 0.0 else math.inf)
                if sec > 1.0:
                    lo = mid
                else:
                    hi = mid
            lam = hi
            r0 = -hp0 / (2.0 * (w0 + lam))
            r1 = -hp1 / (2.0 * (w1 + lam)) if w1 + lam != 0.0 else 0.0
    rx = e0x * r0 + e1x * r1
    ry = e0y * r0 + e1y * r1
    nr = math.hypot(rx, ry)
    if not nr > 0.0:
        return res
    bc = rx / nr
    bs = ry / nr
    u0 = M[0, 2] * bc + M[0, 3] * bs + 0.5 * g[0]
    u1 = M[1, 2] * bc + M[1, 3] * bs + 0.5 * g[1]
    res[0] = -(i00 * u0 + i01 * u1)
    res[1] = -(i01 * u0 + i11 * u1)
    res[2] = math.atan2(bs, bc)
    res[3] = 1.0
    return res


@njit(cache=True)
def _hessian(p: np.ndarray, nrm: np.ndarray, th: float, point_to_line: bool) -> np.ndarray:
    """Gauss-Newton Hessian J^T J of the residuals w.r.t. (x, y, theta) at rotation ``th``."""
    c = math.cos(th)
    s = math.sin(th)
    H = np.zeros((3, 3))
    for i in range(p.shape[0]):
        dx = -s * p[i, 0] - c * p[i, 1]
        dy = c * p[i, 0] - s * p[i, 1]
        if point_to_line:
            j0 = nrm[i, 0]
            j1 = nrm[i, 1]
            j2 = nrm[i, 0] * dx + nrm[i, 1] * dy
            H[0, 0] += j0 * j0
            H[0, 1] += j0 * j1
            H[0, 2] += j0 * j2
            H[1, 1] += j1 * j1
            H[1, 2] += j1 * j2
            H[2, 2] += j2 * j2
        else:
            H[0, 0] += 1.0
            H[1, 1] += 1.0
            H[0, 2] += dx
            H[1, 2] += dy
            H[2, 2] += dx * dx + dy * dy
    H[1, 0] = H[0, 1]
    H[2, 0] = H[0, 2]
    H[2, 1] = H[1, 2]
    return H


@njit(cache=True)
def _kabsch(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Least-squares rigid transform (x, y, theta) with R p + t ~= q, by SVD of the cross-covariance (Kabsch)."""
    n = p.shape[0]
    mp0 = p[:, 0].sum() / n
    mp1 = p[:, 1].sum() / n
    mq0 = q[:, 0].sum() / n
    mq1 = q[:, 1].sum() / n
    Hc = np.zeros((2, 2))
    for i in range(n):
        a0 = p[i, 0] - mp0
        a1 = p[i, 1] - mp1
        b0 = q[i, 0] - mq0
        b1 = q[i, 1] - mq1
        Hc[0, 0] += a0 * b0
        Hc[0, 1] += a0 * b1
        Hc[1, 0] += a1 * b0
        Hc[1, 1] += a1 * b1
    U, _, Vt = np.linalg.svd(Hc)
    V = Vt.T
    Ut = U.T
    d = np.linalg.det(V @ Ut)
    D = np.eye(2)
    if d < 0:
        D[1, 1] = -1.0
    R = V @ D @ Ut
    out = np.empty(3)
    out[0] = mq0 - (R[0, 0] * mp0 + R[0, 1] * mp1)
    out[1] = mq1 - (R[1, 0] * mp0 + R[1, 1] * mp1)
    out[2] = math.atan2(R[1, 0], R[0, 0])
    return out


@njit(cache=True)
def _correspond_nb(cur, x, tp, nrm, start, order, gx, gy, nx, ny, cell, dmax, perc, p2l, adapt):
    """Trimmed correspondences at estimate x: indices into cur and into tp, and their residuals."""
    moved = _transform(cur, x[0], x[1], x[2])
    j, d = _grid_nearest(tp, moved, start, order, gx, gy, nx, ny, cell, dmax)
    n = 0
    for k in range(j.shape[0]):
        if j[k] >= 0:
            n += 1
    ic = np.empty(n, dtype=np.int64)
    jr = np.empty(n, dtype=np.int64)
    res = np.empty(n)
    m = 0
    for k in range(j.shape[0]):
        if j[k] >= 0:
            ic[m] = k
            jr[m] = j[k]
            if p2l:
                res[m] = abs((moved[k, 0] - tp[j[k], 0]) * nrm[j[k], 0] + (moved[k, 1] - tp[j[k], 1]) * nrm[j[k], 1])
            else:
                res[m] = d[k]
            m += 1
    keep = int(math.ceil(perc * n))
    if adapt > 0.0 and n > 0:
        thr = max(adapt * np.median(res), 0.01)
        c = 0
        for k in range(n):
            if res[k] <= thr:
                c += 1
        keep = min(keep, max(c, 1))
    if 0 < keep < n:
        sel = np.argsort(res)[:keep]
        return ic[sel], jr[sel], res[sel]
    return ic, jr, res


@njit(cache=True)
def _icp_loop(cur, x0, tp, nrm, start, order, gx, gy, nx, ny, cell, dmax, perc, p2l, max_it, eps_xy, eps_th,
              min_corr, adapt):
    """The ICP iterations; returns (x, iterations, converged, status, n_corr): status 0 ok, 1 too few pairs,
    2 singular point-to-line system."""
    x = x0.copy()
    it = 0
    for it in range(1, max_it + 1):
        ic, jr, _ = _correspond_nb(cur, x, tp, nrm, start, order, gx, gy, nx, ny, cell, dmax, perc, p2l, adapt)
        if ic.shape[0] < min_corr:
            return x, it, False, 1, ic.shape[0]
        p = cur[ic]
        q = tp[jr]
        if p2l:
            sol = _solve_pl(p, q, nrm[jr], True)
            if sol[3] == 0.0:
                return x, it, False, 2, ic.shape[0]
            xn = sol[:3].copy()
        else:
            xn = _kabsch(p, q)
        dxy = math.hypot(xn[0] - x[0], xn[1] - x[1])
        dth = abs((xn[2] - x[2] + math.pi) % (2.0 * math.pi) - math.pi)
        x = xn
        if dxy < eps_xy and dth < eps_th:
            return x, it, True, 0, ic.shape[0]
    return x, it, False, 0, 0


# --------------------------------------------------------------------------------------------- public API


def _clean(name: str, pts) -> np.ndarray:
    a = np.asarray(pts, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 2:
        raise MatchError(f"match_scans: {name} must be an (N, 2) array, got shape {a.shape}")
    return np.ascontiguousarray(a[np.isfinite(a).all(axis=1)])


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class ReferenceScan:
    """A reference scan prepared once (normals + search grid) so several scans can be matched against it cheaply."""

    def __init__(self, ref, config: IcpConfig | None = None) -> None:
        self.config = config or IcpConfig()
        self.points = _clean("ref", ref)
        cfg = self.config
        if self.points.shape[0] >= 3 and cfg.normal_method == "knn":
            from scipy.spatial import cKDTree

            k = min(2 * cfg.normal_neighbours + 1, self.points.shape[0])
            dist, nb = cKDTree(self.points).query(self.points, k=k, distance_upper_bound=cfg.max_neighbour_dist)
            nrm = _normals_knn(self.points, np.ascontiguousarray(nb.reshape(len(self.points), k), dtype=np.int64),
                               np.ascontiguousarray(dist.reshape(len(self.points), k)), cfg.max_neighbour_dist)
        elif self.points.shape[0] >= 3:
            nrm = _normals(self.points, cfg.normal_neighbours, cfg.max_neighbour_dist)
        else:
            nrm = np.full(self.points.shape, np.nan)
        if cfg.use_point_to_line_distance:
            keep = np.isfinite(nrm[:, 0])
            self.tree_points = np.ascontiguousarray(self.points[keep])
            self.normals = np.ascontiguousarray(nrm[keep])
        else:
            self.tree_points = self.points
            self.normals = np.zeros_like(self.points)
        self.grid = None
        if self.tree_points.shape[0]:
            ext = float(np.ptp(self.tree_points, axis=0).max())
            self.cell = max(cfg.max_correspondence_dist, ext / 1000.0, 1e-6)
            self.grid = _grid_build(self.tree_points, self.cell)


def _correspond(ref: ReferenceScan, cur: np.ndarray, x: np.ndarray, cfg: IcpConfig):
    """Trimmed correspondences at estimate x: indices into cur, into ref.tree_points, and the residuals."""
    start, order, gx, gy, nx, ny = ref.grid
    return _correspond_nb(cur, np.asarray(x, dtype=np.float64), ref.tree_points, ref.normals, start, order, gx, gy,
                          nx, ny, ref.cell, cfg.max_correspondence_dist, cfg.outliers_maxPerc,
                          cfg.use_point_to_line_distance, float(cfg.outliers_adaptive))


def match_scans(ref, cur, init=None, config: IcpConfig | None = None) -> MatchResult:
    """Register ``cur`` (M, 2) onto ``ref`` (N, 2); both in their own sensor frames, ``ref`` in scan order.

    ``init`` (3,) is the initial guess of the cur frame in the ref frame. NaN points are dropped. Returns a
    :class:`MatchResult`; degenerate input gives ``valid=False`` and a ``reason`` rather than an exception.
    ``ref`` may also be a prepared :class:`ReferenceScan`.
    """
    cfg = config or (ref.config if isinstance(ref, ReferenceScan) else IcpConfig())
    x0 = np.zeros(3) if init is None else np.asarray(init, dtype=np.float64).reshape(-1)
    if x0.shape != (3,) or not np.isfinite(x0).all():
        raise MatchError(f"match_scans: init must be 3 finite numbers (x, y, theta), got {init!r}")
    refs = ref if isinstance(ref, ReferenceScan) and ref.config == cfg else ReferenceScan(
        ref.points if isinstance(ref, ReferenceScan) else ref, cfg
    )
    curp = _clean("cur", cur)
    out = MatchResult(pose=x0.copy())
    if refs.points.shape[0] < cfg.min_points or curp.shape[0] < cfg.min_points:
        out.reason = (
            f"too few points: ref {refs.points.shape[0]}, cur {curp.shape[0]} (need {cfg.min_points}; "
            "all max-range or empty scan?)"
        )
        return out
    if refs.grid is None or refs.tree_points.shape[0] < cfg.min_points:
        out.reason = f"too few reference points with a normal ({refs.tree_points.shape[0]})"
        return out
    p2l = cfg.use_point_to_line_distance
    start, order, gx, gy, nx, ny = refs.grid
    x, it, converged, status, nc = _icp_loop(
        curp, x0, refs.tree_points, refs.normals, start, order, gx, gy, nx, ny, refs.cell,
        cfg.max_correspondence_dist, cfg.outliers_maxPerc, p2l, cfg.max_iterations, cfg.epsilon_xy,
        cfg.epsilon_theta, cfg.min_correspondences, float(cfg.outliers_adaptive),
    )
    if status == 1:
        out.iterations = it
        out.reason = (f"too few correspondences ({nc} < {cfg.min_correspondences}) within "
                      f"{cfg.max_correspondence_dist} m")
        return out
    if status == 2:
        out.iterations = it
        out.reason = "degenerate: point-to-line system is singular"
        return out
    x = np.array(x)
    x[2] = _wrap(x[2])
    ic, jr, res = _correspond(refs, curp, x, cfg)
    out.pose = x
    out.iterations = it
    out.converged = converged
    out.n_correspondences = int(ic.shape[0])
    out.inlier_ratio = float(ic.shape[0]) / float(curp.shape[0])
    if ic.shape[0] < cfg.min_correspondences:
        out.reason = f"too few correspondences at the solution ({ic.shape[0]})"
        return out
    out.mean_error = float(res.mean())
    H = _hessian(curp[ic], refs.normals[jr], x[2], p2l)
    L = math.sqrt(float(np.mean(np.einsum("ij,ij->i", curp[ic], curp[ic])))) + 1e-9
    Sc = np.diag([1.0, 1.0, 1.0 / L])
    ev = np.linalg.eigvalsh(Sc @ H @ Sc)
    out.degeneracy = float(ev[0] / ev[-1]) if ev[-1] > 0 else 0.0
    dof = 2 * ic.shape[0] - 3 if not p2l else ic.shape[0] - 3
    sigma2 = max(float(np.sum(res**2)) / max(dof, 1), cfg.min_sigma**2)
    if out.degeneracy < cfg.degeneracy_ratio:
        out.cov = np.full((3, 3), np.inf)
        out.reason = (
            f"degenerate geometry: Hessian eigenvalue ratio {out.degeneracy:.2e} < {cfg.degeneracy_ratio:.1e} "
            "(featureless corridor or a single wall?)"
        )
        return out
    out.cov = sigma2 * np.linalg.inv(H)
    lin = math.hypot(x[0] - x0[0], x[1] - x0[1])
    ang = math.degrees(abs(_wrap(x[2] - x0[2])))
    if lin > cfg.max_linear_correction or ang > cfg.max_angular_correction_deg:
        out.reason = (
            f"correction too large: {lin:.3f} m / {ang:.1f} deg from the initial guess "
            f"(limits {cfg.max_linear_correction} m / {cfg.max_angular_correction_deg} deg)"
        )
        return out
    if not np.isfinite(x).all():
        out.reason = "non-finite pose"
        return out
    out.valid = True
    return out
