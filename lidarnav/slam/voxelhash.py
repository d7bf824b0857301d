"""A voxel-hash point map for LiDAR odometry, in numba: bounded points per voxel, nearest-neighbour search in
the 27 voxels around a query, removal of voxels far from the sensor, and first-point voxel downsampling.

Layout (all plain arrays, so every kernel is a serial ``@njit`` function):

* voxel ``(i, j, k) = floor(p / voxel_size)``, packed into one non-negative int64 key (21 bits per axis,
  ±2²⁰ voxels: ±1,048 km at 1 m);
* an open-addressing hash table (power-of-two size, linear probing, load ≤ 1/2) from key to a dense voxel
  index; the table is rebuilt, not tombstoned, when voxels are removed;
* per voxel at most ``max_points`` points (``points[v, :count[v]]``); a new point joins a voxel only while it
  has room and lies at least ``min_spacing`` from every point already there, so a voxel keeps a spread of
  points and the map does not thicken where the sensor lingers.

:func:`nearest_in_map` looks at the query's own voxel first and skips every neighbour voxel whose box is farther
than the best distance so far (or the search radius): with radii below the voxel size most queries touch one
to four voxels, not 27. The answer is the exact nearest neighbour within ``min(radius, voxel_size)``; beyond
one voxel size it is the nearest among the 27 voxels (as in KISS-ICP), which the odometry's ``3 σ`` radius
seldom reaches after the first sweeps. Bad input raises :class:`~lidarnav.errors.MatchError` (non-finite
points are dropped by the callers in :mod:`lidarnav.slam.voxel_odometry`; ``VoxelHashMap.add`` refuses them).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from lidarnav.errors import ConfigError, MatchError

_BITS = 21
_OFF = 1 << (_BITS - 1)
_AXIS = (1 << _BITS) - 1
EMPTY = -1


# ---------------------------------------------------------------------------------------------------------
# keys and the hash table
# ---------------------------------------------------------------------------------------------------------
@nb.njit(cache=True, inline="always")
def _pack(i, j, k):  # pragma: no cover - numba
    return ((i + _OFF) << (2 * _BITS)) | ((j + _OFF) << _BITS) | (k + _OFF)


@nb.njit(cache=True, inline="always")
def _slot0(key, mask):  # pragma: no cover - numba
    h = np.uint64(key) * np.uint64(0x9E3779B97F4A7C15)
    return np.int64((h ^ (h >> np.uint64(29))) & np.uint64(mask))


@nb.njit(cache=True)
def _find(table_keys, table_vals, key):  # pragma: no cover - numba
    """Dense voxel index of ``key``, or -1."""
    mask = table_keys.shape[0] - 1
    s = _slot0(key, mask)
    while True:
        k = table_keys[s]
        if k == key:
            return table_vals[s]
        if k == EMPTY:
            return -1
        s = (s + 1) & mask


@nb.njit(cache=True)
def _insert_key(table_keys, table_vals, key, val):  # pragma: no cover - numba
    """Put ``key -> val`` if absent; returns the stored value (the old one when present)."""
    mask = table_keys.shape[0] - 1
    s = _slot0(key, mask)
    while True:
        k = table_keys[s]
        if k == key:
            return table_vals[s]
        if k == EMPTY:
            table_keys[s] = key
            table_vals[s] = val
            return val
        s = (s + 1) & mask


def _table_size(n: int) -> int:
    return 1 << max(4, int(math.ceil(math.log2(max(2 * n, 16)))))


@nb.njit(cache=True)
def _rebuild_table(table_keys, table_vals, vkeys, n_vox):  # pragma: no cover - numba
    table_keys[:] = EMPTY
    for v in range(n_vox):
        _insert_key(table_keys, table_vals, vkeys[v], v)


# ---------------------------------------------------------------------------------------------------------
# downsampling
# ---------------------------------------------------------------------------------------------------------
@nb.njit(cache=True)
def voxel_first(points, voxel_size):  # pragma: no cover - numba
    """Indices (ascending) of the first point of each occupied voxel of an origin-anchored grid (rows with
    NaN / inf are skipped)."""
    n = points.shape[0]
    size = 16
    while size < 2 * n:
        size *= 2
    tk = np.full(size, EMPTY, np.int64)
    tv = np.empty(size, np.int64)
    keep = np.empty(n, np.int64)
    m = 0
    inv = 1.0 / voxel_size
    last = EMPTY
    for p in range(n):
        x, y, z = points[p, 0], points[p, 1], points[p, 2]
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            continue
        key = _pack(np.int64(math.floor(x * inv)), np.int64(math.floor(y * inv)), np.int64(math.floor(z * inv)))
        if key == last:  # scan order: neighbours along a ring mostly share a voxel, skip the table
            continue
        last = key
        if _insert_key(tk, tv, key, p) == p:
            keep[m] = p
            m += 1
    return keep[:m]


@nb.njit(cache=True)
def crop_range(points, min_range, max_range):  # pragma: no cover - numba
    """Indices of the finite points whose distance from the origin is within [min_range, max_range]."""
    n = points.shape[0]
    keep = np.empty(n, np.int64)
    m = 0
    lo2, hi2 = min_range * min_range, max_range * max_range
    for p in range(n):
        x, y, z = points[p, 0], points[p, 1], points[p, 2]
        r2 = x * x + y * y + z * z
        if r2 >= lo2 and r2 <= hi2:  # NaN compares false: dropped
            keep[m] = p
            m += 1
    return keep[:m]


@nb.njit(cache=True)
def preprocess_sweep(points, min_range, max_range, map_voxel, source_voxel):  # pragma: no cover - numba
    """One pass over a sweep ((N, >= 3), any float dtype): drop non-finite points and those outside
    [min_range, max_range], keep the first point of each ``map_voxel`` voxel (the map points, float64), and
    of those the first of each ``source_voxel`` voxel (the registration points). Returns (map, source)."""
    n = points.shape[0]
    lo2, hi2 = min_range * min_range, max_range * max_range
    size = 16
    while size < 2 * n:
        size *= 2
    tk = np.full(size, EMPTY, np.int64)
    tv = np.empty(size, np.int64)
    frame = np.empty((n, 3))
    m = 0
    inv = 1.0 / map_voxel
    last = EMPTY
    for p in range(n):
        x, y, z = np.float64(points[p, 0]), np.float64(points[p, 1]), np.float64(points[p, 2])
        r2 = x * x + y * y + z * z
        if not (r2 >= lo2 and r2 <= hi2):  # also drops NaN; inf is beyond any finite max_range
            continue
        key = _pack(np.int64(math.floor(x * inv)), np.int64(math.floor(y * inv)), np.int64(math.floor(z * inv)))
        if key == last:
            continue
        last = key
        if _insert_key(tk, tv, key, p) == p:
            frame[m, 0] = x
            frame[m, 1] = y
            frame[m, 2] = z
            m += 1
    frame = frame[:m]
    idx = voxel_first(frame, source_voxel)
    src = np.empty((idx.shape[0], 3))
    for a in range(idx.shape[0]):
        src[a] = frame[idx[a]]
    return frame, src


# ---------------------------------------------------------------------------------------------------------
# map kernels
# ---------------------------------------------------------------------------------------------------------
@nb.njit(cache=True)
def _add_points(
    table_keys, table_vals, vkeys, pts, cnt, nstate, n_vox, world, voxel_size, min_spacing2
):  # pragma: no cover
    """Insert ``world`` (N, 3) points; returns the new voxel count. The caller guarantees room for N voxels."""
    inv = 1.0 / voxel_size
    cap = pts.shape[1]
    for p in range(world.shape[0]):
        x, y, z = world[p, 0], world[p, 1], world[p, 2]
        key = _pack(np.int64(math.floor(x * inv)), np.int64(math.floor(y * inv)), np.int64(math.floor(z * inv)))
        v = _insert_key(table_keys, table_vals, key, n_vox)
        if v == n_vox:
            vkeys[v] = key
            cnt[v] = 0
            n_vox += 1
        c = cnt[v]
        if c >= cap:
            continue
        ok = True
        for a in range(c):
            dx = pts[v, a, 0] - x
            dy = pts[v, a, 1] - y
            dz = pts[v, a, 2] - z
            if dx * dx + dy * dy + dz * dz < min_spacing2:
                ok = False
                break
        if ok:
            pts[v, c, 0] = x
            pts[v, c, 1] = y
            pts[v, c, 2] = z
            cnt[v] = c + 1
            nstate[v] = 0  # the voxel's plane must be fitted again
    return n_vox


@nb.njit(cache=True)
def _remove_far(vkeys, pts, cnt, nstate, nrm, n_vox, cx, cy, cz, max_dist2):  # pragma: no cover - numba
    """Compact away voxels whose first point is farther than sqrt(max_dist2) from (cx, cy, cz); new count."""
    m = 0
    for v in range(n_vox):
        dx = pts[v, 0, 0] - cx
        dy = pts[v, 0, 1] - cy
        dz = pts[v, 0, 2] - cz
        if cnt[v] > 0 and dx * dx + dy * dy + dz * dz <= max_dist2:
            if m != v:
                vkeys[m] = vkeys[v]
                cnt[m] = cnt[v]
                nstate[m] = nstate[v]
                nrm[m] = nrm[v]
                for a in range(cnt[v]):
                    pts[m, a, 0] = pts[v, a, 0]
                    pts[m, a, 1] = pts[v, a, 1]
                    pts[m, a, 2] = pts[v, a, 2]
            m += 1
    return m


@nb.njit(cache=True, inline="always")
def _nearest(table_keys, table_vals, pts, cnt, inv, voxel_size, x, y, z, best2):  # pragma: no cover - numba
    """Nearest map point to (x, y, z) closer than sqrt(best2): (voxel, slot, squared distance) or (-1, -1, best2)."""
    fx, fy, fz = x * inv, y * inv, z * inv
    i0, j0, k0 = math.floor(fx), math.floor(fy), math.floor(fz)
    # distances to the lower / upper faces of the query's voxel
    lx, ly, lz = (fx - i0) * voxel_size, (fy - j0) * voxel_size, (fz - k0) * voxel_size
    ux, uy, uz = voxel_size - lx, voxel_size - ly, voxel_size - lz
    bi = np.int64(i0)
    bj = np.int64(j0)
    bk = np.int64(k0)
    bv, ba = -1, -1
    for n in range(27):
        # the query's own voxel (n = 0 -> offsets 0, 0, 0) first, then the others
        di = (n // 9 + 1) % 3 - 1
        dj = ((n // 3) % 3 + 1) % 3 - 1
        dk = (n % 3 + 1) % 3 - 1
        g = 0.0
        if di < 0:
            g += lx * lx
        elif di > 0:
            g += ux * ux
        if dj < 0:
            g += ly * ly
        elif dj > 0:
            g += uy * uy
        if dk < 0:
            g += lz * lz
        elif dk > 0:
            g += uz * uz
        if g >= best2:
            continue
        v = _find(table_keys, table_vals, _pack(bi + di, bj + dj, bk + dk))
        if v < 0:
            continue
        for a in range(cnt[v]):
            dx = pts[v, a, 0] - x
            dy = pts[v, a, 1] - y
            dz = pts[v, a, 2] - z
            d2 = dx * dx + dy * dy + dz * dz
            if d2 < best2:
                best2, bv, ba = d2, v, a
    return bv, ba, best2


@nb.njit(cache=True)
def nearest_in_map(table_keys, table_vals, pts, cnt, voxel_size, query, max_dist):  # pragma: no cover - numba
    """For each query row: nearest map point within ``max_dist`` ((N, 3), NaN where none) and its distance
    (inf where none)."""
    n = query.shape[0]
    out = np.full((n, 3), np.nan)
    dist = np.full(n, np.inf)
    inv = 1.0 / voxel_size
    r2 = max_dist * max_dist
    for p in range(n):
        v, a, d2 = _nearest(
            table_keys, table_vals, pts, cnt, inv, voxel_size, query[p, 0], query[p, 1], query[p, 2], r2
        )
        if v >= 0:
            out[p, 0] = pts[v, a, 0]
            out[p, 1] = pts[v, a, 1]
            out[p, 2] = pts[v, a, 2]
            dist[p] = math.sqrt(d2)
    return out, dist


# ---------------------------------------------------------------------------------------------------------
# the map object
# ---------------------------------------------------------------------------------------------------------
class VoxelHashMap:
    """``VoxelHashMap(voxel_size, max_points=20, min_spacing=None)``: points in world coordinates, at most
    ``max_points`` per voxel, at least ``min_spacing`` apart inside a voxel (default ``voxel_size / sqrt
    (max_points)``, so a full voxel is evenly covered)."""

    def __init__(self, voxel_size: float, max_points: int = 20, min_spacing: float | None = None) -> None:
        if not (isinstance(voxel_size, int | float) and math.isfinite(voxel_size) and voxel_size > 0):
            raise ConfigError(f"VoxelHashMap: voxel_size must be a finite number > 0, got {voxel_size!r}")
        if isinstance(max_points, bool) or not isinstance(max_points, int) or max_points < 1:
            raise ConfigError(f"VoxelHashMap: max_points must be an integer >= 1, got {max_points!r}")
        spacing = voxel_size / math.sqrt(max_points) if min_spacing is None else float(min_spacing)
        if not (math.isfinite(spacing) and spacing >= 0):
            raise ConfigError(f"VoxelHashMap: min_spacing must be a finite number >= 0, got {min_spacing!r}")
        self.voxel_size = float(voxel_size)
        self.max_points = int(max_points)
        self.min_spacing = spacing
        self.n_voxels = 0
        self._alloc(1024)

    def _alloc(self, cap: int) -> None:
        self.vkeys = np.empty(cap, np.int64)
        self.pts = np.zeros((cap, self.max_points, 3))
        self.cnt = np.zeros(cap, np.int32)
        self.nstate = np.zeros(cap, np.int8)  # plane of the voxel: 0 not fitted yet, 1 planar (nrm), 2 not planar
        self.nrm = np.zeros((cap, 3))
        self.table_keys = np.full(_table_size(cap), EMPTY, np.int64)
        self.table_vals = np.empty(self.table_keys.shape[0], np.int64)

    def _reserve(self, extra: int) -> None:
        need = self.n_voxels + extra
        if need <= self.vkeys.shape[0]:
            return
        cap = max(need, 2 * self.vkeys.shape[0])
        n = self.n_voxels
        old = (self.vkeys[:n], self.pts[:n], self.cnt[:n], self.nstate[:n], self.nrm[:n])
        self._alloc(cap)
        self.vkeys[:n], self.pts[:n], self.cnt[:n], self.nstate[:n], self.nrm[:n] = old
        _rebuild_table(self.table_keys, self.table_vals, self.vkeys, n)

    def __len__(self) -> int:
        return self.n_voxels

    @property
    def n_points(self) -> int:
        return int(self.cnt[: self.n_voxels].sum())

    def add(self, world: np.ndarray) -> None:
        """Insert (N, 3) world points (finite)."""
        w = np.ascontiguousarray(world, dtype=np.float64)
        if w.ndim != 2 or w.shape[1] != 3:
            raise MatchError(f"VoxelHashMap.add: points must be (N, 3), got shape {w.shape}")
        if not np.isfinite(w).all():
            raise MatchError("VoxelHashMap.add: points must be finite")
        if w.size and np.abs(w).max() / self.voxel_size >= _OFF - 2:
            raise MatchError(f"VoxelHashMap.add: points beyond ±{(_OFF - 2) * self.voxel_size:.0f} m")
        if not w.shape[0]:
            return
        self._reserve(w.shape[0])
        self.n_voxels = _add_points(
            self.table_keys,
            self.table_vals,
            self.vkeys,
            self.pts,
            self.cnt,
            self.nstate,
            self.n_voxels,
            w,
            self.voxel_size,
            self.min_spacing**2,
        )

    def remove_far(self, center, max_distance: float) -> None:
        """Drop voxels whose first point is farther than ``max_distance`` from ``center``."""
        c = np.asarray(center, dtype=np.float64)
        m = _remove_far(
            self.vkeys,
            self.pts,
            self.cnt,
            self.nstate,
            self.nrm,
            self.n_voxels,
            c[0],
            c[1],
            c[2],
            float(max_distance) ** 2,
        )
        if m != self.n_voxels:
            self.n_voxels = m
            _rebuild_table(self.table_keys, self.table_vals, self.vkeys, m)

    def nearest(self, query: np.ndarray, max_distance: float) -> tuple[np.ndarray, np.ndarray]:
        """Nearest map point of each query row within ``max_distance``: ((N, 3) points, NaN where none;
        (N,) distances, inf where none)."""
        q = np.ascontiguousarray(query, dtype=np.float64).reshape(-1, 3)
        return nearest_in_map(
            self.table_keys, self.table_vals, self.pts, self.cnt, self.voxel_size, q, float(max_distance)
        )

    def points(self) -> np.ndarray:
        """All map points (M, 3)."""
        n = self.n_voxels
        mask = np.arange(self.max_points)[None, :] < self.cnt[:n, None]
        return self.pts[:n][mask]

    def kernel_args(self) -> tuple:
        """(table keys, table values, points, counts) for the registration kernel."""
        return self.table_keys, self.table_vals, self.pts, self.cnt

    def plane_args(self) -> tuple:
        """(plane state, normals) per voxel, filled lazily by the point-to-plane kernel."""
        return self.nstate, self.nrm
