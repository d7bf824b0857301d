"""Fast 3D LiDAR odometry: ICP of each sweep against a voxel-hash map, with a constant-velocity prediction and
an adaptive correspondence threshold (the recipe of KISS-ICP, Vizzo et al., RA-L 2023, written here in numba,
plus point-to-plane residuals on planar voxels; see docs/BENCHMARKS.md for how it compares with KISS-ICP and
small_gicp).

One sweep, :meth:`VoxelOdometry.step`:

1. non-finite points and points outside ``[min_range, max_range]`` are dropped; the sweep is downsampled by
   keeping the first point of each voxel, at ``0.5 · voxel_size`` (the points that join the map) and from those
   at ``1.5 · voxel_size`` (the points that are registered);
2. prediction ``T_pred = T_{k-1} · (T_{k-2}⁻¹ T_{k-1})`` (constant velocity);
3. Gauss–Newton ICP of the registration points against the map: nearest map point within ``3 σ``
   (:func:`lidarnav.slam.voxelhash.nearest_in_map`'s pruned 27-voxel search); the residual is the distance to
   the plane of that point's voxel where the voxel is planar (``residual="point_to_plane"``, the default; the
   plane is fitted lazily and cached until the voxel changes), else to the point; Geman–McClure weights
   ``σ² / (σ + r²)²`` (r²: squared residual, as KISS-ICP writes it), left updates ``T ← [Exp(ω) | v] T``, until
   the update is below ``convergence`` or after ``max_iterations``; the whole loop is one numba kernel;
4. σ adapts: the deviation of the result from the prediction (its translation plus the largest displacement
   its rotation causes at ``max_range``) is kept when it exceeds ``min_motion`` (smaller ones would shrink σ
   below what a sudden turn needs); σ is the root mean square of those kept (``initial_threshold`` until
   there is one);
5. the registered map points join the :class:`~lidarnav.slam.voxelhash.VoxelHashMap` (≤ ``max_points_per_voxel``
   per voxel), and voxels farther than ``max_range`` from the sensor are dropped.

Poses are ``T_world_lidar`` with the world = the first sweep's LiDAR frame. The voxel size is ``"auto"`` by
default (see :class:`VoxelOdometryConfig`); ``voxel_size=None`` takes KISS-ICP's ``max_range / 100``.
Bad input raises :class:`~lidarnav.errors.MatchError` (a sweep that is not ``(N, 3)``, fewer than
``min_points`` finite points in range, too few correspondences) or :class:`~lidarnav.errors.ConfigError`
(parameters). Single-threaded (serial numba kernels).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numba as nb
import numpy as np

from lidarnav.errors import ConfigError, MatchError
from lidarnav.pointcloud import PointCloud
from lidarnav.slam.voxelhash import VoxelHashMap, _nearest, preprocess_sweep


@dataclass(frozen=True)
class VoxelOdometryConfig:
    """Parameters of :class:`VoxelOdometry` (metres, radians).

    voxel_size: map voxel edge; the sweep is downsampled at 0.5× and 1.5× of it. ``"auto"``: from the first
      sweep, ``auto_voxel_factor`` × the median range of its points in range, clipped to
      ``[auto_voxel_min, auto_voxel_max]``: 0.5 m in the simulated rooms, warehouses and roads (median ranges
      2.5–4 m), 0.75 m on KITTI (10 m); chosen on the six tuning simulations and the KITTI frames together
      (docs/BENCHMARKS.md), then frozen. None: ``max_range / 100`` (KISS-ICP's rule, 1 m).
    max_points_per_voxel: map points kept per voxel.
    residual: "point_to_plane" (default) or "point_to_point" (KISS-ICP's): where the matched map point's voxel
      holds at least ``plane_min_points`` points whose smallest covariance eigenvalue is below ``planarity`` ×
      the middle one, the residual is the distance to that plane (fitted once per voxel change), else to the
      point. Point to plane does not pull a sweep back along walls the way sparse VLP-16 rings pull point-to-point
      pairs; chosen with ``planarity`` 0.1 (of 0.03 / 0.1 / 0.3) on the tuning sequences (docs/BENCHMARKS.md).
    min_range, max_range: points outside are dropped; map voxels beyond ``max_range`` from the sensor too.
    initial_threshold: σ before any deviation has been kept; min_motion: smaller deviations from the prediction
      do not update σ.
    fixed_threshold: use this σ throughout instead of adapting (None: adapt).
    max_iterations, convergence: ICP stopping rule (norm of the last update).
    min_points: fewer registration points (or correspondences) than this raise MatchError.
    constant_velocity: predict each pose from the last motion (else from the last pose).
    """

    voxel_size: float | str | None = "auto"
    auto_voxel_factor: float = 0.075
    auto_voxel_min: float = 0.5
    auto_voxel_max: float = 1.0
    max_points_per_voxel: int = 20
    residual: str = "point_to_plane"
    planarity: float = 0.1
    plane_min_points: int = 5
    min_range: float = 0.0
    max_range: float = 100.0
    initial_threshold: float = 2.0
    min_motion: float = 0.1
    fixed_threshold: float | None = None
    max_iterations: int = 500
    convergence: float = 1e-4
    min_points: int = 10
    constant_velocity: bool = True

    def __post_init__(self) -> None:
        def num(name, lo=0.0, strict=True, none=False):
            v = getattr(self, name)
            if v is None and none:
                return
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ConfigError(f"VoxelOdometryConfig.{name} must be a finite number, got {v!r}")
            if v < lo or (strict and v == lo):
                raise ConfigError(f"VoxelOdometryConfig.{name} must be {'>' if strict else '>='} {lo}, got {v!r}")

        if self.voxel_size != "auto":
            num("voxel_size", none=True)
        num("auto_voxel_factor")
        num("auto_voxel_min")
        if not self.auto_voxel_max >= self.auto_voxel_min:
            raise ConfigError(
                f"VoxelOdometryConfig: auto_voxel_max {self.auto_voxel_max!r} must be >= auto_voxel_min "
                f"{self.auto_voxel_min!r}"
            )
        num("fixed_threshold", none=True)
        for name in ("max_range", "initial_threshold", "convergence"):
            num(name)
        num("min_range", strict=False)
        num("min_motion", strict=False)
        if self.min_range >= self.max_range:
            raise ConfigError(f"VoxelOdometryConfig: min_range {self.min_range} must be < max_range {self.max_range}")
        if self.residual not in ("point_to_point", "point_to_plane"):
            raise ConfigError(
                f"VoxelOdometryConfig.residual must be 'point_to_point' or 'point_to_plane', got {self.residual!r}"
            )
        num("planarity")
        for name, lo in (
            ("plane_min_points", 3),
            ("max_points_per_voxel", 1),
            ("max_iterations", 1),
            ("min_points", 3),
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise ConfigError(f"VoxelOdometryConfig.{name} must be an integer >= {lo}, got {v!r}")

    @property
    def voxel(self) -> float | None:
        """The fixed voxel size (None for "auto": known after the first sweep)."""
        if self.voxel_size == "auto":
            return None
        return self.max_range / 100.0 if self.voxel_size is None else float(self.voxel_size)


@dataclass(frozen=True)
class VoxelStep:
    """One processed sweep: pose ``T_world_lidar``, ICP iterations, correspondences at the end, σ used,
    registration points, seconds."""

    pose: np.ndarray
    iterations: int
    inliers: int
    sigma: float
    n_source: int
    seconds: float


# ---------------------------------------------------------------------------------------------------------
# the ICP kernel
# ---------------------------------------------------------------------------------------------------------
@nb.njit(cache=True)
def _exp_rot(wx, wy, wz):  # pragma: no cover - numba
    th = math.sqrt(wx * wx + wy * wy + wz * wz)
    R = np.eye(3)
    K = np.array([[0.0, -wz, wy], [wz, 0.0, -wx], [-wy, wx, 0.0]])
    if th < 1e-12:
        return R + K
    a = math.sin(th) / th
    b = (1.0 - math.cos(th)) / (th * th)
    return R + a * K + b * (K @ K)


@nb.njit(cache=True)
def _fit_plane(pts, c, v, nrm, min_points, planarity):  # pragma: no cover - numba
    """Fit the plane of voxel ``v`` (its ``c`` points): 1 and its unit normal in ``nrm[v]`` when the smallest
    covariance eigenvalue is below ``planarity`` × the middle one, else 2."""
    if c < min_points:
        return 2
    mx = my = mz = 0.0
    for a in range(c):
        mx += pts[v, a, 0]
        my += pts[v, a, 1]
        mz += pts[v, a, 2]
    mx /= c
    my /= c
    mz /= c
    C = np.zeros((3, 3))
    for a in range(c):
        dx, dy, dz = pts[v, a, 0] - mx, pts[v, a, 1] - my, pts[v, a, 2] - mz
        C[0, 0] += dx * dx
        C[0, 1] += dx * dy
        C[0, 2] += dx * dz
        C[1, 1] += dy * dy
        C[1, 2] += dy * dz
        C[2, 2] += dz * dz
    C[1, 0], C[2, 0], C[2, 1] = C[0, 1], C[0, 2], C[1, 2]
    ev, V = np.linalg.eigh(C)
    if not ev[0] < planarity * ev[1]:
        return 2
    nrm[v, 0], nrm[v, 1], nrm[v, 2] = V[0, 0], V[1, 0], V[2, 0]
    return 1


@nb.njit(cache=True)
def icp_voxel(
    src,
    T0,
    table_keys,
    table_vals,
    pts,
    cnt,
    nstate,
    nrm,
    voxel_size,
    max_dist,
    kernel,
    max_iter,
    tol,
    planarity,
    plane_min_points,
):  # pragma: no cover - numba
    """Gauss–Newton ICP of ``src`` (N, 3) against the voxel map from ``T0`` (4×4).

    Returns (T, iterations, correspondences in the last iteration). Each source point's nearest map point ``q``
    within ``max_dist``; with ``planarity > 0`` and a planar voxel (fitted lazily, cached in ``nstate`` /
    ``nrm``) the residual is point to plane, ``r = nᵀ(T p − q)``, Jacobian ``[nᵀ, (Tp × n)ᵀ]``; otherwise point
    to point, ``r = T p − q``, Jacobian ``[I, −[Tp]ₓ]`` (left update ``(v, ω)``). Weight
    ``kernel² / (kernel + |r|²)²``.
    """
    R = T0[:3, :3].copy()
    t = T0[:3, 3].copy()
    inv = 1.0 / voxel_size
    r2max = max_dist * max_dist
    k2 = kernel * kernel
    n_in = 0
    it = 0
    H = np.zeros((6, 6))
    g = np.zeros(6)
    while it < max_iter:
        it += 1
        H[:] = 0.0
        g[:] = 0.0
        n_in = 0
        for p in range(src.shape[0]):
            sx, sy, sz = src[p, 0], src[p, 1], src[p, 2]
            x = R[0, 0] * sx + R[0, 1] * sy + R[0, 2] * sz + t[0]
            y = R[1, 0] * sx + R[1, 1] * sy + R[1, 2] * sz + t[1]
            z = R[2, 0] * sx + R[2, 1] * sy + R[2, 2] * sz + t[2]
            v, a, d2 = _nearest(table_keys, table_vals, pts, cnt, inv, voxel_size, x, y, z, r2max)
            if v < 0:
                continue
            n_in += 1
            rx = x - pts[v, a, 0]
            ry = y - pts[v, a, 1]
            rz = z - pts[v, a, 2]
            if planarity > 0.0:
                if nstate[v] == 0:
                    nstate[v] = _fit_plane(pts, cnt[v], v, nrm, plane_min_points, planarity)
                if nstate[v] == 1:
                    nx, ny, nz = nrm[v, 0], nrm[v, 1], nrm[v, 2]
                    r = nx * rx + ny * ry + nz * rz
                    den = kernel + r * r
                    w = k2 / (den * den)
                    J0, J1, J2 = nx, ny, nz
                    J3 = y * nz - z * ny
                    J4 = z * nx - x * nz
                    J5 = x * ny - y * nx
                    J = (J0, J1, J2, J3, J4, J5)
                    for i in range(6):
                        g[i] += w * J[i] * r
                        for j in range(i, 6):
                            H[i, j] += w * J[i] * J[j]
                    continue
            den = kernel + d2
            w = k2 / (den * den)
            # J rows: [1 0 0 | 0 z -y], [0 1 0 | -z 0 x], [0 0 1 | y -x 0]; H = Σ w JᵀJ, g = Σ w Jᵀ r
            H[0, 0] += w
            H[1, 1] += w
            H[2, 2] += w
            H[0, 4] += w * z
            H[0, 5] -= w * y
            H[1, 3] -= w * z
            H[1, 5] += w * x
            H[2, 3] += w * y
            H[2, 4] -= w * x
            H[3, 3] += w * (y * y + z * z)
            H[4, 4] += w * (x * x + z * z)
            H[5, 5] += w * (x * x + y * y)
            H[3, 4] -= w * x * y
            H[3, 5] -= w * x * z
            H[4, 5] -= w * y * z
            g[0] += w * rx
            g[1] += w * ry
            g[2] += w * rz
            g[3] += w * (y * rz - z * ry)
            g[4] += w * (z * rx - x * rz)
            g[5] += w * (x * ry - y * rx)
        if n_in < 6:
            break
        for a in range(6):
            for b in range(a):
                H[a, b] = H[b, a]
        dx = np.linalg.solve(H + 1e-12 * np.eye(6), -g)
        dR = _exp_rot(dx[3], dx[4], dx[5])
        R = dR @ R
        t = dR @ t + dx[:3]
        nrm2 = 0.0
        for a in range(6):
            nrm2 += dx[a] * dx[a]
        if math.sqrt(nrm2) < tol:
            break
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T, it, n_in


def icp_point_to_point(src, T0, table_keys, table_vals, pts, cnt, voxel_size, max_dist, kernel, max_iter, tol):
    """:func:`icp_voxel` with point-to-point residuals only (KISS-ICP's): (T, iterations, correspondences)."""
    dummy_state = np.zeros(1, np.int8)
    dummy_nrm = np.zeros((1, 3))
    return icp_voxel(
        src,
        T0,
        table_keys,
        table_vals,
        pts,
        cnt,
        dummy_state,
        dummy_nrm,
        voxel_size,
        max_dist,
        kernel,
        max_iter,
        tol,
        0.0,
        5,
    )


# ---------------------------------------------------------------------------------------------------------
# the odometry
# ---------------------------------------------------------------------------------------------------------
def _rotation_angle(R: np.ndarray) -> float:
    return math.acos(max(-1.0, min(1.0, (float(np.trace(R[:3, :3])) - 1.0) / 2.0)))


def auto_voxel_size(points: np.ndarray, config: VoxelOdometryConfig) -> float:
    """``auto_voxel_factor`` × the median range of the finite points within [min_range, max_range] of a sweep,
    clipped to ``[auto_voxel_min, auto_voxel_max]``."""
    p = np.asarray(points)[:, :3]
    r = np.sqrt(np.einsum("ij,ij->i", p, p, dtype=np.float64))
    r = r[np.isfinite(r) & (r >= config.min_range) & (r <= config.max_range)]
    if r.size < config.min_points:
        raise MatchError(
            f"voxel odometry: the first sweep has {r.size} points in range, need at least {config.min_points}"
        )
    v = config.auto_voxel_factor * float(np.median(r))
    return float(min(max(v, config.auto_voxel_min), config.auto_voxel_max))


class VoxelOdometry:
    """Sweep-to-voxel-map point-to-point odometry (see the module doc). Feed sweeps in order with :meth:`step`."""

    def __init__(self, config: VoxelOdometryConfig | None = None, **kw) -> None:
        self.config = config or VoxelOdometryConfig(**kw)
        self.map: VoxelHashMap | None = None  # made at the first sweep, when the voxel size is known
        self.voxel_size: float | None = None if self.config.voxel_size == "auto" else self.config.voxel
        self.poses: list[np.ndarray] = []
        self._dev_sum = 0.0
        self._dev_n = 0

    @property
    def sigma(self) -> float:
        c = self.config
        if c.fixed_threshold is not None:
            return float(c.fixed_threshold)
        return math.sqrt(self._dev_sum / self._dev_n) if self._dev_n else c.initial_threshold

    def predict(self) -> np.ndarray:
        if not self.poses:
            return np.eye(4)
        if len(self.poses) == 1 or not self.config.constant_velocity:
            return self.poses[-1].copy()
        a, b = self.poses[-2], self.poses[-1]
        return b @ (np.linalg.inv(a) @ b)

    def preprocess(self, sweep) -> tuple[np.ndarray, np.ndarray]:
        """(map points, registration points) of a sweep, LiDAR frame."""
        p = sweep.xyz if isinstance(sweep, PointCloud) else np.asarray(sweep)
        if p.ndim != 2 or p.shape[1] not in (3, 4):
            raise MatchError(f"voxel odometry: a sweep must be an (N, 3) array or a PointCloud, got shape {p.shape}")
        if not np.issubdtype(p.dtype, np.number):
            raise MatchError(f"voxel odometry: a sweep must be numeric, got dtype {p.dtype}")
        c = self.config
        if self.voxel_size is None:
            self.voxel_size = auto_voxel_size(p, c)
        frame, src = preprocess_sweep(p, c.min_range, c.max_range, 0.5 * self.voxel_size, 1.5 * self.voxel_size)
        if src.shape[0] < c.min_points:
            raise MatchError(
                f"voxel odometry: sweep {len(self.poses)} has {src.shape[0]} registration points in "
                f"range, need at least {c.min_points}"
            )
        return frame, src

    def step(self, sweep, guess: np.ndarray | None = None) -> VoxelStep:
        """Register one sweep (``(N, 3)`` array or PointCloud, LiDAR frame); returns its pose and match.
        ``guess``: a 4 × 4 initial ``T_world_lidar`` (e.g. from wheel odometry) instead of the constant-velocity
        prediction."""
        t0 = time.perf_counter()
        c = self.config
        frame, src = self.preprocess(sweep)
        sigma = self.sigma
        if guess is None:
            guess = self.predict()
        else:
            guess = np.asarray(guess, dtype=np.float64).reshape(4, 4)
            if not np.isfinite(guess).all():
                raise MatchError("voxel odometry: the initial guess is not finite")
        it, n_in = 0, 0
        if self.map is None:
            self.map = VoxelHashMap(self.voxel_size, c.max_points_per_voxel)
        if self.poses:
            T, it, n_in = icp_voxel(
                src,
                guess,
                *self.map.kernel_args(),
                *self.map.plane_args(),
                self.map.voxel_size,
                3.0 * sigma,
                sigma,
                c.max_iterations,
                c.convergence,
                c.planarity if c.residual == "point_to_plane" else 0.0,
                c.plane_min_points,
            )
            if n_in < c.min_points:
                raise MatchError(
                    f"voxel odometry: sweep {len(self.poses)} found {n_in} correspondences in the map "
                    f"within {3 * sigma:.2f} m, need at least {c.min_points}"
                )
            if not np.isfinite(T).all():
                raise MatchError(f"voxel odometry: sweep {len(self.poses)}: ICP diverged")
            self._update_sigma(guess, T)
        else:
            T = guess
        self.map.add(frame @ T[:3, :3].T + T[:3, 3])
        self.map.remove_far(T[:3, 3], c.max_range)
        self.poses.append(T)
        return VoxelStep(T, it, n_in, sigma, src.shape[0], time.perf_counter() - t0)

    def _update_sigma(self, guess: np.ndarray, T: np.ndarray) -> None:
        c = self.config
        dev = np.linalg.inv(guess) @ T
        err = float(np.linalg.norm(dev[:3, 3])) + 2.0 * c.max_range * math.sin(_rotation_angle(dev) / 2)
        if err < c.min_motion:
            return
        self._dev_sum += err * err
        self._dev_n += 1

    def run(self, sweeps) -> np.ndarray:
        """Process an iterable of sweeps; returns their poses ``(n, 4, 4)``."""
        for s in sweeps:
            self.step(s)
        return np.stack(self.poses)
