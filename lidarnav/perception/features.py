"""Geometric features of a sweep (paper 001, §3.5): per-ring curvature with edge / planar labels (LOAM-style),
the local vertical slope, an elevation-gradient map, and straight lines (walls, object sides) in a 2D scan.

Ring curvature. Points are organised by ring and azimuth (:func:`lidarnav.perception.projection.range_image`)
and each point ``X_i`` is compared with its ``k`` neighbours on either side along the ring, ``S``::

    d_i = | Σ_{j∈S} (X_i - X_j) |
    c_i = d_i / (|S| · ‖X_i‖)        mode "loam": LOAM's smoothness, which scales with the angular step
    c_i = d_i / Σ_{j∈S} ‖X_i - X_j‖  mode "spread" (default): in [0, 1], 0 on a straight run of points,
                                     about cos(φ / 2) at a corner of opening angle φ (0.71 for 90°)

A ring is cut where a cell is empty or the range jumps by more than ``jump_ratio``; a point whose window
crosses a cut gets no curvature, except the near-side point at a jump (the silhouette of an object against a
farther background), which is an edge. Points with ``c > edge_threshold`` are edges, ``c < planar_threshold``
planar; optionally only the ``max_edges`` sharpest and ``max_planar`` smoothest points of each of
``n_sectors`` sectors of a ring are kept (LOAM's per-sector caps), and edges may be thinned to local maxima.

Slope. The angle to the horizontal of the segment from a point to its neighbour on the ring below (above for
the lowest ring) in the same column: ~0 on the floor, ~π/2 on walls — the local gradient of the terrain.

Lines. :func:`extract_lines` splits an ordered 2D scan at gaps and recursively at the point farthest from
the chord (split-and-merge), fits each piece by total least squares and merges collinear pieces, returning
:class:`Line2D` in normal form ``x cos α + y sin α = ρ``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.perception.base import Stage, positive, register_stage
from lidarnav.perception.projection import range_image
from lidarnav.pointcloud import PointCloud
from lidarnav.sensors.lidar import LaserScan

FEATURE_NONE = 0
FEATURE_PLANAR = 1
FEATURE_EDGE = 2
MODES = ("spread", "loam")


def _int(name: str, value, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or int(value) < minimum:
        raise ConfigError(f"features: {name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _opt_int(name: str, value, minimum: int = 0) -> int | None:
    return None if value is None else _int(name, value, minimum)


# ---------------------------------------------------------------------------------------------------------
# ring curvature
# ---------------------------------------------------------------------------------------------------------
@nb.njit(cache=True)
def _curvature_grid(P, valid, k, wrap, jump_ratio, loam, c_out, boundary):
    """c for every cell of an organised (R, A, 3) grid; NaN where undefined; boundary = near side of a jump."""
    R, A = valid.shape
    rng = np.empty(A)
    cut = np.zeros(A, np.bool_)  # cut[a]: the ring is broken between a and a + 1
    for r in range(R):
        for a in range(A):
            c_out[r, a] = np.nan
            boundary[r, a] = False
            if valid[r, a]:
                rng[a] = math.sqrt(P[r, a, 0] ** 2 + P[r, a, 1] ** 2 + P[r, a, 2] ** 2)
        for a in range(A):
            b = a + 1
            if b == A:
                if not wrap:
                    cut[a] = True
                    continue
                b = 0
            if not (valid[r, a] and valid[r, b]):
                cut[a] = True
            else:
                r1 = rng[a]
                r2 = rng[b]
                cut[a] = abs(r1 - r2) > jump_ratio * min(r1, r2)
                if cut[a]:
                    if r1 < r2:
                        boundary[r, a] = True
                    else:
                        boundary[r, b] = True
        for a in range(A):
            if not valid[r, a] or boundary[r, a]:
                continue
            ok = True
            for j in range(-k, k):  # the k cuts on either side of a, from a-k..a-k+1 to a+k-1..a+k
                q = a + j
                if q < 0 or q >= A:
                    if not wrap:
                        ok = False
                        break
                    q %= A
                if cut[q]:
                    ok = False
                    break
            if not ok:
                continue
            sx = sy = sz = 0.0
            spread = 0.0
            for j in range(1, k + 1):
                for q in (a - j, a + j):
                    qq = q % A
                    dx = P[r, a, 0] - P[r, qq, 0]
                    dy = P[r, a, 1] - P[r, qq, 1]
                    dz = P[r, a, 2] - P[r, qq, 2]
                    sx += dx
                    sy += dy
                    sz += dz
                    spread += math.sqrt(dx * dx + dy * dy + dz * dz)
            d = math.sqrt(sx * sx + sy * sy + sz * sz)
            if loam:
                c_out[r, a] = d / (2 * k * rng[a])
            else:
                c_out[r, a] = d / spread if spread > 0 else 0.0


@nb.njit(cache=True)
def _slope_grid(P, valid, out):
    R, A = valid.shape
    for r in range(R):
        for a in range(A):
            out[r, a] = np.nan
            if not valid[r, a]:
                continue
            q = r - 1 if r > 0 else r + 1
            if q >= R or not valid[q, a]:
                continue
            dh = math.sqrt(P[r, a, 0] ** 2 + P[r, a, 1] ** 2) - math.sqrt(P[q, a, 0] ** 2 + P[q, a, 1] ** 2)
            out[r, a] = math.atan2(abs(P[r, a, 2] - P[q, a, 2]), abs(dh))


@dataclass(frozen=True)
class RingFeatures:
    """Per-point results of :func:`ring_features` (length N, in the cloud's order)."""

    curvature: np.ndarray  # float32, NaN where undefined (window crosses a cut, point not in the grid)
    label: np.ndarray  # int8: FEATURE_NONE, FEATURE_PLANAR, FEATURE_EDGE
    slope: np.ndarray  # float32 rad in [0, π/2], NaN where no vertical neighbour
    boundary: np.ndarray  # bool: near-side point at a range jump (an occluding edge)


def _select_capped(score: np.ndarray, member: np.ndarray, sector: np.ndarray, cap: int | None) -> np.ndarray:
    """Members with the highest ``score`` per sector, at most ``cap`` each (None: all members)."""
    if cap is None:
        return member
    idx = np.flatnonzero(member)
    out = np.zeros_like(member)
    if idx.size == 0 or cap == 0:
        return out
    order = np.lexsort((-score[idx], sector[idx]))
    srt = idx[order]
    sec = sector[srt]
    start = np.r_[0, np.flatnonzero(sec[1:] != sec[:-1]) + 1]
    rank = np.arange(srt.size) - np.repeat(start, np.diff(np.r_[start, srt.size]))
    out[srt[rank < cap]] = True
    return out


def ring_features(
    cloud: PointCloud,
    k: int = 5,
    n_rings: int = 16,
    n_azimuth: int = 1800,
    fov: tuple[float, float] | None = None,
    jump_ratio: float = 0.1,
    mode: str = "spread",
    edge_threshold: float = 0.3,
    planar_threshold: float = 0.05,
    n_sectors: int = 6,
    max_edges: int | None = None,
    max_planar: int | None = None,
    edge_nms: bool = False,
    occlusion_edges: bool = True,
) -> RingFeatures:
    """Curvature, edge / planar labels and slope of every point (see the module doc).

    k: neighbours on either side along the ring. n_rings, n_azimuth, fov: the organised grid
    (:func:`~lidarnav.perception.projection.range_image`; VLP-16 defaults). jump_ratio: relative range jump that
    cuts a ring. mode: "spread" (scale-free c in [0, 1]) or "loam". edge_threshold, planar_threshold: on c.
    n_sectors, max_edges, max_planar: per-ring sector caps (None: no cap). edge_nms: keep only edges whose c
    is a local maximum along the ring. occlusion_edges: the near-side point at a range jump is an edge.
    """
    k = _int("k", k)
    if mode not in MODES:
        raise ConfigError(f"features: mode must be one of {MODES}, got {mode!r}")
    jump_ratio = positive("features", "jump_ratio", jump_ratio)
    edge_threshold = positive("features", "edge_threshold", edge_threshold, allow_zero=True)
    planar_threshold = positive("features", "planar_threshold", planar_threshold, allow_zero=True)
    if planar_threshold > edge_threshold:
        raise ConfigError("features: planar_threshold must be <= edge_threshold")
    n_sectors = _int("n_sectors", n_sectors)
    max_edges = _opt_int("max_edges", max_edges)
    max_planar = _opt_int("max_planar", max_planar)
    n = len(cloud)
    if n == 0:
        return RingFeatures(
            np.zeros(0, np.float32), np.zeros(0, np.int8), np.zeros(0, np.float32), np.zeros(0, np.bool_)
        )
    _, idx = range_image(cloud, n_rings, n_azimuth, fov, return_index=True)
    valid = idx >= 0
    P = np.where(valid[..., None], cloud.xyz[np.maximum(idx, 0)].astype(np.float64), 0.0)
    cg = np.empty(valid.shape)
    bg = np.empty(valid.shape, np.bool_)
    _curvature_grid(P, valid, k, True, jump_ratio, mode == "loam", cg, bg)
    sg = np.empty(valid.shape)
    _slope_grid(P, valid, sg)
    if not occlusion_edges:
        bg[:] = False
    # labels on the grid
    fin = np.isfinite(cg)
    edge = (fin & (cg > edge_threshold)) | bg
    score = np.where(bg, np.inf, np.where(fin, cg, -np.inf))
    if edge_nms:
        left = np.roll(score, 1, axis=1)
        right = np.roll(score, -1, axis=1)
        edge &= (score > left) & (score >= right)  # ties (a symmetric corner) go to the later point
    planar = fin & (cg < planar_threshold)
    sector = np.arange(valid.shape[0])[:, None] * n_sectors + (np.arange(valid.shape[1]) * n_sectors) // valid.shape[1]
    sector = np.broadcast_to(sector, valid.shape)
    edge = _select_capped(score.ravel(), edge.ravel(), sector.ravel(), max_edges).reshape(valid.shape)
    planar = _select_capped(-np.nan_to_num(cg, nan=np.inf).ravel(), planar.ravel(), sector.ravel(), max_planar)
    planar = planar.reshape(valid.shape) & ~edge
    # back to points
    curv = np.full(n, np.nan, np.float32)
    label = np.zeros(n, np.int8)
    slope = np.full(n, np.nan, np.float32)
    bound = np.zeros(n, np.bool_)
    ii = idx[valid]
    curv[ii] = cg[valid]
    slope[ii] = sg[valid]
    bound[ii] = bg[valid]
    label[ii] = np.where(edge[valid], FEATURE_EDGE, np.where(planar[valid], FEATURE_PLANAR, FEATURE_NONE))
    return RingFeatures(curv, label, slope, bound)


@register_stage("loam_features")
class LoamFeatures(Stage):
    """Per-point ring curvature, edge / planar labels and slope (see :func:`ring_features`).

    Writes fields ``curvature`` (float32), ``feature`` (int8: 0 none, 1 planar, 2 edge) and ``slope`` (float32
    rad). keep: "all", "features" (edge or planar), "edge" or "planar". The other parameters are those of
    :func:`ring_features`.
    """

    KEEP = ("all", "features", "edge", "planar")

    def __init__(
        self,
        k: int = 5,
        n_rings: int = 16,
        n_azimuth: int = 1800,
        fov: list[float] | None = None,
        jump_ratio: float = 0.1,
        mode: str = "spread",
        edge_threshold: float = 0.3,
        planar_threshold: float = 0.05,
        n_sectors: int = 6,
        max_edges: int | None = None,
        max_planar: int | None = None,
        edge_nms: bool = False,
        occlusion_edges: bool = True,
        keep: str = "all",
    ) -> None:
        super().__init__()
        self.k = _int("k", k)
        self.n_rings = _int("n_rings", n_rings)
        self.n_azimuth = _int("n_azimuth", n_azimuth)
        if fov is not None:
            fov = [float(v) for v in fov]
            if len(fov) != 2 or not fov[1] > fov[0]:
                raise ConfigError(f"loam_features: fov must be [low, high] radians, got {fov!r}")
        self.fov = fov
        self.jump_ratio = positive("loam_features", "jump_ratio", jump_ratio)
        if mode not in MODES:
            raise ConfigError(f"loam_features: mode must be one of {MODES}, got {mode!r}")
        self.mode = mode
        self.edge_threshold = positive("loam_features", "edge_threshold", edge_threshold, allow_zero=True)
        self.planar_threshold = positive("loam_features", "planar_threshold", planar_threshold, allow_zero=True)
        if self.planar_threshold > self.edge_threshold:
            raise ConfigError("loam_features: planar_threshold must be <= edge_threshold")
        self.n_sectors = _int("n_sectors", n_sectors)
        self.max_edges = _opt_int("max_edges", max_edges)
        self.max_planar = _opt_int("max_planar", max_planar)
        self.edge_nms = bool(edge_nms)
        self.occlusion_edges = bool(occlusion_edges)
        if keep not in self.KEEP:
            raise ConfigError(f"loam_features: keep must be one of {self.KEEP}, got {keep!r}")
        self.keep = keep

    def features(self, cloud: PointCloud) -> RingFeatures:
        return ring_features(
            cloud,
            self.k,
            self.n_rings,
            self.n_azimuth,
            None if self.fov is None else tuple(self.fov),
            self.jump_ratio,
            self.mode,
            self.edge_threshold,
            self.planar_threshold,
            self.n_sectors,
            self.max_edges,
            self.max_planar,
            self.edge_nms,
            self.occlusion_edges,
        )

    def _out(self, cloud: PointCloud, f: RingFeatures) -> PointCloud:
        fields = {**cloud.fields, "curvature": f.curvature, "feature": f.label, "slope": f.slope}
        out = PointCloud(cloud.xyz, fields, cloud.frame, cloud.stamp)
        if self.keep == "features":
            return out[f.label != FEATURE_NONE]
        if self.keep == "edge":
            return out[f.label == FEATURE_EDGE]
        if self.keep == "planar":
            return out[f.label == FEATURE_PLANAR]
        return out

    def __call__(self, cloud: PointCloud) -> PointCloud:
        if len(cloud) == 0:
            self.last_info = {"edge": 0, "planar": 0}
            return self._out(cloud, self.features(cloud))
        return super().__call__(cloud)

    def apply(self, cloud: PointCloud) -> PointCloud:
        f = self.features(cloud)
        self.last_info = {
            "edge": int(np.count_nonzero(f.label == FEATURE_EDGE)),
            "planar": int(np.count_nonzero(f.label == FEATURE_PLANAR)),
        }
        return self._out(cloud, f)


# ---------------------------------------------------------------------------------------------------------
# elevation gradient
# ---------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ElevationMap:
    """Per-cell height statistics of a cloud on a regular xy grid (row = y index, column = x index)."""

    z_max: np.ndarray  # (ny, nx) highest point, NaN: empty cell
    z_min: np.ndarray  # (ny, nx) lowest point
    gradient: np.ndarray  # (ny, nx) |∇ z_max| (rise / run) from central differences, NaN next to empty cells
    origin: tuple[float, float]  # x, y of the lower-left corner
    resolution: float

    @property
    def step(self) -> np.ndarray:
        """Height spread inside each cell (z_max - z_min): large on vertical structure."""
        return self.z_max - self.z_min


def elevation_map(points, resolution: float = 0.2, bounds: tuple[float, float, float, float] | None = None):
    """Grid the (N, 3) points (or a cloud) at ``resolution`` over ``bounds`` = (x_min, y_min, x_max, y_max)
    (None: the points' extent) and compute the max / min height and the gradient of the max-height surface."""
    xyz = points.xyz if isinstance(points, PointCloud) else np.asarray(points, dtype=np.float64)
    resolution = positive("elevation_map", "resolution", resolution)
    ok = np.isfinite(xyz).all(axis=1)
    p = xyz[ok].astype(np.float64)
    if bounds is None:
        if p.shape[0] == 0:
            bounds = (0.0, 0.0, resolution, resolution)
        else:
            bounds = (p[:, 0].min(), p[:, 1].min(), p[:, 0].max() + 1e-9, p[:, 1].max() + 1e-9)
    x0, y0, x1, y1 = (float(v) for v in bounds)
    if not (x1 > x0 and y1 > y0):
        raise ConfigError(f"elevation_map: bounds must have max > min, got {bounds!r}")
    nx = max(1, math.ceil((x1 - x0) / resolution))
    ny = max(1, math.ceil((y1 - y0) / resolution))
    ix = np.floor((p[:, 0] - x0) / resolution).astype(np.int64)
    iy = np.floor((p[:, 1] - y0) / resolution).astype(np.int64)
    inside = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
    flat = iy[inside] * nx + ix[inside]
    zmax = np.full(nx * ny, -np.inf)
    zmin = np.full(nx * ny, np.inf)
    np.maximum.at(zmax, flat, p[inside, 2])
    np.minimum.at(zmin, flat, p[inside, 2])
    zmax = zmax.reshape(ny, nx)
    zmin = zmin.reshape(ny, nx)
    empty = ~np.isfinite(zmax)
    zmax[empty] = np.nan
    zmin[empty] = np.nan
    if nx >= 3 and ny >= 3:
        gy, gx = np.gradient(zmax, resolution)
        grad = np.hypot(gx, gy)
    else:
        grad = np.full((ny, nx), np.nan)
    return ElevationMap(zmax, zmin, grad, (x0, y0), resolution)


# ---------------------------------------------------------------------------------------------------------
# 2D lines
# ---------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Line2D:
    """A fitted segment: normal form ``x cos α + y sin α = ρ`` (ρ >= 0), end points, support and RMS error."""

    alpha: float
    rho: float
    p0: tuple[float, float]
    p1: tuple[float, float]
    n_points: int
    rms: float

    @property
    def normal(self) -> np.ndarray:
        return np.array([math.cos(self.alpha), math.sin(self.alpha)])

    @property
    def length(self) -> float:
        return math.hypot(self.p1[0] - self.p0[0], self.p1[1] - self.p0[1])

    def distance(self, points) -> np.ndarray:
        """Signed distances of (M, 2) points to the infinite line."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        return p @ self.normal - self.rho


def fit_line(points) -> Line2D:
    """Total-least-squares line through (M >= 2, 2) points; the end points are the extreme projections."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if p.shape[0] < 2:
        raise ValueError("fit_line needs at least two points")
    c = p.mean(axis=0)
    q = p - c
    w, v = np.linalg.eigh(q.T @ q)
    nrm = v[:, 0]
    rho = float(nrm @ c)
    if rho < 0:
        nrm, rho = -nrm, -rho
    direction = np.array([-nrm[1], nrm[0]])
    t = q @ direction
    a, b = c + t.min() * direction, c + t.max() * direction
    res = q @ nrm
    return Line2D(
        float(math.atan2(nrm[1], nrm[0])),
        rho,
        (float(a[0]), float(a[1])),
        (float(b[0]), float(b[1])),
        int(p.shape[0]),
        float(math.sqrt(np.mean(res**2))),
    )


def _split(p: np.ndarray, i0: int, i1: int, thr: float, out: list[tuple[int, int]]) -> None:
    stack = [(i0, i1)]
    while stack:
        a, b = stack.pop()
        if b - a < 2:
            out.append((a, b))
            continue
        d = p[b] - p[a]
        nd = math.hypot(d[0], d[1])
        q = p[a + 1 : b] - p[a]
        if nd < 1e-12:
            dist = np.hypot(q[:, 0], q[:, 1])
        else:
            dist = np.abs(q[:, 0] * d[1] - q[:, 1] * d[0]) / nd
        j = int(np.argmax(dist))
        if dist[j] > thr:
            m = a + 1 + j
            stack.append((m, b))
            stack.append((a, m))
        else:
            out.append((a, b))


def _same_line(l1: Line2D, l2: Line2D, max_angle: float, max_dist: float) -> bool:
    dot = float(l1.normal @ l2.normal)
    if dot >= math.cos(max_angle):
        return abs(l1.rho - l2.rho) <= max_dist
    if dot <= -math.cos(max_angle):
        return abs(l1.rho + l2.rho) <= max_dist
    return False


def extract_lines(
    points,
    split_threshold: float = 0.03,
    min_points: int = 6,
    min_length: float = 0.2,
    max_gap: float = 0.3,
    merge_angle: float = math.radians(2.0),
    merge_distance: float = 0.05,
    closed: bool = False,
) -> list[Line2D]:
    """Lines in an ordered 2D scan (M, 2) by split-and-merge, longest support first.

    split_threshold: a piece is split at its point farthest from the chord when that is farther than this (m).
    min_points, min_length: smaller pieces are dropped. max_gap: consecutive points farther apart start a new
    run. merge_angle (rad), merge_distance (m): lines this close in normal direction and offset are merged
    (across gaps too: a wall seen on both sides of an obstacle is one line) and refitted, as long as the merged
    fit's RMS stays within split_threshold. closed: the scan is a full circle (its last point neighbours the first).
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    p = p[np.isfinite(p).all(axis=1)]
    split_threshold = positive("extract_lines", "split_threshold", split_threshold)
    min_points = _int("min_points", min_points, 2)
    min_length = positive("extract_lines", "min_length", min_length, allow_zero=True)
    max_gap = positive("extract_lines", "max_gap", max_gap)
    merge_angle = positive("extract_lines", "merge_angle", merge_angle, allow_zero=True)
    merge_distance = positive("extract_lines", "merge_distance", merge_distance, allow_zero=True)
    if p.shape[0] < min_points:
        return []
    step = np.hypot(*np.diff(p, axis=0).T)
    breaks = np.flatnonzero(step > max_gap)
    starts = np.r_[0, breaks + 1]
    ends = np.r_[breaks, p.shape[0] - 1]
    runs = list(zip(starts.tolist(), ends.tolist(), strict=True))
    if closed and len(runs) > 1 and math.hypot(*(p[0] - p[-1])) <= max_gap:
        # the last run continues into the first: rotate the points so that it does not wrap
        shift = runs[-1][0]
        p = np.roll(p, -shift, axis=0)
        return extract_lines(p, split_threshold, min_points, min_length, max_gap, merge_angle, merge_distance)
    pieces: list[tuple[int, int]] = []
    for a, b in runs:
        _split(p, a, b, split_threshold, pieces)
    groups: list[np.ndarray] = []
    lines: list[Line2D] = []
    for a, b in pieces:
        if b - a + 1 < min_points:
            continue
        seg = p[a : b + 1]
        ln = fit_line(seg)
        if ln.length < min_length:
            continue
        groups.append(seg)
        lines.append(ln)
    merged = True
    while merged:
        merged = False
        for i in range(len(lines)):
            for j in range(i + 1, len(lines)):
                if _same_line(lines[i], lines[j], merge_angle, merge_distance):
                    both = np.vstack([groups[i], groups[j]])
                    ln = fit_line(both)
                    if ln.rms > split_threshold:
                        continue
                    groups[i], lines[i] = both, ln
                    del groups[j], lines[j]
                    merged = True
                    break
            if merged:
                break
    lines.sort(key=lambda ln: -ln.n_points)
    return lines


def lines_from_scan(scan: LaserScan, **kw) -> list[Line2D]:
    """:func:`extract_lines` on a :class:`LaserScan`'s finite returns (a full-circle scan is closed)."""
    ang = np.asarray(scan.angles, dtype=np.float64)
    closed = ang.size > 1 and (ang[-1] - ang[0]) + (ang[1] - ang[0]) >= 2 * math.pi - 1e-6
    kw.setdefault("closed", bool(closed))
    return extract_lines(scan.points(), **kw)
