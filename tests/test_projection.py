"""Range images (Lidar3D layout, paper 002's front image) and planar scans from clouds (paper 003's 21 bins)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from lidarnav.errors import ConfigError
from lidarnav.perception.projection import (
    FAST_ATAN_ERR,
    bin_centers,
    bin_ranges,
    fast_atan2,
    front_range_image,
    range_image,
    scan_from_cloud,
)
from lidarnav.pointcloud import PointCloud
from lidarnav.robot import RobotState
from lidarnav.sensors import Lidar2D, Lidar3D, Mount, packed_for
from lidarnav.world.generators import generate
from lidarnav.world.scene import Scene, Solid

HDL64_FOV = (math.radians(-24.9), math.radians(2.0))


@pytest.fixture(scope="module")
def sweep():
    scene = generate("warehouse", 2)
    x, y = scene.start.center
    return Lidar3D().read(packed_for(scene), 0, RobotState(x, y, 0.7, t=3.0))


def test_range_image_reproduces_the_simulated_one(sweep):
    img, idx = range_image(sweep.cloud, return_index=True)
    ref = sweep.range_image
    assert img.shape == ref.shape == (16, 1800) and img.dtype == np.float32
    fin = np.isfinite(ref)
    np.testing.assert_array_equal(np.isfinite(img), fin)
    # the cloud stores x, y, z in float32: ranges come back to within one float32 rounding
    np.testing.assert_allclose(img[fin], ref[fin], rtol=2.4e-7, atol=0)
    # every cell's point is the one the simulator put there
    ring = sweep.cloud.ring.astype(np.int64)
    col = np.rint((sweep.cloud.azimuth.astype(np.float64) + math.pi) / (2 * math.pi / 1800)).astype(np.int64) % 1800
    np.testing.assert_array_equal(idx[ring, col], np.arange(len(sweep.cloud)))


def test_elevation_binning_without_a_ring_field(sweep):
    bare = PointCloud(sweep.cloud.xyz)
    img = range_image(bare)  # 16 rings: VLP-16's ±15°
    np.testing.assert_array_equal(img, range_image(sweep.cloud))
    np.testing.assert_array_equal(range_image(sweep.cloud, ring_field=None), img)


def test_front_image_is_paper_002_layout(sweep):
    front = front_range_image(sweep.cloud)
    assert front.shape == (1, 900, 16) and front.dtype == np.float32
    full = range_image(sweep.cloud)
    np.testing.assert_array_equal(front[0], full[:, 450:1350].T)
    # column i looks at -π/2 + i π/900: column 450 straight ahead
    ahead = sweep.cloud.xyz[(np.abs(sweep.cloud.azimuth) < 1e-6) & (sweep.cloud.ring == 7)]
    assert front[0, 450, 7] == pytest.approx(float(np.linalg.norm(ahead[0])), rel=1e-6)
    zero = front_range_image(sweep.cloud, fill=0.0)
    assert np.all(zero[np.isinf(front)] == 0.0) and np.array_equal(zero[np.isfinite(front)], front[np.isfinite(front)])


def test_partial_images_wrap_around_behind(sweep):
    full = range_image(sweep.cloud)
    rear = range_image(sweep.cloud, n_azimuth=900, azimuth_range=(math.pi / 2, 3 * math.pi / 2))
    np.testing.assert_array_equal(rear, np.concatenate([full[:, 1350:], full[:, :450]], axis=1))
    shifted = range_image(sweep.cloud, azimuth_range=(0.0, 2 * math.pi))
    np.testing.assert_array_equal(shifted, np.roll(full, -900, axis=1))


def _numpy_reference(xyz, n_rings, n_az, fov):
    """Nearest return per cell with numpy's exact atan2: the kernel must agree cell for cell."""
    p = xyz.astype(np.float64)
    ok = np.isfinite(p).all(axis=1)
    p = p[ok]
    rh = np.hypot(p[:, 0], p[:, 1])
    el = np.arctan2(p[:, 2], rh)
    az = np.arctan2(p[:, 1], p[:, 0])
    # the kernel's arithmetic, so that points exactly on a cell boundary fall the same way
    row = np.floor((el - fov[0]) * ((n_rings - 1) / (fov[1] - fov[0])) + 0.5).astype(np.int64)
    col = np.floor((az + math.pi) * (1.0 / (2 * math.pi / n_az)) + 0.5).astype(np.int64) % n_az
    r = np.sqrt(rh**2 + p[:, 2] ** 2)
    keep = (row >= 0) & (row < n_rings) & (r > 0)
    out = np.full(n_rings * n_az, np.inf)
    np.minimum.at(out, row[keep] * n_az + col[keep], r[keep])
    return out.reshape(n_rings, n_az).astype(np.float32)


@pytest.fixture(scope="module")
def kitti_cloud(data_dir):
    p = data_dir / "kitti_odometry_seq00_frames" / "velodyne" / "000001.bin"
    if not p.exists():
        pytest.skip(f"KITTI frame missing: {p}")
    a = np.fromfile(p, dtype=np.float32).reshape(-1, 4)
    return PointCloud(a[:, :3], {"intensity": a[:, 3]})


def test_kitti_range_image_matches_exact_binning(kitti_cloud):
    img = range_image(kitti_cloud, n_rings=64, n_azimuth=2048, fov=HDL64_FOV)
    ref = _numpy_reference(kitti_cloud.xyz, 64, 2048, HDL64_FOV)
    np.testing.assert_array_equal(np.isfinite(img), np.isfinite(ref))
    np.testing.assert_allclose(img, ref, rtol=1e-6)
    assert np.isfinite(img).mean() > 0.7


def test_the_projections_of_a_kitti_frame_have_their_layouts(kitti_cloud):
    """What benchmarks/bench_projection.py times (the ≤ 5 ms goal lives there, not in a timed test): each
    operation on the real frame gives its documented layout with returns in it."""
    ri = range_image(kitti_cloud, n_rings=64, n_azimuth=2048, fov=HDL64_FOV)
    assert ri.shape == (64, 2048) and np.isfinite(ri).mean() > 0.7
    assert range_image(kitti_cloud).shape == (16, 1800)
    front = front_range_image(kitti_cloud)
    assert front.shape == (1, 900, 16) and np.isfinite(front).any()
    scan = scan_from_cloud(kitti_cloud, (-0.5, 0.5))
    assert len(scan.ranges) == 21 and np.isfinite(scan.ranges).any()


def test_fast_atan2_error_bound():
    import numba as nb

    @nb.njit
    def run(y, x, out):
        for i in range(y.shape[0]):
            out[i] = fast_atan2(y[i], x[i])

    rng = np.random.default_rng(0)
    y = np.r_[rng.normal(size=200_000), 0.0, 0.0, 1.0, -1.0, 0.0]
    x = np.r_[rng.normal(size=200_000), 1.0, -1.0, 0.0, 0.0, 0.0]
    out = np.empty_like(y)
    run(y, x, out)
    assert np.abs(out - np.arctan2(y, x)).max() < FAST_ATAN_ERR


# ---------------------------------------------------------------------------------------------------------
# planar scans
# ---------------------------------------------------------------------------------------------------------
def _walls(w=7.0, h=5.0, t=0.2) -> Scene:
    sc = Scene(bounds=(-1.0, -1.0, w + 1.0, h + 1.0))
    for r in ((-t, -t, w + t, 0.0), (-t, h, w + t, h + t), (-t, 0.0, 0.0, h), (w, 0.0, w + t, h)):
        sc.add(Solid.rect(*r, z_max=2.5))
    sc.add(Solid.box(5.0, 1.5, 0.6, 0.8, 0.4, z_max=1.2))
    sc.add(Solid.circle(2.0, 3.8, 0.3, z_max=2.0))
    return sc


def _reference_bins(scan, n_bins, fov):
    """The 2D scan's minimum per bin, written out independently of bin_ranges."""
    w = fov / n_bins
    out = np.full(n_bins, np.inf)
    for r, a in zip(scan.ranges.astype(float), scan.angles.astype(float), strict=True):
        b = math.floor((a + fov / 2) / w)
        if 0 <= b < n_bins and r < out[b]:
            out[b] = r
    return out


@pytest.mark.parametrize("pose", [(2.3, 1.9, 0.4), (4.1, 3.1, -2.0), (1.2, 1.1, 2.9)])
@pytest.mark.parametrize("height", [0.3, 0.6, 1.0])
def test_scan_from_cloud_matches_a_2d_lidar(pose, height):
    sc = _walls()
    state = RobotState(*pose)
    sweep = Lidar3D().read(packed_for(sc), 0, state)  # mounted 0.6 m high
    lid2 = Lidar2D(n_beams=1800, fov=2 * math.pi, max_range=30.0, mount=Mount(0.0, 0.0, height, 0.0))
    scan2 = lid2.read(packed_for(sc), 0, state)
    dz = height - 0.6
    ls = scan_from_cloud(sweep.cloud, z_band=(dz - 0.15, dz + 0.15), n_bins=21, fov=math.pi)
    assert ls.ranges.shape == ls.angles.shape == (21,)
    np.testing.assert_allclose(ls.angles, bin_centers(21, math.pi), atol=1e-6)
    ref = _reference_bins(scan2, 21, math.pi)
    assert np.all(np.isfinite(ref)) and np.all(np.isfinite(ls.ranges))
    np.testing.assert_allclose(ls.ranges, ref, atol=0.02)
    np.testing.assert_allclose(bin_ranges(scan2.ranges, scan2.angles, 21, math.pi), ref, rtol=0, atol=0)


def test_scan_from_cloud_band_range_and_full_circle():
    pts = np.array([[2.0, 0.0, 0.0], [1.0, 0.0, 0.5], [0.0, 3.0, 0.0], [-4.0, 0.0, 0.0], [np.nan, 0, 0]])
    cloud = PointCloud(pts)
    s = scan_from_cloud(cloud, (-0.1, 0.1), n_bins=4, fov=2 * math.pi)
    # bins from -π: [-π, -π/2), [-π/2, 0), [0, π/2), [π/2, π)
    assert s.ranges[2] == 2.0 and s.ranges[3] == 3.0 and s.ranges[0] == 4.0 and np.isinf(s.ranges[1])
    s = scan_from_cloud(cloud, (-0.1, 0.6), n_bins=2, fov=math.pi, max_range=3.5)
    assert s.ranges[1] == 1.0 and np.isinf(s.ranges[0])  # (1, 0) is at angle 0: the left half-open bin
    assert np.all(np.isinf(scan_from_cloud(PointCloud(np.zeros((0, 3))), n_bins=21).ranges))
    with pytest.raises(ConfigError):
        scan_from_cloud(cloud, (0.5, -0.5))
    with pytest.raises(ConfigError):
        scan_from_cloud(cloud, n_bins=0)


@settings(max_examples=50, deadline=None)
@given(
    # subnormal float32 coordinates (1e-45 m) are no LiDAR return; their ranges cannot be exact in float32
    xyz=arrays(
        np.float32,
        st.tuples(st.integers(0, 80), st.just(3)),
        elements=st.floats(-30, 30, width=32, allow_subnormal=False),
    ),
    n_az=st.integers(8, 400),
)
def test_range_image_cells_hold_the_nearest_point(xyz, n_az):
    cloud = PointCloud(xyz)
    img, idx = range_image(cloud, n_rings=16, n_azimuth=n_az, return_index=True)
    ref = _numpy_reference(xyz, 16, n_az, (math.radians(-15), math.radians(15)))
    np.testing.assert_array_equal(np.isfinite(img), np.isfinite(ref))
    np.testing.assert_allclose(img, ref, rtol=1e-6)
    hit = idx >= 0
    np.testing.assert_allclose(
        np.linalg.norm(xyz[idx[hit]].astype(np.float64), axis=1), img[hit].astype(np.float64), rtol=1e-6
    )


def test_bad_arguments():
    c = PointCloud(np.ones((3, 3)))
    for kw in ({"n_rings": 0}, {"n_azimuth": 0}, {"fov": (0.2, 0.1)}, {"azimuth_range": (0.0, 7.0)}):
        with pytest.raises(ConfigError):
            range_image(c, **kw)
    with pytest.raises(ConfigError):
        front_range_image(c, fov=0.0)
    assert np.all(np.isinf(range_image(PointCloud(np.zeros((0, 3))))))
