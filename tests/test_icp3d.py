"""3D ICP (point-to-point, point-to-plane, GICP): known transforms on synthetic and KITTI clouds, random small
transforms, outliers, degenerate input, the information matrix and the small_gicp reference scan pair."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lidarnav.data import data_path
from lidarnav.errors import ConfigError, MatchError
from lidarnav.slam.icp3d import (
    METHODS,
    RegistrationConfig,
    adjoint,
    estimate_covariances,
    estimate_normals,
    exp_so3,
    make_transform,
    prepare_target,
    register,
    register_prepared,
    rotation_angle,
    transform_points,
    voxel_downsample,
)

KITTI = data_path("kitti_odometry_seq00_frames")
PAIR = data_path("small_gicp_scan_pair")


def _scene(seed: int = 0, n: int = 6000) -> np.ndarray:
    """Points on a room (floor, three walls at different distances) and a few boxes and a cylinder: all six
    degrees of freedom are constrained."""
    rng = np.random.default_rng(seed)
    parts = []
    m = n // 8
    parts.append(np.column_stack([rng.uniform(-8, 8, m), rng.uniform(-6, 6, m), np.zeros(m)]))  # floor
    parts.append(np.column_stack([np.full(m, 8.0), rng.uniform(-6, 6, m), rng.uniform(0, 3, m)]))
    parts.append(np.column_stack([rng.uniform(-8, 8, m), np.full(m, 6.0), rng.uniform(0, 3, m)]))
    parts.append(np.column_stack([rng.uniform(-8, 8, m), np.full(m, -5.0), rng.uniform(0, 2.5, m)]))
    for cx, cy, sx, sy, sz in ((2.0, 1.0, 1.0, 0.6, 1.2), (-3.0, -2.0, 0.8, 1.4, 0.7), (4.0, -3.0, 0.5, 0.5, 2.0)):
        u = rng.uniform(-1, 1, (m // 2, 3)) * [sx, sy, sz]
        face = rng.integers(0, 3, m // 2)
        u[np.arange(u.shape[0]), face] = np.sign(rng.uniform(-1, 1, m // 2)) * np.array([sx, sy, sz])[face]
        parts.append(u + [cx, cy, sz])
    a = rng.uniform(0, 2 * math.pi, m)
    parts.append(np.column_stack([-5 + 0.4 * np.cos(a), 3 + 0.4 * np.sin(a), rng.uniform(0, 2, m)]))
    return np.concatenate(parts)


def _T(rx=0.0, ry=0.0, rz=0.0, tx=0.0, ty=0.0, tz=0.0) -> np.ndarray:
    return make_transform(exp_so3(np.radians([rx, ry, rz])), [tx, ty, tz])


def _errors(T_est: np.ndarray, T_true: np.ndarray) -> tuple[float, float]:
    E = np.linalg.inv(T_true) @ T_est
    return float(np.linalg.norm(E[:3, 3])), math.degrees(rotation_angle(E))


def _pair(points: np.ndarray, T_true: np.ndarray, seed: int = 1, frac: float = 0.7):
    """Source = a random subset of the target moved by T_true⁻¹, so that T_true maps it back exactly."""
    rng = np.random.default_rng(seed)
    sub = points[rng.random(points.shape[0]) < frac]
    return transform_points(np.linalg.inv(T_true), sub), points


SCENE = _scene()
CFG = {
    "point_to_point": RegistrationConfig(method="point_to_point", max_correspondence_distance=1.0, max_iterations=200,
                                         kernel="none"),
    "point_to_plane": RegistrationConfig(method="point_to_plane", max_correspondence_distance=1.0, kernel="huber",
                                         kernel_scale=0.05),
    "gicp": RegistrationConfig(method="gicp", max_correspondence_distance=1.0, kernel="huber", kernel_scale=0.05),
}


# ---------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("T_true", [_T(2, -1, 5, 0.3, -0.2, 0.05), _T(-3, 1.5, -8, -0.25, 0.3, -0.1)])
def test_known_transform_synthetic(method, T_true):
    src, tgt = _pair(SCENE, T_true)
    r = register(src, tgt, config=CFG[method])
    dt, dr = _errors(r.T, T_true)
    assert dt < 1e-3 and dr < 0.01, (method, dt, dr)
    assert r.converged
    assert r.fitness > 0.99 and r.rmse < 1e-3
    assert 1 <= r.iterations <= CFG[method].max_iterations


@settings(max_examples=12, deadline=None)
@given(
    w=st.tuples(*[st.floats(-3.0, 3.0)] * 3),
    t=st.tuples(*[st.floats(-0.2, 0.2)] * 3),
    method=st.sampled_from(["point_to_plane", "gicp"]),
)
def test_random_small_transforms(w, t, method):
    T_true = _T(*w, *t)
    src, tgt = _pair(SCENE[::2], T_true, frac=0.6)
    r = register(src, tgt, config=CFG[method])
    dt, dr = _errors(r.T, T_true)
    assert dt < 1e-3 and dr < 0.01, (dt, dr)


@pytest.mark.parametrize("method", METHODS)
def test_init_is_used(method):
    """Starting at the truth: converges at once and stays there; the identity start needs more iterations."""
    T_true = _T(1, 2, 20, 1.0, 0.5, 0.0)  # 20° and 1.1 m: too far for plain ICP from the identity
    src, tgt = _pair(SCENE, T_true)
    r = register(src, tgt, init=T_true, config=CFG[method])
    assert _errors(r.T, T_true)[0] < 1e-4
    assert r.iterations <= 3


@pytest.mark.parametrize(
    "kernel,scale,trim", [("huber", 0.05, 1.0), ("geman_mcclure", 0.3, 1.0), ("tukey", 0.5, 1.0), ("none", 1.0, 0.75)]
)
@pytest.mark.parametrize("method", METHODS)
def test_outliers_are_rejected(kernel, scale, trim, method):
    """Redescending kernels (Geman-McClure, Tukey) need a scale above the initial misalignment (0.2 m here)."""
    T_true = _T(1, -1, 4, 0.2, 0.1, -0.05)
    src, tgt = _pair(SCENE, T_true)
    rng = np.random.default_rng(5)
    noise = rng.normal(0, 0.005, src.shape)  # 5 mm sensor noise
    junk = rng.uniform(src.min(axis=0), src.max(axis=0), (src.shape[0] // 5, 3))  # 20 % clutter
    src = np.concatenate([src + noise, junk])
    cfg = RegistrationConfig(method=method, max_correspondence_distance=0.5, kernel=kernel, kernel_scale=scale,
                             trim_ratio=trim, max_iterations=100)
    r = register(src, tgt, config=cfg)
    dt, dr = _errors(r.T, T_true)
    assert dt < 0.005 and dr < 0.05, (dt, dr)
    assert r.fitness < 0.97  # the clutter is counted as outliers


@pytest.mark.parametrize("method", METHODS)
def test_voxel_downsampling_path(method):
    T_true = _T(0.5, -0.5, 3, 0.15, -0.1, 0.02)
    src, tgt = _pair(SCENE, T_true, frac=1.0)
    cfg = RegistrationConfig(method=method, voxel_size=0.1, max_iterations=100, max_correspondence_distance=0.5)
    r = register(src, tgt, config=cfg)
    dt, dr = _errors(r.T, T_true)
    assert dt < 0.01 and dr < 0.1


def test_prepared_target_reuse_matches_register():
    T_true = _T(1, 0, 2, 0.1, 0, 0)
    src, tgt = _pair(SCENE, T_true)
    cfg = CFG["gicp"]
    a = register(src, tgt, config=cfg)
    b = register_prepared(src, prepare_target(tgt, cfg), None, cfg)
    np.testing.assert_allclose(a.T, b.T, atol=1e-12)
    # one prepared target serves every method; its normals are computed lazily, only where matched
    target = prepare_target(tgt, cfg)
    c = register_prepared(src[::10], target, None, CFG["point_to_plane"])
    assert _errors(c.T, T_true)[0] < 1e-3
    assert 0 < np.count_nonzero(target._have) < len(target)
    lazy = target.normals
    eager = estimate_normals(tgt, cfg.k_neighbors)
    assert np.allclose(np.abs(np.einsum("ij,ij->i", lazy, eager)), 1.0, atol=1e-6)
    np.testing.assert_allclose(target.covariances, estimate_covariances(tgt, cfg.k_neighbors), atol=1e-9)


# ---------------------------------------------------------------------------------------------------------
# real clouds
# ---------------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def kitti_cloud() -> np.ndarray:
    path = KITTI / "velodyne" / "000001.bin"
    if not path.is_file():
        pytest.skip(f"KITTI frame {path} not found")
    from lidarnav.io.pointcloud_io import read_kitti_bin

    p = read_kitti_bin(path).xyz.astype(np.float64)
    return voxel_downsample(p[np.linalg.norm(p, axis=1) > 2.0], 0.3)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("T_true", [_T(0.3, -0.2, 2.0, 0.8, 0.05, 0.02), _T(-0.5, 0.4, -4.0, -0.4, 0.3, -0.05)])
def test_known_transform_kitti(kitti_cloud, method, T_true):
    src, tgt = _pair(kitti_cloud, T_true, frac=0.5)
    cfg = RegistrationConfig(method=method, max_correspondence_distance=1.5, kernel="huber", kernel_scale=0.1,
                             max_iterations=200)
    r = register(src, tgt, config=cfg)
    dt, dr = _errors(r.T, T_true)
    assert dt < 1e-3 and dr < 0.01, (method, dt, dr)
    assert r.converged


def test_small_gicp_scan_pair_reference():
    src_p, tgt_p, ref_p = PAIR / "source.ply", PAIR / "target.ply", PAIR / "T_target_source.txt"
    for f in (src_p, tgt_p, ref_p):
        if not f.is_file():
            pytest.skip(f"small_gicp scan pair file {f} not found")
    from lidarnav.io.pointcloud_io import read_cloud

    src = read_cloud(src_p).xyz
    tgt = read_cloud(tgt_p).xyz
    ref = np.loadtxt(ref_p)
    cfg = RegistrationConfig(method="gicp", voxel_size=0.25, k_neighbors=10, max_correspondence_distance=1.0)
    r = register(src, tgt, config=cfg)
    dt, dr = _errors(r.T, ref)
    # measured: 8 mm / 0.28° (small_gicp's own GICP: 7 mm / 0.33° against the same reference)
    assert dt < 0.02 and dr < 0.5, (dt, dr)
    assert r.converged and r.fitness > 0.9
    assert _errors(np.eye(4), ref)[0] > 0.4  # the reference is not the identity: the test means something


# ---------------------------------------------------------------------------------------------------------
# bad input and weak matches
# ---------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("n", [0, 3, 9])
def test_too_few_points_raise(n):
    p = SCENE[:n]
    with pytest.raises(MatchError, match="finite points"):
        register(p, SCENE)
    with pytest.raises(MatchError, match="target"):
        register(SCENE, p)


def test_point_cloud_input():
    from lidarnav.pointcloud import PointCloud

    T_true = _T(0, 0, 3, 0.2, 0, 0)
    src, tgt = _pair(SCENE, T_true)
    r = register(PointCloud(src.astype(np.float32)), PointCloud(tgt.astype(np.float32)), config=CFG["gicp"])
    assert _errors(r.T, T_true)[0] < 2e-3  # float32 coordinates: about 1e-6 m rounding


def test_nan_points_dropped_and_all_nan_raises():
    T_true = _T(0, 0, 2, 0.1, 0, 0)
    src, tgt = _pair(SCENE, T_true)
    bad = src.copy()
    bad[::7] = np.nan
    bad[1::11, 2] = np.inf
    r = register(bad, tgt, config=CFG["point_to_plane"])
    assert _errors(r.T, T_true)[0] < 1e-3
    with pytest.raises(MatchError):
        register(np.full((100, 3), np.nan), tgt)


@pytest.mark.parametrize(
    "init,match",
    [(np.full((4, 4), np.nan), "non-finite"), (np.eye(3), "4x4"), (np.diag([2.0, 1, 1, 1]), "rotation")],
)
def test_bad_init_raises(init, match):
    with pytest.raises(MatchError, match=match):
        register(SCENE, SCENE, init=init)


@pytest.mark.parametrize("shape", [(10, 2), (30,), (5, 4, 3)])
def test_bad_shape_raises(shape):
    with pytest.raises(MatchError, match=r"\(N, 3\)"):
        register(np.zeros(shape), SCENE)


@pytest.mark.parametrize("method", ["point_to_plane", "gicp"])
def test_plane_is_degenerate_not_converged(method):
    rng = np.random.default_rng(3)
    plane = np.column_stack([rng.uniform(-5, 5, 3000), rng.uniform(-5, 5, 3000), np.zeros(3000)])
    r = register(plane + [0.3, 0.2, 0.05], plane, config=RegistrationConfig(method=method))
    assert not r.converged  # sliding in the plane is unobservable
    assert abs(r.T[2, 3] + 0.05) < 1e-3  # but the observable height is right


@pytest.mark.parametrize("method", METHODS)
def test_far_apart_is_not_converged(method):
    r = register(SCENE + [100.0, 0, 0], SCENE, config=RegistrationConfig(method=method))
    assert not r.converged
    assert r.fitness < 0.2
    assert np.allclose(r.T, np.eye(4))  # no wild pose: nothing matched, nothing moved


@pytest.mark.parametrize(
    "kw",
    [
        {"method": "icp"},
        {"kernel": "l1"},
        {"max_correspondence_distance": 0.0},
        {"max_correspondence_distance": float("nan")},
        {"trim_ratio": 0.0},
        {"trim_ratio": 1.5},
        {"max_iterations": 0},
        {"k_neighbors": 2},
        {"voxel_size": -0.1},
    ],
)
def test_config_validation(kw):
    with pytest.raises(ConfigError):
        RegistrationConfig(**kw)


# ---------------------------------------------------------------------------------------------------------
# information matrix, normals, covariances, SE(3) helpers
# ---------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("method", METHODS)
def test_information_matrix(method):
    T_true = _T(1, 0, 3, 0.2, 0, 0)
    src, tgt = _pair(SCENE, T_true)
    rng = np.random.default_rng(0)
    infos = []
    for sigma in (0.005, 0.02):
        r = register(src + rng.normal(0, sigma, src.shape), tgt, config=CFG[method])
        info = r.information
        assert info.shape == (6, 6)
        np.testing.assert_allclose(info, info.T, rtol=1e-9, atol=1e-9)
        assert np.linalg.eigvalsh(info).min() > 0
        infos.append(info)
    # four times the noise: much less information (about 16× for the translation block)
    ratio = np.trace(infos[0][3:, 3:]) / np.trace(infos[1][3:, 3:])
    assert ratio > 4.0, ratio
    r = register(src, tgt, config=RegistrationConfig(compute_information=False))
    assert r.information is None


def test_adjoint_moves_perturbations():
    T = _T(10, -20, 30, 1.0, -2.0, 0.5)
    xi = np.array([1e-4, -2e-4, 3e-4, 1e-4, 2e-4, -1e-4])
    right = T @ make_transform(exp_so3(xi[:3]), xi[3:])
    a = adjoint(T) @ xi
    left = make_transform(exp_so3(a[:3]), a[3:]) @ T
    np.testing.assert_allclose(left, right, atol=1e-7)


def test_normals_and_covariances_of_a_plane():
    rng = np.random.default_rng(2)
    n = np.array([1.0, 2.0, 2.0]) / 3.0
    u = np.cross(n, [1, 0, 0])
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    p = rng.uniform(-2, 2, (500, 1)) * u + rng.uniform(-2, 2, (500, 1)) * v
    nn = estimate_normals(p, 10)
    assert np.allclose(np.abs(nn @ n), 1.0, atol=1e-6)
    C = estimate_covariances(p, 10, epsilon=1e-3)
    np.testing.assert_allclose(np.einsum("i,nij,j->n", n, C, n), 1e-3, atol=1e-6)
    assert np.allclose(np.trace(C, axis1=1, axis2=2), 2.001)


@given(st.tuples(*[st.floats(-3.0, 3.0)] * 3))
def test_rotation_angle_of_exp(w):
    w = np.asarray(w)
    R = exp_so3(w)
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert abs(np.linalg.det(R) - 1) < 1e-12
    assert abs(rotation_angle(R) - min(np.linalg.norm(w), 2 * math.pi - np.linalg.norm(w))) < 1e-7


def test_voxel_downsample_centroids():
    p = np.array([[0.01, 0.01, 0.01], [0.03, 0.03, 0.03], [1.05, 0.0, 0.0], [1e4 + 0.01, 0, 0], [1e4 + 0.03, 0, 0]])
    out = voxel_downsample(p, 0.1)
    assert out.shape == (3, 3)
    assert any(np.allclose(o, [0.02, 0.02, 0.02]) for o in out)
    assert any(np.allclose(o, [1e4 + 0.02, 0, 0], atol=1e-3) for o in out)


def test_information_is_in_gtsam_right_perturbation_convention():
    """With fixed correspondences the point-to-plane cost near the solution is ``σ² ξᵀ Λ ξ`` for a right
    perturbation ``T · Exp(ξ)``, ξ = (rx, ry, rz, tx, ty, tz): the convention of gtsam.Pose3 factors."""
    T_true = _T(5, -10, 40, 3.0, -2.0, 0.5)  # far from the identity: left and right perturbations differ
    src, tgt = _pair(SCENE[::3], T_true)
    cfg = RegistrationConfig(method="point_to_plane", kernel="none")
    r = register(src, tgt, init=T_true, config=cfg)
    target = prepare_target(tgt, cfg)
    _, idx = target.tree.query(transform_points(r.T, src))
    n, q = target.normals_at(idx), tgt[idx]

    def cost(T):
        return float(np.sum(np.einsum("ij,ij->i", n, transform_points(T, src) - q) ** 2))

    sigma2 = 1e-8  # noise-free: the residual variance hits its floor
    rng = np.random.default_rng(4)
    for _ in range(5):
        xi = rng.normal(0, 1e-4, 6)
        moved = r.T @ make_transform(exp_so3(xi[:3]), xi[3:])
        np.testing.assert_allclose(cost(moved) - cost(r.T), sigma2 * xi @ r.information @ xi, rtol=2e-2)
    # a left perturbation (about the target frame's origin, 3.6 m away) does not fit
    xi = np.array([1e-4, 0, 0, 0, 0, 0])
    left = make_transform(exp_so3(xi[:3]), np.zeros(3)) @ r.T
    assert abs(cost(left) - sigma2 * xi @ r.information @ xi) > 0.3 * cost(left)
