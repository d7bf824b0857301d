"""Ground segmentation: linefit (paper 004, §3.2) and RANSAC on KITTI frames and a simulated VLP-16 sweep."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy import ndimage

from lidarnav.errors import ConfigError
from lidarnav.perception.base import STAGES, build_stage
from lidarnav.perception.ground import GroundLineFit, GroundRansac
from lidarnav.pointcloud import PointCloud
from lidarnav.robot import RobotState
from lidarnav.sensors import Lidar3D, packed_for
from lidarnav.world.generators import generate

KITTI_HEIGHT = 1.73
N_FRAMES = 10


# ---------------------------------------------------------------------------------------------------------
# KITTI reference ground: local planes fitted to low points, independent of both segmenters
# ---------------------------------------------------------------------------------------------------------
def reference_heights(xyz: np.ndarray, sensor_height: float = KITTI_HEIGHT, cell: float = 2.0, extent: float = 80.0):
    """Height of each point above a reference ground (NaN where there is none).

    The xy plane is cut into ``cell`` squares; each keeps its 5th-percentile-z point (a "low point"). A global
    plane is fitted to the low points by least squares trimmed at 1.0, 0.5 and 0.3 m; low points within 0.4 m
    of it seed, per cell, a plane fitted to the low points of the 5 x 5 cells around it, which is refitted
    three times keeping the low points between 0.5 m below and 0.25 m above it. Where a whole neighbourhood has
    no ground (behind a parked car) the global trimming keeps obstacle bases from pulling the ground up.
    """
    x, y, z = (xyz[:, k].astype(np.float64) for k in range(3))
    n = int(2 * extent / cell)
    ix = np.floor((x + extent) / cell).astype(np.int64)
    iy = np.floor((y + extent) / cell).astype(np.int64)
    inside = (ix >= 0) & (ix < n) & (iy >= 0) & (iy < n)
    cid = np.where(inside, ix * n + iy, -1)
    order = np.lexsort((z, cid))
    order = order[cid[order] >= 0]
    cs = cid[order]
    starts = np.flatnonzero(np.r_[True, cs[1:] != cs[:-1]])
    counts = np.diff(np.r_[starts, cs.size])
    pick = order[starts + np.floor(0.05 * (counts - 1)).astype(np.int64)]
    cells = cs[starts]
    X, Y, Z = (np.zeros((n, n)) for _ in range(3))
    has = np.zeros((n, n), bool)
    X.flat[cells], Y.flat[cells], Z.flat[cells] = x[pick], y[pick], z[pick]
    has.flat[cells] = counts >= 3
    coef = np.array([-sensor_height, 0.0, 0.0])
    for tol in (1.0, 0.5, 0.3):
        sel = has & (np.abs(Z - (coef[0] + coef[1] * X + coef[2] * Y)) < tol)
        coef = np.linalg.lstsq(np.column_stack([np.ones(sel.sum()), X[sel], Y[sel]]), Z[sel], rcond=None)[0]
    C, A, B = (np.full((n, n), v) for v in coef)
    w = (has & (np.abs(Z - (C + A * X + B * Y)) < 0.4)).astype(float)
    known = np.zeros((n, n), bool)
    for it in range(3):
        if it:
            res = Z - (C + A * X + B * Y)
            w = w * (has & (res < 0.25) & (res > -0.5))
        box = [ndimage.uniform_filter(v, 5, mode="constant") * 25 for v in (w, w * X, w * Y, w * Z)]
        box += [ndimage.uniform_filter(v, 5, mode="constant") * 25 for v in (w * X * X, w * X * Y, w * Y * Y)]
        box += [ndimage.uniform_filter(v, 5, mode="constant") * 25 for v in (w * X * Z, w * Y * Z)]
        sw, sx, sy, sz, sxx, sxy, syy, sxz, syz = box
        M = np.stack([np.stack([sw, sx, sy], -1), np.stack([sx, sxx, sxy], -1), np.stack([sy, sxy, syy], -1)], -2)
        rhs = np.stack([sz, sxz, syz], -1)
        known = sw >= 4
        M[~known] = np.eye(3)
        rhs[~known] = 0.0
        sol = np.linalg.solve(M + 1e-6 * np.eye(3), rhs[..., None])[..., 0]
        C, A, B = (np.where(known, sol[..., q], v) for q, v in enumerate((C, A, B)))
    h = np.full(x.shape, np.nan)
    sel = inside.copy()
    sel[inside] = known[ix[inside], iy[inside]]
    i, j = ix[sel], iy[sel]
    h[sel] = z[sel] - (C[i, j] + A[i, j] * x[sel] + B[i, j] * y[sel])
    return h


def _kitti_path(data_dir, i):
    p = data_dir / "kitti_odometry_seq00_frames" / "velodyne" / f"{i:06d}.bin"
    if not p.exists():
        pytest.skip(f"KITTI frame missing: {p}")
    return p


@pytest.fixture(scope="module")
def kitti(data_dir):
    frames = []
    for i in range(1, N_FRAMES + 1):
        a = np.fromfile(_kitti_path(data_dir, i), dtype=np.float32).reshape(-1, 4)
        cloud = PointCloud(a[:, :3], {"intensity": a[:, 3]})
        frames.append((i, cloud, reference_heights(a[:, :3])))
    return frames


def _fractions(ground: np.ndarray, h: np.ndarray) -> tuple[float, float]:
    near = np.abs(h) <= 0.2  # NaN compares False
    high = h > 0.5
    return float(ground[near].mean()), float((~ground[high]).mean())


def test_linefit_kitti_ground_and_obstacle_fractions(kitti):
    stage = GroundLineFit(sensor_height=KITTI_HEIGHT)
    rows = []
    for i, cloud, h in kitti:
        g = stage(cloud).ground
        assert g.dtype == np.bool_ and g.shape == (len(cloud),)
        rows.append((i, *_fractions(g, h)))
    print("\nlinefit KITTI frame: ground-within-0.2m classified ground, above-0.5m classified obstacle")
    for i, fg, fo in rows:
        print(f"  {i:06d}: {fg:.4f} {fo:.4f}")
    for i, fg, fo in rows:
        assert fg >= 0.95, (i, fg)
        assert fo >= 0.95, (i, fo)


def test_ransac_kitti_fractions(kitti):
    """One plane cannot follow a real road everywhere; it still separates the tall structure."""
    stage = GroundRansac(sensor_height=KITTI_HEIGHT, distance_threshold=0.2, seed=0)
    for i, cloud, h in kitti:
        fg, fo = _fractions(stage(cloud).ground, h)
        print(f"ransac {i:06d}: {fg:.4f} {fo:.4f}")
        assert fg >= 0.93 and fo >= 0.99, (i, fg, fo)
        nz = stage.plane[2]
        assert nz > math.cos(math.radians(5))


# the segmentation time on a KITTI frame (budget 30 ms thread CPU) is measured by benchmarks/bench_budgets.py


# ---------------------------------------------------------------------------------------------------------
# simulated VLP-16 in a warehouse
# ---------------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def warehouse_sweep():
    scene = generate("warehouse", 0)
    x, y = scene.start.center
    scan = Lidar3D().read(packed_for(scene), 0, RobotState(x, y, 0.3))
    cloud = scan.cloud
    col = np.rint((cloud.azimuth.astype(np.float64) + math.pi) / (2 * math.pi / 1800)).astype(np.int64) % 1800
    truth = scan.ground[cloud.ring.astype(np.int64), col]
    return cloud, truth


# Noise-free returns; pallets 12-15 cm high count as obstacles in the truth, hence the 5 cm thresholds.
SIM_LINEFIT = dict(
    sensor_height=0.6, max_dist_to_line=0.05, max_start_height=0.05, max_fit_error=0.02, max_long_height=0.05
)


def test_linefit_simulated_warehouse(warehouse_sweep):
    cloud, truth = warehouse_sweep
    assert truth.sum() > 3000 and (~truth).sum() > 10000
    g = GroundLineFit(**SIM_LINEFIT)(cloud).ground
    fg, fo = float(g[truth].mean()), float((~g[~truth]).mean())
    print(f"\nwarehouse linefit: ground {fg:.4f}, obstacle {fo:.4f}")
    assert fg >= 0.95 and fo >= 0.95


def test_ransac_simulated_warehouse(warehouse_sweep):
    cloud, truth = warehouse_sweep
    stage = GroundRansac(distance_threshold=0.05, sensor_height=0.6, seed=3)
    g = stage(cloud).ground
    fg, fo = float(g[truth].mean()), float((~g[~truth]).mean())
    print(f"\nwarehouse ransac: ground {fg:.4f}, obstacle {fo:.4f}, plane {stage.plane}")
    assert fg >= 0.95 and fo >= 0.95
    np.testing.assert_allclose(stage.plane, [0, 0, 1, 0.6], atol=0.01)  # refit on inliers incl. pallet sides


def test_ransac_ignores_the_ceiling_with_a_height_prior(warehouse_sweep):
    cloud, truth = warehouse_sweep
    # without constraints the ceiling (5 m) can win; with the height prior only the floor is a candidate
    stage = GroundRansac(distance_threshold=0.05, sensor_height=0.6, height_tolerance=0.3)
    g = stage(cloud).ground
    assert not np.any(g & (cloud.xyz[:, 2] > 1.0))
    assert g[truth].mean() > 0.99


def test_ransac_is_seeded(warehouse_sweep):
    cloud, _ = warehouse_sweep
    a = GroundRansac(seed=7, max_iterations=20)(cloud)
    b = GroundRansac(seed=7, max_iterations=20)(cloud)
    np.testing.assert_array_equal(a.ground, b.ground)


# ---------------------------------------------------------------------------------------------------------
# synthetic scenes
# ---------------------------------------------------------------------------------------------------------
def _synthetic(slope=0.04, h=1.0, seed=0):
    """A sloping ground (z rises ``slope`` per metre along x) seen from ``h`` above, with boxes standing on it."""
    rng = np.random.default_rng(seed)
    r = np.sqrt(rng.uniform(1.0, 30.0**2, 40000))
    a = rng.uniform(-math.pi, math.pi, r.size)
    gx, gy = r * np.cos(a), r * np.sin(a)
    gz = -h + slope * gx + rng.normal(0, 0.01, r.size)
    boxes = []
    for cx, cy in ((6.0, 2.0), (-8.0, -5.0), (3.0, -12.0), (15.0, 9.0)):
        m = 2500
        bx = cx + rng.uniform(-0.8, 0.8, m)
        by = cy + rng.uniform(-0.8, 0.8, m)
        bz = -h + slope * bx + rng.uniform(0.0, 1.5, m)
        boxes.append(np.column_stack([bx, by, bz]))
    b = np.vstack(boxes)
    xyz = np.vstack([np.column_stack([gx, gy, gz]), b]).astype(np.float32)
    above = np.r_[np.zeros(r.size), b[:, 2] - (-h + slope * b[:, 0])]
    return PointCloud(xyz), above


@pytest.mark.parametrize("slope", [0.0, 0.05, -0.08])
def test_linefit_follows_a_sloping_ground(slope):
    cloud, above = _synthetic(slope)
    g = GroundLineFit(sensor_height=1.0, r_max=40.0)(cloud).ground
    assert g[above == 0].mean() > 0.98
    assert (~g[above > 0.3]).mean() > 0.98


def test_ransac_finds_the_tilted_plane():
    cloud, above = _synthetic(0.05)
    stage = GroundRansac(distance_threshold=0.05, seed=1)
    g = stage(cloud).ground
    n = stage.plane[:3]
    np.testing.assert_allclose(n / n[2], [-0.05, 0.0, 1.0], atol=3e-3)
    assert g[above == 0].mean() > 0.99 and (~g[above > 0.2]).mean() > 0.99


def test_tilt_constraint_rejects_walls():
    rng = np.random.default_rng(2)
    wall = np.column_stack([np.full(6000, 3.0), rng.uniform(-5, 5, 6000), rng.uniform(-1, 3, 6000)])
    floor = np.column_stack([rng.uniform(-5, 3, 2000), rng.uniform(-5, 5, 2000), np.full(2000, -1.0)])
    cloud = PointCloud(np.vstack([wall, floor]))
    stage = GroundRansac(distance_threshold=0.05, max_tilt_deg=10.0)
    g = stage(cloud).ground
    assert g[6000:].all() and not g[:6000][wall[:, 2] > -0.9].any()
    free = GroundRansac(distance_threshold=0.05, max_tilt_deg=None)(cloud).ground
    assert free[:6000].mean() > 0.9  # the wall has more points: an unconstrained RANSAC takes it


# ---------------------------------------------------------------------------------------------------------
# stage contract
# ---------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["ground_linefit", "ground_ransac"])
def test_stage_contract(name, warehouse_sweep):
    cloud, _ = warehouse_sweep
    assert name in STAGES
    xyz0 = cloud.xyz.copy()
    fields0 = set(cloud.fields)
    out = build_stage(name, sensor_height=0.6)(cloud)
    np.testing.assert_array_equal(cloud.xyz, xyz0)
    assert set(cloud.fields) == fields0 and "ground" in out.fields
    assert len(out) == len(cloud)
    g = out.ground
    n_g = int(g.sum())
    assert len(build_stage(name, sensor_height=0.6, keep="ground")(cloud)) == n_g
    obstacle = build_stage(name, sensor_height=0.6, keep="obstacle")(cloud)
    assert len(obstacle) == len(cloud) - n_g and not obstacle.ground.any()
    empty = build_stage(name)(cloud[np.zeros(len(cloud), bool)])
    assert len(empty) == 0 and empty.ground.shape == (0,)
    stage = build_stage(name)
    stage(cloud)
    assert stage.last_info["ground"] + stage.last_info["obstacle"] == len(cloud)
    assert all(not k.startswith("_") for k in stage.params())


@pytest.mark.parametrize(
    "name,bad",
    [
        ("ground_linefit", {"n_sectors": 0}),
        ("ground_linefit", {"n_bins": 2.5}),
        ("ground_linefit", {"r_min": 5.0, "r_max": 2.0}),
        ("ground_linefit", {"max_slope": -0.1}),
        ("ground_linefit", {"max_dist_to_line": float("nan")}),
        ("ground_linefit", {"keep": "both"}),
        ("ground_linefit", {"sensor_height": float("inf")}),
        ("ground_linefit", {"neighbour_sectors": 400}),
        ("ground_ransac", {"distance_threshold": 0}),
        ("ground_ransac", {"max_iterations": 0}),
        ("ground_ransac", {"max_tilt_deg": 120}),
        ("ground_ransac", {"seed": -1}),
        ("ground_ransac", {"unknown": 1}),
    ],
)
def test_bad_parameters(name, bad):
    with pytest.raises(ConfigError):
        build_stage(name, **bad)


def test_nan_points_are_obstacles(warehouse_sweep):
    cloud, _ = warehouse_sweep
    xyz = cloud.xyz.copy()
    xyz[::50] = np.nan
    c = PointCloud(xyz)
    for stage in (GroundLineFit(sensor_height=0.6), GroundRansac(sensor_height=0.6)):
        g = stage(c).ground
        assert not g[::50].any()
        assert g.sum() > 3000


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    xyz=arrays(
        np.float32,
        st.tuples(st.integers(0, 60), st.just(3)),
        elements=st.floats(-20, 20, width=32) | st.just(float("nan")),
    ),
    keep=st.sampled_from(["all", "ground", "obstacle"]),
)
def test_any_cloud_goes_through(xyz, keep):
    cloud = PointCloud(xyz.copy())
    for stage in (GroundLineFit(keep=keep), GroundRansac(keep=keep, max_iterations=10)):
        out = stage(cloud)
        np.testing.assert_array_equal(cloud.xyz, xyz)
        full = type(stage)(**{**stage.params(), "keep": "all"})(cloud).ground
        expect = {"all": len(cloud), "ground": int(full.sum()), "obstacle": int((~full).sum())}[keep]
        assert len(out) == expect and out.ground.dtype == np.bool_
        assert not full[~np.isfinite(xyz).all(axis=1)].any()


OUR_STAGES = ["ground_linefit", "ground_ransac", "kmeans", "euclidean_cluster", "deskew", "loam_features"]


@pytest.mark.parametrize("name", OUR_STAGES)
def test_perception_stages_round_trip_and_take_empty_clouds(name):
    import yaml

    import lidarnav.perception.cluster  # noqa: F401 - registers the stages
    import lidarnav.perception.deskew  # noqa: F401
    import lidarnav.perception.features  # noqa: F401

    stage = build_stage(name)
    cfg = yaml.safe_load(yaml.safe_dump(stage.params()))
    assert build_stage(name, **cfg).params() == stage.params()
    empty = PointCloud(np.zeros((0, 3), np.float32), {"t": np.zeros(0, np.float32)})
    out = stage(empty)
    assert len(out) == 0 and out.xyz.shape == (0, 3)
