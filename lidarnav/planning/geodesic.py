"""Geodesic (shortest in-free-space) distances on an occupancy grid from one cell to every cell.

Dijkstra over the 8-connected free cells (step ``res`` or ``res·√2``; a diagonal step needs both cells it cuts
past free, so paths do not squeeze between two diagonal obstacles). Used to keep start / goal pairs of mapless
navigation to routes not much longer than the straight line (``max_detour``).
"""

from __future__ import annotations

import heapq
import math

import numba as nb
import numpy as np

from lidarnav.errors import ConfigError

__all__ = ["geodesic_distances"]


@nb.njit(cache=True)
def _dijkstra(free, si, sj, res):  # pragma: no cover - numba
    ny, nx = free.shape
    dist = np.full((ny, nx), np.inf)
    dist[si, sj] = 0.0
    heap = [(0.0, si, sj)]
    diag = res * math.sqrt(2.0)
    while len(heap) > 0:
        d, i, j = heapq.heappop(heap)
        if d > dist[i, j]:
            continue
        for di in range(-1, 2):
            for dj in range(-1, 2):
                if di == 0 and dj == 0:
                    continue
                a = i + di
                b = j + dj
                if a < 0 or b < 0 or a >= ny or b >= nx or not free[a, b]:
                    continue
                if di != 0 and dj != 0:
                    if not (free[i, b] and free[a, j]):
                        continue
                    nd = d + diag
                else:
                    nd = d + res
                if nd < dist[a, b]:
                    dist[a, b] = nd
                    heapq.heappush(heap, (nd, a, b))
    return dist


def geodesic_distances(free: np.ndarray, start: tuple[int, int], res: float) -> np.ndarray:
    """Distance (m) from cell ``start`` = (row, col) to every cell through ``free`` cells; ``inf`` where none.

    ``free``: 2D boolean grid (True = traversable); ``start`` must be a free cell.
    """
    f = np.ascontiguousarray(free, dtype=np.bool_)
    if f.ndim != 2:
        raise ConfigError(f"geodesic_distances: free must be a 2D grid, got shape {f.shape}")
    if not (res > 0 and math.isfinite(res)):
        raise ConfigError(f"geodesic_distances: res must be a positive number, got {res}")
    i, j = int(start[0]), int(start[1])
    if not (0 <= i < f.shape[0] and 0 <= j < f.shape[1]):
        raise ConfigError(f"geodesic_distances: start cell {start} outside the {f.shape} grid")
    if not f[i, j]:
        raise ConfigError(f"geodesic_distances: start cell {start} is not free")
    return _dijkstra(f, i, j, float(res))
