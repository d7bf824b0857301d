"""IDLE waypoint selection (paper 003 §3.1, eq. 2): POIs from scans and costmap frontiers, the score, the choice."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lidarnav.errors import ConfigError
from lidarnav.planning.base import Goal
from lidarnav.planning.costmap import Costmap
from lidarnav.planning.idle import (
    EDGE,
    FRONTIER,
    GAP,
    Candidates,
    IdleConfig,
    IdleWaypointSelector,
    ValueGrid,
    frontier_cells,
    goal_visible,
    idle_candidates,
    idle_score,
    idle_terms,
    information_score,
    scan_value_grid,
    select_waypoint,
)
from lidarnav.sensors import Lidar2D, Mount
from lidarnav.sensors.lidar import LaserScan
from lidarnav.sim.simulator import Simulator
from lidarnav.world import OccupancyGrid, Scene, Solid


def _scan_at(scene: Scene, pose) -> LaserScan:
    lidar = Lidar2D(n_beams=360, max_range=10.0, noise_std=0.01, mount=Mount(0.0, 0.0, 0.3, 0.0), seed=1)
    sim = Simulator(scene, "p3dx", {"scan": lidar}, dt=0.1)
    return sim.reset(pose)["scan"]


def _t_junction() -> Scene:
    """A corridor along x (|y| < 1, open far to the right) with a side corridor x in [6, 7.5] going up to y = 8."""
    s = Scene(bounds=(-1.0, -2.0, 21.0, 9.0), ceiling_z=3.0)
    s.add(Solid.rect(-1.0, -1.1, 21.0, -1.0))  # lower wall
    s.add(Solid.rect(-1.0, 1.0, 6.0, 1.1))  # upper wall, left of the opening
    s.add(Solid.rect(7.5, 1.0, 21.0, 1.1))  # upper wall, right of the opening
    s.add(Solid.rect(-1.0, -1.1, -0.9, 1.1))  # closed left end
    s.add(Solid.rect(5.9, 1.0, 6.0, 8.0))  # side corridor
    s.add(Solid.rect(7.5, 1.0, 7.6, 8.0))
    s.add(Solid.rect(5.9, 8.0, 7.6, 8.1))
    return s


def _room() -> Scene:
    s = Scene(bounds=(0.0, 0.0, 8.0, 8.0), ceiling_z=3.0)
    for x0, y0, x1, y1 in ((0, 0, 8, 0.1), (0, 7.9, 8, 8), (0, 0, 0.1, 8), (7.9, 0, 8, 8)):
        s.add(Solid.rect(x0, y0, x1, y1))
    s.add(Solid.box(4.0, 4.0, 1.0, 1.0, material="furniture"))
    return s


@pytest.mark.parametrize("x0", [0.0, 1.0, 2.5, 4.0])
def test_corridor_side_opening_towards_the_goal_is_the_waypoint(x0):
    scene = _t_junction()
    pose = (x0, 0.0, 0.3)
    scan = _scan_at(scene, pose)
    goal = Goal(6.75, 7.0)
    cands = idle_candidates(scan, pose)
    assert len(cands) >= 2  # the opening and the corridor going on
    assert len(cands.of_kind(EDGE)) >= 1  # free space down the corridor (beyond the scanner's range)
    assert not goal_visible(scan, pose, goal)
    wp = select_waypoint(cands, pose, goal, scan=scan)
    assert wp.kind == "gap"
    assert 6.0 <= wp.x <= 7.5 and 0.9 <= wp.y <= 2.5, wp  # in the mouth of the side corridor
    sel = IdleWaypointSelector()
    wp2 = sel.next_waypoint(scan, pose, goal)
    assert 6.0 <= wp2.x <= 7.5 and 0.9 <= wp2.y <= 2.5, wp2


def test_goal_down_the_corridor_picks_the_corridor():
    scene = _t_junction()
    pose = (1.0, 0.0, 0.0)
    scan = _scan_at(scene, pose)
    wp = select_waypoint(idle_candidates(scan, pose), pose, Goal(18.0, 0.0), scan=scan)
    assert wp.kind != "goal"
    assert abs(wp.y) < 0.9 and wp.x > 7.5, wp  # along the corridor, past the opening


def test_goal_in_plain_sight_is_returned():
    scene = _room()
    pose = (1.5, 1.5, 0.0)
    scan = _scan_at(scene, pose)
    goal = Goal(6.0, 2.5, math.pi)
    assert goal_visible(scan, pose, goal)
    cands = idle_candidates(scan, pose)
    wp = select_waypoint(cands, pose, goal, scan=scan)
    assert wp.kind == "goal" and (wp.x, wp.y) == (6.0, 2.5)
    assert IdleWaypointSelector().next_waypoint(scan, pose, goal).kind == "goal"
    # behind the box: not visible, so a POI is chosen
    hidden = Goal(6.0, 6.0)
    assert not goal_visible(scan, pose, hidden)
    # a goal within goal_reach_distance is the waypoint even without a scan
    assert select_waypoint(np.array([[5.0, 5.0]]), pose, (1.8, 1.6)).kind == "goal"
    # with a costmap of the room the line of sight is checked on it as well
    cm = Costmap.from_scene(scene, 0.05, (0.02, 0.5), 0.26, inflation_radius=0.5)
    assert goal_visible(scan, pose, goal, costmap=cm)
    assert not goal_visible(None, pose, hidden, costmap=cm)


def test_scores_follow_eq_2():
    cfg = IdleConfig(l1=2.0, l2=5.0)
    robot, goal = (0.0, 0.0), (10.0, 0.0)
    pts = np.array([[1.0, 0.0], [4.0, 3.0], [6.0, 0.0], [9.0, 1.0]])
    info = np.array([0.0, 1.0, 0.5, 5.0])

    def h(p, i):
        d = math.hypot(p[0] - robot[0], p[1] - robot[1])
        dist = math.tanh(math.exp((d / (5.0 - 2.0)) ** 2) - math.exp((5.0 / (5.0 - 2.0)) ** 2)) * 5.0
        return dist + math.hypot(p[0] - goal[0], p[1] - goal[1]) + min(math.exp(i), 50.0)

    expected = np.array([h(p, i) for p, i in zip(pts, info, strict=True)])
    np.testing.assert_allclose(idle_score(pts, robot, goal, info, cfg), expected, rtol=1e-12)
    t = idle_terms(pts, robot, Goal(*goal), info, cfg)
    np.testing.assert_allclose(t["distance"] + t["goal"] + t["information"], t["score"])
    assert t["distance"][0] == pytest.approx(-5.0) and t["distance"][3] == pytest.approx(5.0)  # the soft step
    # the quotient form of the authors' script
    rc = IdleConfig(l1=2.0, l2=5.0, distance_form="ratio")
    d = np.hypot(pts[:, 0], pts[:, 1])
    ratio = np.tanh(np.exp((d / 3.0) ** 2) / math.exp((5.0 / 3.0) ** 2)) * 5.0
    np.testing.assert_allclose(idle_terms(pts, robot, goal, info, rc)["distance"], ratio, rtol=1e-12)
    # weights scale the terms
    w = IdleConfig(l1=2.0, l2=5.0, distance_weight=0.5, goal_weight=2.0, info_weight=0.0)
    np.testing.assert_allclose(idle_score(pts, robot, goal, info, w), 0.5 * t["distance"] + 2.0 * t["goal"])
    # the selection is the argmin of eq. 2; information comes from the grid around each POI
    cands = Candidates(pts, np.full(4, GAP))
    grid = ValueGrid(np.ones((200, 200)), (-10.0, -10.0), 0.1)
    wp = select_waypoint(cands, (0.0, 0.0, 0.0), goal, config=cfg, grid=grid)
    best = int(np.argmin(idle_score(pts, robot, goal, np.ones(4), cfg)))
    assert (wp.x, wp.y) == tuple(pts[best]) and wp.score == pytest.approx(h(pts[best], 1.0))
    # a huge l2 / (l2 - l1) must not overflow into NaN
    big = IdleConfig(l1=9.9, l2=10.0)
    assert np.isfinite(idle_score(pts, robot, goal, None, big)).all()


def test_information_term_prefers_unknown_space():
    cfg = IdleConfig()
    vals = np.ones((100, 100))  # known free ...
    vals[:, 50:] = 0.0  # ... except the unknown right half
    vals[40:60, 20:25] = 5.0  # and an obstacle
    grid = ValueGrid(vals, (0.0, 0.0), 0.1)
    pts = np.array([[2.0, 2.0], [8.0, 2.0], [2.2, 5.0]])
    I = information_score(pts, grid, cfg)
    assert I[0] == pytest.approx(1.0) and I[1] == pytest.approx(0.0) and I[2] > 1.0
    # a POI at the grid's edge averages only the cells inside
    assert information_score(np.array([[0.0, 0.0]]), grid, cfg)[0] == pytest.approx(1.0)
    # two POIs equally far from the robot and the goal: the one by unknown space wins
    cands = Candidates(np.array([[5.0 - 1.0, 8.0], [5.0 + 1.0, 8.0]]), [GAP, GAP])
    wp = select_waypoint(cands, (5.0, 2.0, 0.0), (5.0, 9.0), config=cfg, grid=grid)
    assert wp.x == pytest.approx(6.0)
    # the scan grid: free along the beams, obstacles at the returns, unknown behind them
    scan = LaserScan(
        np.full(8, 2.0, np.float32), np.linspace(-np.pi, np.pi, 8, endpoint=False).astype(np.float32), 0.05, 10.0
    )
    g = scan_value_grid(scan, (0.0, 0.0, 0.0), cfg)
    v = lambda x, y: g.values[int((y - g.origin[1]) // g.resolution), int((x - g.origin[0]) // g.resolution)]  # noqa: E731
    assert v(1.0, 0.01) == cfg.value_free and v(2.0, 0.01) == cfg.value_obstacle and v(3.0, 0.01) == cfg.value_unknown


def _synthetic_scan(ranges, range_max=10.0):
    r = np.asarray(ranges, dtype=np.float32)
    a = (-np.pi + np.arange(r.shape[0]) * (2 * np.pi / r.shape[0])).astype(np.float32)
    return LaserScan(r, a, 0.05, range_max)


def test_nan_and_inf_ranges_are_handled():
    n = 360
    r = np.full(n, 4.0)
    r[10:14] = np.nan  # faulty beams inside a wall: no information, no POI
    r[100] = -1.0  # garbage
    r[101] = 0.01  # below range_min
    r[200:240] = np.inf  # an opening the scanner cannot see the end of
    r[300] = 7.0  # an isolated far return: two gaps
    scan = _synthetic_scan(r)
    pose = (1.0, 2.0, 0.5)
    c = idle_candidates(scan, pose)
    assert np.isfinite(c.points).all()
    assert len(c.of_kind(EDGE)) >= 1 and len(c.of_kind(GAP)) >= 1
    # nothing comes from the NaN / garbage beams: every POI is near the inf run or the far return
    ang = np.arctan2(c.points[:, 1] - pose[1], c.points[:, 0] - pose[0]) - pose[2]
    beam = ((ang + np.pi) % (2 * np.pi)) / (2 * np.pi / n)
    near = lambda b0, b1: (beam >= b0 - 2) & (beam <= b1 + 2)  # noqa: E731
    assert (near(200, 239) | near(300, 300)).all(), beam
    # a scan of NaNs only has no POI, and the selection falls back to the goal
    empty = _synthetic_scan(np.full(n, np.nan))
    assert len(idle_candidates(empty, pose)) == 0
    wp = select_waypoint(idle_candidates(empty, pose), pose, (8.0, 8.0), scan=empty)
    assert wp.kind == "goal"
    # the beam towards the goal is NaN: no evidence the way is free
    g = (3.0, 2.0)  # straight ahead of a robot facing +x
    blind = np.full(n, np.inf)
    blind[178:183] = np.nan
    assert not goal_visible(_synthetic_scan(blind), (1.0, 2.0, 0.0), g)
    assert goal_visible(_synthetic_scan(np.full(n, np.inf)), (1.0, 2.0, 0.0), g)
    # a scan with no finite range_max gives no edge POIs (no far end to take a midpoint with) but works
    inf_max = LaserScan(scan.ranges, scan.angles, 0.05, math.inf)
    assert len(idle_candidates(inf_max, pose).of_kind(EDGE)) == 0


def test_frontier_candidates_lie_on_the_unknown_boundary():
    grid = OccupancyGrid(np.zeros((100, 120), dtype=bool), 0.1, (0.0, 0.0))
    grid.data[30:40, 20:30] = True  # an obstacle in the known part
    unknown = np.zeros((100, 120), dtype=bool)
    unknown[:, 70:] = True  # x >= 7 m unknown
    unknown[80:, :] = True  # y >= 8 m unknown
    cm = Costmap(grid, inscribed_radius=0.2, inflation_radius=0.4, unknown=unknown)
    fr = frontier_cells(cm)
    assert fr.any() and not (fr & unknown).any()
    c = idle_candidates(None, (2.0, 2.0, 0.0), cm)
    pts = c.of_kind(FRONTIER)
    assert len(pts) >= 4  # two frontier segments, several POIs each (frontier_spacing 1 m)
    ix, iy = cm.world_to_cell(pts[:, 0], pts[:, 1])
    assert fr[iy, ix].all()  # each POI is a frontier cell: known, free, next to unknown space
    assert np.all((np.abs(pts[:, 0] - 6.95) < 1e-9) | (np.abs(pts[:, 1] - 7.95) < 1e-9))
    # with a scan too, scan POIs are checked against the costmap; frontiers are still there
    scan = _synthetic_scan(np.full(360, np.inf), range_max=3.0)
    both = idle_candidates(scan, (2.0, 2.0, 0.0), cm)
    assert len(both.of_kind(FRONTIER)) == len(pts)
    ok = cm.is_free(cm.world_to_cell(both.points[:, 0], both.points[:, 1]))
    assert np.all(ok)
    # the selection heads for the frontier nearest the goal beyond it
    wp = select_waypoint(c, (2.0, 2.0, 0.0), (11.0, 3.0), costmap=cm)
    assert wp.kind == "frontier" and wp.x == pytest.approx(6.95)
    # a costmap without unknown space has no frontier
    assert len(idle_candidates(None, (2.0, 2.0, 0.0), Costmap(grid))) == 0


def test_selector_closes_reached_waypoints_and_remembers_pois():
    scene = _t_junction()
    goal = Goal(6.75, 7.0)
    sel = IdleWaypointSelector()
    pose = (1.0, 0.0, 0.3)
    wp = sel.next_waypoint(_scan_at(scene, pose), pose, goal)
    assert wp.kind == "gap"
    n_mem = len(sel.memory)
    assert n_mem == len(sel.last_candidates) >= 2
    # standing on the waypoint: it is closed, and the next one is a different POI
    at = (wp.x, wp.y, math.pi / 2)
    wp2 = sel.next_waypoint(_scan_at(scene, at), at, goal)
    assert math.hypot(wp2.x - wp.x, wp2.y - wp.y) > sel.config.reached_distance
    assert len(sel.closed) == 1
    sel.reset()
    assert len(sel.memory) == 0 and sel.current is None


def test_config_is_checked():
    with pytest.raises(ConfigError):
        IdleConfig(l1=5.0, l2=5.0)
    with pytest.raises(ConfigError):
        IdleConfig(distance_form="product")  # type: ignore[arg-type]
    with pytest.raises(ConfigError):
        IdleConfig(goal_weight=-1.0)
    with pytest.raises(ConfigError):
        idle_candidates(None, (math.nan, 0.0, 0.0))
