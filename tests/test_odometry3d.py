"""3D LiDAR odometry against a local map of the previous sweeps (points: p2p / p2plane / GICP; features: edge to
line, planar to plane), the relative pose error, and the KITTI odometry readers (calib Tr, poses, rings)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lidarnav.data import data_path
from lidarnav.errors import ConfigError, LogFileError, MatchError
from lidarnav.io.kitti import (
    KittiSequence,
    camera_to_velodyne,
    kitti_ring_index,
    read_calib,
    read_poses,
    read_times,
)
from lidarnav.robot import RobotState
from lidarnav.sensors import Lidar3D, packed_for
from lidarnav.slam.icp3d import exp_so3, make_transform
from lidarnav.slam.odometry3d import OdometryConfig, SweepOdometry, relative_pose_errors
from lidarnav.world.scene import Scene, Solid

KITTI = data_path("kitti_odometry_seq00_frames")


# ---------------------------------------------------------------------------------------------------------
# a simulated VLP-16 run through a box room
# ---------------------------------------------------------------------------------------------------------
def _room() -> Scene:
    W, H, t = 10.0, 8.0, 0.3
    sc = Scene(bounds=(-1.0, -1.0, W + 1.0, H + 1.0))
    for r in ((-t, -t, W + t, 0.0), (-t, H, W + t, H + t), (-t, 0.0, 0.0, H), (W, 0.0, W + t, H)):
        sc.add(Solid.rect(*r, z_max=3.0))
    for b in (Solid.box(7.0, 2.5, 1.0, 0.8, 0.5, z_max=2.0), Solid.box(2.5, 5.5, 1.2, 1.0, -0.3, z_max=2.0),
              Solid.box(6.5, 6.0, 0.8, 0.8, 0.9, z_max=2.0)):
        sc.add(b)
    return sc


@pytest.fixture(scope="module")
def sim_run():
    lid = Lidar3D(motion_distortion=False, noise_std=0.01, seed=3)
    packed = packed_for(_room())
    clouds, gt = [], []
    for i in range(7):
        state = RobotState(3.5 + 0.2 * i, 3.5 + 0.06 * i, 0.3 + 0.035 * i)  # 0.21 m and 2° a sweep
        clouds.append(lid.read(packed, 0, state).cloud)
        o = lid.mount.world_origin(state)
        gt.append(make_transform(exp_so3([0.0, 0.0, o[3]]), o[:3]))
    gt = np.stack(gt)
    return clouds, np.linalg.inv(gt[0]) @ gt


SIM = OdometryConfig(source_voxel_size=0.15, map_voxel_size=0.1, min_range=0.5, n_rings=16, n_azimuth=1800,
                     edge_voxel_size=0.1, planar_voxel_size=0.2)


def _with(method: str) -> OdometryConfig:
    return replace(SIM, registration=replace(SIM.registration, method=method))


@pytest.mark.parametrize(
    "cfg,max_t,max_r",
    [  # bounds about twice the measured maxima (p2p: 4.8 cm / 0.15°, it is biased by the ring pattern)
        (_with("point_to_point"), 0.10, 0.4),
        (_with("point_to_plane"), 0.015, 0.25),
        (_with("gicp"), 0.01, 0.15),
        (replace(SIM, mode="features"), 0.03, 0.3),
    ],
    ids=["p2p", "p2plane", "gicp", "features"],
)
def test_simulated_run(sim_run, cfg, max_t, max_r):
    clouds, gt = sim_run
    odo = SweepOdometry(cfg)
    steps = [odo.step(c) for c in clouds]
    est = np.stack([s.pose for s in steps])
    assert np.allclose(est[0], np.eye(4)) and steps[0].result is None
    tr, rot = relative_pose_errors(est, gt)
    assert tr.max() < max_t and rot.max() < max_r, (tr, rot)
    still = relative_pose_errors(np.tile(np.eye(4), (len(clouds), 1, 1)), gt)[0]
    assert still.min() > 0.2  # standing still would fail: the bounds mean something
    assert all(s.result.converged for s in steps[1:])
    assert all(s.seconds > 0 and s.n_source > 50 for s in steps)


def test_local_map_keeps_ten_sweeps(sim_run):
    clouds, _ = sim_run
    odo = SweepOdometry(replace(_with("point_to_plane"), local_map_sweeps=3))
    odo.run(clouds[:5])
    assert len(odo._map) == 3
    assert SweepOdometry()._map.maxlen == 10  # paper 003: the previous ten sweeps


def test_constant_velocity_prediction():
    odo = SweepOdometry()
    odo.poses = [np.eye(4), make_transform(exp_so3([0, 0, 0.1]), [1.0, 0.0, 0.0])]
    pred = odo.predict()
    expected = odo.poses[1] @ odo.poses[1]
    np.testing.assert_allclose(pred, expected, atol=1e-12)
    odo2 = SweepOdometry(OdometryConfig(constant_velocity=False))
    odo2.poses = list(odo.poses)
    np.testing.assert_allclose(odo2.predict(), odo.poses[1])


def test_sweep_with_too_few_points_raises():
    odo = SweepOdometry()
    with pytest.raises(MatchError, match="points in range"):
        odo.step(np.array([[5.0, 0, 0], [0, 5.0, 0]]))
    with pytest.raises(MatchError, match=r"\(N, 3\)"):
        odo.step(np.zeros((10, 2)))


@pytest.mark.parametrize(
    "kw", [{"mode": "loam"}, {"local_map_sweeps": 0}, {"map_voxel_size": 0.0}, {"min_range": 5.0, "max_range": 4.0}]
)
def test_odometry_config_validation(kw):
    with pytest.raises(ConfigError):
        OdometryConfig(**kw)


# ---------------------------------------------------------------------------------------------------------
# relative pose error
# ---------------------------------------------------------------------------------------------------------
@settings(max_examples=25, deadline=None)
@given(
    w=st.tuples(*[st.floats(-0.05, 0.05)] * 3),
    t=st.tuples(*[st.floats(-0.1, 0.1)] * 3),
)
def test_relative_pose_error_of_a_known_perturbation(w, t):
    rng = np.random.default_rng(0)
    gt = np.stack([make_transform(exp_so3(rng.normal(0, 0.2, 3)), rng.normal(0, 3, 3)) for _ in range(4)])
    E = make_transform(exp_so3(np.asarray(w)), np.asarray(t))
    est = gt.copy()
    est[2:] = gt[2] @ E @ np.linalg.inv(gt[2]) @ gt[2:]  # frames 2 and 3 moved by E: only pair (1, 2) is wrong
    tr, rot = relative_pose_errors(est, gt)
    assert np.allclose(tr[[0, 2]], 0, atol=1e-9) and np.allclose(rot[[0, 2]], 0, atol=1e-6)
    assert abs(tr[1] - np.linalg.norm(t)) < 1e-9
    assert abs(rot[1] - math.degrees(np.linalg.norm(w))) < 1e-6
    # a common change of world frame does not change relative errors
    G = make_transform(exp_so3([0.3, -0.2, 1.0]), [5.0, 1.0, -2.0])
    tr2, rot2 = relative_pose_errors(G @ est, gt)
    np.testing.assert_allclose(tr2, tr, atol=1e-9)


def test_relative_pose_error_shapes():
    with pytest.raises(MatchError):
        relative_pose_errors(np.zeros((3, 4, 4)), np.zeros((4, 4, 4)))


# ---------------------------------------------------------------------------------------------------------
# KITTI readers
# ---------------------------------------------------------------------------------------------------------
CALIB = (
    "P0: 7.1e+02 0 6.0e+02 0 0 7.1e+02 1.8e+02 0 0 0 1 0\n"
    "Tr: 0 -1 0 0.1 0 0 -1 -0.05 1 0 0 -0.3\n"
)


def test_read_calib_and_poses(tmp_path):
    c = tmp_path / "calib.txt"
    c.write_text(CALIB)
    cal = read_calib(c)
    assert set(cal) == {"P0", "Tr"}
    Tr = cal["Tr"]
    assert Tr.shape == (4, 4) and np.allclose(Tr[3], [0, 0, 0, 1])
    np.testing.assert_allclose(Tr[:3, :3] @ [1, 0, 0], [0, 0, 1])  # velodyne x (forward) is camera z
    p = tmp_path / "poses.txt"
    p.write_text("1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 0 0 0 1 2.5\n")
    poses = read_poses(p)
    assert poses.shape == (2, 4, 4) and poses[1, 2, 3] == 2.5
    velo = camera_to_velodyne(poses, Tr)
    rel = np.linalg.inv(velo[0]) @ velo[1]
    np.testing.assert_allclose(rel[:3, 3], [2.5, 0, 0], atol=1e-12)  # camera forward = velodyne forward
    t = tmp_path / "times.txt"
    t.write_text("0.0\n0.1\n")
    np.testing.assert_allclose(read_times(t), [0.0, 0.1])


@pytest.mark.parametrize(
    "name,text,line,match",
    [
        ("calib.txt", "P0: 1 2 3\n", 1, "12 numbers"),
        ("calib.txt", "P0: 1 0 0 0 0 1 0 0 0 0 1 0\nTr 1 2\n", 2, "KEY"),
        ("calib.txt", "P0: 1 0 0 0 0 1 0 0 0 0 1 0\n", 0, "Tr"),
        ("calib.txt", "Tr: 1 0 0 x 0 1 0 0 0 0 1 0\n", 1, "numbers"),
        ("poses.txt", "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0\n", 2, "12 numbers"),
        ("poses.txt", "1 0 0 0 0 1 0 0 0 0 1 nan\n", 1, "non-finite"),
    ],
)
def test_malformed_files_name_the_line(tmp_path, name, text, line, match):
    f = tmp_path / name
    f.write_text(text)
    reader = read_calib if name == "calib.txt" else read_poses
    with pytest.raises(LogFileError, match=match) as e:
        reader(f)
    assert e.value.line == line and e.value.path == str(f)


def test_missing_file(tmp_path):
    with pytest.raises(LogFileError, match="not found"):
        read_poses(tmp_path / "nope.txt")
    with pytest.raises(LogFileError, match="velodyne"):
        KittiSequence.open(tmp_path)


def test_ring_index_from_file_order():
    # three rings, top first, each sweeping the azimuth upwards; ring 0 ends with a jitter across ±π
    rings = []
    for k, el in enumerate((0.02, -0.1, -0.3)):
        az = np.linspace(-math.pi + 0.001, math.pi - 0.001, 500)
        if k == 0:
            az[-2:] = [-math.pi + 0.0005, math.pi - 0.0003]
        rings.append(np.column_stack([10 * np.cos(az), 10 * np.sin(az), 10 * np.tan(el) * np.ones_like(az)]))
    xyz = np.concatenate(rings)
    r = kitti_ring_index(xyz, n_rings=3)
    assert np.abs(np.bincount(r, minlength=3) - 500).max() <= 2
    assert np.all(r[:498] == 2) and np.all(r[-500:] == 0) and np.all(r[502:998] == 1)
    assert len(np.unique(kitti_ring_index(xyz, n_rings=10, min_ring_points=1))) == 4  # the jitter is a false ring


@pytest.fixture(scope="module")
def kitti_seq():
    if not (KITTI / "velodyne").is_dir() or not (KITTI / "calib.txt").is_file():
        pytest.skip(f"KITTI frames {KITTI} not found")
    return KittiSequence.open(KITTI)


def test_kitti_sequence(kitti_seq):
    s = kitti_seq
    assert s.frames == tuple(range(1, 11))
    gt = s.gt_velodyne()
    assert gt.shape == (10, 4, 4)
    rel = np.linalg.inv(gt[:-1]) @ gt[1:]
    assert np.all(rel[:, 0, 3] > 0.8)  # the car drives forward along velodyne x
    c = s.cloud(1)
    assert len(c) > 100_000
    el = np.arctan2(c.xyz[:, 2], np.hypot(c.xyz[:, 0], c.xyz[:, 1]))
    med = np.array([np.median(el[c.ring == k]) for k in range(64)])
    assert np.all(np.diff(med) > 0)  # ring 0 lowest, elevation increasing ring by ring
    assert np.degrees(med[0]) < -20 and np.degrees(med[-1]) > 1


def test_kitti_odometry_agrees_with_small_gicp(kitti_seq):
    """Ours against the peer on the same frames. Against the shipped ground truth every method (ours,
    KISS-ICP, small_gicp) is 10-16 cm off per pair, the same amount: see the benchmark notes."""
    small_gicp = pytest.importorskip("small_gicp")
    clouds = [kitti_seq.cloud(f) for f in kitti_seq.frames[:4]]
    est = SweepOdometry(OdometryConfig()).run(clouds)
    T = np.eye(4)
    peer = [T]
    prev = None
    for c in clouds:
        pc, tree = small_gicp.preprocess_points(c.xyz.astype(np.float64), downsampling_resolution=0.25)
        if prev is not None:
            r = small_gicp.align(prev[0], pc, prev[1], init_T_target_source=np.eye(4), registration_type="GICP")
            T = T @ r.T_target_source
            peer.append(T)
        prev = (pc, tree)
    tr, rot = relative_pose_errors(est, np.stack(peer))
    assert tr.max() < 0.05 and rot.max() < 0.15, (tr, rot)
