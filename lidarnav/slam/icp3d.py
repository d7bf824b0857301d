"""3D rigid registration: point-to-point, point-to-plane and generalized ICP with outlier rejection.

``register(source, target, init, config)`` estimates the 4×4 transform ``T`` that maps source points into the
target frame (``q ≈ R p + t``), starting from ``init``. Each iteration

1. moves the source by the current ``T`` and finds, for every source point, its nearest target point
   (``scipy.spatial.cKDTree``) within ``max_correspondence_distance`` (farther pairs are outliers);
2. optionally keeps only the ``trim_ratio`` best pairs (trimmed ICP) and weights the rest with a robust
   kernel (Huber, Cauchy, Geman–McClure, Tukey) of scale ``kernel_scale`` on the residual;
3. solves for an update:

   * ``point_to_point``: the closed-form weighted least squares rigid fit (Kabsch / Umeyama, SVD);
   * ``point_to_plane``: one Gauss–Newton step on ``Σ w (nᵀ(R p + t − q))²`` with target normals from the
     ``k_neighbors`` nearest neighbours (smallest principal axis);
   * ``gicp`` (Segal, Haehnel, Thrun 2009, plane-to-plane): one Gauss–Newton step on
     ``Σ w dᵀ (C_q + R C_p Rᵀ)⁻¹ d``, ``d = R p + t − q``, with per-point covariances from ``k_neighbors``
     neighbours whose eigenvalues are replaced by ``(ε, 1, 1)`` (``gicp_epsilon``);

   Gauss–Newton updates are left perturbations ``T ← Exp(ξ) T`` with ``ξ = (ω, v)``;
4. stops when the update is below ``rotation_tolerance`` (rad) and ``translation_tolerance`` (m).

The result reports ``fitness`` (fraction of source points with a target point within the correspondence
distance at the final ``T``), ``rmse`` (of those distances), ``iterations``, ``converged`` and ``information``:
the 6×6 Gauss–Newton Hessian at the solution divided by the residual variance per degree of freedom, i.e. an
inverse covariance of ``T``, in GTSAM's ``Pose3`` convention (tangent ordering ``(rx, ry, rz, tx, ty, tz)``,
right perturbation ``T · Exp(ξ)``), so a pose-graph factor can take it as it is.

Bad input: arrays that are not ``(N, 3)``, fewer than ``min_points`` finite points (after voxel downsampling)
or a non-finite ``init`` raise :class:`~lidarnav.errors.MatchError`; rows with NaN/inf are dropped. A match
that ends with ``fitness < min_fitness``, runs out of iterations, or whose Hessian is degenerate (a plane, a
featureless corridor: an eigenvalue below ``degeneracy_threshold`` times the largest) comes back with
``converged=False`` — callers must not trust its pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numba as nb
import numpy as np
from scipy.spatial import cKDTree

from lidarnav.errors import ConfigError, MatchError
from lidarnav.pointcloud import PointCloud

METHODS = ("point_to_point", "point_to_plane", "gicp")
KERNELS = ("none", "huber", "cauchy", "geman_mcclure", "tukey")


# ---------------------------------------------------------------------------------------------------------
# configuration and result
# ---------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RegistrationConfig:
    """Parameters of :func:`register` (all lengths in metres, angles in radians).

    method: "point_to_point", "point_to_plane" or "gicp".
    max_correspondence_distance: pairs farther apart than this (at the current estimate) are outliers.
    max_iterations: iteration cap; reaching it without meeting the tolerances gives ``converged=False``.
    translation_tolerance, rotation_tolerance: convergence on the size of the last update.
    kernel: robust kernel on the residual ("none", "huber", "cauchy", "geman_mcclure", "tukey").
    kernel_scale: the kernel's scale (m); for Huber the residual beyond which weights fall as 1/|r|.
    trim_ratio: fraction of the inlier pairs with the smallest residuals that is kept each iteration
      (1.0 = no trimming; 0.8 drops the worst 20 %).
    voxel_size: voxel-grid downsampling of source and target before matching (0 = none).
    k_neighbors: neighbours for normals (point-to-plane) and covariances (GICP).
    gicp_epsilon: GICP covariance eigenvalue along the normal (the other two are 1).
    min_points: fewer finite points than this (after downsampling) raise MatchError.
    min_fitness: a final fitness below this gives ``converged=False``.
    degeneracy_threshold: smallest / largest Hessian eigenvalue below this gives ``converged=False``.
    compute_information: fill ``RegistrationResult.information``.
    """

    method: Literal["point_to_point", "point_to_plane", "gicp"] = "point_to_plane"
    max_correspondence_distance: float = 1.0
    max_iterations: int = 50
    translation_tolerance: float = 1e-5
    rotation_tolerance: float = 1e-6
    kernel: Literal["none", "huber", "cauchy", "geman_mcclure", "tukey"] = "huber"
    kernel_scale: float = 0.1
    trim_ratio: float = 1.0
    voxel_size: float = 0.0
    k_neighbors: int = 20
    gicp_epsilon: float = 1e-3
    min_points: int = 10
    min_fitness: float = 0.2
    degeneracy_threshold: float = 1e-6
    compute_information: bool = True

    def __post_init__(self) -> None:
        def pos(name, zero=False):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ConfigError(f"RegistrationConfig.{name} must be a finite number, got {v!r}")
            if not (v > 0 or (zero and v == 0)):
                raise ConfigError(f"RegistrationConfig.{name} must be {'>= 0' if zero else '> 0'}, got {v!r}")

        if self.method not in METHODS:
            raise ConfigError(f"RegistrationConfig.method must be one of {METHODS}, got {self.method!r}")
        if self.kernel not in KERNELS:
            raise ConfigError(f"RegistrationConfig.kernel must be one of {KERNELS}, got {self.kernel!r}")
        for name in ("max_correspondence_distance", "translation_tolerance", "rotation_tolerance", "kernel_scale",
                     "gicp_epsilon", "degeneracy_threshold"):
            pos(name)
        pos("voxel_size", zero=True)
        pos("min_fitness", zero=True)
        if not 0 < self.trim_ratio <= 1:
            raise ConfigError(f"RegistrationConfig.trim_ratio must be in (0, 1], got {self.trim_ratio!r}")
        for name, lo in (("max_iterations", 1), ("k_neighbors", 3), ("min_points", 3)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < lo:
                raise ConfigError(f"RegistrationConfig.{name} must be an integer >= {lo}, got {v!r}")


@dataclass(frozen=True)
class RegistrationResult:
    """Outcome of :func:`register`; ``T`` maps source points into the target frame."""

    T: np.ndarray
    fitness: float
    rmse: float
    iterations: int
    converged: bool
    information: np.ndarray | None = field(default=None)


# ---------------------------------------------------------------------------------------------------------
# small SE(3) helpers
# ---------------------------------------------------------------------------------------------------------
def hat(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def exp_so3(w: np.ndarray) -> np.ndarray:
    """Rotation matrix of the rotation vector ``w`` (Rodrigues)."""
    w = np.asarray(w, dtype=np.float64)
    th = float(np.linalg.norm(w))
    K = hat(w)
    if th < 1e-10:
        return np.eye(3) + K + 0.5 * K @ K
    return np.eye(3) + math.sin(th) / th * K + (1 - math.cos(th)) / th**2 * K @ K


def rotation_angle(R: np.ndarray) -> float:
    """Angle (rad) of a rotation matrix, robust near 0 and π."""
    c = (np.trace(R[:3, :3]) - 1.0) / 2.0
    s = np.linalg.norm([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / 2.0
    return float(math.atan2(s, c))


def make_transform(R: np.ndarray, t) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def transform_points(T: np.ndarray, p: np.ndarray) -> np.ndarray:
    return p @ T[:3, :3].T + T[:3, 3]


def adjoint(T: np.ndarray) -> np.ndarray:
    """Adjoint of ``T`` on twists ordered ``(ω, v)``: ``Exp(Ad_T ξ) T = T Exp(ξ)``."""
    R, t = T[:3, :3], T[:3, 3]
    A = np.zeros((6, 6))
    A[:3, :3] = R
    A[3:, 3:] = R
    A[3:, :3] = hat(t) @ R
    return A


# ---------------------------------------------------------------------------------------------------------
# kernels
# ---------------------------------------------------------------------------------------------------------
@nb.njit(cache=True)
def point_to_plane_system(p, q, n, w):  # pragma: no cover - numba
    """H (6×6), g (6), cost of ``Σ w (nᵀ(p − q))²`` w.r.t. a left perturbation ``(ω, v)`` of the points p."""
    H = np.zeros((6, 6))
    g = np.zeros(6)
    cost = 0.0
    J = np.empty(6)
    for i in range(p.shape[0]):
        wi = w[i]
        if wi <= 0.0:
            continue
        px, py, pz = p[i, 0], p[i, 1], p[i, 2]
        nx, ny, nz = n[i, 0], n[i, 1], n[i, 2]
        r = nx * (px - q[i, 0]) + ny * (py - q[i, 1]) + nz * (pz - q[i, 2])
        J[0] = py * nz - pz * ny
        J[1] = pz * nx - px * nz
        J[2] = px * ny - py * nx
        J[3] = nx
        J[4] = ny
        J[5] = nz
        for a in range(6):
            g[a] += wi * J[a] * r
            for b in range(a, 6):
                H[a, b] += wi * J[a] * J[b]
        cost += wi * r * r
    for a in range(6):
        for b in range(a):
            H[a, b] = H[b, a]
    return H, g, cost


@nb.njit(cache=True)
def _gicp_system(p, q, Cp, Cq, R, w):  # pragma: no cover - numba
    """H, g, cost of ``Σ w dᵀ (Cq + R Cp Rᵀ)⁻¹ d``, d = p − q (p already moved), w.r.t. a left perturbation."""
    H = np.zeros((6, 6))
    g = np.zeros(6)
    cost = 0.0
    C = np.empty((3, 3))
    M = np.empty((3, 3))
    RC = np.empty((3, 3))
    J = np.zeros((3, 6))
    MJ = np.empty((3, 6))
    for i in range(p.shape[0]):
        wi = w[i]
        if wi <= 0.0:
            continue
        for a in range(3):
            for b in range(3):
                s = 0.0
                for c in range(3):
                    s += R[a, c] * Cp[i, c, b]
                RC[a, b] = s
        for a in range(3):
            for b in range(3):
                s = Cq[i, a, b]
                for c in range(3):
                    s += RC[a, c] * R[b, c]
                C[a, b] = s
        det = (
            C[0, 0] * (C[1, 1] * C[2, 2] - C[1, 2] * C[2, 1])
            - C[0, 1] * (C[1, 0] * C[2, 2] - C[1, 2] * C[2, 0])
            + C[0, 2] * (C[1, 0] * C[2, 1] - C[1, 1] * C[2, 0])
        )
        if not det > 1e-30:
            continue
        inv = 1.0 / det
        M[0, 0] = (C[1, 1] * C[2, 2] - C[1, 2] * C[2, 1]) * inv
        M[0, 1] = (C[0, 2] * C[2, 1] - C[0, 1] * C[2, 2]) * inv
        M[0, 2] = (C[0, 1] * C[1, 2] - C[0, 2] * C[1, 1]) * inv
        M[1, 0] = (C[1, 2] * C[2, 0] - C[1, 0] * C[2, 2]) * inv
        M[1, 1] = (C[0, 0] * C[2, 2] - C[0, 2] * C[2, 0]) * inv
        M[1, 2] = (C[0, 2] * C[1, 0] - C[0, 0] * C[1, 2]) * inv
        M[2, 0] = (C[1, 0] * C[2, 1] - C[1, 1] * C[2, 0]) * inv
        M[2, 1] = (C[0, 1] * C[2, 0] - C[0, 0] * C[2, 1]) * inv
        M[2, 2] = (C[0, 0] * C[1, 1] - C[0, 1] * C[1, 0]) * inv
        px, py, pz = p[i, 0], p[i, 1], p[i, 2]
        # J = [-[p]x, I]
        J[0, 1] = pz
        J[0, 2] = -py
        J[1, 0] = -pz
        J[1, 2] = px
        J[2, 0] = py
        J[2, 1] = -px
        J[0, 3] = 1.0
        J[1, 4] = 1.0
        J[2, 5] = 1.0
        d0 = px - q[i, 0]
        d1 = py - q[i, 1]
        d2 = pz - q[i, 2]
        for a in range(3):
            for b in range(6):
                MJ[a, b] = M[a, 0] * J[0, b] + M[a, 1] * J[1, b] + M[a, 2] * J[2, b]
        md0 = M[0, 0] * d0 + M[0, 1] * d1 + M[0, 2] * d2
        md1 = M[1, 0] * d0 + M[1, 1] * d1 + M[1, 2] * d2
        md2 = M[2, 0] * d0 + M[2, 1] * d1 + M[2, 2] * d2
        for a in range(6):
            g[a] += wi * (J[0, a] * md0 + J[1, a] * md1 + J[2, a] * md2)
            for b in range(a, 6):
                H[a, b] += wi * (J[0, a] * MJ[0, b] + J[1, a] * MJ[1, b] + J[2, a] * MJ[2, b])
        cost += wi * (d0 * md0 + d1 * md1 + d2 * md2)
    for a in range(6):
        for b in range(a):
            H[a, b] = H[b, a]
    return H, g, cost


def robust_weights(r: np.ndarray, kernel: str, scale: float) -> np.ndarray:
    """IRLS weights ``ρ'(r) / r`` of the residual magnitudes ``r`` for the named kernel."""
    a = np.abs(r) / scale
    if kernel == "none":
        return np.ones_like(a)
    if kernel == "huber":
        return np.where(a <= 1.0, 1.0, 1.0 / np.maximum(a, 1e-12))
    if kernel == "cauchy":
        return 1.0 / (1.0 + a * a)
    if kernel == "geman_mcclure":
        return 1.0 / (1.0 + a * a) ** 2
    if kernel == "tukey":
        return np.where(a < 1.0, (1.0 - a * a) ** 2, 0.0)
    raise ConfigError(f"unknown robust kernel {kernel!r}")


def _trim(w: np.ndarray, r: np.ndarray, ratio: float) -> np.ndarray:
    """Zero the weights of all but the ``ratio`` fraction of pairs (w > 0) with the smallest |r|."""
    if ratio >= 1.0:
        return w
    live = np.flatnonzero(w > 0)
    keep = max(1, int(math.ceil(ratio * live.size)))
    if keep >= live.size:
        return w
    worst = live[np.argpartition(np.abs(r[live]), keep - 1)[keep:]]
    w = w.copy()
    w[worst] = 0.0
    return w


# ---------------------------------------------------------------------------------------------------------
# preparation
# ---------------------------------------------------------------------------------------------------------
def _clean(points, name: str, voxel_size: float, min_points: int) -> np.ndarray:
    p = points.xyz if isinstance(points, PointCloud) else np.asarray(points)
    if p.ndim != 2 or p.shape[1] != 3:
        raise MatchError(f"register: {name} must be an (N, 3) array, got shape {p.shape}")
    if not np.issubdtype(p.dtype, np.number):
        raise MatchError(f"register: {name} must be numeric, got dtype {p.dtype}")
    p = p.astype(np.float64, copy=False)
    fin = np.isfinite(p).all(axis=1)
    if not fin.all():
        p = p[fin]
    if voxel_size > 0 and p.shape[0]:
        p = voxel_downsample(p, voxel_size)
    if p.shape[0] < min_points:
        raise MatchError(
            f"register: {name} has {p.shape[0]} finite points"
            f"{' after voxel downsampling' if voxel_size > 0 else ''}, need at least {min_points}"
        )
    return np.ascontiguousarray(p)


def voxel_downsample(points: np.ndarray, voxel_size: float) -> np.ndarray:
    """Centroid (float64) of the points in each occupied voxel of an origin-anchored grid, ``(M, 3)``.

    Output order is by voxel index. Vectorised: integer voxel keys, ``np.unique``, ``np.bincount``.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.shape[0] == 0:
        return p.reshape(0, 3)
    ijk = np.floor(p / voxel_size)
    lo = ijk.min(axis=0)
    ijk = (ijk - lo).astype(np.int64)
    dims = ijk.max(axis=0) + 1
    if float(dims[0]) * float(dims[1]) * float(dims[2]) >= 2.0**62:
        raise ConfigError(f"voxel_downsample: voxel size {voxel_size} is too small for the cloud's extent")
    key = (ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2]
    _, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    m = cnt.size
    out = np.empty((m, 3))
    for a in range(3):
        out[:, a] = np.bincount(inv, weights=p[:, a], minlength=m) / cnt
    return out


def local_frames(query: np.ndarray, tree: cKDTree, k: int, data: np.ndarray | None = None):
    """PCA of the k nearest neighbours (in ``data``, indexed by ``tree``; default ``query`` itself) of each query
    point: (eigenvalues ascending (N, 3), eigenvectors as columns (N, 3, 3), neighbour count)."""
    data = query if data is None else data
    n = query.shape[0]
    k = min(k, data.shape[0])
    _, idx = tree.query(query, k=k)
    idx = idx.reshape(n, k)
    nb_ = data[idx]
    mu = nb_.mean(axis=1, keepdims=True)
    d = nb_ - mu
    cov = np.matmul(d.transpose(0, 2, 1), d) / k
    evals, evecs = np.linalg.eigh(cov)
    return evals, evecs, np.full(n, k)


def estimate_normals(points: np.ndarray, k: int = 20, tree: cKDTree | None = None) -> np.ndarray:
    """Unit normals (smallest principal axis of the k nearest neighbours), ``(N, 3)``."""
    points = np.asarray(points, dtype=np.float64)
    tree = cKDTree(points) if tree is None else tree
    _, evecs, _ = local_frames(points, tree, k)
    return np.ascontiguousarray(evecs[:, :, 0])


def estimate_covariances(points: np.ndarray, k: int = 20, epsilon: float = 1e-3,
                         tree: cKDTree | None = None) -> np.ndarray:
    """GICP plane-to-plane covariances ``V diag(ε, 1, 1) Vᵀ`` from the k nearest neighbours, ``(N, 3, 3)``."""
    points = np.asarray(points, dtype=np.float64)
    tree = cKDTree(points) if tree is None else tree
    _, V, _ = local_frames(points, tree, k)
    s = np.array([epsilon, 1.0, 1.0])
    return np.ascontiguousarray((V * s) @ V.transpose(0, 2, 1))


class PreparedTarget:
    """Target points with their k-d tree; normals and GICP covariances are computed lazily, only for the target
    points that become correspondences, and cached (a local map of 100k points typically needs a fifth of them).

    k: neighbours for normals / covariances; epsilon: GICP covariance eigenvalue along the normal.
    """

    def __init__(self, points: np.ndarray, k: int = 20, epsilon: float = 1e-3, tree: cKDTree | None = None) -> None:
        self.points = np.ascontiguousarray(points, dtype=np.float64)
        self.tree = cKDTree(self.points) if tree is None else tree
        self.k = int(k)
        self.epsilon = float(epsilon)
        n = self.points.shape[0]
        self._have = np.zeros(n, np.bool_)
        self._normals = np.zeros((n, 3))
        self._covs = np.zeros((n, 3, 3))

    def __len__(self) -> int:
        return self.points.shape[0]

    def _fill(self, idx: np.ndarray) -> None:
        need = np.unique(idx[~self._have[idx]])
        if need.size == 0:
            return
        _, V, _ = local_frames(self.points[need], self.tree, self.k, self.points)
        self._normals[need] = V[:, :, 0]
        self._covs[need] = (V * np.array([self.epsilon, 1.0, 1.0])) @ V.transpose(0, 2, 1)
        self._have[need] = True

    def normals_at(self, idx: np.ndarray) -> np.ndarray:
        idx = np.asarray(idx, dtype=np.int64)
        self._fill(idx)
        return np.ascontiguousarray(self._normals[idx])

    def covariances_at(self, idx: np.ndarray) -> np.ndarray:
        idx = np.asarray(idx, dtype=np.int64)
        self._fill(idx)
        return np.ascontiguousarray(self._covs[idx])

    @property
    def normals(self) -> np.ndarray:
        """All normals ``(M, 3)`` (computes the missing ones)."""
        return self.normals_at(np.arange(len(self)))

    @property
    def covariances(self) -> np.ndarray:
        """All GICP covariances ``(M, 3, 3)`` (computes the missing ones)."""
        return self.covariances_at(np.arange(len(self)))


def prepare_target(target, config: RegistrationConfig = RegistrationConfig()) -> PreparedTarget:
    """Clean, downsample and index a target cloud once, for several :func:`register_prepared` calls (any method;
    the target keeps ``config.k_neighbors`` and ``config.gicp_epsilon``)."""
    q = _clean(target, "target", config.voxel_size, config.min_points)
    return PreparedTarget(q, config.k_neighbors, config.gicp_epsilon)


# ---------------------------------------------------------------------------------------------------------
# registration
# ---------------------------------------------------------------------------------------------------------
def _kabsch(p: np.ndarray, q: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Weighted least-squares rigid transform mapping p onto q (Umeyama without scale)."""
    sw = w.sum()
    mp = (w[:, None] * p).sum(axis=0) / sw
    mq = (w[:, None] * q).sum(axis=0) / sw
    S = ((p - mp) * w[:, None]).T @ (q - mq)
    U, _, Vt = np.linalg.svd(S)
    D = np.eye(3)
    D[2, 2] = np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0
    R = Vt.T @ D @ U.T
    return make_transform(R, mq - R @ mp)


def _point_to_point_system(p: np.ndarray, q: np.ndarray, w: np.ndarray):
    """H, g, cost of ``Σ w |p − q|²`` w.r.t. a left perturbation (for the information matrix)."""
    n = p.shape[0]
    J = np.zeros((n, 3, 6))
    J[:, 0, 1], J[:, 0, 2] = p[:, 2], -p[:, 1]
    J[:, 1, 0], J[:, 1, 2] = -p[:, 2], p[:, 0]
    J[:, 2, 0], J[:, 2, 1] = p[:, 1], -p[:, 0]
    J[:, 0, 3] = J[:, 1, 4] = J[:, 2, 5] = 1.0
    d = p - q
    H = np.einsum("n,nai,naj->ij", w, J, J)
    g = np.einsum("n,nai,na->i", w, J, d)
    return H, g, float(np.sum(w * np.sum(d * d, axis=1)))


def _system(method, ps, qi, target, Cp_src, R, w, idx):
    """H, g, cost and dof per residual of the linearised problem at the moved source ``ps``."""
    if method == "point_to_plane":
        H, g, cost = point_to_plane_system(ps, qi, target.normals_at(idx), w)
        return H, g, cost, 1
    if method == "gicp":
        H, g, cost = _gicp_system(ps, qi, Cp_src, target.covariances_at(idx), R, w)
        return H, g, cost, 3
    H, g, cost = _point_to_point_system(ps, qi, w)
    return H, g, cost, 3


def _degenerate(H: np.ndarray, threshold: float) -> bool:
    ev = np.linalg.eigvalsh(H)
    return not (ev[-1] > 0 and ev[0] > threshold * ev[-1])


def register(source, target, init=None, config: RegistrationConfig = RegistrationConfig()) -> RegistrationResult:
    """Register ``source`` (N, 3) onto ``target`` (M, 3) starting from ``init`` (4×4, default identity).

    ``source`` and ``target`` may also be :class:`~lidarnav.pointcloud.PointCloud` (their ``xyz`` is used).

    Returns a :class:`RegistrationResult` whose ``T`` maps source points into the target frame.
    See the module doc for the methods, outlier rejection, convergence and errors.
    """
    return register_prepared(source, prepare_target(target, config), init, config)


def register_prepared(source, target: PreparedTarget, init=None,
                      config: RegistrationConfig = RegistrationConfig(),
                      source_covariances: np.ndarray | None = None) -> RegistrationResult:
    """:func:`register` against a :class:`PreparedTarget` (built by :func:`prepare_target` with the same config).

    source_covariances: GICP covariances of the (already cleaned) source, to skip their estimation.
    """
    T = np.eye(4) if init is None else np.array(init, dtype=np.float64)
    if T.shape != (4, 4):
        raise MatchError(f"register: init must be a 4x4 matrix, got shape {T.shape}")
    if not np.all(np.isfinite(T)):
        raise MatchError("register: init has non-finite entries")
    if abs(np.linalg.det(T[:3, :3]) - 1.0) > 1e-3:
        raise MatchError("register: init's rotation part is not a rotation (det != 1)")
    method = config.method
    if source_covariances is not None:
        p = np.ascontiguousarray(np.asarray(source, dtype=np.float64))
        Cp = np.ascontiguousarray(source_covariances, dtype=np.float64)
        if Cp.shape != (p.shape[0], 3, 3):
            raise MatchError(f"register: source_covariances must be ({p.shape[0]}, 3, 3), got {Cp.shape}")
    else:
        p = _clean(source, "source", config.voxel_size, config.min_points)
        Cp = estimate_covariances(p, config.k_neighbors, config.gicp_epsilon) if method == "gicp" else None
    q_all = target.points
    dmax = config.max_correspondence_distance
    converged = False
    it = 0
    while it < config.max_iterations:
        it += 1
        ps = transform_points(T, p)
        d, idx = target.tree.query(ps, k=1, distance_upper_bound=dmax)
        ok = np.isfinite(d)
        if np.count_nonzero(ok) < config.min_points:
            break
        idx = np.where(ok, idx, 0)
        qi = q_all[idx]
        if method == "point_to_plane":
            r = np.einsum("ij,ij->i", target.normals_at(idx), ps - qi)
        else:
            r = d
        w = np.where(ok, robust_weights(np.where(ok, r, 0.0), config.kernel, config.kernel_scale), 0.0)
        w = _trim(w, r, config.trim_ratio)
        if not np.any(w > 0):
            break
        if method == "point_to_point":
            sel = w > 0
            if np.count_nonzero(sel) < 3:
                break
            T_new = _kabsch(p[sel], qi[sel], w[sel])
            delta = T_new @ np.linalg.inv(T)
            T = T_new
            dw = rotation_angle(delta)
            dv = float(np.linalg.norm(delta[:3, 3]))
        else:
            H, g, _, _ = _system(method, ps, qi, target, Cp, T[:3, :3], w, idx)
            lam = 1e-9 * max(np.trace(H), 1e-12)
            try:
                xi = -np.linalg.solve(H + lam * np.eye(6), g)
            except np.linalg.LinAlgError:
                break
            if not np.all(np.isfinite(xi)):
                break
            delta = make_transform(exp_so3(xi[:3]), xi[3:])
            T = delta @ T
            dw = float(np.linalg.norm(xi[:3]))
            dv = float(np.linalg.norm(xi[3:]))
        # re-orthonormalise against drift
        U, _, Vt = np.linalg.svd(T[:3, :3])
        T[:3, :3] = U @ Vt
        if dw < config.rotation_tolerance and dv < config.translation_tolerance:
            converged = True
            break
    # final statistics at T
    ps = transform_points(T, p)
    d, idx = target.tree.query(ps, k=1, distance_upper_bound=dmax)
    ok = np.isfinite(d)
    n_in = int(np.count_nonzero(ok))
    fitness = n_in / p.shape[0]
    rmse = float(np.sqrt(np.mean(d[ok] ** 2))) if n_in else float("inf")
    info = None
    if n_in >= config.min_points:
        idx = np.where(ok, idx, 0)
        w = ok.astype(np.float64)
        H, _, cost, dof = _system(method, ps, target.points[idx], target, Cp, T[:3, :3], w, idx)
        if _degenerate(H, config.degeneracy_threshold):
            converged = False
        if config.compute_information:
            sigma2 = max(cost / (dof * n_in), 1e-8)
            A = adjoint(T)
            info = A.T @ (H / sigma2) @ A
            info = 0.5 * (info + info.T)
    else:
        converged = False
    if fitness < config.min_fitness:
        converged = False
    return RegistrationResult(T, float(fitness), rmse, it, bool(converged), info)
