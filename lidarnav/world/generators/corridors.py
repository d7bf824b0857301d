"""The ``corridor`` kind: straight, L, T, U and network layouts with doors, closets and wall clutter."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.world.generators._common import (
    _CORRIDOR_LAYOUTS,
    DOOR_HEIGHT,
    KEEP_MARGIN,
    _count,
    _fraction,
    _outer_walls,
    _pick,
    _positive,
    _q,
    _region,
    _rng,
    _runs,
    _weighted,
    _World,
    _yaw,
)
from lidarnav.world.generators.mazes import _perfect_maze
from lidarnav.world.scene import Scene, Solid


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
