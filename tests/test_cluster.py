"""K-means (paper 001, §3.3) and Euclidean clustering."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from lidarnav.errors import ConfigError
from lidarnav.perception.base import build_stage
from lidarnav.perception.cluster import cluster_boxes, euclidean_clusters, kmeans
from lidarnav.pointcloud import PointCloud

CENTERS = np.array([[0.0, 0.0, 0.0], [5.0, 0.0, 1.0], [0.0, 6.0, -1.0], [6.0, 6.0, 2.0]])


def _blobs(n=400, std=0.3, seed=0):
    rng = np.random.default_rng(seed)
    lab = np.repeat(np.arange(len(CENTERS)), n)
    return CENTERS[lab] + rng.normal(0, std, (lab.size, 3)), lab


def _same_partition(a: np.ndarray, b: np.ndarray) -> bool:
    """Labels equal up to renaming."""
    if a.shape != b.shape:
        return False
    pairs = np.unique(np.column_stack([a, b]), axis=0)
    return len(np.unique(pairs[:, 0])) == len(pairs) == len(np.unique(pairs[:, 1]))


def test_kmeans_recovers_blobs():
    pts, lab = _blobs()
    res = kmeans(pts, 4, seed=1)
    assert res.labels.dtype == np.int32 and res.centers.shape == (4, 3)
    assert _same_partition(res.labels, lab)
    for c in CENTERS:
        assert np.min(np.linalg.norm(res.centers - c, axis=1)) < 0.1
    # inertia is the sum of squared distances to the assigned centres
    d2 = np.sum((pts - res.centers[res.labels]) ** 2, axis=1).sum()
    assert res.inertia == pytest.approx(d2, rel=1e-9)


def test_kmeans_handles_small_and_degenerate_inputs():
    pts = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]])
    res = kmeans(pts, 5)
    assert res.centers.shape == (3, 3) and res.inertia == pytest.approx(0.0)
    assert len(np.unique(res.labels)) == 3
    same = kmeans(np.zeros((10, 3)), 3)  # all points identical: every run has empty clusters
    assert np.all(same.labels >= 0) and same.inertia == 0.0
    nan = pts.copy()
    nan[1] = np.nan
    res = kmeans(nan, 2)
    assert res.labels[1] == -1 and set(res.labels[[0, 2]]) == {0, 1}
    empty = kmeans(np.zeros((0, 3)), 3)
    assert empty.labels.shape == (0,) and empty.centers.shape == (0, 3)
    for bad in ({"k": 0}, {"k": 2, "n_init": 0}, {"k": 2, "seed": -1}, {"k": 2, "max_iter": 0}):
        with pytest.raises(ConfigError):
            kmeans(pts, **bad)


@settings(max_examples=40, deadline=None)
@given(
    pts=arrays(np.float64, st.tuples(st.integers(1, 60), st.integers(1, 4)), elements=st.floats(-100, 100)),
    k=st.integers(1, 6),
    seed=st.integers(0, 2**31),
)
def test_kmeans_reproducible_by_seed(pts, k, seed):
    a = kmeans(pts, k, seed=seed, n_init=2)
    b = kmeans(pts.copy(), k, seed=seed, n_init=2)
    np.testing.assert_array_equal(a.labels, b.labels)
    np.testing.assert_array_equal(a.centers, b.centers)
    assert a.labels.min() >= 0 and a.labels.max() < a.centers.shape[0] <= k
    # Lloyd's fixed point: each point is at (one of) its nearest centre(s)
    d = np.linalg.norm(pts[:, None] - a.centers[None], axis=2)
    assert np.all(d[np.arange(len(pts)), a.labels] <= d.min(axis=1) + 1e-9)


def test_kmeans_stage_field_and_xy():
    pts, lab = _blobs(100)
    cloud = PointCloud(pts)
    out = build_stage("kmeans", k=4, seed=0)(cloud)
    assert _same_partition(out.cluster, lab) and "cluster" not in cloud.fields
    st_xy = build_stage("kmeans", k=4, use="xy")
    out = st_xy(cloud)
    assert _same_partition(out.cluster, lab) and st_xy.centers.shape == (4, 2)
    assert st_xy.last_info["clusters"] == 4
    empty = build_stage("kmeans", k=3)(cloud[:0])
    assert len(empty) == 0 and empty.cluster.shape == (0,)
    with pytest.raises(ConfigError):
        build_stage("kmeans", use="xz")


# ---------------------------------------------------------------------------------------------------------
# Euclidean clusters
# ---------------------------------------------------------------------------------------------------------
def test_euclidean_clusters_separate_blobs_and_size_limits():
    pts, lab = _blobs(200, std=0.2)
    extra = np.array([[20.0, 20.0, 0.0], [20.3, 20.0, 0.0], [-20.0, 5.0, 0.0]])  # a pair and a singleton
    p = np.vstack([pts, extra])
    out = euclidean_clusters(p, 0.5, min_size=1)
    assert _same_partition(out[:-3], lab)
    assert out[-3] == out[-2] != out[-1]
    assert out.max() + 1 == 6
    # clusters are numbered by size: the four blobs first
    assert set(out[:-3]) == {0, 1, 2, 3} and out[-3] == 4 and out[-1] == 5
    sized = euclidean_clusters(p, 0.5, min_size=2, max_size=500)
    assert np.all(sized[-1:] == -1) and sized[-3] == sized[-2] == 4 and np.all(sized[:-3] >= 0)
    small = euclidean_clusters(p, 0.5, min_size=1, max_size=100)
    assert np.all(small[:-3] == -1) and small[-3] == small[-2] == 0 and small[-1] == 1


def test_chains_link_through_neighbours():
    x = np.arange(50) * 0.9
    chain = np.column_stack([x, np.zeros(50), np.zeros(50)])
    assert np.all(euclidean_clusters(chain, 1.0) == 0)
    assert len(np.unique(euclidean_clusters(chain, 0.8))) == 50
    assert np.all(euclidean_clusters(chain, 0.9 + 1e-9) == 0)  # the tolerance is inclusive


@settings(max_examples=60, deadline=None)
@given(
    pts=arrays(np.float64, st.tuples(st.integers(0, 80), st.integers(2, 3)), elements=st.floats(-5, 5)),
    tol=st.floats(0.05, 3.0),
    perm_seed=st.integers(0, 2**31),
    min_size=st.integers(1, 4),
)
def test_labels_invariant_to_point_order_and_method(pts, tol, perm_seed, min_size):
    lab = euclidean_clusters(pts, tol, min_size=min_size)
    np.testing.assert_array_equal(lab, euclidean_clusters(pts, tol, min_size=min_size, method="kdtree"))
    perm = np.random.default_rng(perm_seed).permutation(len(pts))
    lab_p = euclidean_clusters(pts[perm], tol, min_size=min_size)
    np.testing.assert_array_equal(lab_p, lab[perm])
    # definition: two points closer than tol are in the same cluster (or both unclustered)
    if len(pts):
        d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
        i, j = np.nonzero(d <= tol)
        assert np.all(lab[i] == lab[j])


def test_euclidean_stage_and_boxes():
    pts, lab = _blobs(150, std=0.2)
    xyz = np.vstack([pts, [[30.0, 30.0, 30.0], [np.nan, 0.0, 0.0]]])
    cloud = PointCloud(xyz, {"intensity": np.arange(len(xyz), dtype=np.float32)})
    stage = build_stage("euclidean_cluster", tolerance=0.5, min_size=5)
    out = stage(cloud)
    assert out.cluster.dtype == np.int32 and out.cluster[-1] == -1 and out.cluster[-2] == -1
    assert stage.last_info == {"clusters": 4, "unclustered": 2}
    kept = build_stage("euclidean_cluster", tolerance=0.5, min_size=5, keep="clustered")(cloud)
    assert len(kept) == len(pts) and np.all(kept.cluster >= 0)
    boxes = cluster_boxes(out)
    assert boxes.shape == (4, 6)
    for b in boxes:
        c = 0.5 * (b[:3] + b[3:])
        assert np.min(np.linalg.norm(CENTERS - c, axis=1)) < 0.3
    empty = stage(cloud[:0])
    assert len(empty) == 0 and empty.cluster.shape == (0,)
    for bad in ({"tolerance": 0}, {"min_size": 0}, {"min_size": 5, "max_size": 2}, {"method": "dbscan"}):
        with pytest.raises(ConfigError):
            build_stage("euclidean_cluster", **bad)
