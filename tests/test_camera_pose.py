"""Camera pose by the normalised DLT (paper 001 eqs. 10–16) vs ground truth and OpenCV's solvePnP."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from lidarnav.errors import MatchError
from lidarnav.slam.camera_pose import (
    decompose_projection,
    dlt_calibrate,
    dlt_projection,
    measurement_matrix,
    pose_from_known_k,
    project,
    projection_matrix,
    reprojection_rmse,
    rotation_error_deg,
)

K_TRUE = np.array([[520.0, 0.0, 320.0], [0.0, 515.0, 240.0], [0.0, 0.0, 1.0]])


def scene(seed: int, n: int = 60, noise_px: float = 0.0):
    rng = np.random.default_rng(seed)
    R = Rotation.from_euler("xyz", rng.uniform(-0.5, 0.5, 3)).as_matrix()
    t = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(4.0, 8.0)])
    X = rng.uniform(-2.0, 2.0, (n, 3))
    uv = project(projection_matrix(K_TRUE, R, t), X) + rng.normal(0.0, noise_px, (n, 2))
    return X, uv, R, t


def test_measurement_matrix_rows_match_eq12():
    X = np.array([[1.0, 2.0, 3.0]])
    c = np.array([[0.5, -0.25]])
    M = measurement_matrix(X, c)
    np.testing.assert_allclose(M[0], [1, 2, 3, 1, 0, 0, 0, 0, -0.5, -1.0, -1.5, -0.5])
    np.testing.assert_allclose(M[1], [0, 0, 0, 0, 1, 2, 3, 1, 0.25, 0.5, 0.75, 0.25])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_noise_free_dlt_is_exact(seed):
    X, uv, R, t = scene(seed)
    cam = dlt_calibrate(X, uv)
    np.testing.assert_allclose(cam.K, K_TRUE, rtol=1e-6, atol=1e-6)
    assert rotation_error_deg(cam.R, R) < 1e-6
    np.testing.assert_allclose(cam.t, t, atol=1e-8)
    assert cam.rmse_px < 1e-6
    np.testing.assert_allclose(cam.center, -R.T @ t, atol=1e-8)


@settings(max_examples=25, deadline=None)
@given(
    st.floats(-3.0, 3.0),
    st.floats(-1.2, 1.2),
    st.floats(-3.0, 3.0),
    st.floats(50.0, 2000.0),
    st.floats(0.5, 2.0),
    st.floats(-5.0, 5.0),
)
def test_decomposition_recovers_any_camera(yaw, pitch, roll, f, aspect, skew):
    K = np.array([[f, skew, 300.0], [0.0, f * aspect, 200.0], [0.0, 0.0, 1.0]])
    R = Rotation.from_euler("zyx", [yaw, pitch, roll]).as_matrix()
    t = np.array([0.3, -1.0, 2.0])
    P = 3.7 * projection_matrix(K, R, t)  # any positive or negative scale
    for scale in (1.0, -1.0):
        K2, R2, t2 = decompose_projection(scale * P)
        np.testing.assert_allclose(K2, K, rtol=1e-7, atol=1e-6)
        np.testing.assert_allclose(R2, R, atol=1e-9)
        np.testing.assert_allclose(t2, t, atol=1e-8)
        assert np.linalg.det(R2) == pytest.approx(1.0)


@pytest.mark.parametrize("noise_px", [0.3, 1.0])
@pytest.mark.parametrize("seed", [3, 4])
def test_noisy_dlt_errors_are_small(noise_px, seed):
    X, uv, R, t = scene(seed, n=80, noise_px=noise_px)
    cam = dlt_calibrate(X, uv)
    assert np.abs(cam.K[:2, :3] - K_TRUE[:2, :3]).max() < 12 * noise_px
    assert rotation_error_deg(cam.R, R) < 0.6 * noise_px
    assert np.linalg.norm(cam.t - t) < 0.05 * noise_px * np.linalg.norm(t)
    # 11 free parameters fit the noise: RMS close to the noise level (sqrt(2) * sigma for 2D pixels)
    assert cam.rmse_px < 1.6 * noise_px


@pytest.mark.parametrize("noise_px", [0.5, 2.0])
@pytest.mark.parametrize("seed", [5, 6, 7])
def test_known_k_matches_opencv_solvepnp(noise_px, seed):
    cv2 = pytest.importorskip("cv2")
    X, uv, R, t = scene(seed, n=40, noise_px=noise_px)
    ours = pose_from_known_k(X, uv, K_TRUE)
    ok, rvec, tvec = cv2.solvePnP(X, uv, K_TRUE, None, flags=cv2.SOLVEPNP_ITERATIVE)
    assert ok
    Rcv = cv2.Rodrigues(rvec)[0]
    cv_rmse = reprojection_rmse(projection_matrix(K_TRUE, Rcv, tvec.ravel()), X, uv)
    assert ours.rmse_px <= 1.05 * cv_rmse + 1e-9
    assert rotation_error_deg(ours.R, R) < 0.5 * noise_px
    # without refinement the linear DLT is still within a small factor of solvePnP
    linear = pose_from_known_k(X, uv, K_TRUE, refine=False)
    assert linear.rmse_px <= 2.0 * cv_rmse
    assert linear.rmse_px >= ours.rmse_px - 1e-9


def test_dlt_with_unknown_k_beats_nothing_but_is_close_to_solvepnp():
    cv2 = pytest.importorskip("cv2")
    X, uv, _, _ = scene(8, n=50, noise_px=1.0)
    cam = dlt_calibrate(X, uv)
    ok, rvec, tvec = cv2.solvePnP(X, uv, K_TRUE, None)
    cv_rmse = reprojection_rmse(projection_matrix(K_TRUE, cv2.Rodrigues(rvec)[0], tvec.ravel()), X, uv)
    assert ok and cam.rmse_px <= 1.5 * cv_rmse


def test_hartley_normalisation_matters_for_far_points():
    """Points far from the origin in mm-like units: the normalised DLT keeps its accuracy."""
    X, uv, R, t = scene(9, n=60, noise_px=0.5)
    shift = np.array([1000.0, -2000.0, 500.0])
    Xs = X + shift
    ts = t - R @ shift
    cam = dlt_calibrate(Xs, uv)
    assert rotation_error_deg(cam.R, R) < 0.5
    np.testing.assert_allclose(cam.center, -R.T @ ts, atol=0.05)  # shifted centre, cm accuracy
    assert np.linalg.norm(cam.center - shift - (-R.T @ t)) < 0.05


@pytest.mark.parametrize("n", [0, 3, 5])
def test_too_few_points(n):
    X, uv, _, _ = scene(10, n=max(n, 1))
    with pytest.raises(MatchError, match="at least 6"):
        dlt_calibrate(X[:n], uv[:n])
    with pytest.raises(MatchError, match="at least 6"):
        pose_from_known_k(X[:n], uv[:n], K_TRUE)


@pytest.mark.parametrize("plane", ["z", "tilted", "line"])
def test_coplanar_points_rejected(plane):
    rng = np.random.default_rng(11)
    X = rng.uniform(-1, 1, (30, 3))
    if plane == "z":
        X[:, 2] = 0.5
    elif plane == "tilted":
        X[:, 2] = 0.3 * X[:, 0] - 0.2 * X[:, 1] + 1.0
    else:
        X = np.outer(rng.uniform(-1, 1, 30), [1.0, 2.0, 0.5])
    R, t = np.eye(3), np.array([0.0, 0.0, 5.0])
    uv = project(projection_matrix(K_TRUE, R, t), X)
    with pytest.raises(MatchError, match="coplanar"):
        dlt_projection(X, uv)
    with pytest.raises(MatchError, match="coplanar"):
        pose_from_known_k(X, uv, K_TRUE)


def test_bad_shapes_and_values():
    X, uv, _, _ = scene(12, n=10)
    with pytest.raises(MatchError, match=r"\(N, 3\)"):
        dlt_calibrate(X[:, :2], uv)
    with pytest.raises(MatchError, match="10 world points but 9"):
        dlt_calibrate(X, uv[:9])
    bad = uv.copy()
    bad[4, 1] = np.nan
    with pytest.raises(MatchError, match="correspondence 4"):
        dlt_calibrate(X, bad)
    with pytest.raises(MatchError, match="K must"):
        pose_from_known_k(X, uv, np.zeros((3, 3)))
    with pytest.raises(MatchError, match="3x4"):
        decompose_projection(np.eye(3))


def test_points_behind_camera_rejected():
    X, uv, R, t = scene(13, n=20)
    Xc = (X @ R.T + t) * np.array([1.0, 1.0, -1.0])  # mirror the points behind the camera
    Xb = (Xc - t) @ R
    uvb = project(projection_matrix(K_TRUE, R, t), Xb)  # pinhole projection of points with z < 0
    with pytest.raises(MatchError, match="behind"):
        pose_from_known_k(Xb, uvb, K_TRUE)


def test_benchmark_against_opencv():
    pytest.importorskip("cv2")
    from lidarnav.slam.camera_pose import compare_with_opencv

    r = compare_with_opencv(n_trials=5, n_points=40, noise_px=1.0, seed=3)
    cv = r["solvepnp"]["reproj_rmse_px"]
    assert r["known_k_refined"]["reproj_rmse_px"] <= 1.01 * cv
    assert r["known_k_linear"]["reproj_rmse_px"] <= 1.3 * cv
    assert r["dlt"]["reproj_rmse_px"] <= cv  # 11 free parameters fit the noise at least as well
    assert r["dlt"]["K_max_abs_err_px"] < 15.0 and r["dlt"]["rot_err_deg"] < 1.0
