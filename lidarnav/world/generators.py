"""Seeded world generators for the kinds of place navigation papers test robots in.

Every generator is a function ``fn(seed: int, **params) -> Scene``; :data:`GENERATORS` maps a kind to its
function and :func:`generate` dispatches by name. All randomness comes from ``np.random.default_rng(seed)``,
so the same seed and params give the same scene, byte for byte in :func:`lidarnav.world.io.scene_to_text`,
in every process. A knob left at ``None`` is drawn from the seed; the draw happens either way, so fixing
one knob does not reshuffle the others.

Kinds and their knobs (sizes in metres):

``corridor``
    ``layout`` ("straight", "L", "T", "U", "network"), ``width`` (1.5-2.5), ``wall_thickness`` (0.1-0.15),
    ``wall_height`` (2.5), ``arm_length`` (6-12), ``n_doors``, ``door_width`` (0.9-1.1),
    ``open_door_fraction`` (0.3: open doorways into closets; the rest are door recesses),
    ``n_clutter`` (bins against the walls).
``office``
    ``size`` (~15 x 12), ``corridor_width`` (1.6-2.2), ``wall_thickness``, ``wall_height`` (2.5),
    ``door_width`` (>= 0.9), ``glass_fraction`` (0.2), ``n_furniture``, ``n_corridor_items``,
    ``min_solids`` (0: when larger, small floor clutter and objects on desks, tables and cabinets are
    added until the scene has at least that many solids; e.g. 300 or 2000 for scan benchmarks).
``hall``
    ``size`` (~20 x 16), ``pillar_spacing`` (4.5-6), ``pillar_shape`` ("circle", "box"),
    ``glass_facade`` (north wall as glass curtain), ``n_glass`` (glass panes), ``n_clutter``,
    ``wall_thickness`` (0.2), ``wall_height`` (4).
``warehouse``
    ``size`` (~27 x 20), ``aisle_width`` (1.8-2.6, >= 1.5), ``shelf_depth`` (1.0-1.6),
    ``shelf_height`` (1.9-2.4), ``n_blocks`` (1 or 2), ``n_pallets``, ``loaded_fraction`` (0.3),
    ``n_clutter``, ``wall_thickness`` (0.2), ``wall_height`` (5).
``cluttered``
    BARN-like field: ``size`` (10 x 10), ``density`` (covered fraction, 0.1-0.25), ``n_obstacles``
    (overrides density), ``obstacle_size`` (radius / half-extent range), ``height_range``,
    ``circle_fraction``, ``low_fraction``, ``n_waypoints``, ``wall_thickness``, ``wall_height`` (1).
``maze``
    Perfect maze (recursive backtracker): ``cells`` (nx, ny), ``cell_size`` (1.5-2), ``wall_thickness``,
    ``wall_height`` (2.5), ``n_clutter`` (0).
``gas_station``
    Fuel-station forecourt (paper 004, Fig. 6): ``size`` (~24-30 x 18-22), ``n_island_cols`` (2-3),
    ``n_island_rows`` (1-2), ``island_length`` (4-5.5), ``lane_width`` (3.5-4.5), ``kiosk_size``,
    ``n_parked`` (cars along the fences), ``n_clutter``, ``wall_thickness`` (0.2), ``wall_height`` (1.2).
``narrow_road``
    Long walled road with right-angle bends (paper 004, Fig. 7): ``width`` (2.4-3.6), ``n_bends`` (2-4),
    ``segment_length`` ((8, 14) m per eastward leg), ``n_parked`` (cars, bikes, bins, pallets against the
    walls), ``wall_thickness`` (0.15), ``wall_height`` (2).

Every kind also takes ``robot_radius`` (0.3). The connectivity guarantee: the solids that occupy some
height in :data:`CONNECTIVITY_BAND` (so 0.15 m pallets count), rasterised at :data:`CONNECTIVITY_RESOLUTION`
and inflated by ``robot_radius``, leave the start and goal region centres free and 8-connected; this holds
for the "center" and the more conservative "touch" raster modes. The layout is connected by construction
along a "skeleton" of polylines (corridor centre lines, aisles, a route through doors); random items are
rejected where they come within ``robot_radius`` (plus a margin) of that skeleton, and the finished world is
verified once. Should the check fail anyway, the items that break it are dropped, first breaker first.
"""

from __future__ import annotations

import inspect
import math
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import ndimage

from lidarnav.errors import ConfigError, GeometryError
from lidarnav.world.grid import OccupancyGrid, rasterize
from lidarnav.world.scene import Region, Scene, Solid

__all__ = [
    "CONNECTIVITY_BAND",
    "CONNECTIVITY_RESOLUTION",
    "GENERATORS",
    "corridor",
    "cluttered",
    "gas_station",
    "generate",
    "hall",
    "is_connected",
    "maze",
    "narrow_road",
    "office",
    "warehouse",
]

CONNECTIVITY_RESOLUTION = 0.05
"""Cell size (m) of the grid the connectivity guarantee is stated on."""
CONNECTIVITY_BAND = (0.02, 2.0)
"""Height band (m) of the solids that count as obstacles for the guarantee."""
KEEP_MARGIN = 1.5 * CONNECTIVITY_RESOLUTION
"""Extra clearance (m) beyond the robot radius kept free of random items around the skeleton."""
REGION_SIZE = 1.0
"""Side (m) of the square start and goal regions."""
DOOR_HEIGHT = 2.1
"""Height (m) of door openings; the lintel above sits outside the connectivity band."""

_CORRIDOR_LAYOUTS = ("straight", "L", "T", "U", "network")


# ---------------------------------------------------------------------------------------------------------
# small helpers
# ---------------------------------------------------------------------------------------------------------
def _q(v: float, step: float = 0.05) -> float:
    """Round to a multiple of ``step``: sizes that set the bounds stay aligned with 5 cm grids."""
    return round(round(float(v) / step) * step, 6)


def _pick(value: Any, drawn: Any) -> Any:
    """The caller's value, or the one drawn from the seed when the caller left it at None."""
    return drawn if value is None else value


def _rng(seed: int) -> np.random.Generator:
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or int(seed) < 0:
        raise ConfigError(f"seed must be a non-negative integer, got {seed!r}")
    return np.random.default_rng(int(seed))


def _positive(name: str, v: float) -> float:
    v = float(v)
    if not (math.isfinite(v) and v > 0):
        raise ConfigError(f"{name} must be a positive finite number, got {v}")
    return v


def _count(name: str, v: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int | np.integer) or int(v) < 0:
        raise ConfigError(f"{name} must be a non-negative integer, got {v!r}")
    return int(v)


def _fraction(name: str, v: float) -> float:
    v = float(v)
    if not 0.0 <= v <= 1.0:
        raise ConfigError(f"{name} must be in [0, 1], got {v}")
    return v


def _size(name: str, value: Sequence[float] | None, drawn: tuple[float, float], minimum: float) -> tuple[float, float]:
    raw = _pick(value, drawn)
    if len(raw) != 2:
        raise ConfigError(f"{name} must be (size_x, size_y), got {raw!r}")
    sx, sy = _q(_positive(name, raw[0])), _q(_positive(name, raw[1]))
    if min(sx, sy) < minimum:
        raise ConfigError(f"{name} must be at least {minimum} m on each side, got {raw!r}")
    return sx, sy


def _plain(v: Any) -> Any:
    """JSON-plain copy of a params value (tuples -> lists, numpy scalars -> Python, floats rounded)."""
    if v is None or isinstance(v, bool | str):
        return v
    if isinstance(v, int | np.integer):
        return int(v)
    if isinstance(v, float | np.floating):
        out = round(float(v), 6)
        return 0.0 if out == 0 else out
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, list | tuple | np.ndarray):
        return [_plain(x) for x in v]
    raise ConfigError(f"parameter value {v!r} is not a plain number, string, list or mapping")


def _region(cx: float, cy: float, size: float = REGION_SIZE) -> Region:
    h = 0.5 * size
    return Region(cx - h, cy - h, cx + h, cy + h)


def _yaw(a: tuple[float, float], b: tuple[float, float]) -> float:
    return math.atan2(b[1] - a[1], b[0] - a[0])


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Half-open index ranges of the consecutive True entries of a 1-D mask."""
    padded = np.concatenate([[False], np.asarray(mask, bool), [False]])
    edges = np.flatnonzero(padded[1:] != padded[:-1])
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _is_axis_rect(v: np.ndarray) -> bool:
    """True when a polygon's vertices are the four corners of an axis-aligned rectangle."""
    if v.shape != (4, 2):
        return False
    x, y = v[:, 0], v[:, 1]
    on_x = (x == x.min()) | (x == x.max())
    on_y = (y == y.min()) | (y == y.max())
    return bool(on_x.all() and on_y.all() and x.min() < x.max() and y.min() < y.max())


def _weighted(rng: np.random.Generator, weights: Sequence[float]) -> int:
    w = np.asarray(weights, float)
    return int(rng.choice(len(w), p=w / w.sum()))


# ---------------------------------------------------------------------------------------------------------
# the world under construction
# ---------------------------------------------------------------------------------------------------------
@dataclass
class _Cells:
    """A solid's raster footprint in a window of the check grid, in "touch" and "center" modes."""

    j0: int
    j1: int
    i0: int
    i1: int
    touch: np.ndarray
    center: np.ndarray


@dataclass(frozen=True)
class _Host:
    """A flat top that small objects can stand on without changing the floor plan."""

    item: int
    cx: float
    cy: float
    sx: float
    sy: float
    yaw: float
    z_top: float
    radius: float | None = None


class _World:
    """Structure, random items and a keep-free skeleton of one world, and the connectivity check.

    Call :meth:`add_structure` for the layout first, :meth:`path` / :meth:`keep_rect` to mark what must
    stay free, then :meth:`place` random items (rejected when they touch the kept area or, unless
    ``overlap``, another solid), :meth:`add_on` objects standing on placed items, and :meth:`finish`.
    """

    def __init__(self, bounds: tuple[float, float, float, float], robot_radius: float) -> None:
        self.bounds = tuple(float(v) for v in bounds)
        x0, y0, x1, y1 = self.bounds
        self.res = CONNECTIVITY_RESOLUTION
        self.w = max(1, int(math.ceil((x1 - x0) / self.res - 1e-9)))
        self.h = max(1, int(math.ceil((y1 - y0) / self.res - 1e-9)))
        self.r = float(robot_radius)
        shape = (self.h, self.w)
        self.touch = np.zeros(shape, bool)
        self.center = np.zeros(shape, bool)
        self.skeleton = np.zeros(shape, bool)
        self.keep_extra = np.zeros(shape, bool)
        self.keep: np.ndarray | None = None
        self.struct_touch: np.ndarray | None = None
        self.structure: list[Solid] = []
        self.items: list[tuple[Solid, _Cells | None]] = []
        self.extras: list[tuple[Solid, int]] = []
        self._counts: dict[str, int] = {}

    # -- bookkeeping --------------------------------------------------------------------------------
    def name(self, prefix: str) -> str:
        n = self._counts.get(prefix, 0)
        self._counts[prefix] = n + 1
        return f"{prefix}_{n}"

    @property
    def n_solids(self) -> int:
        return len(self.structure) + len(self.items) + len(self.extras)

    def _cells(self, s: Solid) -> _Cells | None:
        """Footprint cells with the very arithmetic of :func:`lidarnav.world.grid.rasterize`."""
        if not s.overlaps_band(*CONNECTIVITY_BAND):
            return None
        res = self.res
        x0, y0 = self.bounds[0], self.bounds[1]
        ax0, ay0, ax1, ay1 = s.aabb()
        i0 = max(0, int(math.floor((ax0 - res - x0) / res)))
        i1 = min(self.w, int(math.ceil((ax1 + res - x0) / res)) + 1)
        j0 = max(0, int(math.floor((ay0 - res - y0) / res)))
        j1 = min(self.h, int(math.ceil((ay1 + res - y0) / res)) + 1)
        if i0 >= i1 or j0 >= j1:
            return None
        cx = x0 + (np.arange(i0, i1) + 0.5) * res
        cy = y0 + (np.arange(j0, j1) + 0.5) * res
        half = 0.5 * res
        if s.kind == "polygon" and _is_axis_rect(s.vertices):  # fast path, same cells up to 1e-12 m
            inx, iny = (cx >= ax0 - 1e-12) & (cx <= ax1 + 1e-12), (cy >= ay0 - 1e-12) & (cy <= ay1 + 1e-12)
            tx, ty = (cx + half >= ax0) & (cx - half <= ax1), (cy + half >= ay0) & (cy - half <= ay1)
            center = iny[:, None] & inx[None, :]
            return _Cells(j0, j1, i0, i1, center | (ty[:, None] & tx[None, :]), center)
        X, Y = np.meshgrid(cx, cy)
        center = s.contains_xy(X, Y)
        if s.kind == "circle":
            dx = np.maximum(np.abs(X - s.center[0]) - half, 0.0)
            dy = np.maximum(np.abs(Y - s.center[1]) - half, 0.0)
            touch = dx * dx + dy * dy <= s.radius**2
        else:
            n, d = s.halfplanes()
            touch = (X + half >= ax0) & (X - half <= ax1) & (Y + half >= ay0) & (Y - half <= ay1)
            for k in range(n.shape[0]):
                touch &= n[k, 0] * X + n[k, 1] * Y - half * (abs(n[k, 0]) + abs(n[k, 1])) <= d[k] + 1e-12
        return _Cells(j0, j1, i0, i1, touch | center, center)

    def _inside(self, s: Solid, within: tuple[float, float, float, float] | None) -> bool:
        ax0, ay0, ax1, ay1 = s.aabb()
        bx0, by0, bx1, by1 = self.bounds if within is None else within
        eps = 1e-9
        return ax0 >= bx0 - eps and ay0 >= by0 - eps and ax1 <= bx1 + eps and ay1 <= by1 + eps

    # -- structure and skeleton ---------------------------------------------------------------------
    def add_structure(self, s: Solid) -> None:
        """A layout solid (wall, pillar, shelf): never dropped, the layout must be connected by design."""
        if self.keep is not None:
            raise GeometryError("internal: structure added after random items")
        if not self._inside(s, None):
            raise GeometryError(f"internal: structure {s.name!r} leaves the bounds {self.bounds}")
        self.structure.append(s)
        c = self._cells(s)
        if c is not None:
            self.touch[c.j0 : c.j1, c.i0 : c.i1] |= c.touch
            self.center[c.j0 : c.j1, c.i0 : c.i1] |= c.center

    def path(self, points: Sequence[tuple[float, float]]) -> None:
        """Mark a polyline of the skeleton: random items keep ``robot_radius`` + margin away from it."""
        pts = np.asarray(points, float)
        x0, y0 = self.bounds[0], self.bounds[1]
        step = 0.25 * self.res
        for a, b in zip(pts[:-1], pts[1:], strict=True):
            n = max(2, int(math.ceil(float(np.hypot(*(b - a))) / step)) + 1)
            t = np.linspace(0.0, 1.0, n)
            ix = np.clip(np.floor((a[0] + t * (b[0] - a[0]) - x0) / self.res).astype(int), 0, self.w - 1)
            iy = np.clip(np.floor((a[1] + t * (b[1] - a[1]) - y0) / self.res).astype(int), 0, self.h - 1)
            self.skeleton[iy, ix] = True

    def keep_rect(self, region: Region) -> None:
        """Keep a rectangle (a start or goal region) and a ``robot_radius`` + margin ring free of items."""
        pad = self.r + KEEP_MARGIN
        x0, y0 = self.bounds[0], self.bounds[1]
        i0 = max(0, int(math.floor((region.x_min - pad - x0) / self.res)))
        i1 = min(self.w, int(math.ceil((region.x_max + pad - x0) / self.res)))
        j0 = max(0, int(math.floor((region.y_min - pad - y0) / self.res)))
        j1 = min(self.h, int(math.ceil((region.y_max + pad - y0) / self.res)))
        self.keep_extra[j0:j1, i0:i1] = True

    def _freeze(self) -> np.ndarray:
        if self.keep is None:
            self.struct_touch = self.touch.copy()
            keep = self.keep_extra.copy()
            if self.skeleton.any():
                dist = ndimage.distance_transform_edt(~self.skeleton) * self.res
                keep |= dist <= self.r + KEEP_MARGIN
            self.keep = keep
        return self.keep

    # -- random items -------------------------------------------------------------------------------
    def place(
        self,
        s: Solid,
        *,
        overlap: bool = False,
        keep: bool = True,
        within: tuple[float, float, float, float] | None = None,
    ) -> int:
        """Add a random item unless it leaves ``within`` (default: the bounds), touches the kept area
        (when ``keep``) or overlaps another solid (unless ``overlap``). Returns its index or -1."""
        kept = self._freeze()
        if not (self._inside(s, within) and self._inside(s, None)):
            return -1
        c = self._cells(s)
        if c is not None:
            win = (slice(c.j0, c.j1), slice(c.i0, c.i1))
            if keep and (kept[win] & c.touch).any():
                return -1
            if not overlap and (self.center[win] & c.center).any():
                return -1
            self.touch[win] |= c.touch
            self.center[win] |= c.center
        self.items.append((s, c))
        return len(self.items) - 1

    def add_on(self, host: int, s: Solid) -> None:
        """An object whose footprint lies inside item ``host``'s: it cannot change the floor plan."""
        self.extras.append((s, host))

    # -- verification -------------------------------------------------------------------------------
    def _connected(self, occ: np.ndarray, a: tuple[float, float], b: tuple[float, float]) -> bool:
        grid = OccupancyGrid(occ, self.res, (self.bounds[0], self.bounds[1])).inflate(self.r)
        return grid.connected(a, b)

    def _with(self, base: np.ndarray, lo: int, hi: int) -> np.ndarray:
        occ = base.copy()
        for _, c in self.items[lo:hi]:
            if c is not None:
                occ[c.j0 : c.j1, c.i0 : c.i1] |= c.touch
        return occ

    def _repair(self, base: np.ndarray, a: tuple[float, float], b: tuple[float, float]) -> list[int]:
        """Keep items in order, dropping each one that would disconnect a from b (binary search)."""
        n = len(self.items)
        acc = base.copy()
        kept: list[int] = []
        pos = 0
        while pos < n:
            if self._connected(self._with(acc, pos, n), a, b):
                kept.extend(range(pos, n))
                break
            lo, hi = pos, n  # items[pos:lo] keep a-b connected, items[pos:hi] do not
            while hi - lo > 1:
                mid = (lo + hi) // 2
                if self._connected(self._with(acc, pos, mid), a, b):
                    lo = mid
                else:
                    hi = mid
            acc = self._with(acc, pos, hi - 1)
            kept.extend(range(pos, hi - 1))
            pos = hi  # item hi - 1 is the first breaker: dropped
        return kept

    def finish(
        self, kind: str, seed: int, params: dict, start: Region, goal: Region, start_yaw: float, ceiling_z: float | None
    ) -> Scene:
        """Verify connectivity (dropping breakers if needed) and assemble the Scene."""
        a, b = start.center, goal.center
        kept = list(range(len(self.items)))
        if not self._connected(self.touch, a, b):
            base = self.touch if self.struct_touch is None else self.struct_touch
            if not self._connected(base, a, b):
                raise GeometryError(
                    f"{kind} (seed {seed}): the layout itself does not connect start and goal "
                    f"for robot_radius={self.r}; use a smaller radius or wider passages"
                )
            kept = self._repair(base, a, b)
        alive = np.zeros(len(self.items), bool)
        alive[kept] = True
        scene = Scene(
            bounds=self.bounds,
            ceiling_z=ceiling_z,
            start=start,
            goal=goal,
            start_yaw=float(start_yaw),
            name=kind,
            meta={"generator": kind, "seed": int(seed), "params": _plain(params)},
        )
        scene.extend(self.structure)
        scene.extend(s for k, (s, _) in enumerate(self.items) if alive[k])
        scene.extend(s for s, host in self.extras if alive[host])
        return scene


def _outer_walls(world: _World, t: float, height: float, skip: Sequence[str] = ()) -> None:
    """Four walls of thickness ``t`` lining the inside of the bounds (``skip`` names sides left out)."""
    x0, y0, x1, y1 = world.bounds
    rects = {
        "S": (x0, y0, x1, y0 + t),
        "N": (x0, y1 - t, x1, y1),
        "W": (x0, y0 + t, x0 + t, y1 - t),
        "E": (x1 - t, y0 + t, x1, y1 - t),
    }
    for side in ("S", "N", "W", "E"):
        if side not in skip:
            world.add_structure(Solid.rect(*rects[side], 0.0, height, "wall", world.name("outer_wall")))


def _perfect_maze(nx: int, ny: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Recursive backtracker. Returns ``east[j, i]`` (cell (i, j) open to (i+1, j)), ``north[j, i]``."""
    east = np.zeros((ny, max(nx - 1, 0)), bool)
    north = np.zeros((max(ny - 1, 0), nx), bool)
    visited = np.zeros((ny, nx), bool)
    visited[0, 0] = True
    stack = [(0, 0)]
    while stack:
        x, y = stack[-1]
        options = [
            (x + dx, y + dy)
            for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1))
            if 0 <= x + dx < nx and 0 <= y + dy < ny and not visited[y + dy, x + dx]
        ]
        if not options:
            stack.pop()
            continue
        cx, cy = options[int(rng.integers(len(options)))]
        if cy == y:
            east[y, min(x, cx)] = True
        else:
            north[min(y, cy), x] = True
        visited[cy, cx] = True
        stack.append((cx, cy))
    return east, north


def _maze_route(
    east: np.ndarray, north: np.ndarray, start: tuple[int, int], goal: tuple[int, int]
) -> list[tuple[int, int]]:
    """Cells of the path from ``start`` to ``goal`` through open passages (breadth-first)."""
    ny, nx = north.shape[0] + 1, east.shape[1] + 1
    prev = -np.ones((ny, nx, 2), int)
    prev[start[1], start[0]] = start
    queue = deque([start])
    while queue:
        x, y = queue.popleft()
        if (x, y) == goal:
            break
        steps = (
            (x + 1, y, x + 1 < nx and east[y, x]),
            (x - 1, y, x > 0 and east[y, x - 1]),
            (x, y + 1, y + 1 < ny and north[y, x]),
            (x, y - 1, y > 0 and north[y - 1, x]),
        )
        for cx, cy, ok in steps:
            if ok and prev[cy, cx, 0] < 0:
                prev[cy, cx] = (x, y)
                queue.append((cx, cy))
    if prev[goal[1], goal[0], 0] < 0:
        raise GeometryError("internal: maze goal unreachable")
    route = [goal]
    while route[-1] != start:
        px, py = prev[route[-1][1], route[-1][0]]
        route.append((int(px), int(py)))
    return route[::-1]


# ---------------------------------------------------------------------------------------------------------
# corridor
# ---------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Run:
    """A straight wall between free and blocked tiles: along ``axis`` ("v": along y at x = line)."""

    axis: str
    line: float
    start: float
    length: float
    side: int  # +1: free tiles on the + side (right / above)

    def rect(self, u0: float, u1: float, v0: float, v1: float) -> tuple[float, float, float, float]:
        """World rectangle of run-local u in [u0, u1] (along) and v in [v0, v1] (towards the free side)."""
        p0, p1 = self.start + u0, self.start + u1
        q0, q1 = self.line + self.side * v0, self.line + self.side * v1
        lo, hi = min(q0, q1), max(q0, q1)
        return (lo, p0, hi, p1) if self.axis == "v" else (p0, lo, p1, hi)


def _corridor_tiles(
    layout: str, n: int, rng: np.random.Generator
) -> tuple[np.ndarray, tuple[int, int], tuple[int, int]]:
    """Free tiles (rows = y) inside a ring of blocked ones, and the start and goal tiles (x, y)."""
    if layout == "straight":
        free = np.zeros((3, n + 2), bool)
        free[1, 1 : n + 1] = True
        return free, (1, 1), (n, 1)
    if layout == "L":
        b = max(3, int(round(n * rng.uniform(0.5, 1.0))))
        free = np.zeros((b + 2, n + 2), bool)
        free[1, 1 : n + 1] = True
        free[1 : b + 1, n] = True
        return free, (1, 1), (n, b)
    if layout == "T":
        b = max(3, int(round(n * rng.uniform(0.4, 0.8))))
        free = np.zeros((b + 2, n + 2), bool)
        c = 1 + n // 2
        free[b, 1 : n + 1] = True
        free[1 : b + 1, c] = True
        return free, (c, 1), ((1, b) if rng.random() < 0.5 else (n, b))
    if layout == "U":
        top = int(rng.integers(1, 3)) + 2
        free = np.zeros((top + 2, n + 2), bool)
        free[1, 1 : n + 1] = True
        free[top, 1 : n + 1] = True
        free[1 : top + 1, n] = True
        return free, (1, 1), (1, top)
    # network: corridors every k tiles, a spanning tree of them plus random loops
    k, mx, my = 3, (4 if n >= 5 else 3), 3
    east, north = _perfect_maze(mx, my, rng)
    east |= rng.random(east.shape) < 0.35
    north |= rng.random(north.shape) < 0.35
    w, h = (mx - 1) * k + 1, (my - 1) * k + 1
    free = np.zeros((h + 2, w + 2), bool)
    for q in range(my):
        for p in range(mx):
            tx, ty = 1 + p * k, 1 + q * k
            free[ty, tx] = True
            if p < mx - 1 and east[q, p]:
                free[ty, tx : tx + k + 1] = True
            if q < my - 1 and north[q, p]:
                free[ty : ty + k + 1, tx] = True
    return free, (1, 1), (w, h)


def _tile_runs(free: np.ndarray, o: float, s: float) -> list[_Run]:
    """Wall runs on the lattice edges between free and blocked tiles (tile size ``s``, origin ``o``)."""
    ny, nx = free.shape
    runs: list[_Run] = []
    for i in range(1, nx):
        a, b = free[:, i - 1], free[:, i]
        for side, mask in ((1, b & ~a), (-1, a & ~b)):
            for j0, j1 in _runs(mask):
                runs.append(_Run("v", o + i * s, o + j0 * s, (j1 - j0) * s, side))
    for j in range(1, ny):
        a, b = free[j - 1, :], free[j, :]
        for side, mask in ((1, b & ~a), (-1, a & ~b)):
            for i0, i1 in _runs(mask):
                runs.append(_Run("h", o + j * s, o + i0 * s, (i1 - i0) * s, side))
    return runs


def corridor(
    seed: int,
    *,
    layout: str | None = None,
    width: float | None = None,
    wall_thickness: float | None = None,
    wall_height: float = 2.5,
    arm_length: float | None = None,
    n_doors: int | None = None,
    door_width: float | None = None,
    open_door_fraction: float = 0.3,
    n_clutter: int | None = None,
    robot_radius: float = 0.3,
) -> Scene:
    """A corridor network (straight, L, T, U or a small street grid) with doors and bins.

    The corridors are a tile lattice of tile size ``width + wall_thickness`` with walls on the edges
    between free and blocked tiles, so the clear width is ``width`` everywhere; the blocked tiles are
    solid ground behind the walls. ``n_doors`` door gaps (0.9-1.1 m) are cut into the walls: a door
    recess (two jambs and a closed door panel set back 0.15-0.35 m) or, for ``open_door_fraction`` of
    them, an open doorway into a closet 0.5-1 m deep, so the corridor topology stays that of the layout.
    Bins (0.5-0.9 m high) stand against the walls and never come within ``robot_radius`` (plus margin)
    of a corridor centre line, so they never block a corridor.
    """
    rng = _rng(seed)
    r = _positive("robot_radius", robot_radius)
    lay = _pick(layout, _CORRIDOR_LAYOUTS[int(rng.integers(len(_CORRIDOR_LAYOUTS)))])
    if lay not in _CORRIDOR_LAYOUTS:
        raise ConfigError(f"corridor layout must be one of {', '.join(_CORRIDOR_LAYOUTS)}; got {lay!r}")
    w = _q(_positive("width", _pick(width, rng.uniform(1.5, 2.5))))
    t = _q(_positive("wall_thickness", _pick(wall_thickness, rng.uniform(0.1, 0.15))))
    arm = _positive("arm_length", _pick(arm_length, rng.uniform(6.0, 12.0)))
    height = _positive("wall_height", wall_height)
    open_frac = _fraction("open_door_fraction", open_door_fraction)
    if w < 2 * (r + KEEP_MARGIN) + 0.2:
        raise ConfigError(f"corridor width {w} m is too narrow for robot_radius {r} m")
    s = w + t
    n = max(3, int(round(arm / s)))
    free, start_tile, goal_tile = _corridor_tiles(lay, n, rng)
    ny, nx = free.shape
    o = 0.5 * t
    world = _World((0.0, 0.0, _q(nx * s + t), _q(ny * s + t)), r)

    def tile_center(tx: int, ty: int) -> tuple[float, float]:
        return (o + (tx + 0.5) * s, o + (ty + 0.5) * s)

    runs = _tile_runs(free, o, s)
    total = sum(run.length for run in runs)
    n_doors = _count("n_doors", _pick(n_doors, int(round(total / rng.uniform(5.0, 8.0)))))
    n_bins = _count("n_clutter", _pick(n_clutter, int(rng.integers(int(free.sum()) // 3, int(free.sum()) // 2 + 2))))
    dw_min = max(0.9, 2 * (r + KEEP_MARGIN) + 0.15)

    # doors per run: (u, gap width, depth behind the wall, closet width or None for a door recess);
    # whatever is built behind a wall stays within half a tile of it and (end_margin) clear of the run
    # ends, so the recesses and closets of neighbouring runs never meet
    doors: list[list[tuple[float, float, float, float | None]]] = [[] for _ in runs]
    tp = 0.05  # door panel thickness
    closet_max = min(1.0, 0.5 * s - 1.5 * t - 0.05)
    end_margin = max(0.5 * t + 0.35 + tp, 1.5 * t + closet_max) + 0.1
    room = [max(0.0, run.length - 2 * end_margin - 2 * t - 1.1) for run in runs]
    placed = 0
    for _ in range(30 * n_doors):
        if placed >= n_doors or sum(room) <= 0:
            break
        k = _weighted(rng, room)
        dw = max(dw_min, _pick(door_width, rng.uniform(0.9, 1.1)))
        depth = rng.uniform(0.15, 0.35)
        closet = rng.random() < open_frac and closet_max >= 0.5
        closet_depth, closet_w = rng.uniform(0.5, max(0.5, closet_max)), dw + 2 * rng.uniform(0.3, 0.8)
        half = 0.5 * (closet_w if closet else dw) + t
        lo, hi = end_margin + half, runs[k].length - end_margin - half
        if hi <= lo:
            continue
        u = rng.uniform(lo, hi)
        if any(abs(u - u2) < half + 0.5 * (w2 if c2 is None else c2) + t + 0.3 for u2, w2, _, c2 in doors[k]):
            continue
        doors[k].append((u, dw, closet_depth, closet_w) if closet else (u, dw, depth, None))
        placed += 1

    for run, run_doors in zip(runs, doors, strict=True):
        cur = -0.5 * t
        for u, dw, depth, closet_w in sorted(run_doors):
            world.add_structure(
                Solid.rect(*run.rect(cur, u - 0.5 * dw, -0.5 * t, 0.5 * t), 0.0, height, "wall", world.name("wall"))
            )
            cur = u + 0.5 * dw
            if height > DOOR_HEIGHT:
                world.add_structure(
                    Solid.rect(
                        *run.rect(u - 0.5 * dw, u + 0.5 * dw, -0.5 * t, 0.5 * t),
                        DOOR_HEIGHT,
                        height,
                        "wall",
                        world.name("lintel"),
                    )
                )
            if closet_w is None:  # a door set back in a recess: two jambs and the door panel
                back = -(0.5 * t + depth + tp)
                for a0, a1 in ((u - 0.5 * dw - t, u - 0.5 * dw), (u + 0.5 * dw, u + 0.5 * dw + t)):
                    world.add_structure(
                        Solid.rect(*run.rect(a0, a1, back, -0.5 * t), 0.0, height, "wall", world.name("jamb"))
                    )
                world.add_structure(
                    Solid.rect(
                        *run.rect(u - 0.5 * dw, u + 0.5 * dw, back, back + tp),
                        0.0,
                        DOOR_HEIGHT,
                        "door",
                        world.name("door"),
                    )
                )
            else:  # an open doorway into a closet behind the wall
                cw2, back = 0.5 * closet_w, -(0.5 * t + depth)
                for a0, a1 in ((u - cw2 - t, u - cw2), (u + cw2, u + cw2 + t)):
                    world.add_structure(
                        Solid.rect(*run.rect(a0, a1, back, -0.5 * t), 0.0, height, "wall", world.name("closet_wall"))
                    )
                world.add_structure(
                    Solid.rect(
                        *run.rect(u - cw2 - t, u + cw2 + t, back - t, back),
                        0.0,
                        height,
                        "wall",
                        world.name("closet_wall"),
                    )
                )
        world.add_structure(
            Solid.rect(*run.rect(cur, run.length + 0.5 * t, -0.5 * t, 0.5 * t), 0.0, height, "wall", world.name("wall"))
        )
    _outer_walls(world, t, height)

    for ty, tx in np.argwhere(free):
        if free[ty, tx + 1]:
            world.path([tile_center(tx, ty), tile_center(tx + 1, ty)])
        if free[ty + 1, tx]:
            world.path([tile_center(tx, ty), tile_center(tx, ty + 1)])
    start_c, goal_c = tile_center(*start_tile), tile_center(*goal_tile)
    start, goal = _region(*start_c), _region(*goal_c)
    world.keep_rect(start)
    world.keep_rect(goal)

    max_depth = max(0.2, min(0.5, 0.5 * w - r - 0.15))
    placed = 0
    for _ in range(20 * n_bins):
        if placed >= n_bins:
            break
        k = _weighted(rng, [run.length for run in runs])
        run = runs[k]
        is_circle = rng.random() < 0.4
        hb = rng.uniform(0.5, 0.9)
        if is_circle:
            rad = rng.uniform(0.12, max(0.13, 0.5 * max_depth))
            along = depth = 2 * rad
        else:
            depth = rng.uniform(0.2, max_depth)
            along = rng.uniform(0.3, 0.6)
        if run.length < along + 0.1:
            continue
        u = rng.uniform(0.5 * along + 0.05, run.length - 0.5 * along - 0.05)
        if any(abs(u - u2) < 0.5 * (along + w2) + 0.15 for u2, w2, _, _ in doors[k]):
            continue
        v0 = 0.5 * t + 0.03
        bx0, by0, bx1, by1 = run.rect(u - 0.5 * along, u + 0.5 * along, v0, v0 + depth)
        if is_circle:
            solid = Solid.circle(0.5 * (bx0 + bx1), 0.5 * (by0 + by1), rad, 0.0, hb, "bin", world.name("bin"))
        else:
            solid = Solid.rect(bx0, by0, bx1, by1, 0.0, hb, "bin", world.name("bin"))
        if world.place(solid) >= 0:
            placed += 1

    sx, sy = start_tile
    nxt = next((sx + dx, sy + dy) for dx, dy in ((1, 0), (0, 1), (-1, 0), (0, -1)) if free[sy + dy, sx + dx])
    params = {
        "layout": lay,
        "width": w,
        "wall_thickness": t,
        "wall_height": height,
        "arm_length": arm,
        "n_doors": n_doors,
        "door_width": door_width,
        "open_door_fraction": open_frac,
        "n_clutter": n_bins,
        "robot_radius": r,
    }
    return world.finish("corridor", seed, params, start, goal, _yaw(start_c, tile_center(*nxt)), max(3.0, height + 0.5))


# ---------------------------------------------------------------------------------------------------------
# office
# ---------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Furniture:
    """A furniture type: footprint ranges (``diameter`` for round ones), height, materials, placement."""

    name: str
    weight: float
    wall_prob: float
    along: tuple[float, float]
    depth: tuple[float, float] | None  # None: round, ``along`` is the diameter
    height: tuple[float, float]
    materials: tuple[str, ...]
    host: bool = False


_FURNITURE = (
    _Furniture("desk", 3.0, 0.85, (1.2, 1.6), (0.6, 0.8), (0.72, 0.76), ("wood",), True),
    _Furniture("cabinet", 2.0, 0.95, (0.4, 1.0), (0.4, 0.6), (1.2, 2.0), ("furniture", "metal"), True),
    _Furniture("bookshelf", 1.5, 1.0, (0.8, 1.2), (0.3, 0.4), (1.8, 2.0), ("wood",), True),
    _Furniture("sofa", 0.7, 0.9, (1.6, 2.0), (0.8, 0.9), (0.8, 0.85), ("furniture",)),
    _Furniture("table", 1.0, 0.2, (1.2, 2.0), (0.8, 1.0), (0.72, 0.76), ("wood",), True),
    _Furniture("round_table", 0.8, 0.1, (0.8, 1.2), None, (0.72, 0.75), ("wood",), True),
    _Furniture("coffee_table", 0.8, 0.2, (0.6, 1.0), (0.4, 0.6), (0.38, 0.42), ("furniture",), True),
    _Furniture("ottoman", 0.8, 0.3, (0.3, 0.5), (0.3, 0.5), (0.3, 0.42), ("furniture",)),
    _Furniture("plant", 0.8, 0.9, (0.3, 0.5), None, (0.8, 1.5), ("furniture",)),
    _Furniture("bin", 0.6, 0.9, (0.25, 0.35), None, (0.4, 0.6), ("bin",)),
)
_LOW = tuple(f for f in _FURNITURE if f.height[1] < 0.5)
_SMALL_MATERIALS = ("unknown", "metal", "wood", "furniture", "bin")


def _against_wall(
    rng: np.random.Generator, rect: tuple[float, float, float, float], along: float, depth: float, gap: float = 0.02
) -> tuple[float, float, float, float, int] | None:
    """Centre and world sizes of a footprint flush with one wall of ``rect``, and the wall index
    (0 south, 1 north, 2 west, 3 east); None when it does not fit."""
    rx0, ry0, rx1, ry1 = rect
    side = int(rng.integers(4))
    if side < 2:
        if rx1 - rx0 < along + 2 * gap or ry1 - ry0 < depth + 2 * gap:
            return None
        cx = rng.uniform(rx0 + gap + 0.5 * along, rx1 - gap - 0.5 * along)
        cy = ry0 + gap + 0.5 * depth if side == 0 else ry1 - gap - 0.5 * depth
        return cx, cy, along, depth, side
    if ry1 - ry0 < along + 2 * gap or rx1 - rx0 < depth + 2 * gap:
        return None
    cy = rng.uniform(ry0 + gap + 0.5 * along, ry1 - gap - 0.5 * along)
    cx = rx0 + gap + 0.5 * depth if side == 2 else rx1 - gap - 0.5 * depth
    return cx, cy, depth, along, side


def _free_spot(
    rng: np.random.Generator, rect: tuple[float, float, float, float], extent: float
) -> tuple[float, float] | None:
    rx0, ry0, rx1, ry1 = rect
    if rx1 - rx0 < 2 * extent or ry1 - ry0 < 2 * extent:
        return None
    return rng.uniform(rx0 + extent, rx1 - extent), rng.uniform(ry0 + extent, ry1 - extent)


def _place_furniture(
    world: _World, rng: np.random.Generator, f: _Furniture, rect: tuple[float, float, float, float], hosts: list[_Host]
) -> bool:
    """Try once to put one piece of ``f`` in room ``rect``; a desk against a wall gets a chair."""
    h = rng.uniform(*f.height)
    mat = f.materials[int(rng.integers(len(f.materials)))]
    along = rng.uniform(*f.along)
    depth = along if f.depth is None else rng.uniform(*f.depth)
    at_wall = rng.random() < f.wall_prob
    side = -1
    yaw = 0.0
    if at_wall:
        spot = _against_wall(rng, rect, along, depth)
        if spot is None:
            return False
        cx, cy, sx, sy, side = spot
    else:
        yaw = 0.5 * math.pi * int(rng.integers(2)) + rng.uniform(-0.2, 0.2)
        pos = _free_spot(rng, rect, 0.5 * math.hypot(along, depth) + 0.05)
        if pos is None:
            return False
        cx, cy = pos
        sx, sy = along, depth
    name = world.name(f.name)
    if f.depth is None:
        solid = Solid.circle(cx, cy, 0.5 * along, 0.0, h, mat, name)
    else:
        solid = Solid.box(cx, cy, sx, sy, yaw, 0.0, h, mat, name)
    k = world.place(solid)
    if k < 0:
        return False
    if f.host:
        hosts.append(_Host(k, cx, cy, sx, sy, yaw, h, 0.5 * along if f.depth is None else None))
    if f.name == "desk" and side >= 0:
        cs = rng.uniform(0.42, 0.5)
        off = rng.uniform(-0.2, 0.2)
        front = {0: (0.0, 1.0), 1: (0.0, -1.0), 2: (1.0, 0.0), 3: (-1.0, 0.0)}[side]
        dist = 0.5 * (sy if side < 2 else sx) + 0.12 + 0.5 * cs
        ccx = cx + front[0] * dist + front[1] * off
        ccy = cy + front[1] * dist + front[0] * off
        world.place(
            Solid.box(
                ccx, ccy, cs, cs, rng.uniform(-0.3, 0.3), 0.0, rng.uniform(0.44, 0.48), "furniture", world.name("chair")
            ),
            within=rect,
        )
    return True


def _top_item(world: _World, rng: np.random.Generator, host: _Host) -> Solid:
    """A small object standing on ``host`` (monitor, books, box), inside its footprint."""
    h = rng.uniform(0.03, 0.35)
    mat = _SMALL_MATERIALS[int(rng.integers(len(_SMALL_MATERIALS)))]
    name = world.name("object")
    round_item = rng.random() < 0.4
    if host.radius is not None or round_item:
        base = host.radius if host.radius is not None else 0.5 * min(host.sx, host.sy)
        ri = rng.uniform(0.03, max(0.035, 0.25 * base))
        if host.radius is None:  # a round object on a rectangular top
            ox = rng.uniform(-1.0, 1.0) * max(0.0, 0.5 * host.sx - ri - 0.03)
            oy = rng.uniform(-1.0, 1.0) * max(0.0, 0.5 * host.sy - ri - 0.03)
            c, s = math.cos(host.yaw), math.sin(host.yaw)
            return Solid.circle(
                host.cx + c * ox - s * oy, host.cy + s * ox + c * oy, ri, host.z_top, host.z_top + h, mat, name
            )
        rho = rng.uniform(0.0, max(0.0, host.radius - ri - 0.03))
        ang = rng.uniform(0.0, 2 * math.pi)
        return Solid.circle(
            host.cx + rho * math.cos(ang), host.cy + rho * math.sin(ang), ri, host.z_top, host.z_top + h, mat, name
        )
    ax = min(rng.uniform(0.05, max(0.06, 0.35 * host.sx)), host.sx - 0.06)
    ay = min(rng.uniform(0.05, max(0.06, 0.35 * host.sy)), host.sy - 0.06)
    ox = rng.uniform(-1.0, 1.0) * max(0.0, 0.5 * (host.sx - ax) - 0.03)
    oy = rng.uniform(-1.0, 1.0) * max(0.0, 0.5 * (host.sy - ay) - 0.03)
    c, s = math.cos(host.yaw), math.sin(host.yaw)
    return Solid.box(
        host.cx + c * ox - s * oy, host.cy + s * ox + c * oy, ax, ay, host.yaw, host.z_top, host.z_top + h, mat, name
    )


def office(
    seed: int,
    *,
    size: Sequence[float] | None = None,
    corridor_width: float | None = None,
    wall_thickness: float | None = None,
    wall_height: float = 2.5,
    door_width: float | None = None,
    glass_fraction: float = 0.2,
    n_furniture: int | None = None,
    n_corridor_items: int | None = None,
    min_solids: int = 0,
    robot_radius: float = 0.3,
) -> Scene:
    """An office floor: rooms on both sides of a central corridor, each entered through a door gap.

    Corridor-wall segments and partitions are glass with probability ``glass_fraction``; some
    partitions have a door to the next room. Furniture (desks with chairs, cabinets, bookshelves, sofas,
    tables, low coffee tables and ottomans of 0.3-0.42 m, plants, bins) is spread over the rooms by area,
    every room getting at least one low item. ``min_solids`` tops the scene up with small floor clutter and
    objects on desks, tables and cabinets (they stand inside their host's footprint).
    """
    rng = _rng(seed)
    r = _positive("robot_radius", robot_radius)
    lx, ly = _size("size", size, (rng.uniform(14.0, 17.0), rng.uniform(11.0, 13.0)), 8.0)
    cw = _positive("corridor_width", _pick(corridor_width, rng.uniform(1.6, 2.2)))
    t = _q(_positive("wall_thickness", _pick(wall_thickness, rng.uniform(0.1, 0.15))))
    height = _positive("wall_height", wall_height)
    glass = _fraction("glass_fraction", glass_fraction)
    min_solids = _count("min_solids", min_solids)
    if cw < 2 * (r + KEEP_MARGIN) + 0.3:
        raise ConfigError(f"corridor_width {cw} m is too narrow for robot_radius {r} m")
    dw_min = max(0.9, 2 * (r + KEEP_MARGIN) + 0.15)
    if door_width is not None and _positive("door_width", door_width) < 0.9:
        raise ConfigError(f"door_width must be at least 0.9 m, got {door_width}")
    yc = 0.5 * ly + rng.uniform(-0.4, 0.4)
    y_lo, y_hi = yc - 0.5 * cw - 0.5 * t, yc + 0.5 * cw + 0.5 * t
    if min(y_lo - 1.5 * t, ly - y_hi - 1.5 * t) < 2.5:
        raise ConfigError(f"office size {lx} x {ly} m leaves no room for rooms beside a {cw} m corridor")
    world = _World((0.0, 0.0, lx, ly), r)
    _outer_walls(world, t, height)

    rooms: list[dict] = []
    for side, wall_y, ry0, ry1 in (("S", y_lo, t, y_lo - 0.5 * t), ("N", y_hi, y_hi + 0.5 * t, ly - t)):
        span = lx - t
        n_rooms = max(2, int(round(span / rng.uniform(3.5, 4.5))))
        widths = rng.uniform(3.0, 5.0, n_rooms)
        xs = 0.5 * t + np.concatenate([[0.0], np.cumsum(widths * (span / widths.sum()))])
        xs[-1] = lx - 0.5 * t
        for k in range(n_rooms):
            rx0, rx1 = xs[k] + 0.5 * t, xs[k + 1] - 0.5 * t
            dw = max(dw_min, _pick(door_width, rng.uniform(0.9, 1.1)))
            u = rng.uniform(rx0 + 0.3 + 0.5 * dw, rx1 - 0.3 - 0.5 * dw)
            mat = "glass" if rng.random() < glass else "wall"
            for a0, a1 in ((xs[k], u - 0.5 * dw), (u + 0.5 * dw, xs[k + 1])):
                world.add_structure(
                    Solid.rect(a0, wall_y - 0.5 * t, a1, wall_y + 0.5 * t, 0.0, height, mat, world.name("wall"))
                )
            if height > DOOR_HEIGHT:
                world.add_structure(
                    Solid.rect(
                        u - 0.5 * dw,
                        wall_y - 0.5 * t,
                        u + 0.5 * dw,
                        wall_y + 0.5 * t,
                        DOOR_HEIGHT,
                        height,
                        "wall",
                        world.name("lintel"),
                    )
                )
            face = ry1 if side == "S" else ry0
            inward = -1.0 if side == "S" else 1.0
            rooms.append({"rect": (rx0, ry0, rx1, ry1), "side": side, "door": u, "entry": (u, face + inward)})
            if k == 0:
                continue
            mat = "glass" if rng.random() < glass else "wall"
            x = xs[k]
            pieces = [(ry0, ry1)]
            if rng.random() < 0.3 and ry1 - ry0 > dw + 0.8:
                v = rng.uniform(ry0 + 0.4 + 0.5 * dw, ry1 - 0.4 - 0.5 * dw)
                pieces = [(ry0, v - 0.5 * dw), (v + 0.5 * dw, ry1)]
                if height > DOOR_HEIGHT:
                    world.add_structure(
                        Solid.rect(
                            x - 0.5 * t,
                            v - 0.5 * dw,
                            x + 0.5 * t,
                            v + 0.5 * dw,
                            DOOR_HEIGHT,
                            height,
                            "wall",
                            world.name("lintel"),
                        )
                    )
            for b0, b1 in pieces:
                world.add_structure(
                    Solid.rect(x - 0.5 * t, b0, x + 0.5 * t, b1, 0.0, height, mat, world.name("partition"))
                )

    south = [rm for rm in rooms if rm["side"] == "S"]
    north = [rm for rm in rooms if rm["side"] == "N"]
    a_rooms, b_rooms = (south, north) if rng.random() < 0.5 else (north, south)
    start_room, goal_room = a_rooms[0], b_rooms[-1]
    world.path([(t + 0.6, yc), (lx - t - 0.6, yc)])
    for rm in rooms:
        world.path([(rm["door"], yc), rm["entry"]])

    def room_center(rm: dict) -> tuple[float, float]:
        rx0, ry0, rx1, ry1 = rm["rect"]
        return (0.5 * (rx0 + rx1), 0.5 * (ry0 + ry1))

    start_c, goal_c = room_center(start_room), room_center(goal_room)
    world.path([start_room["entry"], start_c])
    world.path([goal_room["entry"], goal_c])
    start, goal = _region(*start_c), _region(*goal_c)
    world.keep_rect(start)
    world.keep_rect(goal)

    areas = np.array([(rm["rect"][2] - rm["rect"][0]) * (rm["rect"][3] - rm["rect"][1]) for rm in rooms])
    n_furn = _count("n_furniture", _pick(n_furniture, int(round(areas.sum() * rng.uniform(0.15, 0.25)))))
    share = n_furn * areas / areas.sum()
    counts = np.floor(share).astype(int)
    order = np.argsort(-(share - counts), kind="stable")
    counts[order[: n_furn - int(counts.sum())]] += 1
    weights = [f.weight for f in _FURNITURE]
    hosts: list[_Host] = []
    for rm, count in zip(rooms, counts, strict=True):
        for _ in range(40):  # a low item first, so every room has one
            if _place_furniture(world, rng, _LOW[int(rng.integers(len(_LOW)))], rm["rect"], hosts):
                break
        done = 0
        for _ in range(12 * int(count)):
            if done >= count:
                break
            done += _place_furniture(world, rng, _FURNITURE[_weighted(rng, weights)], rm["rect"], hosts)

    n_corr = _count("n_corridor_items", _pick(n_corridor_items, int(rng.integers(2, 5))))
    done = 0
    for _ in range(20 * n_corr):
        if done >= n_corr:
            break
        rad = rng.uniform(0.14, 0.22)
        x = rng.uniform(t + 0.5, lx - t - 0.5)
        y = yc - 0.5 * cw + 0.03 + rad if rng.random() < 0.5 else yc + 0.5 * cw - 0.03 - rad
        mat, hb = ("bin", rng.uniform(0.5, 0.8)) if rng.random() < 0.5 else ("furniture", rng.uniform(0.8, 1.4))
        done += world.place(Solid.circle(x, y, rad, 0.0, hb, mat, world.name("corridor_item"))) >= 0

    if world.n_solids < min_solids:  # small floor clutter first, then objects on flat tops
        target = (min_solids - world.n_solids) // 4
        done = 0
        for _ in range(2 * target):
            if done >= target:
                break
            rm = rooms[int(rng.integers(len(rooms)))]
            sx, sy = rng.uniform(0.12, 0.35), rng.uniform(0.12, 0.35)
            pos = _free_spot(rng, rm["rect"], 0.5 * math.hypot(sx, sy) + 0.02)
            if pos is None:
                continue
            mat = _SMALL_MATERIALS[int(rng.integers(len(_SMALL_MATERIALS)))]
            hz, name = rng.uniform(0.1, 0.6), world.name("clutter")
            if rng.random() < 0.5:
                item = Solid.circle(pos[0], pos[1], 0.5 * sx, 0.0, hz, mat, name)
            else:
                item = Solid.box(pos[0], pos[1], sx, sy, rng.uniform(0, math.pi), 0.0, hz, mat, name)
            done += world.place(item) >= 0
        k = 0
        while world.n_solids < min_solids:
            if hosts:
                host = hosts[k % len(hosts)]
                world.add_on(host.item, _top_item(world, rng, host))
            else:  # no flat tops: ceiling lights, above the connectivity band
                x, y = rng.uniform(t + 0.5, lx - t - 0.5), rng.uniform(t + 0.5, ly - t - 0.5)
                world.place(
                    Solid.rect(x - 0.3, y - 0.3, x + 0.3, y + 0.3, 2.92, 2.98, "metal", world.name("light")),
                    keep=False,
                    overlap=True,
                )
            k += 1

    params = {
        "size": [lx, ly],
        "corridor_width": cw,
        "wall_thickness": t,
        "wall_height": height,
        "door_width": door_width,
        "glass_fraction": glass,
        "n_furniture": n_furn,
        "n_corridor_items": n_corr,
        "min_solids": min_solids,
        "robot_radius": r,
    }
    return world.finish("office", seed, params, start, goal, _yaw(start_c, start_room["entry"]), max(3.0, height + 0.5))


# ---------------------------------------------------------------------------------------------------------
# hall
# ---------------------------------------------------------------------------------------------------------
def _clutter_item(world: _World, rng: np.random.Generator, x: float, y: float) -> Solid:
    """A random box, bin or low item for halls and staging areas."""
    kind = _weighted(rng, [0.45, 0.3, 0.25])
    if kind == 0:
        return Solid.box(
            x,
            y,
            rng.uniform(0.4, 1.2),
            rng.uniform(0.4, 1.2),
            rng.uniform(0, math.pi),
            0.0,
            rng.uniform(0.5, 1.5),
            "obstacle" if rng.random() < 0.5 else "wood",
            world.name("box"),
        )
    if kind == 1:
        return Solid.circle(x, y, rng.uniform(0.2, 0.3), 0.0, rng.uniform(0.5, 0.9), "bin", world.name("bin"))
    return Solid.box(
        x,
        y,
        rng.uniform(0.3, 0.8),
        rng.uniform(0.3, 0.8),
        rng.uniform(0, math.pi),
        0.0,
        rng.uniform(0.15, 0.4),
        "obstacle",
        world.name("low_item"),
    )


def hall(
    seed: int,
    *,
    size: Sequence[float] | None = None,
    pillar_spacing: float | None = None,
    pillar_shape: str | None = None,
    glass_facade: bool | None = None,
    n_glass: int | None = None,
    n_clutter: int | None = None,
    wall_thickness: float = 0.2,
    wall_height: float = 4.0,
    robot_radius: float = 0.3,
) -> Scene:
    """A large open hall: a regular grid of pillars, glass panes (between pillars or free-standing), an
    optional glass curtain wall on the north side, and clutter (boxes, bins, low items)."""
    rng = _rng(seed)
    r = _positive("robot_radius", robot_radius)
    lx, ly = _size("size", size, (rng.uniform(18.0, 22.0), rng.uniform(14.0, 18.0)), 8.0)
    sp = _positive("pillar_spacing", _pick(pillar_spacing, rng.uniform(4.5, 6.0)))
    shape = _pick(pillar_shape, "circle" if rng.random() < 0.6 else "box")
    if shape not in ("circle", "box"):
        raise ConfigError(f"pillar_shape must be 'circle' or 'box', got {shape!r}")
    facade = bool(_pick(glass_facade, bool(rng.random() < 0.6)))
    n_glass = _count("n_glass", _pick(n_glass, int(rng.integers(2, 6))))
    n_clutter = _count("n_clutter", _pick(n_clutter, int(rng.integers(15, 30))))
    t = _q(_positive("wall_thickness", wall_thickness))
    height = _positive("wall_height", wall_height)
    pillar_size = rng.uniform(0.2, 0.3) if shape == "circle" else rng.uniform(0.4, 0.6)
    mullion = rng.uniform(1.5, 2.5)
    world = _World((0.0, 0.0, lx, ly), r)
    _outer_walls(world, t, height, skip=("N",) if facade else ())
    if facade:
        n_panes = max(2, int(round(lx / mullion)))
        edges = np.linspace(0.0, lx, n_panes + 1)
        for a0, a1 in zip(edges[:-1], edges[1:], strict=True):
            world.add_structure(Solid.rect(a0, ly - t, a1, ly, 0.0, height, "glass", world.name("facade")))
        for x in edges[1:-1]:
            world.add_structure(Solid.rect(x - 0.05, ly - t, x + 0.05, ly, 0.0, height, "metal", world.name("mullion")))

    ncx, nry = max(1, int(round(lx / sp)) - 1), max(1, int(round(ly / sp)) - 1)
    px = [lx * (i + 1) / (ncx + 1) for i in range(ncx)]
    py = [ly * (j + 1) / (nry + 1) for j in range(nry)]
    for y in py:
        for x in px:
            if shape == "circle":
                world.add_structure(Solid.circle(x, y, pillar_size, 0.0, height, "pillar", world.name("pillar")))
            else:
                world.add_structure(
                    Solid.box(x, y, pillar_size, pillar_size, 0.0, 0.0, height, "pillar", world.name("pillar"))
                )

    aisles_y = [ly * (j + 0.5) / (nry + 1) for j in range(nry + 1)]
    gaps_x = [lx * (i + 0.5) / (ncx + 1) for i in range(1, ncx + 1)]
    ys = aisles_y[int(rng.integers(len(aisles_y)))]
    others = [y for y in aisles_y if y != ys] or aisles_y
    yg = others[int(rng.integers(len(others)))]
    xm = gaps_x[int(rng.integers(len(gaps_x)))]
    start_c, goal_c = (t + 1.0, ys), (lx - t - 1.0, yg)
    world.path([start_c, (xm, ys), (xm, yg), goal_c])
    start, goal = _region(*start_c), _region(*goal_c)
    world.keep_rect(start)
    world.keep_rect(goal)

    inner = (t, t, lx - t, ly - t)
    done = 0
    for _ in range(60 * max(1, n_glass)):
        if done >= n_glass:
            break
        pane_t = 0.08
        if rng.random() < 0.5 and len(px) * len(py) > 1:
            i, j = int(rng.integers(len(px))), int(rng.integers(len(py)))
            horizontal = rng.random() < 0.5
            if horizontal and i + 1 < len(px):
                a, b = (px[i], py[j]), (px[i + 1], py[j])
            elif not horizontal and j + 1 < len(py):
                a, b = (px[i], py[j]), (px[i], py[j + 1])
            else:
                continue
            pane = Solid.segment_wall(*a, *b, pane_t, 0.0, height, "glass", world.name("glass"))
            done += world.place(pane, overlap=True, within=inner) >= 0
        else:
            length = rng.uniform(1.5, 4.0)
            x, y = rng.uniform(t + 0.5, lx - t - 0.5), rng.uniform(t + 0.5, ly - t - 0.5)
            yaw = 0.5 * math.pi * int(rng.integers(2))
            pane = Solid.box(x, y, length, pane_t, yaw, 0.0, rng.uniform(2.0, height), "glass", world.name("glass"))
            done += world.place(pane, within=inner) >= 0

    done = 0
    for _ in range(20 * n_clutter):
        if done >= n_clutter:
            break
        x, y = rng.uniform(t + 0.3, lx - t - 0.3), rng.uniform(t + 0.3, ly - t - 0.3)
        done += world.place(_clutter_item(world, rng, x, y), within=inner) >= 0

    params = {
        "size": [lx, ly],
        "pillar_spacing": sp,
        "pillar_shape": shape,
        "glass_facade": facade,
        "n_glass": n_glass,
        "n_clutter": n_clutter,
        "wall_thickness": t,
        "wall_height": height,
        "robot_radius": r,
    }
    return world.finish("hall", seed, params, start, goal, _yaw(start_c, (xm, ys)), height)


# ---------------------------------------------------------------------------------------------------------
# warehouse
# ---------------------------------------------------------------------------------------------------------
def warehouse(
    seed: int,
    *,
    size: Sequence[float] | None = None,
    aisle_width: float | None = None,
    shelf_depth: float | None = None,
    shelf_height: float | None = None,
    n_blocks: int | None = None,
    n_pallets: int | None = None,
    loaded_fraction: float = 0.3,
    n_clutter: int | None = None,
    wall_thickness: float = 0.2,
    wall_height: float = 5.0,
    robot_radius: float = 0.3,
) -> Scene:
    """Shelf rows along x separated by aisles, a staging area in the west, a cross aisle in the east (and
    one in the middle when ``n_blocks`` is 2), pallets (0.12-0.15 m high, some loaded with a crate) against
    the shelves and in the open areas, and a little clutter. Each aisle keeps a lane of at least
    ``2 * robot_radius`` (plus margin) clear of pallets."""
    rng = _rng(seed)
    r = _positive("robot_radius", robot_radius)
    lx, ly = _size("size", size, (rng.uniform(24.0, 30.0), rng.uniform(18.0, 22.0)), 12.0)
    aw = _positive("aisle_width", _pick(aisle_width, rng.uniform(1.8, 2.6)))
    sd = _positive("shelf_depth", _pick(shelf_depth, rng.uniform(1.0, 1.6)))
    sh = _positive("shelf_height", _pick(shelf_height, rng.uniform(1.9, 2.4)))
    nb = _pick(n_blocks, 1 if rng.random() < 0.5 else 2)
    n_pal = _count("n_pallets", _pick(n_pallets, int(rng.integers(10, 20))))
    loaded = _fraction("loaded_fraction", loaded_fraction)
    n_clutter = _count("n_clutter", _pick(n_clutter, int(rng.integers(3, 8))))
    t = _q(_positive("wall_thickness", wall_thickness))
    height = _positive("wall_height", wall_height)
    stage_w, east_w, cross_w = rng.uniform(3.0, 4.5), rng.uniform(2.5, 3.5), rng.uniform(2.5, 3.2)
    if nb not in (1, 2):
        raise ConfigError(f"n_blocks must be 1 or 2, got {nb!r}")
    if aw < max(1.5, 2 * (r + KEEP_MARGIN) + 0.2):
        raise ConfigError(f"aisle_width {aw} m is below 1.5 m or too narrow for robot_radius {r} m")
    avail = ly - 2 * t
    n_rows = int((avail - aw) // (sd + aw))
    x_s0, x_s1 = t + stage_w, lx - t - east_w
    if n_rows < 1 or x_s1 - x_s0 < 4.0 + (cross_w if nb == 2 else 0.0):
        raise ConfigError(f"warehouse size {lx} x {ly} m is too small for its shelves and aisles")
    side_extra = 0.5 * (avail - n_rows * sd - (n_rows + 1) * aw)
    world = _World((0.0, 0.0, lx, ly), r)
    _outer_walls(world, t, height)

    aisles: list[tuple[float, float]] = []
    y = t
    for k in range(n_rows + 1):
        wk = aw + (side_extra if k in (0, n_rows) else 0.0)
        aisles.append((y, y + wk))
        y += wk
        if k < n_rows:
            y += sd
    xm = 0.5 * (x_s0 + x_s1)
    blocks = [(x_s0, x_s1)] if nb == 1 else [(x_s0, xm - 0.5 * cross_w), (xm + 0.5 * cross_w, x_s1)]
    for (_, a1), (b0, _) in zip(aisles[:-1], aisles[1:], strict=True):
        for bx0, bx1 in blocks:
            world.add_structure(Solid.rect(bx0, a1, bx1, b0, 0.0, sh, "shelf", world.name("shelf")))

    x_w, x_e = t + 0.5 * stage_w, lx - t - 0.5 * east_w
    ys, yg = rng.uniform(t + 1.5, ly - t - 1.5), rng.uniform(t + 1.5, ly - t - 1.5)
    lanes: list[tuple[int, float]] = []  # pallet side (+1: top face) and skeleton line per aisle
    for a0, a1 in aisles:
        pside = 1 if rng.random() < 0.5 else -1
        off = min(r + KEEP_MARGIN + 0.1, 0.5 * (a1 - a0))
        line = a0 + off if pside == 1 else a1 - off
        lanes.append((pside, line))
        world.path([(x_w, line), (x_e, line)])
    lines = [line for _, line in lanes]
    world.path([(x_w, min(lines + [ys])), (x_w, max(lines + [ys]))])
    world.path([(x_e, min(lines + [yg])), (x_e, max(lines + [yg]))])
    if nb == 2:
        world.path([(xm, min(lines)), (xm, max(lines))])
    start_c, goal_c = (x_w, ys), (x_e, yg)
    start, goal = _region(*start_c), _region(*goal_c)
    world.keep_rect(start)
    world.keep_rect(goal)

    staging = [(t + 0.2, t + 0.2, x_s0 - 0.2, ly - t - 0.2), (x_s1 + 0.2, t + 0.2, lx - t - 0.2, ly - t - 0.2)]
    placed = 0
    for attempt in range(40 * max(1, n_pal)):
        if placed >= n_pal:
            break
        ph = rng.uniform(0.12, 0.15)
        plen, pdep = (1.2, 0.8) if rng.random() < 0.6 else (0.8, 0.6)
        if rng.random() < 0.2:
            plen, pdep = pdep, plen
        in_aisle = placed < 3 or rng.random() < 0.6
        is_loaded = placed >= 3 and rng.random() < loaded
        if in_aisle and attempt < 30 * max(1, n_pal):
            k = int(rng.integers(len(aisles)))
            a0, a1 = aisles[k]
            pside = lanes[k][0]
            px = rng.uniform(x_s0 + 0.1 + 0.5 * plen, x_s1 - 0.1 - 0.5 * plen)
            py = a1 - 0.05 - 0.5 * pdep if pside == 1 else a0 + 0.05 + 0.5 * pdep
            sx, sy = plen, pdep
        else:
            zone = staging[int(rng.integers(2))]
            spot = _free_spot(rng, zone, 0.5 * math.hypot(plen, pdep))
            if spot is None:
                continue
            px, py = spot
            sx, sy = (plen, pdep) if rng.random() < 0.5 else (pdep, plen)
        k = world.place(
            Solid.rect(
                px - 0.5 * sx, py - 0.5 * sy, px + 0.5 * sx, py + 0.5 * sy, 0.0, ph, "pallet", world.name("pallet")
            )
        )
        if k < 0:
            continue
        placed += 1
        if is_loaded:
            world.add_on(
                k,
                Solid.rect(
                    px - 0.5 * sx + 0.03,
                    py - 0.5 * sy + 0.03,
                    px + 0.5 * sx - 0.03,
                    py + 0.5 * sy - 0.03,
                    ph,
                    ph + rng.uniform(0.4, 1.4),
                    "wood",
                    world.name("crate"),
                ),
            )

    done = 0
    for _ in range(20 * n_clutter):
        if done >= n_clutter:
            break
        zone = staging[int(rng.integers(2))]
        spot = _free_spot(rng, zone, 0.7)
        if spot is None:
            continue
        done += world.place(_clutter_item(world, rng, *spot), within=zone) >= 0

    params = {
        "size": [lx, ly],
        "aisle_width": aw,
        "shelf_depth": sd,
        "shelf_height": sh,
        "n_blocks": nb,
        "n_pallets": n_pal,
        "loaded_fraction": loaded,
        "n_clutter": n_clutter,
        "wall_thickness": t,
        "wall_height": height,
        "robot_radius": r,
    }
    first = (x_w, lines[int(np.argmin([abs(v - ys) for v in lines]))])
    yaw = _yaw(start_c, first) if abs(first[1] - ys) > 1e-6 else 0.0
    return world.finish("warehouse", seed, params, start, goal, yaw, height)


# ---------------------------------------------------------------------------------------------------------
# cluttered (BARN-like)
# ---------------------------------------------------------------------------------------------------------
def cluttered(
    seed: int,
    *,
    size: Sequence[float] = (10.0, 10.0),
    density: float | None = None,
    n_obstacles: int | None = None,
    obstacle_size: Sequence[float] = (0.1, 0.5),
    height_range: Sequence[float] = (0.3, 2.0),
    circle_fraction: float = 0.5,
    low_fraction: float = 0.1,
    n_waypoints: int | None = None,
    wall_thickness: float = 0.1,
    wall_height: float = 1.0,
    robot_radius: float = 0.3,
) -> Scene:
    """An obstacle course in the spirit of BARN: a walled field of random circles and (rotated) boxes.

    ``obstacle_size`` is the range of circle radii and box half-extents; ``density`` the approximate
    fraction of the field covered (it sets the count unless ``n_obstacles`` is given). A meandering lane
    through random waypoints from the west start to the east goal is kept clear; obstacles may overlap.
    ``low_fraction`` of them are 0.1-0.3 m high (seen by a 3D LiDAR only). No ceiling.
    """
    rng = _rng(seed)
    r = _positive("robot_radius", robot_radius)
    lx, ly = _size("size", size, (10.0, 10.0), 4.0)
    dens = _fraction("density", _pick(density, rng.uniform(0.10, 0.25)))
    s_lo, s_hi = (_positive("obstacle_size", v) for v in obstacle_size)
    h_lo, h_hi = (_positive("height_range", v) for v in height_range)
    if s_hi < s_lo or h_hi < h_lo:
        raise ConfigError("obstacle_size and height_range must be (low, high) with high >= low")
    circ = _fraction("circle_fraction", circle_fraction)
    low = _fraction("low_fraction", low_fraction)
    n_wp = _count("n_waypoints", _pick(n_waypoints, int(rng.integers(1, 4))))
    t = _q(_positive("wall_thickness", wall_thickness))
    height = _positive("wall_height", wall_height)
    mean_area = circ * math.pi * (s_lo**2 + s_lo * s_hi + s_hi**2) / 3 + (1 - circ) * (s_lo + s_hi) ** 2
    n_obs = _count("n_obstacles", _pick(n_obstacles, int(round(dens * (lx - 2 * t) * (ly - 2 * t) / mean_area))))
    world = _World((0.0, 0.0, lx, ly), r)
    _outer_walls(world, t, height)

    margin = t + 0.8
    start_c = (t + 1.0, rng.uniform(margin + 0.5, ly - margin - 0.5))
    goal_c = (lx - t - 1.0, rng.uniform(margin + 0.5, ly - margin - 0.5))
    waypoints = [
        (start_c[0] + (goal_c[0] - start_c[0]) * (i + 1) / (n_wp + 1), rng.uniform(margin, ly - margin))
        for i in range(n_wp)
    ]
    world.path([start_c, *waypoints, goal_c])
    start, goal = _region(*start_c), _region(*goal_c)
    world.keep_rect(start)
    world.keep_rect(goal)

    inner = (t, t, lx - t, ly - t)
    done = 0
    for _ in range(10 * n_obs):
        if done >= n_obs:
            break
        x, y = rng.uniform(t, lx - t), rng.uniform(t, ly - t)
        hz = rng.uniform(0.1, 0.3) if rng.random() < low else rng.uniform(h_lo, h_hi)
        name = world.name("obstacle")
        if rng.random() < circ:
            solid = Solid.circle(x, y, rng.uniform(s_lo, s_hi), 0.0, hz, "obstacle", name)
        else:
            solid = Solid.box(
                x,
                y,
                2 * rng.uniform(s_lo, s_hi),
                2 * rng.uniform(s_lo, s_hi),
                rng.uniform(0.0, math.pi),
                0.0,
                hz,
                "obstacle",
                name,
            )
        done += world.place(solid, overlap=True, within=inner) >= 0

    params = {
        "size": [lx, ly],
        "density": dens,
        "n_obstacles": n_obs,
        "obstacle_size": [s_lo, s_hi],
        "height_range": [h_lo, h_hi],
        "circle_fraction": circ,
        "low_fraction": low,
        "n_waypoints": n_wp,
        "wall_thickness": t,
        "wall_height": height,
        "robot_radius": r,
    }
    nxt = waypoints[0] if waypoints else goal_c
    return world.finish("cluttered", seed, params, start, goal, _yaw(start_c, nxt), None)


# ---------------------------------------------------------------------------------------------------------
# maze
# ---------------------------------------------------------------------------------------------------------
def maze(
    seed: int,
    *,
    cells: Sequence[int] | None = None,
    cell_size: float | None = None,
    wall_thickness: float | None = None,
    wall_height: float = 2.5,
    n_clutter: int = 0,
    robot_radius: float = 0.3,
) -> Scene:
    """A perfect maze (recursive backtracker) of ``cells`` = (nx, ny) square cells; start in the
    south-west cell, goal in the north-east one. Collinear wall pieces are merged into long boxes.
    ``n_clutter`` bins may stand anywhere off the solution path (they can close dead ends)."""
    rng = _rng(seed)
    r = _positive("robot_radius", robot_radius)
    nx, ny = _pick(cells, (int(rng.integers(6, 10)), int(rng.integers(5, 8))))
    nx, ny = _count("cells", nx), _count("cells", ny)
    cs = _q(_positive("cell_size", _pick(cell_size, rng.uniform(1.5, 2.0))))
    t = _q(_positive("wall_thickness", _pick(wall_thickness, rng.uniform(0.1, 0.15))))
    height = _positive("wall_height", wall_height)
    n_bins = _count("n_clutter", n_clutter)
    if nx < 2 or ny < 1:
        raise ConfigError(f"maze needs at least 2 x 1 cells, got {nx} x {ny}")
    if cs - t < 2 * (r + KEEP_MARGIN) + 0.2:
        raise ConfigError(f"maze cell_size {cs} m is too small for robot_radius {r} m")
    if cs - t < REGION_SIZE:
        raise ConfigError(f"maze cell_size {cs} m leaves no room for a {REGION_SIZE} m start region")
    east, north = _perfect_maze(nx, ny, rng)
    o = 0.5 * t
    world = _World((0.0, 0.0, _q(nx * cs + t), _q(ny * cs + t)), r)
    for i in range(1, nx):
        x = o + i * cs
        for j0, j1 in _runs(~east[:, i - 1]):
            world.add_structure(
                Solid.rect(x - o, o + j0 * cs - o, x + o, o + j1 * cs + o, 0.0, height, "wall", world.name("wall"))
            )
    for j in range(1, ny):
        y = o + j * cs
        for i0, i1 in _runs(~north[j - 1, :]):
            world.add_structure(
                Solid.rect(o + i0 * cs - o, y - o, o + i1 * cs + o, y + o, 0.0, height, "wall", world.name("wall"))
            )
    _outer_walls(world, t, height)

    def cell_center(c: tuple[int, int]) -> tuple[float, float]:
        return (o + (c[0] + 0.5) * cs, o + (c[1] + 0.5) * cs)

    route = _maze_route(east, north, (0, 0), (nx - 1, ny - 1))
    world.path([cell_center(c) for c in route])
    start_c, goal_c = cell_center(route[0]), cell_center(route[-1])
    start, goal = _region(*start_c), _region(*goal_c)
    world.keep_rect(start)
    world.keep_rect(goal)
    done = 0
    for _ in range(20 * n_bins):
        if done >= n_bins:
            break
        c = (int(rng.integers(nx)), int(rng.integers(ny)))
        cx, cy = cell_center(c)
        lim = 0.5 * (cs - t) - 0.3
        x, y = cx + rng.uniform(-lim, lim), cy + rng.uniform(-lim, lim)
        done += (
            world.place(
                Solid.circle(x, y, rng.uniform(0.15, 0.25), 0.0, rng.uniform(0.5, 0.9), "bin", world.name("bin"))
            )
            >= 0
        )

    params = {
        "cells": [nx, ny],
        "cell_size": cs,
        "wall_thickness": t,
        "wall_height": height,
        "n_clutter": n_bins,
        "robot_radius": r,
    }
    return world.finish("maze", seed, params, start, goal, _yaw(start_c, cell_center(route[1])), max(3.0, height + 0.5))


# ---------------------------------------------------------------------------------------------------------
# registry
# ---------------------------------------------------------------------------------------------------------
# ---------------------------------------------------------------------------------------------------------
# gas station (paper 004, Figure 6)
# ---------------------------------------------------------------------------------------------------------
def gas_station(
    seed: int,
    *,
    size: Sequence[float] | None = None,
    n_island_cols: int | None = None,
    n_island_rows: int | None = None,
    island_length: float | None = None,
    lane_width: float | None = None,
    kiosk_size: Sequence[float] | None = None,
    n_parked: int | None = None,
    n_clutter: int | None = None,
    wall_thickness: float = 0.2,
    wall_height: float = 1.2,
    robot_radius: float = 0.3,
) -> Scene:
    """A fuel-station forecourt: a fenced yard, a kiosk against the north fence, pump islands (a low kerb
    with pumps on it and canopy pillars at its ends; the canopy roof is above any robot) in ``n_island_rows``
    x ``n_island_cols``, open lanes around and between them, parked cars along the east and west fences and
    clutter (bins, sign pylons, an air station). The start is on the south lane at the west side, the goal in
    front of the kiosk door; the route goes through a gap between island columns."""
    rng = _rng(seed)
    r = _positive("robot_radius", robot_radius)
    lx, ly = _size("size", size, (rng.uniform(24.0, 30.0), rng.uniform(18.0, 22.0)), 14.0)
    n_cols = _count("n_island_cols", _pick(n_island_cols, int(rng.integers(2, 4))))
    n_rows = _count("n_island_rows", _pick(n_island_rows, int(rng.integers(1, 3))))
    if n_cols < 1 or n_rows < 1:
        raise ConfigError("gas_station needs at least one island row and column")
    L = _q(_positive("island_length", _pick(island_length, rng.uniform(4.0, 5.5))))
    lane = _q(_positive("lane_width", _pick(lane_width, rng.uniform(3.5, 4.5))))
    kx, ky = _size("kiosk_size", kiosk_size, (rng.uniform(7.0, 10.0), rng.uniform(4.0, 5.5)), 2.0)
    n_parked = _count("n_parked", _pick(n_parked, int(rng.integers(2, 6))))
    n_clutter = _count("n_clutter", _pick(n_clutter, int(rng.integers(6, 14))))
    t = _q(_positive("wall_thickness", wall_thickness))
    height = _positive("wall_height", wall_height)
    kiosk_dx = rng.uniform(-0.2, 0.2)
    iw = 1.2  # island (kerb) width
    gap = _q(max(lane, 2.0 * r + 1.0))  # between island columns
    W = n_cols * L + (n_cols - 1) * gap
    H = n_rows * iw + (n_rows - 1) * lane
    need_x, need_y = W + 2 * (lane + 2.0) + 2 * t, H + ky + 2 * lane + 3.0 + 2 * t
    if size is None:  # the drawn size grows to fit the drawn layout
        lx, ly = max(lx, _q(need_x + 0.05)), max(ly, _q(need_y + 0.05))
    if lx < need_x or ly < need_y:
        raise ConfigError(
            f"gas_station: size {lx} x {ly} is too small for {n_rows} x {n_cols} islands, lanes of {lane} m and a "
            f"kiosk {ky} m deep (needs at least {need_x:.2f} x {need_y:.2f})"
        )
    world = _World((0.0, 0.0, lx, ly), r)
    _outer_walls(world, t, height)
    # kiosk against the north fence
    kcx = _q(min(max(lx * (0.5 + kiosk_dx), t + 0.5 * kx + 0.5), lx - t - 0.5 * kx - 0.5))
    world.add_structure(Solid.rect(kcx - 0.5 * kx, ly - t - ky, kcx + 0.5 * kx, ly - t, 0.0, 3.0, "wall", "kiosk"))
    # pump islands: the block of islands is centred in x, its south edge a lane (+1 m) above the south fence
    x0 = _q(0.5 * (lx - W))
    y_south = t + lane + 1.0
    y_north_free = ly - t - ky - lane  # the lane in front of the kiosk stays clear
    y0 = _q(y_south + 0.5 * max(0.0, (y_north_free - y_south) - H) * rng.uniform(0.3, 0.7))
    canopy_h = 4.5
    rows_y = [y0 + j * (iw + lane) + 0.5 * iw for j in range(n_rows)]
    cols_x = [x0 + i * (L + gap) + 0.5 * L for i in range(n_cols)]
    for j, cy in enumerate(rows_y):
        for i, cx in enumerate(cols_x):
            tag = f"{j}_{i}"
            world.add_structure(Solid.box(cx, cy, L, iw, 0.0, 0.0, 0.2, "obstacle", f"island_{tag}"))
            for k, off in enumerate((-0.22, 0.22)):
                world.add_structure(Solid.box(cx + off * L, cy, 0.8, 0.6, 0.0, 0.2, 1.8, "metal", f"pump_{tag}_{k}"))
            for k, end in enumerate((-0.5, 0.5)):
                world.add_structure(
                    Solid.circle(cx + end * (L - 0.5), cy, 0.18, 0.0, canopy_h, "pillar", f"canopy_pillar_{tag}_{k}")
                )
    world.add_structure(
        Solid.rect(x0 - 1.0, y0 - 1.5, x0 + W + 1.0, y0 + H + 1.5, canopy_h, canopy_h + 0.4, "metal", "canopy")
    )
    # route: south lane from the west, north through a gap between island columns, to the kiosk door
    ys = _q(t + 0.5 * (lane + 1.0))
    start_c = (t + 1.2, ys)
    if n_cols > 1:
        k = int(rng.integers(n_cols - 1))
        xg = x0 + (k + 1) * (L + gap) - 0.5 * gap
    else:
        xg = x0 + W + 0.5 * lane + 1.0 if rng.random() < 0.5 else x0 - 0.5 * lane - 1.0
    goal_c = (_q(kcx), _q(ly - t - ky - 1.2))
    yk = goal_c[1]
    world.path([start_c, (xg, ys), (xg, yk), goal_c])
    # the open lanes stay open: the loop around the islands and the lanes between rows
    xw, xe = x0 - 0.5 * lane - 1.0, x0 + W + 0.5 * lane + 1.0
    world.path([(xw, ys), (xe, ys), (xe, yk), (xw, yk), (xw, ys)])
    for j in range(n_rows - 1):
        yl = rows_y[j] + 0.5 * (iw + lane)
        world.path([(xw, yl), (xe, yl)])
    start, goal = _region(*start_c), _region(*goal_c)
    world.keep_rect(start)
    world.keep_rect(goal)
    inner = (t, t, lx - t, ly - t)
    # parked cars along the east and west fences, nose to the fence
    done = 0
    for _ in range(30 * max(1, n_parked)):
        if done >= n_parked:
            break
        east = rng.random() < 0.5
        cl, cw = rng.uniform(4.2, 4.8), rng.uniform(1.7, 1.9)
        cx = lx - t - 0.3 - 0.5 * cl if east else t + 0.3 + 0.5 * cl
        cy = rng.uniform(t + 1.0, ly - t - 1.0)
        car = Solid.box(cx, cy, cl, cw, 0.0, 0.0, rng.uniform(1.4, 1.6), "metal", world.name("parked_car"))
        done += world.place(car, within=inner) >= 0
    done = 0
    for _ in range(25 * max(1, n_clutter)):
        if done >= n_clutter:
            break
        x, y = rng.uniform(t + 0.4, lx - t - 0.4), rng.uniform(t + 0.4, ly - t - 0.4)
        kind = _weighted(rng, (0.45, 0.25, 0.15, 0.15))
        if kind == 0:
            s = Solid.circle(x, y, rng.uniform(0.25, 0.35), 0.0, rng.uniform(0.8, 1.1), "bin", world.name("bin"))
        elif kind == 1:
            s = Solid.box(x, y, rng.uniform(1.0, 1.6), 0.4, 0.5 * math.pi * int(rng.integers(2)), 0.0, 3.0, "metal",
                          world.name("sign"))  # fmt: skip
        elif kind == 2:
            s = Solid.box(x, y, 0.6, 0.5, 0.0, 0.0, 1.4, "metal", world.name("air_station"))
        else:
            s = _clutter_item(world, rng, x, y)
        done += world.place(s, within=inner) >= 0
    params = {
        "size": [lx, ly],
        "n_island_cols": n_cols,
        "n_island_rows": n_rows,
        "island_length": L,
        "lane_width": lane,
        "kiosk_size": [kx, ky],
        "n_parked": n_parked,
        "n_clutter": n_clutter,
        "wall_thickness": t,
        "wall_height": height,
        "robot_radius": r,
    }
    return world.finish("gas_station", seed, params, start, goal, 0.0, None)


# ---------------------------------------------------------------------------------------------------------
# narrow road (paper 004, Figure 7)
# ---------------------------------------------------------------------------------------------------------
def narrow_road(
    seed: int,
    *,
    width: float | None = None,
    n_bends: int | None = None,
    segment_length: Sequence[float] | None = None,
    n_parked: int | None = None,
    wall_thickness: float = 0.15,
    wall_height: float = 2.0,
    robot_radius: float = 0.3,
) -> Scene:
    """A long narrow road between walls (fences, house fronts): ``n_bends`` right-angle bends alternating
    between the long eastward legs and shorter northward or southward ones, and parked obstacles (cars where
    the road is wide enough, otherwise motorbikes, bins and pallets) against the walls, each leaving the
    centre line passable. Start at the west end, goal at the east end."""
    rng = _rng(seed)
    r = _positive("robot_radius", robot_radius)
    w = _q(_positive("width", _pick(width, rng.uniform(2.4, 3.6))))
    if w < 2.0 * r + 0.4:
        raise ConfigError(f"narrow_road: width {w} m leaves no room for a robot of radius {r} m")
    n_bends = _count("n_bends", _pick(n_bends, int(rng.integers(2, 5))))
    seg = segment_length if segment_length is not None else (8.0, 14.0)
    if len(seg) != 2 or not 0 < float(seg[0]) <= float(seg[1]):
        raise ConfigError(f"segment_length must be (min, max) with 0 < min <= max, got {seg!r}")
    s_lo, s_hi = max(float(seg[0]), w + 1.0), max(float(seg[1]), w + 1.0)
    n_parked = _count("n_parked", _pick(n_parked, int(rng.integers(4, 10))))
    t = _q(_positive("wall_thickness", wall_thickness))
    height = _positive("wall_height", wall_height)
    # centre line: E, (N|S), E, (N|S), ..., E
    side = 1.0 if rng.random() < 0.5 else -1.0
    # legs alternate east / vertical, n_bends + 1 legs in all
    pts = [(0.0, 0.0)]
    x, y = 0.0, 0.0
    for k in range(n_bends + 1):
        if k % 2 == 0:
            x += _q(rng.uniform(s_lo, s_hi))
        else:
            y += side * _q(rng.uniform(0.6 * s_lo, 0.8 * s_hi))
            side = -side if rng.random() < 0.5 else side
        pts.append((x, y))
    P = np.asarray(pts, float)
    margin = 0.5 * w + t
    ox, oy = margin - P[:, 0].min(), margin - P[:, 1].min()
    P = P + [ox, oy]
    lx, ly = _q(P[:, 0].max() + margin), _q(P[:, 1].max() + margin)
    world = _World((0.0, 0.0, lx, ly), r)
    # walls: every leg's two sides; at a bend the outer wall runs on to close the corner and the inner one
    # stops where the next (previous) leg begins; the road ends are capped
    h = 0.5 * w
    dirs = [(P[k + 1] - P[k]) / np.hypot(*(P[k + 1] - P[k])) for k in range(len(P) - 1)]
    for k in range(len(P) - 1):
        a, b, d = P[k], P[k + 1], dirs[k]
        n = np.array([-d[1], d[0]])
        for sgn in (-1.0, 1.0):
            side = sgn * n
            ext_a = 0.0 if k == 0 else (-h if float(side @ dirs[k - 1]) < 0 else h + t)
            ext_b = 0.0 if k == len(P) - 2 else (-h if float(side @ dirs[k + 1]) > 0 else h + t)
            off = (h + 0.5 * t) * side
            p0 = a - d * ext_a + off
            p1 = b + d * ext_b + off
            lo = np.minimum(p0, p1) - 0.5 * t * np.abs(n)
            hi = np.maximum(p0, p1) + 0.5 * t * np.abs(n)
            lo, hi = np.maximum(lo, 0.0), np.minimum(hi, [lx, ly])
            world.add_structure(Solid.rect(lo[0], lo[1], hi[0], hi[1], 0.0, height, "wall", world.name("road_wall")))
    for end, nxt in ((P[0], P[1]), (P[-1], P[-2])):
        d = (nxt - end) / np.hypot(*(nxt - end))
        n = np.array([-d[1], d[0]])
        c = end - d * 0.5 * t
        p0, p1 = c - n * (h + t), c + n * (h + t)
        lo = np.maximum(np.minimum(p0, p1) - 0.5 * t * np.abs(d), 0.0)
        hi = np.minimum(np.maximum(p0, p1) + 0.5 * t * np.abs(d), [lx, ly])
        world.add_structure(Solid.rect(lo[0], lo[1], hi[0], hi[1], 0.0, height, "wall", world.name("road_end")))
    d0 = (P[1] - P[0]) / np.hypot(*(P[1] - P[0]))
    d1 = (P[-1] - P[-2]) / np.hypot(*(P[-1] - P[-2]))
    start_c = (float(P[0, 0] + d0[0] * 1.0), float(P[0, 1] + d0[1] * 1.0))
    goal_c = (float(P[-1, 0] - d1[0] * 1.0), float(P[-1, 1] - d1[1] * 1.0))
    world.path([start_c, *[tuple(p) for p in P[1:-1]], goal_c])
    start, goal = _region(*start_c, size=min(REGION_SIZE, w - 0.2)), _region(*goal_c, size=min(REGION_SIZE, w - 0.2))
    world.keep_rect(start)
    world.keep_rect(goal)
    # parked obstacles flush with a wall, never closer than robot_radius + margin to the centre line
    room = h - r - KEEP_MARGIN - 0.05
    done = 0
    for _ in range(40 * max(1, n_parked)):
        if done >= n_parked or room <= 0.2:
            break
        k = int(rng.integers(len(P) - 1))
        a, b = P[k], P[k + 1]
        L = float(np.hypot(*(b - a)))
        d = (b - a) / L
        n = np.array([-d[1], d[0]])
        kind = _weighted(rng, (0.4, 0.25, 0.2, 0.15))
        if kind == 0 and room >= 1.6:
            depth, length, hz, mat, name = rng.uniform(1.6, min(1.9, room)), rng.uniform(3.8, 4.6), 1.5, "metal", "car"
        elif kind <= 1:
            depth, length, hz, mat, name = rng.uniform(0.6, min(0.8, room)), rng.uniform(1.8, 2.2), 1.1, "metal", "bike"
        elif kind == 2:
            depth = min(0.6, room)
            length, hz, mat, name = depth, 1.0, "bin", "bin"
        else:
            depth = rng.uniform(min(0.8, room) * 0.7, min(1.2, room))
            length, hz, mat, name = rng.uniform(0.8, 1.2), 0.15, "pallet", "pallet"
        s_along = rng.uniform(0.5 * length + 0.5, L - 0.5 * length - 0.5) if L > length + 1.0 else None
        if s_along is None:
            continue
        sgn = 1.0 if rng.random() < 0.5 else -1.0
        c = a + d * s_along + sgn * n * (h - 0.5 * depth - 0.02)
        yaw = math.atan2(d[1], d[0])
        solid = Solid.box(float(c[0]), float(c[1]), length, depth, yaw, 0.0, hz, mat, world.name(f"parked_{name}"))
        done += world.place(solid) >= 0
    params = {
        "width": w,
        "n_bends": n_bends,
        "segment_length": [s_lo, s_hi],
        "n_parked": n_parked,
        "wall_thickness": t,
        "wall_height": height,
        "robot_radius": r,
    }
    return world.finish("narrow_road", seed, params, start, goal, _yaw(start_c, tuple(P[1])), None)


GENERATORS: dict[str, Callable[..., Scene]] = {
    "corridor": corridor,
    "office": office,
    "hall": hall,
    "warehouse": warehouse,
    "cluttered": cluttered,
    "maze": maze,
    "gas_station": gas_station,
    "narrow_road": narrow_road,
}


def generate(kind: str, seed: int, **params: Any) -> Scene:
    """Generate a world of ``kind`` (a key of :data:`GENERATORS`) from ``seed`` and keyword params.

    Every kind also takes ``min_height`` (m, default none): floor-standing solids lower than this are removed after
    generation — the rest of the world is the same solid for solid — e.g. 0.45 for a sensor that cannot see low
    clutter near the robot (a VLP-16 at 0.6 m loses a 0.4 m box within 0.75 m); ``meta["removed_low"]`` counts them.
    """
    fn = GENERATORS.get(kind)
    if fn is None:
        raise ConfigError(f"unknown world kind {kind!r}; known kinds: {', '.join(GENERATORS)}")
    params = dict(params)
    min_height = params.pop("min_height", None)
    names = [p for p in inspect.signature(fn).parameters if p != "seed"]
    unknown = [k for k in params if k not in names]
    if unknown:
        known = ", ".join([*names, "min_height"])
        raise ConfigError(f"{kind}: unknown parameter(s) {', '.join(unknown)}; known: {known}")
    scene = fn(seed, **params)
    if min_height is not None:
        h = float(min_height)
        if not (math.isfinite(h) and h >= 0):
            raise ConfigError(f"{kind}: min_height must be a finite number >= 0, got {min_height!r}")
        g = scene.ground_z
        low = [s for s in scene.solids if s.z_min <= g + 1e-6 and s.z_max - g < h]
        if low:
            ids = {id(s) for s in low}
            scene.solids = [s for s in scene.solids if id(s) not in ids]
            scene._version += 1
        scene.meta = {**scene.meta, "removed_low": len(low), "min_height": h}
    return scene


def is_connected(scene: Scene, robot_radius: float = 0.3, mode: str = "center") -> bool:
    """The connectivity guarantee of this module, checked on any scene with a start and a goal."""
    if scene.start is None or scene.goal is None:
        raise ConfigError("is_connected needs a scene with start and goal regions")
    grid = rasterize(scene, CONNECTIVITY_RESOLUTION, CONNECTIVITY_BAND, mode=mode).inflate(robot_radius)
    return grid.connected(scene.start.center, scene.goal.center)
