"""Point-cloud filters (lidarnav.perception.filters): properties, hand-computed cases and Open3D on KITTI frames."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial import cKDTree

from lidarnav.errors import ConfigError
from lidarnav.perception import filters as F
from lidarnav.perception.base import STAGES, build_stage
from lidarnav.pointcloud import PointCloud

NAN = float("nan")
FILTER_NAMES = {
    "crop_box",
    "pass_through",
    "conditional",
    "statistical_outlier",
    "radius_outlier",
    "voxel_grid",
    "random_sample",
    "gaussian_smooth",
    "remove_nonfinite",
}
# the parameters without defaults, for the stages that have some
REQUIRED = {
    "crop_box": {"min_xyz": (0, 0, 0), "max_xyz": (1, 1, 1)},
    "pass_through": {"field": "z", "limits": (0, 1)},
    "conditional": {"condition": [{"field": "z", "op": "gt", "value": 0}]},
}
PROPS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def cloud_of(xyz, **fields) -> PointCloud:
    xyz = np.asarray(xyz, np.float32).reshape(-1, 3)
    fields.setdefault("id", np.arange(len(xyz), dtype=np.int64))
    return PointCloud(xyz, {k: np.asarray(v) for k, v in fields.items()})


def assert_subset(out: PointCloud, inp: PointCloud) -> None:
    """Every output point is an input point (same xyz and fields), in input order, and finite."""
    ids = out.fields["id"]
    assert np.all(np.diff(ids) > 0), "removal filters keep input order without repeats"
    np.testing.assert_array_equal(out.xyz, inp.xyz[ids])
    for k, v in inp.fields.items():
        np.testing.assert_array_equal(out.fields[k], v[ids])
    assert np.isfinite(out.xyz).all()


# clouds of up to 60 points in a 6 m cube (coarse coordinates give ties and duplicates), some rows NaN/inf,
# and an intensity field with some NaN values
coords = st.one_of(
    st.floats(-3, 3, width=32),
    st.sampled_from([0.0, 0.5, 1.0, -1.0]),
    st.sampled_from([NAN, float("inf")]),
)


@st.composite
def clouds(draw, min_size=0, max_size=60, nonfinite=True):
    n = draw(st.integers(min_size, max_size))
    el = coords if nonfinite else st.one_of(st.floats(-3, 3, width=32), st.sampled_from([0.0, 0.5, 1.0, -1.0]))
    xyz = draw(arrays(np.float32, (n, 3), elements=el))
    inten = draw(arrays(np.float32, (n,), elements=st.one_of(st.floats(0, 1, width=32), st.just(NAN))))
    return cloud_of(xyz, intensity=inten)


REMOVAL = {
    "crop_box": lambda: F.CropBox((-1, -1.5, -0.5), (1.0, 2, 0.5)),
    "crop_box_negative": lambda: F.CropBox((-1, -1.5, -0.5), (1.0, 2, 0.5), negative=True),
    "pass_through_z": lambda: F.PassThrough("z", (-0.5, 1.0)),
    "pass_through_intensity_negative": lambda: F.PassThrough("intensity", (0.2, 0.7), negative=True),
    "conditional": lambda: F.Conditional(
        {
            "and": [
                {"field": "z", "op": "GT", "value": -1.5},
                {"or": [{"field": "x", "op": "LE", "value": 0.0}, {"field": "intensity", "op": "GE", "value": 0.5}]},
            ]
        }
    ),
    "statistical_outlier": lambda: F.StatisticalOutlier(mean_k=3, std_ratio=1.0),
    "radius_outlier": lambda: F.RadiusOutlier(radius=0.8, min_neighbors=2),
    "remove_nonfinite": lambda: F.RemoveNonFinite(fields=["intensity"]),
    "random_sample_no_pad": lambda: F.RandomSample(n=20, seed=3, pad=False),
}
IDEMPOTENT = [
    "crop_box",
    "crop_box_negative",
    "pass_through_z",
    "pass_through_intensity_negative",
    "conditional",
    "remove_nonfinite",
]


def test_all_stages_registered():
    assert FILTER_NAMES <= set(STAGES)


@pytest.mark.parametrize("name", sorted(REMOVAL))
@PROPS
@given(c=clouds())
def test_removal_output_is_subset_of_input(name, c):
    stage = REMOVAL[name]()
    before = (c.xyz.copy(), {k: v.copy() for k, v in c.fields.items()})
    n_finite = int(np.isfinite(c.xyz).all(1).sum())
    if name == "statistical_outlier" and 0 < n_finite < stage.mean_k:
        with pytest.raises(ConfigError, match="mean_k = 3.*N = "):
            stage(c)
        return
    out = stage(c)
    assert_subset(out, c)
    np.testing.assert_array_equal(c.xyz, before[0])  # input untouched
    for k, v in before[1].items():
        np.testing.assert_array_equal(c.fields[k], v)


@pytest.mark.parametrize("name", IDEMPOTENT)
@PROPS
@given(c=clouds())
def test_idempotent(name, c):
    stage = REMOVAL[name]()
    once = stage(c)
    twice = stage(once)
    np.testing.assert_array_equal(once.fields["id"], twice.fields["id"])


@PROPS
@given(c=clouds(nonfinite=False, min_size=1), seed=st.integers(0, 2**31), leaf=st.sampled_from([0.3, 0.5, 1.0]))
def test_voxel_centroids_do_not_depend_on_point_order(c, seed, leaf):
    perm = np.random.default_rng(seed).permutation(len(c))
    for origin in ("min_bound", "zero"):
        stage = F.VoxelGrid(leaf, origin=origin)
        a, b = stage(c), stage(c[perm])
        assert len(a) == len(b)
        np.testing.assert_allclose(a.xyz, b.xyz, rtol=0, atol=1e-5)  # sorted by voxel index: same rows
        np.testing.assert_allclose(a.fields["intensity"], b.fields["intensity"], rtol=0, atol=1e-5, equal_nan=True)


@PROPS
@given(c=clouds(nonfinite=False, min_size=4), seed=st.integers(0, 2**31))
def test_outlier_inliers_do_not_depend_on_point_order(c, seed):
    perm = np.random.default_rng(seed).permutation(len(c))
    for stage in (F.StatisticalOutlier(mean_k=4, std_ratio=0.5), F.RadiusOutlier(radius=0.7, min_neighbors=2)):
        a = set(stage(c).fields["id"].tolist())
        b = set(stage(c[perm]).fields["id"].tolist())
        assert a == b


@pytest.mark.parametrize("name", sorted(FILTER_NAMES))
@PROPS
@given(c=clouds())
def test_outputs_are_finite_and_fields_carried(name, c):
    stage = {
        "crop_box": lambda: F.CropBox((-1, -1, -1), (1, 1, 1)),
        "pass_through": lambda: F.PassThrough("x", (-1, 2)),
        "conditional": lambda: F.Conditional([{"field": "y", "op": "lt", "value": 0.5}]),
        "statistical_outlier": lambda: F.StatisticalOutlier(mean_k=1, std_ratio=1.0),
        "radius_outlier": lambda: F.RadiusOutlier(0.5, 1),
        "voxel_grid": lambda: F.VoxelGrid(0.5),
        "random_sample": lambda: F.RandomSample(n=25, seed=1),
        "gaussian_smooth": lambda: F.GaussianSmooth(sigma=0.3),
        "remove_nonfinite": lambda: F.RemoveNonFinite(),
    }[name]()
    out = stage(c)
    assert np.isfinite(out.xyz).all()
    assert out.xyz.dtype == np.float32 and set(out.fields) == set(c.fields)
    for v in out.fields.values():
        assert len(v) == len(out)
    if len(c) == 0:
        assert len(out) == 0


@pytest.mark.parametrize("name", sorted(FILTER_NAMES))
def test_empty_in_empty_out(name):
    stage = build_stage(name, **REQUIRED.get(name, {}))
    out = stage(cloud_of(np.zeros((0, 3))))
    assert len(out) == 0


@pytest.mark.parametrize("name", sorted(FILTER_NAMES))
def test_params_round_trip_through_build_stage(name):
    stage = build_stage(name, **REQUIRED.get(name, {}))
    again = build_stage(name, **stage.params())
    assert again.params() == stage.params()


@pytest.mark.parametrize(
    ("name", "params", "match"),
    [
        ("crop_box", {"min_xyz": (0, 0, 2), "max_xyz": (1, 1, 1)}, "min_xyz.z"),
        ("crop_box", {"min_xyz": (0, 0), "max_xyz": (1, 1, 1)}, "min_xyz"),
        ("crop_box", {"min_xyz": (0, NAN, 0), "max_xyz": (1, 1, 1)}, r"min_xyz\[1\]"),
        ("pass_through", {"field": "z", "limits": (2, 1)}, "lo = 2.0 > hi = 1.0"),
        ("pass_through", {"field": "", "limits": (0, 1)}, "field"),
        ("conditional", {"condition": {"field": "z", "op": "NE", "value": 0}}, r"condition\['op'\]"),
        ("conditional", {"condition": {"and": []}}, "non-empty list"),
        ("conditional", {"condition": {"or": [{"field": "z", "op": "GT"}]}}, r"condition\['or'\]\[0\]"),
        ("conditional", {"condition": {"field": "z", "op": "GT", "value": "high"}}, "value"),
        ("statistical_outlier", {"mean_k": 0}, "mean_k"),
        ("statistical_outlier", {"mean_k": 2.5}, "mean_k"),
        ("statistical_outlier", {"std_ratio": 0}, "std_ratio"),
        ("radius_outlier", {"radius": -1}, "radius"),
        ("radius_outlier", {"min_neighbors": 0}, "min_neighbors"),
        ("voxel_grid", {"leaf": -0.1}, "leaf"),
        ("voxel_grid", {"leaf": (0.1, 0, 0.1)}, "leaf.y"),
        ("voxel_grid", {"leaf": 0.1, "origin": "centre"}, "origin"),
        ("random_sample", {"n": 0}, "n must be"),
        ("random_sample", {"seed": -1}, "seed"),
        ("gaussian_smooth", {"sigma": 0}, "sigma"),
        ("gaussian_smooth", {"sigma": 0.1, "radius": float("inf")}, "radius"),
        ("remove_nonfinite", {"fields": "intensity"}, "fields"),
        ("voxel_grid", {"leaf_size": 0.1}, "unexpected keyword"),
    ],
)
def test_parameter_errors(name, params, match):
    with pytest.raises(ConfigError, match=match):
        build_stage(name, **params)


def test_unknown_field_is_a_config_error_at_call_time():
    c = cloud_of([[0, 0, 0]], intensity=[0.5])
    with pytest.raises(ConfigError, match="'ring' not in cloud"):
        F.PassThrough("ring", (0, 1))(c)
    with pytest.raises(ConfigError, match="'ring' not in cloud"):
        F.Conditional({"field": "ring", "op": "EQ", "value": 1})(c)
    with pytest.raises(ConfigError, match="'ring' not in cloud"):
        F.RemoveNonFinite(fields=["ring"])(c)


# ---------------------------------------------------------------------------------------------------- hand cases


def test_crop_box_bounds_are_inclusive_and_negative_is_the_complement():
    xyz = [[0, 0, 0], [1, 1, 1], [1.0001, 0, 0], [-1, -1, -1], [NAN, 0, 0], [0.5, 2, 0]]
    c = cloud_of(xyz)
    stage = F.CropBox((-1, -1, -1), (1, 1, 1))
    assert stage(c).fields["id"].tolist() == [0, 1, 3]
    assert stage.last_info == {"nonfinite": 1, "kept": 3}
    assert F.CropBox((-1, -1, -1), (1, 1, 1), negative=True)(c).fields["id"].tolist() == [2, 5]
    half_open = F.CropBox((0, -math.inf, -math.inf), (math.inf, math.inf, 0.5))
    assert half_open(c).fields["id"].tolist() == [0, 2, 5]


def test_pass_through_on_axes_and_fields():
    c = cloud_of([[0, 0, -2], [0, 0, 0], [0, 0, 1], [0, 0, 3]], intensity=[0.1, NAN, 0.5, 0.9], ring=[0, 1, 2, 3])
    assert F.PassThrough("z", (0, 1))(c).fields["id"].tolist() == [1, 2]
    assert F.PassThrough("z", (0, 1), negative=True)(c).fields["id"].tolist() == [0, 3]
    assert F.PassThrough("intensity", (0.0, 0.5))(c).fields["id"].tolist() == [0, 2]
    assert F.PassThrough("intensity", (0.0, 0.5), negative=True)(c).fields["id"].tolist() == [3]  # NaN: neither
    assert F.PassThrough("ring", (1, 2))(c).fields["id"].tolist() == [1, 2]


def test_conditional_tree():
    xyz = [[-1, 0, -2], [-1, 0, 0], [5, 0, 0], [5, 0, 0], [5, 0, 0]]
    c = cloud_of(xyz, intensity=[0.9, 0.1, 0.1, 0.6, NAN])
    cond = {
        "and": [
            {"field": "z", "op": "GT", "value": -1.5},
            {"or": [{"field": "x", "op": "LT", "value": 0}, {"field": "intensity", "op": "GE", "value": 0.5}]},
        ]
    }
    stage = F.Conditional(cond)
    assert stage(c).fields["id"].tolist() == [1, 3]
    assert stage.params()["condition"] == cond
    eq = F.Conditional([{"field": "x", "op": "eq", "value": 5}, {"field": "intensity", "op": "le", "value": 0.1}])
    assert eq(c).fields["id"].tolist() == [2]
    assert eq.condition["and"][0]["op"] == "EQ"


def test_statistical_outlier_hand_computed():
    # points 0..3 on a line and one at 100; mean_k = 2 counts the point itself: d = [.5, .5, .5, .5, 48.5]
    c = cloud_of([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0], [100, 0, 0]])
    stage = F.StatisticalOutlier(mean_k=2, std_ratio=1.0)
    out = stage(c)
    mu = (4 * 0.5 + 48.5) / 5
    std = math.sqrt((4 * (0.5 - mu) ** 2 + (48.5 - mu) ** 2) / 4)
    assert out.fields["id"].tolist() == [0, 1, 2, 3]
    assert stage.last_info["mean"] == pytest.approx(mu) and stage.last_info["std"] == pytest.approx(std)
    assert stage.last_info["threshold"] == pytest.approx(mu + std) and stage.last_info["removed"] == 1
    np.testing.assert_allclose(stage.mean_distances(c.xyz.astype(np.float64)), [0.5, 0.5, 0.5, 0.5, 48.5])


def test_statistical_outlier_open3d_quirks_and_k_versus_n():
    # mean_k = 1: only the point itself, mean distance 0, so every point goes (Open3D nb_neighbors=1)
    c = cloud_of(np.random.default_rng(0).normal(size=(30, 3)))
    assert len(F.StatisticalOutlier(mean_k=1, std_ratio=3.0)(c)) == 0
    # three duplicates with mean_k = 3: their mean distance is 0 and they are removed
    dup = cloud_of(np.vstack([np.zeros((3, 3)), np.random.default_rng(1).normal(size=(30, 3))]))
    ids = F.StatisticalOutlier(mean_k=3, std_ratio=3.0)(dup).fields["id"]
    assert not set(ids.tolist()) & {0, 1, 2} and len(ids) > 20
    # mean_k == N is fine; mean_k > N names both
    assert len(F.StatisticalOutlier(mean_k=30, std_ratio=3.0)(c)) > 0
    with pytest.raises(ConfigError, match="mean_k = 31 is larger than the cloud's N = 30"):
        F.StatisticalOutlier(mean_k=31)(c)
    with pytest.raises(ConfigError, match="N = 29"):  # counted after the NaN point is dropped
        F.StatisticalOutlier(mean_k=30)(cloud_of(np.vstack([c.xyz[:29], [[NAN, 0, 0]]])))


def test_radius_outlier_counts_other_points_strictly_inside():
    c = cloud_of([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0], [10, 0, 0]])
    assert len(F.RadiusOutlier(radius=1.0, min_neighbors=1)(c)) == 0  # distance 1 is not < 1
    assert F.RadiusOutlier(radius=1.01, min_neighbors=1)(c).fields["id"].tolist() == [0, 1, 2, 3]
    stage = F.RadiusOutlier(radius=1.01, min_neighbors=2)
    assert stage(c).fields["id"].tolist() == [1, 2]
    assert stage.last_info == {"removed": 3, "nonfinite": 0}


def test_voxel_grid_hand_computed():
    xyz = [[0, 0, 0], [0.26, 0, 0], [0.74, 0, 0], [1.0, 0, 0]]
    c = cloud_of(xyz, intensity=np.float32([1.0, 0.0, NAN, 4.0]), ring=[7, 8, 9, 10])
    # Open3D grid: origin min - leaf/2 = -0.25: voxels {0}, {0.26, 0.74}, {1.0}
    out = F.VoxelGrid(0.5)(c)
    np.testing.assert_allclose(out.xyz[:, 0], [0.0, 0.5, 1.0], atol=1e-7)
    np.testing.assert_allclose(out.fields["intensity"], [1.0, 0.0, 4.0])  # NaN left out of the mean
    assert out.fields["ring"].tolist() == [7, 8, 10] and out.fields["id"].tolist() == [0, 1, 3]
    assert out.fields["intensity"].dtype == np.float32
    # grid anchored at 0: voxels {0, 0.26}, {0.74}, {1.0}
    out = F.VoxelGrid(0.5, origin="zero")(c)
    np.testing.assert_allclose(out.xyz[:, 0], [0.13, 0.74, 1.0], atol=1e-7)
    # anisotropic leaf; output sorted by voxel index, all-NaN voxel field stays NaN
    c2 = cloud_of([[0, 0, 0], [0, 0, 0.9], [0.9, 0, 0], [0, 0.2, 0]], intensity=[NAN, 1, 2, 3])
    out = F.VoxelGrid((2.0, 2.0, 0.5), origin="zero")(c2)
    np.testing.assert_allclose(out.xyz, [[0.3, 0.2 / 3, 0], [0, 0, 0.9]], atol=1e-7)
    np.testing.assert_allclose(out.fields["intensity"], [2.5, 1.0])
    out = F.VoxelGrid(5.0)(cloud_of([[0, 0, 0], [1, 0, 0]], intensity=[NAN, NAN]))
    assert len(out) == 1 and np.isnan(out.fields["intensity"][0])


def test_voxel_grid_huge_grid_falls_back_to_sorting():
    c = cloud_of([[-1e6, -1e6, -1e6], [1e6, 1e6, 1e6], [1e6, 1e6, 1e6 + 0.0625]])
    out = F.VoxelGrid(1e-5)(c)
    assert len(out) == 3 and out.fields["id"].tolist() == [0, 1, 2]
    with pytest.raises(ConfigError, match="too small"):
        F.VoxelGrid(1e-30)(c)


def test_random_sample_exact_n_and_padding():
    rng = np.random.default_rng(0)
    big = cloud_of(rng.normal(size=(5000, 3)))
    stage = F.RandomSample()  # paper 000: 1080 points
    out = stage(big)
    ids = out.fields["id"]
    assert len(out) == 1080 and len(np.unique(ids)) == 1080 and np.all(np.diff(ids) > 0)
    assert stage.last_info["padded"] == 0
    np.testing.assert_array_equal(stage(big).fields["id"], ids)  # deterministic by seed
    assert not np.array_equal(F.RandomSample(seed=1)(big).fields["id"], ids)
    small = cloud_of(np.vstack([rng.normal(size=(400, 3)), [[NAN, NAN, NAN]]]))
    out = stage(small)
    assert len(out) == 1080 and stage.last_info == {"padded": 680, "nonfinite": 1, "available": 400}
    np.testing.assert_array_equal(out.fields["id"], np.arange(1080) % 400)  # the cloud repeated in order
    assert len(F.RandomSample(n=1080, pad=False)(small)) == 400
    assert len(F.RandomSample(n=1080)(cloud_of(np.full((3, 3), NAN)))) == 0


def test_gaussian_smooth_hand_computed():
    sigma = 0.5
    c = cloud_of([[0, 0, 0], [1, 0, 0], [5, 0, 0]], intensity=[0.1, 0.2, 0.3])
    out = F.GaussianSmooth(sigma=sigma, radius=1.5)(c)
    w = math.exp(-1.0 / (2 * sigma**2))
    np.testing.assert_allclose(out.xyz[:, 0], [w / (1 + w), 1 / (1 + w), 5.0], rtol=1e-6)
    np.testing.assert_array_equal(out.fields["intensity"], c.fields["intensity"])
    assert F.GaussianSmooth(sigma=0.2).radius == pytest.approx(0.6)
    # radius excludes the neighbour: nothing moves
    np.testing.assert_array_equal(F.GaussianSmooth(sigma=sigma, radius=0.9)(c).xyz, c.xyz)


def test_remove_nonfinite_counts():
    c = cloud_of([[0, 0, 0], [NAN, 0, 0], [0, math.inf, 0], [1, 1, 1]], intensity=[NAN, 0, 0, 1.0])
    stage = F.RemoveNonFinite()
    assert stage(c).fields["id"].tolist() == [0, 3] and stage.last_info == {"removed": 2}
    stage = F.RemoveNonFinite(fields=["intensity", "id"])
    assert stage(c).fields["id"].tolist() == [3] and stage.last_info == {"removed": 3}


# ---------------------------------------------------------------------------------------------- kernels vs scipy


@pytest.mark.parametrize("n", [1, 7, 9, 100, 3000])
def test_tree_kernels_match_ckdtree(n):
    rng = np.random.default_rng(n)
    xyz = rng.normal(size=(n, 3)) * [3.0, 2.0, 0.3]
    xyz[: n // 10] = xyz[0]  # duplicates
    xyz = xyz.astype(np.float32).astype(np.float64)
    tree = cKDTree(xyz)
    k = min(n, 10)
    dist, _ = tree.query(xyz, k=k)
    np.testing.assert_allclose(
        F.StatisticalOutlier(mean_k=k).mean_distances(xyz), dist.reshape(n, k).mean(1), rtol=1e-12, atol=1e-12
    )
    counts = tree.query_ball_point(xyz, 0.7, return_length=True)
    np.testing.assert_array_equal(F.RadiusOutlier(0.7, 4).neighbor_counts(xyz), np.minimum(counts, 5))


# ------------------------------------------------------------------------------------- Open3D on KITTI frames


@pytest.fixture(scope="module")
def o3d():
    return pytest.importorskip("open3d")


@pytest.fixture(scope="module")
def kitti_frames(data_dir):
    folder = data_dir / "kitti_odometry_seq00_frames" / "velodyne"
    paths = [folder / f"00000{i}.bin" for i in (1, 2, 3)]
    missing = [p.name for p in paths if not p.is_file()]
    if missing:
        pytest.skip(f"KITTI frames {missing} not found in {folder}")
    frames = []
    for p in paths:
        rec = np.fromfile(p, dtype="<f4").reshape(-1, 4)
        frames.append(PointCloud(rec[:, :3], {"intensity": rec[:, 3].copy()}))
    return frames


def _o3d_cloud(o3d, cloud):
    pc = o3d.geometry.PointCloud()
    pc.points = o3d.utility.Vector3dVector(cloud.xyz.astype(np.float64))
    return pc


@pytest.mark.parametrize("leaf", [0.2, 0.5])
def test_voxel_grid_matches_open3d(o3d, kitti_frames, leaf):
    for cloud in kitti_frames:
        ours = F.VoxelGrid(leaf)(cloud)
        ref = np.asarray(_o3d_cloud(o3d, cloud).voxel_down_sample(leaf).points)
        assert len(ours) == len(ref)
        dist, idx = cKDTree(ref).query(ours.xyz.astype(np.float64))
        assert len(np.unique(idx)) == len(ref), "one-to-one voxel correspondence"
        assert dist.max() < 1e-5


def _agreement(n, ours_ids, ref_ids):
    a = np.zeros(n, bool)
    b = np.zeros(n, bool)
    a[ours_ids] = True
    b[np.asarray(ref_ids)] = True
    return float(np.mean(a == b))


def test_statistical_outlier_matches_open3d(o3d, kitti_frames):
    for cloud in kitti_frames:
        c = PointCloud(cloud.xyz, {"id": np.arange(len(cloud))})
        ours = F.StatisticalOutlier(mean_k=20, std_ratio=2.0)(c).fields["id"]
        _, ref = _o3d_cloud(o3d, cloud).remove_statistical_outlier(nb_neighbors=20, std_ratio=2.0)
        assert _agreement(len(c), ours, ref) >= 0.999


def test_statistical_outlier_matches_open3d_exactly_with_duplicates(o3d):
    # zero mean distances (duplicates) are removed but still count in N: Open3D's statistics, reproduced
    rng = np.random.default_rng(7)
    for _ in range(20):
        n = int(rng.integers(30, 200))
        xyz = rng.normal(size=(n, 3)).astype(np.float32)
        xyz[: int(rng.integers(3, n // 3))] = xyz[0]
        k, ratio = int(rng.integers(2, 8)), float(rng.uniform(0.2, 2.0))
        ours = F.StatisticalOutlier(mean_k=k, std_ratio=ratio)(cloud_of(xyz)).fields["id"]
        _, ref = _o3d_cloud(o3d, PointCloud(xyz)).remove_statistical_outlier(nb_neighbors=k, std_ratio=ratio)
        np.testing.assert_array_equal(ours, np.sort(np.asarray(ref)))


def test_radius_outlier_matches_open3d(o3d, kitti_frames):
    for cloud in kitti_frames:
        c = PointCloud(cloud.xyz, {"id": np.arange(len(cloud))})
        ours = F.RadiusOutlier(radius=0.5, min_neighbors=5)(c).fields["id"]
        _, ref = _o3d_cloud(o3d, cloud).remove_radius_outlier(nb_points=5, radius=0.5)
        assert _agreement(len(c), ours, ref) >= 0.999


# ------------------------------------------------------------------------- spherical-grid k-NN (LiDAR sweeps)


def _rings(n_rings=16, n_az=900, seed=0, noise=0.01) -> np.ndarray:
    """A synthetic multi-ring sweep: a room-sized box seen from near its middle, plus a few stray points."""
    rng = np.random.default_rng(seed)
    el = np.radians(np.linspace(-15.0, 15.0, n_rings))[:, None]
    az = np.linspace(-np.pi, np.pi, n_az, endpoint=False)[None, :] + rng.uniform(0, 1e-3, (n_rings, n_az))
    d = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el) * np.ones_like(az)], -1).reshape(-1, 3)
    # distance along each ray to a 12 x 8 x 4 m box around (0.5, -0.3, 0.6)
    lo, hi, o = np.array([-5.5, -4.3, -1.4]), np.array([6.5, 3.7, 2.6]), np.zeros(3)
    with np.errstate(divide="ignore"):
        t = np.where(d > 0, (hi - o) / d, (lo - o) / d).min(1)
    xyz = d * (t + rng.normal(0, noise, t.size))[:, None]
    stray = rng.uniform(-6, 6, (20, 3))
    return np.vstack([xyz, stray]).astype(np.float32).astype(np.float64)


def _grid_clouds():
    rng = np.random.default_rng(5)
    sweep = _rings()
    dup = _rings(4, 600, seed=1)
    dup[:50] = dup[0]  # 50 duplicates: zero distances and ties
    dup[50:60] = 0.0  # points at the origin
    dup[60:70] = [0.0, 0.0, 1.5]  # and on the z axis, where azimuth means nothing
    return {
        "sweep": sweep,
        "sweep_duplicates_origin_axis": dup,
        "ball": rng.normal(size=(3000, 3)) * [4.0, 4.0, 1.0],
        "far_from_origin": rng.normal(size=(2500, 3)) * 0.5 + [40.0, -30.0, 2.0],  # a cloud not around its sensor
        "coarse": np.round(rng.uniform(-3, 3, (2000, 3)), 1),  # many exact ties
        "tiny": rng.normal(size=(12, 3)),
    }


@pytest.mark.parametrize("name", sorted(_grid_clouds()))
@pytest.mark.parametrize("k", [1, 2, 10, 20, 50])  # 10, 20, 50: the kernels specialised for that k
def test_grid_knn_equals_tree_bit_for_bit(name, k):
    xyz = _grid_clouds()[name]
    k = min(k, len(xyz))
    tree = F._knn_means(xyz, k, "tree")
    np.testing.assert_array_equal(F._knn_means(xyz, k, "grid"), tree)
    np.testing.assert_array_equal(F._knn_means(xyz, k), tree)
    dist, _ = cKDTree(xyz).query(xyz, k=k)
    np.testing.assert_allclose(tree, dist.reshape(len(xyz), k).mean(1), rtol=1e-12, atol=1e-12)


def test_thread_pool_is_kept_and_renewed_after_fork(monkeypatch):
    a = F._pool(2)
    assert F._pool(2) is a
    pid = F.os.getpid()
    monkeypatch.setattr(F.os, "getpid", lambda: pid + 1)  # as in a forked child
    b = F._pool(2)
    assert b is not a and list(b.map(lambda x: x * 2, [1, 2])) == [2, 4]


@pytest.mark.parametrize("budget", [0, 30])
def test_grid_knn_fallback_to_tree_for_flagged_queries(monkeypatch, budget):
    # a tiny budget flags most queries; they are answered by the k-d tree, with the same values
    xyz = _grid_clouds()["sweep"]
    want = F._knn_means(xyz, 20, "tree")
    calls = []
    tree = F._tree_knn_means
    monkeypatch.setattr(F, "_SPH_BUDGET", budget)
    monkeypatch.setattr(F, "_tree_knn_means", lambda *a: calls.append(len(a[2])) or tree(*a))
    np.testing.assert_array_equal(F._knn_means(xyz, 20, "grid"), want)
    assert calls and 0 < calls[0] <= len(xyz)


def test_auto_uses_the_grid_for_sweeps_and_the_tree_elsewhere(monkeypatch):
    used = []
    sph = F._sph_knn_means
    monkeypatch.setattr(F, "_sph_knn_means", lambda *a, **kw: used.append(r := sph(*a, **kw)) or r)
    clouds = _grid_clouds()
    F._knn_means(clouds["sweep"], 20)
    assert used[-1] is not None, "a sweep goes through the grid"
    F._knn_means(clouds["far_from_origin"], 20)
    assert used[-1] is None, "a cloud away from the origin is left to the k-d tree after the sample"
    n = len(used)
    F._knn_means(clouds["tiny"], 3)
    assert len(used) == n, "small clouds go straight to the tree"


@PROPS
@given(
    xyz=arrays(np.float64, st.tuples(st.integers(2, 120), st.just(3)), elements=st.sampled_from([-2, -0.5, 0, 1, 3])),
    jitter=arrays(np.float64, (120, 3), elements=st.floats(-0.3, 0.3)),
    k=st.integers(1, 12),
)
def test_grid_knn_equals_tree_on_arbitrary_small_clouds(xyz, jitter, k):
    xyz = (xyz + jitter[: len(xyz)] * (jitter[: len(xyz)] > 0.1)).astype(np.float32).astype(np.float64)
    k = min(k, len(xyz))
    np.testing.assert_array_equal(F._knn_means(xyz, k, "grid"), F._knn_means(xyz, k, "tree"))


def test_statistical_outlier_on_a_sweep_does_not_depend_on_point_order():
    xyz = _grid_clouds()["sweep_duplicates_origin_axis"]
    c = cloud_of(xyz)
    perm = np.random.default_rng(3).permutation(len(c))
    stage = F.StatisticalOutlier(mean_k=20, std_ratio=1.0)
    a = stage(c).fields["id"]
    b = np.sort(stage(c[perm]).fields["id"])
    np.testing.assert_array_equal(a, b)
    assert 0 < stage.last_info["removed"] < len(c)


def test_subset_keeps_views_and_matches_indexing():
    c = cloud_of(np.arange(30.0).reshape(10, 3), intensity=np.arange(10.0), ring=np.arange(10) % 3)
    assert F._subset(c, np.ones(10, bool)) is c  # nothing removed: no copy
    for keep in (np.arange(10) % 3 == 0, np.zeros(10, bool), np.array([0, 0, 4, 9])):
        got, want = F._subset(c, keep), c[keep]
        np.testing.assert_array_equal(got.xyz, want.xyz)
        assert got.fields.keys() == want.fields.keys()
        for name in want.fields:
            np.testing.assert_array_equal(got.fields[name], want.fields[name])
            assert got.fields[name].dtype == want.fields[name].dtype
