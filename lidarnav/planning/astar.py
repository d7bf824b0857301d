"""Grid search: A* / Dijkstra and the improved bidirectional A* of paper 004 (§4.2), as numba kernels.

Grids
    Any of: a (H, W) bool array (True = blocked; resolution 1, origin (0, 0)), an
    :class:`~lidarnav.world.grid.OccupancyGrid`, or a :class:`~lidarnav.planning.costmap.Costmap`
    (traversable where the traversal cost is < 253). Cells are ``(ix, iy)`` = (column, row) and index
    ``data[iy, ix]``; for a MovingAI array from ``load_movingai_grid`` that is exactly the file's (x, y).

Moves
    4- or 8-connected; a diagonal move is allowed only when both orthogonal neighbours it passes are free
    (no corner cutting). Step costs are 1 and sqrt(2) cells, times ``1 + cost_weight * cost / 252`` of the
    entered cell when ``cost_aware`` (Costmap only); the octile heuristic stays admissible.

Kernels
    The open list is a 4-ary heap kept in numpy arrays (key f, node), grown by doubling; outdated entries
    are skipped lazily when popped. Standard A* uses a closed set; the improved A* has none.

Results
    :class:`GridPlanResult` (a :class:`~lidarnav.planning.base.PlanResult`): ``cells`` (K, 2) int cells,
    ``path`` (K, 2) world points (cell centres), ``length`` = geometric path length in metres
    (cells x resolution), ``cost`` = the search's path cost in cell units, ``expansions``, ``time_ms``.
    Bad input cells (outside, occupied) and disconnected pairs give ``success=False`` with a reason.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass

import numba as nb
import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.planning.base import PlanResult
from lidarnav.planning.costmap import INSCRIBED_INFLATED_OBSTACLE, MAX_NON_OBSTACLE, Costmap
from lidarnav.world.grid import OccupancyGrid

__all__ = [
    "GridPlanResult",
    "GridPlanner",
    "HEURISTICS",
    "astar",
    "clear_workspace",
    "dijkstra",
    "geodesic_distances",
    "improved_astar",
    "improved_astar_weight",
    "line_of_sight",
    "path_length",
    "resample_path",
    "shortcut_path",
]

SQRT2 = math.sqrt(2.0)
HEURISTICS = {"zero": 0, "dijkstra": 0, "octile": 1, "euclidean": 2, "manhattan": 3, "chebyshev": 4}
DEFAULT_COST_WEIGHT = 2.0  # like the cost_penalty of Nav2 Smac planners


@dataclass
class GridPlanResult(PlanResult):
    """A :class:`PlanResult` with the cell path and the search cost."""

    cells: np.ndarray | None = None  # (K, 2) int (ix, iy)
    cost: float = math.inf  # path cost in cell units (= length / resolution unless cost-aware)


# ---------------------------------------------------------------------------------------------------------
# numba kernels
# ---------------------------------------------------------------------------------------------------------
#
# The open list is a 4-ary min-heap in two parallel arrays: ``hk`` (float64 keys f) and ``hn`` (int32 node
# indices into the padded, flattened grid). Entries are never removed from the middle; outdated ones are
# skipped when popped. The search loops return to their caller when the heap may overflow (status
# _GROW); the caller doubles the arrays and calls again, so no array is reassigned inside a hot loop
# (numba then keeps the loop tight).

_RUNNING = 0
_DONE = 1
_GROW = 2
_EMPTY = 3


@nb.njit(cache=True)
def _heap_push(hk, hn, size, key, node):
    """Insert (key, node) into the 4-ary heap of ``size`` entries (capacity ensured by the caller)."""
    i = size
    while i > 0:
        p = (i - 1) >> 2
        pk = hk[p]
        if pk <= key:
            break
        hk[i] = pk
        hn[i] = hn[p]
        i = p
    hk[i] = key
    hn[i] = node
    return size + 1


@nb.njit(cache=True)
def _heap_pop(hk, hn, size):
    """Remove the top entry (read ``hk[0]``, ``hn[0]`` before calling); returns the new size."""
    size -= 1
    if size <= 0:
        return 0
    key = hk[size]
    node = hn[size]
    i = 0
    while True:
        c = 4 * i + 1
        if c >= size:
            break
        m = c
        mk = hk[c]
        e = min(c + 4, size)
        for j in range(c + 1, e):
            if hk[j] < mk:
                mk = hk[j]
                m = j
        if key <= mk:
            break
        hk[i] = mk
        hn[i] = hn[m]
        i = m
    hk[i] = key
    hn[i] = node
    return size


@nb.njit(cache=True)
def _grow(hk, hn):
    """The heap arrays at twice the capacity (element loops: slice assignment is slow to compile)."""
    n = hk.size
    k = np.empty(2 * n, dtype=np.float64)
    m = np.empty(2 * n, dtype=np.int32)
    for i in range(n):
        k[i] = hk[i]
        m[i] = hn[i]
    return k, m


@nb.njit(cache=True)
def _heuristic(kind, dx, dy):
    if dx < 0:
        dx = -dx
    if dy < 0:
        dy = -dy
    if kind == 1:
        if dx > dy:
            return dx + (SQRT2 - 1.0) * dy
        return dy + (SQRT2 - 1.0) * dx
    if kind == 2:
        return math.sqrt(float(dx * dx + dy * dy))
    if kind == 3:
        return float(dx + dy)
    if kind == 4:
        return float(max(dx, dy))
    return 0.0


@nb.njit(cache=True)
def _trace(parent, start, node, wp):
    """Cells (K, 2) from ``start`` to ``node`` following ``parent`` (padded flat indices)."""
    n = 1
    v = node
    while v != start:
        v = parent[v]
        n += 1
    out = np.empty((n, 2), dtype=np.int64)
    v = node
    for k in range(n - 1, -1, -1):
        y = v // wp
        out[k, 0] = v - y * wp - 1
        out[k, 1] = y - 1
        if k > 0:
            v = parent[v]
    return out


@nb.njit(cache=True)
def _astar_loop(
    passable, extra, use_cost, wp, goal, conn8, hkind, weight, g, parent, touched, nt, hk, hn, size, expansions
):
    """The A* main loop. ``g`` holds the best cost so far; a closed node holds ``-1 - g`` (negative), so
    ``ng < g[v]`` is false for it and its outdated heap entries are recognised when popped. Every node
    whose g leaves +inf is appended to ``touched`` (for the workspace reset).
    Returns (status, size, expansions, nt)."""
    gy = goal // wp
    gx = goal - gy * wp
    nmoves = 8 if conn8 else 4
    limit = hk.size - 8
    while size > 0:
        if size > limit:
            return _GROW, size, expansions, nt
        u = np.int64(hn[0])
        size = _heap_pop(hk, hn, size)
        gu = g[u]
        if gu < 0.0:
            continue
        g[u] = -1.0 - gu
        expansions += 1
        if u == goal:
            return _DONE, size, expansions, nt
        uy = u // wp
        ux = u - uy * wp
        pe = passable[u + 1]
        pw = passable[u - 1]
        pn = passable[u + wp]
        ps = passable[u - wp]
        for k in range(nmoves):
            # orthogonal moves need their cell free, diagonal ones also both orthogonal cells they pass
            if k == 0:
                if pe == 0:
                    continue
                dx, dy, step = 1, 0, 1.0
            elif k == 1:
                if pw == 0:
                    continue
                dx, dy, step = -1, 0, 1.0
            elif k == 2:
                if pn == 0:
                    continue
                dx, dy, step = 0, 1, 1.0
            elif k == 3:
                if ps == 0:
                    continue
                dx, dy, step = 0, -1, 1.0
            elif k == 4:
                if pe == 0 or pn == 0:
                    continue
                dx, dy, step = 1, 1, SQRT2
            elif k == 5:
                if pw == 0 or pn == 0:
                    continue
                dx, dy, step = -1, 1, SQRT2
            elif k == 6:
                if pe == 0 or ps == 0:
                    continue
                dx, dy, step = 1, -1, SQRT2
            else:
                if pw == 0 or ps == 0:
                    continue
                dx, dy, step = -1, -1, SQRT2
            v = u + dx + dy * wp
            if k >= 4 and passable[v] == 0:
                continue
            if use_cost:
                step *= 1.0 + extra[v]
            ng = gu + step
            gv = g[v]
            if ng < gv:
                if gv == np.inf:
                    touched[nt] = v
                    nt += 1
                g[v] = ng
                parent[v] = u
                f = ng + weight * _heuristic(hkind, ux + dx - gx, uy + dy - gy)
                size = _heap_push(hk, hn, size, f, v)
    return _EMPTY, size, expansions, nt


@nb.njit(cache=True)
def _astar_kernel(passable, extra, use_cost, wp, start, goal, conn8, hkind, weight, g, parent, touched, hk, hn):
    """A* with a closed set on the padded flat grid ``passable`` (uint8, border = 0).

    ``g`` (all +inf), ``parent``, ``touched`` (at least ``passable.size`` long) and the heap arrays are a
    reusable workspace; ``g`` is all +inf again on return. Returns (cells (K, 2), cost, expansions, hk, hn)
    with K = 0 when the goal is unreachable (hk, hn: the heap arrays, grown or not)."""
    g[start] = 0.0
    parent[start] = start
    touched[0] = start
    nt = 1
    sy = start // wp
    gy = goal // wp
    h0 = _heuristic(hkind, (start - sy * wp) - (goal - gy * wp), sy - gy)
    size = _heap_push(hk, hn, 0, weight * h0, start)
    expansions = 0
    status = _RUNNING
    while True:
        status, size, expansions, nt = _astar_loop(
            passable, extra, use_cost, wp, goal, conn8, hkind, weight, g, parent, touched, nt, hk, hn, size,
            expansions,
        )  # fmt: skip
        if status != _GROW:
            break
        hk, hn = _grow(hk, hn)
    cost = -1.0 - g[goal]
    for i in range(nt):
        g[touched[i]] = np.inf
    if status != _DONE:
        return np.empty((0, 2), dtype=np.int64), np.inf, expansions, hk, hn
    return _trace(parent, start, goal, wp), cost, expansions, hk, hn


@nb.njit(cache=True)
def _distance_kernel(passable, wp, start, g, parent, touched, hk, hn):
    """Dijkstra from ``start`` over the whole padded flat grid (``_astar_loop`` with no goal and no heuristic,
    8-connected, no corner cutting): the path length in cells to every cell, +inf where unreachable."""
    g[start] = 0.0
    parent[start] = start
    touched[0] = start
    nt = 1
    size = _heap_push(hk, hn, 0, 0.0, start)
    expansions = 0
    extra = np.zeros(1)
    while True:
        status, size, expansions, nt = _astar_loop(
            passable, extra, False, wp, -1, True, 0, 0.0, g, parent, touched, nt, hk, hn, size, expansions
        )
        if status != _GROW:
            break
        hk, hn = _grow(hk, hn)
    out = np.full(passable.size, np.inf)
    for i in range(nt):
        v = touched[i]
        out[v] = -1.0 - g[v]  # every reached node is closed when the heap runs empty
        g[v] = np.inf
    return out, hk, hn


def geodesic_distances(free: np.ndarray, start: tuple[int, int], res: float) -> np.ndarray:
    """Shortest in-free-space distance (m) from cell ``start`` = (row, col) to every cell of the 2D bool grid
    ``free`` (True = traversable), 8-connected without corner cutting, steps ``res`` and ``res·√2``; +inf where
    unreachable. Used to keep mapless-navigation legs to routes not much longer than the straight line."""
    f = np.asarray(free, dtype=bool)
    if f.ndim != 2 or f.size == 0:
        raise ConfigError(f"geodesic_distances: free must be a non-empty 2D grid, got shape {f.shape}")
    if not (math.isfinite(res) and res > 0):
        raise ConfigError(f"geodesic_distances: res must be a positive number, got {res}")
    i, j = int(start[0]), int(start[1])
    if not (0 <= i < f.shape[0] and 0 <= j < f.shape[1]):
        raise ConfigError(f"geodesic_distances: start cell {start} outside the {f.shape} grid")
    if not f[i, j]:
        raise ConfigError(f"geodesic_distances: start cell {start} is not free")
    prep = _prepare(~f)
    ws = _workspace("dijkstra", prep.padded.size)
    try:
        out, ws.hk, ws.hn = _distance_kernel(
            prep.padded, prep.wp, prep.index((j, i)), ws.g, ws.parent, ws.touched, ws.hk, ws.hn
        )
    finally:
        ws.busy = False
    return out.reshape(f.shape[0] + 2, f.shape[1] + 2)[1:-1, 1:-1] * float(res)


@nb.njit(cache=True)
def _bidir_expand(
    passable, extra, use_cost, wp, conn8, tw, forward, g, other_g, parent, key, touched, nt, hk, hn, size, tx, ty
):
    """One expansion of one side of the improved A*: pop this side's best current entry, relax its
    neighbours with f = g + tw * Manhattan(v, (tx, ty)) (the other side's current node).

    ``key[v]`` is the key of v's latest heap entry (-1 once that entry was expanded), so older entries are
    skipped. There is no closed set: an improved g always re-opens v.
    Returns (status, size, u, meet, nt): status _GROW (heap may overflow, nothing done), _EMPTY, or
    _RUNNING; ``u`` the expanded node, ``meet`` a node both sides have reached (-1 when none yet)."""
    if size > hk.size - 8:
        return _GROW, size, -1, -1, nt
    u = -1
    while size > 0:
        c = np.int64(hn[0])
        kc = hk[0]
        size = _heap_pop(hk, hn, size)
        if kc == key[c]:
            u = c
            break
    if u < 0:
        return _EMPTY, size, -1, -1, nt
    key[u] = -1.0
    if other_g[u] < np.inf:
        return _RUNNING, size, u, u, nt
    gu = g[u]
    meet = -1
    best = np.inf
    nmoves = 8 if conn8 else 4
    for k in range(nmoves):
        if k == 0:
            a = 1
            b = 0
        elif k == 1:
            a = -1
            b = 0
        elif k == 2:
            a = 0
            b = wp
        elif k == 3:
            a = 0
            b = -wp
        elif k == 4:
            a = 1
            b = wp
        elif k == 5:
            a = -1
            b = wp
        elif k == 6:
            a = 1
            b = -wp
        else:
            a = -1
            b = -wp
        v = u + a + b
        if passable[v] == 0:
            continue
        if k >= 4:
            if passable[u + a] == 0 or passable[u + b] == 0:
                continue
            step = SQRT2
        else:
            step = 1.0
        if use_cost:
            # the move enters v going forward; going backward it is the forward move v -> u, entering u
            step *= 1.0 + (extra[v] if forward else extra[u])
        ng = gu + step
        gv = g[v]
        if ng < gv:
            if gv == np.inf:
                touched[nt] = v
                nt += 1
            g[v] = ng
            parent[v] = u
            vy = v // wp
            f = ng + tw * float(abs(v - vy * wp - tx) + abs(vy - ty))
            key[v] = f
            size = _heap_push(hk, hn, size, f, v)
        if other_g[v] < np.inf and g[v] + other_g[v] < best:
            best = g[v] + other_g[v]
            meet = v
    return _RUNNING, size, u, meet, nt


@nb.njit(cache=True)
def _bidir_kernel(
    passable, extra, use_cost, wp, start, goal, conn8, tw, gf, gb, kf, kb, pf, pb, tf, tb, fk, fn, bk, bn
):
    """Paper-004 improved A*: two open lists expanded alternately, no closed set (a node re-enters its open
    list whenever its g improves), heuristic = Manhattan distance to the other search's current node,
    f = g + tw * h; stops when a search touches a node the other one has reached.

    Workspace: ``gf``/``gb`` all +inf, ``kf``/``kb`` all -1 (restored on return), ``pf``/``pb``/``tf``/``tb``
    scratch, the four heap arrays. Returns (cells (K, 2), cost, expansions, fk, fn, bk, bn); K = 0 when
    the searches cannot meet."""
    # the current node of each search (the one it expanded last), as coordinates
    fy = start // wp
    fx = start - fy * wp
    by = goal // wp
    bx = goal - by * wp
    gf[start] = 0.0
    gb[goal] = 0.0
    pf[start] = start
    pb[goal] = goal
    tf[0] = start
    tb[0] = goal
    ntf = 1
    ntb = 1
    h0 = tw * float(abs(fx - bx) + abs(fy - by))
    kf[start] = h0
    kb[goal] = h0
    fsize = _heap_push(fk, fn, 0, h0, start)
    bsize = _heap_push(bk, bn, 0, h0, goal)
    expansions = 0
    meet = -1
    forward = True
    while True:
        if forward:
            status, fsize, u, meet, ntf = _bidir_expand(
                passable, extra, use_cost, wp, conn8, tw, True, gf, gb, pf, kf, tf, ntf, fk, fn, fsize, bx, by
            )
            if status == _GROW:
                fk, fn = _grow(fk, fn)
                continue
            if u >= 0:
                fy = u // wp
                fx = u - fy * wp
        else:
            status, bsize, u, meet, ntb = _bidir_expand(
                passable, extra, use_cost, wp, conn8, tw, False, gb, gf, pb, kb, tb, ntb, bk, bn, bsize, fx, fy
            )
            if status == _GROW:
                bk, bn = _grow(bk, bn)
                continue
            if u >= 0:
                by = u // wp
                bx = u - by * wp
        if status == _EMPTY:
            break
        expansions += 1
        if meet >= 0:
            break
        forward = not forward
    out = np.empty((0, 2), dtype=np.int64)
    cost = np.inf
    if meet >= 0:
        head = _trace(pf, start, meet, wp)  # start .. meet
        tail = _trace(pb, goal, meet, wp)  # goal .. meet
        k1 = head.shape[0]
        k2 = tail.shape[0]
        out = np.empty((k1 + k2 - 1, 2), dtype=np.int64)
        for k in range(k1):
            out[k, 0] = head[k, 0]
            out[k, 1] = head[k, 1]
        for k in range(k2 - 1):
            out[k1 + k, 0] = tail[k2 - 2 - k, 0]
            out[k1 + k, 1] = tail[k2 - 2 - k, 1]
        cost = gf[meet] + gb[meet]
    for i in range(ntf):
        gf[tf[i]] = np.inf
        kf[tf[i]] = -1.0
    for i in range(ntb):
        gb[tb[i]] = np.inf
        kb[tb[i]] = -1.0
    return out, cost, expansions, fk, fn, bk, bn


@nb.njit(cache=True)
def _los_max_cost(passable, cost, use_cost, x0, y0, x1, y1):
    """Max cost of the cells the segment between two cell centres passes (-1 when one is blocked).

    Every cell the segment touches is visited (supercover); where it passes exactly through a cell corner
    both side cells must be free, matching the no-corner-cutting rule."""
    dx = abs(x1 - x0)
    dy = abs(y1 - y0)
    sx = 1 if x1 > x0 else -1
    sy = 1 if y1 > y0 else -1
    x = x0
    y = y0
    if passable[y, x] == 0:
        return -1
    m = int(cost[y, x]) if use_cost else 0
    ix = 0
    iy = 0
    while ix < dx or iy < dy:
        a = (2 * ix + 1) * dy
        b = (2 * iy + 1) * dx
        if a < b:
            x += sx
            ix += 1
        elif a > b:
            y += sy
            iy += 1
        else:
            if passable[y, x + sx] == 0 or passable[y + sy, x] == 0:
                return -1
            if use_cost:
                m = max(m, int(cost[y, x + sx]), int(cost[y + sy, x]))
            x += sx
            y += sy
            ix += 1
            iy += 1
        if passable[y, x] == 0:
            return -1
        if use_cost:
            m = max(m, int(cost[y, x]))
    return m


@nb.njit(cache=True)
def _shortcut_kernel(passable, cost, use_cost, cells):
    """Greedy line-of-sight shortcutting: from each anchor, extend to the farthest following path cell
    that is still visible (and, with costs, no costlier than the path it replaces). Returns kept indices."""
    k = cells.shape[0]
    keep = np.empty(k, dtype=np.int64)
    nk = 0
    keep[nk] = 0
    nk += 1
    i = 0
    while i < k - 1:
        best = i + 1
        run = 0
        if use_cost:
            run = max(int(cost[cells[i, 1], cells[i, 0]]), int(cost[cells[i + 1, 1], cells[i + 1, 0]]))
        j = i + 2
        while j < k:
            if use_cost:
                run = max(run, int(cost[cells[j, 1], cells[j, 0]]))
            m = _los_max_cost(passable, cost, use_cost, cells[i, 0], cells[i, 1], cells[j, 0], cells[j, 1])
            if m < 0 or (use_cost and m > run):
                break
            best = j
            j += 1
        keep[nk] = best
        nk += 1
        i = best
    return keep[:nk]


# ---------------------------------------------------------------------------------------------------------
# Python front end
# ---------------------------------------------------------------------------------------------------------


class _Workspace:
    """Search arrays kept between calls (per thread), so a search neither allocates nor clears whole-grid
    arrays: the kernels restore ``g`` (+inf) and ``key`` (-1) on the cells they touched."""

    def __init__(self, n: int, bidirectional: bool) -> None:
        self.n = n
        self.busy = False
        self.g = np.full(n, np.inf)
        self.parent = np.empty(n, dtype=np.int32)
        self.touched = np.empty(n, dtype=np.int32)
        self.hk = np.empty(1024)
        self.hn = np.empty(1024, dtype=np.int32)
        if bidirectional:
            self.g2 = np.full(n, np.inf)
            self.parent2 = np.empty(n, dtype=np.int32)
            self.touched2 = np.empty(n, dtype=np.int32)
            self.key = np.full(n, -1.0)
            self.key2 = np.full(n, -1.0)
            self.hk2 = np.empty(1024)
            self.hn2 = np.empty(1024, dtype=np.int32)


_LOCAL = threading.local()


def _workspace(kind: str, n: int) -> _Workspace:
    """The calling thread's workspace for ``kind`` with room for ``n`` cells (a fresh one when the last search
    of this kind did not finish, e.g. was interrupted)."""
    cache = getattr(_LOCAL, "work", None)
    if cache is None:
        cache = _LOCAL.work = {}
    ws = cache.get(kind)
    if ws is None or ws.n < n or ws.busy:
        ws = cache[kind] = _Workspace(n, kind == "improved_astar")
    ws.busy = True
    return ws


def clear_workspace() -> None:
    """Free the calling thread's search arrays (they are kept between calls to avoid re-allocating)."""
    _LOCAL.work = {}


@dataclass
class _Prepared:
    passable: np.ndarray  # (H, W) bool
    padded: np.ndarray  # (H + 2) * (W + 2) uint8 flat
    extra: np.ndarray  # padded flat float64 (cost multiplier - 1) or a dummy
    use_cost: bool
    resolution: float
    origin: tuple[float, float]
    costmap: Costmap | None
    cost: np.ndarray | None  # (H, W) traversal costs (Costmap only)

    @property
    def width(self) -> int:
        return self.passable.shape[1]

    @property
    def height(self) -> int:
        return self.passable.shape[0]

    @property
    def wp(self) -> int:
        return self.passable.shape[1] + 2

    def index(self, cell: tuple[int, int]) -> int:
        return (cell[1] + 1) * self.wp + cell[0] + 1


def _prepare(grid, cost_aware: bool = False, cost_weight: float = DEFAULT_COST_WEIGHT) -> _Prepared:
    costmap = None
    cost = None
    if isinstance(grid, Costmap):
        costmap = grid
        passable = grid.passable
        cost = np.asarray(grid.traversal)
        res, origin = grid.resolution, grid.origin
    elif isinstance(grid, OccupancyGrid):
        passable = ~np.asarray(grid.data, dtype=bool)
        res, origin = float(grid.resolution), (float(grid.origin[0]), float(grid.origin[1]))
    elif isinstance(grid, np.ndarray):
        passable = ~np.asarray(grid, dtype=bool)
        res, origin = 1.0, (0.0, 0.0)
    else:
        raise ConfigError(f"expected a bool array, an OccupancyGrid or a Costmap, got {type(grid).__name__}")
    if passable.ndim != 2 or passable.size == 0:
        raise ConfigError(f"grid must be a non-empty 2-D array, got shape {passable.shape}")
    h, w = passable.shape
    if (h + 2) * (w + 2) >= 2**31:
        raise ConfigError(f"grid {w} x {h} is too large for the planner (at most 2**31 cells)")
    padded = np.zeros((h + 2, w + 2), dtype=np.uint8)
    padded[1:-1, 1:-1] = passable
    if cost_aware:
        if cost is None:
            raise ConfigError("cost_aware planning needs a Costmap (a plain grid has no costs)")
        if not (math.isfinite(cost_weight) and cost_weight >= 0):
            raise ConfigError(f"cost_weight must be a finite number >= 0, got {cost_weight!r}")
        extra2 = np.zeros((h + 2, w + 2), dtype=np.float64)
        extra2[1:-1, 1:-1] = np.minimum(cost, MAX_NON_OBSTACLE) * (cost_weight / MAX_NON_OBSTACLE)
        extra = extra2.ravel()
    else:
        extra = np.zeros(1, dtype=np.float64)
    return _Prepared(passable, padded.ravel(), extra, bool(cost_aware), float(res), origin, costmap, cost)


def _as_cell(cell, name: str) -> tuple[int, int]:
    try:
        x, y = cell
        ix, iy = int(x), int(y)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"{name} cell must be a pair of integers (ix, iy), got {cell!r}") from e
    if ix != x or iy != y:
        raise ConfigError(f"{name} cell must be integer (ix, iy), got {cell!r}")
    return ix, iy


def _check_cell(prep: _Prepared, cell: tuple[int, int], name: str) -> str:
    ix, iy = cell
    if not (0 <= ix < prep.width and 0 <= iy < prep.height):
        return f"{name} cell ({ix}, {iy}) is outside the {prep.width} x {prep.height} grid"
    if not prep.passable[iy, ix]:
        msg = f"{name} cell ({ix}, {iy}) is occupied"
        if prep.cost is not None:
            c = int(prep.cost[iy, ix])
            kind = "inscribed" if c == INSCRIBED_INFLATED_OBSTACLE else "lethal/unknown"
            msg += f" (cost {c}, {kind})"
        return msg
    return ""


def _world(prep: _Prepared, cells: np.ndarray) -> np.ndarray:
    out = np.empty(cells.shape, dtype=float)
    out[:, 0] = prep.origin[0] + (cells[:, 0] + 0.5) * prep.resolution
    out[:, 1] = prep.origin[1] + (cells[:, 1] + 0.5) * prep.resolution
    return out


def path_length(points: np.ndarray) -> float:
    """Length of a polyline (K, 2)."""
    p = np.asarray(points, dtype=float)
    if p.shape[0] < 2:
        return 0.0
    return float(np.hypot(*np.diff(p, axis=0).T).sum())


def _cells_length(cells: np.ndarray) -> float:
    """Length of an 8-connected cell path in cells: 1 per straight step, sqrt(2) per diagonal step."""
    if cells.shape[0] < 2:
        return 0.0
    d = np.abs(np.diff(cells, axis=0))
    diag = int(np.count_nonzero((d[:, 0] == 1) & (d[:, 1] == 1)))
    straight = d.shape[0] - diag
    if np.any(d > 1):  # not unit steps (a shortcut path): Euclidean
        return path_length(cells)
    return straight + diag * SQRT2


def _result(prep, name, cells, cost, expansions, t0, start, goal) -> GridPlanResult:
    ms = (time.perf_counter() - t0) * 1e3
    if cells.shape[0] == 0:
        return GridPlanResult(
            False,
            expansions=int(expansions),
            time_ms=ms,
            reason=f"no path: start {start} and goal {goal} are disconnected ({int(expansions)} cells expanded)",
            planner=name,
        )
    return GridPlanResult(
        True,
        path=_world(prep, cells),
        length=_cells_length(cells) * prep.resolution,
        expansions=int(expansions),
        time_ms=ms,
        planner=name,
        cells=cells,
        cost=float(cost),
    )


def _start_goal(prep, start_cell, goal_cell, name, t0):
    start = _as_cell(start_cell, "start")
    goal = _as_cell(goal_cell, "goal")
    for cell, what in ((start, "start"), (goal, "goal")):
        reason = _check_cell(prep, cell, what)
        if reason:
            ms = (time.perf_counter() - t0) * 1e3
            return start, goal, GridPlanResult(False, time_ms=ms, reason=reason, planner=name)
    return start, goal, None


def _connectivity(connectivity: int) -> bool:
    if connectivity not in (4, 8):
        raise ConfigError(f"connectivity must be 4 or 8, got {connectivity!r}")
    return connectivity == 8


def astar(
    grid_or_costmap,
    start_cell,
    goal_cell,
    *,
    connectivity: int = 8,
    heuristic: str = "octile",
    weight: float = 1.0,
    cost_aware: bool = False,
    cost_weight: float = DEFAULT_COST_WEIGHT,
) -> GridPlanResult:
    """A* from ``start_cell`` to ``goal_cell`` (``(ix, iy)``); optimal with an admissible heuristic and weight 1.

    ``heuristic``: "octile" (default, exact for 8-connected without obstacles), "euclidean", "manhattan"
    (inadmissible for 8-connected), "chebyshev" (inadmissible: diagonals cost sqrt(2)) or "zero" (Dijkstra).
    ``weight`` > 1 gives weighted A* (f = g + weight*h, at most ``weight`` times optimal).
    ``cost_aware``: step cost times ``1 + cost_weight * cost / 252`` of the entered cell (Costmap only).
    """
    t0 = time.perf_counter()
    conn8 = _connectivity(connectivity)
    if heuristic not in HEURISTICS:
        raise ConfigError(f"heuristic must be one of {sorted(HEURISTICS)}, got {heuristic!r}")
    if not (math.isfinite(weight) and weight >= 0):
        raise ConfigError(f"weight must be a finite number >= 0, got {weight!r}")
    hkind = HEURISTICS[heuristic]
    prep = _prepare(grid_or_costmap, cost_aware, cost_weight)
    return _astar_prepared(prep, start_cell, goal_cell, conn8, hkind, float(weight), t0)


def _astar_prepared(prep: _Prepared, start_cell, goal_cell, conn8: bool, hkind: int, weight: float, t0: float):
    name = "dijkstra" if hkind == 0 else "astar"
    start, goal, bad = _start_goal(prep, start_cell, goal_cell, name, t0)
    if bad is not None:
        return bad
    ws = _workspace("astar", prep.padded.size)
    cells, cost, expansions, ws.hk, ws.hn = _astar_kernel(
        prep.padded, prep.extra, prep.use_cost, prep.wp, prep.index(start), prep.index(goal), conn8, hkind,
        weight, ws.g, ws.parent, ws.touched, ws.hk, ws.hn,
    )  # fmt: skip
    ws.busy = False
    return _result(prep, name, cells, cost, expansions, t0, start, goal)


def dijkstra(grid_or_costmap, start_cell, goal_cell, **kw) -> GridPlanResult:
    """Dijkstra's algorithm: :func:`astar` with the zero heuristic."""
    if "heuristic" in kw:
        raise ConfigError("dijkstra takes no heuristic")
    return astar(grid_or_costmap, start_cell, goal_cell, heuristic="zero", **kw)


def improved_astar_weight(width_m: float, height_m: float) -> float:
    """Paper 004 eq. (5): t = 1 + 1 / (l_map + w_map), map length and width in metres."""
    return 1.0 + 1.0 / (float(width_m) + float(height_m))


def improved_astar(
    grid_or_costmap,
    start_cell,
    goal_cell,
    *,
    connectivity: int = 8,
    t: float | None = None,
    cost_aware: bool = False,
    cost_weight: float = DEFAULT_COST_WEIGHT,
) -> GridPlanResult:
    """The improved A* of paper 004 §4.2 (eqs. 3-5), as written there.

    Two searches, from the start and from the goal, expand one node each in turn. Neither keeps a closed
    set: a node goes back on its open list whenever a cheaper way to it is found. The heuristic (eq. 3) is
    the Manhattan distance from a node to the *current* node of the other search (the node it expanded
    last); the key is f = g + t*h (eq. 4) with t = 1 + 1/(l_map + w_map) (eq. 5), the map's length and
    width in metres (``t`` overrides it). The search stops as soon as the frontiers meet: when a search
    expands, or relaxes a neighbour, that the other search has already reached; the cheapest such meeting
    node among that expansion's neighbours joins the two half-paths. Not optimal in general.
    """
    t0 = time.perf_counter()
    conn8 = _connectivity(connectivity)
    prep = _prepare(grid_or_costmap, cost_aware, cost_weight)
    if t is None:
        t = improved_astar_weight(prep.width * prep.resolution, prep.height * prep.resolution)
    if not (math.isfinite(t) and t >= 0):
        raise ConfigError(f"t must be a finite number >= 0, got {t!r}")
    return _improved_prepared(prep, start_cell, goal_cell, conn8, float(t), t0)


def _improved_prepared(prep: _Prepared, start_cell, goal_cell, conn8: bool, t: float, t0: float):
    name = "improved_astar"
    start, goal, bad = _start_goal(prep, start_cell, goal_cell, name, t0)
    if bad is not None:
        return bad
    ws = _workspace("improved_astar", prep.padded.size)
    cells, cost, expansions, ws.hk, ws.hn, ws.hk2, ws.hn2 = _bidir_kernel(
        prep.padded, prep.extra, prep.use_cost, prep.wp, prep.index(start), prep.index(goal), conn8, t,
        ws.g, ws.g2, ws.key, ws.key2, ws.parent, ws.parent2, ws.touched, ws.touched2, ws.hk, ws.hn, ws.hk2, ws.hn2,
    )  # fmt: skip
    ws.busy = False
    return _result(prep, name, cells, cost, expansions, t0, start, goal)


# ---------------------------------------------------------------------------------------------------------
# path post-processing
# ---------------------------------------------------------------------------------------------------------


def line_of_sight(grid_or_costmap, a, b) -> bool:
    """True when the segment between the centres of cells ``a`` and ``b`` touches only free cells (passing
    exactly through a cell corner needs both side cells free)."""
    prep = _prepare(grid_or_costmap)
    a = _as_cell(a, "a")
    b = _as_cell(b, "b")
    for c in (a, b):
        if not (0 <= c[0] < prep.width and 0 <= c[1] < prep.height):
            return False
    passable = prep.passable.view(np.uint8)
    dummy = np.zeros((1, 1), dtype=np.uint8)
    return _los_max_cost(passable, dummy, False, a[0], a[1], b[0], b[1]) >= 0


def shortcut_path(grid_or_costmap, cells, *, keep_clearance: bool = True) -> np.ndarray:
    """Shorten a cell path by line of sight: keep only the cells where it must turn.

    Each kept segment touches free cells only; with a Costmap and ``keep_clearance`` a segment is also never
    costlier (closer to obstacles) than the worst cell of the stretch of path it replaces. Returns the kept
    cells (M, 2), first and last included.
    """
    cells = np.ascontiguousarray(np.asarray(cells, dtype=np.int64))
    if cells.ndim != 2 or cells.shape[1] != 2:
        raise ConfigError(f"cells must be (K, 2), got shape {cells.shape}")
    if cells.shape[0] <= 2:
        return cells.copy()
    return _shortcut(_prepare(grid_or_costmap), cells, keep_clearance)


def _shortcut(prep: _Prepared, cells: np.ndarray, keep_clearance: bool) -> np.ndarray:
    if cells.shape[0] <= 2:
        return cells.copy()
    if cells.min() < 0 or np.any(cells[:, 0] >= prep.width) or np.any(cells[:, 1] >= prep.height):
        raise ConfigError("path cells outside the grid")
    passable = prep.passable.view(np.uint8)
    use_cost = keep_clearance and prep.cost is not None
    cost = np.ascontiguousarray(prep.cost) if use_cost else np.zeros((1, 1), dtype=np.uint8)
    keep = _shortcut_kernel(passable, cost, use_cost, cells)
    return cells[keep]


def resample_path(points, spacing: float) -> np.ndarray:
    """Points every ``spacing`` metres along a polyline (first and last point kept)."""
    if not (math.isfinite(spacing) and spacing > 0):
        raise ConfigError(f"spacing must be > 0, got {spacing!r}")
    p = np.asarray(points, dtype=float)
    if p.shape[0] < 2:
        return p.copy()
    seg = np.hypot(*np.diff(p, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    total = s[-1]
    if total == 0:
        return p[:1].copy()
    n = max(1, int(math.ceil(total / spacing - 1e-9)))
    q = np.linspace(0.0, total, n + 1)
    return np.column_stack([np.interp(q, s, p[:, 0]), np.interp(q, s, p[:, 1])])


# ---------------------------------------------------------------------------------------------------------
# planner object
# ---------------------------------------------------------------------------------------------------------


def _nearest_free(prep: _Prepared, cell: tuple[int, int], radius_cells: int) -> tuple[int, int] | None:
    """The free cell nearest to ``cell`` within ``radius_cells`` (Euclidean), or None."""
    ix, iy = cell
    r = int(radius_cells)
    x0, x1 = max(0, ix - r), min(prep.width, ix + r + 1)
    y0, y1 = max(0, iy - r), min(prep.height, iy + r + 1)
    if x0 >= x1 or y0 >= y1:
        return None
    win = prep.passable[y0:y1, x0:x1]
    ys, xs = np.nonzero(win)
    if xs.size == 0:
        return None
    d2 = (xs + x0 - ix) ** 2 + (ys + y0 - iy) ** 2
    k = int(np.argmin(d2))
    if d2[k] > r * r:
        return None
    return (int(xs[k] + x0), int(ys[k] + y0))


class GridPlanner:
    """A global planner over a Costmap (or OccupancyGrid) in world coordinates.

    ``algorithm``: "astar", "dijkstra" or "improved_astar". ``cost_aware``: add costmap costs to the step
    cost (keeps the path off walls; ignored for a plain OccupancyGrid). ``smooth``: line-of-sight
    shortcutting (:func:`shortcut_path`). ``spacing``: resample the final path every ``spacing`` m (None:
    keep the corner points). ``goal_tolerance`` / ``start_tolerance``: when the goal / start cell is not
    free, use the nearest free cell within that many metres (Nav2's ``tolerance``).
    """

    def __init__(
        self,
        algorithm: str = "astar",
        *,
        connectivity: int = 8,
        weight: float = 1.0,
        cost_aware: bool = True,
        cost_weight: float = DEFAULT_COST_WEIGHT,
        smooth: bool = True,
        spacing: float | None = None,
        goal_tolerance: float = 0.0,
        start_tolerance: float = 0.0,
    ) -> None:
        algorithm = algorithm.replace("-", "_")
        if algorithm not in ("astar", "dijkstra", "improved_astar"):
            raise ConfigError(f"algorithm must be astar, dijkstra or improved_astar, got {algorithm!r}")
        _connectivity(connectivity)
        for nm, v in (("goal_tolerance", goal_tolerance), ("start_tolerance", start_tolerance)):
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"{nm} must be a finite number >= 0, got {v!r}")
        if spacing is not None and not (math.isfinite(spacing) and spacing > 0):
            raise ConfigError(f"spacing must be > 0 or None, got {spacing!r}")
        self.algorithm = algorithm
        self.connectivity = connectivity
        self.weight = float(weight)
        self.cost_aware = bool(cost_aware)
        self.cost_weight = float(cost_weight)
        self.smooth = bool(smooth)
        self.spacing = spacing
        self.goal_tolerance = float(goal_tolerance)
        self.start_tolerance = float(start_tolerance)

    @property
    def name(self) -> str:
        return self.algorithm

    def _prepared(self, costmap, cost_aware: bool) -> _Prepared:
        """The padded grid of ``costmap``, kept between calls while the same Costmap keeps the same
        revision (a Navigator re-plans on one static costmap every second)."""
        if not isinstance(costmap, Costmap):
            return _prepare(costmap, cost_aware, self.cost_weight)
        key = (costmap.revision, cost_aware, self.cost_weight)
        cached = getattr(self, "_prep_cache", None)
        if cached is not None and cached[0] is costmap and cached[1] == key:
            return cached[2]
        prep = _prepare(costmap, cost_aware, self.cost_weight)
        self._prep_cache = (costmap, key, prep)
        return prep

    def plan(self, costmap, start_xy, goal_xy) -> PlanResult:
        """A world path (K, 2) from ``start_xy`` to ``goal_xy``; ``success=False`` with a reason otherwise."""
        t0 = time.perf_counter()
        sx, sy = (float(v) for v in start_xy[:2])
        gx, gy = (float(v) for v in goal_xy[:2])
        if not all(math.isfinite(v) for v in (sx, sy, gx, gy)):
            return GridPlanResult(False, reason="start and goal must be finite", planner=self.name)
        cost_aware = self.cost_aware and isinstance(costmap, Costmap)
        prep = self._prepared(costmap, cost_aware)
        cells = []
        exact = []
        for (x, y), tol in (((sx, sy), self.start_tolerance), ((gx, gy), self.goal_tolerance)):
            c = (
                int(math.floor((x - prep.origin[0]) / prep.resolution)),
                int(math.floor((y - prep.origin[1]) / prep.resolution)),
            )
            ok = 0 <= c[0] < prep.width and 0 <= c[1] < prep.height
            if ok and not prep.passable[c[1], c[0]] and tol > 0:
                near = _nearest_free(prep, c, int(math.floor(tol / prep.resolution + 1e-9)))
                if near is not None:
                    c, ok = near, False
            cells.append(c)
            exact.append(ok and bool(prep.passable[c[1], c[0]]))
        conn8 = self.connectivity == 8
        if self.algorithm == "improved_astar":
            t = improved_astar_weight(prep.width * prep.resolution, prep.height * prep.resolution)
            res = _improved_prepared(prep, cells[0], cells[1], conn8, t, t0)
        else:
            hkind = HEURISTICS["zero" if self.algorithm == "dijkstra" else "octile"]
            res = _astar_prepared(prep, cells[0], cells[1], conn8, hkind, self.weight, t0)
        if not res.success:
            return res
        path_cells = _shortcut(prep, res.cells, True) if self.smooth else res.cells
        pts = _world(prep, path_cells)
        # the exact start / goal lie inside the first / last (free) cell: join them to its centre
        if exact[0] and math.hypot(pts[0, 0] - sx, pts[0, 1] - sy) > 1e-9:
            pts = np.vstack([[sx, sy], pts])
        if exact[1] and math.hypot(pts[-1, 0] - gx, pts[-1, 1] - gy) > 1e-9:
            pts = np.vstack([pts, [gx, gy]])
        if self.spacing is not None:
            pts = resample_path(pts, self.spacing)
        return GridPlanResult(
            True,
            path=pts,
            length=path_length(pts),
            expansions=res.expansions,
            time_ms=(time.perf_counter() - t0) * 1e3,
            planner=self.name,
            cells=res.cells,
            cost=res.cost,
        )
