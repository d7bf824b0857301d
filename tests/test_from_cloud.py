"""Point-cloud map → Scene: round trip on simulated maps of generated worlds, synthetic clouds, bad input, CLI."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage
from typer.testing import CliRunner

from lidarnav.cli import app
from lidarnav.errors import ConfigError, WorldFileError
from lidarnav.eval.loop3d import occupancy_overlap, survey_cloud, survey_poses
from lidarnav.io.pointcloud_io import write_cloud
from lidarnav.pointcloud import PointCloud
from lidarnav.sim.simulator import Simulator
from lidarnav.world.from_cloud import FromCloudConfig, estimate_ground_z, load_cloud_world, scene_from_cloud
from lidarnav.world.generators import generate
from lidarnav.world.grid import rasterize
from lidarnav.world.io import load_scene

BAND = (0.1, 2.0)


CASES = {
    "warehouse3": ("warehouse", 3, {"size": [16.0, 12.0]}),
    "warehouse5": ("warehouse", 5, {"size": [16.0, 12.0]}),
}


@pytest.fixture(scope="module", params=list(CASES))
def round_trip(request):
    kind, seed, kw = CASES[request.param]
    scene = generate(kind, seed, **kw)
    cloud = survey_cloud(scene, survey_poses(scene, spacing=1.0))
    return request.param, scene, cloud, scene_from_cloud(cloud)


def test_round_trip_overlap(round_trip):
    name, scene, _, cw = round_trip
    m = occupancy_overlap(scene, cw.scene)
    # the acceptance figure: >= 90 % occupancy overlap (IoU, and coverage both ways)
    assert m["iou"] >= 0.90 and m["recall"] >= 0.95 and m["precision"] >= 0.90, m
    assert m["recall_1cell"] >= 0.99 and m["precision_1cell"] >= 0.97, m


def test_round_trip_scene_is_usable(round_trip, tmp_path):
    _, scene, _, cw = round_trip
    w = cw.scene
    assert abs(cw.ground_z - scene.ground_z) < 0.01
    assert w.start is not None and w.goal is not None
    sim = Simulator(w, "p3dx")
    sim.reset()  # the start region is collision-free
    assert sim.collides(*w.goal.center, 0.0) < 0
    assert rasterize(w, 0.1, BAND).inflate(0.3).connected(w.start.center, w.goal.center)
    path = w.save(tmp_path / "w.yaml") or tmp_path / "w.yaml"
    back = load_scene(path)
    assert len(back) == len(w) and back.bounds == pytest.approx(w.bounds)
    assert back.meta["from_cloud"]["solids"] == len(w)


def test_solid_heights_follow_the_cloud(round_trip):
    _, scene, _, cw = round_trip
    for shelf in [s for s in scene.solids if s.material == "shelf"]:
        cx, cy = np.mean(shelf.vertices, axis=0)
        tops = [s.z_max for s in cw.scene.solids if s.contains_xy(np.array([cx]), np.array([cy]))[0]]
        assert tops, f"no solid over shelf {shelf.name}"
        assert abs(max(tops) - shelf.z_max) < 0.35
    for s in cw.scene.solids:
        assert s.z_min == pytest.approx(cw.ground_z)


def box_cloud(rng, lo=(2.0, 3.0), hi=(3.0, 3.6), height=0.8, floor=((0, 0), (6, 6)), n=20000, offset_z=0.0):
    """Points on the four sides and top of a box plus a floor around it (not under it)."""
    pts = []
    for _ in range(n):
        f = rng.integers(5)
        z = rng.uniform(0, height)
        if f == 0:
            p = (lo[0], rng.uniform(lo[1], hi[1]), z)
        elif f == 1:
            p = (hi[0], rng.uniform(lo[1], hi[1]), z)
        elif f == 2:
            p = (rng.uniform(lo[0], hi[0]), lo[1], z)
        elif f == 3:
            p = (rng.uniform(lo[0], hi[0]), hi[1], z)
        else:
            p = (rng.uniform(lo[0], hi[0]), rng.uniform(lo[1], hi[1]), height)
        pts.append(p)
    fl = rng.uniform(floor[0], floor[1], (4 * n, 2))
    inside = (fl[:, 0] > lo[0]) & (fl[:, 0] < hi[0]) & (fl[:, 1] > lo[1]) & (fl[:, 1] < hi[1])
    fl = fl[~inside]
    xyz = np.vstack([np.array(pts), np.column_stack([fl, np.zeros(len(fl))])])
    xyz[:, 2] += offset_z
    return xyz


@pytest.mark.parametrize("offset_z", [0.0, -0.35, 1.2])
def test_box_becomes_one_filled_solid(offset_z):
    xyz = box_cloud(np.random.default_rng(0), offset_z=offset_z)
    cw = scene_from_cloud(xyz)
    assert cw.ground_z == pytest.approx(offset_z, abs=0.01)
    occ = cw.grid
    cx, cy = occ.world_to_cell(np.array([2.5]), np.array([3.3]))
    assert occ.data[cy[0], cx[0]]  # the inside of the box is filled
    lab, n = ndimage.label(occ.data)
    assert n == 1
    area = occ.data.sum() * occ.resolution**2
    assert area == pytest.approx(1.0 * 0.6, rel=0.15)
    assert 1 <= len(cw.scene) <= 3  # a rectangle, up to a ragged cell column on a border-aligned face
    boxes = np.array([s.aabb() for s in cw.scene.solids])
    x0, y0 = boxes[:, :2].min(axis=0)
    x1, y1 = boxes[:, 2:].max(axis=0)
    assert (x0, y0, x1, y1) == pytest.approx((2.0, 3.0, 3.0, 3.6), abs=0.051)
    for s in cw.scene.solids:
        assert s.z_max - s.z_min == pytest.approx(0.8, abs=0.03)


def test_small_components_are_removed():
    rng = np.random.default_rng(1)
    xyz = box_cloud(rng)
    speck = np.array([[5.0, 5.0, 0.5], [5.01, 5.01, 0.6]])  # two stray points: one cell
    cw = scene_from_cloud(np.vstack([xyz, speck]))
    assert cw.info["removed_components"] >= 1
    assert not cw.grid.occupied_at(np.array([5.0]), np.array([5.0]))[0]
    keep = scene_from_cloud(np.vstack([xyz, speck]), min_component_cells=1)
    assert keep.grid.occupied_at(np.array([5.0]), np.array([5.0]))[0]


def test_height_band_drops_overhead_and_low_points():
    rng = np.random.default_rng(2)
    xyz = box_cloud(rng)
    beam = np.column_stack([rng.uniform(0.5, 1.5, 3000), rng.uniform(0.5, 0.6, 3000), rng.uniform(2.5, 2.6, 3000)])
    cw = scene_from_cloud(np.vstack([xyz, beam]), z_max=2.0)
    assert not cw.grid.occupied_at(np.array([1.0]), np.array([0.55]))[0]  # an overhead beam is no obstacle
    cw2 = scene_from_cloud(np.vstack([xyz, beam]), z_max=3.0)
    assert cw2.grid.occupied_at(np.array([1.0]), np.array([0.55]))[0]


def test_ground_field_is_used():
    xyz = box_cloud(np.random.default_rng(3))
    ground = np.abs(xyz[:, 2]) <= 0.05  # what the height rule (ground_tolerance 5 cm) picks
    cloud = PointCloud(xyz, {"ground": ground})
    a = scene_from_cloud(cloud, ground="field")
    b = scene_from_cloud(xyz)
    np.testing.assert_array_equal(a.grid.data, b.grid.data)
    assert a.info["ground_points"] == int(ground.sum())
    # a field that calls everything below 0.5 m ground removes the lower part of the box: fewer band points
    c = scene_from_cloud(PointCloud(xyz, {"ground": xyz[:, 2] < 0.5}), ground="field", ground_z=0.0)
    assert c.info["band_points"] < b.info["band_points"]
    with pytest.raises(WorldFileError, match="field ground"):
        scene_from_cloud(xyz, ground="field")


def test_estimate_ground_z_ignores_a_lower_outlier_layer():
    rng = np.random.default_rng(4)
    z = np.concatenate([rng.normal(0.3, 0.005, 5000), rng.uniform(0.3, 3.0, 4000), rng.normal(-2.0, 0.01, 50)])
    assert estimate_ground_z(z) == pytest.approx(0.3, abs=0.01)


@pytest.mark.parametrize(
    ("kw", "match"),
    [({"resolution": 0.0}, "resolution"), ({"z_min": 1.0, "z_max": 0.5}, "z_min < z_max"),
     ({"ground": "magic"}, "ground"), ({"min_points": 0}, "min_points"), ({"height_percentile": 101}, "percentile")],
)
def test_bad_config(kw, match):
    with pytest.raises(ConfigError, match=match):
        FromCloudConfig(**kw)


def test_bad_clouds():
    with pytest.raises(WorldFileError, match="at least 10"):
        scene_from_cloud(np.zeros((5, 3)), source="tiny.ply")
    with pytest.raises(WorldFileError, match=r"\(N, 3\)"):
        scene_from_cloud(np.zeros((50, 2)))
    flat = np.column_stack([np.random.default_rng(5).uniform(0, 5, (500, 2)), np.zeros(500)])
    with pytest.raises(WorldFileError, match="height band"):
        scene_from_cloud(flat, source="floor.ply")


def test_cli_from_cloud(tmp_path):
    xyz = box_cloud(np.random.default_rng(6)).astype(np.float32)
    ply = write_cloud(tmp_path / "map.ply", PointCloud(xyz, frame="world"))
    out = tmp_path / "world.yaml"
    res = CliRunner().invoke(app, ["world", "from-cloud", str(ply), "-o", str(out), "--resolution", "0.1",
                                   "--z-min", "0.05", "--z-max", "1.5"])
    assert res.exit_code == 0, res.output
    scene = load_scene(out)
    assert f"{len(scene)} solids" in res.output and 1 <= len(scene) <= 3
    assert scene.meta["from_cloud"]["resolution"] == 0.1 and scene.meta["from_cloud"]["z_max"] == 1.5
    assert load_cloud_world(ply, resolution=0.1).info["solids"] == len(scene)
    bad = tmp_path / "bad.ply"
    bad.write_text("ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2\n")
    res = CliRunner().invoke(app, ["world", "from-cloud", str(bad), "-o", str(tmp_path / "x.yaml")])
    assert res.exit_code == 2 and "bad.ply" in res.output
