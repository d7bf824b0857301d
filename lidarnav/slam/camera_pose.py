"""Camera pose from 3D–2D correspondences: the normalised DLT (paper 001 §3.7, eqs. 10–16).

Two entry points:

- :func:`dlt_calibrate` — unknown intrinsics. Hartley normalisation of the image and world points, the
  2N x 12 measurement matrix of eq. 12, its SVD (eq. 13, the right singular vector of the smallest
  singular value is the projection matrix ``P = K [R | t]``, eq. 14), then an RQ decomposition of
  ``P[:, :3]`` into the upper-triangular intrinsics ``K`` and the rotation ``R`` (eq. 15) and
  ``t = K^-1 P[:, 3]`` (eq. 16).
- :func:`pose_from_known_k` — known intrinsics (the case of a calibrated camera). Image points are
  normalised by ``K`` exactly as eqs. 10–11 write it (``(c - principal point) / focal length``), the same
  DLT gives ``[R | t]`` up to scale, ``R`` is projected onto SO(3) by SVD, and an optional Gauss–Newton
  (Levenberg–Marquardt) refinement minimises the pixel reprojection error.

Conventions: ``x_cam = R @ X_world + t``; pixels ``u = K x_cam / z``; the camera looks along +z of its frame.
Degenerate input (fewer than 6 points, coplanar or collinear world points, points behind the camera,
non-finite values) raises :class:`lidarnav.errors.MatchError`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import rq
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from lidarnav.errors import MatchError

MIN_POINTS = 6
PLANARITY_TOL = 1e-6  # smallest/largest singular value of the centred world points below this: coplanar


@dataclass(frozen=True)
class CameraPose:
    """A recovered camera: intrinsics ``K`` (3, 3, K[2, 2] = 1), world→camera rotation ``R`` and translation
    ``t`` (``x_cam = R X + t``), the projection matrix ``P = K [R | t]`` and the RMS reprojection error (px)."""

    K: np.ndarray
    R: np.ndarray
    t: np.ndarray
    P: np.ndarray
    rmse_px: float

    @property
    def center(self) -> np.ndarray:
        """Camera centre in the world frame, ``-R^T t``."""
        return -self.R.T @ self.t


def project(P: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Pixels (N, 2) of world points X (N, 3) through a 3x4 projection matrix."""
    X = np.asarray(X, float)
    h = X @ P[:, :3].T + P[:, 3]
    return h[:, :2] / h[:, 2:3]


def projection_matrix(K: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    return np.asarray(K, float) @ np.column_stack([np.asarray(R, float), np.asarray(t, float).reshape(3)])


def reprojection_rmse(P: np.ndarray, X: np.ndarray, uv: np.ndarray) -> float:
    d = project(P, X) - np.asarray(uv, float)
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1))))


def _check(X, uv) -> tuple[np.ndarray, np.ndarray]:
    X = np.asarray(X, float)
    uv = np.asarray(uv, float)
    if X.ndim != 2 or X.shape[1] != 3:
        raise MatchError(f"world points must be (N, 3), got shape {X.shape}")
    if uv.ndim != 2 or uv.shape[1] != 2:
        raise MatchError(f"image points must be (N, 2), got shape {uv.shape}")
    if X.shape[0] != uv.shape[0]:
        raise MatchError(f"{X.shape[0]} world points but {uv.shape[0]} image points")
    if X.shape[0] < MIN_POINTS:
        raise MatchError(f"the DLT needs at least {MIN_POINTS} correspondences, got {X.shape[0]}")
    bad = ~(np.all(np.isfinite(X), axis=1) & np.all(np.isfinite(uv), axis=1))
    if bad.any():
        raise MatchError(f"correspondence {int(np.flatnonzero(bad)[0])} is not finite")
    s = np.linalg.svd(X - X.mean(axis=0), compute_uv=False)
    if s[0] <= 0 or s[2] / s[0] < PLANARITY_TOL:
        raise MatchError(
            "world points are coplanar or collinear (singular values "
            f"{s[0]:.3g}, {s[1]:.3g}, {s[2]:.3g}): the 3D DLT is degenerate; use a homography or PnP"
        )
    return X, uv


def _normalizer(p: np.ndarray) -> np.ndarray:
    """Hartley normalisation: centroid to the origin, mean distance sqrt(dim). Returns the (d+1, d+1) matrix."""
    d = p.shape[1]
    c = p.mean(axis=0)
    mean_dist = float(np.mean(np.linalg.norm(p - c, axis=1)))
    if mean_dist <= 0:
        raise MatchError("all points coincide: cannot normalise")
    s = np.sqrt(d) / mean_dist
    T = np.eye(d + 1)
    T[:d, :d] *= s
    T[:d, d] = -s * c
    return T


def measurement_matrix(X: np.ndarray, c: np.ndarray) -> np.ndarray:
    """The 2N x 12 matrix of paper 001 eq. 12: two rows per correspondence (world X, image c)."""
    n = X.shape[0]
    Xh = np.column_stack([X, np.ones(n)])
    M = np.zeros((2 * n, 12))
    M[0::2, 0:4] = Xh
    M[0::2, 8:12] = -c[:, 0:1] * Xh
    M[1::2, 4:8] = Xh
    M[1::2, 8:12] = -c[:, 1:2] * Xh
    return M


def dlt_projection(X, uv) -> np.ndarray:
    """The 3x4 projection matrix by the normalised DLT (Hartley normalisation, SVD), scaled so that
    ``det(P[:, :3]) > 0`` and ``||P[2, :3]|| = 1``."""
    X, uv = _check(X, uv)
    T3 = _normalizer(X)
    T2 = _normalizer(uv)
    Xn = X @ T3[:3, :3].T + T3[:3, 3]
    cn = uv @ T2[:2, :2].T + T2[:2, 2]
    M = measurement_matrix(Xn, cn)
    _, s, vt = np.linalg.svd(M, full_matrices=False)
    if s[-2] <= 1e-12 * s[0]:
        raise MatchError("the DLT measurement matrix has a null space of dimension > 1: degenerate configuration")
    Pn = vt[-1].reshape(3, 4)
    P = np.linalg.solve(T2, Pn @ T3)
    P /= np.linalg.norm(P[2, :3])
    if np.linalg.det(P[:, :3]) < 0:
        P = -P
    return P


def decompose_projection(P: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``P = K [R | t]`` → (K, R, t) by RQ decomposition of ``P[:, :3]`` (eq. 15) and ``t = K^-1 P[:, 3]``
    (eq. 16). K has a positive diagonal and K[2, 2] = 1; R is a proper rotation."""
    P = np.asarray(P, float)
    if P.shape != (3, 4) or not np.all(np.isfinite(P)):
        raise MatchError(f"projection matrix must be a finite 3x4 array, got shape {P.shape}")
    if np.linalg.det(P[:, :3]) < 0:
        P = -P
    K, R = rq(P[:, :3])
    D = np.diag(np.sign(np.diag(K)))  # make diag(K) > 0; D @ D = I
    K, R = K @ D, D @ R
    if np.linalg.det(R) < 0:  # only when det(P[:, :3]) == 0 up to round-off
        raise MatchError("projection matrix has a singular left 3x3 block")
    scale = K[2, 2]
    t = np.linalg.solve(K, P[:, 3])
    K = K / scale
    return K, R, t


def dlt_calibrate(X, uv) -> CameraPose:
    """Unknown intrinsics: normalised DLT + RQ decomposition (paper 001 eqs. 10–16)."""
    X, uv = _check(X, uv)
    P = dlt_projection(X, uv)
    K, R, t = decompose_projection(P)
    _in_front(X, R, t)
    return CameraPose(K, R, t, projection_matrix(K, R, t), reprojection_rmse(P, X, uv))


def _in_front(X: np.ndarray, R: np.ndarray, t: np.ndarray) -> None:
    z = X @ R[2] + t[2]
    if np.median(z) <= 0:
        raise MatchError("the recovered camera has the points behind it: inconsistent correspondences")


def _project_so3(A: np.ndarray) -> tuple[np.ndarray, float]:
    u, s, vt = np.linalg.svd(A)
    d = np.sign(np.linalg.det(u @ vt))
    R = u @ np.diag([1.0, 1.0, d]) @ vt
    return R, float(s.mean())


def pose_from_known_k(X, uv, K, *, refine: bool = True) -> CameraPose:
    """Known intrinsics: DLT on K-normalised image points (eqs. 10–11), R projected onto SO(3), then
    (``refine=True``) Levenberg–Marquardt on the pixel reprojection error over rotation vector + t."""
    X, uv = _check(X, uv)
    K = np.asarray(K, float)
    if K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise MatchError(f"K must be a finite 3x3 intrinsic matrix with positive focal lengths, got {K.tolist()}")
    c = uv.copy()
    c[:, 1] = (uv[:, 1] - K[1, 2]) / K[1, 1]  # eq. 11
    c[:, 0] = (uv[:, 0] - K[0, 2] - K[0, 1] * c[:, 1]) / K[0, 0]  # eq. 10 (with skew)
    E = dlt_projection(X, c)  # ∝ [R | t]
    R, scale = _project_so3(E[:, :3])
    t = E[:, 3] / scale
    if np.median(X @ R[2] + t[2]) <= 0:  # the DLT sign picks det > 0 but not the side of the camera
        raise MatchError("the recovered camera has the points behind it: inconsistent correspondences")
    if refine:
        R, t = _refine(X, uv, K, R, t)
    P = projection_matrix(K, R, t)
    return CameraPose(K.copy(), R, t, P, reprojection_rmse(P, X, uv))


def _refine(X, uv, K, R, t, max_nfev: int = 50):
    def residual(p):
        Rm = Rotation.from_rotvec(p[:3]).as_matrix()
        return (project(projection_matrix(K, Rm, p[3:]), X) - uv).ravel()

    p0 = np.concatenate([Rotation.from_matrix(R).as_rotvec(), t])
    sol = least_squares(residual, p0, method="lm", max_nfev=max_nfev * 7)
    return Rotation.from_rotvec(sol.x[:3]).as_matrix(), sol.x[3:].copy()


def rotation_error_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """Angle (degrees) of ``Ra^T Rb``."""
    d, _ = _project_so3(np.asarray(Ra, float).T @ np.asarray(Rb, float))
    return float(np.degrees(Rotation.from_matrix(d).magnitude()))


def compare_with_opencv(n_trials: int = 20, n_points: int = 50, noise_px: float = 1.0, seed: int = 0) -> dict:
    """Synthetic benchmark: random cameras (K of a 640x480 camera, poses 4-8 m from a 4 m cube of points), pixel
    noise ``noise_px``; mean errors of our DLT (unknown K), our known-K pose (linear and refined) and OpenCV's
    ``solvePnP`` (iterative, known K). Needs opencv-python(-headless)."""
    import cv2

    rng = np.random.default_rng(seed)
    K = np.array([[520.0, 0.0, 320.0], [0.0, 515.0, 240.0], [0.0, 0.0, 1.0]])
    acc: dict[str, list[list[float]]] = {k: [] for k in ("dlt", "known_k_linear", "known_k_refined", "solvepnp")}
    for _ in range(n_trials):
        R = Rotation.from_euler("xyz", rng.uniform(-0.5, 0.5, 3)).as_matrix()
        t = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(4.0, 8.0)])
        X = rng.uniform(-2.0, 2.0, (n_points, 3))
        uv = project(projection_matrix(K, R, t), X) + rng.normal(0.0, noise_px, (n_points, 2))
        cams = {
            "dlt": dlt_calibrate(X, uv),
            "known_k_linear": pose_from_known_k(X, uv, K, refine=False),
            "known_k_refined": pose_from_known_k(X, uv, K),
        }
        ok, rvec, tvec = cv2.solvePnP(X, uv, K, None, flags=cv2.SOLVEPNP_ITERATIVE)
        if not ok:  # pragma: no cover - OpenCV failure
            raise MatchError("cv2.solvePnP failed on a synthetic problem")
        Rcv = cv2.Rodrigues(rvec)[0]
        Pcv = projection_matrix(K, Rcv, tvec.ravel())
        cams["solvepnp"] = CameraPose(K, Rcv, tvec.ravel(), Pcv, reprojection_rmse(Pcv, X, uv))
        for name, c in cams.items():
            acc[name].append([c.rmse_px, rotation_error_deg(c.R, R), float(np.linalg.norm(c.t - t)),
                              float(np.abs(c.K - K).max())])
    out = {}
    for name, rows in acc.items():
        m = np.mean(np.asarray(rows), axis=0)
        out[name] = {"reproj_rmse_px": round(float(m[0]), 4), "rot_err_deg": round(float(m[1]), 4),
                     "trans_err_m": round(float(m[2]), 5), "K_max_abs_err_px": round(float(m[3]), 3)}
    return {"trials": n_trials, "points": n_points, "noise_px": noise_px, **out}


if __name__ == "__main__":  # pragma: no cover
    import json
    import sys

    noise = float(sys.argv[1]) if len(sys.argv) > 1 else 1.0
    print(json.dumps(compare_with_opencv(noise_px=noise), indent=2))
