"""Occupancy grids: rasterising a Scene at any resolution and height band, inflation, connectivity.

Convention: ``data[iy, ix]``, row 0 at the *bottom* (smallest y), as in a ROS ``nav_msgs/OccupancyGrid``;
``origin`` is the world position of the outer corner of cell (0, 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy import ndimage

from lidarnav.errors import ConfigError
from lidarnav.world.edt import distance_to


@dataclass
class OccupancyGrid:
    data: np.ndarray  # (H, W) bool, True = occupied
    resolution: float
    origin: tuple[float, float]

    @property
    def shape(self) -> tuple[int, int]:
        return self.data.shape

    @property
    def width(self) -> int:
        return self.data.shape[1]

    @property
    def height(self) -> int:
        return self.data.shape[0]

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max), for matplotlib's imshow(origin='lower')."""
        x0, y0 = self.origin
        return (x0, x0 + self.width * self.resolution, y0, y0 + self.height * self.resolution)

    def world_to_cell(self, x, y):
        ix = np.floor((np.asarray(x) - self.origin[0]) / self.resolution).astype(int)
        iy = np.floor((np.asarray(y) - self.origin[1]) / self.resolution).astype(int)
        return ix, iy

    def cell_to_world(self, ix, iy):
        return (
            self.origin[0] + (np.asarray(ix) + 0.5) * self.resolution,
            self.origin[1] + (np.asarray(iy) + 0.5) * self.resolution,
        )

    def in_bounds(self, ix, iy):
        return (ix >= 0) & (iy >= 0) & (ix < self.width) & (iy < self.height)

    def occupied_at(self, x, y) -> np.ndarray:
        """Occupancy at world points; outside the grid counts as occupied."""
        ix, iy = self.world_to_cell(x, y)
        ok = self.in_bounds(ix, iy)
        out = np.ones(np.shape(ix), dtype=bool)
        out[ok] = self.data[iy[ok], ix[ok]]
        return out

    def inflate(self, radius: float) -> OccupancyGrid:
        """Occupied cells grown by ``radius`` metres (Euclidean, cell centres)."""
        if radius <= 0:
            return OccupancyGrid(self.data.copy(), self.resolution, self.origin)
        if not self.data.any():
            return OccupancyGrid(self.data.copy(), self.resolution, self.origin)
        dist = distance_to(self.data, self.resolution)
        return OccupancyGrid(dist <= radius, self.resolution, self.origin)

    def distance_field(self) -> np.ndarray:
        """Distance (m) from each free cell centre to the nearest occupied cell centre."""
        if not self.data.any():
            return np.full(self.data.shape, np.inf)
        return distance_to(self.data, self.resolution)

    def components(self) -> np.ndarray:
        """Labels of 8-connected free components (0 = occupied)."""
        labels, _ = ndimage.label(~self.data, structure=np.ones((3, 3), dtype=int))
        return labels

    def connected(self, a: tuple[float, float], b: tuple[float, float]) -> bool:
        labels = self.components()
        ia, ja = self.world_to_cell(*a)
        ib, jb = self.world_to_cell(*b)
        if not (self.in_bounds(ia, ja) and self.in_bounds(ib, jb)):
            return False
        la, lb = labels[ja, ia], labels[jb, ib]
        return bool(la != 0 and la == lb)


def rasterize(
    scene,
    resolution: float = 0.05,
    z_band: tuple[float, float] = (0.0, 2.0),
    mode: Literal["center", "touch"] = "center",
    bounds=None,
) -> OccupancyGrid:
    """Rasterise the solids of ``scene`` that occupy some height in ``z_band``.

    mode="center": a cell is occupied when its centre lies in a footprint (exact round trip for
    cell-aligned maps). mode="touch": when the footprint overlaps the cell square at all
    (conservative, what a planner wants).
    """
    if not (resolution > 0 and math.isfinite(resolution)):
        raise ConfigError(f"resolution must be > 0, got {resolution}")
    if mode not in ("center", "touch"):
        raise ConfigError(f"mode must be 'center' or 'touch', got {mode!r}")
    x0, y0, x1, y1 = scene.bounds if bounds is None else bounds
    w = max(1, int(math.ceil((x1 - x0) / resolution - 1e-9)))
    h = max(1, int(math.ceil((y1 - y0) / resolution - 1e-9)))
    data = np.zeros((h, w), dtype=bool)
    half = 0.5 * resolution
    for s in scene.solids:
        if not s.overlaps_band(*z_band):
            continue
        rect = _axis_rect(s.vertices) if s.kind == "polygon" else None
        if rect is not None:
            _fill_axis_rect(data, rect, resolution, (x0, y0), mode)
            continue
        ax0, ay0, ax1, ay1 = s.aabb()
        pad = resolution if mode == "touch" else 0.0
        i0 = max(0, int(math.floor((ax0 - pad - x0) / resolution)))
        i1 = min(w, int(math.ceil((ax1 + pad - x0) / resolution)) + 1)
        j0 = max(0, int(math.floor((ay0 - pad - y0) / resolution)))
        j1 = min(h, int(math.ceil((ay1 + pad - y0) / resolution)) + 1)
        if i0 >= i1 or j0 >= j1:
            continue
        cx = x0 + (np.arange(i0, i1) + 0.5) * resolution
        cy = y0 + (np.arange(j0, j1) + 0.5) * resolution
        X, Y = np.meshgrid(cx, cy)
        if mode == "center":
            m = s.contains_xy(X, Y)
        elif s.kind == "circle":
            dx = np.maximum(np.abs(X - s.center[0]) - half, 0.0)
            dy = np.maximum(np.abs(Y - s.center[1]) - half, 0.0)
            m = dx * dx + dy * dy <= s.radius**2
        else:  # separating-axis test, convex polygon vs cell square
            n, d = s.halfplanes()
            m = (X + half >= ax0) & (X - half <= ax1) & (Y + half >= ay0) & (Y - half <= ay1)
            for k in range(n.shape[0]):
                m &= n[k, 0] * X + n[k, 1] * Y - half * (abs(n[k, 0]) + abs(n[k, 1])) <= d[k] + 1e-12
        data[j0:j1, i0:i1] |= m
    return OccupancyGrid(data, float(resolution), (float(x0), float(y0)))


def _axis_rect(vertices: np.ndarray) -> tuple[float, float, float, float] | None:
    """(x_min, y_min, x_max, y_max) when a convex polygon is an axis-aligned rectangle, else None."""
    if vertices.shape != (4, 2):
        return None
    pts = vertices.tolist()
    xs = {p[0] for p in pts}
    ys = {p[1] for p in pts}
    if len(xs) != 2 or len(ys) != 2 or len({(p[0], p[1]) for p in pts}) != 4:
        return None
    return (min(xs), min(ys), max(xs), max(ys))


def _cell_span(lo: float, hi: float, origin: float, res: float, n: int, mode: str) -> tuple[int, int]:
    """Half-open range of cells along one axis that an interval [lo, hi] covers.

    Evaluates, cell by cell near the ends, the very float expressions of the general polygon path
    (centre in the half-planes with their 1e-12 slack, or the cell-square overlap for "touch"),
    so both paths give identical grids; the conditions are monotone, so the set is one run.
    """
    half = 0.5 * res
    if mode == "center":
        lo_d, hi_d = -lo + 1e-12, hi + 1e-12

        def inside(i: int) -> bool:
            c = origin + (i + 0.5) * res
            return -c <= lo_d and c <= hi_d
    else:

        def inside(i: int) -> bool:
            c = origin + (i + 0.5) * res
            return c + half >= lo and c - half <= hi

    pad = res if mode == "touch" else 0.0
    a = max(0, int(math.floor((lo - pad - origin) / res)))
    b = min(n, int(math.ceil((hi + pad - origin) / res)) + 1)
    while a < b and not inside(a):
        a += 1
    while b > a and not inside(b - 1):
        b -= 1
    return a, b


def _fill_axis_rect(
    data: np.ndarray, rect: tuple[float, float, float, float], res: float, origin: tuple[float, float], mode: str
) -> None:
    """Mark the cells of an axis-aligned rectangle: the fast path of :func:`rasterize`."""
    i0, i1 = _cell_span(rect[0], rect[2], origin[0], res, data.shape[1], mode)
    j0, j1 = _cell_span(rect[1], rect[3], origin[1], res, data.shape[0], mode)
    if i0 < i1 and j0 < j1:
        data[j0:j1, i0:i1] = True


def grid_to_rectangles(occ: np.ndarray) -> list[tuple[int, int, int, int]]:
    """Cover the True cells of ``occ`` (H, W) exactly with disjoint axis-aligned rectangles.

    Greedy: horizontal runs per row, merged downwards with identical runs of the next rows.
    Returns (ix0, iy0, ix1, iy1) half-open cell ranges.
    """
    occ = np.asarray(occ, dtype=bool)
    h, w = occ.shape
    open_runs: dict[tuple[int, int], int] = {}  # (ix0, ix1) -> iy0
    rects: list[tuple[int, int, int, int]] = []
    for iy in range(h + 1):
        runs: set[tuple[int, int]] = set()
        if iy < h:
            row = occ[iy]
            if row.any():
                padded = np.concatenate([[False], row, [False]])
                diff = np.flatnonzero(padded[1:] != padded[:-1])
                runs = {(int(a), int(b)) for a, b in zip(diff[::2], diff[1::2], strict=True)}
        for run in list(open_runs):
            if run not in runs:
                rects.append((run[0], open_runs.pop(run), run[1], iy))
        for run in runs:
            open_runs.setdefault(run, iy)
    rects.sort(key=lambda r: (r[1], r[0]))
    return rects
