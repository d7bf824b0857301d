"""Point-cloud filters: the preprocessing stages of papers 000, 001 and 004.

Registered stages (``build_stage(name, **params)``):

=========================== ================================================================================
``crop_box``                keep points inside an axis-aligned cuboid (paper 000 §III.A, PCL CropBox)
``pass_through``            keep points whose ``x``/``y``/``z`` or per-point field lies in [lo, hi] (paper 004 §3)
``conditional``             keep points satisfying an AND/OR tree of comparisons (paper 004 §3, PCL ConditionalRemoval)
``statistical_outlier``     remove points whose mean k-NN distance is large (paper 004 §3; Open3D semantics)
``radius_outlier``          remove points with too few neighbours inside a radius (Open3D semantics)
``voxel_grid``              one centroid per occupied voxel (paper 004 §3; Open3D ``voxel_down_sample`` grid)
``random_sample``           exactly ``n`` points, padded by repetition when fewer remain (paper 000 §III.A: 1080)
``gaussian_smooth``         Gaussian-weighted neighbourhood average of the positions (paper 001 §3.2, eq. 1)
``remove_nonfinite``        drop points with a NaN/inf coordinate (or in named fields)
=========================== ================================================================================

Common rules (on top of the :class:`~lidarnav.perception.base.Stage` contract):

- A point whose ``xyz`` holds NaN or inf is dropped by *every* stage, before anything else, and counted in
  ``last_info["nonfinite"]`` (``last_info["removed"]`` for ``remove_nonfinite``). No stage outputs a non-finite
  coordinate. Non-finite *field* values are handled per stage (documented there).
- The removal filters (``crop_box``, ``pass_through``, ``conditional``, ``statistical_outlier``,
  ``radius_outlier``, ``remove_nonfinite``) return a subset of the input points in input order, every field
  carried along; the input cloud is never modified (when nothing is removed, it is returned itself, uncopied).
- Neighbour searches run on ``float64`` copies of the coordinates (Open3D stores points as doubles, so
  distances and ties agree bit for bit) through a small numba k-d tree in this module, on up to
  ``numba.get_num_threads()`` threads (one per 5 000 points). The k-NN means of ``statistical_outlier`` on a
  LiDAR sweep (a cloud around its sensor's origin) go through an exact spherical grid instead (elevation rows x
  azimuth columns, about a range image; see "exact k-NN on a spherical grid" below), about twice as fast as the
  tree on a VLP-16 sweep, with the same values bit for bit; a sample of queries decides, per cloud, whether the
  grid suits it (KITTI's HDL-64 frames, for one, stay on the tree).

Open3D 0.19 semantics reproduced here (checked against ``open3d==0.19.0`` in ``tests/test_filters.py``):

- ``remove_statistical_outlier(nb_neighbors, std_ratio)``: the k nearest neighbours *include the point
  itself* (distance 0), so ``mean_k`` is Open3D's ``nb_neighbors`` and PCL's ``setMeanK(k)`` is ``mean_k = k
  + 1``. A point whose mean distance is exactly 0 (``mean_k - 1`` duplicates of itself) is always removed; the
  cloud statistics sum only the positive means but divide by all N points (and N - 1 for the sample
  variance); inliers are ``0 < mean < mean_all + std_ratio * std`` (strict).
- ``remove_radius_outlier(nb_points, radius)``: a point is kept when at least ``nb_points`` *other* points lie
  at a distance strictly below ``radius``. (Open3D's own implementation, run on several threads, now and then
  drops an inlier: its ``std::vector<bool>`` mask is written from several threads at once. With
  ``OMP_NUM_THREADS=1`` its output equals ours exactly.)
- ``voxel_down_sample(voxel_size)``: voxel index ``floor((p - min_bound) / voxel_size)`` in float64 with
  ``min_bound = min(p) - voxel_size / 2`` per axis; the centroid is the float64 mean of the voxel's points.
  Open3D returns the voxels in hash-map order; we return them sorted by voxel index (x, then y, then z).
"""

from __future__ import annotations

import math
import numbers
import os
import threading
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor

import numba as nb
import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.perception.base import Stage, positive, register_stage
from lidarnav.pointcloud import PointCloud

__all__ = [
    "CropBox",
    "PassThrough",
    "Conditional",
    "StatisticalOutlier",
    "RadiusOutlier",
    "VoxelGrid",
    "RandomSample",
    "GaussianSmooth",
    "RemoveNonFinite",
]

_AXES = {"x": 0, "y": 1, "z": 2}
_OPS = ("GT", "GE", "LT", "LE", "EQ")
_LEAFSIZE = 8  # k-d tree bucket size (measured best for k = 20 on KITTI frames)
_MIN_POINTS_PER_THREAD = 5_000  # neighbour searches on fewer points per thread run on one thread


# --------------------------------------------------------------------------------------------------------------
# parameter and cloud helpers


def _integer(stage: str, name: str, value: object, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ConfigError(f"{stage}: {name} must be an integer >= {minimum}, got {value!r}")
    v = int(value)
    if v < minimum:
        raise ConfigError(f"{stage}: {name} must be >= {minimum}, got {v}")
    return v


def _number(stage: str, name: str, value: object, allow_inf: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ConfigError(f"{stage}: {name} must be a number, got {value!r}")
    v = float(value)
    if math.isnan(v) or (not allow_inf and math.isinf(v)):
        raise ConfigError(f"{stage}: {name} must be {'a number' if allow_inf else 'finite'}, got {value!r}")
    return v


def _triple(stage: str, name: str, value: object) -> tuple[float, float, float]:
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence | np.ndarray) or len(value) != 3:
        raise ConfigError(f"{stage}: {name} must be a sequence of 3 numbers, got {value!r}")
    return tuple(_number(stage, f"{name}[{i}]", v) for i, v in enumerate(value))  # type: ignore[return-value]


@nb.njit(cache=True, nogil=True)
def _scan_xyz(xyz):  # pragma: no cover - numba
    """Finite-row mask, number of non-finite rows, and the float64 min / max corners of the finite rows."""
    n = xyz.shape[0]
    ok = np.empty(n, np.bool_)
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    bad = 0
    for i in range(n):
        x = np.float64(xyz[i, 0])
        y = np.float64(xyz[i, 1])
        z = np.float64(xyz[i, 2])
        good = np.isfinite(x) and np.isfinite(y) and np.isfinite(z)
        ok[i] = good
        if not good:
            bad += 1
            continue
        lo[0] = min(lo[0], x)
        lo[1] = min(lo[1], y)
        lo[2] = min(lo[2], z)
        hi[0] = max(hi[0], x)
        hi[1] = max(hi[1], y)
        hi[2] = max(hi[2], z)
    return ok, bad, lo, hi


def _split_finite(cloud: PointCloud) -> tuple[PointCloud, int]:
    """The cloud without its non-finite points, and how many were dropped (the same object when none)."""
    ok, bad, _, _ = _scan_xyz(cloud.xyz)
    return (cloud if bad == 0 else _subset(cloud, ok)), bad


def _subset(cloud: PointCloud, keep: np.ndarray) -> PointCloud:
    """``cloud[keep]`` for a boolean mask or an index array, faster: ``np.compress`` / ``np.take`` along axis 0
    (numpy's 2D boolean indexing is several times slower), and the cloud itself, uncopied, when a mask keeps
    every point.
    """
    if keep.dtype == np.bool_:
        if np.count_nonzero(keep) == keep.size:
            return cloud
        sel = lambda v: np.compress(keep, v, axis=0)  # noqa: E731
    else:
        sel = lambda v: np.take(v, keep, axis=0)  # noqa: E731
    return PointCloud(sel(cloud.xyz), {k: sel(v) for k, v in cloud.fields.items()}, cloud.frame, cloud.stamp)


def _finite_rows(cloud: PointCloud) -> np.ndarray:
    return _scan_xyz(cloud.xyz)[0]


def _values(stage: str, cloud: PointCloud, field: str) -> np.ndarray:
    """The 1D per-point values of ``field`` (``x``, ``y``, ``z`` or a name in ``cloud.fields``)."""
    if field in _AXES:
        return cloud.xyz[:, _AXES[field]]
    if field not in cloud.fields:
        raise ConfigError(f"{stage}: field {field!r} not in cloud; it has x, y, z and {sorted(cloud.fields)}")
    v = cloud.fields[field]
    if v.ndim != 1:
        raise ConfigError(f"{stage}: field {field!r} has shape {v.shape}; only 1D per-point fields can be compared")
    return v


def _xyz64(cloud: PointCloud) -> np.ndarray:
    return np.ascontiguousarray(cloud.xyz, dtype=np.float64)


# --------------------------------------------------------------------------------------------------------------
# numba k-d tree: median split on the widest axis, buckets of <= _LEAFSIZE points, a bounding box per node.
# Queries go one *bucket* at a time: the bucket's points share one traversal (pruned by box-to-box distance),
# then each candidate point is tested against every point of the bucket.


@nb.njit(cache=True)
def _select(w, perm, start, end, nth, d):  # pragma: no cover - numba
    """Partial sort of rows w[start:end] (and perm) on column d so that row nth holds its order statistic."""
    lo = start
    hi = end - 1
    while hi > lo:
        a = w[lo, d]
        b = w[(lo + hi) >> 1, d]
        c = w[hi, d]
        if a < b:
            piv = b if b < c else (c if a < c else a)
        else:
            piv = a if a < c else (c if b < c else b)
        i = lo
        j = hi
        while i <= j:
            while w[i, d] < piv:
                i += 1
            while w[j, d] > piv:
                j -= 1
            if i <= j:
                for q in range(3):
                    t = w[i, q]
                    w[i, q] = w[j, q]
                    w[j, q] = t
                tp = perm[i]
                perm[i] = perm[j]
                perm[j] = tp
                i += 1
                j -= 1
        if nth <= j:
            hi = j
        elif nth >= i:
            lo = i
        else:
            return


@nb.njit(cache=True)
def _build_tree(pts, leafsize):  # pragma: no cover - numba
    """Returns (points in tree order, perm with tree row -> input row, start, end, left child (-1: bucket), box)."""
    n = pts.shape[0]
    w = pts.copy()
    perm = np.arange(n)
    cap = 4 * (n // leafsize + 1) + 8
    nstart = np.empty(cap, np.int64)
    nend = np.empty(cap, np.int64)
    nleft = np.full(cap, -1, np.int64)
    box = np.empty((cap, 6))
    nstart[0] = 0
    nend[0] = n
    count = 1
    stack = np.empty(128, np.int64)
    stack[0] = 0
    sp = 1
    while sp > 0:
        sp -= 1
        node = stack[sp]
        s = nstart[node]
        e = nend[node]
        mn0 = mn1 = mn2 = np.inf
        mx0 = mx1 = mx2 = -np.inf
        for t in range(s, e):
            x = w[t, 0]
            y = w[t, 1]
            z = w[t, 2]
            mn0 = min(mn0, x)
            mx0 = max(mx0, x)
            mn1 = min(mn1, y)
            mx1 = max(mx1, y)
            mn2 = min(mn2, z)
            mx2 = max(mx2, z)
        box[node, 0] = mn0
        box[node, 1] = mn1
        box[node, 2] = mn2
        box[node, 3] = mx0
        box[node, 4] = mx1
        box[node, 5] = mx2
        if e - s <= leafsize:
            continue
        w0 = mx0 - mn0
        w1 = mx1 - mn1
        w2 = mx2 - mn2
        d = 0
        if w1 > w0 and w1 >= w2:
            d = 1
        elif w2 > w0 and w2 > w1:
            d = 2
        mid = (s + e) >> 1
        _select(w, perm, s, e, mid, d)
        c = count
        count += 2
        nstart[c] = s
        nend[c] = mid
        nstart[c + 1] = mid
        nend[c + 1] = e
        nleft[node] = c
        stack[sp] = c
        stack[sp + 1] = c + 1
        sp += 2
    return w, perm, nstart[:count].copy(), nend[:count].copy(), nleft[:count].copy(), box[:count].copy()


@nb.njit(inline="always")
def _box_gap2(box, a, b):  # pragma: no cover - numba
    """Squared distance between the boxes of nodes a and b (0 when they overlap)."""
    d = 0.0
    for q in range(3):
        g = box[a, q] - box[b, q + 3]
        if g > 0.0:
            d += g * g
        else:
            g = box[b, q] - box[a, q + 3]
            if g > 0.0:
                d += g * g
    return d


@nb.njit(inline="always")
def _point_gap2(box, a, px, py, pz):  # pragma: no cover - numba
    """Squared distance from a point to the box of node a."""
    d = 0.0
    g = box[a, 0] - px
    if g > 0.0:
        d += g * g
    g = px - box[a, 3]
    if g > 0.0:
        d += g * g
    g = box[a, 1] - py
    if g > 0.0:
        d += g * g
    g = py - box[a, 4]
    if g > 0.0:
        d += g * g
    g = box[a, 2] - pz
    if g > 0.0:
        d += g * g
    g = pz - box[a, 5]
    if g > 0.0:
        d += g * g
    return d


@nb.njit(cache=True, nogil=True)
def _knn_mean_distance(spts, nstart, nend, nleft, box, buckets, b0, b1, maxm, k, out):  # pragma: no cover - numba
    """For the points of buckets[b0:b1] (tree order): mean distance to the k nearest points, itself included.

    Distances are summed in ascending order, as Open3D does, so the means agree bit for bit.

    Each query's sorted list lives in two rows of ``best`` (``2 j + par[j]`` current, the other one next): a
    candidate closer than the current k-th is merged in branch-free, ``new[r] = min(old[r], max(d, old[r - 1]))``
    (``old[-1] = d``), written to the other row. That loop has no data-dependent exit and, writing to another row,
    no conditional stores, so it vectorises; min / max return one of their operands, so the values stay exact.
    """
    best = np.empty((2 * maxm, k))
    par = np.zeros(maxm, np.int64)
    worst = np.empty(maxm)
    qx = np.empty(maxm)
    qy = np.empty(maxm)
    qz = np.empty(maxm)
    st_node = np.empty(128, np.int64)
    st_gap = np.empty(128)
    for bi in range(b0, b1):
        B = buckets[bi]
        s0 = nstart[B]
        m = nend[B] - s0
        for j in range(m):
            worst[j] = np.inf
            qx[j] = spts[s0 + j, 0]
            qy[j] = spts[s0 + j, 1]
            qz[j] = spts[s0 + j, 2]
            par[j] = 0
            for t in range(k):
                best[2 * j, t] = np.inf
        W = np.inf
        st_node[0] = 0
        st_gap[0] = 0.0
        sp = 1
        while sp > 0:
            sp -= 1
            if st_gap[sp] >= W:
                continue
            node = st_node[sp]
            c = nleft[node]
            if c < 0:
                for t in range(nstart[node], nend[node]):
                    px = spts[t, 0]
                    py = spts[t, 1]
                    pz = spts[t, 2]
                    if _point_gap2(box, B, px, py, pz) >= W:
                        continue
                    for j in range(m):
                        dx = qx[j] - px
                        dy = qy[j] - py
                        dz = qz[j] - pz
                        dd = dx * dx + dy * dy + dz * dz
                        if dd < worst[j]:
                            a = 2 * j + par[j]
                            b = 4 * j + 1 - a
                            best[b, 0] = min(best[a, 0], dd)
                            for r in range(1, k):
                                best[b, r] = min(best[a, r], max(dd, best[a, r - 1]))
                            par[j] = 1 - par[j]
                            worst[j] = best[b, k - 1]
                W = 0.0
                for j in range(m):
                    W = max(W, worst[j])
                continue
            gl = _box_gap2(box, c, B)
            gr = _box_gap2(box, c + 1, B)
            if gl <= gr:  # push the far child first so that the near one is searched first
                if gr < W:
                    st_node[sp] = c + 1
                    st_gap[sp] = gr
                    sp += 1
                if gl < W:
                    st_node[sp] = c
                    st_gap[sp] = gl
                    sp += 1
            else:
                if gl < W:
                    st_node[sp] = c
                    st_gap[sp] = gl
                    sp += 1
                if gr < W:
                    st_node[sp] = c + 1
                    st_gap[sp] = gr
                    sp += 1
        for j in range(m):
            acc = 0.0
            a = 2 * j + par[j]
            for t in range(k):
                acc += np.sqrt(best[a, t])
            out[s0 + j] = acc / k


@nb.njit(cache=True, nogil=True)
def _count_within(spts, nstart, nend, nleft, box, buckets, b0, b1, r2, cap, out):  # pragma: no cover - numba
    """For the points of buckets[b0:b1]: how many points (itself included) lie at squared distance < r2, up to cap.

    ``out`` must hold zeros for those points.
    """
    st_node = np.empty(128, np.int64)
    for bi in range(b0, b1):
        B = buckets[bi]
        s0 = nstart[B]
        m = nend[B] - s0
        open_ = m
        st_node[0] = 0
        sp = 1
        while sp > 0 and open_ > 0:
            sp -= 1
            node = st_node[sp]
            c = nleft[node]
            if c < 0:
                for t in range(nstart[node], nend[node]):
                    px = spts[t, 0]
                    py = spts[t, 1]
                    pz = spts[t, 2]
                    if _point_gap2(box, B, px, py, pz) >= r2:
                        continue
                    for j in range(s0, s0 + m):
                        if out[j] < cap:
                            dx = spts[j, 0] - px
                            dy = spts[j, 1] - py
                            dz = spts[j, 2] - pz
                            if dx * dx + dy * dy + dz * dz < r2:
                                out[j] += 1
                                if out[j] == cap:
                                    open_ -= 1
                continue
            gl = _box_gap2(box, c, B)
            gr = _box_gap2(box, c + 1, B)
            if gl <= gr:
                if gr < r2:
                    st_node[sp] = c + 1
                    sp += 1
                if gl < r2:
                    st_node[sp] = c
                    sp += 1
            else:
                if gl < r2:
                    st_node[sp] = c
                    sp += 1
                if gr < r2:
                    st_node[sp] = c + 1
                    sp += 1


@nb.njit(cache=True, nogil=True)
def _gaussian_average(spts, nstart, nend, nleft, box, buckets, b0, b1, maxm, r2, inv_two_sigma2, out):
    """For buckets[b0:b1]: sum_j w_ij p_j / sum_j w_ij over |p_j - p_i|^2 <= r2, w = exp(-d^2 / 2 sigma^2)."""
    acc = np.empty((maxm, 4))
    st_node = np.empty(128, np.int64)
    for bi in range(b0, b1):
        B = buckets[bi]
        s0 = nstart[B]
        m = nend[B] - s0
        acc[:m, :] = 0.0
        st_node[0] = 0
        sp = 1
        while sp > 0:
            sp -= 1
            node = st_node[sp]
            c = nleft[node]
            if c < 0:
                for t in range(nstart[node], nend[node]):
                    px = spts[t, 0]
                    py = spts[t, 1]
                    pz = spts[t, 2]
                    if _point_gap2(box, B, px, py, pz) > r2:
                        continue
                    for j in range(m):
                        dx = spts[s0 + j, 0] - px
                        dy = spts[s0 + j, 1] - py
                        dz = spts[s0 + j, 2] - pz
                        dd = dx * dx + dy * dy + dz * dz
                        if dd <= r2:
                            wt = np.exp(-dd * inv_two_sigma2)
                            acc[j, 0] += wt * px
                            acc[j, 1] += wt * py
                            acc[j, 2] += wt * pz
                            acc[j, 3] += wt
                continue
            if _box_gap2(box, c, B) <= r2:
                st_node[sp] = c
                sp += 1
            if _box_gap2(box, c + 1, B) <= r2:
                st_node[sp] = c + 1
                sp += 1
        for j in range(m):
            out[s0 + j, 0] = acc[j, 0] / acc[j, 3]
            out[s0 + j, 1] = acc[j, 1] / acc[j, 3]
            out[s0 + j, 2] = acc[j, 2] / acc[j, 3]


class _Tree:
    """The k-d tree of a float64 (N, 3) array, and a way to run a bucket kernel on several threads.

    The kernels release the GIL, so plain Python threads run them in parallel: ``numba.get_num_threads()``
    threads (the same knob as numba's own parallel loops) take chunks of buckets in turn.
    """

    def __init__(self, xyz64: np.ndarray) -> None:
        self.spts, self.perm, self.start, self.end, self.left, self.box = _build_tree(xyz64, _LEAFSIZE)
        self.buckets = np.flatnonzero(self.left < 0)
        self.maxm = int((self.end - self.start)[self.buckets].max())

    def run(self, kernel: Callable[[int, int], None]) -> None:
        """Call ``kernel(b0, b1)`` over consecutive ranges covering all buckets."""
        _run_chunks(len(self.buckets), len(self.spts), kernel)

    def to_input_order(self, values_tree_order: np.ndarray) -> np.ndarray:
        out = np.empty_like(values_tree_order)
        out[self.perm] = values_tree_order
        return out


# --------------------------------------------------------------------------------------------------------------
# exact k-NN on a spherical (elevation x azimuth) grid around the sensor origin, for LiDAR sweeps.
#
# A sweep is dense in angle around the origin: binned by elevation (rows) and azimuth (columns) it is close to
# its range image, and a point's k nearest points lie in a few cells around its own. Each query scans cells in
# growing windows (one more row, or one more column on each side) until two lower bounds prove that no point
# outside the window can be closer than its current k-th nearest:
#
# - columns: the points outside columns c-s..c+s lie in a wedge around the z axis; the query is at least the
#   distance to the wedge's bounding half-planes away from it (rho_q sin g for an angular gap g <= pi/2, else the
#   horizontal range rho_q);
# - rows: the points of the rows under (over) the window have an elevation at most (at least) the rows' real
#   extreme elevation beta, and the angle between two directions is at least their elevation difference, so
#   they are at least R_q sin(theta_q - beta) away (R_q for a gap over pi/2).
#
# Both are evaluated without trigonometry, from the unit directions of the column edges and of the row
# extremes: ``y cos(a) - x sin(a)`` is rho_q sin(phi_q - a), ``z cos(b) - rho sin(b)`` is R_q sin(theta_q - b).
# Angles are "diamond" pseudo-angles (monotone in the true angle, no atan2): azimuth ``y / (|x| + |y|)`` per
# quadrant in [0, 4), elevation ``z / (rho + |z|)`` in [-1, 1]. The bounds carry a margin (1e-12 relative
# plus 1e-10 (1 + max range) absolute) far above the rounding of these quantities, so the result is the exact
# k-NN multiset, the same as the k-d tree's. A query that needs more than a budget of distance evaluations
# (points near the origin or the z axis, clouds not centred on their sensor) is flagged and goes to the k-d tree.

_SPH_MIN_POINTS = 2_000  # smaller clouds go straight to the k-d tree
_SPH_EL_BIN = 0.007  # elevation pseudo-angle bin (about 0.4 degree near the horizon) before empty bins are dropped
_SPH_POINTS_PER_CELL = 3.0  # target occupancy of the occupied rows' cells (sets the column count)
_SPH_BUDGET = 4_096  # distance evaluations per query before it is handed to the k-d tree
_SPH_SAMPLE = 256  # queries tried first: the grid is used only if they are cheap
_SPH_MAX_EVALS_PER_K = 6.0  # measured (k = 20): the grid beats the k-d tree up to about 6 k evaluations a query
_SPH_MAX_FLAGGED = 0.02


@nb.njit(inline="always")
def _diamond(x, y):  # pragma: no cover - numba
    """Pseudo-angle of (x, y) in [0, 4), increasing counter-clockwise from +x like atan2 (0 for the origin)."""
    if y >= 0.0:
        if x >= 0.0:
            s = x + y
            return 0.0 if s == 0.0 else y / s
        return 1.0 - x / (y - x)
    if x < 0.0:
        return 2.0 - y / (-x - y)
    return 3.0 + x / (x - y)


@nb.njit(inline="always")
def _diamond_dir(d):  # pragma: no cover - numba
    """Unit vector (cos a, sin a) of the direction with pseudo-angle d."""
    if d <= 1.0:
        x = 1.0 - d
        y = d
    elif d <= 2.0:
        x = 1.0 - d
        y = 2.0 - d
    elif d <= 3.0:
        x = d - 3.0
        y = 2.0 - d
    else:
        x = d - 3.0
        y = d - 4.0
    h = math.sqrt(x * x + y * y)
    return x / h, y / h


@nb.njit(cache=True, nogil=True)
def _sph_build(xyz, el_bin, points_per_cell):  # pragma: no cover - numba
    """Bin a float64 (N, 3) cloud by elevation (occupied bins only, ``nrows``) and azimuth (``n_az`` columns).

    Returns the points sorted by cell, their horizontal range, range, row and column (sorted order), the
    sorted-to-input ``order``, the cell start offsets (``nrows * n_az + 1``), the unit directions of the column
    edges (``edge[e]`` = (cos, sin) of column e's lower edge), of ``below[r]`` (highest elevation in the rows
    under row r; row 0: none) and of ``above[r]`` (lowest elevation in the rows over row r; top row: none), as
    (cos, sin) = (horizontal, vertical) pairs, ``n_az`` and the largest range.
    """
    n = xyz.shape[0]
    pel = np.empty(n)
    paz = np.empty(n)
    emin = np.inf
    emax = -np.inf
    for i in range(n):
        x = xyz[i, 0]
        y = xyz[i, 1]
        z = xyz[i, 2]
        h = math.sqrt(x * x + y * y)
        s = h + abs(z)
        e = 0.0 if s == 0.0 else z / s
        pel[i] = e
        paz[i] = _diamond(x, y)
        emin = min(emin, e)
        emax = max(emax, e)
    nfine = int((emax - emin) / el_bin) + 1
    fine = np.empty(n, np.int64)
    rowof = np.zeros(nfine, np.int64)
    for i in range(n):
        b = min(int((pel[i] - emin) / el_bin), nfine - 1)
        fine[i] = b
        rowof[b] = 1
    nrows = 0
    for b in range(nfine):
        if rowof[b] > 0:
            rowof[b] = nrows
            nrows += 1
    n_az = max(1, min(int(n / (nrows * points_per_cell)), 1 << 16))
    w = 4.0 / n_az
    row_lo = np.full(nrows, np.inf)
    row_hi = np.full(nrows, -np.inf)
    cell = np.empty(n, np.int64)
    start = np.zeros(nrows * n_az + 1, np.int64)
    for i in range(n):
        r = rowof[fine[i]]
        row_lo[r] = min(row_lo[r], pel[i])
        row_hi[r] = max(row_hi[r], pel[i])
        c = min(int(paz[i] / w), n_az - 1)
        cell[i] = r * n_az + c
        start[cell[i] + 1] += 1
    for j in range(nrows * n_az):
        start[j + 1] += start[j]
    pos = start[:-1].copy()
    order = np.empty(n, np.int64)
    for i in range(n):
        order[pos[cell[i]]] = i
        pos[cell[i]] += 1
    sp = np.empty((n, 3))
    srho = np.empty(n)
    srr = np.empty(n)
    srow = np.empty(n, np.int64)
    scol = np.empty(n, np.int64)
    rmax = 0.0
    for j in range(n):
        i = order[j]
        x = xyz[i, 0]
        y = xyz[i, 1]
        z = xyz[i, 2]
        sp[j, 0] = x
        sp[j, 1] = y
        sp[j, 2] = z
        h2 = x * x + y * y
        srho[j] = math.sqrt(h2)
        srr[j] = math.sqrt(h2 + z * z)
        rmax = max(rmax, srr[j])
        srow[j] = cell[i] // n_az
        scol[j] = cell[i] - srow[j] * n_az
    edge = np.empty((n_az, 2))
    for e in range(n_az):
        edge[e, 0], edge[e, 1] = _diamond_dir(e * w)
    below = np.zeros((nrows, 2))
    above = np.zeros((nrows, 2))
    for r in range(1, nrows):  # rows are in elevation order, so the nearest row under r holds the maximum
        p = row_hi[r - 1]
        below[r, 0], below[r, 1] = _diamond_dir(p if p >= 0.0 else 4.0 + p)  # (1 - |p|, p), normalised
    for r in range(nrows - 1):
        p = row_lo[r + 1]
        above[r, 0], above[r, 1] = _diamond_dir(p if p >= 0.0 else 4.0 + p)
    return sp, srho, srr, srow, scol, order, start, edge, below, above, n_az, rmax


@nb.njit(inline="always")
def _scan_points(sp, a, b, qx, qy, qz, best, k, kb):  # pragma: no cover - numba
    """Merge the squared distances of sorted points a..b-1 into the ascending top-k list ``best[:k]``.

    A closer candidate is merged branch-free and in place, from the top down: ``best[t] = min(best[t], max(d,
    best[t - 1]))`` for t = kb-1 … 1, then ``best[0] = min(best[0], d)`` (no data-dependent exits; min / max return
    an operand, so the values stay exact). ``kb`` is the merge length: ``k`` itself, a compile-time constant in the
    specialised kernels (the loop is then unrolled, ~15 % faster at k = 20).
    """
    for j in range(a, b):
        dx = sp[j, 0] - qx
        dy = sp[j, 1] - qy
        dz = sp[j, 2] - qz
        dd = dx * dx + dy * dy + dz * dz
        if dd < best[k - 1]:
            for t in range(kb - 1, 0, -1):
                best[t] = min(best[t], max(dd, best[t - 1]))
            best[0] = min(best[0], dd)


@nb.njit(inline="always")
def _scan_row_cols(sp, start, n_az, r, lo, hi, qx, qy, qz, best, k, kb):  # pragma: no cover - numba
    """Scan columns lo..hi of row r; -n_az < lo <= hi < 2 n_az, wrapping around (all columns once if hi - lo + 1
    >= n_az)."""
    base = r * n_az
    if hi - lo + 1 >= n_az:
        _scan_points(sp, start[base], start[base + n_az], qx, qy, qz, best, k, kb)
    elif lo < 0:
        _scan_points(sp, start[base + lo + n_az], start[base + n_az], qx, qy, qz, best, k, kb)
        _scan_points(sp, start[base], start[base + hi + 1], qx, qy, qz, best, k, kb)
    elif hi >= n_az:
        _scan_points(sp, start[base + lo], start[base + n_az], qx, qy, qz, best, k, kb)
        _scan_points(sp, start[base], start[base + hi - n_az + 1], qx, qy, qz, best, k, kb)
    else:
        _scan_points(sp, start[base + lo], start[base + hi + 1], qx, qy, qz, best, k, kb)


@nb.njit(inline="always")
def _row_points(start, n_az, r, lo, hi):  # pragma: no cover - numba
    """Number of points in columns lo..hi of row r (same wrapping rules as ``_scan_row_cols``)."""
    base = r * n_az
    if hi - lo + 1 >= n_az:
        return start[base + n_az] - start[base]
    if lo < 0:
        return start[base + n_az] - start[base + lo + n_az] + start[base + hi + 1] - start[base]
    if hi >= n_az:
        return start[base + n_az] - start[base + lo] + start[base + hi - n_az + 1] - start[base]
    return start[base + hi + 1] - start[base + lo]


@nb.njit(inline="always")
def _sph_knn_core(grid, k, kb, budget, queries, out, flag):  # pragma: no cover - numba
    """For the sorted points ``queries`` of ``grid`` (``_sph_build``'s result): mean distance to the k nearest
    points (itself included), summed in ascending order (as the k-d tree kernel and Open3D do), into ``out``;
    or ``flag`` set when the query needed more than ``budget`` distance evaluations (``out`` then undefined).
    Returns the number of distance evaluations made. ``kb`` = ``k``: see ``_scan_points``.
    """
    sp, srho, srr, srow, scol, order, start, edge, below, above, n_az, rmax = grid
    nrows = below.shape[0]
    eps = 1e-10 * (1.0 + rmax)
    best = np.empty(k)
    total = 0
    for qi in range(queries.shape[0]):
        i = queries[qi]
        qx = sp[i, 0]
        qy = sp[i, 1]
        qz = sp[i, 2]
        r = srow[i]
        c = scol[i]
        rho = srho[i]
        rng = srr[i]
        for q in range(k):
            best[q] = np.inf
        base = r * n_az
        _scan_points(sp, start[base + c], start[base + c + 1], qx, qy, qz, best, k, kb)
        ev = start[base + c + 1] - start[base + c]
        r0 = r
        r1 = r
        s = 0
        cl = c  # lowest column of the window (c - s, wrapped) and one past the highest (c + s + 1, wrapped)
        ch = c + 1 if c + 1 < n_az else 0
        # lower bounds on the distance of the points beyond each side: left / right column edge, rows under / over
        bl = _edge_bound(edge, cl, qx, qy, rho, True)
        bh = _edge_bound(edge, ch, qx, qy, rho, False)
        bd = _row_bound(below, r0, qz, rho, rng, True) if r0 > 0 else np.inf
        bu = _row_bound(above, r1, qz, rho, rng, False) if r1 < nrows - 1 else np.inf
        done = True
        while True:
            bc = np.inf if 2 * s + 1 >= n_az else min(bl, bh)
            brw = min(bd, bu)
            bnd = min(bc, brw)
            if bnd == np.inf:
                break
            bnd = bnd * (1.0 - 1e-12) - eps
            if bnd >= 0.0 and best[k - 1] <= bnd * bnd:
                break
            if ev > budget:
                done = False
                break
            if brw <= bc:
                if bd <= bu:
                    r0 -= 1
                    rr = r0
                    bd = _row_bound(below, r0, qz, rho, rng, True) if r0 > 0 else np.inf
                else:
                    r1 += 1
                    rr = r1
                    bu = _row_bound(above, r1, qz, rho, rng, False) if r1 < nrows - 1 else np.inf
                _scan_row_cols(sp, start, n_az, rr, c - s, c + s, qx, qy, qz, best, k, kb)
                ev += _row_points(start, n_az, rr, c - s, c + s)
            else:
                s += 1
                cl = cl - 1 if cl > 0 else n_az - 1  # the new low column
                two = 2 * s != n_az  # else the new high column is the new low column
                for rr in range(r0, r1 + 1):
                    b = rr * n_az
                    if two:
                        _scan_points(sp, start[b + ch], start[b + ch + 1], qx, qy, qz, best, k, kb)
                        ev += start[b + ch + 1] - start[b + ch]
                    _scan_points(sp, start[b + cl], start[b + cl + 1], qx, qy, qz, best, k, kb)
                    ev += start[b + cl + 1] - start[b + cl]
                ch = ch + 1 if ch + 1 < n_az else 0
                bl = _edge_bound(edge, cl, qx, qy, rho, True)
                bh = _edge_bound(edge, ch, qx, qy, rho, False)
        total += ev
        if done:
            acc = 0.0
            for q in range(k):
                acc += math.sqrt(best[q])
            out[i] = acc / k
            flag[i] = False
        else:
            flag[i] = True
    return total


@nb.njit(cache=True, nogil=True)
def _sph_knn_mean(grid, k, budget, queries, out, flag):  # pragma: no cover - numba
    """``_sph_knn_core`` for any k."""
    return _sph_knn_core(grid, k, k, budget, queries, out, flag)


@nb.njit(cache=True, nogil=True)
def _sph_knn_mean_k10(grid, k, budget, queries, out, flag):  # pragma: no cover - numba
    return _sph_knn_core(grid, k, 10, budget, queries, out, flag)


@nb.njit(cache=True, nogil=True)
def _sph_knn_mean_k20(grid, k, budget, queries, out, flag):  # pragma: no cover - numba
    return _sph_knn_core(grid, k, 20, budget, queries, out, flag)


@nb.njit(cache=True, nogil=True)
def _sph_knn_mean_k50(grid, k, budget, queries, out, flag):  # pragma: no cover - numba
    return _sph_knn_core(grid, k, 50, budget, queries, out, flag)


# kernels specialised for common k (Open3D's and PCL's tutorial values 20 and 50, and 10): compiled on first use
_SPH_KERNELS = {10: _sph_knn_mean_k10, 20: _sph_knn_mean_k20, 50: _sph_knn_mean_k50}


@nb.njit(inline="always")
def _edge_bound(edge, e, x, y, rho, lower):  # pragma: no cover - numba
    """Distance from (x, y) to the half-plane at column edge e beyond it (clockwise side if ``lower``)."""
    ce = edge[e, 0]
    se = edge[e, 1]
    if x * ce + y * se <= 0.0:  # 90 degrees or more away: the nearest point of the half-plane is the z axis
        return rho
    return y * ce - x * se if lower else x * se - y * ce


@nb.njit(inline="always")
def _row_bound(tab, r, z, rho, rng, lower):  # pragma: no cover - numba
    """Distance from the point (rho, z) to the cone at the elevation ``tab[r]`` (under it if ``lower``)."""
    cb = tab[r, 0]
    sb = tab[r, 1]
    if rho * cb + z * sb <= 0.0:
        return rng
    return z * cb - rho * sb if lower else rho * sb - z * cb


def _run_chunks(n_items: int, n_points: int, kernel: Callable[[int, int], object]) -> list:
    """Call ``kernel(a, b)`` over consecutive ranges covering ``range(n_items)``, on up to
    ``numba.get_num_threads()`` Python threads (the kernels release the GIL); one thread below
    ``_MIN_POINTS_PER_THREAD`` points per thread. Returns the kernels' results in range order.
    """
    threads = min(nb.get_num_threads(), n_points // _MIN_POINTS_PER_THREAD)
    if threads <= 1:
        return [kernel(0, n_items)]
    edges = np.linspace(0, n_items, 8 * threads + 1).astype(np.int64)
    return list(_pool(threads).map(kernel, edges[:-1].tolist(), edges[1:].tolist()))


_POOLS: dict[int, tuple[int, ThreadPoolExecutor]] = {}
_POOLS_LOCK = threading.Lock()


def _pool(threads: int) -> ThreadPoolExecutor:
    """A persistent pool of ``threads`` workers: starting threads for every call cost ~2 ms a call here (a
    sizeable part of a 10 ms search). Re-created after a fork (a child inherits the pool but not its threads)."""
    with _POOLS_LOCK:
        pid, pool = _POOLS.get(threads, (None, None))
        if pool is None or pid != os.getpid():
            pool = ThreadPoolExecutor(max_workers=threads, thread_name_prefix=f"lidarnav-knn{threads}")
            _POOLS[threads] = (os.getpid(), pool)
        return pool


def _sph_knn_means(xyz64: np.ndarray, k: int, force: bool = False) -> np.ndarray | None:
    """Mean k-NN distances (input order) through the spherical grid, the flagged queries through the k-d tree;
    ``None`` when a sample of queries shows that the grid does not suit the cloud (unless ``force``).
    """
    n = xyz64.shape[0]
    grid = _sph_build(xyz64, _SPH_EL_BIN, _SPH_POINTS_PER_CELL)
    order = grid[5]
    out = np.empty(n)
    flag = np.zeros(n, np.bool_)

    fn = _SPH_KERNELS.get(k, _sph_knn_mean)

    def kernel(queries: np.ndarray) -> int:
        return fn(grid, k, _SPH_BUDGET, queries, out, flag)

    if not force:
        sample = np.unique(np.linspace(0, n - 1, min(n, _SPH_SAMPLE)).astype(np.int64))
        evals = kernel(sample)
        if evals > _SPH_MAX_EVALS_PER_K * k * sample.size or np.count_nonzero(flag) > _SPH_MAX_FLAGGED * sample.size:
            return None
    queries = np.arange(n)
    _run_chunks(n, n, lambda a, b: kernel(queries[a:b]))
    flagged = np.flatnonzero(flag)
    if flagged.size:
        out[flagged] = _tree_knn_means(xyz64, k, order[flagged])
    res = np.empty(n)
    res[order] = out
    return res


def _tree_knn_means(xyz64: np.ndarray, k: int, rows: np.ndarray | None = None) -> np.ndarray:
    """Mean k-NN distances through the k-d tree: of every point (input order), or of the input ``rows`` only."""
    t = _Tree(xyz64)
    out = np.empty(xyz64.shape[0])
    buckets = t.buckets
    if rows is not None:
        # only the buckets holding the wanted rows: bucket of each tree row, tree row of each input row
        by_start = buckets[np.argsort(t.start[buckets])]
        bucket_of = np.repeat(by_start, t.end[by_start] - t.start[by_start])
        tree_row = np.empty_like(t.perm)
        tree_row[t.perm] = np.arange(t.perm.size)
        buckets = np.unique(bucket_of[tree_row[rows]])
    _run_chunks(
        len(buckets),
        int((t.end - t.start)[buckets].sum()),
        lambda b0, b1: _knn_mean_distance(t.spts, t.start, t.end, t.left, t.box, buckets, b0, b1, t.maxm, k, out),
    )
    if rows is None:
        return t.to_input_order(out)
    return t.to_input_order(out)[rows]


def _knn_means(xyz64: np.ndarray, k: int, method: str = "auto") -> np.ndarray:
    """Mean distance of each point of a float64 (N, 3) array to its k nearest points (itself included).

    ``method``: ``"tree"`` (k-d tree), ``"grid"`` (spherical grid, k-d tree for the queries it flags) or
    ``"auto"`` (the grid for clouds of ``_SPH_MIN_POINTS`` points and more when a sample of queries finds it
    cheap, else the tree). All three give the same values, bit for bit.
    """
    if method == "grid" or (method == "auto" and xyz64.shape[0] >= _SPH_MIN_POINTS):
        res = _sph_knn_means(xyz64, k, force=method == "grid")
        if res is not None:
            return res
    return _tree_knn_means(xyz64, k)


# --------------------------------------------------------------------------------------------------------------
# voxel hashing kernel


@nb.njit(cache=True, nogil=True)
def _voxel_hash(xyz, origin, leaf, imin, dims):  # pragma: no cover - numba
    """Voxel id (first-occurrence order) of each point, the packed key, xyz sums, count and first point per voxel.

    The index along an axis is ``floor((float64(p) - origin) / leaf)`` (Open3D's formula, in the same float64
    operations); keys pack ``(ix - imin_x, iy - imin_y, iz - imin_z)`` in that lexicographic order. The
    arrays are kept small (int32 ids, sums sized by the voxel count): fresh pages cost more than the hashing.
    """
    n = xyz.shape[0]
    cap = 1
    bits = 0
    while cap < 2 * n:
        cap *= 2
        bits += 1
    shift = np.uint64(64 - bits)
    mask = cap - 1
    table_key = np.full(cap, -1, np.int64)
    table_val = np.empty(cap, np.int32)
    inv = np.empty(n, np.int32)
    first = np.empty(n, np.int32)
    d1 = dims[1]
    d2 = dims[2]
    o0 = origin[0]
    o1 = origin[1]
    o2 = origin[2]
    l0 = leaf[0]
    l1 = leaf[1]
    l2 = leaf[2]
    m = 0
    for i in range(n):
        a = np.int64(np.floor((np.float64(xyz[i, 0]) - o0) / l0)) - imin[0]
        b = np.int64(np.floor((np.float64(xyz[i, 1]) - o1) / l1)) - imin[1]
        c = np.int64(np.floor((np.float64(xyz[i, 2]) - o2) / l2)) - imin[2]
        key = (a * d1 + b) * d2 + c
        s = np.int64((np.uint64(key) * np.uint64(0x9E3779B97F4A7C15)) >> shift)
        while True:
            tk = table_key[s]
            if tk == key:
                inv[i] = table_val[s]
                break
            if tk == -1:
                table_key[s] = key
                table_val[s] = m
                first[m] = i
                inv[i] = m
                m += 1
                break
            s = (s + 1) & mask
    keys = np.empty(m, np.int64)
    for s in range(cap):
        if table_key[s] != -1:
            keys[table_val[s]] = table_key[s]
    sums = np.zeros((m, 4))
    for i in range(n):
        v = inv[i]
        sums[v, 0] += xyz[i, 0]
        sums[v, 1] += xyz[i, 1]
        sums[v, 2] += xyz[i, 2]
        sums[v, 3] += 1.0
    return inv, keys, sums, first[:m].copy()


# --------------------------------------------------------------------------------------------------------------
# stages


@register_stage("crop_box")
class CropBox(Stage):
    """Keep the points inside the axis-aligned cuboid ``min_xyz <= p <= max_xyz`` (bounds included, as PCL CropBox).

    Paper 000 (§III.A) crops the scan to a 3D cuboid around the robot before random sampling; it gives no
    dimensions, so both corners are required. A bound may be ``±inf`` (no limit on that side).

    Parameters
    ----------
    min_xyz, max_xyz:
        The corners, metres, in the cloud's frame; ``min_xyz[i] <= max_xyz[i]``.
    negative:
        Keep the points *outside* the box instead (strictly outside on at least one axis).
    """

    def __init__(self, min_xyz: Sequence[float], max_xyz: Sequence[float], negative: bool = False) -> None:
        super().__init__()
        self.min_xyz = _triple("crop_box", "min_xyz", min_xyz)
        self.max_xyz = _triple("crop_box", "max_xyz", max_xyz)
        for i, ax in enumerate("xyz"):
            if self.min_xyz[i] > self.max_xyz[i]:
                raise ConfigError(f"crop_box: min_xyz.{ax} = {self.min_xyz[i]} > max_xyz.{ax} = {self.max_xyz[i]}")
        self.negative = bool(negative)

    def apply(self, cloud: PointCloud) -> PointCloud:
        xyz = cloud.xyz
        finite = _finite_rows(cloud)
        inside = np.ones(len(cloud), bool)
        for a in range(3):  # float64 bounds: the comparison is exact, not rounded to float32
            col = xyz[:, a]
            inside &= (col >= np.float64(self.min_xyz[a])) & (col <= np.float64(self.max_xyz[a]))
        keep = finite & (~inside if self.negative else inside)
        self.last_info = {"nonfinite": int(finite.size - np.count_nonzero(finite)), "kept": int(np.count_nonzero(keep))}
        return _subset(cloud, keep)


@register_stage("pass_through")
class PassThrough(Stage):
    """Keep the points whose ``field`` value lies in ``[lo, hi]`` (both included, as PCL PassThrough).

    Parameters
    ----------
    field:
        ``"x"``, ``"y"``, ``"z"`` or the name of a 1D per-point field (``"intensity"``, ``"ring"``, ...). A name
        the cloud lacks is a ``ConfigError`` at call time.
    limits:
        ``(lo, hi)`` with ``lo <= hi``; either may be ``±inf``.
    negative:
        Keep the points with ``value < lo`` or ``value > hi`` instead.

    A point whose field value is NaN satisfies neither test and is dropped in both modes.
    """

    def __init__(self, field: str, limits: Sequence[float], negative: bool = False) -> None:
        super().__init__()
        if not isinstance(field, str) or not field:
            raise ConfigError(f"pass_through: field must be a non-empty string, got {field!r}")
        self.field = field
        if isinstance(limits, (str, bytes)) or not isinstance(limits, Sequence | np.ndarray) or len(limits) != 2:
            raise ConfigError(f"pass_through: limits must be (lo, hi), got {limits!r}")
        lo = _number("pass_through", "limits[0]", limits[0])
        hi = _number("pass_through", "limits[1]", limits[1])
        if lo > hi:
            raise ConfigError(f"pass_through: limits lo = {lo} > hi = {hi}")
        self.limits = (lo, hi)
        self.negative = bool(negative)

    def apply(self, cloud: PointCloud) -> PointCloud:
        v = _values("pass_through", cloud, self.field)
        lo, hi = np.float64(self.limits[0]), np.float64(self.limits[1])
        if self.negative:
            keep = (v < lo) | (v > hi)
        else:
            keep = (v >= lo) & (v <= hi)
        finite = _finite_rows(cloud)
        keep &= finite
        self.last_info = {"nonfinite": int(finite.size - np.count_nonzero(finite)), "kept": int(np.count_nonzero(keep))}
        return _subset(cloud, keep)


def _normalize_condition(node: object, path: str) -> dict:
    """Validate a condition tree and return it as plain dicts/lists with upper-case ops."""
    if isinstance(node, Sequence) and not isinstance(node, (str, bytes)):
        node = {"and": list(node)}  # a bare list is an AND of its items
    if not isinstance(node, Mapping):
        raise ConfigError(f"conditional: {path}: expected a mapping, got {node!r}")
    keys = set(node)
    if len(keys) == 1 and keys <= {"and", "or"}:
        (kind,) = keys
        items = node[kind]
        if isinstance(items, (str, bytes)) or not isinstance(items, Sequence) or len(items) == 0:
            raise ConfigError(f"conditional: {path}[{kind!r}]: expected a non-empty list of conditions, got {items!r}")
        return {kind: [_normalize_condition(c, f"{path}[{kind!r}][{i}]") for i, c in enumerate(items)]}
    if keys == {"field", "op", "value"}:
        field, op = node["field"], node["op"]
        if not isinstance(field, str) or not field:
            raise ConfigError(f"conditional: {path}['field']: expected a field name, got {field!r}")
        if not isinstance(op, str) or op.upper() not in _OPS:
            raise ConfigError(f"conditional: {path}['op']: expected one of {', '.join(_OPS)}, got {op!r}")
        value = _number("conditional", f"{path}['value']", node["value"])
        return {"field": field, "op": op.upper(), "value": value}
    raise ConfigError(
        f"conditional: {path}: expected {{'and': [...]}}, {{'or': [...]}} or {{'field', 'op', 'value'}}, "
        f"got keys {sorted(map(str, keys))}"
    )


def _evaluate(node: dict, cloud: PointCloud) -> np.ndarray:
    if "and" in node or "or" in node:
        kind = "and" if "and" in node else "or"
        masks = [_evaluate(c, cloud) for c in node[kind]]
        out = masks[0].copy()
        for m in masks[1:]:
            if kind == "and":
                out &= m
            else:
                out |= m
        return out
    v = _values("conditional", cloud, node["field"])
    x = np.float64(node["value"])  # compare in float64, not rounded to the field's dtype
    op = node["op"]
    if op == "GT":
        return v > x
    if op == "GE":
        return v >= x
    if op == "LT":
        return v < x
    if op == "LE":
        return v <= x
    return v == x


@register_stage("conditional")
class Conditional(Stage):
    """Keep the points that satisfy a condition tree (PCL ConditionalRemoval with ConditionAnd/ConditionOr).

    ``condition`` is YAML-friendly nested data: a comparison ``{"field": "z", "op": "GT", "value": -1.5}``
    (``op`` one of ``GT GE LT LE EQ``, case-insensitive, meaning ``field op value``; ``field`` is ``x``/``y``/``z``
    or a 1D per-point field), ``{"and": [c, ...]}``, ``{"or": [c, ...]}``, nested to any depth; a bare list is an
    AND. Example (paper 004 §3, a piecewise region)::

        {"and": [{"field": "z", "op": "GT", "value": -1.5},
                 {"or": [{"field": "x", "op": "LT", "value": 20.0}, {"field": "intensity", "op": "GE", "value": 0.3}]}]}

    Values are compared in float64, exactly: ``EQ`` is exact equality, so against a float32 field it needs the
    float32 value itself (``EQ`` suits integer fields such as ``ring``). A comparison with a NaN value is false.
    """

    def __init__(self, condition: Mapping | Sequence) -> None:
        super().__init__()
        self.condition = _normalize_condition(condition, "condition")

    def apply(self, cloud: PointCloud) -> PointCloud:
        keep = _evaluate(self.condition, cloud)
        finite = _finite_rows(cloud)
        keep &= finite
        self.last_info = {"nonfinite": int(finite.size - np.count_nonzero(finite)), "kept": int(np.count_nonzero(keep))}
        return _subset(cloud, keep)


@register_stage("statistical_outlier")
class StatisticalOutlier(Stage):
    """Statistical outlier removal with Open3D's ``remove_statistical_outlier`` semantics (paper 004 §3).

    For each point the mean distance ``d_i`` to its ``mean_k`` nearest points *including itself* is computed;
    with ``mu = sum(d_i > 0) / N`` and ``s = sqrt(sum_{d_i > 0} (d_i - mu)^2 / (N - 1))`` the inliers are the points
    with ``0 < d_i < mu + std_ratio * s``. So ``mean_k = 1`` removes every point, and PCL's ``setMeanK(k)``
    (which excludes the point) corresponds to ``mean_k = k + 1``.

    Parameters
    ----------
    mean_k:
        Neighbours per point, the point itself included, >= 1. ``mean_k`` larger than the number of (finite)
        points in a cloud is a ``ConfigError`` at call time naming both.
    std_ratio:
        Multiplier of the standard deviation of the mean distances, > 0.

    ``last_info``: ``removed`` (outliers), ``nonfinite``, ``mean``, ``std``, ``threshold``.
    """

    def __init__(self, mean_k: int = 20, std_ratio: float = 2.0) -> None:
        super().__init__()
        self.mean_k = _integer("statistical_outlier", "mean_k", mean_k, 1)
        self.std_ratio = positive("statistical_outlier", "std_ratio", std_ratio)

    def mean_distances(self, xyz64: np.ndarray) -> np.ndarray:
        """Mean distance of each point to its ``mean_k`` nearest points (itself included), input order."""
        n = xyz64.shape[0]
        if self.mean_k > n:
            raise ConfigError(f"statistical_outlier: mean_k = {self.mean_k} is larger than the cloud's N = {n} points")
        return _knn_means(xyz64, self.mean_k)

    def apply(self, cloud: PointCloud) -> PointCloud:
        cloud, bad = _split_finite(cloud)
        n = len(cloud)
        if n == 0:
            self.last_info = {"removed": 0, "nonfinite": bad}
            return cloud
        d = self.mean_distances(_xyz64(cloud))
        valid = d > 0.0
        # summed in sorted order, so the statistics (and the inlier set) do not depend on the point order
        dv = np.sort(d[valid])
        mu = float(dv.sum()) / n
        std = math.sqrt(float(np.square(dv - mu).sum()) / (n - 1)) if n > 1 else 0.0
        threshold = mu + self.std_ratio * std
        keep = valid & (d < threshold)
        kept = int(np.count_nonzero(keep))
        self.last_info = {"removed": n - kept, "nonfinite": bad, "mean": mu, "std": std, "threshold": threshold}
        return _subset(cloud, keep)


@register_stage("radius_outlier")
class RadiusOutlier(Stage):
    """Radius outlier removal with Open3D's ``remove_radius_outlier(nb_points, radius)`` semantics.

    A point is kept when at least ``min_neighbors`` *other* points lie at a distance strictly below ``radius``
    (Open3D counts the point itself and keeps it when the count exceeds ``nb_points``: the same set).

    Parameters
    ----------
    radius:
        Search radius, metres, > 0.
    min_neighbors:
        Required number of other points inside the radius, >= 1.

    ``last_info``: ``removed``, ``nonfinite``.
    """

    def __init__(self, radius: float = 0.5, min_neighbors: int = 5) -> None:
        super().__init__()
        self.radius = positive("radius_outlier", "radius", radius)
        self.min_neighbors = _integer("radius_outlier", "min_neighbors", min_neighbors, 1)

    def neighbor_counts(self, xyz64: np.ndarray) -> np.ndarray:
        """Points strictly within ``radius`` of each point, itself included, capped at ``min_neighbors + 1``."""
        t = _Tree(xyz64)
        out = np.zeros(len(xyz64), np.int64)
        r2 = self.radius * self.radius
        cap = self.min_neighbors + 1
        t.run(lambda b0, b1: _count_within(t.spts, t.start, t.end, t.left, t.box, t.buckets, b0, b1, r2, cap, out))
        return t.to_input_order(out)

    def apply(self, cloud: PointCloud) -> PointCloud:
        cloud, bad = _split_finite(cloud)
        if len(cloud) == 0:
            self.last_info = {"removed": 0, "nonfinite": bad}
            return cloud
        keep = self.neighbor_counts(_xyz64(cloud)) > self.min_neighbors
        kept = int(np.count_nonzero(keep))
        self.last_info = {"removed": len(cloud) - kept, "nonfinite": bad}
        return _subset(cloud, keep)


@register_stage("voxel_grid")
class VoxelGrid(Stage):
    """Voxel-grid downsampling: one point per occupied voxel, at the centroid of the voxel's points (paper 004 §3).

    Parameters
    ----------
    leaf:
        Voxel edge, metres: a number or ``(lx, ly, lz)``, each > 0.
    origin:
        ``"min_bound"`` (default, Open3D ``voxel_down_sample``): the grid starts at ``min(p) - leaf / 2`` per axis,
        so it moves with the cloud; ``"zero"``: the grid is anchored at the frame origin (voxel ``floor(p / leaf)``,
        as PCL VoxelGrid), the same for every cloud.

    Output order is by voxel index (x, then y, then z), independent of the input order. ``xyz`` and every
    floating-point field are averaged in float64 over the voxel's points (a field's NaN values are left out of
    its average; the average is NaN only when all of the voxel's values are NaN); other fields (integers,
    booleans) take the value of the voxel's first point in input order. ``last_info``: ``voxels``, ``nonfinite``.
    """

    def __init__(self, leaf: float | Sequence[float] = 0.2, origin: str = "min_bound") -> None:
        super().__init__()
        if isinstance(leaf, numbers.Real) and not isinstance(leaf, bool):
            self.leaf: float | tuple[float, float, float] = positive("voxel_grid", "leaf", leaf)
            self._leaf = np.full(3, self.leaf)
        else:
            lx, ly, lz = _triple("voxel_grid", "leaf", leaf)
            self.leaf = (
                positive("voxel_grid", "leaf.x", lx),
                positive("voxel_grid", "leaf.y", ly),
                positive("voxel_grid", "leaf.z", lz),
            )
            self._leaf = np.asarray(self.leaf, np.float64)
        if origin not in ("min_bound", "zero"):
            raise ConfigError(f"voxel_grid: origin must be 'min_bound' or 'zero', got {origin!r}")
        self.origin = origin

    def _voxelize(self, xyz: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, ...]:
        """For finite points with float64 corners lo, hi: (voxel id per point, xyz sums + count per voxel, first
        point per voxel, order). Voxel ids are in first-occurrence order; ``order`` sorts them by voxel index.
        """
        leaf = self._leaf
        origin = lo - leaf * 0.5 if self.origin == "min_bound" else np.zeros(3)
        flo = np.floor((lo - origin) / leaf)
        fhi = np.floor((hi - origin) / leaf)
        if not (np.abs(flo).max() < 2.0**62 and np.abs(fhi).max() < 2.0**62):
            raise ConfigError(
                f"voxel_grid: leaf {self.leaf} is too small for the cloud's extent {lo.tolist()} .. {hi.tolist()}"
            )
        imin = flo.astype(np.int64)
        dims = (fhi - flo).astype(np.int64) + 1
        if float(dims[0]) * float(dims[1]) * float(dims[2]) < 2.0**62:
            inv, keys, sums, first = _voxel_hash(xyz, origin, leaf, imin, dims)
            return inv, sums, first, np.argsort(keys)  # keys are distinct
        # huge grids: the packed key would overflow int64; sort the index triples instead (slower, rare)
        ijk = np.floor((xyz.astype(np.float64) - origin) / leaf).astype(np.int64)
        uniq, first, inv = np.unique(ijk, axis=0, return_index=True, return_inverse=True)
        inv = inv.reshape(-1)
        m = uniq.shape[0]
        sums = np.empty((m, 4))
        for a in range(3):
            sums[:, a] = np.bincount(inv, weights=xyz[:, a].astype(np.float64), minlength=m)
        sums[:, 3] = np.bincount(inv, minlength=m)
        return inv, sums, first, np.arange(m)

    def apply(self, cloud: PointCloud) -> PointCloud:
        ok, bad, lo, hi = _scan_xyz(cloud.xyz)
        if bad:
            cloud = _subset(cloud, ok)
        if len(cloud) == 0:
            self.last_info = {"voxels": 0, "nonfinite": bad}
            return cloud
        inv, sums, first, order = self._voxelize(cloud.xyz, lo, hi)
        m = sums.shape[0]
        s = sums[order]
        xyz = (s[:, :3] / s[:, 3:4]).astype(np.float32)
        fields = {}
        for name, v in cloud.fields.items():
            if v.dtype.kind == "f":
                fields[name] = _field_means(v, inv, m, sums[:, 3])[order]
            else:
                fields[name] = v[first[order]]
        self.last_info = {"voxels": m, "nonfinite": bad}
        return PointCloud(xyz, fields, cloud.frame, cloud.stamp)


def _field_means(v: np.ndarray, inv: np.ndarray, m: int, counts: np.ndarray) -> np.ndarray:
    """Per-voxel NaN-ignoring mean of a float field of any trailing shape, in the field's dtype."""
    flat = v.reshape(v.shape[0], -1)
    out = np.empty((m, flat.shape[1]), np.float64)
    for c in range(flat.shape[1]):
        col = flat[:, c]
        ok = np.isfinite(col)
        if ok.all():
            out[:, c] = np.bincount(inv, weights=col.astype(np.float64), minlength=m) / counts
        else:
            # +-inf values count as values (their mean is +-inf or NaN); only NaN is left out
            ok = ~np.isnan(col)
            total = np.bincount(inv[ok], weights=col[ok].astype(np.float64), minlength=m)
            cnt = np.bincount(inv[ok], minlength=m)
            with np.errstate(invalid="ignore", divide="ignore"):
                out[:, c] = np.where(cnt > 0, total / np.maximum(cnt, 1), np.nan)
    return out.reshape((m,) + v.shape[1:]).astype(v.dtype)


@register_stage("random_sample")
class RandomSample(Stage):
    """Exactly ``n`` points (paper 000 §III.A: ``n = 1080`` after the crop box), deterministic by ``seed``.

    With N >= n finite points, ``n`` distinct points are drawn uniformly without replacement and returned in
    input order. With N < n and ``pad=True`` (the paper-000 mode, default) the output is the whole cloud
    repeated in input order and cut at ``n`` points (output index ``i`` is input point ``i mod N``);
    ``last_info["padded"]`` is ``n - N``. With ``pad=False`` the N points are returned as they are (PCL
    RandomSample). An empty cloud (or one with no finite point) comes out empty: there is nothing to repeat.

    Each call draws from a fresh ``numpy.random.default_rng(seed)``: the stage is a pure function of its input.

    Parameters
    ----------
    n:
        Points wanted, >= 1.
    seed:
        Seed of the generator, >= 0.
    pad:
        Repeat points up to ``n`` when fewer remain.
    """

    def __init__(self, n: int = 1080, seed: int = 0, pad: bool = True) -> None:
        super().__init__()
        self.n = _integer("random_sample", "n", n, 1)
        self.seed = _integer("random_sample", "seed", seed, 0)
        self.pad = bool(pad)

    def apply(self, cloud: PointCloud) -> PointCloud:
        cloud, bad = _split_finite(cloud)
        m = len(cloud)
        if m >= self.n:
            rng = np.random.default_rng(self.seed)
            idx = np.sort(rng.choice(m, size=self.n, replace=False))
            padded = 0
        elif self.pad and m > 0:
            idx = np.arange(self.n) % m
            padded = self.n - m
        else:
            idx = np.arange(m)
            padded = 0
        self.last_info = {"padded": padded, "nonfinite": bad, "available": m}
        return _subset(cloud, idx)


@register_stage("gaussian_smooth")
class GaussianSmooth(Stage):
    """Gaussian smoothing of the positions (paper 001 §3.2, eq. 1).

    Each point moves to the Gaussian-weighted average of the points within ``radius`` of it (itself included):
    ``p_i' = sum_j w_ij p_j / sum_j w_ij`` with ``w_ij = exp(-|p_i - p_j|^2 / (2 sigma^2))`` over
    ``|p_i - p_j| <= radius``. Eq. 1's constant ``1 / (2 pi SD^3)`` cancels in the normalised average; its exponent
    reads ``2 SD^3``, which we take for a typo of the standard ``2 SD^2`` (the literal formula is ``sigma = SD**1.5``).
    A point with no neighbour stays where it is. Fields are carried along unchanged; the point count is kept
    (less the non-finite points, which are dropped).

    Parameters
    ----------
    sigma:
        Standard deviation of the kernel, metres, > 0.
    radius:
        Neighbourhood radius, metres, > 0; ``None`` means ``3 * sigma``.
    """

    def __init__(self, sigma: float = 0.05, radius: float | None = None) -> None:
        super().__init__()
        self.sigma = positive("gaussian_smooth", "sigma", sigma)
        self.radius = 3.0 * self.sigma if radius is None else positive("gaussian_smooth", "radius", radius)

    def apply(self, cloud: PointCloud) -> PointCloud:
        cloud, bad = _split_finite(cloud)
        self.last_info = {"nonfinite": bad}
        if len(cloud) == 0:
            return cloud
        t = _Tree(_xyz64(cloud))
        avg = np.empty((len(cloud), 3))
        r2 = self.radius**2
        g = 1.0 / (2.0 * self.sigma**2)
        t.run(
            lambda b0, b1: _gaussian_average(
                t.spts, t.start, t.end, t.left, t.box, t.buckets, b0, b1, t.maxm, r2, g, avg
            )
        )
        return cloud.with_xyz(t.to_input_order(avg).astype(np.float32))


@register_stage("remove_nonfinite")
class RemoveNonFinite(Stage):
    """Drop the points with a NaN or inf coordinate; ``last_info["removed"]`` counts them.

    Parameters
    ----------
    fields:
        Names of per-point fields that must be finite too (every component of a multi-column field); a name
        the cloud lacks is a ``ConfigError`` at call time. Integer and boolean fields are always finite.
    """

    def __init__(self, fields: Sequence[str] = ()) -> None:
        super().__init__()
        if isinstance(fields, str) or not all(isinstance(f, str) and f for f in fields):
            raise ConfigError(f"remove_nonfinite: fields must be a list of field names, got {fields!r}")
        self.fields = tuple(fields)

    def apply(self, cloud: PointCloud) -> PointCloud:
        keep = _finite_rows(cloud)
        for name in self.fields:
            if name in _AXES:
                continue
            if name not in cloud.fields:
                raise ConfigError(f"remove_nonfinite: field {name!r} not in cloud; it has {sorted(cloud.fields)}")
            v = cloud.fields[name]
            if v.dtype.kind in "fc":
                keep &= np.isfinite(v.reshape(v.shape[0], -1)).all(axis=1)
        self.last_info = {"removed": int(keep.size - np.count_nonzero(keep))}
        return _subset(cloud, keep)
