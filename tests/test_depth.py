"""The depth camera (RealSense D435i-like): z-depth of a wall, σ ∝ z² noise, back-projection round trip, a low box
the VLP-16 misses, faults and frame validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lidarnav.errors import SensorError
from lidarnav.robot import RobotState
from lidarnav.sensors.base import Faults, Mount
from lidarnav.sensors.depth import D435I_NOISE_COEFF, DepthCamera, DepthCameraConfig
from lidarnav.sensors.lidar import Lidar3D, Lidar3DConfig
from lidarnav.sensors.raycast import packed_for
from lidarnav.world.scene import Scene, Solid


def _wall_scene(x_wall: float) -> Scene:
    sc = Scene(bounds=(-20.0, -20.0, 20.0, 20.0))
    sc.add(Solid.rect(x_wall, -15.0, x_wall + 0.5, 15.0, 0.0, 6.0, "wall"))
    return sc


def _level(**kw) -> DepthCamera:
    base = dict(pitch_deg=0.0, mount=Mount(0.0, 0.0, 1.0, 0.0), noise_coeff=0.0)
    base.update(kw)
    return DepthCamera(DepthCameraConfig(**base))


def test_d435i_preset_values():
    c = DepthCameraConfig.d435i()
    assert (c.hfov_deg, c.vfov_deg, c.min_range, c.max_range) == (87.0, 58.0, 0.3, 10.0)
    assert c.pitch_deg > 0  # looks down
    assert c.noise_coeff == pytest.approx(D435I_NOISE_COEFF) and 3e-3 < D435I_NOISE_COEFF < 4e-3
    assert DepthCameraConfig.d435i(width=848, height=480).fx == pytest.approx(447.0, abs=1.0)


@pytest.mark.parametrize("dist", [1.0, 2.5, 6.0])
def test_flat_wall_reads_its_distance_on_every_pixel(dist):
    cam = _level()
    frame = cam.read(packed_for(_wall_scene(dist)), 0, RobotState(0.0, 0.0, 0.0))
    d = frame.depth
    assert d.shape == (120, 212) and d.dtype == np.float32
    # z-depth (along the optical axis), not the ray length: the same on the whole wall
    on = d > 0
    assert on.mean() > 0.45  # the wall fills the upper part; the floor below 1 m is within range too
    wall = np.abs(d - dist) < 1e-3
    assert wall[: d.shape[0] // 2].all()  # the upper half sees only the wall (it is 6 m high)


def test_out_of_range_is_zero():
    cam = _level()
    d = cam.read(packed_for(_wall_scene(12.0)), 0, RobotState(0.0, 0.0, 0.0)).depth
    assert (d[:30] == 0).all()  # the wall at 12 m is beyond the 10 m limit
    near = DepthCamera(DepthCameraConfig(pitch_deg=0.0, mount=Mount(0, 0, 1.0, 0), noise_coeff=0.0))
    d2 = near.read(packed_for(_wall_scene(0.2)), 0, RobotState(0.0, 0.0, 0.0)).depth
    assert (d2 == 0).all()  # closer than 0.3 m


def test_noise_std_grows_with_the_square_of_the_range():
    stds = []
    dists = [2.0, 4.0, 8.0]
    for dist in dists:
        cam = _level(noise_coeff=D435I_NOISE_COEFF, seed=1)
        packed = packed_for(_wall_scene(dist))
        d = cam.read(packed, 0, RobotState(0.0, 0.0, 0.0)).depth[:50].astype(np.float64)
        err = d[d > 0] - dist
        assert abs(err.mean()) < 4 * D435I_NOISE_COEFF * dist**2 / math.sqrt(err.size)
        stds.append(err.std())
    stds = np.array(stds)
    np.testing.assert_allclose(stds, D435I_NOISE_COEFF * np.square(dists), rtol=0.05)
    # log-log slope 2
    slope = np.polyfit(np.log(dists), np.log(stds), 1)[0]
    assert slope == pytest.approx(2.0, abs=0.1)


def test_back_projection_round_trip_and_points_on_the_wall():
    cam = DepthCamera(DepthCameraConfig(noise_coeff=0.0, mount=Mount(0.3, 0.1, 0.4, 0.2), pitch_deg=25.0))
    sc = _wall_scene(3.0)
    st = RobotState(0.0, 0.0, 0.0)
    d = cam.read(packed_for(sc), 0, st).depth
    pts = cam.points(d)
    assert pts.shape[0] == int((d > 0).sum())
    # points are in the base frame: either on the wall face x = 3 or on the floor z = 0
    on_wall = np.abs(pts[:, 0] - 3.0) < 2e-3
    on_floor = np.abs(pts[:, 2]) < 2e-3
    assert (on_wall | on_floor).all() and on_wall.any() and on_floor.any()
    # project back: the pixel centres and depths of the valid pixels
    u, v, z = cam.project(pts)
    rows, cols = np.nonzero(d > 0)
    np.testing.assert_allclose(u, cols + 0.5, atol=1e-4)
    np.testing.assert_allclose(v, rows + 0.5, atol=1e-4)
    np.testing.assert_allclose(z, d[d > 0], atol=1e-5)
    # strided back-projection is a subset
    assert cam.points(d, stride=4).shape[0] == int((d[::4, ::4] > 0).sum())


def test_low_box_below_the_lowest_vlp16_ring_is_seen_by_the_depth_camera():
    """A 0.1 m box 1.0 m ahead: the VLP-16 at 0.55 m (lowest ring −15°) passes over it (its lowest ring meets
    a 0.1 m top only beyond 1.68 m); the downward-looking depth camera sees it."""
    sc = Scene(bounds=(-10.0, -10.0, 10.0, 10.0))
    sc.add(Solid.rect(0.9, -0.3, 1.3, 0.3, 0.0, 0.10, "pallet"))
    st = RobotState(0.0, 0.0, 0.0)
    packed = packed_for(sc)
    lidar = Lidar3D(Lidar3DConfig(mount=Mount(0.0, 0.0, 0.55, 0.0), motion_distortion=False))
    xyz = lidar.read(packed, 0, st).cloud.xyz.astype(np.float64)
    z_base = xyz[:, 2] + 0.55
    on_box = (np.abs(xyz[:, 0] - 1.1) < 0.25) & (np.abs(xyz[:, 1]) < 0.35) & (z_base > 0.02)
    assert not on_box.any()
    cam = DepthCamera(DepthCameraConfig(noise_coeff=0.0))
    pts = cam.points(cam.read(packed, 0, st).depth)
    box = (pts[:, 0] > 0.85) & (pts[:, 0] < 1.35) & (np.abs(pts[:, 1]) < 0.35) & (pts[:, 2] > 0.05)
    assert box.sum() > 50
    assert np.abs(pts[box, 2].max() - 0.10) < 1e-3


def test_wrong_size_frame_is_a_sensor_error_naming_the_sizes():
    cam = DepthCamera()
    with pytest.raises(SensorError, match=r"shape \(480, 848\).*\(120, 212\)"):
        cam.points(np.zeros((480, 848), np.float32))
    with pytest.raises(SensorError, match="shape"):
        cam.points(np.zeros(120 * 212, np.float32))
    with pytest.raises(SensorError, match="dtype"):
        cam.points(np.zeros((120, 212), np.int32))
    with pytest.raises(SensorError, match="width"):
        DepthCameraConfig(width=0)
    with pytest.raises(SensorError, match="pitch"):
        DepthCameraConfig(pitch_deg=70.0)


def test_faults_blackout_drops_frozen_and_bias():
    sc = _wall_scene(3.0)
    packed = packed_for(sc)
    st = RobotState(0.0, 0.0, 0.0, t=1.0)
    clean = _level().read(packed, 0, st).depth
    black = _level(seed=0)
    black.set_faults(Faults(blackout=True))
    assert (black.read(packed, 0, st).depth == 0).all()
    drop = _level()
    drop.set_faults(Faults(drop_prob=0.5))
    dd = drop.read(packed, 0, st).depth
    assert np.isfinite(dd).all() and 0.3 < ((dd == 0) & (clean > 0)).sum() / (clean > 0).sum() < 0.7
    biased = _level()
    biased.set_faults(Faults(bias=0.1))
    bd = biased.read(packed, 0, st).depth
    np.testing.assert_allclose(bd[clean > 0], clean[clean > 0] + 0.1, atol=1e-5)
    assert (bd[clean == 0] == 0).all()  # no return stays no return
    nanf = _level()
    nanf.set_faults(Faults(nan_prob=0.2))
    nd = nanf.read(packed, 0, st).depth
    assert np.isnan(nd).any()
    assert nanf.points(nd).shape[0] < (clean > 0).sum()  # NaN pixels are skipped
    frz = _level()
    first = frz.read(packed, 0, st)
    frz.set_faults(Faults(frozen=True))
    again = frz.read(packed, 0, RobotState(1.0, 0.0, 0.0, t=2.0))
    assert again.stamp == first.stamp and np.array_equal(again.depth, first.depth)
