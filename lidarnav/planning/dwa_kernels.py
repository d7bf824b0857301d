"""The DWA's numba kernels (:mod:`lidarnav.planning.dwa`): the arc sweep against the scan's points with exact
distances near the footprint (:func:`sweep_clearance`), the window samples, the points' bucket grid and
Felzenszwalb distance grid, the NF1 navigation function (a bucket-queue Dijkstra) and its descent terms, and the
scoring of every (v, ω) pair. The module docstring of :mod:`lidarnav.planning.dwa` says what each computes."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from lidarnav.world.edt import _edt


# ---------------------------------------------------------------------------------------------------------
# the sweep kernel
# ---------------------------------------------------------------------------------------------------------
@nb.njit(cache=True, inline="always")
def _arc(v, w, t):
    """Pose (x, y) after holding (v, ω) for t from the origin heading +x (exact, also for ω -> 0)."""
    a = w * t
    if abs(a) < 1e-6:
        return v * t * (1.0 - a * a / 6.0), v * t * 0.5 * a
    return v / w * math.sin(a), v / w * (1.0 - math.cos(a))


@nb.njit(cache=True, fastmath={"reassoc", "nsz", "contract"})
def sweep_clearance(v, w, t, px, py, thr2, cap, exact, E, res):
    """Sweep N constant-twist arcs (v, w: (N,)) sampled at times t (T+1,), t[0] = 0, against points
    (px, py). Returns, per arc, the smallest distance from its poses 1..T to any point (capped at ``cap``)
    and the index of the first pose closer than ``sqrt(thr2[j])`` to some point j (T+1 when there is
    none); poses after the first contact are not examined.

    ``E`` (n, n) is the distance from each cell centre of a grid of cell size ``res`` centred on the origin
    to the nearest cell holding a point (see :func:`_point_distance_grid`). A pose whose lower bound
    ``E - res·√2`` is below ``exact`` (which must be >= every ``sqrt(thr2)``) is measured exactly against
    the points in the cells of a bucket grid (cell size about ``exact`` / 3) that overlap the square of
    side 2·``exact`` around it (every point within ``exact`` is there); farther poses take ``E`` itself,
    within res·√2 of the truth. So contacts and distances below ``exact`` are exact and the rest costs one
    lookup. The points need not be sorted."""
    N = v.shape[0]
    T1 = t.shape[0]
    M = px.shape[0]
    n = E.shape[0]
    half = 0.5 * n * res
    slack = res * math.sqrt(2.0)
    dmin = np.full(N, cap)
    hit = np.full(N, T1, np.int64)
    # bucket grid of the points (counting sort), cells at least ``exact`` wide
    bx0 = 0.0
    by0 = 0.0
    bx1 = 0.0
    by1 = 0.0
    for j in range(M):
        bx0 = min(bx0, px[j])
        bx1 = max(bx1, px[j])
        by0 = min(by0, py[j])
        by1 = max(by1, py[j])
    g = max(exact / 3.0, (bx1 - bx0) / 200.0, (by1 - by0) / 200.0, 1e-9)
    gnx = int((bx1 - bx0) / g) + 1
    gny = int((by1 - by0) / g) + 1
    start = np.zeros(gnx * gny + 1, np.int64)
    cell = np.empty(M, np.int64)
    for j in range(M):
        cell[j] = int((px[j] - bx0) / g) * gny + int((py[j] - by0) / g)
        start[cell[j] + 1] += 1
    for q in range(gnx * gny):
        start[q + 1] += start[q]
    fill = start[:-1].copy()
    cx = np.empty(M)
    cy = np.empty(M)
    ct = np.empty(M)
    for j in range(M):
        q = fill[cell[j]]
        fill[cell[j]] += 1
        cx[q] = px[j]
        cy[q] = py[j]
        ct[q] = thr2[j]
    ex2 = exact * exact
    for i in range(N):
        best2 = cap * cap  # exact squared distances, only below exact²
        approx = cap  # estimates from E for poses with nothing within ``exact``
        last = T1 if v[i] != 0.0 else min(T1, 2)  # turning in place: one position
        for k in range(1, last):
            x, y = _arc(v[i], w[i], t[k])
            ci = int(math.floor((x + half) / res))
            cj = int(math.floor((y + half) / res))
            inside = 0 <= ci < n and 0 <= cj < n
            if inside and E[ci, cj] - slack >= exact:
                approx = min(approx, E[ci, cj])
                continue
            coll = 0
            b = ex2
            a0 = max(int(math.floor((x - exact - bx0) / g)), 0)
            a1 = min(int(math.floor((x + exact - bx0) / g)), gnx - 1)
            c0 = max(int(math.floor((y - exact - by0) / g)), 0)
            c1 = min(int(math.floor((y + exact - by0) / g)), gny - 1)
            for a in range(a0, a1 + 1):
                if c0 <= c1:
                    q0 = start[a * gny + c0]  # the cells c0..c1 of one column are contiguous
                    q1 = start[a * gny + c1 + 1]
                    for q in range(q0, q1):
                        dx = cx[q] - x
                        dy = cy[q] - y
                        d2 = dx * dx + dy * dy
                        b = min(b, d2)
                        coll += d2 < ct[q]
            if b < ex2:
                best2 = min(best2, b)
            elif inside:
                approx = min(approx, max(E[ci, cj], exact))
            if coll > 0:
                hit[i] = k
                break
        dmin[i] = min(math.sqrt(best2), approx, cap)
    return dmin, hit


@nb.njit(cache=True)
def _linspace(lo, hi, n):
    """``np.linspace(lo, hi, n)``, value for value (numpy's own arithmetic), without its call overhead."""
    y = np.empty(n)
    if n == 1:
        y[0] = lo
        return y
    div = n - 1
    delta = hi - lo
    step = delta / div
    for k in range(n):
        y[k] = (k / div) * delta + lo if step == 0.0 else k * step + lo
    y[n - 1] = hi
    return y


@nb.njit(cache=True)
def _axis_nb(lo, hi, n):
    """The sample axis of the window: ``n`` values on [lo, hi] (the middle when n == 1), the one nearest
    to 0 replaced by 0 when 0 lies in the interval, so that standing still / driving straight is sampled."""
    if n == 1:
        a = np.empty(1)
        a[0] = 0.5 * (lo + hi)
        return a
    a = _linspace(lo, hi, n)
    if lo <= 0.0 <= hi:
        k = 0
        for i in range(1, n):
            if abs(a[i]) < abs(a[k]):
                k = i
        a[k] = 0.0
    return a


@nb.njit(cache=True)
def _window_samples(v_lo, v_hi, w_lo, w_hi, nv, nw):
    vs = _axis_nb(v_lo, v_hi, nv)
    ws = _axis_nb(w_lo, w_hi, nw)
    S = np.empty((nv * nw, 2))
    for i in range(nv):
        for j in range(nw):
            S[i * nw + j, 0] = vs[i]
            S[i * nw + j, 1] = ws[j]
    return S


@nb.njit(cache=True)
def _sweep_points(pts, lim, r_chk, half, res):
    """From (M, 2) base-frame points: the finite ones (pts_f), those within ``lim`` of the origin (px, py)
    with their squared contact thresholds (r_chk², or for a point already inside the check circle just
    under its own distance, so that it only blocks arcs that get closer), the distance grid of the kept
    points (:func:`_point_distance_grid` with ``half``, ``res``) and the distance to the nearest point."""
    M = pts.shape[0]
    fin = np.empty((M, 2))
    px = np.empty(M)
    py = np.empty(M)
    thr2 = np.empty(M)
    nf = 0
    m = 0
    near = math.inf
    for j in range(M):
        x = pts[j, 0]
        y = pts[j, 1]
        if not (math.isfinite(x) and math.isfinite(y)):
            continue
        fin[nf, 0] = x
        fin[nf, 1] = y
        nf += 1
        d0 = math.hypot(x, y)
        near = min(near, d0)
        if d0 <= lim:
            px[m] = x
            py[m] = y
            th = max(d0 - 1e-3, 0.0) if d0 < r_chk else r_chk
            thr2[m] = th * th
            m += 1
    n = max(2, int(math.ceil(2.0 * half / res)))
    h = 0.5 * n * res
    ci = np.empty(m, np.int64)
    cj = np.empty(m, np.int64)
    for j in range(m):
        ci[j] = int(math.floor((px[j] + h) / res))
        cj[j] = int(math.floor((py[j] + h) / res))
    E = _edt_cells(ci, cj, n, res)
    return fin[:nf], px[:m], py[:m], thr2[:m], E, near


@nb.njit(cache=True)
def _grid_points(pts, th, dx, dy, half):
    """Base-frame points mapped into the NF grid frame (R(th)·p + d), kept when inside the square of
    half-side ``half``; as two coordinate arrays."""
    c = math.cos(th)
    s = math.sin(th)
    M = pts.shape[0]
    qx = np.empty(M)
    qy = np.empty(M)
    m = 0
    for j in range(M):
        x = c * pts[j, 0] - s * pts[j, 1] + dx
        y = s * pts[j, 0] + c * pts[j, 1] + dy
        if abs(x) < half and abs(y) < half:
            qx[m] = x
            qy[m] = y
            m += 1
    return qx[:m], qy[:m]


def _point_distance_grid(pts: np.ndarray, half: float, res: float) -> np.ndarray:
    """(n, n) distance from each cell centre (grid centred on the origin, side 2·half) to the nearest cell
    centre holding a point; inf everywhere when there is no point in the grid (an exact Euclidean distance
    transform, :func:`_edt_cells`)."""
    n = max(2, math.ceil(2.0 * half / res))
    h = 0.5 * n * res
    ij = np.floor((pts + h) / res).astype(np.int64)
    return _edt_cells(np.ascontiguousarray(ij[:, 0]), np.ascontiguousarray(ij[:, 1]), n, res)


@nb.njit(cache=True)
def _edt_cells(ci, cj, n, res):
    """Exact Euclidean distance transform of an n x n grid whose cells (ci[k], cj[k]) are occupied (indices
    outside the grid are ignored): ``res`` times the distance from each cell centre to the nearest occupied
    centre, inf everywhere when no cell is occupied (:func:`lidarnav.world.edt.distance_to`'s kernel)."""
    mask = np.zeros((n, n), np.bool_)
    for k in range(ci.shape[0]):
        if 0 <= ci[k] < n and 0 <= cj[k] < n:
            mask[ci[k], cj[k]] = True
    return _edt(mask, res)


@nb.njit(cache=True)
def navigation_function(px, py, n, res, infl, tx, ty, soft=0.0, scale=0.0, weight=0.0):
    """NF1 navigation function (Brock & Khatib's global DWA) on an n x n grid of cell size ``res`` centred
    on the origin: cells within ``infl`` of a point are blocked; the others get their 8-connected
    shortest distance to the target (tx, ty), each step costing its length times ``1 + weight·exp(-scale·
    (d - infl))`` for a cell at distance d < ``soft`` from the nearest point (a costmap-style inflation, so
    routes keep clear of obstacles where they can). A target outside the grid is reached through the
    border cells, each seeded with its straight-line distance to it (free space assumed outside).
    Returns (F (n, n) float64, inf = unreachable or blocked; blocked (n, n) bool). Index [i, j] is
    x = (i + 0.5 - n/2)·res, y = (j + 0.5 - n/2)·res."""
    half = 0.5 * n * res
    blocked = np.zeros((n, n), np.bool_)
    near2 = np.full((n, n), np.inf)  # squared distance to the nearest point (only read within ``soft``)
    reach = max(infl, soft if weight > 0.0 else 0.0)
    rc = int(math.ceil(reach / res)) + 1
    infl2 = infl * infl
    reach2 = reach * reach
    for p in range(px.shape[0]):
        ci = int(math.floor((px[p] + half) / res))
        cj = int(math.floor((py[p] + half) / res))
        for i in range(max(ci - rc, 0), min(ci + rc + 1, n)):
            cx = (i + 0.5) * res - half - px[p]
            r2 = reach2 - cx * cx
            if r2 < 0.0:
                continue
            # only the cells of this row within ``reach`` of the point (a disk, not the whole square)
            ry = math.sqrt(r2)
            j0 = max(int(math.floor((py[p] - ry + half) / res - 0.5)), cj - rc, 0)
            j1 = min(int(math.ceil((py[p] + ry + half) / res - 0.5)), cj + rc, n - 1)
            for j in range(j0, j1 + 1):
                cy = (j + 0.5) * res - half - py[p]
                d2 = cx * cx + cy * cy
                blocked[i, j] |= d2 <= infl2
                near2[i, j] = min(near2[i, j], d2)
    mult = np.ones((n, n))
    wmax = 1.0
    if weight > 0.0:
        for i in range(n):
            for j in range(n):
                if near2[i, j] <= reach2 and not blocked[i, j]:
                    mult[i, j] = 1.0 + weight * math.exp(-scale * max(math.sqrt(near2[i, j]) - infl, 0.0))
                    wmax = max(wmax, mult[i, j])
    # seeds: the target cell, or every free border cell when the target lies outside the grid
    F = np.full((n, n), np.inf)
    ti = int(math.floor((tx + half) / res))
    tj = int(math.floor((ty + half) / res))
    seed_k = np.empty(4 * n, np.int64)
    seed_d = np.empty(4 * n)
    ns = 0
    if 0 <= ti < n and 0 <= tj < n:
        F[ti, tj] = math.hypot((ti + 0.5) * res - half - tx, (tj + 0.5) * res - half - ty)
        seed_k[0] = ti * n + tj
        seed_d[0] = F[ti, tj]
        ns = 1
    else:
        for b in range(4 * (n - 1)):
            if b < n:
                i, j = b, 0
            elif b < 2 * n - 1:
                i, j = n - 1, b - n + 1
            elif b < 3 * n - 2:
                i, j = 3 * n - 3 - b, n - 1
            else:
                i, j = 0, 4 * n - 4 - b
            if not blocked[i, j]:
                F[i, j] = math.hypot((i + 0.5) * res - half - tx, (j + 0.5) * res - half - ty)
                seed_k[ns] = i * n + j
                seed_d[ns] = F[i, j]
                ns += 1
    if ns == 0:
        return F, blocked
    order = np.argsort(seed_d[:ns])
    # Dijkstra with a bucket queue (Dial): every step costs >= res (mult >= 1), so the labels in the bucket
    # [b·res, (b+1)·res) cannot improve one another and are final when it is emptied, in any order; the
    # buckets are a ring longer than the dearest step, and seeds enter when the sweep reaches their bucket
    diag = res * math.sqrt(2.0)
    C = int(math.ceil(diag * wmax / res)) + 3
    head = np.full(C, -1, np.int64)
    cap = ns + 16 * n * n
    e_node = np.empty(cap, np.int64)
    e_val = np.empty(cap)
    e_next = np.empty(cap, np.int64)
    used = 0
    pending = 0
    si = 0
    cur = int(seed_d[order[0]] / res)
    while pending > 0 or si < ns:
        if pending == 0:
            cur = max(cur, int(seed_d[order[si]] / res))
        while si < ns and int(seed_d[order[si]] / res) <= cur:
            k = seed_k[order[si]]
            if used < cap:
                slot = cur % C
                e_node[used] = k
                e_val[used] = seed_d[order[si]]
                e_next[used] = head[slot]
                head[slot] = used
                used += 1
                pending += 1
            si += 1
        slot = cur % C
        while head[slot] >= 0:
            e = head[slot]
            head[slot] = e_next[e]
            pending -= 1
            d = e_val[e]
            k = e_node[e]
            i = k // n
            j = k - i * n
            if d > F[i, j]:
                continue
            for di in range(-1, 2):
                for dj in range(-1, 2):
                    if di == 0 and dj == 0:
                        continue
                    a = i + di
                    b = j + dj
                    if a < 0 or a >= n or b < 0 or b >= n or blocked[a, b]:
                        continue
                    nd = d + (diag if di != 0 and dj != 0 else res) * 0.5 * (mult[i, j] + mult[a, b])
                    if nd < F[a, b] and used < cap:
                        F[a, b] = nd
                        s2 = max(int(nd / res), cur) % C
                        e_node[used] = a * n + b
                        e_val[used] = nd
                        e_next[used] = head[s2]
                        head[s2] = used
                        used += 1
                        pending += 1
        cur += 1
    return F, blocked


def _polyline_distance(qx: np.ndarray, qy: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Distance from each query point to the polyline (K, 2), vectorised over queries and segments."""
    if poly.shape[0] == 1:
        return np.hypot(qx - poly[0, 0], qy - poly[0, 1])
    a, d = poly[:-1], np.diff(poly, axis=0)
    L2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-18)
    rx = qx[:, None] - a[None, :, 0]
    ry = qy[:, None] - a[None, :, 1]
    t = np.clip((rx * d[None, :, 0] + ry * d[None, :, 1]) / L2[None], 0.0, 1.0)
    return np.hypot(rx - t * d[None, :, 0], ry - t * d[None, :, 1]).min(axis=1)


@nb.njit(cache=True)
def _interp_one(F, x, y, res, big):
    """Bilinear interpolation of the centred grid F at (x, y) over its finite cells (inf cells count as
    ``big``; with big = inf they are skipped, and inf is returned when all four are). Outside the grid
    the border value is used."""
    n = F.shape[0]
    fx = min(max(x / res + 0.5 * n - 0.5, 0.0), n - 1.0)
    fy = min(max(y / res + 0.5 * n - 0.5, 0.0), n - 1.0)
    i0 = min(int(math.floor(fx)), n - 2)
    j0 = min(int(math.floor(fy)), n - 2)
    ax = fx - i0
    ay = fy - j0
    num = 0.0
    den = 0.0
    for di in range(2):
        for dj in range(2):
            wgt = (ax if di else 1.0 - ax) * (ay if dj else 1.0 - ay)
            f = F[i0 + di, j0 + dj]
            if not math.isfinite(f):
                if not math.isfinite(big):
                    continue
                f = big
            num += wgt * f
            den += wgt
    return num / den if den > 1e-12 else math.inf


@nb.njit(cache=True, inline="always")
def _slope(fm, f0, fp):
    """Central difference of three samples spaced by one step, one-sided where a neighbour is inf."""
    if math.isfinite(fm) and math.isfinite(fp):
        return 0.5 * (fp - fm)
    if math.isfinite(fp) and math.isfinite(f0):
        return fp - f0
    if math.isfinite(fm) and math.isfinite(f0):
        return f0 - fm
    return 0.0


@nb.njit(cache=True)
def navigation_terms(F, ex, ey, res):
    """Per end pose (ex, ey): the NF value (bilinear over the finite cells, inf when unreachable) and its
    gradient (per grid step; central differences, one-sided next to blocked cells, 0 when unknown)."""
    N = ex.shape[0]
    f = np.empty(N)
    gx = np.empty(N)
    gy = np.empty(N)
    for i in range(N):
        x = ex[i]
        y = ey[i]
        f0 = _interp_one(F, x, y, res, math.inf)
        f[i] = f0
        gx[i] = _slope(_interp_one(F, x - res, y, res, math.inf), f0, _interp_one(F, x + res, y, res, math.inf))
        gy[i] = _slope(_interp_one(F, x, y - res, res, math.inf), f0, _interp_one(F, x, y + res, res, math.inf))
    return f, gx, gy


@nb.njit(cache=True)
def _polyline_distance_one(x, y, poly):
    """Distance from (x, y) to the polyline (K, 2) (to its point when K == 1)."""
    K = poly.shape[0]
    if K == 1:
        return math.hypot(x - poly[0, 0], y - poly[0, 1])
    best = math.inf
    for s in range(K - 1):
        ax = poly[s, 0]
        ay = poly[s, 1]
        dx = poly[s + 1, 0] - ax
        dy = poly[s + 1, 1] - ay
        L2 = max(dx * dx + dy * dy, 1e-18)
        rx = x - ax
        ry = y - ay
        u = min(max((rx * dx + ry * dy) / L2, 0.0), 1.0)
        best = min(best, math.hypot(rx - u * dx, ry - u * dy))
    return best


@nb.njit(cache=True, inline="always")
def _sinc(x):
    """numpy's sinc, value for value (sin(πx) / (πx), 1e-20 standing in for 0)."""
    y = math.pi * (x if x != 0.0 else 1.0e-20)
    return math.sin(y) / y


@nb.njit(cache=True)
def _score_arcs(v, w, t, hit, dmin, admissible, gx, gy, F, fth, fdx, fdy, res, poly, has_path, P, normalize):
    """The scoring of :meth:`DWA.evaluate` (eqs. 11-14 plus progress, path and occ terms) for every arc.
    ``P`` holds (r_c, max_clearance, max_vel_x, sim_time, path_distance_max, inflation_radius,
    cost_scaling_factor, and the seven biases in eq. 11 order). ``F`` is the NF grid (0 x 0 for none) in the
    frame (fth, fdx, fdy). Returns (score, heading, dist, vel, progress, path, occ, clearance, ex, ey, eth,
    nf_used); inadmissible arcs score -inf."""
    r_c = P[0]
    max_clear = P[1]
    max_vx = P[2]
    sim_time = P[3]
    pd_max = P[4]
    infl = P[5]
    csf = P[6]
    N = v.shape[0]
    T = t.shape[0] - 1
    ex = np.empty(N)
    ey = np.empty(N)
    eth = np.empty(N)
    to_g = np.empty(N)
    bearing = np.empty(N)
    d_end = np.empty(N)
    for i in range(N):
        te = t[max(hit[i] - 1, 0)] if hit[i] <= T else t[T]
        a = w[i] * te
        ex[i] = v[i] * te * _sinc(a / math.pi)
        s2 = _sinc(a / (2.0 * math.pi))
        ey[i] = v[i] * te * (0.5 * a) * s2 * s2
        eth[i] = a
        to_g[i] = math.hypot(gx - ex[i], gy - ey[i])
        bearing[i] = math.atan2(gy - ey[i], gx - ex[i])
        d_end[i] = to_g[i]
    d_start = math.hypot(gx, gy)
    nf_used = False
    if F.shape[0] > 0:
        c = math.cos(fth)
        s = math.sin(fth)
        qx = np.empty(N)
        qy = np.empty(N)
        for i in range(N):
            qx[i] = c * ex[i] - s * ey[i] + fdx
            qy[i] = s * ex[i] + c * ey[i] + fdy
        f_end, ggx, ggy = navigation_terms(F, qx, qy, res)
        f0 = _interp_one(F, fdx, fdy, res, math.inf)
        fmin = math.inf
        for i in range(N):
            if math.isfinite(f_end[i]):
                nf_used = True
                fmin = min(fmin, f_end[i])
        if nf_used:
            if not math.isfinite(f0):
                f0 = fmin
            d_start = f0
            for i in range(N):
                d_end[i] = f_end[i] if math.isfinite(f_end[i]) else f0 + max_vx * sim_time
                if math.hypot(ggx[i], ggy[i]) > 1e-9:  # the NF's descent direction, grid -> base frame
                    bearing[i] = math.atan2(-ggy[i], -ggx[i]) - fth
    v_top = -math.inf
    for i in range(N):
        v_top = max(v_top, v[i])
    if not v_top > 1e-9:
        v_top = max_vx
    heading = np.empty(N)
    dist = np.empty(N)
    vel = np.empty(N)
    progress = np.empty(N)
    path = np.zeros(N)
    occ = np.empty(N)
    clear = np.empty(N)
    for i in range(N):
        e = bearing[i] - eth[i]
        e = (e + math.pi) % (2.0 * math.pi) - math.pi
        heading[i] = 1.0 - abs(e) / math.pi if to_g[i] > 1e-6 else 1.0  # eq. 12
        clear[i] = max(dmin[i] - r_c, 0.0)
        dist[i] = min(clear[i] / max_clear, 1.0)  # eq. 13
        vel[i] = v[i] / v_top  # eq. 14
        prog = min(max((d_start - d_end[i]) / (max_vx * sim_time), -1.0), 1.0)
        progress[i] = 0.5 * (1.0 + prog)
        if has_path:
            path[i] = 1.0 - min(_polyline_distance_one(ex[i], ey[i], poly) / pd_max, 1.0)
        occ[i] = math.exp(-csf * clear[i]) if dmin[i] < infl else 0.0
    n_adm = 0
    for i in range(N):
        n_adm += admissible[i]
    if normalize and n_adm > 0:
        for arr in (heading, dist, vel, progress, path):
            m = 0.0
            for i in range(N):
                if admissible[i]:
                    m += abs(arr[i])
            m /= n_adm
            if m > 1e-12:
                for i in range(N):
                    arr[i] /= m
    score = np.empty(N)
    for i in range(N):
        if admissible[i]:
            score[i] = (
                P[7] * heading[i]
                + P[8] * dist[i]
                + P[9] * vel[i]
                + P[10] * progress[i]
                + P[11] * path[i]
                - P[12] * occ[i]
            )
        else:
            score[i] = -math.inf
    return score, heading, dist, vel, progress, path, occ, clear, ex, ey, eth, nf_used
