"""The ``gas_station`` kind: a fuel-station forecourt (paper 004, Fig. 6)."""

from __future__ import annotations

import math
from collections.abc import Sequence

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
    _weighted,
    _World,
)
from lidarnav.world.scene import Scene, Solid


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
