"""Shared pieces of the world generators: constants of the connectivity guarantee, knob validation, the
``_World`` builder (solids, skeleton, connectivity repair) and the furniture and clutter catalogues."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import ndimage

from lidarnav.errors import ConfigError, GeometryError
from lidarnav.world.grid import OccupancyGrid
from lidarnav.world.scene import Region, Scene, Solid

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
