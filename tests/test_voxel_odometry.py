"""Voxel-hash map (pruned 27-voxel nearest neighbour, first-point downsampling, bounded voxels, removal) and the
point-to-point voxel odometry on simulated VLP-16 sweeps and the KITTI frames; trajectory metrics; the
simulated sequences; the benchmark's JSON line."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from lidarnav.data import data_path
from lidarnav.errors import ConfigError, MatchError
from lidarnav.eval.odometry_metrics import (
    absolute_trajectory_error,
    kitti_segment_errors,
    path_length,
    trajectory_report,
)
from lidarnav.eval.odometry_sim import SimSequenceConfig, load_or_simulate, simulate_sequence
from lidarnav.slam.icp3d import exp_so3, make_transform
from lidarnav.slam.odometry3d import relative_pose_errors
from lidarnav.slam.voxel_odometry import VoxelOdometry, VoxelOdometryConfig, auto_voxel_size
from lidarnav.slam.voxelhash import VoxelHashMap, preprocess_sweep, voxel_first

KITTI = data_path("kitti_odometry_seq00_frames")


# ---------------------------------------------------------------------------------------------------------
# the voxel-hash map
# ---------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("radius", [0.05, 0.3, 0.9, 2.5])
def test_nearest_matches_brute_force(radius):
    rng = np.random.default_rng(1)
    pts = rng.uniform(-4, 4, (3000, 3))
    m = VoxelHashMap(1.0, max_points=1000, min_spacing=0.0)  # room for every point: the map holds them all
    m.add(pts)
    assert m.n_points == len(pts)
    q = rng.uniform(-5, 5, (2000, 3))
    got, d = m.nearest(q, radius)
    bd, bi = cKDTree(pts).query(q)
    exact = bd < min(radius, 1.0)  # within one voxel size the 27-voxel search is exact
    assert np.isfinite(d[exact]).all()
    np.testing.assert_allclose(d[exact], bd[exact], atol=1e-12)
    np.testing.assert_allclose(got[exact], pts[bi[exact]], atol=1e-12)
    found = np.isfinite(d)
    assert not (found & (bd >= radius)).any() and np.isnan(got[~found]).all()
    assert (d[found] >= bd[found] - 1e-12).all() and (
        d[found] < radius
    ).all()  # beyond: a true point, maybe not the nearest
    d_true = np.linalg.norm(got[found] - q[found], axis=1)
    np.testing.assert_allclose(d_true, d[found], atol=1e-12)


def test_voxel_bounds_spacing_and_removal():
    m = VoxelHashMap(1.0, max_points=5, min_spacing=0.1)
    m.add(np.array([[0.5, 0.5, 0.5], [0.52, 0.5, 0.5]]))  # the second is 2 cm from the first: refused
    assert m.n_points == 1 and len(m) == 1
    m.add(np.column_stack([np.linspace(0.05, 0.95, 10), np.full(10, 0.2), np.full(10, 0.2)]))
    assert m.n_points == 5  # full at max_points
    far = np.array([[50.0, 0.0, 0.0], [-50.2, 3.0, 0.0]])
    m.add(far)
    assert len(m) == 3
    m.remove_far([0.0, 0.0, 0.0], 10.0)
    assert len(m) == 1 and m.n_points == 5
    _, d = m.nearest(far, 5.0)
    assert np.isinf(d).all()  # removed voxels are gone from the table as well
    _, d = m.nearest([[0.5, 0.5, 0.6]], 1.0)
    assert d[0] == pytest.approx(0.1)


def test_map_grows_past_its_first_allocation():
    rng = np.random.default_rng(2)
    pts = rng.uniform(-40, 40, (20000, 3))
    m = VoxelHashMap(0.5, max_points=1)
    m.add(pts[:7000])
    m.add(pts[7000:])
    keys = np.unique(np.floor(pts / 0.5), axis=0)
    assert len(m) == len(keys) == m.n_points


def test_map_refuses_bad_points():
    m = VoxelHashMap(1.0)
    with pytest.raises(MatchError, match="finite"):
        m.add(np.array([[0.0, np.nan, 1.0]]))
    with pytest.raises(MatchError, match=r"\(N, 3\)"):
        m.add(np.zeros((4, 2)))
    with pytest.raises(MatchError, match="beyond"):
        m.add(np.array([[2e6, 0.0, 0.0]]))
    for bad in ({"voxel_size": 0.0}, {"voxel_size": math.inf}, {"voxel_size": 1.0, "max_points": 0}):
        with pytest.raises(ConfigError):
            VoxelHashMap(**bad)


def test_first_point_downsampling_and_preprocessing():
    rng = np.random.default_rng(3)
    p = rng.uniform(-3, 3, (5000, 3))
    p[::97] = np.nan
    keep = voxel_first(p, 0.5)
    fin = np.isfinite(p).all(axis=1)
    keys = np.floor(p[fin] / 0.5)
    _, first = np.unique(keys, axis=0, return_index=True)
    np.testing.assert_array_equal(np.sort(keep), np.sort(np.flatnonzero(fin)[first]))
    p[5] = [np.inf, 0.0, 0.0]
    frame, src = preprocess_sweep(p.astype(np.float32), 1.0, 4.0, 0.5, 1.5)
    r = np.linalg.norm(frame, axis=1)
    assert np.isfinite(frame).all() and r.min() >= 1.0 - 1e-6 and r.max() <= 4.0 + 1e-6
    assert len(np.unique(np.floor(frame / 0.5), axis=0)) == len(frame)
    assert len(np.unique(np.floor(src / 1.5), axis=0)) == len(src) < len(frame)


# ---------------------------------------------------------------------------------------------------------
# the odometry
# ---------------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def office_run():
    return simulate_sequence(SimSequenceConfig(kind="office", seed=2, n_sweeps=40))


def test_simulated_office(office_run):
    seq = office_run
    assert len(seq.clouds) == 40 and np.allclose(seq.gt[0], np.eye(4))
    assert seq.length_m > 1.5  # it drives (and turns): standing still would be off by the motion itself
    odo = VoxelOdometry()
    steps = [odo.step(c) for c in seq.clouds]
    est = np.stack([s.pose for s in steps])
    tr, rot = relative_pose_errors(est, seq.gt)
    still, _ = relative_pose_errors(np.tile(np.eye(4), (len(est), 1, 1)), seq.gt)
    # measured 1.6 cm / 0.23 deg mean; bounds well below the motion per sweep (8.7 cm on average)
    assert tr.mean() < 0.03 and rot.mean() < 0.4 and tr.mean() < 0.35 * still.mean(), (tr.mean(), rot.mean())
    assert odo.voxel_size == 0.5  # auto: 0.075 x the median range (~3 m), clipped to 0.5 m indoors
    assert steps[0].iterations == 0 and all(s.iterations > 0 and s.inliers > 10 for s in steps[1:])
    assert steps[-1].sigma < VoxelOdometryConfig().initial_threshold  # the threshold adapted


def test_nan_points_are_dropped_and_bad_sweeps_refused(office_run):
    clouds = [c.astype(np.float64) for c in office_run.clouds[:6]]
    dirty = [c.copy() for c in clouds]
    for c in dirty:
        c[::50] = np.nan
        c[1::50] = np.inf
    a = VoxelOdometry(voxel_size=0.5).run(clouds)
    b = VoxelOdometry(voxel_size=0.5).run(dirty)
    assert np.isfinite(b).all() and np.abs(a[:, :3, 3] - b[:, :3, 3]).max() < 0.02
    odo = VoxelOdometry()
    with pytest.raises(MatchError, match="points in range"):
        odo.step(np.zeros((0, 3)))
    with pytest.raises(MatchError, match=r"\(N, 3\)"):
        odo.step(np.zeros((10, 2)))
    with pytest.raises(MatchError, match="points"):
        odo.step(np.full((100, 3), np.nan))


def test_constant_velocity_prediction():
    odo = VoxelOdometry()
    odo.poses = [np.eye(4), make_transform(exp_so3([0, 0, 0.1]), [1.0, 0.0, 0.0])]
    np.testing.assert_allclose(odo.predict(), odo.poses[1] @ odo.poses[1], atol=1e-12)
    odo2 = VoxelOdometry(constant_velocity=False)
    odo2.poses = list(odo.poses)
    np.testing.assert_allclose(odo2.predict(), odo.poses[1])


@pytest.mark.parametrize(
    "kw",
    [
        {"voxel_size": -1.0},
        {"voxel_size": "big"},
        {"max_points_per_voxel": 0},
        {"min_range": 5.0, "max_range": 4.0},
        {"auto_voxel_min": 2.0, "auto_voxel_max": 1.0},
        {"fixed_threshold": math.nan},
        {"max_iterations": 0},
    ],
)
def test_config_validation(kw):
    with pytest.raises(ConfigError):
        VoxelOdometryConfig(**kw)


def test_voxel_size_rules():
    ring = np.column_stack([40 * np.cos(np.linspace(0, 6, 500)), 40 * np.sin(np.linspace(0, 6, 500)), np.zeros(500)])
    assert auto_voxel_size(ring, VoxelOdometryConfig()) == 1.0  # 3 m clipped to the 1 m cap
    assert auto_voxel_size(ring / 4, VoxelOdometryConfig()) == pytest.approx(0.75)
    assert auto_voxel_size(ring / 20, VoxelOdometryConfig()) == 0.5
    assert VoxelOdometryConfig(voxel_size=None).voxel == 1.0  # KISS-ICP's max_range / 100
    assert VoxelOdometryConfig(voxel_size=0.3).voxel == 0.3


@pytest.fixture(scope="module")
def kitti_clouds():
    if not (KITTI / "velodyne").is_dir():
        pytest.skip(f"KITTI frames {KITTI} not found")
    from lidarnav.io.kitti import KittiSequence

    s = KittiSequence.open(KITTI)
    return [s.cloud(f).xyz.astype(np.float64) for f in s.frames[:5]]


def test_kitti_agrees_with_kiss_icp(kitti_clouds):
    """Same recipe, written independently: the trajectories agree to a few cm per pair (ground truth there is
    off for every method by ~0.1 m a pair, see docs/BENCHMARKS.md)."""
    pytest.importorskip("kiss_icp")
    from lidarnav.eval.bench_registration import run_kiss

    est = VoxelOdometry().run(kitti_clouds)
    ref = run_kiss(kitti_clouds)
    tr, rot = relative_pose_errors(est, ref)
    assert tr.max() < 0.05 and rot.max() < 0.15, (tr, rot)
    assert np.linalg.norm(est[-1, :3, 3]) > 2.5  # it moved ~0.75 m a frame


# ---------------------------------------------------------------------------------------------------------
# metrics
# ---------------------------------------------------------------------------------------------------------
def _line(n=120, step=1.0):
    return np.stack([make_transform(exp_so3([0, 0, 0.01 * i]), [step * i, 0.2 * math.sin(i / 9), 0]) for i in range(n)])


def test_ate_is_invariant_to_a_rigid_change_of_frame_and_sees_drift():
    gt = _line()
    G = make_transform(exp_so3([0.1, -0.2, 1.3]), [4.0, -2.0, 1.0])
    t, r = absolute_trajectory_error(gt, G @ gt)
    assert t < 1e-9 and r < 1e-6
    est = gt.copy()
    est[:, :3, 3] *= 1.02
    assert absolute_trajectory_error(gt, est)[0] > 0.1


def test_kitti_segment_drift_of_a_scale_error():
    gt = _line(300)
    est = gt.copy()
    est[:, :3, 3] *= 1.01  # 1 % too long everywhere: 1 % drift on every segment
    seg = kitti_segment_errors(gt, est, lengths=(20.0, 50.0))
    assert seg["segments"] > 20 and seg["trans_pct"] == pytest.approx(1.0, rel=0.02)
    assert seg["rot_deg_per_100m"] < 1e-6
    assert math.isnan(kitti_segment_errors(gt, est, lengths=(1000.0,))["trans_pct"])
    assert path_length(gt)[-1] == pytest.approx(299, rel=0.01)
    rep = trajectory_report(gt, est, (20.0,))
    assert rep["rpe_trans"] == pytest.approx(0.01, rel=0.05)
    with pytest.raises(MatchError):
        trajectory_report(gt, est[:-1])


def test_metrics_agree_with_kiss_icp_s():
    metrics = pytest.importorskip("kiss_icp.metrics")
    gt = _line(200)
    rng = np.random.default_rng(4)
    est = np.stack([g @ make_transform(exp_so3(rng.normal(0, 0.003, 3)), rng.normal(0, 0.05, 3)) for g in gt])
    k_rot, k_trans = metrics.absolute_trajectory_error(list(gt), list(est))  # (rad, m)
    t, r = absolute_trajectory_error(gt, est)
    assert t == pytest.approx(k_trans, rel=1e-5) and r == pytest.approx(math.degrees(k_rot), rel=1e-4)


# ---------------------------------------------------------------------------------------------------------
# sequences and the benchmark line
# ---------------------------------------------------------------------------------------------------------
def test_sequence_cache_round_trip(tmp_path):
    cfg = SimSequenceConfig(kind="corridor", seed=4, n_sweeps=5)
    a = load_or_simulate(cfg, tmp_path)
    assert len(list(tmp_path.glob("corridor-4-*.npz"))) == 1
    b = load_or_simulate(cfg, tmp_path)
    np.testing.assert_array_equal(a.gt, b.gt)
    assert all(np.array_equal(x, y) for x, y in zip(a.clouds, b.clouds, strict=True))
    with pytest.raises(ConfigError):
        SimSequenceConfig(n_sweeps=1)


def test_benchmark_json_line(capsys):
    pytest.importorskip("kiss_icp")
    from lidarnav.eval.bench_registration import main

    main(
        [
            "--frames",
            "0",
            "--sims",
            "office-2",
            "--sweeps",
            "8",
            "--repeats",
            "1",
            "--methods",
            "lidarnav,kiss_icp",
            "--no-scan-pair",
            "--cache",
            "",
            "--json",
        ]
    )
    last = capsys.readouterr().out.strip().splitlines()[-1]
    res = json.loads(last)
    for m in ("lidarnav", "kiss_icp"):
        assert res[m]["ms_per_frame"] > 0 and 0 <= res[m]["rpe_trans"] < 0.2
    assert res["per_sequence"]["office-2"]["frames"] == 8
    with pytest.raises(ConfigError):
        main(["--frames", "0", "--sims", "office", "--no-scan-pair", "--cache", ""])


def test_cli_bench_registration_is_registered():
    from typer.testing import CliRunner

    from lidarnav.cli import app

    res = CliRunner().invoke(app, ["bench", "registration", "--help"])
    assert res.exit_code == 0 and "--tuning" in res.output


@pytest.mark.parametrize("planarity", [0.0, 0.1])  # point to point; point to plane where the voxel is planar
def test_icp_kernel_recovers_a_known_offset(planarity):
    from lidarnav.slam.voxel_odometry import icp_voxel

    rng = np.random.default_rng(5)
    a, b = rng.uniform(1.0, 3.0, (2, 3000))  # random, not a grid: a grid aliases point-to-point pairs
    c = np.full_like(a, 0.25)
    # three walls that share no voxel (so every voxel is planar), each 2 x 2 m
    corner = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, b]), np.column_stack([c, a, b])])
    m = VoxelHashMap(0.5, max_points=200, min_spacing=0.0)  # every point kept: exact pairs exist at the solution
    m.add(corner)
    T_true = make_transform(exp_so3([0.01, -0.02, 0.015]), [0.04, -0.03, 0.05])
    src = (corner[::4] - T_true[:3, 3]) @ T_true[:3, :3]  # T_true maps src onto the map
    T, it, n = icp_voxel(src, np.eye(4), *m.kernel_args(), *m.plane_args(), 0.5, 0.3, 0.3, 100, 1e-7, planarity, 5)
    assert n > 0.9 * len(src) and it < 100
    tol = 2e-3 if planarity else 2e-2  # point to point on a 8 cm grid is biased by the sampling
    np.testing.assert_allclose(T[:3, 3], T_true[:3, 3], atol=tol)
    assert np.degrees(np.arccos(min(1.0, (np.trace(T[:3, :3].T @ T_true[:3, :3]) - 1) / 2))) < (
        0.1 if planarity else 1.0
    )
    if planarity:
        planar = m.nstate[: len(m)] == 1
        assert planar.mean() > 0.9  # the wall voxels were fitted
        n_ = m.nrm[: len(m)][planar]
        assert np.allclose(np.sort(np.abs(n_), axis=1)[:, :2], 0, atol=1e-6)  # normals along an axis


def test_point_to_plane_odometry(office_run):
    est = VoxelOdometry(residual="point_to_plane").run(office_run.clouds)
    tr, rot = relative_pose_errors(est, office_run.gt)
    assert tr.mean() < 0.03 and rot.mean() < 0.4, (tr.mean(), rot.mean())
    with pytest.raises(ConfigError):
        VoxelOdometryConfig(residual="plane")
