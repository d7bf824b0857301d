"""Deskew (paper 001, §3.4): a sweep taken while turning / driving, corrected with the twist or with poses over
time, lands on the static world exactly where a sweep taken standing still at the final pose sees it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import expm

from lidarnav.errors import ConfigError
from lidarnav.perception.base import build_stage
from lidarnav.perception.deskew import deskew, integrate_twists, mount_matrix
from lidarnav.pointcloud import PointCloud
from lidarnav.robot import RobotState
from lidarnav.sensors import Imu, Lidar3D, Mount, WheelOdometry, cast_rays, packed_for
from lidarnav.world.generators import generate

MOUNT = Mount(0.1, 0.05, 0.6, 0.2)  # off the turning axis and rotated: the lever arm matters
MOTIONS = [(0.0, 1.0), (1.0, 1.0), (1.0, 0.0), (0.8, -1.5)]


@pytest.fixture(scope="module")
def world():
    scene = generate("warehouse", 0)  # no glass: every surface returns every beam
    packed = packed_for(scene)
    assert not packed.has_partial
    x, y = scene.start.center
    lid = Lidar3D(mount=MOUNT)
    final = (x, y, 0.4)
    static = lid.read(packed, 0, RobotState(*final, t=5.0))
    moving = {m: lid.read(packed, 0, RobotState(*final, v=m[0], omega=m[1], t=5.0)) for m in MOTIONS}
    return scene, packed, final, static, moving


def _surface_residual(scene, world_xyz: np.ndarray) -> np.ndarray:
    """Distance-like residual of world points to the scene's surfaces (prism sides, tops, bottoms, ground,
    ceiling); ~0 for a point that lies on some surface."""
    x, y, z = world_xyz.T
    best = np.abs(z - scene.ground_z)
    if scene.ceiling_z is not None:
        best = np.minimum(best, np.abs(z - scene.ceiling_z))
    for s in scene.solids:
        if s.kind == "circle":
            e = np.hypot(x - s.center[0], y - s.center[1]) - s.radius
        else:
            n, d = s.halfplanes()
            e = (np.column_stack([x, y]) @ n.T - d).max(axis=1)
        out_z = np.maximum(np.maximum(s.z_min - z, z - s.z_max), 0.0)
        side = np.maximum(np.abs(e), out_z)
        inside = np.maximum(e, 0.0)
        top = np.maximum(np.abs(z - s.z_max), inside)
        bottom = np.maximum(np.abs(z - s.z_min), inside)
        best = np.minimum(best, np.minimum(side, np.minimum(top, bottom)))
    return best


def _to_world(xyz: np.ndarray, final) -> np.ndarray:
    o = MOUNT.world_origin(RobotState(*final))
    c, s = math.cos(o[3]), math.sin(o[3])
    p = xyz.astype(np.float64)
    return np.column_stack([o[0] + c * p[:, 0] - s * p[:, 1], o[1] + s * p[:, 0] + c * p[:, 1], o[2] + p[:, 2]])


def _static_ray_error(packed, final, xyz: np.ndarray) -> np.ndarray:
    """|range of the point - range the static world returns along the point's direction from the final pose|."""
    o = MOUNT.world_origin(RobotState(*final))
    p = xyz.astype(np.float64)
    s = np.hypot(p[:, 0], p[:, 1])
    tz = p[:, 2] / s
    hit, _, _ = cast_rays(packed, 0, o[None], np.arctan2(p[:, 1], p[:, 0]), tz, np.full(len(p), 500.0))
    return np.abs(hit[0] * np.sqrt(1.0 + tz**2) - np.linalg.norm(p, axis=1))


@pytest.mark.parametrize("motion", MOTIONS)
def test_deskew_restores_the_static_sweep(world, motion):
    scene, packed, final, static, moving = world
    sweep = moving[motion]
    v, w = motion
    # the distorted sweep is far from the static world ...
    raw = _surface_residual(scene, _to_world(sweep.cloud.xyz, final))
    assert raw.max() > 0.05
    out = deskew(sweep.cloud, (v, w), mount=MOUNT)
    # ... every deskewed point lies on a static surface ...
    res = _surface_residual(scene, _to_world(out.xyz, final))
    # ... and where the final pose sees it, the static sweep along that ray returns the same range
    err = _static_ray_error(packed, final, out.xyz)
    occluded = err > 5e-3  # seen from earlier in the sweep, hidden at the end: behind a depth discontinuity
    static_err = _static_ray_error(packed, final, static.cloud.xyz)
    print(
        f"\nv={v} ω={w}: surface residual median {np.median(res):.2e} max {res.max():.2e}; static-ray error median "
        f"{np.median(err):.2e}, max {err[~occluded].max():.2e} on {(~occluded).sum()} points, {occluded.sum()} "
        f"occluded; raw residual median {np.median(raw):.3f} max {raw.max():.2f}"
    )
    assert np.median(res) < 1e-3 and res.max() < 5e-3
    assert np.median(err) < 1e-3
    assert occluded.mean() < 0.01
    assert static_err.max() < 1e-4  # the check itself on the static sweep
    # the occluded points sit at depth discontinuities of the static range image
    col = np.rint((np.arctan2(out.xyz[:, 1], out.xyz[:, 0]) + math.pi) / (2 * math.pi / 1800)).astype(int) % 1800
    ring = out.ring.astype(int)
    ri = np.where(np.isfinite(static.range_image), static.range_image, 1e3).astype(np.float64)
    near = np.stack([ri[np.clip(ring + dr, 0, 15), (col + dc) % 1800] for dr in (-1, 0, 1) for dc in range(-4, 5)])
    rng = np.linalg.norm(out.xyz, axis=1)
    jump = (near.max(axis=0) - near.min(axis=0)) > 0.05 * rng
    assert jump[occluded].all()


def test_poses_over_time_equal_the_twist(world):
    _, _, final, _, moving = world
    v, w = 0.8, -1.5
    cloud = moving[(v, w)].cloud
    by_twist = deskew(cloud, (v, w), mount=MOUNT)
    times = np.linspace(-0.02, 0.12, 5)
    poses = integrate_twists(times, v, w, pose0=(3.0, -2.0, 2.5))  # any fixed frame
    by_poses = deskew(cloud, poses=poses, pose_times=times, mount=MOUNT)
    np.testing.assert_allclose(by_poses.xyz, by_twist.xyz, atol=2e-5)
    # the same poses as 4x4 matrices (slerp + linear translation between samples): close for dense samples
    times = np.linspace(0.0, 0.1, 41)
    poses = integrate_twists(times, v, w)
    T = np.tile(np.eye(4), (len(times), 1, 1))
    T[:, 0, 0], T[:, 0, 1] = np.cos(poses[:, 2]), -np.sin(poses[:, 2])
    T[:, 1, 0], T[:, 1, 1] = np.sin(poses[:, 2]), np.cos(poses[:, 2])
    T[:, :2, 3] = poses[:, :2]
    by_se3 = deskew(cloud, poses=T, pose_times=times, mount=MOUNT)
    assert np.abs(by_se3.xyz - by_twist.xyz).max() < 2e-4


def test_imu_gyro_and_wheel_odometry(world):
    """The twist as the robot measures it: IMU gyro z and odometry speed (noise-free sensors here)."""
    _, _, final, _, moving = world
    v, w = 1.0, 1.0
    state = RobotState(*final, v=v, omega=w, t=5.0)
    imu = Imu(gyro_noise=0.0, gyro_bias=0.0, gyro_bias_walk=0.0, accel_noise=0.0, accel_bias=0.0)
    odo = WheelOdometry(slip_std=0.0)
    gyro_z = imu.read(None, 0, state).gyro[2]
    speed = odo.read(None, 0, state).twist[0]
    out = deskew(moving[(v, w)].cloud, (speed, gyro_z), mount=MOUNT)
    np.testing.assert_allclose(out.xyz, deskew(moving[(v, w)].cloud, (v, w), mount=MOUNT).xyz, atol=1e-5)


def test_reference_start_and_fields(world):
    _, _, final, _, moving = world
    v, w = 1.0, 1.0
    cloud = moving[(v, w)].cloud
    end = deskew(cloud, (v, w), mount=MOUNT)
    start = deskew(cloud, (v, w), mount=MOUNT, reference="start")
    mid = deskew(cloud, (v, w), mount=MOUNT, reference=0.05)
    # start frame -> end frame: the sensor's motion over the whole sweep
    m = mount_matrix(MOUNT)
    dt = 0.1
    th2 = w * dt
    base = np.eye(4)
    base[:2, :2] = [[math.cos(th2), -math.sin(th2)], [math.sin(th2), math.cos(th2)]]
    base[:2, 3] = [v / w * math.sin(th2), v / w * (1 - math.cos(th2))]
    rel = np.linalg.inv(m) @ np.linalg.inv(base) @ m  # end sensor <- start sensor
    np.testing.assert_allclose(start.xyz @ rel[:3, :3].T + rel[:3, 3], end.xyz, atol=2e-5)
    assert end.stamp == cloud.stamp and start.stamp == pytest.approx(cloud.stamp - 0.1)
    assert mid.stamp == pytest.approx(cloud.stamp - 0.05)
    np.testing.assert_array_equal(end.ring, cloud.ring)
    np.testing.assert_array_equal(end.t, cloud.t)
    np.testing.assert_allclose(end.azimuth, np.arctan2(end.xyz[:, 1], end.xyz[:, 0]), atol=1e-6)
    assert not np.array_equal(end.azimuth, cloud.azimuth)


def test_static_twist_is_identity(world):
    _, _, _, static, _ = world
    out = deskew(static.cloud, (0.0, 0.0), mount=MOUNT)
    np.testing.assert_allclose(out.xyz, static.cloud.xyz, atol=1e-5)


@settings(max_examples=30, deadline=None)
@given(
    twist=st.lists(st.floats(-2.0, 2.0), min_size=6, max_size=6),
    seed=st.integers(0, 2**16),
    reference=st.sampled_from(["end", "start", 0.03]),
)
def test_se3_twist_matches_the_matrix_exponential(twist, seed, reference):
    """A 3D constant twist (the sensor pitching and rolling too): points of a fixed world captured over the
    sweep come back to the reference frame, checked against scipy's expm of the twist matrix."""
    rng = np.random.default_rng(seed)
    world_pts = rng.uniform(-10, 10, (200, 3))
    t = np.sort(rng.uniform(0.0, 0.1, 200))
    xi = np.asarray(twist)
    hat = np.zeros((4, 4))
    hat[:3, :3] = [[0, -xi[5], xi[4]], [xi[5], 0, -xi[3]], [-xi[4], xi[3], 0]]
    hat[:3, 3] = xi[:3]
    t_ref = {"end": 0.1, "start": 0.0}.get(reference, reference)
    # the sensor (= base, no mount) pose at time t relative to the reference pose is expm((t - t_ref) hat)
    captured = np.empty_like(world_pts)
    for i in range(len(t)):
        T = expm((t[i] - t_ref) * hat)
        captured[i] = np.linalg.solve(T, np.r_[world_pts[i], 1.0])[:3]
    cloud = PointCloud(captured, {"t": t.astype(np.float32)})
    out = deskew(cloud, xi, reference=reference)
    np.testing.assert_allclose(out.xyz, world_pts, atol=2e-4)  # float32 t and xyz


def test_stage_and_errors(world):
    _, _, _, _, moving = world
    cloud = moving[(1.0, 1.0)].cloud
    stage = build_stage("deskew", mount=[MOUNT.x, MOUNT.y, MOUNT.z, MOUNT.yaw])
    same = stage(cloud)
    np.testing.assert_allclose(same.xyz, cloud.xyz, atol=1e-5)
    stage.set_twist(1.0, 1.0)
    xyz0 = cloud.xyz.copy()
    out = stage(cloud)
    np.testing.assert_array_equal(cloud.xyz, xyz0)
    np.testing.assert_allclose(out.xyz, deskew(cloud, (1.0, 1.0), mount=MOUNT).xyz)
    assert stage.last_info["max_shift_m"] > 0.05
    assert stage.params()["twist"] == [1.0, 1.0]
    empty = stage(cloud[np.zeros(len(cloud), bool)])
    assert len(empty) == 0
    assert len(deskew(cloud[:0], (1.0, 0.0))) == 0
    with pytest.raises(ConfigError):
        deskew(PointCloud(cloud.xyz), (1.0, 1.0))  # no t field
    with pytest.raises(ConfigError):
        deskew(cloud)
    with pytest.raises(ConfigError):
        deskew(cloud, (1.0, 1.0), poses=np.zeros((2, 3)), pose_times=[0, 1])
    with pytest.raises(ConfigError):
        deskew(cloud, (1.0, 2.0, 3.0, 4.0))
    with pytest.raises(ConfigError):
        deskew(cloud, poses=np.zeros((2, 3)), pose_times=[1.0, 0.0])
    with pytest.raises(ConfigError):
        deskew(cloud, (1.0, 1.0), reference="middle")
    for bad in ({"twist": [1.0]}, {"sweep_period": 0.0}, {"mount": [1.0, 2.0]}, {"reference": "later"}):
        with pytest.raises(ConfigError):
            build_stage("deskew", **bad)
