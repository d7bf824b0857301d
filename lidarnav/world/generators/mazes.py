"""The ``maze`` kind: a perfect maze (recursive backtracker) with an optional clutter."""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence

import numpy as np

from lidarnav.errors import ConfigError, GeometryError
from lidarnav.world.generators._common import (
    KEEP_MARGIN,
    REGION_SIZE,
    _count,
    _outer_walls,
    _pick,
    _positive,
    _q,
    _region,
    _rng,
    _runs,
    _World,
    _yaw,
)
from lidarnav.world.scene import Scene, Solid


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
