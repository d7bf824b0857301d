"""World generators: determinism, bounds, start/goal, the connectivity guarantee, per-kind features."""

from __future__ import annotations

import functools
import hashlib
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lidarnav.errors import ConfigError, GeometryError
from lidarnav.world.generators import (
    CONNECTIVITY_BAND,
    CONNECTIVITY_RESOLUTION,
    GENERATORS,
    _World,
    generate,
    is_connected,
)
from lidarnav.world.grid import rasterize
from lidarnav.world.io import scene_to_text
from lidarnav.world.scene import Region, Scene, Solid

KINDS = ["corridor", "office", "hall", "warehouse", "cluttered", "maze", "gas_station", "narrow_road"]
INDOOR = [k for k in KINDS if k not in ("cluttered", "gas_station", "narrow_road")]
SEEDS = [0, 1, 2, 11]
RADIUS = 0.3


@functools.cache
def _scene(kind: str, seed: int) -> Scene:
    return generate(kind, seed)


@functools.cache
def _text(kind: str, seed: int) -> str:
    return scene_to_text(_scene(kind, seed))


def _connected(scene: Scene, radius: float = RADIUS, mode: str = "center") -> bool:
    grid = rasterize(scene, CONNECTIVITY_RESOLUTION, CONNECTIVITY_BAND, mode=mode).inflate(radius)
    return grid.connected(scene.start.center, scene.goal.center)


def _inside(scene: Scene, box: tuple[float, float, float, float], tol: float = 1e-6) -> bool:
    x0, y0, x1, y1 = scene.bounds
    return box[0] >= x0 - tol and box[1] >= y0 - tol and box[2] <= x1 + tol and box[3] <= y1 + tol


# -- registry and errors ------------------------------------------------------------------------------------
def test_registry_has_every_kind():
    assert set(KINDS) <= set(GENERATORS)
    for kind in KINDS:
        assert callable(GENERATORS[kind])


def test_unknown_kind_raises_config_error_listing_kinds():
    with pytest.raises(ConfigError) as e:
        generate("spaceship", 0)
    for kind in KINDS:
        assert kind in str(e.value)


def test_unknown_param_raises_config_error():
    with pytest.raises(ConfigError, match="n_unicorns"):
        generate("maze", 0, n_unicorns=3)


@pytest.mark.parametrize("seed", [-1, 1.5, "3", True])
def test_bad_seed_raises_config_error(seed):
    with pytest.raises(ConfigError):
        generate("maze", seed)


@pytest.mark.parametrize(("kind", "params"), [
    ("corridor", {"layout": "zigzag"}),
    ("corridor", {"width": 0.7}),
    ("warehouse", {"aisle_width": 1.2}),
    ("warehouse", {"n_blocks": 3}),
    ("office", {"door_width": 0.7}),
    ("hall", {"pillar_shape": "star"}),
    ("maze", {"cell_size": 0.8}),
    ("cluttered", {"density": 1.5}),
])
def test_bad_params_raise_config_error(kind, params):
    with pytest.raises(ConfigError):
        generate(kind, 0, **params)


# -- determinism ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("kind", KINDS)
def test_same_seed_same_text(kind, seed):
    assert scene_to_text(generate(kind, seed)) == _text(kind, seed)


def test_same_text_across_processes():
    code = ("import hashlib; from lidarnav.world.generators import generate; "
            "from lidarnav.world.io import scene_to_text; "
            f"print(' '.join(hashlib.sha256(scene_to_text(generate(k, 5)).encode()).hexdigest() for k in {KINDS!r}))")
    here = " ".join(hashlib.sha256(scene_to_text(generate(k, 5)).encode()).hexdigest() for k in KINDS)
    for hash_seed in ("1", "987"):
        env = dict(os.environ, PYTHONHASHSEED=hash_seed)
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True,
                             timeout=60)
        assert out.stdout.strip() == here


@pytest.mark.parametrize("kind", KINDS)
def test_different_seeds_differ(kind):
    texts = [_text(kind, seed) for seed in SEEDS]
    assert len(set(texts)) == len(texts)


def test_fixed_knob_keeps_the_other_draws():
    a = generate("warehouse", 4)
    b = generate("warehouse", 4, n_pallets=a.meta["params"]["n_pallets"])
    assert scene_to_text(a) == scene_to_text(b)


# -- common properties ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", KINDS)
def test_name_and_meta(kind):
    scene = _scene(kind, 1)
    assert scene.name == kind
    assert set(scene.meta) == {"generator", "seed", "params"}
    assert scene.meta["generator"] == kind and scene.meta["seed"] == 1
    assert json.loads(json.dumps(scene.meta)) == scene.meta
    assert scene.meta["params"]["robot_radius"] == RADIUS
    names = [s.name for s in scene.solids]
    assert all(names) and len(set(names)) == len(names)
    assert all(s.material in scene.materials for s in scene.solids)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("kind", KINDS)
def test_solids_inside_bounds_and_below_ceiling(kind, seed):
    scene = _scene(kind, seed)
    assert len(scene) > 0
    for s in scene.solids:
        assert _inside(scene, s.aabb()), s.name
        assert s.z_min >= scene.ground_z - 1e-9
        if scene.ceiling_z is not None:
            assert s.z_max <= scene.ceiling_z + 1e-9, s.name


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("kind", KINDS)
def test_start_and_goal_inside_free_and_apart(kind, seed):
    scene = _scene(kind, seed)
    assert isinstance(scene.start, Region) and isinstance(scene.goal, Region)
    assert scene.start_yaw is not None and np.isfinite(scene.start_yaw)
    grid = rasterize(scene, CONNECTIVITY_RESOLUTION, CONNECTIVITY_BAND)
    inflated = grid.inflate(RADIUS)
    for region in (scene.start, scene.goal):
        assert _inside(scene, region.as_list())
        assert 0.8 <= region.x_max - region.x_min <= 1.2 and 0.8 <= region.y_max - region.y_min <= 1.2
        assert not inflated.occupied_at(*region.center)
        xs = np.linspace(region.x_min, region.x_max, 15)
        ys = np.linspace(region.y_min, region.y_max, 15)
        X, Y = np.meshgrid(xs, ys)
        assert not grid.occupied_at(X.ravel(), Y.ravel()).any(), "a solid stands in the region"
    dist = np.hypot(*(np.subtract(scene.start.center, scene.goal.center)))
    assert dist >= 2.5


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("kind", KINDS)
def test_start_goal_connected_for_the_robot(kind, seed):
    scene = _scene(kind, seed)
    assert _connected(scene, mode="center")
    assert _connected(scene, mode="touch")
    assert is_connected(scene)


@pytest.mark.parametrize("kind", KINDS)
def test_connected_for_a_larger_robot(kind):
    scene = generate(kind, 3, robot_radius=0.4)
    assert scene.meta["params"]["robot_radius"] == 0.4
    assert _connected(scene, 0.4, mode="touch")


@pytest.mark.parametrize("kind", [k for k in KINDS if k != "narrow_road"])
def test_boundary_walls_enclose_the_bounds(kind):
    for seed in SEEDS[:2]:
        data = rasterize(_scene(kind, seed), CONNECTIVITY_RESOLUTION, CONNECTIVITY_BAND).data
        assert data[0, :].all() and data[-1, :].all() and data[:, 0].all() and data[:, -1].all()


@pytest.mark.parametrize("seed", SEEDS)
def test_narrow_road_walls_enclose_the_road(seed):
    """The road's walls (not the bounds) enclose it: the free space reachable from the start never reaches
    the border of the bounds, and the road is narrow (its width is a parameter) and long."""
    from scipy import ndimage

    scene = _scene("narrow_road", seed)
    grid = rasterize(scene, CONNECTIVITY_RESOLUTION, CONNECTIVITY_BAND)
    labels, _ = ndimage.label(~grid.data, structure=np.ones((3, 3), bool))
    ix, iy = (int((c - o) / CONNECTIVITY_RESOLUTION) for c, o in zip(scene.start.center, scene.bounds[:2], strict=True))
    road = labels == labels[iy, ix]
    assert labels[iy, ix] > 0
    assert not (road[0, :].any() or road[-1, :].any() or road[:, 0].any() or road[:, -1].any())
    p = scene.meta["params"]
    assert 2.0 <= p["width"] <= 3.6 and p["n_bends"] >= 2
    # the road is much longer than wide: its area / width is its centre-line length
    length = road.sum() * CONNECTIVITY_RESOLUTION**2 / p["width"]
    assert length > 6 * p["width"]
    dist = np.hypot(*np.subtract(scene.start.center, scene.goal.center))
    assert dist >= 10.0


@pytest.mark.parametrize("seed", SEEDS)
def test_gas_station_has_islands_pumps_kiosk_and_open_lanes(seed):
    scene = _scene("gas_station", seed)
    names = [s.name for s in scene.solids]
    p = scene.meta["params"]
    n_islands = p["n_island_rows"] * p["n_island_cols"]
    assert sum(n.startswith("island_") for n in names) == n_islands
    assert sum(n.startswith("pump_") for n in names) == 2 * n_islands
    assert sum(n.startswith("canopy_pillar_") for n in names) == 2 * n_islands
    assert "kiosk" in names
    canopy = next(s for s in scene.solids if s.name == "canopy")
    assert canopy.z_min > 2.0  # overhead: a 2D LiDAR / the connectivity band never sees it
    # the goal lies in front of the kiosk, the lanes between island columns are at least lane_width wide
    kiosk = next(s for s in scene.solids if s.name == "kiosk").aabb()
    assert kiosk[0] <= scene.goal.center[0] <= kiosk[2] and scene.goal.center[1] < kiosk[1]
    islands = sorted(s.aabb() for s in scene.solids if s.name.startswith("island_0_"))
    for a, b in zip(islands[:-1], islands[1:], strict=False):
        assert b[0] - a[2] >= min(p["lane_width"], 2 * RADIUS + 1.0) - 1e-6


@pytest.mark.parametrize(("kind", "params"), [
    ("gas_station", {"size": (15.0, 15.0), "n_island_cols": 3}),
    ("gas_station", {"n_island_rows": 0}),
    ("narrow_road", {"width": 0.8}),
    ("narrow_road", {"segment_length": (5.0, 2.0)}),
])  # fmt: skip
def test_new_kinds_reject_bad_params(kind, params):
    with pytest.raises(ConfigError):
        generate(kind, 0, **params)


@pytest.mark.parametrize("kind", KINDS)
def test_ceiling_indoors_only(kind):
    scene = _scene(kind, 0)
    if kind in INDOOR:
        assert scene.ceiling_z is not None and scene.ceiling_z >= 2.5
    else:
        assert scene.ceiling_z is None


# -- per-kind features ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("layout", ["straight", "L", "T", "U", "network"])
def test_corridor_layouts(layout):
    scene = generate("corridor", 2, layout=layout)
    params = scene.meta["params"]
    assert params["layout"] == layout
    assert 1.5 <= params["width"] <= 2.5 and 0.1 <= params["wall_thickness"] <= 0.15
    assert _connected(scene, mode="touch")
    walls = [s for s in scene.solids if s.material == "wall"]
    assert walls and all(abs(s.z_max - 2.5) < 1e-9 for s in walls if s.z_min == 0.0)


def test_corridor_has_doors_and_bins():
    scenes = [_scene("corridor", seed) for seed in SEEDS]
    assert any(s.material == "door" for sc in scenes for s in sc.solids)
    bins = [s for sc in scenes for s in sc.solids if s.material == "bin"]
    assert bins and all(0.5 - 1e-9 <= s.z_max <= 0.9 + 1e-9 for s in bins)


@pytest.mark.parametrize("seed", SEEDS)
def test_corridor_bins_never_block_the_corridor(seed):
    scene = _scene("corridor", seed)
    bare = Scene(solids=[s for s in scene.solids if s.material != "bin"], bounds=scene.bounds)
    full = rasterize(scene, CONNECTIVITY_RESOLUTION, CONNECTIVITY_BAND).inflate(RADIUS)
    empty = rasterize(bare, CONNECTIVITY_RESOLUTION, CONNECTIVITY_BAND).inflate(RADIUS)

    def reachable(grid):
        labels = grid.components()
        ix, iy = grid.world_to_cell(*scene.start.center)
        return labels == labels[iy, ix]

    with_bins, without = reachable(full), reachable(empty)
    # what the bins cover is lost, but no stretch of corridor behind them is cut off
    lost = without & ~with_bins & ~full.data
    assert lost.sum() <= 0.01 * without.sum()


@pytest.mark.parametrize("seed", SEEDS)
def test_office_has_low_furniture_rooms_and_door_gaps(seed):
    scene = _scene("office", seed)
    low = [s for s in scene.solids if s.material in ("furniture", "wood") and s.z_min == 0.0 and s.z_max < 0.5]
    assert low, "no furniture below 0.5 m"
    assert any(s.material in ("furniture", "wood") and s.z_max >= 1.5 for s in scene.solids)
    for s in scene.solids:
        if s.material in ("furniture", "wood") and s.z_min == 0.0:
            assert 0.29 <= s.z_max <= 2.0 + 1e-9
    w, h = scene.size
    assert 13.5 <= w <= 17.5 and 10.5 <= h <= 13.5
    # 2D vs 3D: a LiDAR plane at 0.6 m misses the low items that the band below sees
    plane = rasterize(scene, 0.05, (0.6, 0.6)).data
    below = rasterize(scene, 0.05, (0.0, 0.45)).data
    assert (below & ~plane).sum() > 50


def test_office_glass_partitions_occur():
    assert any(s.material == "glass" for seed in SEEDS for s in _scene("office", seed).solids)
    scene = generate("office", 0, glass_fraction=1.0)
    assert sum(s.material == "glass" for s in scene.solids) >= 5
    assert _connected(scene, mode="touch")


@pytest.mark.parametrize("n", [300, 2000])
def test_office_min_solids(n):
    scene = generate("office", 7, min_solids=n)
    assert len(scene) >= n
    assert scene.meta["params"]["min_solids"] == n
    assert _connected(scene, mode="center") and _connected(scene, mode="touch")
    assert all(_inside(scene, s.aabb()) for s in scene.solids)


@pytest.mark.parametrize("seed", SEEDS)
def test_hall_has_glass_and_pillars(seed):
    scene = _scene("hall", seed)
    assert any(s.material == "glass" for s in scene.solids)
    assert sum(s.material == "pillar" for s in scene.solids) >= 4
    w, h = scene.size
    assert 17.5 <= w <= 22.5 and 13.5 <= h <= 18.5


@pytest.mark.parametrize("seed", SEEDS)
def test_warehouse_pallets_low_and_only_seen_near_the_floor(seed):
    scene = _scene("warehouse", seed)
    shelves = [s for s in scene.solids if s.material == "shelf"]
    assert len(shelves) >= 2 and all(1.8 <= s.z_max <= 2.5 for s in shelves)
    assert scene.meta["params"]["aisle_width"] >= 1.5
    pallets = [s for s in scene.solids if s.material == "pallet"]
    assert pallets and all(s.z_max <= 0.2 for s in pallets)
    at_03 = rasterize(scene, 0.05, (0.3, 0.3))
    near_floor = rasterize(scene, 0.05, (0.0, 0.2))
    centres = [(0.5 * (b[0] + b[2]), 0.5 * (b[1] + b[3])) for b in (p.aabb() for p in pallets)]
    hidden = [c for c in centres if near_floor.occupied_at(*c) and not at_03.occupied_at(*c)]
    assert len(hidden) >= 2, "no empty pallet that a LiDAR plane at 0.3 m would miss"


@pytest.mark.parametrize("seed", SEEDS[:2])
def test_warehouse_aisle_pallets_leave_the_aisles_passable(seed):
    scene = generate("warehouse", seed, n_pallets=40, aisle_width=1.6)
    assert sum(s.material == "pallet" for s in scene.solids) >= 10
    assert _connected(scene, mode="touch")


def test_cluttered_counts_and_density():
    scene = generate("cluttered", 3, n_obstacles=50)
    obstacles = [s for s in scene.solids if s.material == "obstacle"]
    assert len(obstacles) == 50
    sparse = generate("cluttered", 3, density=0.05)
    dense = generate("cluttered", 3, density=0.3)
    assert len(dense) > 2 * len(sparse)
    assert _connected(dense, mode="touch")
    big = generate("cluttered", 1, n_obstacles=2000, obstacle_size=(0.05, 0.12))
    assert len(big) >= 2000 and _connected(big, mode="touch")


@pytest.mark.parametrize("seed", SEEDS[:3])
def test_maze_is_a_perfect_maze(seed):
    scene = _scene("maze", seed)
    params = scene.meta["params"]
    (nx, ny), cs, t = params["cells"], params["cell_size"], params["wall_thickness"]
    assert 1.5 <= cs <= 2.0 and nx * ny >= 30
    assert all(s.material == "wall" for s in scene.solids)
    grid = rasterize(scene, 0.05, CONNECTIVITY_BAND)
    o = 0.5 * t
    parent = list(range(nx * ny))

    def root(a: int) -> int:
        while parent[a] != a:
            a = parent[a]
        return a

    passages = 0
    for j in range(ny):
        for i in range(nx):
            for di, dj in ((1, 0), (0, 1)):
                if i + di >= nx or j + dj >= ny:
                    continue
                x = o + (i + 0.5 + 0.5 * di) * cs
                y = o + (j + 0.5 + 0.5 * dj) * cs
                if not grid.occupied_at(x, y):
                    passages += 1
                    parent[root(j * nx + i)] = root((j + dj) * nx + i + di)
    # a perfect maze: the open passages form a spanning tree of the cells
    assert passages == nx * ny - 1
    assert len({root(a) for a in range(nx * ny)}) == 1


# -- the repair step -----------------------------------------------------------------------------------------
def test_repair_drops_exactly_the_blocking_item():
    world = _World((0.0, 0.0, 6.0, 4.0), 0.3)
    for x0, y0, x1, y1 in ((0, 0, 6, 0.1), (0, 3.9, 6, 4), (0, 0.1, 0.1, 3.9), (5.9, 0.1, 6, 3.9),
                           (2.95, 0.1, 3.05, 2.0), (2.95, 3.0, 3.05, 3.9)):
        world.add_structure(Solid.rect(x0, y0, x1, y1, 0.0, 2.5, "wall", world.name("wall")))
    start, goal = Region(0.5, 1.5, 1.5, 2.5), Region(4.5, 1.5, 5.5, 2.5)
    assert world.place(Solid.circle(1.5, 0.6, 0.2, 0.0, 0.7, "bin", "harmless_0"), keep=False) >= 0
    assert world.place(Solid.circle(3.0, 2.5, 0.25, 0.0, 0.7, "bin", "blocker"), keep=False) >= 0
    assert world.place(Solid.circle(4.5, 3.3, 0.2, 0.0, 0.7, "bin", "harmless_1"), keep=False) >= 0
    scene = world.finish("test", 0, {}, start, goal, 0.0, 3.0)
    names = [s.name for s in scene.solids]
    assert "blocker" not in names and "harmless_0" in names and "harmless_1" in names
    assert _connected(scene, mode="touch")


def test_disconnected_layout_raises():
    world = _World((0.0, 0.0, 6.0, 4.0), 0.3)
    world.add_structure(Solid.rect(2.9, 0.0, 3.1, 4.0, 0.0, 2.5, "wall", "divider"))
    with pytest.raises(GeometryError):
        world.finish("test", 0, {}, Region(0.5, 1.5, 1.5, 2.5), Region(4.5, 1.5, 5.5, 2.5), 0.0, 3.0)


# -- property tests ------------------------------------------------------------------------------------------
@settings(max_examples=6, deadline=None)
@given(seed=st.integers(min_value=0, max_value=2**32 - 1), kind=st.sampled_from(["maze", "cluttered"]))
def test_property_any_seed(seed, kind):
    scene = generate(kind, seed)
    assert scene_to_text(scene) == scene_to_text(generate(kind, seed))
    assert all(_inside(scene, s.aabb()) for s in scene.solids)
    assert _connected(scene, mode="center") and _connected(scene, mode="touch")
