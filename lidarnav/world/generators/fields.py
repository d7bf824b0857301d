"""The ``cluttered`` kind: a BARN-like field of circles and boxes at a covered-area density."""

from __future__ import annotations

import math
from collections.abc import Sequence

from lidarnav.errors import ConfigError
from lidarnav.world.generators._common import (
    _count,
    _fraction,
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
