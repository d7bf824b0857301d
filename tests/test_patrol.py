"""Patrol on the built map (eval/patrol.py, issue 22): route files checked against the map, auto routes in free
space, a short patrol end to end (slow)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from lidarnav.errors import ConfigError, WorldFileError
from lidarnav.eval.patrol import PatrolConfig, auto_route, load_map_dir, load_route
from lidarnav.world.grid import OccupancyGrid


def grid_map():
    """A 10 x 8 m map at 0.1 m: walls around, a shelf block, an unknown strip on the east side."""
    occ = np.zeros((80, 100), bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    occ[30:50, 40:60] = True  # shelf x 4..6, y 3..5
    unknown = np.zeros_like(occ)
    unknown[:, 85:99] = True  # x 8.5..9.9 never seen
    return OccupancyGrid(occ, 0.1, (0.0, 0.0)), unknown


def write(tmp_path, text: str):
    p = tmp_path / "route.yaml"
    p.write_text(text)
    return p


def test_route_file_points_are_checked_against_the_map(tmp_path):
    grid, unk = grid_map()
    pts = load_route(
        write(tmp_path, "points:\n  - {name: dock, x: 1.5, y: 1.5, yaw: 3.14}\n  - [7.0, 6.5]\n"), grid, unk, 0.3
    )
    assert [p.name for p in pts] == ["dock", "P1"] and pts[1].yaw == 0.0 and math.isclose(pts[0].yaw, 3.14)
    cases = {
        "  - {name: A, x: 1.5, y: 1.5}\n  - {name: shelf, x: 5.0, y: 4.0}\n": "point 1 'shelf'.*inside an obstacle",
        "  - {name: far, x: 20.0, y: 1.0}\n": "point 0 'far'.*off the map",
        "  - {name: east, x: 9.0, y: 4.0}\n": "point 0 'east'.*unknown cell",
        "  - {name: tight, x: 3.85, y: 4.0}\n": "point 0 'tight'.*obstacle's reach",
        "  - {name: nox, y: 4.0}\n": "point 0 'nox'.*needs x and y",
        "  - {name: nan, x: .nan, y: 4.0}\n": "point 0 'nan' x must be a finite number",
    }
    for body, pattern in cases.items():
        with pytest.raises(ConfigError, match=pattern):
            load_route(write(tmp_path, "points:\n" + body), grid, unk, 0.3)
    with pytest.raises(WorldFileError, match="points"):
        load_route(write(tmp_path, "points: 3\n"), grid, unk, 0.3)
    with pytest.raises(WorldFileError, match="YAML"):
        load_route(write(tmp_path, "points: [unclosed\n"), grid, unk, 0.3)
    with pytest.raises(ConfigError, match="does not exist"):
        load_route(tmp_path / "nope.yaml", grid, unk, 0.3)


def test_auto_route_picks_separated_points_in_known_free_space():
    grid, unk = grid_map()
    a = auto_route(grid, unk, (1.5, 1.5), n=5, seed=3, clearance=0.3, min_separation=2.0)
    b = auto_route(grid, unk, (1.5, 1.5), n=5, seed=3, clearance=0.3, min_separation=2.0)
    assert a == b and len(a) == 5
    # every point passes the route check with margin, and they are spread out
    for p in a:
        assert not (4.0 - 0.55 < p.x < 6.0 + 0.55 and 3.0 - 0.55 < p.y < 5.0 + 0.55)
        assert 0.55 <= p.x <= 8.5 - 0.55 and 0.55 <= p.y <= 8.0 - 0.55  # off walls and the unknown strip
    xy = np.array([(p.x, p.y) for p in a] + [(1.5, 1.5)])
    d = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1))
    assert d[np.triu_indices(len(xy), 1)].min() >= 2.0
    with pytest.raises(ConfigError, match="only"):
        auto_route(grid, unk, (1.5, 1.5), n=40, seed=3, clearance=0.3, min_separation=2.0)
    with pytest.raises(ConfigError, match="start"):
        auto_route(grid, unk, (5.0, 4.0), n=2, seed=3)


def test_map_dir_errors(tmp_path):
    with pytest.raises(ConfigError, match="no map.yaml"):
        load_map_dir(tmp_path)
    (tmp_path / "map.yaml").write_text("image: map.pgm\nresolution: -1\norigin: [0, 0, 0]\n")
    with pytest.raises(WorldFileError, match="resolution"):
        load_map_dir(tmp_path)
    with pytest.raises(ConfigError, match="planner"):
        PatrolConfig(planner="rrt")


@pytest.mark.slow
def test_patrol_on_a_map_of_the_small_warehouse(tmp_path):
    """End to end on a map file of the small warehouse (the true scene rasterised — a fixture standing in for a
    map build, to keep the test short): two inspection points, map-based localisation, true-pose errors."""
    from lidarnav.eval.mapbuild import config_for, make_scene
    from lidarnav.eval.patrol import RoutePoint, dock_pose, run_patrol
    from lidarnav.robot import preset
    from lidarnav.world.importers import save_ros_map

    robot = preset("crawler")
    scene = make_scene(config_for("warehouse", 5, "small"), robot)
    save_ros_map(scene, tmp_path / "map.yaml", 0.05, (0.05, 0.6))
    (tmp_path / "summary.json").write_text(json.dumps({"seed": 5, "scene": "small"}))
    x, y, yaw = dock_pose(scene, robot)
    pts = [RoutePoint("A", round(x + 1.5 * math.cos(yaw), 2), round(y + 1.5 * math.sin(yaw), 2), math.pi / 2)]
    pc = PatrolConfig(scene="small", seed=5, laps=2, lidar3d=False, time_limit=40.0)
    res = run_patrol(pc, tmp_path, pts)
    s = res.summary()
    assert s["targets"] == 2 and s["reached"] == 2 and s["collisions"] == 0, res.arrivals
    assert s["mean_err_x_m"] < 0.08 and s["mean_err_y_m"] < 0.08 and s["mean_err_yaw_rad"] < 0.1
    with pytest.raises(ConfigError, match="built for seed 5"):
        run_patrol(PatrolConfig(scene="small", seed=6), tmp_path, pts)


def test_patrol_plans_and_checks_points_with_the_dwa_circle():
    """The global path and the route check use the circle the DWA checks (0.48 m), not the inscribed 0.25 m: a point
    0.3-0.48 m from a shelf is one the planner would send the robot to and the DWA would never let it stop at."""
    from lidarnav.eval.obstacles import plan_radius
    from lidarnav.eval.patrol import PatrolConfig, patrol_navigator_config
    from lidarnav.robot import preset

    r = plan_radius()
    assert r > preset("crawler").inscribed_radius + 0.2
    assert patrol_navigator_config(PatrolConfig()).plan_radius == r
