"""The ``warehouse`` kind: shelf blocks and aisles, pallets (loaded or not), clutter."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.world.generators._common import (
    KEEP_MARGIN,
    _clutter_item,
    _count,
    _fraction,
    _free_spot,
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
