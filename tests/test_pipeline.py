"""Pipelines from config, the paper presets, and the perceive CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from lidarnav.cli import app
from lidarnav.errors import ConfigError
from lidarnav.io.pointcloud_io import read_cloud, write_cloud
from lidarnav.perception.pipeline import PRESETS, Pipeline, available_stages
from lidarnav.pointcloud import PointCloud
from lidarnav.robot import RobotState
from lidarnav.sensors import Lidar3D, packed_for
from lidarnav.world.generators import generate


@pytest.fixture(scope="module")
def sweep() -> PointCloud:
    scene = generate("warehouse", 3)
    x, y = scene.start.center
    return Lidar3D(seed=1).read(packed_for(scene), 0, RobotState(x, y, 0.3)).cloud


def test_all_preset_stages_exist():
    names = set(available_stages())
    for preset in PRESETS.values():
        for st in preset:
            assert st["stage"] in names


def test_paper000_gives_exactly_1080_points_inside_the_cuboid(sweep):
    pipe = Pipeline.preset("paper000")
    out = pipe(sweep)
    assert out.xyz.shape == (1080, 3)
    box = PRESETS["paper000"][0]
    lo, hi = np.array(box["min_xyz"]), np.array(box["max_xyz"])
    assert np.all((out.xyz >= lo - 1e-6) & (out.xyz <= hi + 1e-6))
    assert [r.name for r in pipe.last_report] == ["crop_box", "random_sample"]
    # deterministic for a fixed seed
    assert np.array_equal(Pipeline.preset("paper000")(sweep).xyz, out.xyz)


def test_paper004_reports_every_stage_and_marks_ground(sweep):
    pipe = Pipeline.preset("paper004")
    out, report = pipe.run(sweep)
    assert [r.name for r in report] == [s["stage"] for s in PRESETS["paper004"]]
    assert report[0].points_in == len(sweep) and report[-1].points_out == len(out)
    assert all(r.points_out <= r.points_in for r in report)
    assert "ground" in out.fields
    g = out.fields["ground"].astype(bool)
    assert 0 < g.sum() < len(out)
    assert np.median(out.xyz[g, 2]) < np.median(out.xyz[~g, 2])


def test_empty_cloud_flows_through_presets():
    empty = PointCloud(np.zeros((0, 3), np.float32), {"ring": np.zeros(0, np.uint16), "t": np.zeros(0, np.float32)})
    for name in PRESETS:
        out = Pipeline.preset(name)(empty)
        assert len(out) == 0 or name == "paper000"  # paper000 pads to 1080 only when there is something to pad
        assert np.all(np.isfinite(out.xyz))


def test_nan_points_are_dropped_and_counted(sweep):
    xyz = sweep.xyz.copy()
    xyz[:100] = np.nan
    xyz[100:150, 1] = np.inf
    pipe = Pipeline.preset("paper004")
    out, report = pipe.run(sweep.with_xyz(xyz))
    assert report[0].info.get("removed") == 150
    assert np.all(np.isfinite(out.xyz))


def test_yaml_round_trip_and_errors(tmp_path):
    cfg = tmp_path / "p.yaml"
    cfg.write_text(yaml.safe_dump([{"stage": "voxel_grid", "leaf": 0.25}, {"stage": "remove_nonfinite"}]))
    pipe = Pipeline.resolve(str(cfg))
    assert [s.stage_name for s in pipe.stages] == ["voxel_grid", "remove_nonfinite"]
    again = Pipeline.from_config(pipe.to_config())
    assert again.to_config() == pipe.to_config()
    with pytest.raises(ConfigError, match="unknown stage"):
        Pipeline.from_config([{"stage": "no_such_stage"}])
    with pytest.raises(ConfigError, match="voxel_grid"):
        Pipeline.from_config([{"stage": "voxel_grid", "leaf": -1.0}])
    with pytest.raises(ConfigError, match="neither a pipeline preset"):
        Pipeline.resolve("nonexistent.yaml")


def test_perceive_cli_json(tmp_path, sweep):
    src = tmp_path / "sweep.pcd"
    write_cloud(src, sweep)
    out = tmp_path / "out.ply"
    png = tmp_path / "out.png"
    res = CliRunner().invoke(app, ["perceive", str(src), "--pipeline", "paper004", "-o", str(out), "--png", str(png),
                                   "--json"])
    assert res.exit_code == 0, res.output
    rec = json.loads(res.output.strip().splitlines()[-1])
    assert rec["points_in"] == len(sweep)
    assert rec["points_out"] == len(read_cloud(out))
    assert [s["name"] for s in rec["stages"]] == [s["stage"] for s in PRESETS["paper004"]]
    assert all({"name", "points", "ms"} <= set(s) for s in rec["stages"])
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_perceive_cli_bad_file(tmp_path):
    bad = tmp_path / "bad.bin"
    bad.write_bytes(b"\x00" * 15)
    res = CliRunner().invoke(app, ["perceive", str(bad), "--pipeline", "paper000"])
    assert res.exit_code == 2 and "bad.bin" in res.output


def test_overrides_set_stage_parameters():
    pipe = Pipeline.resolve("paper004", {"ground_linefit.sensor_height": 1.73, "voxel_grid.leaf": 0.3})
    params = {s.stage_name: s.params() for s in pipe.stages}
    assert params["voxel_grid"]["leaf"] in (0.3, (0.3, 0.3, 0.3)) or np.allclose(params["voxel_grid"]["leaf"], 0.3)
    assert params["ground_linefit"]["sensor_height"] == pytest.approx(1.73)
    with pytest.raises(ConfigError, match="override"):
        Pipeline.resolve("paper004", {"no_stage.x": 1})


def test_paper004_statistical_stage_on_a_sweep_equals_open3d(sweep):
    # the preset's statistical_outlier takes the spherical-grid k-NN on a sweep; its inliers are Open3D's, exactly
    o3d = pytest.importorskip("open3d")
    from lidarnav.perception import filters as F

    params = next(st for st in PRESETS["paper004"] if st["stage"] == "statistical_outlier")
    xyz = np.ascontiguousarray(sweep.xyz, np.float64)
    assert F._sph_knn_means(xyz, params["mean_k"]) is not None, "the sweep goes through the grid"
    stage = F.StatisticalOutlier(mean_k=params["mean_k"], std_ratio=params["std_ratio"])
    ours = stage(PointCloud(sweep.xyz, {"id": np.arange(len(sweep))})).fields["id"]
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz))
    _, ref = pc.remove_statistical_outlier(nb_neighbors=params["mean_k"], std_ratio=params["std_ratio"])
    np.testing.assert_array_equal(ours, np.sort(np.asarray(ref)))
    assert 0 < stage.last_info["removed"] < len(sweep)
