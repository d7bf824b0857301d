"""Grid planners: A* / Dijkstra against the MovingAI optima, the improved bidirectional A* of paper 004,
the Nav2-style costmap, path shortcutting and the world-coordinate GridPlanner."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lidarnav.eval.movingai import movingai_maps, run_movingai, select_indices
from lidarnav.planning.astar import (
    GridPlanner,
    astar,
    dijkstra,
    improved_astar,
    improved_astar_weight,
    line_of_sight,
    path_length,
    resample_path,
    shortcut_path,
)
from lidarnav.planning.costmap import Costmap, inflation_cost
from lidarnav.world.grid import OccupancyGrid
from lidarnav.world.importers import load_movingai_grid, load_movingai_scen
from lidarnav.world.scene import Region, Scene, Solid

SQRT2 = math.sqrt(2.0)


def _maps(data_dir):
    root = data_dir / "movingai"
    if not root.is_dir():
        pytest.skip("no MovingAI data")
    pairs = movingai_maps(root)
    assert len(pairs) >= 9
    return pairs


def _sample(scens, n=30, longest=5):
    """``n`` scenarios spread over the file (it is sorted by bucket) plus the ``longest`` longest."""
    idx = set(select_indices(len(scens), n).tolist())
    order = np.argsort([s["optimal_length"] for s in scens])
    idx.update(int(i) for i in order[-longest:])
    return sorted(idx)


def check_path(blocked: np.ndarray, cells: np.ndarray, start, goal) -> float:
    """Assert ``cells`` is an 8-connected, collision-free path without corner cutting; return its length."""
    cells = np.asarray(cells)
    assert tuple(cells[0]) == tuple(start) and tuple(cells[-1]) == tuple(goal)
    h, w = blocked.shape
    assert np.all((cells[:, 0] >= 0) & (cells[:, 0] < w) & (cells[:, 1] >= 0) & (cells[:, 1] < h))
    assert not blocked[cells[:, 1], cells[:, 0]].any(), "path enters a blocked cell"
    d = np.diff(cells, axis=0)
    assert np.all(np.abs(d) <= 1) and np.all(np.abs(d).sum(axis=1) > 0), "not unit 8-connected steps"
    diag = np.flatnonzero(np.abs(d).sum(axis=1) == 2)
    for k in diag:
        x, y = cells[k]
        dx, dy = d[k]
        assert not blocked[y, x + dx] and not blocked[y + dy, x], f"corner cut at step {k}"
    return float((np.abs(d).sum(axis=1) == 1).sum() + SQRT2 * diag.size)


# -- MovingAI ---------------------------------------------------------------------------------------------


def test_astar_equals_movingai_optimum_on_every_map(data_dir):
    total = 0
    for mp, sp in _maps(data_dir):
        grid = load_movingai_grid(mp)
        scens = load_movingai_scen(sp)
        for i in _sample(scens):
            s = scens[i]
            r = astar(grid, (s["sx"], s["sy"]), (s["gx"], s["gy"]))
            assert r.success, f"{mp.stem} #{i}: {r.reason}"
            opt = s["optimal_length"]
            assert abs(r.length - opt) <= 1e-4 * opt, f"{mp.stem} #{i}: {r.length} vs optimal {opt}"
            total += 1
    assert total >= 9 * 30


def test_dijkstra_equals_astar(data_dir):
    for mp, sp in _maps(data_dir):
        grid = load_movingai_grid(mp)
        scens = load_movingai_scen(sp)
        for i in select_indices(len(scens), 4):
            s = scens[int(i)]
            a = astar(grid, (s["sx"], s["sy"]), (s["gx"], s["gy"]))
            d = dijkstra(grid, (s["sx"], s["sy"]), (s["gx"], s["gy"]))
            assert d.success and d.planner == "dijkstra"
            assert d.length == pytest.approx(a.length, rel=1e-9, abs=1e-9)
            assert d.expansions >= a.expansions


def test_improved_astar_valid_paths_and_ratio(data_dir, record_property):
    ratios, time_ratio = {}, {}
    for mp, sp in _maps(data_dir):
        grid = load_movingai_grid(mp)
        scens = load_movingai_scen(sp)
        rs, tr = [], []
        n = 6 if grid.size > 200_000 else 12
        for i in select_indices(len(scens), n):
            s = scens[int(i)]
            start, goal = (s["sx"], s["sy"]), (s["gx"], s["gy"])
            r = improved_astar(grid, start, goal)
            assert r.success, f"{mp.stem} #{i}: {r.reason}"
            length = check_path(grid, r.cells, start, goal)
            assert r.length == pytest.approx(length, rel=1e-12)
            opt = s["optimal_length"]
            assert r.length >= opt * (1 - 1e-4), f"{mp.stem} #{i}: shorter than optimal"
            if opt > 0:
                rs.append(r.length / opt)
                tr.append(r.time_ms / max(astar(grid, start, goal).time_ms, 1e-6))
        ratios[mp.stem] = float(np.mean(rs))
        time_ratio[mp.stem] = float(np.median(tr))
    record_property("improved_length_ratio", ratios)
    record_property("improved_time_ratio", time_ratio)
    print("improved A* / optimal length:", {k: round(v, 4) for k, v in ratios.items()})
    print("improved A* / A* time (median):", {k: round(v, 2) for k, v in time_ratio.items()})
    assert all(1.0 - 1e-9 <= v < 2.0 for v in ratios.values())


def test_run_movingai_summary(data_dir):
    mp, sp = next((m, s) for m, s in _maps(data_dir) if m.stem == "arena")
    rec = run_movingai(mp, sp, "astar", limit=20)
    assert rec["problems"] == 20 and rec["optimal_matches"] == 20 and rec["solved"] == 20
    assert rec["mean_length_ratio"] == pytest.approx(1.0, abs=1e-5)
    assert rec["median_ms"] > 0 and rec["median_expansions"] > 0
    rec2 = run_movingai(mp, None, "improved-astar", limit=10, details=True)
    assert rec2["planner"] == "improved_astar" and len(rec2["lengths"]) == 10
    assert rec2["mean_length_ratio"] >= 1.0 - 1e-9


def test_cli_plan_movingai(data_dir):
    import json

    from typer.testing import CliRunner

    from lidarnav.planning.cli_plan import plan_app

    mp, _ = next((m, s) for m, s in _maps(data_dir) if m.stem == "arena")
    res = CliRunner().invoke(plan_app, ["movingai", str(mp), "--planner", "improved-astar", "--limit", "5", "--json"])
    assert res.exit_code == 0, res.output
    rec = json.loads(res.output.strip().splitlines()[-1])
    assert rec["problems"] == 5 and rec["planner"] == "improved_astar"
    bad = CliRunner().invoke(plan_app, ["movingai", str(mp), "--planner", "nope"])
    assert bad.exit_code == 2


# -- hand-made grids ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("fn", [astar, dijkstra, improved_astar])
def test_no_corner_cutting(fn):
    # . #        the diagonal (0,0) -> (1,1) squeezes between two blocked cells: forbidden
    # # .
    g = np.array([[False, True], [True, False]])
    r = fn(g, (0, 0), (1, 1))
    assert not r.success and "disconnected" in r.reason
    # one blocked orthogonal neighbour is enough to forbid the diagonal: go round, length 2
    g = np.zeros((2, 2), dtype=bool)
    g[0, 1] = True
    r = fn(g, (0, 0), (1, 1))
    assert r.success and r.length == pytest.approx(2.0)
    assert check_path(g, r.cells, (0, 0), (1, 1)) == pytest.approx(2.0)


@pytest.mark.parametrize("fn", [astar, improved_astar])
def test_failures_have_reasons(fn):
    g = np.zeros((6, 8), dtype=bool)
    g[:, 4] = True  # a wall splits the map
    r = fn(g, (0, 0), (7, 5))
    assert not r.success and r.reason.startswith("no path") and "disconnected" in r.reason
    assert r.path is None and math.isinf(r.length)
    r = fn(g, (0, 0), (4, 2))
    assert not r.success and r.reason.startswith("goal cell (4, 2) is occupied")
    r = fn(g, (4, 3), (0, 0))
    assert not r.success and r.reason.startswith("start cell (4, 3) is occupied")
    r = fn(g, (0, 0), (8, 0))
    assert not r.success and "outside" in r.reason
    r = fn(g, (-1, 0), (1, 1))
    assert not r.success and "outside" in r.reason


def test_trivial_and_open_grid():
    g = np.zeros((20, 30), dtype=bool)
    r = astar(g, (3, 4), (3, 4))
    assert r.success and r.length == 0.0 and r.cells.shape == (1, 2)
    r = improved_astar(g, (3, 4), (3, 4))
    assert r.success and r.length == 0.0
    r = astar(g, (0, 0), (29, 10))
    assert r.length == pytest.approx(19 + 10 * SQRT2)
    r4 = astar(g, (0, 0), (29, 10), connectivity=4, heuristic="manhattan")
    assert r4.length == pytest.approx(39.0)
    assert np.all(np.abs(np.diff(r4.cells, axis=0)).sum(axis=1) == 1)
    for h in ("euclidean", "chebyshev", "zero"):
        assert astar(g, (0, 0), (29, 10), heuristic=h).length == pytest.approx(r.length)
    rw = astar(g, (0, 0), (29, 10), weight=3.0)
    assert r.length <= rw.length <= 3.0 * r.length
    ri = improved_astar(g, (0, 0), (29, 10))
    assert ri.length >= r.length - 1e-9
    assert check_path(g, ri.cells, (0, 0), (29, 10)) == pytest.approx(ri.length)


def test_improved_astar_weight_and_bidirectional_join():
    assert improved_astar_weight(512, 512) == pytest.approx(1 + 1 / 1024)
    rng = np.random.default_rng(3)
    for _ in range(20):
        g = rng.uniform(size=(40, 60)) < 0.25
        free = np.argwhere(~g)
        a, b = free[rng.integers(len(free))], free[rng.integers(len(free))]
        s, t = (int(a[1]), int(a[0])), (int(b[1]), int(b[0]))
        ra, ri = astar(g, s, t), improved_astar(g, s, t)
        assert ra.success == ri.success
        if ra.success:
            assert ri.length >= ra.length - 1e-9
            check_path(g, ri.cells, s, t)


def test_world_coordinates_of_an_occupancy_grid():
    occ = OccupancyGrid(np.zeros((10, 10), dtype=bool), 0.5, (-2.0, 1.0))
    r = astar(occ, (0, 0), (3, 0))
    assert r.length == pytest.approx(1.5)
    assert np.allclose(r.path[0], (-1.75, 1.25)) and np.allclose(r.path[-1], (-0.25, 1.25))


# -- costmap ------------------------------------------------------------------------------------------------


def _dot_costmap(**kw):
    data = np.zeros((21, 21), dtype=bool)
    data[10, 10] = True
    return Costmap(OccupancyGrid(data, 0.1, (0.0, 0.0)), **kw)


def test_costmap_inflation_values():
    cm = _dot_costmap(inscribed_radius=0.2, inflation_radius=0.5, cost_scaling_factor=3.0)
    c = cm.cost
    assert c.dtype == np.uint8
    assert c[10, 10] == 254  # lethal
    assert c[10, 11] == 253 and c[10, 12] == 253 and c[12, 10] == 253  # d = 0.1, 0.2: inscribed
    # d = 0.3: 252 * exp(-3 * 0.1) = 186.69 -> 186 (truncated, as Nav2)
    assert c[10, 13] == 186
    # d = 0.5: 252 * exp(-3 * 0.3) = 102.46 -> 102
    assert c[10, 15] == 102 and c[15, 10] == 102
    assert c[10, 16] == 0  # beyond the inflation radius
    # diagonal (3, 3) cells: d = 0.4243 -> 252 * exp(-3 * 0.2243) = 128.7 -> 128
    assert c[13, 13] == 128
    assert inflation_cost(np.array([0.0, 0.15, 0.3]), 0.2, 0.5, 3.0).tolist() == [254, 253, 186]
    assert cm.is_free((13, 10)) and not cm.is_free((12, 10)) and not cm.is_free((10, 10))
    assert not cm.is_free((-1, 3)) and not cm.is_free((21, 0))
    assert cm.is_free(np.array([[0, 12], [0, 10]])).tolist() == [True, False]


def test_costmap_unknown_policies_and_coordinates():
    unknown = np.zeros((21, 21), dtype=bool)
    unknown[0:3, 0:3] = True
    base = {"inscribed_radius": 0.1, "inflation_radius": 0.3, "unknown": unknown}
    lethal = _dot_costmap(**base)
    free = _dot_costmap(unknown_policy="free", **base)
    costly = _dot_costmap(unknown_policy="cost", unknown_cost=100, **base)
    for cm in (lethal, free, costly):
        assert cm.cost[1, 1] == 255  # the raw costmap keeps "no information"
    assert lethal.traversal[1, 1] == 254 and not lethal.is_free((1, 1))
    assert free.traversal[1, 1] == 0 and free.is_free((1, 1))
    assert costly.traversal[1, 1] == 100 and costly.is_free((1, 1))
    assert not astar(lethal, (0, 0), (5, 5)).success
    assert astar(free, (0, 0), (5, 5)).success
    ix, iy = lethal.world_to_cell(1.05, 0.95)
    assert (int(ix), int(iy)) == (10, 9)
    x, y = lethal.cell_to_world(10, 9)
    assert (float(x), float(y)) == pytest.approx((1.05, 0.95))
    with pytest.raises(ValueError):
        _dot_costmap(unknown_policy="maybe")


def test_costmap_clear_around_and_from_scene():
    cm = _dot_costmap(inscribed_radius=0.2, inflation_radius=0.5)
    assert not cm.is_free((11, 10))
    assert cm.clear_around(1.05, 1.05, 0.15) == 1
    assert cm.cost.max() == 0 and cm.is_free((10, 10))
    scene = Scene(bounds=(0.0, 0.0, 4.0, 3.0))
    scene.add(Solid.rect(1.0, 1.0, 2.0, 2.0, 0.0, 1.0, "wall"))
    scene.add(Solid.rect(3.0, 0.0, 3.5, 0.5, 0.0, 1.0, "unknown"))
    scene.add(Solid.rect(0.0, 2.5, 0.5, 3.0, 1.5, 2.0, "wall"))  # above the band: ignored
    cm = Costmap.from_scene(scene, 0.1, (0.02, 1.0), 0.25, inflation_radius=0.6, mode="center")
    assert cm.shape == (30, 40) and cm.inscribed_radius == 0.25
    assert cm.cost[15, 15] == 254 and cm.cost[2, 32] == 255 and cm.cost[27, 2] == 0
    assert cm.cost[15, 8] == 253  # 0.2 m left of the box: inscribed
    assert 0 < cm.cost[15, 6] < 253  # 0.4 m: decaying
    assert cm.unknown.sum() == 25 and cm.obstacles[15, 15]


def test_cost_aware_astar_keeps_off_walls():
    # an L-shaped corridor 2 m wide: plain A* hugs the inner corner, cost-aware A* keeps its distance
    scene = Scene(bounds=(0.0, 0.0, 10.0, 10.0))
    scene.add(Solid.rect(2.0, 2.0, 10.0, 10.0, 0.0, 1.0, "wall"))
    for x0, y0, x1, y1 in ((0.0, 0.0, 10.0, 0.1), (0.0, 0.0, 0.1, 10.0)):
        scene.add(Solid.rect(x0, y0, x1, y1, 0.0, 1.0, "wall"))
    cm = Costmap.from_scene(scene, 0.05, (0.02, 1.0), 0.2, inflation_radius=1.0, cost_scaling_factor=2.0)
    dist = OccupancyGrid(cm.obstacles.copy(), cm.resolution, cm.origin).distance_field()
    s = tuple(int(v) for v in cm.world_to_cell(9.0, 1.0))
    g = tuple(int(v) for v in cm.world_to_cell(1.0, 9.0))
    plain = astar(cm, s, g)
    aware = astar(cm, s, g, cost_aware=True)
    assert plain.success and aware.success
    clear_plain = dist[plain.cells[:, 1], plain.cells[:, 0]].min()
    clear_aware = dist[aware.cells[:, 1], aware.cells[:, 0]].min()
    assert clear_aware > clear_plain + 0.3
    assert aware.length >= plain.length
    assert aware.cost > aware.length / cm.resolution  # the costs were added
    ri = improved_astar(cm, s, g, cost_aware=True)
    assert ri.success and dist[ri.cells[:, 1], ri.cells[:, 0]].min() > clear_plain
    with pytest.raises(ValueError):
        astar(np.zeros((3, 3), dtype=bool), (0, 0), (2, 2), cost_aware=True)


def test_occupied_reason_names_the_cost():
    cm = _dot_costmap(inscribed_radius=0.2)
    r = astar(cm, (0, 0), (11, 10))
    assert not r.success and r.reason == "goal cell (11, 10) is occupied (cost 253, inscribed)"


# -- path post-processing and the planner object -------------------------------------------------------------


def test_line_of_sight_and_shortcut():
    g = np.zeros((10, 10), dtype=bool)
    assert line_of_sight(g, (0, 0), (9, 4))
    g[5, 3:7] = True
    assert not line_of_sight(g, (5, 0), (5, 9))
    # exactly through a corner between two blocked cells: blocked (no corner cutting)
    h = np.zeros((4, 4), dtype=bool)
    h[1, 2] = h[2, 1] = True
    assert not line_of_sight(h, (0, 0), (3, 3))
    open_grid = np.zeros((20, 20), dtype=bool)
    r = astar(open_grid, (0, 0), (19, 7))
    short = shortcut_path(open_grid, r.cells)
    assert short.shape == (2, 2) and tuple(short[-1]) == (19, 7)
    r = astar(g, (5, 0), (5, 9))
    short = shortcut_path(g, r.cells)
    assert 2 < len(short) < len(r.cells)
    for a, b in zip(short[:-1], short[1:], strict=True):
        assert line_of_sight(g, a, b)
    assert path_length(short) <= r.length + 1e-9


def test_resample_path():
    pts = resample_path([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]], 0.25)
    assert len(pts) == 9 and np.allclose(pts[-1], (1.0, 1.0))
    assert np.allclose(np.hypot(*np.diff(pts, axis=0).T), 0.25)


def test_grid_planner_world_path():
    from lidarnav.world.generators import generate

    scene = generate("office", 0)
    cm = Costmap.from_scene(scene, 0.05, (0.02, 2.0), 0.25)
    start, goal = scene.start.center, scene.goal.center
    lengths = {}
    for algo in ("astar", "improved-astar", "dijkstra"):
        for smooth in (False, True):
            res = GridPlanner(algo, smooth=smooth).plan(cm, start, goal)
            assert res.success, res.reason
            assert np.allclose(res.path[0], start) and np.allclose(res.path[-1], goal)
            dense = resample_path(res.path, 0.02)
            assert cm.is_free(cm.world_to_cell(dense[:, 0], dense[:, 1])).all()
            assert res.length == pytest.approx(path_length(res.path))
            lengths[algo, smooth] = res.length
    assert lengths["astar", True] <= lengths["astar", False] + 1e-9
    spaced = GridPlanner(spacing=0.1).plan(cm, start, goal)
    assert np.hypot(*np.diff(spaced.path, axis=0).T).max() <= 0.1 + 1e-9


def test_grid_planner_tolerances():
    data = np.zeros((40, 40), dtype=bool)
    data[18:22, 18:22] = True
    cm = Costmap(OccupancyGrid(data, 0.1, (0.0, 0.0)), inscribed_radius=0.15)
    goal = (2.0, 2.0)  # inside the block
    r = GridPlanner().plan(cm, (0.5, 0.5), goal)
    assert not r.success and "occupied" in r.reason
    r = GridPlanner(goal_tolerance=0.5).plan(cm, (0.5, 0.5), goal)
    assert r.success and math.dist(r.path[-1], goal) <= 0.5
    assert cm.is_free_xy(*r.path[-1])
    r = GridPlanner(start_tolerance=0.5).plan(cm, goal, (0.5, 0.5))
    assert r.success
    r = GridPlanner().plan(cm, (0.5, 0.5), (-3.0, 0.5))
    assert not r.success and "outside" in r.reason
    with pytest.raises(ValueError):
        GridPlanner("rrt")


def test_scene_regions_give_free_cells():
    scene = Scene(bounds=(0.0, 0.0, 5.0, 5.0), start=Region(0.5, 0.5, 1.0, 1.0), goal=Region(4.0, 4.0, 4.5, 4.5))
    cm = Costmap.from_scene(scene, 0.1, robot=0.2)
    r = GridPlanner().plan(cm, scene.start.center, scene.goal.center)
    assert r.success and r.length == pytest.approx(math.dist(scene.start.center, scene.goal.center))


@pytest.mark.parametrize("algo", ["astar", "improved-astar"])
def test_grid_planner_cache_follows_costmap_changes(algo):
    """The planner keeps the prepared grid between calls on one costmap, and drops it when the costmap
    changes (clear_around) or another costmap comes."""
    data = np.zeros((40, 60), dtype=bool)
    data[5:35, 29:31] = True  # a wall with gaps at both ends
    cm = Costmap(OccupancyGrid(data.copy(), 0.1, (0.0, 0.0)), inscribed_radius=0.15)
    planner = GridPlanner(algo)
    start, goal = (1.0, 2.0), (5.0, 2.0)
    first = planner.plan(cm, start, goal)
    again = planner.plan(cm, start, goal)
    assert first.success and again.success and again.length == pytest.approx(first.length)
    rev = cm.revision
    assert cm.clear_around(3.0, 2.0, 0.6) > 0 and cm.revision == rev + 1
    cleared = planner.plan(cm, start, goal)
    assert cleared.success and cleared.length < first.length - 1.0  # straight through the cleared gap
    other = Costmap(OccupancyGrid(data.copy(), 0.1, (0.0, 0.0)), inscribed_radius=0.15)
    assert planner.plan(other, start, goal).length == pytest.approx(first.length)
