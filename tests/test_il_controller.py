"""The ``il-cnn`` / ``il-pfeiffer`` controllers: loading, preprocessing, limits, NaN safety, reproducibility.

Step time is a benchmark, not a test: ``python benchmarks/bench_il_models.py``."""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from lidarnav.errors import CheckpointError
from lidarnav.learning import il_controller
from lidarnav.learning.il_controller import ILController, resolve_weights
from lidarnav.learning.models import build_model
from lidarnav.learning.train_il import train
from lidarnav.perception.pipeline import Pipeline
from lidarnav.planning.base import CONTROLLERS, Goal, Observation, make_controller
from lidarnav.pointcloud import PointCloud
from lidarnav.robot import Command, preset
from lidarnav.sensors.lidar import LaserScan

torch.set_num_threads(1)
STOP = Command(0.0, 0.0)


def _sweep(seed=0, n=20000) -> PointCloud:
    """A raw-sweep-like cloud in the LiDAR frame: points on walls 1..8 m away, z from -0.6 (floor) to 1.4."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(-math.pi, math.pi, n)
    r = rng.uniform(1.0, 8.0, n)
    z = rng.uniform(-0.6, 1.4, n)
    return PointCloud(np.column_stack([r * np.cos(a), r * np.sin(a), z]).astype(np.float32))


def _obs(cloud=None, pose=(1.0, 2.0, 0.3), **kw) -> Observation:
    extra = {} if cloud is None else {"cloud": cloud}
    return Observation(t=0.0, pose=pose, extra=extra, **kw)


def _ctl(kind="navcnn", size="compact", robot="p3dx", bias=None, **kw) -> ILController:
    torch.manual_seed(0)
    m = build_model(kind, size)
    if bias is not None:
        with torch.no_grad():
            m.head[-1].bias.copy_(torch.tensor(bias))
    return ILController(model_object=m, kind=kind, robot=robot, **kw)


@pytest.mark.parametrize("kind", ["navcnn", "pfeiffer"])
@pytest.mark.parametrize("robot", ["p3dx", "jackal", "turtlebot3"])
def test_output_finite_and_within_limits(kind, robot):
    r = preset(robot)
    for bias in ([0.0, 0.0], [1e3, 1e3], [-1e3, -1e3]):
        ctl = _ctl(kind, robot=robot, bias=bias)
        for seed in range(3):
            cmd = ctl.act(_obs(_sweep(seed)), Goal(4.0, -1.0))
            assert math.isfinite(cmd.v) and math.isfinite(cmd.omega)
            assert r.min_v <= cmd.v <= r.max_v and -r.max_omega <= cmd.omega <= r.max_omega
            if bias[0] == 1e3:
                assert (cmd.v, cmd.omega) == (r.max_v, r.max_omega)
            if bias[0] == -1e3:
                assert (cmd.v, cmd.omega) == (r.min_v, -r.max_omega)


@pytest.mark.parametrize("kind", ["navcnn", "pfeiffer"])
def test_nan_safety(kind):
    ctl = _ctl(kind)
    cloud = _sweep(1)
    xyz = cloud.xyz.copy()
    xyz[::3] = np.nan
    xyz[1::7] = np.inf
    cmd = ctl.act(_obs(PointCloud(xyz)), Goal(4.0, -1.0))
    assert math.isfinite(cmd.v) and math.isfinite(cmd.omega) and "stopped" not in ctl.last_info
    # non-finite pose, non-finite network output: stop with a reason
    assert ctl.act(_obs(cloud, pose=(math.nan, 0.0, 0.0)), Goal(1.0, 1.0)) == STOP
    assert "pose" in ctl.last_info["stopped"]
    bad = _ctl(kind, bias=[math.nan, 0.0])
    cmd = bad.act(_obs(cloud), Goal(4.0, -1.0))
    assert cmd == STOP and "non-finite network output" in bad.last_info["stopped"]


def test_missing_stale_inputs_and_goal_reached():
    cnn, pf = _ctl("navcnn"), _ctl("pfeiffer")
    g = Goal(4.0, -1.0)
    assert cnn.act(_obs(None), g) == STOP and "extra['cloud']" in cnn.last_info["stopped"]
    assert pf.act(_obs(None), g) == STOP and "no scan" in pf.last_info["stopped"]
    stale = Observation(t=0.0, pose=(0.0, 0.0, 0.0), extra={"cloud": _sweep(), "cloud_age": 2.0})
    assert cnn.act(stale, g) == STOP and "stale" in cnn.last_info["stopped"]
    assert cnn.act(_obs(np.zeros((0, 3), np.float32)), g) == STOP  # empty crop box
    assert "points" in cnn.last_info["stopped"]
    assert cnn.act(_obs("not a cloud"), g) == STOP
    near = Goal(1.05, 2.0, xy_tolerance=0.2)
    assert cnn.act(_obs(_sweep()), near) == STOP and cnn.last_info["stopped"] == "goal reached"


def test_cnn_sees_the_paper000_preprocessing_and_eq2_target():
    ctl = _ctl("navcnn", jit=False)
    cloud = _sweep(3)
    pose, goal = (1.0, 2.0, 0.3), Goal(4.0, -1.0, yaw=1.0)
    cmd = ctl.act(_obs(cloud, pose=pose), goal)
    x = Pipeline.preset("paper000")(cloud).xyz
    dx, dy = goal.x - pose[0], goal.y - pose[1]
    c, s = math.cos(pose[2]), math.sin(pose[2])
    t = [c * dx + s * dy, -s * dx + c * dy, goal.yaw - pose[2]]
    np.testing.assert_allclose(ctl.last_info["target"], t, atol=1e-9)
    with torch.inference_mode():
        ref = ctl.model(torch.from_numpy(x)[None], torch.tensor([t], dtype=torch.float32))[0]
    r = preset("p3dx")
    assert cmd.v == pytest.approx(min(max(float(ref[0]), r.min_v), r.max_v), abs=1e-5)
    assert cmd.omega == pytest.approx(float(ref[1]), abs=1e-5)
    # already preprocessed input goes straight in
    cmd2 = ctl.act(Observation(t=0.0, pose=pose, extra={"cloud": x, "cloud_preprocessed": True}), goal)
    assert cmd2 == cmd
    # a goal without a yaw gets the bearing from the robot
    ctl.act(_obs(cloud, pose=pose), Goal(4.0, -1.0))
    assert ctl.last_info["target"][2] == pytest.approx(math.atan2(dy, dx) - pose[2])


def test_pfeiffer_scan_from_cloud_and_from_laserscan_agree():
    ctl = _ctl("pfeiffer")
    # a ring of points at 3 m in the scan's z band: every bin reads 3 m from the cloud
    a = np.linspace(-math.pi, math.pi, 7200, endpoint=False)
    ring = np.column_stack([3 * np.cos(a), 3 * np.sin(a), np.zeros_like(a)]).astype(np.float32)
    s_cloud = ctl._scan_from_cloud(ring)
    np.testing.assert_allclose(s_cloud, 3.0, atol=1e-3)
    # a 2D LaserScan with its beams at the bin centres, some NaN / inf (read as no return = 10 m)
    ang = (-math.pi + (np.arange(720) + 0.5) * (2 * math.pi / 720)).astype(np.float32)
    rng = np.full(720, 3.0, np.float32)
    rng[:10] = np.nan
    rng[10:20] = np.inf
    scan = LaserScan(rng, ang, 0.1, 30.0)
    x, problem = ctl._scan_from_laserscan(Observation(t=0.0, pose=(0.0, 0.0, 0.0), scan=scan))
    assert problem is None and x.shape == (720,)
    np.testing.assert_allclose(x[20:], 3.0)
    np.testing.assert_allclose(x[:20], 10.0)
    cmd = ctl.act(Observation(t=0.0, pose=(0.0, 0.0, 0.0), scan=scan), Goal(2.0, 0.0))
    assert math.isfinite(cmd.v)


def test_load_by_path_registry_and_errors(tmp_path, monkeypatch):
    over = {"channels": 8, "fc": [32, 32, 16]}
    base = {"dataset": "synthetic", "synthetic": {"episodes": 4, "steps": 8}, "epochs": 1, "batch_size": 8,
            "threads": 1, "progress": False, "torchscript": False}
    train({**base, "model": {"kind": "navcnn", "size": "compact", "overrides": over},
           "checkpoint_dir": str(tmp_path / "cnn")}, log=lambda *a: None)
    train({**base, "model": {"kind": "pfeiffer", "size": "compact", "overrides": over},
           "checkpoint_dir": str(tmp_path / "pf")}, log=lambda *a: None)
    assert {"il-cnn", "il-pfeiffer"} <= set(CONTROLLERS)
    ctl = make_controller("il-cnn", model=str(tmp_path / "cnn" / "best.pt"))
    assert ctl.kind == "navcnn" and ctl.model.config.channels == 8
    cmd = ctl.act(_obs(_sweep()), Goal(4.0, -1.0))
    assert math.isfinite(cmd.v) and math.isfinite(cmd.omega)
    ctl = make_controller("il-pfeiffer", model=str(tmp_path / "pf"))  # a run folder resolves to best.pt
    assert ctl.kind == "pfeiffer"
    with pytest.raises(CheckpointError, match="expected 'navcnn'"):
        make_controller("il-cnn", model=str(tmp_path / "pf" / "best.pt"))
    monkeypatch.setattr(il_controller, "WEIGHTS_DIR", tmp_path / "no_weights")
    with pytest.raises(CheckpointError, match="il-cnn-compact.*not installed"):
        resolve_weights("il-cnn-compact")
    with pytest.raises(CheckpointError, match="neither a weights file"):
        resolve_weights(str(tmp_path / "nothing.pt"))


@pytest.mark.parametrize("size", ["compact", "paper"])
def test_full_size_sweep_step_is_reproducible(size):
    """A VLP-16-sized sweep (28,800 points) through the paper000 preprocessing and the network, step after step:
    finite commands within the robot's limits, and two fresh controllers give the same commands (the 1080-point
    sampling is seeded, so an evaluation replays). The <= 10 ms step goal is measured, not asserted here:
    ``python benchmarks/bench_il_models.py``."""
    r = preset("p3dx")
    obs, g = _obs(_sweep(0, 28800)), Goal(4.0, -1.0)
    one, two = _ctl("navcnn", size), _ctl("navcnn", size)
    cmds = [one.act(obs, g) for _ in range(3)]
    assert cmds == [two.act(obs, g) for _ in range(3)]
    for c in cmds:
        assert math.isfinite(c.v) and math.isfinite(c.omega)
        assert r.min_v <= c.v <= r.max_v and -r.max_omega <= c.omega <= r.max_omega


def test_shipped_names_point_into_the_package():
    for name, fname in il_controller.SHIPPED_MODELS.items():
        assert name.startswith(("il-cnn", "il-pfeiffer")) and fname.endswith(".pt")
    assert Path(il_controller.WEIGHTS_DIR).parent.name == "learning"


@pytest.mark.parametrize("name", sorted(il_controller.SHIPPED_MODELS))
def test_committed_weights_match_their_provenance(name):
    """Each committed weights file has a provenance record whose sha256 is that file's (a retrained file swapped in
    without its record would fail here), naming configs that exist and the commands that rebuild it."""
    weights = Path(il_controller.WEIGHTS_DIR) / il_controller.SHIPPED_MODELS[name]
    if not weights.is_file():
        pytest.skip(f"{name} is not committed")
    prov = json.loads((weights.parent / f"{name}.provenance.json").read_text())
    assert prov["weights"] == weights.name
    assert prov["weights_sha256"] == hashlib.sha256(weights.read_bytes()).hexdigest()
    repo = Path(__file__).resolve().parents[1]
    assert prov["configs"] and all((repo / c).is_file() for c in prov["configs"])
    assert any(cmd.startswith("lidarnav train il --config ") for cmd in prov["reproduce"])
    assert any(weights.name in cmd for cmd in prov["reproduce"])  # the last step puts the file here
