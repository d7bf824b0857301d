"""The ``hall`` kind: a large hall with pillars, glass panes or facade and floor clutter."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.world.generators._common import (
    _clutter_item,
    _count,
    _outer_walls,
    _pick,
    _positive,
    _q,
    _region,
    _rng,
    _size,
    _World,
    _yaw,
)
from lidarnav.world.scene import Scene, Solid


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
