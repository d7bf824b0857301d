"""Clustering: K-means (paper 001, §3.3: points grouped by their Euclidean distance to the cluster centroids,
eq. 2) with seeded k-means++ initialisation, and Euclidean clustering (connected components of the graph
linking points closer than a tolerance).

Both leave an int32 field ``cluster`` on the cloud (stages ``kmeans`` and ``euclidean_cluster``); -1 marks
points without a cluster (non-finite points; for Euclidean clusters also those in clusters outside
``[min_size, max_size]``). Euclidean cluster labels are canonical: clusters are numbered by decreasing size,
ties by their lexicographically smallest point, so the label of a point does not depend on the order of the
points in the cloud.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from lidarnav.errors import ConfigError
from lidarnav.perception.base import Stage, positive, register_stage
from lidarnav.pointcloud import PointCloud


def _int(stage: str, name: str, value, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or int(value) < minimum:
        raise ConfigError(f"{stage}: {name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _points(points) -> np.ndarray:
    p = points.xyz if isinstance(points, PointCloud) else np.asarray(points)
    if p.ndim != 2:
        raise ValueError(f"points must be (N, D), got shape {p.shape}")
    return p


# ---------------------------------------------------------------------------------------------------------
# K-means
# ---------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class KMeansResult:
    labels: np.ndarray  # (N,) int32, -1 for non-finite points
    centers: np.ndarray  # (k, D) float64
    inertia: float  # sum of squared distances of the points to their centres
    n_iter: int  # Lloyd iterations of the best run


@nb.njit(cache=True)
def _assign(p, centers, labels, d2):
    """Nearest centre of every point (eq. 2: Euclidean distance); returns the inertia."""
    n, dim = p.shape
    k = centers.shape[0]
    tot = 0.0
    for i in range(n):
        best = np.inf
        bj = 0
        for j in range(k):
            s = 0.0
            for q in range(dim):
                t = p[i, q] - centers[j, q]
                s += t * t
            if s < best:
                best = s
                bj = j
        labels[i] = bj
        d2[i] = best
        tot += best
    return tot


@nb.njit(cache=True)
def _update(p, labels, k, centers, counts):
    n, dim = p.shape
    centers[:] = 0.0
    counts[:] = 0
    for i in range(n):
        j = labels[i]
        counts[j] += 1
        for q in range(dim):
            centers[j, q] += p[i, q]
    for j in range(k):
        if counts[j] > 0:
            for q in range(dim):
                centers[j, q] /= counts[j]


def _kmeans_pp(p: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """k-means++ seeding: each new centre drawn with probability proportional to D(x)²."""
    n = p.shape[0]
    centers = np.empty((k, p.shape[1]))
    centers[0] = p[rng.integers(n)]
    d2 = np.sum((p - centers[0]) ** 2, axis=1)
    for j in range(1, k):
        tot = d2.sum()
        i = int(rng.integers(n)) if tot <= 0 else int(np.searchsorted(np.cumsum(d2), rng.random() * tot, "right"))
        centers[j] = p[min(i, n - 1)]
        d2 = np.minimum(d2, np.sum((p - centers[j]) ** 2, axis=1))
    return centers


def kmeans(points, k: int, seed: int = 0, n_init: int = 3, max_iter: int = 100, tol: float = 1e-6) -> KMeansResult:
    """Lloyd's K-means with seeded k-means++ initialisation, best of ``n_init`` runs by inertia.

    points: (N, D) array or a cloud (its xyz). k: clusters (clipped to the number of finite points).
    seed: the whole result is a function of (points, k, seed, n_init, max_iter, tol). tol: stop when no centre
    moves more than ``tol`` (in the points' units). An emptied cluster is re-seeded at the point farthest from
    its centre.
    """
    p_all = _points(points)
    k = _int("kmeans", "k", k)
    n_init = _int("kmeans", "n_init", n_init)
    max_iter = _int("kmeans", "max_iter", max_iter)
    tol = positive("kmeans", "tol", tol, allow_zero=True)
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ConfigError(f"kmeans: seed must be a non-negative integer, got {seed!r}")
    labels_all = np.full(p_all.shape[0], -1, np.int32)
    ok = np.isfinite(p_all).all(axis=1)
    p = np.ascontiguousarray(p_all[ok], dtype=np.float64)
    n = p.shape[0]
    if n == 0:
        return KMeansResult(labels_all, np.zeros((0, p_all.shape[1])), 0.0, 0)
    k = min(k, n)
    rng = np.random.default_rng(int(seed))
    best: tuple[float, np.ndarray, np.ndarray, int] | None = None
    labels = np.empty(n, np.int64)
    d2 = np.empty(n)
    counts = np.empty(k, np.int64)
    for _ in range(n_init):
        centers = _kmeans_pp(p, k, rng)
        new = np.empty_like(centers)
        it = 0
        for it in range(1, max_iter + 1):  # noqa: B007 - the count is reported
            _assign(p, centers, labels, d2)
            _update(p, labels, k, new, counts)
            for j in np.flatnonzero(counts == 0):
                far = int(np.argmax(d2))
                new[j] = p[far]
                d2[far] = 0.0
            shift = float(np.max(np.sqrt(np.sum((new - centers) ** 2, axis=1))))
            centers, new = new, centers
            if shift <= tol:
                break
        inertia = _assign(p, centers, labels, d2)
        if best is None or inertia < best[0]:
            best = (inertia, centers.copy(), labels.astype(np.int32), it)
    inertia, centers, lab, it = best
    labels_all[ok] = lab
    return KMeansResult(labels_all, centers, float(inertia), int(it))


@register_stage("kmeans")
class KMeansStage(Stage):
    """K-means on the points (field ``cluster``). Parameters: k, seed, n_init, max_iter, tol (see :func:`kmeans`);
    use: "xyz" or "xy" (cluster on the horizontal coordinates only)."""

    def __init__(
        self, k: int = 8, seed: int = 0, n_init: int = 3, max_iter: int = 100, tol: float = 1e-6, use: str = "xyz"
    ) -> None:
        super().__init__()
        self.k = _int("kmeans", "k", k)
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise ConfigError(f"kmeans: seed must be a non-negative integer, got {seed!r}")
        self.seed = int(seed)
        self.n_init = _int("kmeans", "n_init", n_init)
        self.max_iter = _int("kmeans", "max_iter", max_iter)
        self.tol = positive("kmeans", "tol", tol, allow_zero=True)
        if use not in ("xyz", "xy"):
            raise ConfigError(f"kmeans: use must be 'xyz' or 'xy', got {use!r}")
        self.use = use
        self._centers = np.zeros((0, 3))

    @property
    def centers(self) -> np.ndarray:
        """Cluster centres of the last run."""
        return self._centers

    def __call__(self, cloud: PointCloud) -> PointCloud:
        if len(cloud) == 0:
            self.last_info = {"clusters": 0}
            return PointCloud(cloud.xyz, {**cloud.fields, "cluster": np.zeros(0, np.int32)}, cloud.frame, cloud.stamp)
        return super().__call__(cloud)

    def apply(self, cloud: PointCloud) -> PointCloud:
        p = cloud.xyz if self.use == "xyz" else cloud.xyz[:, :2]
        res = kmeans(p, self.k, self.seed, self.n_init, self.max_iter, self.tol)
        self._centers = res.centers
        self.last_info = {
            "clusters": int(res.centers.shape[0]),
            "inertia": round(res.inertia, 6),
            "iterations": res.n_iter,
        }
        return PointCloud(cloud.xyz, {**cloud.fields, "cluster": res.labels}, cloud.frame, cloud.stamp)


# ---------------------------------------------------------------------------------------------------------
# Euclidean clusters
# ---------------------------------------------------------------------------------------------------------
@nb.njit(cache=True)
def _find(parent, i):
    root = i
    while parent[root] != root:
        root = parent[root]
    while parent[i] != root:  # path compression
        nxt = parent[i]
        parent[i] = root
        i = nxt
    return root


@nb.njit(cache=True)
def _grid_components(p, starts, keys, coords, tol, reach, dims):
    """Union-find over grid cells of side tol / sqrt(D): the points of one cell are all within ``tol`` of each
    other; two cells are joined when some pair of their points is. Returns the component of every cell."""
    n_cells = starts.shape[0] - 1
    dim = p.shape[1]
    parent = np.arange(n_cells)
    tol2 = tol * tol
    span = 2 * reach + 1
    n_off = span**dim
    off = np.empty(dim, np.int64)
    for c in range(n_cells):
        for o in range(n_off):
            t = o
            key = 0
            later = False
            decided = False
            gap2 = 0.0
            for q in range(dim):
                off[q] = t % span - reach
                t //= span
            for q in range(dim):
                d = off[q]
                if not decided and d != 0:
                    later = d > 0
                    decided = True
                g = max(abs(d) - 1, 0)
                gap2 += g * g
            if not later:  # each pair of cells once (the offset's first non-zero coordinate is positive)
                continue
            if gap2 * tol2 / dim >= tol2:  # the cells are too far apart (cell side = tol / sqrt(dim))
                continue
            ok = True
            for q in range(dim):
                v = coords[c, q] + off[q]
                if v < 0 or v >= dims[q]:
                    ok = False
                    break
                key = key * dims[q] + v
            if not ok:
                continue
            # binary search for the neighbour cell
            lo, hi = 0, n_cells
            while lo < hi:
                mid = (lo + hi) // 2
                if keys[mid] < key:
                    lo = mid + 1
                else:
                    hi = mid
            if lo == n_cells or keys[lo] != key:
                continue
            ra = _find(parent, c)
            rb = _find(parent, lo)
            if ra == rb:
                continue
            found = False
            for i in range(starts[c], starts[c + 1]):
                for j in range(starts[lo], starts[lo + 1]):
                    s2 = 0.0
                    for q in range(dim):
                        t2 = p[i, q] - p[j, q]
                        s2 += t2 * t2
                    if s2 <= tol2:
                        found = True
                        break
                if found:
                    break
            if found:
                parent[max(ra, rb)] = min(ra, rb)
    comp = np.empty(n_cells, np.int64)
    for c in range(n_cells):
        comp[c] = _find(parent, c)
    return comp


def _components_grid(p: np.ndarray, tol: float) -> np.ndarray | None:
    dim = p.shape[1]
    side = tol / math.sqrt(dim) * (1.0 - 1e-9)
    lo = p.min(axis=0)
    ij = np.floor((p - lo) / side).astype(np.int64)
    dims = ij.max(axis=0) + 1
    if float(np.prod(dims.astype(np.float64))) > 2.0**62:
        return None
    key = np.zeros(p.shape[0], np.int64)
    for q in range(dim):
        key = key * dims[q] + ij[:, q]
    order = np.argsort(key, kind="stable")
    ks = key[order]
    first = np.r_[0, np.flatnonzero(ks[1:] != ks[:-1]) + 1]
    starts = np.r_[first, ks.size].astype(np.int64)
    keys = ks[first]
    coords = ij[order[first]]
    comp_cell = _grid_components(np.ascontiguousarray(p[order]), starts, keys, coords, tol, 2, dims)
    comp = np.empty(p.shape[0], np.int64)
    comp[order] = np.repeat(comp_cell, np.diff(starts))
    return np.unique(comp, return_inverse=True)[1].ravel()


def _components_kdtree(p: np.ndarray, tol: float) -> np.ndarray:
    n = p.shape[0]
    pairs = cKDTree(p).query_pairs(tol, output_type="ndarray")
    graph = coo_matrix((np.ones(pairs.shape[0], np.int8), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)[1]


def euclidean_clusters(
    points, tolerance: float, min_size: int = 1, max_size: int | None = None, method: str = "grid"
) -> np.ndarray:
    """Labels (N,) int32 of the connected components of the graph joining points within ``tolerance``.

    method: "kdtree" (all pairs from cKDTree.query_pairs, scipy's connected_components: memory and time grow
    with the number of pairs) or "grid" (numba union-find over cells of side tolerance/√D: the points of a cell
    are joined without tests, two cells once one close pair is found; much faster on dense clouds). Both give
    the same partition. Components with fewer than ``min_size`` or more than ``max_size`` points, and
    non-finite points, get -1. Labels are canonical (module doc).
    """
    p_all = _points(points)
    tolerance = positive("euclidean_clusters", "tolerance", tolerance)
    min_size = _int("euclidean_clusters", "min_size", min_size)
    if max_size is not None:
        max_size = _int("euclidean_clusters", "max_size", max_size)
    if method not in ("grid", "kdtree"):
        raise ConfigError(f"euclidean_clusters: method must be 'grid' or 'kdtree', got {method!r}")
    out = np.full(p_all.shape[0], -1, np.int32)
    ok = np.flatnonzero(np.isfinite(p_all).all(axis=1))
    if ok.size == 0:
        return out
    p = np.ascontiguousarray(p_all[ok], dtype=np.float64)
    n = p.shape[0]
    comp = _components_grid(p, tolerance) if method == "grid" else None
    if comp is None:
        comp = _components_kdtree(p, tolerance)
    sizes = np.bincount(comp)
    # canonical numbering: size descending, then the lexicographically smallest point of the component
    order = np.lexsort(p.T[::-1])  # points sorted lexicographically by (x, y, z, ...)
    first = np.full(sizes.shape[0], n, np.int64)
    np.minimum.at(first, comp[order], np.arange(n))
    keep = sizes >= min_size
    if max_size is not None:
        keep &= sizes <= max_size
    ids = np.flatnonzero(keep)
    ranked = ids[np.lexsort((first[ids], -sizes[ids]))]
    label_of = np.full(sizes.shape[0], -1, np.int32)
    label_of[ranked] = np.arange(ranked.size, dtype=np.int32)
    out[ok] = label_of[comp]
    return out


@register_stage("euclidean_cluster")
class EuclideanCluster(Stage):
    """Euclidean clustering (field ``cluster``, -1: unclustered). Parameters: tolerance (m), min_size,
    max_size (None: unbounded), method ("grid" | "kdtree", see :func:`euclidean_clusters`), keep: "all" or
    "clustered" (drop the -1 points)."""

    def __init__(
        self,
        tolerance: float = 0.5,
        min_size: int = 10,
        max_size: int | None = None,
        method: str = "grid",
        keep: str = "all",
    ) -> None:
        super().__init__()
        self.tolerance = positive("euclidean_cluster", "tolerance", tolerance)
        self.min_size = _int("euclidean_cluster", "min_size", min_size)
        self.max_size = None if max_size is None else _int("euclidean_cluster", "max_size", max_size)
        if self.max_size is not None and self.max_size < self.min_size:
            raise ConfigError("euclidean_cluster: max_size must be >= min_size")
        if method not in ("grid", "kdtree"):
            raise ConfigError(f"euclidean_cluster: method must be 'grid' or 'kdtree', got {method!r}")
        self.method = method
        if keep not in ("all", "clustered"):
            raise ConfigError(f"euclidean_cluster: keep must be 'all' or 'clustered', got {keep!r}")
        self.keep = keep

    def __call__(self, cloud: PointCloud) -> PointCloud:
        if len(cloud) == 0:
            self.last_info = {"clusters": 0, "unclustered": 0}
            return PointCloud(cloud.xyz, {**cloud.fields, "cluster": np.zeros(0, np.int32)}, cloud.frame, cloud.stamp)
        return super().__call__(cloud)

    def apply(self, cloud: PointCloud) -> PointCloud:
        lab = euclidean_clusters(cloud.xyz, self.tolerance, self.min_size, self.max_size, self.method)
        self.last_info = {
            "clusters": int(lab.max()) + 1 if lab.size else 0,
            "unclustered": int(np.count_nonzero(lab < 0)),
        }
        out = PointCloud(cloud.xyz, {**cloud.fields, "cluster": lab}, cloud.frame, cloud.stamp)
        return out[lab >= 0] if self.keep == "clustered" else out


def cluster_boxes(cloud: PointCloud, field: str = "cluster") -> np.ndarray:
    """(C, 6) axis-aligned boxes [x_min, y_min, z_min, x_max, y_max, z_max] of clusters 0..C-1."""
    lab = np.asarray(cloud.fields[field])
    c = int(lab.max()) + 1 if lab.size and lab.max() >= 0 else 0
    out = np.full((c, 6), np.nan)
    if c == 0:
        return out
    sel = lab >= 0
    p = cloud.xyz[sel].astype(np.float64)
    lo = np.full((c, 3), math.inf)
    hi = np.full((c, 3), -math.inf)
    np.minimum.at(lo, lab[sel], p)
    np.maximum.at(hi, lab[sel], p)
    out[:, :3], out[:, 3:] = lo, hi
    return out
