"""Frontier exploration and the judge's coverage (lidarnav.navigation.frontier, issue 20's baseline)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from lidarnav.errors import ConfigError
from lidarnav.navigation.frontier import (
    CoverageRecorder,
    FrontierConfig,
    FrontierNavigator,
    _goal_known_reachable,
    nearest_frontier,
    record_coverage,
)
from lidarnav.planning.costmap import Costmap
from lidarnav.robot import preset
from lidarnav.world.grid import OccupancyGrid
from lidarnav.world.scene import Scene, Solid

RES = 0.1


def _costmap(occupied: np.ndarray, unknown: np.ndarray) -> Costmap:
    return Costmap(OccupancyGrid(occupied, RES, (0.0, 0.0)), inscribed_radius=0.0, inflation_radius=0.0,
                   unknown=unknown, unknown_policy="free", unknown_cost=0)


def _two_rooms():
    """A 4 m x 2 m known strip, a wall at x = 2 m with a door only at its top; unknown beyond x = 4 m on the left
    half's bottom (behind the wall, Euclidean-near the robot) and beyond y = 2 m at the right end (far)."""
    h, w = 40, 80  # 4 m x 8 m
    occ = np.zeros((h, w), bool)
    unk = np.ones((h, w), bool)
    unk[0:20, 0:40] = False  # the known strip: y 0-2 m, x 0-4 m
    occ[0:17, 20] = True  # wall at x = 2 m from y = 0 to 1.7 m: the door at the top (1.7-2 m)
    unk[0:17, 20] = False
    return occ, unk


def test_nearest_frontier_is_nearest_through_known_space_not_through_walls():
    occ, unk = _two_rooms()
    cm = _costmap(occ, unk)
    # robot at (1.5, 0.5): the frontier at y = 2 m above it is 1.5 m away; the one at x = 4 m behind the wall is
    # Euclidean 2.5 m but geodesic through the door farther
    f = nearest_frontier(cm, (1.5, 0.5), FrontierConfig(min_frontier_cells=3, min_distance=0.3))
    assert f is not None
    x, y, d = f
    assert 1.9 <= y <= 2.0 and x < 2.0  # the top edge on the robot's side of the wall
    assert 1.3 <= d <= 1.7


def test_target_in_force_is_kept_unless_a_much_nearer_frontier_appears():
    occ, unk = _two_rooms()
    cm = _costmap(occ, unk)
    cfg = FrontierConfig(min_frontier_cells=3, min_distance=0.3, switch_ratio=1.5)
    near = nearest_frontier(cm, (1.5, 0.5), cfg)
    side = nearest_frontier(cm, (1.5, 0.5), cfg, keep=(0.45, 1.95))  # on the top edge, ~1.2x the nearest: kept
    assert side[:2] == (0.45, 1.95) and near[2] < side[2] <= 1.5 * near[2]
    behind = nearest_frontier(cm, (1.5, 0.5), cfg, keep=(3.95, 0.55))  # behind the wall, ~2.8x: dropped
    assert behind[:2] == near[:2]
    assert nearest_frontier(cm, (1.5, 0.5), cfg, keep=(1.0, 1.0))[:2] == near[:2]  # not a frontier: dropped
    wide = FrontierConfig(min_frontier_cells=3, min_distance=0.3, switch_ratio=4.0)
    assert nearest_frontier(cm, (1.5, 0.5), wide, keep=(3.95, 0.55))[:2] == (3.95, 0.55)


def test_no_frontier_and_goal_reachability():
    occ = np.zeros((20, 20), bool)
    unk = np.zeros((20, 20), bool)
    cm = _costmap(occ, unk)
    assert nearest_frontier(cm, (1.0, 1.0)) is None  # everything known
    assert _goal_known_reachable(cm, (0.5, 0.5), (1.5, 1.5))
    unk[10:, :] = True
    cm = _costmap(occ, unk)
    assert not _goal_known_reachable(cm, (0.5, 0.5), (1.5, 1.5))  # the goal cell is unknown
    assert nearest_frontier(cm, (0.5, 0.5), FrontierConfig(min_distance=0.2)) is not None
    assert nearest_frontier(cm, (50.0, 50.0)) is None  # off the map


@pytest.mark.parametrize("kw", [{"min_frontier_cells": 0}, {"min_distance": -1.0}, {"switch_ratio": 0.5},
                                {"keep_radius": math.inf}])
def test_frontier_config_checks(kw):
    with pytest.raises(ConfigError):
        FrontierConfig(**kw)


def _room_scene():
    sc = Scene(bounds=(-1.0, -1.0, 9.0, 5.0))
    for x0, y0, x1, y1 in ((-1.0, -1.0, 9.0, -0.8), (-1.0, 4.8, 9.0, 5.0), (-1.0, -1.0, -0.8, 5.0),
                           (8.8, -1.0, 9.0, 5.0), (4.0, -1.0, 4.2, 3.0)):  # a dividing wall with a gap at the top
        sc.add(Solid.rect(x0, y0, x1, y1, material="wall"))
    return sc


def test_coverage_recorder_counts_what_the_map_knows():
    sc = _room_scene()
    robot = preset("p3dx")
    rec = CoverageRecorder(sc, robot, (1.0, 1.0), resolution=0.2)
    assert 30.0 < rec.area_m2 < 9.6 * 5.6
    h, w = 40, 60
    grid = SimpleNamespace(resolution=0.2, origin=(-1.5, -1.5))
    unknown = np.ones((h, w), bool)
    none = SimpleNamespace(grid=grid, unknown=unknown)
    assert rec.coverage(none) == 0.0
    left = unknown.copy()
    left[:, : int((4.0 + 1.5) / 0.2)] = False  # everything left of the dividing wall known
    frac = rec.coverage(SimpleNamespace(grid=grid, unknown=left))
    inside = rec.points[:, 0] < 4.0
    assert frac == pytest.approx(inside.mean(), abs=0.02)
    rec.sample(0.0, none)
    rec.sample(0.5, SimpleNamespace(grid=grid, unknown=left))  # within `every` of the last sample: skipped
    rec.sample(1.0, SimpleNamespace(grid=grid, unknown=left))
    assert [v for _, v in rec.series] == [0.0, round(frac, 4)]
    assert rec.at(0.9) == 0.0 and rec.at(5.0) == rec.final
    with pytest.raises(ConfigError, match="outside"):
        CoverageRecorder(sc, robot, (50.0, 50.0))


def test_frontier_navigator_explores_behind_the_wall_and_reaches_the_goal():
    """Closed loop: the goal is behind the dividing wall; the explorer reaches it, its coverage grows monotonically
    and ends above the plain navigator's (which drives straight round the wall end)."""
    from lidarnav.navigation.navigator import Navigator, NavigatorConfig
    from lidarnav.planning.base import Goal

    sc = _room_scene()
    robot = preset("p3dx")
    out = {}
    for cls in (FrontierNavigator, Navigator):
        nav = cls(sc, robot, NavigatorConfig(controller="dwa", time_limit=150.0, progress_timeout=30.0), 2)
        rec = CoverageRecorder(sc, robot, (1.0, 1.0))
        record_coverage(nav, rec)
        res = nav.run((1.0, 1.0, 0.0), Goal(7.0, 1.0))
        vals = [v for _, v in rec.series]
        assert all(b >= a - 1e-9 for a, b in zip(vals, vals[1:], strict=False))
        out[cls.__name__] = (res.success, rec.final, getattr(nav, "target_log", []))
    ok, cov, log = out["FrontierNavigator"]
    assert ok
    assert any(k == "frontier" for *_, k in log) and log[-1][-1] == "goal"
    assert cov >= out["Navigator"][1] and cov > 0.8
    with pytest.raises(ConfigError, match="sensed"):
        FrontierNavigator(sc, robot, NavigatorConfig(map="true"), 0)


def test_eval_explore_frontier_records_coverage_and_classic_has_none():
    """``eval explore --controller frontier``: one unseen office episode, the record carries the coverage fields;
    the privileged classic run (true map, no map of its own) carries None."""
    from lidarnav.learning.rl.explore import evaluate_explore

    summary, recs = evaluate_explore("frontier", ("office",), 1, seed=3, progress=False)
    r = recs[0]
    assert summary["episodes"] == 1 and summary["mean_coverage"] == r["coverage"]
    assert 0.0 < r["coverage"] <= 1.0 and r["coverage_area_m2"] > 10.0
    ts = [t for t, _ in r["coverage_series"]]
    assert ts == sorted(ts) and r["coverage_series"][-1][1] == r["coverage"]
    assert r["waypoints"] >= 1
    _, recs = evaluate_explore("classic", ("office",), 1, seed=3, progress=False)
    assert recs[0]["coverage"] is None and recs[0]["coverage_series"] is None


def test_planar_layer_leaves_the_voxel_layer_out():
    from lidarnav.eval.map_detection import planar_layer
    from lidarnav.navigation.costmap_layers import SensedMap

    m = SensedMap(bounds=(0.0, 0.0, 4.0, 4.0))
    m.update((0.5, 2.0, 0.0), np.array([2.0]), np.array([0.0]), range_max=10.0)  # one planar return at x = 2.5
    low = m.obstacles.copy()
    m._low[0, 10:12, 10:12] = 5.0  # a voxel-layer obstacle elsewhere
    assert m.obstacles.sum() > low.sum()
    v = planar_layer(m)
    np.testing.assert_array_equal(v.obstacles, low)
    assert v.unknown.sum() >= m.unknown.sum()

