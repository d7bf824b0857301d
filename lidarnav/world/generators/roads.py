"""The ``narrow_road`` kind: a long walled road with right-angle bends (paper 004, Fig. 7)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.world.generators._common import (
    KEEP_MARGIN,
    REGION_SIZE,
    _count,
    _pick,
    _positive,
    _q,
    _region,
    _rng,
    _weighted,
    _World,
    _yaw,
)
from lidarnav.world.scene import Scene, Solid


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
