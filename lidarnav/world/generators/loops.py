"""The ``corridor_loop`` kind: one closed corridor round a building floor (paper 002's test bed).

The floor is a rectangle of ``tiles`` (nx, ny) tiles of size ``width + wall_thickness`` with up to ``notches``
rectangular corners cut away (each notch adds a turn the other way, so a lap has left and right turns); the
corridor is the one-tile ring along the floor's boundary, walled on both sides like the ``corridor`` kind (the
same tile-edge walls), so its clear width is ``width`` everywhere. Door panels (flush with the walls, 4 cm deep,
a visual cue for the camera, the geometry of a wall) and bins against the walls (never within ``robot_radius``
plus margin of the centre line) furnish it.

``scene.meta["loop"]`` is the centre line, the tile centres in counter-clockwise order (a closed polyline, first
point = the start region's centre); the start yaw points counter-clockwise along it and the goal region is the
ring tile half a lap away (the connectivity check of every kind). A demonstrator follows the centre line; the
evaluation measures laps along it (:mod:`lidarnav.learning.fusion.data`).
"""

from __future__ import annotations

import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.world.generators._common import _count, _outer_walls, _pick, _positive, _q, _region, _rng, _World, _yaw
from lidarnav.world.generators.corridors import _tile_runs
from lidarnav.world.scene import Scene, Solid

__all__ = ["corridor_loop", "loop_ring"]


def loop_ring(mask: np.ndarray) -> list[tuple[int, int]] | None:
    """The boundary ring of a floor ``mask`` (rows = y) as tile (x, y) in counter-clockwise order, or None when
    the ring is not one simple 4-connected cycle (a notch that makes the floor too thin)."""
    ny, nx = mask.shape
    pad = np.pad(mask, 1)
    ring = np.zeros_like(mask)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            ring |= mask & ~pad[1 + dy : 1 + dy + ny, 1 + dx : 1 + dx + nx]
    cells = {(int(x), int(y)) for y, x in np.argwhere(ring)}
    if not cells:
        return None
    nbrs = {c: [(c[0] + dx, c[1] + dy) for dx, dy in ((1, 0), (0, 1), (-1, 0), (0, -1))] for c in cells}
    nbrs = {c: [n for n in v if n in cells] for c, v in nbrs.items()}
    if any(len(v) != 2 for v in nbrs.values()):
        return None
    start = min(cells, key=lambda c: (c[1], c[0]))
    order, prev, cur = [start], None, start
    while True:
        nxt = nbrs[cur][0] if nbrs[cur][0] != prev else nbrs[cur][1]
        if nxt == start:
            break
        order.append(nxt)
        prev, cur = cur, nxt
        if len(order) > len(cells):
            return None
    if len(order) != len(cells):
        return None
    xs, ys = np.array([c[0] for c in order], float), np.array([c[1] for c in order], float)
    if float(np.sum(xs * np.roll(ys, -1) - np.roll(xs, -1) * ys)) < 0:
        order = [order[0], *order[:0:-1]]
    return order


def corridor_loop(
    seed: int,
    *,
    width: float | None = None,
    wall_thickness: float | None = None,
    wall_height: float = 2.5,
    tiles: tuple[int, int] | None = None,
    notches: int | None = None,
    n_doors: int | None = None,
    n_clutter: int | None = None,
    width_range: tuple[float, float] = (1.6, 2.4),
    tiles_range: tuple[int, int] = (5, 8),
    robot_radius: float = 0.3,
) -> Scene:
    """A closed corridor loop round a rectangular floor with corner notches, door panels and bins."""
    rng = _rng(seed)
    r = _positive("robot_radius", robot_radius)
    lo, hi = float(width_range[0]), float(width_range[1])
    w = _q(_positive("width", _pick(width, rng.uniform(lo, hi))))
    t = _q(_positive("wall_thickness", _pick(wall_thickness, rng.uniform(0.1, 0.15))))
    height = _positive("wall_height", wall_height)
    if w < 2 * (r + 0.1) + 0.2:
        raise ConfigError(f"corridor_loop width {w} m is too narrow for robot_radius {r} m")
    a, b = int(tiles_range[0]), int(tiles_range[1])
    drawn_tiles = (int(rng.integers(a, b + 1)), int(rng.integers(a, b + 1)))
    nx, ny = (int(v) for v in _pick(tiles, drawn_tiles))
    if nx < 3 or ny < 3:
        raise ConfigError(f"corridor_loop tiles must be >= 3 x 3, got {nx} x {ny}")
    n_notch = _count("notches", _pick(notches, int(rng.integers(0, 3))))
    mask = np.ones((ny, nx), bool)
    corners = [int(c) for c in rng.permutation(4)]
    made = 0
    for k in range(4 * max(n_notch, 1)):
        if made >= n_notch:
            break
        c = corners[k % 4]
        dx, dy = int(rng.integers(1, max(2, nx - 3))), int(rng.integers(1, max(2, ny - 3)))
        trial = mask.copy()
        xs = slice(0, dx) if c in (0, 3) else slice(nx - dx, nx)
        ys = slice(0, dy) if c in (0, 1) else slice(ny - dy, ny)
        trial[ys, xs] = False
        if loop_ring(trial) is not None and trial.sum() >= 9:
            mask = trial
            made += 1
    ring = loop_ring(mask)
    if ring is None:  # pragma: no cover - the plain rectangle is always a ring
        raise ConfigError(f"corridor_loop (seed {seed}): no loop for tiles {nx} x {ny}")
    free = np.zeros((ny + 2, nx + 2), bool)
    for x, y in ring:
        free[y + 1, x + 1] = True
    s = w + t
    o = 0.5 * t
    world = _World((0.0, 0.0, _q((nx + 2) * s + t), _q((ny + 2) * s + t)), r)

    def center(x: int, y: int) -> tuple[float, float]:
        return (o + (x + 1.5) * s, o + (y + 1.5) * s)

    runs = _tile_runs(free, o, s)
    for run in runs:
        world.add_structure(
            Solid.rect(
                *run.rect(-0.5 * t, run.length + 0.5 * t, -0.5 * t, 0.5 * t), 0.0, height, "wall", world.name("wall")
            )
        )
    _outer_walls(world, t, height)
    pts = [center(*c) for c in ring]
    world.path([*pts, pts[0]])
    start, goal = _region(*pts[0]), _region(*pts[len(pts) // 2])
    world.keep_rect(start)
    world.keep_rect(goal)

    total = sum(run.length for run in runs)
    n_d = _count("n_doors", _pick(n_doors, int(round(total / rng.uniform(4.0, 7.0)))))
    n_bins = _count("n_clutter", _pick(n_clutter, int(rng.integers(len(ring) // 3, len(ring) // 2 + 2))))
    placed = 0
    for _ in range(20 * n_d):
        if placed >= n_d:
            break
        run = runs[int(rng.integers(len(runs)))]
        dw = rng.uniform(0.9, 1.1)
        if run.length < dw + 0.4:
            continue
        u = rng.uniform(0.5 * dw + 0.2, run.length - 0.5 * dw - 0.2)
        door = Solid.rect(
            *run.rect(u - 0.5 * dw, u + 0.5 * dw, 0.5 * t, 0.5 * t + 0.04), 0.0, 2.1, "door", world.name("door")
        )
        if world.place(door, keep=False) >= 0:
            placed += 1
    max_depth = max(0.2, min(0.5, 0.5 * w - r - 0.15))
    placed = 0
    for _ in range(20 * n_bins):
        if placed >= n_bins:
            break
        run = runs[int(rng.integers(len(runs)))]
        rad = rng.uniform(0.12, max(0.13, 0.5 * max_depth))
        if run.length < 2 * rad + 0.4:
            continue
        u = rng.uniform(rad + 0.2, run.length - rad - 0.2)
        bx0, by0, bx1, by1 = run.rect(u - rad, u + rad, 0.5 * t + 0.06, 0.5 * t + 0.06 + 2 * rad)
        hb = rng.uniform(0.5, 0.9)
        if world.place(Solid.circle(0.5 * (bx0 + bx1), 0.5 * (by0 + by1), rad, 0.0, hb, "bin", world.name("bin"))) >= 0:
            placed += 1
    params = {
        "width": w,
        "wall_thickness": t,
        "wall_height": height,
        "tiles": [nx, ny],
        "notches": made,
        "n_doors": n_d,
        "n_clutter": n_bins,
        "width_range": [lo, hi],
        "tiles_range": [a, b],
        "robot_radius": r,
    }
    scene = world.finish("corridor_loop", seed, params, start, goal, _yaw(pts[0], pts[1]), max(3.0, height + 0.5))
    scene.meta["loop"] = [[float(x), float(y)] for x, y in pts]
    return scene
