"""Voxel map: per-voxel centroid/count against a brute-force reference, chunked integration, PLY export."""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from lidarnav.errors import ConfigError, MatchError
from lidarnav.io.pointcloud_io import read_cloud
from lidarnav.pointcloud import PointCloud
from lidarnav.slam.map3d import VoxelMap, VoxelMapConfig, keys_to_index, voxel_keys


def reference(xyz: np.ndarray, size: float) -> dict:
    acc = defaultdict(lambda: [np.zeros(3), 0])
    for p in xyz:
        k = tuple(np.floor(p / size).astype(int))
        acc[k][0] += p
        acc[k][1] += 1
    return {k: (s / n, n) for k, (s, n) in acc.items()}


def pose(yaw: float, t) -> np.ndarray:
    T = np.eye(4)
    c, s = math.cos(yaw), math.sin(yaw)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = t
    return T


coords = arrays(np.float64, st.tuples(st.integers(1, 60), st.just(3)), elements=st.floats(-20.0, 20.0))


@settings(max_examples=40, deadline=None)
@given(coords, st.sampled_from([0.05, 0.1, 0.5, 1.0]), st.integers(1, 4))
def test_centroids_and_counts_match_reference(xyz, size, chunks):
    m = VoxelMap(voxel_size=size)
    for part in np.array_split(xyz, chunks):
        m.integrate(part)
    ref = reference(xyz, size)
    assert len(m) == len(ref)
    assert int(m.counts.sum()) == xyz.shape[0]
    idx = keys_to_index(m.keys)
    for (i, j, k), c, n in zip(idx, m.centroids(), m.counts, strict=True):
        rc, rn = ref[(i, j, k)]
        assert n == rn
        np.testing.assert_allclose(c, rc, atol=1e-9)
    assert np.all(np.diff(m.keys) > 0)  # sorted, unique


@settings(max_examples=30, deadline=None)
@given(arrays(np.int64, st.tuples(st.integers(1, 30), st.just(3)), elements=st.integers(-(2**20), 2**20 - 1)))
def test_key_packing_round_trips(idx):
    keys = voxel_keys((idx + 0.5) * 0.1, 0.1)
    np.testing.assert_array_equal(keys_to_index(keys), idx)


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.5])
def test_pose_is_applied(yaw):
    rng = np.random.default_rng(0)
    pts = rng.uniform(-3, 3, (500, 3))
    T = pose(yaw, [5.0, -2.0, 0.6])
    a = VoxelMap(voxel_size=0.2)
    a.integrate(pts, T)
    b = VoxelMap(voxel_size=0.2)
    b.integrate(pts @ T[:3, :3].T + T[:3, 3])
    np.testing.assert_array_equal(a.keys, b.keys)
    np.testing.assert_allclose(a.centroids(), b.centroids(), atol=1e-9)


def test_repeated_sweeps_accumulate_counts_not_voxels():
    pts = np.random.default_rng(1).uniform(0, 2, (300, 3))
    m = VoxelMap(voxel_size=0.25)
    m.integrate(PointCloud(pts))
    n = len(m)
    m.integrate(PointCloud(pts))
    assert len(m) == n and int(m.counts.sum()) == 600 and m.n_sweeps == 2


def test_max_range_and_nonfinite_points_skipped():
    pts = np.array([[1.0, 0, 0], [5.0, 0, 0], [np.nan, 0, 0], [0, 2.9, 0]])
    m = VoxelMap(VoxelMapConfig(voxel_size=0.1, max_range=3.0))
    assert m.integrate(pts, pose(0.0, [10, 0, 0])) == 2
    np.testing.assert_allclose(np.sort(m.centroids()[:, 0]), [10.0, 11.0])


@pytest.mark.parametrize("fmt", ["binary_little_endian", "ascii"])
def test_ply_export_round_trip(tmp_path, fmt):
    pts = np.random.default_rng(2).uniform(-4, 4, (2000, 3))
    m = VoxelMap(VoxelMapConfig(voxel_size=0.5, min_count=2))
    m.integrate(pts)
    path = m.save_ply(tmp_path / "map.ply", format=fmt)
    back = read_cloud(path)
    keep = m.counts >= 2
    assert len(back) == int(keep.sum()) < len(m)
    np.testing.assert_allclose(back.xyz, m.centroids().astype(np.float32), atol=1e-5)
    np.testing.assert_array_equal(back.count, m.counts[keep])
    assert not list(tmp_path.glob(".*.tmp"))  # written through a temporary file


@pytest.mark.parametrize("kw", [{"voxel_size": 0.0}, {"voxel_size": math.nan}, {"min_count": 0}, {"max_range": -1}])
def test_bad_config(kw):
    with pytest.raises(ConfigError):
        VoxelMapConfig(**kw)


def test_bad_input():
    m = VoxelMap()
    with pytest.raises(MatchError, match=r"\(N, 3\)"):
        m.integrate(np.zeros((4, 2)))
    with pytest.raises(MatchError, match="4x4"):
        m.integrate(np.zeros((4, 3)), np.eye(3))
    with pytest.raises(MatchError, match="cannot be stored"):
        m.integrate(np.array([[1e6, 0.0, 0.0]]))
