"""The ``office`` kind: rooms off a corridor, furniture, glass partitions, objects on desks."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.world.generators._common import (
    _FURNITURE,
    _LOW,
    _SMALL_MATERIALS,
    DOOR_HEIGHT,
    KEEP_MARGIN,
    _count,
    _fraction,
    _free_spot,
    _Host,
    _outer_walls,
    _pick,
    _place_furniture,
    _positive,
    _q,
    _region,
    _rng,
    _size,
    _top_item,
    _weighted,
    _World,
    _yaw,
)
from lidarnav.world.scene import Scene, Solid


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
