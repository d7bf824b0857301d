"""Sensors: Lidar2D, Lidar3D (VLP-16) incl. motion distortion, Camera, faults, IMU and wheel odometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lidarnav.errors import SensorError
from lidarnav.robot import Command, DiffDrive, RobotConfig, RobotState, integrate_arc
from lidarnav.sensors import (
    VLP16,
    Camera,
    CameraConfig,
    Faults,
    Imu,
    Lidar2D,
    Lidar2DConfig,
    Lidar3D,
    Lidar3DConfig,
    Mount,
    WheelOdometry,
    packed_for,
)
from lidarnav.world.scene import DEFAULT_MATERIALS, Material, Scene, Solid

GRAVITY = 9.80665
LIGHT = np.array([0.45, 0.30, 0.84]) / np.linalg.norm([0.45, 0.30, 0.84])


def _room(w=6.0, h=4.0, wall_top=2.5, ceiling=None, t=0.3) -> Scene:
    """A closed room whose free interior is [0, w] x [0, h]."""
    sc = Scene(bounds=(-1.0, -1.0, w + 1.0, h + 1.0), ceiling_z=ceiling)
    sc.add(Solid.rect(-t, -t, w + t, 0.0, z_max=wall_top))
    sc.add(Solid.rect(-t, h, w + t, h + t, z_max=wall_top))
    sc.add(Solid.rect(-t, 0.0, 0.0, h, z_max=wall_top))
    sc.add(Solid.rect(w, 0.0, w + t, h, z_max=wall_top))
    return sc


def _room_s(ox, oy, phi, w, h):
    """Horizontal distance from (ox, oy) along direction phi to the inner walls of the room."""
    c, s = np.cos(phi), np.sin(phi)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (w - ox) / c, np.where(c < 0, -ox / c, np.inf))
        ty = np.where(s > 0, (h - oy) / s, np.where(s < 0, -oy / s, np.inf))
    return np.minimum(tx, ty)


def _binom_tol(p, n, k=4.5):
    return k * math.sqrt(max(p * (1 - p), 0.0) / n)


# ---------------------------------------------------------------------------------------------
# Lidar2D
# ---------------------------------------------------------------------------------------------
def test_beam_angles_full_circle_has_no_duplicate_endpoint():
    lid = Lidar2D(n_beams=360)
    a = lid.angles
    np.testing.assert_allclose(a, -math.pi + np.arange(360) * (math.pi / 180), atol=1e-12)
    assert a[0] == pytest.approx(-math.pi) and a[-1] == pytest.approx(math.pi - math.pi / 180)
    wrapped = np.round(np.mod(a, 2 * math.pi), 9)
    assert len(np.unique(wrapped)) == 360


@pytest.mark.parametrize("n", [2, 181, 720])
def test_beam_angles_half_circle_includes_endpoints(n):
    lid = Lidar2D(fov=math.pi, n_beams=n)
    a = lid.angles
    assert a.shape == (n,)
    assert a[0] == pytest.approx(-math.pi / 2) and a[-1] == pytest.approx(math.pi / 2)
    np.testing.assert_allclose(np.diff(a), math.pi / (n - 1), atol=1e-12)
    assert Lidar2D(fov=1.0, n_beams=1).angles.tolist() == [0.0]


@pytest.mark.parametrize(
    "pose, mount",
    [
        ((3.0, 2.0, 0.0), Mount(0.0, 0.0, 0.3, 0.0)),
        ((2.5, 1.5, 0.7), Mount(0.2, -0.1, 0.3, 0.4)),
        ((0.8, 3.1, -2.4), Mount(-0.15, 0.05, 0.3, -1.2)),
        ((5.2, 0.6, math.pi), Mount(0.1, 0.1, 0.3, math.pi / 2)),
    ],
)
@pytest.mark.parametrize("fov, n", [(2 * math.pi, 720), (math.radians(270), 541)])
def test_lidar2d_ranges_in_square_room(pose, mount, fov, n):
    w, h = 6.0, 4.0
    sc = _room(w, h)
    lid = Lidar2D(fov=fov, n_beams=n, max_range=30.0, mount=mount)
    x, y, th = pose
    scan = lid.read(packed_for(sc), 0, RobotState(x, y, th, t=1.5))
    assert scan.ranges.dtype == np.float32 and scan.ranges.shape == (n,)
    assert scan.t == 1.5 and scan.range_max == 30.0 and scan.range_min == 0.05
    ox = x + math.cos(th) * mount.x - math.sin(th) * mount.y
    oy = y + math.sin(th) * mount.x + math.cos(th) * mount.y
    phi = th + mount.yaw + lid.angles
    np.testing.assert_allclose(scan.ranges, _room_s(ox, oy, phi, w, h), rtol=0, atol=1e-6)
    np.testing.assert_allclose(scan.angles, lid.angles, atol=1e-6)
    # the points in the sensor frame, moved to the world, lie on the walls
    pts = scan.points()
    c, s = math.cos(th + mount.yaw), math.sin(th + mount.yaw)
    wx, wy = ox + c * pts[:, 0] - s * pts[:, 1], oy + s * pts[:, 0] + c * pts[:, 1]
    on_wall = np.minimum.reduce([np.abs(wx), np.abs(wx - w), np.abs(wy), np.abs(wy - h)])
    assert on_wall.max() < 1e-5


def test_lidar2d_max_range():
    sc = _room(6.0, 4.0)
    lid = Lidar2D(n_beams=360, max_range=2.5)
    scan = lid.read(packed_for(sc), 0, RobotState(3.0, 2.0, 0.0))
    true = _room_s(3.0, 2.0, lid.angles, 6.0, 4.0)
    assert np.all(np.isinf(scan.ranges[true > 2.5]))
    np.testing.assert_allclose(scan.ranges[true <= 2.5], true[true <= 2.5], atol=1e-6)
    assert (true > 2.5).sum() > 50 and (true <= 2.5).sum() > 50


@pytest.mark.parametrize("std", [0.01, 0.05])
def test_lidar2d_noise_std(std):
    sc = _room(6.0, 4.0)
    lid = Lidar2D(n_beams=4000, noise_std=std, seed=11)
    scan = lid.read(packed_for(sc), 0, RobotState(3.0, 2.0, 0.3))
    err = scan.ranges.astype(float) - _room_s(3.0, 2.0, 0.3 + lid.angles, 6.0, 4.0)
    assert np.all(np.isfinite(err))
    assert abs(err.mean()) < 4 * std / math.sqrt(4000)
    assert err.std() == pytest.approx(std, rel=0.06)


def test_lidar2d_dropout_fraction_and_seeds():
    sc = _room(6.0, 4.0)
    p = 0.25
    lid = Lidar2D(n_beams=4000, dropout=p, noise_std=0.01, seed=5)
    scan = lid.read(packed_for(sc), 0, RobotState(3.0, 2.0, 0.0))
    frac = np.isinf(scan.ranges).mean()
    assert abs(frac - p) < _binom_tol(p, 4000)
    # same seed, same scan; another seed, another scan; reset restarts the stream
    again = Lidar2D(n_beams=4000, dropout=p, noise_std=0.01, seed=5).read(packed_for(sc), 0, RobotState(3.0, 2.0, 0.0))
    np.testing.assert_array_equal(again.ranges, scan.ranges)
    other = Lidar2D(n_beams=4000, dropout=p, noise_std=0.01, seed=6).read(packed_for(sc), 0, RobotState(3.0, 2.0, 0.0))
    assert not np.array_equal(np.isinf(other.ranges), np.isinf(scan.ranges))
    second = lid.read(packed_for(sc), 0, RobotState(3.0, 2.0, 0.0))
    assert not np.array_equal(second.ranges, scan.ranges)
    lid.reset()
    np.testing.assert_array_equal(lid.read(packed_for(sc), 0, RobotState(3.0, 2.0, 0.0)).ranges, scan.ranges)


@pytest.mark.parametrize(
    "kw",
    [
        {"n_beams": 0},
        {"n_beams": -3},
        {"fov": 0.0},
        {"fov": -1.0},
        {"fov": 7.0},
        {"max_range": 1.0, "min_range": 1.0},
        {"max_range": 0.5, "min_range": 1.0},
        {"min_range": -0.1},
        {"noise_std": -0.01},
        {"dropout": 1.5},
    ],
)
def test_lidar2d_bad_config_raises(kw):
    with pytest.raises(SensorError):
        Lidar2DConfig(**kw)
    with pytest.raises(SensorError):
        Lidar2D(**kw)


def test_lidar2d_sees_glass_partly():
    sc = _room(6.0, 4.0)
    sc.add(Solid.rect(4.0, 0.0, 4.02, 4.0, material="glass"))
    lid = Lidar2D(fov=math.radians(60), n_beams=3000, seed=2)
    scans = [lid.read(packed_for(sc), 0, RobotState(2.0, 2.0, 0.0)).ranges for _ in range(3)]
    r = np.concatenate(scans).astype(float)
    ang = np.tile(lid.angles, 3)
    on_glass = np.isclose(r, 2.0 / np.cos(ang), atol=1e-5)
    on_wall = np.isclose(r, _room_s(2.0, 2.0, ang, 6.0, 4.0), atol=1e-5)
    assert np.all(on_glass | on_wall)
    assert abs(on_glass.mean() - 0.3) < _binom_tol(0.3, r.size)


# ---------------------------------------------------------------------------------------------
# 2D vs 3D
# ---------------------------------------------------------------------------------------------
def test_planar_lidar_misses_pallet_that_vlp16_sees():
    sc = Scene(bounds=(-2.0, -4.0, 8.0, 4.0))
    sc.add(Solid.rect(1.5, -0.4, 2.3, 0.4, z_max=0.15, material="pallet"))
    sc.add(Solid.rect(6.0, -4.0, 6.5, 4.0))
    state = RobotState(0.0, 0.0, 0.0)
    scan = Lidar2D(n_beams=360).read(packed_for(sc), 0, state)
    assert scan.ranges[180] == pytest.approx(6.0, abs=1e-6)  # beam 180 points straight ahead
    pts = scan.points()
    assert not np.any((pts[:, 0] > 1.5 - 1e-3) & (pts[:, 0] < 2.3 + 1e-3) & (np.abs(pts[:, 1]) < 0.4 + 1e-3))

    s3 = Lidar3D().read(packed_for(sc), 0, state)
    xyz = s3.cloud.xyz.astype(float)
    z_world = xyz[:, 2] + VLP16.mount.z
    on_pallet = (
        (xyz[:, 0] > 1.5 - 1e-4)
        & (xyz[:, 0] < 2.3 + 1e-4)
        & (np.abs(xyz[:, 1]) < 0.4 + 1e-4)
        & (z_world < 0.15 + 1e-4)
        & (z_world > 1e-3)
    )
    assert on_pallet.sum() > 20
    ring = s3.cloud.ring.astype(int)
    col = np.rint((s3.cloud.azimuth.astype(float) + math.pi) / (2 * math.pi / 1800)).astype(int)
    assert not np.any(s3.ground[ring, col][on_pallet])
    assert np.all(s3.ground[ring, col][np.abs(z_world) < 1e-4])


# ---------------------------------------------------------------------------------------------
# Lidar3D
# ---------------------------------------------------------------------------------------------
def test_vlp16_profile():
    lid = Lidar3D()
    assert lid.config == VLP16
    np.testing.assert_allclose(np.rad2deg(lid.elevations), np.arange(-15.0, 15.1, 2.0), atol=1e-12)
    assert lid.config.n_azimuth == 1800 and lid.n_rays == 16 * 1800
    np.testing.assert_allclose(lid.azimuths, -math.pi + np.arange(1800) * (2 * math.pi / 1800), atol=1e-12)
    assert VLP16.rate_hz == 10.0 and VLP16.max_range == 100.0
    scan = lid.read(packed_for(_room(ceiling=3.0)), 0, RobotState(3.0, 2.0, 0.0))
    assert scan.range_image.shape == (16, 1800) and scan.range_image.dtype == np.float32
    assert scan.ground.shape == (16, 1800)


def test_lidar3d_bad_config_raises():
    for kw in ({"elevations_deg": ()}, {"n_azimuth": 0}, {"max_range": 0.3, "min_range": 0.4}, {"rate_hz": 0.0}):
        with pytest.raises(SensorError):
            Lidar3DConfig(**kw)


def test_lidar3d_point_fields_consistent():
    sc = _room(8.0, 8.0, wall_top=3.0, ceiling=3.0)
    lid = Lidar3D(mount=Mount(0.0, 0.0, 0.6, 0.0))
    scan = lid.read(packed_for(sc), 0, RobotState(4.0, 3.5, 0.3, t=2.0))
    cloud = scan.cloud
    assert len(cloud) == 16 * 1800  # a closed room: every beam returns
    assert np.all(np.isfinite(scan.range_image))
    xyz = cloud.xyz.astype(float)
    ring = cloud.ring.astype(int)
    az = cloud.azimuth.astype(float)
    t = cloud.t.astype(float)
    assert np.all((t >= 0.0) & (t < 0.1))
    col = np.rint((az + math.pi) / (2 * math.pi / 1800)).astype(int)
    np.testing.assert_allclose(t, col / 18000.0, atol=1e-7)
    elev = np.arctan2(xyz[:, 2], np.hypot(xyz[:, 0], xyz[:, 1]))
    np.testing.assert_allclose(elev, lid.elevations[ring], atol=1e-5)
    ang = np.arctan2(xyz[:, 1], xyz[:, 0])
    np.testing.assert_allclose(np.angle(np.exp(1j * (ang - az))), 0.0, atol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(xyz, axis=1), scan.range_image[ring, col], rtol=1e-6)
    assert cloud.stamp == 2.0 and cloud.frame == "lidar"


def test_lidar3d_ground_rings_in_empty_scene():
    sc = Scene()
    h = 0.6
    lid = Lidar3D()
    scan = lid.read(packed_for(sc), 0, RobotState(5.0, 5.0, 1.0))
    neg = lid.elevations < 0
    assert neg.sum() == 8
    ri = scan.range_image.astype(float)
    for k in np.flatnonzero(neg):
        e = abs(lid.elevations[k])
        np.testing.assert_allclose(ri[k] * math.cos(e), h / math.tan(e), rtol=1e-6)
        assert np.all(scan.ground[k])
    assert np.all(np.isinf(ri[~neg])) and not np.any(scan.ground[~neg])
    cloud = scan.cloud
    assert len(cloud) == 8 * 1800
    xyz = cloud.xyz.astype(float)
    np.testing.assert_allclose(xyz[:, 2], -h, atol=1e-5)
    e = np.abs(lid.elevations[cloud.ring.astype(int)])
    np.testing.assert_allclose(np.hypot(xyz[:, 0], xyz[:, 1]), h / np.tan(e), rtol=1e-5)
    np.testing.assert_allclose(cloud.intensity, 0.2)


@pytest.mark.parametrize("pitch, roll", [(2.0, 0.0), (-1.5, 1.0)])
def test_a_tilted_lidar3d_reads_the_floor_at_its_true_beams(pitch, roll):
    """A sensor mounted off its drawing (issue 26): its beams leave tilted, in steps of 1/16°, its points are
    reported along its nominal rings; (0, 0) is the untilted sensor exactly."""
    sc = Scene()
    h = 0.6
    state = RobotState(5.0, 5.0, 0.0)
    flat = Lidar3D().read(packed_for(sc), 0, state)
    np.testing.assert_array_equal(Lidar3D(tilt_deg=(0.0, 0.0)).read(packed_for(sc), 0, state).range_image,
                                  flat.range_image)
    lid = Lidar3D(tilt_deg=(pitch, roll))
    scan = lid.read(packed_for(sc), 0, state)
    ri = scan.range_image.astype(float)
    step = math.radians(1 / 16)
    off = np.round((math.radians(pitch) * np.cos(lid.azimuths) + math.radians(roll) * np.sin(lid.azimuths))
                   / step) * step
    for k in np.flatnonzero(lid.elevations < -math.radians(4.0)):  # rings that stay downward under the tilt
        e_true = -(lid.elevations[k] + off)  # the beam's true depression
        np.testing.assert_allclose(ri[k], h / np.sin(e_true), rtol=1e-5)
    # looking forward a nose-up sensor reads the floor farther, looking back nearer, than its nominal ring says
    front, back = np.argmin(np.abs(lid.azimuths)), np.argmin(np.abs(np.abs(lid.azimuths) - math.pi))
    k0 = 0  # the -15° ring
    nominal = h / math.sin(15 * math.pi / 180)
    assert (ri[k0, front] > nominal) == (pitch > 0) and (ri[k0, back] < nominal) == (pitch > 0)
    # the points lie along the nominal rings: the robot sees a sloping floor
    z = scan.cloud.xyz[scan.cloud.ring == k0, 2].astype(float)
    assert np.ptp(z) > 0.02
    with pytest.raises(SensorError, match="tilt_deg"):
        Lidar3DConfig(tilt_deg=(12.0, 0.0))


def test_lidar3d_min_range_cuts_close_returns():
    sc = Scene()
    lid = Lidar3D(mount=Mount(0.0, 0.0, 0.1, 0.0), min_range=0.4)
    scan = lid.read(packed_for(sc), 0, RobotState(5.0, 5.0, 0.0))
    e = np.abs(lid.elevations)
    far = 0.1 / np.sin(e) >= 0.4
    neg = lid.elevations < 0
    assert np.all(np.isinf(scan.range_image[neg & ~far]))
    assert np.all(np.isfinite(scan.range_image[neg & far]))
    assert (neg & ~far).sum() > 0 and (neg & far).sum() > 0
    # the cloud holds exactly the kept returns, none closer than min_range
    assert len(scan.cloud) == np.isfinite(scan.range_image).sum() == (neg & far).sum() * 1800
    assert np.linalg.norm(scan.cloud.xyz, axis=1).min() >= 0.4 - 1e-6
    assert set(np.unique(scan.cloud.ring)) == set(np.flatnonzero(neg & far))


def _analytic_room_hit(ox, oy, oz, phi, el, w, h, top):
    """World hit points of rays from (ox, oy, oz) in the closed room [0, w] x [0, h] x [0, top]."""
    s = _room_s(ox, oy, phi, w, h)
    tz = np.tan(el)
    with np.errstate(divide="ignore"):
        s_plane = np.where(tz < 0, oz / -tz, np.where(tz > 0, (top - oz) / tz, np.inf))
    floor = (tz < 0) & (s_plane < s)
    s = np.minimum(s, s_plane)
    return np.column_stack([ox + s * np.cos(phi), oy + s * np.sin(phi), oz + s * tz]), floor


def _surface_error(p, w, h, top):
    d = np.minimum.reduce(
        [
            np.abs(p[:, 0]),
            np.abs(p[:, 0] - w),
            np.abs(p[:, 1]),
            np.abs(p[:, 1] - h),
            np.abs(p[:, 2]),
            np.abs(p[:, 2] - top),
        ]
    )
    outside = np.maximum.reduce([-p[:, 0], p[:, 0] - w, -p[:, 1], p[:, 1] - h, -p[:, 2], p[:, 2] - top, 0 * d])
    return np.maximum(d, outside)


def _to_world(cloud, poses_per_point, mount):
    xyz = cloud.xyz.astype(float)
    x, y, th = poses_per_point.T
    ox = x + np.cos(th) * mount.x - np.sin(th) * mount.y
    oy = y + np.sin(th) * mount.x + np.cos(th) * mount.y
    yaw = th + mount.yaw
    c, s = np.cos(yaw), np.sin(yaw)
    world = np.column_stack(
        [ox + c * xyz[:, 0] - s * xyz[:, 1], oy + s * xyz[:, 0] + c * xyz[:, 1], mount.z + xyz[:, 2]]
    )
    return world, ox, oy, yaw


def test_lidar3d_motion_distortion_and_deskew():
    w = h = 8.0
    top = 3.0
    sc = _room(w, h, wall_top=top, ceiling=top)
    mount = Mount(0.1, 0.05, 0.6, 0.2)
    cfg = Lidar3DConfig(mount=mount)
    x, y, th, v, om = 4.0, 3.5, 0.3, 0.5, 1.0
    moving = RobotState(x, y, th, v=v, omega=om, t=7.0)
    still = RobotState(x, y, th, t=7.0)
    s_static = Lidar3D(cfg).read(packed_for(sc), 0, still)
    s_moving = Lidar3D(cfg).read(packed_for(sc), 0, moving)
    # the sweep taken while turning differs from the static one
    diff = np.abs(s_moving.range_image.astype(float) - s_static.range_image.astype(float))
    assert np.nanmax(diff) > 0.05
    # ... but not when motion distortion is switched off
    s_off = Lidar3D(Lidar3DConfig(mount=mount, motion_distortion=False)).read(packed_for(sc), 0, moving)
    np.testing.assert_array_equal(s_off.range_image, s_static.range_image)

    period = 1.0 / cfg.rate_hz
    cols = np.arange(cfg.n_azimuth)
    col_poses = np.array([integrate_arc(x, y, th, v, om, c / cfg.n_azimuth * period - period) for c in cols])
    cloud = s_moving.cloud
    assert len(cloud) == 16 * 1800
    col = np.rint(cloud.t.astype(float) * cfg.rate_hz * cfg.n_azimuth).astype(int)
    # deskew: every point re-projected with the pose at its own time stamp ...
    world, ox, oy, yaw = _to_world(cloud, col_poses[col], mount)
    # ... lies on the room's surfaces, exactly where the static world puts that ray's hit
    assert _surface_error(world, w, h, top).max() < 1e-3
    el = np.deg2rad(np.asarray(cfg.elevations_deg))[cloud.ring.astype(int)]
    expect, floor = _analytic_room_hit(ox, oy, mount.z, yaw + cloud.azimuth.astype(float), el, w, h, top)
    assert np.abs(world - expect).max() < 1e-3
    # the static sweep satisfies the same with the one pose
    st_world, *_ = _to_world(s_static.cloud, np.tile([x, y, th], (len(s_static.cloud), 1)), mount)
    assert _surface_error(st_world, w, h, top).max() < 1e-3
    # while ignoring the motion (one pose for the whole moving sweep) leaves points off the walls
    naive, *_ = _to_world(cloud, np.tile([x, y, th], (len(cloud), 1)), mount)
    assert _surface_error(naive, w, h, top).max() > 0.05
    # the ground flags follow the points on the floor
    g = s_moving.ground[cloud.ring.astype(int), col]
    np.testing.assert_array_equal(g, floor)
    assert 0 < floor.sum() < len(cloud)


def test_lidar3d_faults_blackout_and_drop():
    sc = _room(8.0, 8.0, wall_top=3.0, ceiling=3.0)
    lid = Lidar3D(faults=Faults(blackout=True, t_start=1.0, t_end=2.0))
    ok = lid.read(packed_for(sc), 0, RobotState(4.0, 4.0, 0.0, t=0.5))
    assert len(ok.cloud) == 16 * 1800
    dark = lid.read(packed_for(sc), 0, RobotState(4.0, 4.0, 0.0, t=1.5))
    assert len(dark.cloud) == 0 and np.all(np.isinf(dark.range_image))
    lid = Lidar3D(faults=Faults(drop_prob=0.3))
    scan = lid.read(packed_for(sc), 0, RobotState(4.0, 4.0, 0.0))
    assert abs(1 - len(scan.cloud) / (16 * 1800) - 0.3) < _binom_tol(0.3, 16 * 1800)


# ---------------------------------------------------------------------------------------------
# Camera
# ---------------------------------------------------------------------------------------------
def _expected_view(
    cfg: CameraConfig, cam, yaw, wall_d, wall_color, wall_normal, ground_color, ceiling=None, ceiling_color=None
):
    """Pinhole rays against one wall perpendicular to the heading at distance wall_d (tall enough), the
    floor (z = 0, 1 m checkerboard) and an optional ceiling. Returns uint8 image, depth, surface id, hit."""
    W, H = cfg.width, cfg.height
    f = 0.5 * W / math.tan(math.radians(cfg.hfov_deg) / 2)
    U, V = np.meshgrid((np.arange(W) + 0.5 - 0.5 * W) / f, (np.arange(H) + 0.5 - 0.5 * H) / f)
    lx, ly, lz = np.ones_like(U), -U, -V  # x forward, y left, z up; not normalised
    norm = np.sqrt(lx * lx + ly * ly + lz * lz)
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy, dz = c * lx - s * ly, s * lx + c * ly, lz
    t_wall = np.full(U.shape, wall_d)  # the wall is perpendicular to the heading: forward component is 1
    with np.errstate(divide="ignore"):
        t_floor = np.where(dz < 0, cam[2] / -dz, np.inf)
        t_ceil = np.where(dz > 0, (ceiling - cam[2]) / dz, np.inf) if ceiling is not None else np.full(U.shape, np.inf)
    ts = np.stack([t_wall, t_floor, t_ceil])
    which = np.argmin(ts, axis=0)
    t = ts.min(axis=0)
    dist = t * norm
    hit = np.stack([cam[0] + t * dx, cam[1] + t * dy, cam[2] + t * dz], -1)
    color = np.empty(U.shape + (3,))
    lam = np.empty(U.shape)
    color[which == 0] = wall_color
    lam[which == 0] = abs(np.dot(wall_normal, LIGHT))
    chk = np.where((np.floor(hit[..., 0]) + np.floor(hit[..., 1])) % 2 == 0, 1.12, 0.88)
    color[which == 1] = np.asarray(ground_color)[None] * chk[which == 1][:, None]
    lam[which == 1] = LIGHT[2]
    if ceiling is not None:
        color[which == 2] = ceiling_color
        lam[which == 2] = LIGHT[2]
    k = (cfg.ambient + (1 - cfg.ambient) * lam) / (1 + cfg.fog * dist)
    img = np.floor(np.minimum(color * k[..., None], 1.0) * 255.0)
    # pixels on a checker line or at the wall/floor seam could go either way
    frac = np.minimum(np.abs(hit[..., :2] - np.round(hit[..., :2])).min(axis=-1), 1.0)
    sorted_t = np.sort(ts, axis=0)
    ambiguous = ((which == 1) & (frac < 1e-6)) | (sorted_t[1] - sorted_t[0] < 1e-9)
    return img, dist, which, ambiguous


def _wall_scene(yaw, d_face, material, ceiling=None, extra=None):
    sc = Scene(bounds=(-12.0, -12.0, 12.0, 12.0), ceiling_z=ceiling)
    if material not in sc.materials:
        sc.materials[material] = Material(material, (0.95, 0.50, 0.10))
    # the wall's near face at distance d_face from the world origin along yaw, 40 m wide, 2.5 m high
    c, s = math.cos(yaw), math.sin(yaw)
    sc.add(Solid.box((d_face + 0.25) * c, (d_face + 0.25) * s, 0.5, 40.0, yaw=yaw, material=material))
    for sol in extra or ():
        sc.add(sol)
    return sc


@pytest.mark.parametrize("yaw", [0.0, math.pi / 2, math.pi, -0.6])
@pytest.mark.parametrize("material", ["wall", "door", "paint"])
def test_camera_facing_wall(yaw, material):
    cfg = CameraConfig()
    assert (cfg.width, cfg.height, cfg.hfov_deg) == (160, 120, 72.0)
    cam = Camera(cfg)
    d_face = 3.0
    sc = _wall_scene(yaw, d_face, material)
    state = RobotState(0.0, 0.0, yaw)
    origin = cam.mount.world_origin(state)
    img, depth = cam.render(packed_for(sc), 0, origin)
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8 and depth.shape == (120, 160)
    np.testing.assert_array_equal(cam.read(packed_for(sc), 0, state), img)
    d = d_face - cfg.mount.x  # the camera sits 0.1 m ahead of the base
    normal = np.array([-math.cos(yaw), -math.sin(yaw), 0.0])
    exp_img, exp_depth, which, amb = _expected_view(
        cfg, origin[:3], yaw, d, sc.materials[material].color, normal, sc.ground_color
    )
    assert (which == 0).sum() > 0.5 * which.size and (which == 1).sum() > 0.1 * which.size
    np.testing.assert_allclose(depth, exp_depth, rtol=1e-5)
    bad = (np.abs(img.astype(int) - exp_img.astype(int)).max(axis=-1) > 1) & ~amb
    assert not bad.any(), f"{bad.sum()} pixels differ"
    # the four centre pixels look straight ahead (within half a pixel): material colour x shading
    lam = abs(normal @ LIGHT)
    centre = np.asarray(sc.materials[material].color) * (cfg.ambient + (1 - cfg.ambient) * lam) / (1 + cfg.fog * d)
    np.testing.assert_allclose(img[59:61, 79:81].reshape(-1, 3), np.tile(centre * 255, (4, 1)), atol=1.5)
    np.testing.assert_allclose(depth[59:61, 79:81], d, rtol=1e-4)


def test_camera_odd_size_centre_pixel_is_exact():
    cfg = CameraConfig(width=161, height=121)
    cam = Camera(cfg)
    sc = _wall_scene(0.0, 3.0, "door")
    img, depth = cam.render(packed_for(sc), 0, np.array([0.1, 0.0, 0.5, 0.0]))
    assert depth[60, 80] == pytest.approx(2.9, abs=1e-6)
    lam = LIGHT[0]
    k = (cfg.ambient + (1 - cfg.ambient) * lam) / (1 + cfg.fog * 2.9)
    expect = np.floor(np.asarray(DEFAULT_MATERIALS["door"].color) * k * 255)
    assert np.abs(img[60, 80].astype(int) - expect).max() <= 1
    K = cam.intrinsics()
    assert K[0, 0] == pytest.approx(80.5 / math.tan(math.radians(36)))
    assert K[0, 2] == 80.5 and K[1, 2] == 60.5


def test_camera_ceiling_and_floor():
    cfg = CameraConfig()
    cam = Camera(cfg)
    sc = _wall_scene(0.0, 6.0, "wall", ceiling=2.0)
    sc.ceiling_color = (0.8, 0.7, 0.6)
    origin = cam.mount.world_origin(RobotState())
    img, depth = cam.render(packed_for(sc), 0, origin)
    exp_img, exp_depth, which, amb = _expected_view(
        cfg,
        origin[:3],
        0.0,
        5.9,
        sc.materials["wall"].color,
        np.array([-1.0, 0.0, 0.0]),
        sc.ground_color,
        2.0,
        sc.ceiling_color,
    )
    # the upper rows see the ceiling, the lower rows the floor
    assert np.all(which[:20] == 2) and np.all(which[-20:] == 1) and np.any(which == 0)
    np.testing.assert_allclose(depth, exp_depth, rtol=1e-5)
    bad = (np.abs(img.astype(int) - exp_img.astype(int)).max(axis=-1) > 1) & ~amb
    assert not bad.any(), f"{bad.sum()} pixels differ"
    # the ceiling colour is the scene's, the floor's is the checkered ground colour
    top = img[0, 80].astype(float) / 255
    assert top / top.max() == pytest.approx(np.asarray(sc.ceiling_color) / 0.8, abs=0.02)


def test_camera_sees_glass():
    cfg = CameraConfig(width=161, height=121)
    cam = Camera(cfg)
    glass = Solid.rect(2.0, -5.0, 2.02, 5.0, material="glass")
    sc = _wall_scene(0.0, 4.0, "wall", extra=[glass])
    img, depth = cam.render(packed_for(sc), 0, np.array([0.1, 0.0, 0.5, 0.0]))
    assert depth[60, 80] == pytest.approx(1.9, abs=1e-6)
    k = (cfg.ambient + (1 - cfg.ambient) * LIGHT[0]) / (1 + cfg.fog * 1.9)
    expect = np.floor(np.asarray(DEFAULT_MATERIALS["glass"].color) * k * 255)
    assert np.abs(img[60, 80].astype(int) - expect).max() <= 1


def test_camera_blackout_and_bad_config():
    sc = _wall_scene(0.0, 3.0, "wall")
    cam = Camera(faults=Faults(blackout=True, t_start=1.0))
    before = cam.read(packed_for(sc), 0, RobotState(t=0.5))
    assert before.max() > 0
    dark = cam.read(packed_for(sc), 0, RobotState(t=1.0))
    assert dark.shape == (120, 160, 3) and not dark.any()
    for kw in ({"width": 0}, {"height": 0}, {"hfov_deg": 0.0}, {"hfov_deg": 180.0}):
        with pytest.raises(SensorError):
            CameraConfig(**kw)


# ---------------------------------------------------------------------------------------------
# Faults
# ---------------------------------------------------------------------------------------------
def _fault_fractions(faults, reads=5, n=2000):
    sc = _room(6.0, 4.0)
    lid = Lidar2D(n_beams=n, faults=faults, seed=3)
    r = np.concatenate([lid.read(packed_for(sc), 0, RobotState(3.0, 2.0, 0.0, t=0.1 * i)).ranges for i in range(reads)])
    return np.isnan(r).mean(), np.isposinf(r).mean(), r.size


@pytest.mark.parametrize(
    "drop, nan, inf",
    [(0.2, 0.0, 0.0), (0.0, 0.1, 0.0), (0.0, 0.0, 0.15), (0.2, 0.1, 0.15), (1.0, 0.0, 0.0)],
)
def test_fault_probabilities(drop, nan, inf):
    f_nan, f_inf, n = _fault_fractions(Faults(drop_prob=drop, nan_prob=nan, inf_prob=inf))
    # faults are applied in turn (drop, then NaN, then inf), each overwriting the previous
    p_nan = nan * (1 - inf)
    p_inf = 1 - (1 - drop) * (1 - nan) * (1 - inf) - p_nan
    assert abs(f_nan - p_nan) < _binom_tol(p_nan, n) + 1e-12
    assert abs(f_inf - p_inf) < _binom_tol(p_inf, n) + 1e-12


def test_fault_time_window():
    sc = _room(6.0, 4.0)
    lid = Lidar2D(n_beams=100, faults=Faults(drop_prob=1.0, t_start=1.0, t_end=2.0))
    finite = [
        np.isfinite(lid.read(packed_for(sc), 0, RobotState(3.0, 2.0, 0.0, t=t)).ranges).all()
        for t in (0.0, 0.99, 1.0, 1.5, 1.99, 2.0, 3.0)
    ]
    assert finite == [True, True, False, False, False, True, True]
    assert Faults(t_start=1.0, t_end=2.0).active(1.0) and not Faults(t_start=1.0, t_end=2.0).active(2.0)
    assert not Faults().any and Faults(frozen=True).any


def test_frozen_output_repeats_last_reading_then_resumes():
    sc = _room(6.0, 4.0)
    lid = Lidar2D(n_beams=90, faults=Faults(frozen=True, t_start=1.0, t_end=2.0))
    fresh = Lidar2D(n_beams=90)
    times = [0.0, 0.5, 1.0, 1.4, 1.9, 2.0, 2.5]
    scans = [lid.read(packed_for(sc), 0, RobotState(1.0 + t, 2.0, 0.1 * t, t=t)) for t in times]
    last_good = scans[1]
    for s in scans[2:5]:
        np.testing.assert_array_equal(s.ranges, last_good.ranges)
        assert s.t == 0.5
    for t, s in zip(times[5:], scans[5:], strict=True):
        assert s.t == t
        ref = fresh.read(packed_for(sc), 0, RobotState(1.0 + t, 2.0, 0.1 * t, t=t))
        np.testing.assert_array_equal(s.ranges, ref.ranges)
    assert not np.array_equal(scans[5].ranges, last_good.ranges)
    # the IMU freezes the same way
    imu = Imu(faults=Faults(frozen=True, t_start=1.0, t_end=2.0))
    a = imu.read(None, 0, RobotState(t=0.5, omega=0.2))
    b = imu.read(None, 0, RobotState(t=1.5, omega=0.9))
    c = imu.read(None, 0, RobotState(t=2.5, omega=0.9))
    np.testing.assert_array_equal(b.gyro, a.gyro)
    assert c.gyro[2] == pytest.approx(0.9, abs=0.05)


@pytest.mark.parametrize("kw", [{"drop_prob": -0.1}, {"nan_prob": 1.5}, {"inf_prob": math.nan}, {"drop_prob": 2}])
def test_faults_validation(kw):
    with pytest.raises(SensorError):
        Faults(**kw)


def test_imu_nan_fault():
    imu = Imu(faults=Faults(nan_prob=1.0))
    r = imu.read(None, 0, RobotState())
    assert np.all(np.isnan(r.gyro)) and np.all(np.isnan(r.accel))


# ---------------------------------------------------------------------------------------------
# IMU
# ---------------------------------------------------------------------------------------------
def _imu_mean(imu, state, n=3000):
    g, a = [], []
    for _ in range(n):
        r = imu.read(None, 0, state)  # the same time stamp: no bias walk
        g.append(r.gyro)
        a.append(r.accel)
    return np.mean(g, axis=0), np.mean(a, axis=0), np.std(g, axis=0)


def test_imu_at_rest():
    imu = Imu(gyro_bias=0.05, accel_bias=0.1, seed=4)
    assert np.abs(imu.bias_gyro).max() > 0.005  # a bias big enough to see
    g, a, g_std = _imu_mean(imu, RobotState(1.0, 2.0, 0.5))
    np.testing.assert_allclose(g, imu.bias_gyro, atol=5 * 0.005 / math.sqrt(3000))
    np.testing.assert_allclose(g_std, 0.005, rtol=0.1)
    np.testing.assert_allclose(a, [0.0, 0.0, GRAVITY] + imu.bias_accel, atol=5 * 0.05 / math.sqrt(3000))
    assert a[2] == pytest.approx(GRAVITY, abs=0.5)


@pytest.mark.parametrize("v, w", [(0.5, 1.0), (1.2, -0.4), (0.0, 2.0)])
def test_imu_turning(v, w):
    imu = Imu(gyro_noise=0.002, accel_noise=0.02, seed=9)
    g, a, _ = _imu_mean(imu, RobotState(v=v, omega=w), n=1000)
    np.testing.assert_allclose(g[2] - imu.bias_gyro[2], w, atol=5 * 0.002 / math.sqrt(1000))
    assert g[2] == pytest.approx(w, abs=0.02)
    np.testing.assert_allclose(a[1] - imu.bias_accel[1], v * w, atol=5 * 0.02 / math.sqrt(1000))
    assert a[1] == pytest.approx(v * w, abs=0.1)


def test_imu_forward_acceleration_and_bias_walk():
    imu = Imu(gyro_noise=0.0, accel_noise=0.0, gyro_bias=0.0, accel_bias=0.0, gyro_bias_walk=0.01, seed=1)
    r = imu.read(None, 0, RobotState(a=0.7, t=0.0))
    assert r.accel == pytest.approx([0.7, 0.0, GRAVITY])
    assert r.gyro == pytest.approx([0.0, 0.0, 0.0])
    later = [imu.read(None, 0, RobotState(t=t)).gyro[2] for t in np.arange(1, 401) * 0.25]
    # a random walk of 0.01 rad/s/sqrt(s) over 100 s spreads to about 0.1 rad/s
    assert 0.0 < np.std(later) < 0.3 and np.abs(later).max() > 1e-3


# ---------------------------------------------------------------------------------------------
# wheel odometry
# ---------------------------------------------------------------------------------------------
def _commands(n):
    out = []
    for k in range(n):
        phase = (k // 40) % 4
        out.append(Command(0.8, (0.0, 0.6, -0.9, 0.2)[phase]))
    return out


def _run_odometry(odo, n=400, dt=0.05, start=(1.0, -2.0, 0.4)):
    dd = DiffDrive(odo.config.robot)
    st_ = RobotState(*start)
    truth, est, dist = [], [], []
    travelled = 0.0
    for cmd in _commands(n):
        r = odo.read(None, 0, st_)
        truth.append(st_.pose())
        est.append(r.pose)
        dist.append(travelled)
        nxt = dd.step(st_, cmd, dt)
        travelled += abs(nxt.v) * dt
        st_ = nxt
    return np.array(truth), np.array(est), np.array(dist)


def test_wheel_odometry_without_slip_is_exact():
    odo = WheelOdometry(slip_std=0.0, robot=RobotConfig())
    truth, est, _ = _run_odometry(odo)
    np.testing.assert_allclose(est[:, :2], truth[:, :2], atol=1e-9)
    np.testing.assert_allclose(np.angle(np.exp(1j * (est[:, 2] - truth[:, 2]))), 0.0, atol=1e-9)
    r = odo.read(None, 0, RobotState(0, 0, 0, v=0.5, omega=0.3, t=100.0))
    assert r.twist == pytest.approx([0.5, 0.3])
    assert r.wheel_speeds == pytest.approx(RobotConfig().wheel_speeds(0.5, 0.3))


def test_wheel_odometry_slip_noise_on_both_wheels():
    cfg = RobotConfig()
    odo = WheelOdometry(slip_std=0.03, robot=cfg, seed=12)
    true_l, true_r = cfg.wheel_speeds(0.6, 0.8)
    meas = np.array([odo.read(None, 0, RobotState(v=0.6, omega=0.8, t=0.01 * k)).wheel_speeds for k in range(3000)])
    rel = meas / np.array([true_l, true_r]) - 1.0
    np.testing.assert_allclose(rel.mean(axis=0), 0.0, atol=5 * 0.03 / math.sqrt(3000))
    np.testing.assert_allclose(rel.std(axis=0), 0.03, rtol=0.08)
    assert abs(np.corrcoef(rel.T)[0, 1]) < 0.1  # independent wheels


def test_wheel_odometry_radius_calibration_error_scales_distance():
    odo = WheelOdometry(slip_std=0.0, wheel_radius_error=0.02)
    odo.read(None, 0, RobotState(0.0, 0.0, 0.0, v=1.0, t=0.0))
    for k in range(1, 101):
        r = odo.read(None, 0, RobotState(0.1 * k, 0.0, 0.0, v=1.0, t=0.1 * k))
    assert r.pose == pytest.approx([10.2, 0.0, 0.0])
    assert r.twist[0] == pytest.approx(1.02)


def test_wheel_odometry_drifts_with_distance_and_is_seeded():
    errs = []
    for seed in range(16):
        truth, est, dist = _run_odometry(WheelOdometry(slip_std=0.05, seed=seed), n=640)
        errs.append(np.hypot(*(est[:, :2] - truth[:, :2]).T))
    errs = np.array(errs)
    i5 = np.searchsorted(dist, 5.0)
    i20 = np.searchsorted(dist, 20.0)
    rms = np.sqrt(np.mean(errs**2, axis=0))
    assert rms[0] == 0.0
    assert rms[i5] > 1e-3
    assert rms[i20] > 2.0 * rms[i5]
    a = _run_odometry(WheelOdometry(slip_std=0.05, seed=3), n=100)[1]
    b = _run_odometry(WheelOdometry(slip_std=0.05, seed=3), n=100)[1]
    c = _run_odometry(WheelOdometry(slip_std=0.05, seed=4), n=100)[1]
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    odo = WheelOdometry(slip_std=0.05, seed=3)
    first = _run_odometry(odo, n=100)[1]
    odo.reset()
    np.testing.assert_array_equal(_run_odometry(odo, n=100)[1], first)
