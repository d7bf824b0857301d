"""Fuzz targets: world files (Scene YAML/JSON, BARN worlds and paths, ROS maps, MovingAI maps and scenarios)."""

from __future__ import annotations

import gzip
import io

import numpy as np
import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

from lidarnav.world.importers import (
    load_barn_path,
    load_barn_world,
    load_movingai_map,
    load_movingai_scen,
    load_ros_map,
    save_ros_map,
)
from lidarnav.world.io import load_scene, save_scene
from lidarnav.world.scene import Scene, Solid

from .harness import doc_inputs, fuzz_settings, inputs, run_reader


def _scene() -> Scene:
    s = Scene(bounds=(0.0, 0.0, 6.0, 4.0), name="seed")
    s.extend([Solid.circle(2.0, 2.0, 0.5, 0.0, 1.0, name="c"),
              Solid.polygon([[4.0, 1.0], [5.0, 1.0], [5.0, 2.5]], 0.0, 2.0, name="p")])
    return s


def _well_formed_scene(scene) -> None:
    assert isinstance(scene, Scene)
    b = scene.bounds
    assert len(b) == 4


SCENE_DICT = _scene().to_dict()
SCENE_DICT["materials"] = {"glass": {"color": [0.5, 0.5, 0.9], "lidar_visibility": 0.2}}
SCENE_DICT["start"] = [0.5, 0.5, 1.0, 1.0]
SCENE_DICT["goal"] = [5.0, 3.0, 5.5, 3.5]


@pytest.fixture(scope="module")
def scene_seeds(tmp_path_factory):
    d = tmp_path_factory.mktemp("scene")
    for suffix in (".yaml", ".json"):
        p = save_scene(_scene(), d / f"s{suffix}")
        assert len(load_scene(p).solids) == 2
        (d / f"m{suffix}").write_bytes(yaml.safe_dump(SCENE_DICT).encode())
    assert len(load_scene(d / "m.yaml").solids) == 2
    return [SCENE_DICT, _scene().to_dict()]


@fuzz_settings(80)
@given(data=st.data(), suffix=st.sampled_from([".yaml", ".json"]))
def test_fuzz_scene(tmp_path, scene_seeds, data, suffix):
    blob = data.draw(doc_inputs(scene_seeds, suffix[1:]), label="file bytes")
    run_reader("scene", load_scene, tmp_path / f"fuzz{suffix}", blob, _well_formed_scene)


# ---------------------------------------------------------------------------------------------------------------------
# BARN

BARN_WORLD = b"""<?xml version="1.0" ?>
<sdf version="1.6">
  <world name="default">
    <model name="ground_plane"><link name="link"><collision name="c"><geometry><plane><normal>0 0 1</normal>
      </plane></geometry></collision></link></model>
    <model name="unit_cylinder_0"><pose>-2.0 4.0 0 0 0 0</pose></model>
    <model name="unit_cylinder_1"><pose>-1.5 5.0 0.5 0 0 0</pose><link name="link"><collision name="col">
      <geometry><cylinder><radius>0.075</radius><length>1.0</length></cylinder></geometry></collision></link></model>
    <model name="box_0"><pose>0 6 0.5 0 0 0.3</pose><link name="l"><pose>0.1 0 0 0 0 0</pose>
      <collision name="b"><geometry><box><size>0.5 0.4 1.0</size></box></geometry></collision></link></model>
    <model name="mesh_0"><pose>1 1 0 0 0 0</pose><link name="l"><collision name="m"><geometry><mesh>
      <uri>x</uri></mesh></geometry></collision></link></model>
  </world>
</sdf>
"""
BARN_TOKENS = (b"<model>", b"</model>", b"<pose>", b"</pose>", b"<world>", b"<cylinder>", b"<box>", b"<size>",
               b"<radius>", b"<length>", b"<link>", b"<collision>", b"<geometry>", b"unit_cylinder_9", b"<!DOCTYPE a [",
               b"<!ENTITY e 'x'>", b"&e;", b"<?xml version='1.0' encoding='utf-16'?>")


@pytest.fixture(scope="module")
def barn_seeds(tmp_path_factory):
    p = tmp_path_factory.mktemp("barn") / "world_7.world"
    p.write_bytes(BARN_WORLD)
    s = load_barn_world(p)
    assert len(s.solids) == 3 and s.meta["world_index"] == 7
    return [BARN_WORLD]


@fuzz_settings(100)
@given(data=st.data(), gz=st.booleans())
def test_fuzz_barn_world(tmp_path, barn_seeds, data, gz):
    blob = data.draw(inputs(barn_seeds, BARN_TOKENS), label="file bytes")
    name = "world_1.world"
    if gz:
        blob = gzip.compress(blob) if data.draw(st.booleans(), label="compress after") else \
            data.draw(inputs([gzip.compress(barn_seeds[0])]), label="gz bytes")
        name += ".gz"
    run_reader("barn_world", load_barn_world, tmp_path / name, blob, _well_formed_scene)


@fuzz_settings(60)
@given(data=st.data())
def test_fuzz_barn_path(tmp_path, data):
    seeds = []
    for arr in (np.array([[0, 0], [1, 2], [3, 4]], dtype=np.int64), np.array([[0.5, 1.5]], dtype=np.float32)):
        b = io.BytesIO()
        np.save(b, arr, allow_pickle=False)
        seeds.append(b.getvalue())
    blob = data.draw(inputs(seeds), label="file bytes")

    def check(xy):
        assert xy.ndim == 2 and xy.shape[1] == 2

    run_reader("barn_path", load_barn_path, tmp_path / "path_1.npy", blob, check)


# ---------------------------------------------------------------------------------------------------------------------
# ROS map_server maps: the YAML and the image, each fuzzed


@pytest.fixture(scope="module")
def ros_map_seeds(tmp_path_factory):
    d = tmp_path_factory.mktemp("rosmap")
    y, pgm = save_ros_map(_scene(), d / "map.yaml", resolution=0.25)
    s = load_ros_map(y)
    assert len(s.solids) > 0
    meta = yaml.safe_load(y.read_text())
    p5 = pgm.read_bytes()
    # the same raster as an ascii P2 with a comment
    img = np.frombuffer(p5[-24 * 16:], dtype=np.uint8).reshape(16, 24)
    p2 = b"P2\n# c\n24 16\n255\n" + "\n".join(" ".join(map(str, r)) for r in img.tolist()).encode() + b"\n"
    (d / "p2.pgm").write_bytes(p2)
    (d / "p2.yaml").write_text(yaml.safe_dump({**meta, "image": "p2.pgm"}))
    assert len(load_ros_map(d / "p2.yaml").solids) == len(s.solids)
    return meta, [p5, p2]


PGM_TOKENS = (b"P5", b"P2", b"P6", b"65535", b"65536", b"#")


@fuzz_settings(80)
@given(data=st.data())
def test_fuzz_ros_map_yaml(tmp_path, ros_map_seeds, data):
    meta, images = ros_map_seeds
    (tmp_path / "map.pgm").write_bytes(images[0])
    blob = data.draw(doc_inputs([meta, {**meta, "mode": "raw", "negate": 1}]), label="yaml bytes")
    run_reader("ros_map_yaml", load_ros_map, tmp_path / "map.yaml", blob, _well_formed_scene,
               name_path=[tmp_path / "map.yaml", tmp_path / "map.pgm"])


@fuzz_settings(100)
@given(data=st.data(), mode=st.sampled_from(["trinary", "scale", "raw"]))
def test_fuzz_ros_map_image(tmp_path, ros_map_seeds, data, mode):
    meta, images = ros_map_seeds
    blob = data.draw(inputs(images, PGM_TOKENS), label="pgm bytes")
    (tmp_path / "img.pgm").write_bytes(blob)
    (tmp_path / "map.yaml").write_text(yaml.safe_dump({**meta, "image": "img.pgm", "mode": mode}))
    run_reader("ros_map_image", load_ros_map, tmp_path / "map.yaml", None, _well_formed_scene,
               name_path=[tmp_path / "img.pgm", tmp_path / "map.yaml"])


# ---------------------------------------------------------------------------------------------------------------------
# MovingAI

MOVINGAI_MAP = b"type octile\nheight 4\nwidth 6\nmap\n......\n.@@..T\n..G.O.\nSW....\n"
MOVINGAI_SCEN = (b"version 1\n0\tm.map\t6\t4\t0\t0\t5\t3\t6.41421356\n"
                 b"1\tm.map\t6\t4\t1\t0\t0\t3\t3.0\n")
MOVINGAI_TOKENS = (b"type", b"height", b"width", b"map", b"octile", b"@", b".", b"version", b"\t")


@pytest.fixture(scope="module")
def movingai_seeds(tmp_path_factory):
    d = tmp_path_factory.mktemp("movingai")
    (d / "m.map").write_bytes(MOVINGAI_MAP)
    (d / "m.scen").write_bytes(MOVINGAI_SCEN)
    assert len(load_movingai_map(d / "m.map").solids) > 0
    assert len(load_movingai_scen(d / "m.scen")) == 2
    return [MOVINGAI_MAP], [MOVINGAI_SCEN]


@fuzz_settings(100)
@given(data=st.data())
def test_fuzz_movingai_map(tmp_path, movingai_seeds, data):
    blob = data.draw(inputs(movingai_seeds[0], MOVINGAI_TOKENS), label="file bytes")
    run_reader("movingai_map", load_movingai_map, tmp_path / "fuzz.map", blob, _well_formed_scene)


@fuzz_settings(80)
@given(data=st.data())
def test_fuzz_movingai_scen(tmp_path, movingai_seeds, data):
    blob = data.draw(inputs(movingai_seeds[1], MOVINGAI_TOKENS), label="file bytes")

    def check(rows):
        assert isinstance(rows, list) and all(0 <= r["sx"] < r["width"] for r in rows)

    run_reader("movingai_scen", load_movingai_scen, tmp_path / "fuzz.scen", blob, check)


def test_barn_world_entity_expansion_refused(tmp_path):
    """A "billion laughs" world: expat's amplification limit stops it, and the loader reports it as a WorldFileError."""
    from lidarnav.errors import WorldFileError

    from .harness import TIME_LIMIT_S, time_limit

    ents = "".join(f'<!ENTITY l{i} "{f"&l{i - 1};" * 10}">\n' for i in range(1, 10))
    text = f'<?xml version="1.0"?>\n<!DOCTYPE w [\n<!ENTITY l0 "lollollol">\n{ents}]>\n' \
           '<sdf><world><model name="&l9;"/></world></sdf>\n'
    p = tmp_path / "world_1.world"
    p.write_text(text)
    with pytest.raises(WorldFileError, match="<xml>") as ei, time_limit(TIME_LIMIT_S, "billion laughs"):
        load_barn_world(p)
    assert str(p) in str(ei.value)


@pytest.mark.parametrize(
    "name, blob",
    [
        ("pgm_p5", b"P5\n1000000 1000000\n255\n" + b"\0" * 64),
        ("pgm_p2", b"P2\n1000000 1000000\n255\n0 0 0\n"),
        ("movingai", b"type octile\nheight 1000000000000\nwidth 1000000000000\nmap\n..\n"),
    ],
)
def test_huge_claimed_grid_refused_before_allocating(tmp_path, ros_map_seeds, movingai_seeds, name, blob):
    import tracemalloc

    from lidarnav.errors import WorldFileError

    from .harness import TIME_LIMIT_S, time_limit

    if name == "movingai":
        p = tmp_path / "huge.map"
        p.write_bytes(blob)
        call, named = (lambda: load_movingai_map(p)), p
    else:
        (tmp_path / "huge.pgm").write_bytes(blob)
        p = tmp_path / "huge.yaml"
        p.write_text(yaml.safe_dump({"image": "huge.pgm", "resolution": 0.05, "origin": [0, 0, 0]}))
        call, named = (lambda: load_ros_map(p)), tmp_path / "huge.pgm"
    tracemalloc.start()
    try:
        with pytest.raises(WorldFileError) as ei, time_limit(TIME_LIMIT_S, name):
            call()
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert str(named) in str(ei.value)
    assert peak < 8 * 2**20, f"{name}: {peak / 2**20:.0f} MB allocated before refusing"
