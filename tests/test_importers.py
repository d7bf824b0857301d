"""Importers: BARN worlds and paths, ROS map_server maps, MovingAI maps and scenarios, dispatch."""

from __future__ import annotations

import gzip
import math
import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image

from lidarnav.errors import WorldFileError
from lidarnav.world import grid as grid_mod
from lidarnav.world.grid import rasterize
from lidarnav.world.importers import (
    barn_reference_length,
    import_world,
    load_barn_path,
    load_barn_world,
    load_movingai_grid,
    load_movingai_map,
    load_movingai_scen,
    load_ros_map,
    movingai_cell_to_world,
    movingai_world_to_cell,
    save_movingai_map,
    save_ros_map,
)
from lidarnav.world.io import save_scene
from lidarnav.world.scene import Scene, Solid

BARN_WORLDS = [1, 2, 50, 151, 299]


def _sub(data_dir: Path, *parts: str) -> Path:
    p = data_dir.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"dataset not found at {p}; set LIDARNAV_DATA")
    return p


def _assert_error(exc: pytest.ExceptionInfo, path: Path, field: str) -> None:
    e = exc.value
    assert e.path == str(path)
    assert e.field == field
    assert str(path) in str(e) and field in str(e)


# -- BARN --------------------------------------------------------------------------------------


@pytest.mark.parametrize("n", BARN_WORLDS)
def test_barn_world_matches_readme(data_dir, n):
    path = _sub(data_dir, "barn", "worlds", f"world_{n}.world.gz")
    scene = load_barn_world(path)
    text = gzip.decompress(path.read_bytes()).decode()
    declared = len(re.findall(r"<model name='unit_cylinder_\d+'>", text.split("<state")[0]))
    assert len(scene.solids) == declared > 0
    c = np.array([s.center for s in scene.solids])
    i = (-0.075 - c[:, 0]) / 0.15
    j = (c[:, 1] - 0.075) / 0.15
    assert np.abs(i - np.round(i)).max() < 1e-6 / 0.15 and np.abs(j - np.round(j)).max() < 1e-6 / 0.15
    assert np.round(i).min() >= 0 and np.round(i).max() <= 29
    assert np.round(j).min() >= 0 and np.round(j).max() <= 63
    assert all(s.kind == "circle" and s.radius == pytest.approx(0.075) and s.material == "obstacle"
               for s in scene.solids)
    assert all(s.z_min == 0.0 and s.z_max == pytest.approx(0.5) for s in scene.solids)  # 1 m, centred at z=0
    assert scene.start.center == pytest.approx((-2.25, 3.0))
    assert scene.goal.center == pytest.approx((-2.25, 13.0))
    assert scene.start_yaw == pytest.approx(1.57)
    assert scene.meta == {"source": "barn", "world_index": n, "goal_tolerance": 1.0}
    x0, y0, x1, y1 = scene.bounds
    ax = np.array([s.aabb() for s in scene.solids])
    assert x0 <= ax[:, 0].min() - 1.5 and y0 <= ax[:, 1].min() - 1.5
    assert x1 >= ax[:, 2].max() + 1.5 and y1 >= 13.0 + 1.5
    for v in scene.bounds:  # on the cylinder lattice, so a 0.15 m grid puts one cylinder per cell
        assert abs(v / 0.15 - round(v / 0.15)) < 1e-9


@pytest.mark.parametrize("n", BARN_WORLDS)
def test_barn_reference_path_is_free(data_dir, n):
    scene = load_barn_world(_sub(data_dir, "barn", "worlds", f"world_{n}.world.gz"))
    xy = load_barn_path(_sub(data_dir, "barn", "path_files", f"path_{n}.npy"))
    assert xy.ndim == 2 and xy.shape[1] == 2 and len(xy) > 10
    x0, y0, x1, y1 = scene.bounds
    assert np.all((xy[:, 0] > x0) & (xy[:, 0] < x1) & (xy[:, 1] > y0) & (xy[:, 1] < y1))
    occ = rasterize(scene, 0.15)
    assert np.mean(~occ.occupied_at(xy[:, 0], xy[:, 1])) >= 0.95
    length = barn_reference_length(xy)
    pts = np.vstack([[-2.25, 3.0], xy, [-2.25, 13.0]])
    assert length == pytest.approx(sum(math.dist(a, b) for a, b in zip(pts[:-1], pts[1:], strict=True)))
    assert length >= 10.0


def test_barn_plain_world_and_dispatch(data_dir, tmp_path):
    src = _sub(data_dir, "barn", "worlds", "world_1.world.gz")
    plain = tmp_path / "world_1.world"
    plain.write_bytes(gzip.decompress(src.read_bytes()))
    a, b = load_barn_world(src), import_world(plain)
    assert [s.center for s in a.solids] == [s.center for s in b.solids]
    assert b.meta["world_index"] == 1


SDF_BOX = """<?xml version='1.0'?>
<sdf version='1.6'><world name='default'>
  <model name='ground_plane'><link name='link'><collision name='c'><geometry><plane><normal>0 0 1</normal>
  </plane></geometry></collision></link></model>
  <model name='crate'><static>1</static><pose frame=''>1 2 0 0 0 1.5707963267948966</pose>
    <link name='link'><pose>0.5 0 0.25 0 0 0</pose><collision name='c'><geometry><box><size>0.4 0.2 0.5</size>
    </box></geometry></collision></link></model>
  <model name='unit_cylinder_0'><pose>-1 -1 0 0 0 0</pose><link name='link'><collision name='c'><geometry>
    <cylinder><radius>0.2</radius><length>2</length></cylinder></geometry></collision></link></model>
  <model name='statue'><pose>3 3 0 0 0 0</pose><link name='link'><collision name='c'><geometry>
    <mesh><uri>model://statue.dae</uri></mesh></geometry></collision></link></model>
</world></sdf>"""


def test_barn_box_models_and_pose_composition(tmp_path):
    path = tmp_path / "custom.world"
    path.write_text(SDF_BOX)
    scene = load_barn_world(path)
    by_name = {s.name: s for s in scene.solids}
    assert set(by_name) == {"crate", "unit_cylinder_0"}
    crate = by_name["crate"]
    assert crate.kind == "polygon"
    bx = crate.aabb()  # link offset 0.5 along the model's x (rotated to +y); box turned by 90 degrees
    assert bx == pytest.approx((1 - 0.1, 2.5 - 0.2, 1 + 0.1, 2.5 + 0.2))
    assert (crate.z_min, crate.z_max) == pytest.approx((0.0, 0.5))
    cyl = by_name["unit_cylinder_0"]
    assert cyl.radius == pytest.approx(0.2) and (cyl.z_min, cyl.z_max) == (0.0, 1.0)
    assert scene.meta["skipped_models"] == ["statue"] and "world_index" not in scene.meta


# -- MovingAI ----------------------------------------------------------------------------------


def _movingai_maps(data_dir: Path) -> list[Path]:
    maps = sorted(_sub(data_dir, "movingai").rglob("*.map"))
    if not maps:
        pytest.skip("no MovingAI .map files found")
    return maps


def test_movingai_round_trip_every_map(data_dir, tmp_path):
    for path in _movingai_maps(data_dir):
        grid = load_movingai_grid(path)
        scene = load_movingai_map(path)
        h, w = grid.shape
        assert scene.bounds == (0.0, 0.0, float(w), float(h))
        assert all(s.material == "wall" for s in scene.solids)
        out = save_movingai_map(scene, tmp_path / path.name)
        assert np.array_equal(load_movingai_grid(out), grid), path.name


def test_movingai_scenarios_are_passable(data_dir):
    for path in _movingai_maps(data_dir):
        scen = path.with_name(path.name + ".scen")
        if not scen.exists():
            continue
        grid = load_movingai_grid(path)
        rows = load_movingai_scen(scen)
        assert rows, scen.name
        h, w = grid.shape
        assert all(r["width"] == w and r["height"] == h for r in rows)
        sx, sy, gx, gy = (np.array([r[k] for r in rows]) for k in ("sx", "sy", "gx", "gy"))
        assert not grid[sy, sx].any() and not grid[gy, gx].any(), scen.name
        assert all(r["optimal_length"] >= 0 for r in rows)


def test_movingai_orientation_and_crlf(tmp_path):
    path = tmp_path / "tiny.map"
    path.write_bytes(b"type octile\r\nheight 3\r\nwidth 4\r\nmap\r\n@...\r\n..T.\r\n...G\r\n")
    grid = load_movingai_grid(path)
    assert grid.tolist() == [[True, False, False, False], [False, False, True, False], [False] * 4]
    scene = load_movingai_map(path, cell_size=0.5)
    assert scene.bounds == (0.0, 0.0, 2.0, 1.5)
    occ = rasterize(scene, 0.5)
    assert np.array_equal(occ.data, np.flipud(grid))  # row 0 of the file is the top of the world
    wx, wy = movingai_cell_to_world(0, 0, 3, 0.5)
    assert (wx, wy) == (0.25, 1.25) and occ.occupied_at(wx, wy)
    assert not occ.occupied_at(*movingai_cell_to_world(3, 2, 3, 0.5))
    xs, ys = np.meshgrid(np.arange(4), np.arange(3))
    bx, by = movingai_world_to_cell(*movingai_cell_to_world(xs, ys, 3, 0.5), 3, 0.5)
    assert np.array_equal(bx, xs) and np.array_equal(by, ys)


def test_movingai_bad_char_and_bad_scen(tmp_path):
    path = tmp_path / "bad.map"
    path.write_text("type octile\nheight 3\nwidth 3\nmap\n...\n.@.\n.x.\n")
    with pytest.raises(WorldFileError) as exc:
        load_movingai_grid(path)
    _assert_error(exc, path, "line 7")
    assert "'x'" in str(exc.value) and "column 2" in str(exc.value)
    short = tmp_path / "short.map"
    short.write_text("type octile\nheight 3\nwidth 3\nmap\n...\n..\n")
    with pytest.raises(WorldFileError) as exc:
        load_movingai_grid(short)
    _assert_error(exc, short, "line 6")
    scen = tmp_path / "bad.map.scen"
    scen.write_text("version 1\n0\tbad.map\t3\t3\t0\t0\t2\t2\t2.82842712\n"
                    "0\tbad.map\t3\t3\t0\tzero\t2\t2\t1\n")
    with pytest.raises(WorldFileError) as exc:
        load_movingai_scen(scen)
    _assert_error(exc, scen, "line 3")


# -- ROS map_server ----------------------------------------------------------------------------


def _hand_scene() -> Scene:
    scene = Scene(bounds=(-1.0, 0.5, 3.33, 2.97))
    scene.add(Solid.rect(-1.0, 0.5, 3.33, 0.6))
    scene.add(Solid.rect(0.2, 1.0, 0.45, 2.5, material="shelf"))
    scene.add(Solid.circle(2.1, 1.9, 0.37))
    scene.add(Solid.box(1.2, 2.0, 0.8, 0.3, yaw=0.6, material="wood"))
    scene.add(Solid.rect(2.5, 0.8, 3.0, 1.2, material="unknown"))
    scene.add(Solid.rect(-0.8, 2.0, -0.2, 2.9, z_min=2.5, z_max=3.0))  # above the band: not in the map
    return scene


def test_ros_map_round_trip(tmp_path):
    scene = _hand_scene()
    yaml_path, pgm_path = save_ros_map(scene, tmp_path / "maps" / "hand.yaml", resolution=0.05)
    assert pgm_path == tmp_path / "maps" / "hand.pgm" and pgm_path.read_bytes().startswith(b"P5")
    meta = yaml.safe_load(yaml_path.read_text())
    assert meta == {"image": "hand.pgm", "resolution": 0.05, "origin": [-1.0, 0.5, 0.0], "negate": 0,
                    "occupied_thresh": 0.65, "free_thresh": 0.196, "mode": "trinary"}
    loaded = load_ros_map(yaml_path)
    original = rasterize(scene, 0.05)
    again = rasterize(loaded, 0.05)
    assert again.data.shape == original.data.shape
    assert np.array_equal(again.data, original.data)
    assert again.origin == original.origin
    assert loaded.meta == {"source": "ros_map", "resolution": 0.05}
    assert {s.material for s in loaded.solids} == {"wall", "unknown"}
    free = load_ros_map(yaml_path, unknown_as="free")
    assert {s.material for s in free.solids} == {"wall"}
    assert rasterize(free, 0.05).data.sum() < original.data.sum()
    as_occ = load_ros_map(yaml_path, unknown_as="occupied")
    assert np.array_equal(rasterize(as_occ, 0.05).data, original.data)
    assert isinstance(import_world(yaml_path), Scene)


P2_IMAGE = """P2
# a 4 x 3 test map
4 3
# maxval follows
255
0 254 254 254
254 205 254 254
254 254 254 0
"""


def test_ros_map_ascii_pgm_and_negate(tmp_path):
    (tmp_path / "a.pgm").write_text(P2_IMAGE)
    doc = {"image": "a.pgm", "resolution": 0.5, "origin": [1.0, -2.0, 0.0], "occupied_thresh": 0.65,
           "free_thresh": 0.196}
    (tmp_path / "a.yaml").write_text(yaml.safe_dump(doc))
    scene = load_ros_map(tmp_path / "a.yaml", wall_height=1.5)
    assert scene.bounds == (1.0, -2.0, 3.0, -0.5)
    occ = rasterize(scene, 0.5, z_band=(0.0, 1.0)).data
    expect = np.flipud(np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 0, 1]], dtype=bool))
    assert np.array_equal(occ, expect)
    unknown = [s for s in scene.solids if s.material == "unknown"]
    assert len(unknown) == 1 and unknown[0].aabb() == pytest.approx((1.5, -1.5, 2.0, -1.0))
    assert all(s.z_max == 1.5 for s in scene.solids)
    (tmp_path / "n.yaml").write_text(yaml.safe_dump({**doc, "negate": 1}))
    neg = rasterize(load_ros_map(tmp_path / "n.yaml", unknown_as="free"), 0.5).data
    pixels = np.array([[int(v) for v in row.split()] for row in P2_IMAGE.splitlines()[-3:]])
    assert np.array_equal(neg, np.flipud(pixels != 0))  # negated: p = v / 255, so 205 is occupied too


def test_ros_map_16bit_and_png(tmp_path):
    img = np.array([[0, 65535], [65535, 30000]], dtype=">u2")
    (tmp_path / "w.pgm").write_bytes(b"P5\n2 2\n65535\n" + img.tobytes())
    (tmp_path / "w.yaml").write_text("image: w.pgm\nresolution: 1.0\norigin: [0, 0, 0]\n")
    occ = rasterize(load_ros_map(tmp_path / "w.yaml", unknown_as="free"), 1.0).data
    assert occ.tolist() == [[False, False], [True, False]]  # p(30000) = 0.54: unknown, read as free
    Image.fromarray(np.array([[0, 255, 255], [255, 255, 0]], dtype=np.uint8)).save(tmp_path / "m.png")
    (tmp_path / "m.yaml").write_text("image: m.png\nresolution: 0.1\norigin: [0.0, 0.0, 0.0]\n")
    occ = rasterize(load_ros_map(tmp_path / "m.yaml"), 0.1).data
    assert occ.tolist() == [[False, False, True], [True, False, False]]


# -- bad input ---------------------------------------------------------------------------------


def test_bad_barn_inputs(tmp_path):
    gz = tmp_path / "world_7.world.gz"
    gz.write_bytes(gzip.compress(SDF_BOX.encode())[:60])
    with pytest.raises(WorldFileError) as exc:
        load_barn_world(gz)
    _assert_error(exc, gz, "<gzip>")
    nopose = tmp_path / "nopose.world"
    nopose.write_text("<sdf version='1.6'><world name='w'><model name='unit_cylinder_12'><static>1</static>"
                      "<link name='link'><collision name='c'><geometry><cylinder><radius>0.075</radius>"
                      "</cylinder></geometry></collision></link></model></world></sdf>")
    with pytest.raises(WorldFileError) as exc:
        load_barn_world(nopose)
    _assert_error(exc, nopose, "model unit_cylinder_12/pose")
    broken = tmp_path / "broken.world"
    broken.write_text("<sdf><world><model name='a'>")
    with pytest.raises(WorldFileError) as exc:
        load_barn_world(broken)
    _assert_error(exc, broken, "<xml>")
    tilted = tmp_path / "tilted.world"
    tilted.write_text(SDF_BOX.replace("<pose>-1 -1 0 0 0 0</pose>", "<pose>-1 -1 0 0.3 0 0</pose>"))
    with pytest.raises(WorldFileError) as exc:
        load_barn_world(tilted)
    _assert_error(exc, tilted, "model unit_cylinder_0/link link/collision c/geometry")
    far = tmp_path / "far.world"  # finite but absurd (found by the fuzzer: the extent overflowed the lattice)
    far.write_text(SDF_BOX.replace("<pose>-1 -1 0 0 0 0</pose>", "<pose>1e308 -1 0 0 0 0</pose>"))
    with pytest.raises(WorldFileError) as exc:
        load_barn_world(far)
    _assert_error(exc, far, "model unit_cylinder_0/pose")
    npy = tmp_path / "path_1.npy"
    np.save(npy, np.zeros((3, 3)))
    with pytest.raises(WorldFileError) as exc:
        load_barn_path(npy)
    _assert_error(exc, npy, "<npy>")


def test_bad_ros_map_inputs(tmp_path):
    (tmp_path / "a.pgm").write_text(P2_IMAGE)
    y = tmp_path / "nores.yaml"
    y.write_text("image: a.pgm\norigin: [0.0, 0.0, 0.0]\n")
    with pytest.raises(WorldFileError) as exc:
        load_ros_map(y)
    _assert_error(exc, y, "resolution")
    y.write_text("image: a.pgm\nresolution: 0.1\norigin: [0.0, 0.0, 0.3]\n")
    with pytest.raises(WorldFileError) as exc:
        load_ros_map(y)
    _assert_error(exc, y, "origin")
    y.write_text("image: missing.pgm\nresolution: 0.1\norigin: [0.0, 0.0, 0.0]\n")
    with pytest.raises(WorldFileError) as exc:
        load_ros_map(y)
    _assert_error(exc, y, "image")
    bad = tmp_path / "bad.pgm"
    y.write_text("image: bad.pgm\nresolution: 0.1\norigin: [0.0, 0.0, 0.0]\n")
    for content, field in ((b"P6\n2 2\n255\n" + bytes(12), "header.magic"),
                           (b"P5\n2 x\n255\n" + bytes(4), "header.height"),
                           (b"P5\n2 2\n", "header.maxval"),
                           (b"P5\n2 2\n255\n" + bytes(3), "raster")):
        bad.write_bytes(content)
        with pytest.raises(WorldFileError) as exc:
            load_ros_map(y)
        _assert_error(exc, bad, field)


def test_import_world_dispatch(tmp_path):
    scene = _hand_scene()
    for name in ("s.yaml", "s.json"):
        save_scene(scene, tmp_path / name)
        assert len(import_world(tmp_path / name)) == len(scene)
    other = tmp_path / "other.yml"
    other.write_text("foo: 1\n")
    with pytest.raises(WorldFileError) as exc:
        import_world(other)
    _assert_error(exc, other, "<root>")
    unknown = tmp_path / "scene.obj"
    unknown.write_text("v 0 0 0\n")
    with pytest.raises(WorldFileError) as exc:
        import_world(unknown)
    _assert_error(exc, unknown, "<suffix>")
    m = tmp_path / "t.map"
    m.write_text("type octile\nheight 1\nwidth 2\nmap\n@.\n")
    assert import_world(m, cell_size=2.0).bounds == (0.0, 0.0, 4.0, 2.0)


# -- the rasteriser's rectangle fast path ------------------------------------------------------


@pytest.mark.parametrize("mode", ["center", "touch"])
def test_rectangle_fast_path_matches_general_path(monkeypatch, mode):
    rng = np.random.default_rng(7)

    def coord(origin: float) -> float:  # on cell edges and centres (0.05 steps) half the time
        if rng.random() < 0.5:
            return float(rng.uniform(-2, 4.5))
        return origin + 0.05 * int(rng.integers(-4, 110))

    def size() -> float:
        return float(rng.uniform(0.01, 1.5)) if rng.random() < 0.5 else 0.05 * int(rng.integers(1, 20))

    scene = Scene(bounds=(-1.3, 0.2, 4.1, 3.9))
    for _ in range(300):
        x0, y0 = coord(-1.3), coord(0.2)
        scene.add(Solid.rect(x0, y0, x0 + size(), y0 + size()))
    fast = rasterize(scene, 0.1, mode=mode).data
    monkeypatch.setattr(grid_mod, "_axis_rect", lambda v: None)
    slow = rasterize(scene, 0.1, mode=mode).data
    assert fast.any() and np.array_equal(fast, slow)
