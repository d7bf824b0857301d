"""3D LiDAR odometry: each new sweep registered against a local map of the previous sweeps (paper 003 §2.1),
and a feature-based variant matching edge points to lines and planar points to planes (paper 001 §3.6, eq. 9).

Pipeline of :class:`SweepOdometry` (``mode="points"``), one sweep at a time:

1. range crop (``min_range``, ``max_range``) and voxel downsampling of the sweep (``source_voxel_size``);
2. initial guess from a constant-velocity model: ``T_pred = T_{k-1} · (T_{k-2}⁻¹ T_{k-1})``;
3. ICP (:func:`lidarnav.slam.icp3d.register_prepared`, any of its methods, with its outlier rejection) of the
   sweep against the local map; a coarse pass with ``coarse_distance`` first, then the configured distance;
4. the sweep, moved by its new pose and voxel-downsampled (``map_voxel_size``), joins the local map, which
   keeps the last ``local_map_sweeps`` (10, as paper 003) registered sweeps; the merged map is voxel-downsampled
   again and indexed by a k-d tree (with normals or covariances) once per sweep.

``mode="features"`` (LOAM-style, paper 001 eq. 9 ``OT = argmin Σ D(F_X, F_Y)²``): ring curvature
(:func:`lidarnav.perception.features.ring_features`) labels edge and planar points; the local map keeps
separate edge and planar clouds of the last ten sweeps. Each Gauss–Newton iteration takes, for every edge point,
its ``feature_k`` nearest map edge points, fits a line by PCA (accepted when the largest eigenvalue exceeds the
second by ``line_ratio``) and uses the two distances across the line as residuals; for every planar point it fits
a plane to its nearest planar map points (accepted when the smallest eigenvalue is below ``plane_ratio`` times
the middle one) and uses the distance to the plane. The Euclidean point-to-line and point-to-plane distances are
``D`` of eq. 9; the sum of their squares is minimised with a Huber kernel.

Poses are ``T_world_lidar`` with the world = the first sweep's LiDAR frame. :func:`relative_pose_errors` gives the
per-frame-pair relative pose error (translation m, rotation deg) against ground truth.
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
from scipy.spatial import cKDTree

from lidarnav.errors import ConfigError, MatchError
from lidarnav.perception.features import FEATURE_EDGE, FEATURE_PLANAR, ring_features
from lidarnav.pointcloud import PointCloud
from lidarnav.slam.icp3d import (
    RegistrationConfig,
    RegistrationResult,
    estimate_covariances,
    exp_so3,
    make_transform,
    point_to_plane_system,
    prepare_target,
    register_prepared,
    robust_weights,
    rotation_angle,
    transform_points,
    voxel_downsample,
)


def _default_registration() -> RegistrationConfig:
    return RegistrationConfig(
        method="point_to_plane",
        max_correspondence_distance=0.5,
        max_iterations=30,
        translation_tolerance=1e-4,
        rotation_tolerance=1e-5,
        kernel="huber",
        kernel_scale=0.1,
        voxel_size=0.0,
        k_neighbors=20,
    )


@dataclass(frozen=True)
class OdometryConfig:
    """Parameters of :class:`SweepOdometry` (metres, radians).

    mode: "points" (ICP against the local map) or "features" (edge / planar LOAM-style matching).
    registration: the ICP of mode "points" (its ``voxel_size`` is ignored: the odometry downsamples itself).
    local_map_sweeps: registered sweeps kept in the local map (paper 003: ten).
    source_voxel_size, map_voxel_size: downsampling of the new sweep and of the local map.
    min_range, max_range: points outside this range from the sensor are dropped.
    coarse_distance: correspondence distance of a first, coarse ICP pass (0 = no coarse pass).
    constant_velocity: predict each pose from the last motion (else from the last pose).
    n_rings, n_azimuth, fov: organised grid for ring features (KITTI HDL-64E: 64 rings, about 2000 azimuths).
    edge_threshold, planar_threshold, max_edges, max_planar, n_sectors: ring-feature selection (see features.py).
    feature_k, line_ratio, plane_ratio, feature_distance: feature matching (neighbours, PCA acceptance ratios,
      farthest neighbour allowed).
    edge_voxel_size, planar_voxel_size: downsampling of the feature maps.
    feature_iterations: Gauss–Newton iterations of the feature mode.
    """

    mode: Literal["points", "features"] = "points"
    registration: RegistrationConfig = field(default_factory=_default_registration)
    local_map_sweeps: int = 10
    source_voxel_size: float = 1.0
    map_voxel_size: float = 0.5
    min_range: float = 2.0
    max_range: float = 100.0
    coarse_distance: float = 1.5
    constant_velocity: bool = True
    n_rings: int = 64
    n_azimuth: int = 2000
    fov: tuple[float, float] | None = None
    edge_threshold: float = 0.3
    planar_threshold: float = 0.05
    max_edges: int | None = 20
    max_planar: int | None = None
    n_sectors: int = 6
    feature_k: int = 5
    line_ratio: float = 3.0
    plane_ratio: float = 0.2
    feature_distance: float = 1.0
    edge_voxel_size: float = 0.2
    planar_voxel_size: float = 0.4
    feature_iterations: int = 30

    def __post_init__(self) -> None:
        if self.mode not in ("points", "features"):
            raise ConfigError(f"OdometryConfig.mode must be 'points' or 'features', got {self.mode!r}")
        if not isinstance(self.registration, RegistrationConfig):
            raise ConfigError("OdometryConfig.registration must be a RegistrationConfig")
        for name in ("local_map_sweeps", "feature_k", "feature_iterations", "n_rings", "n_azimuth"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f"OdometryConfig.{name} must be an integer >= 1, got {v!r}")
        for name in ("source_voxel_size", "map_voxel_size", "max_range", "line_ratio", "plane_ratio",
                     "feature_distance", "edge_voxel_size", "planar_voxel_size"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"OdometryConfig.{name} must be a finite number > 0, got {v!r}")
        for name in ("min_range", "coarse_distance"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"OdometryConfig.{name} must be a finite number >= 0, got {v!r}")
        if self.min_range >= self.max_range:
            raise ConfigError(f"OdometryConfig: min_range {self.min_range} must be < max_range {self.max_range}")


@dataclass(frozen=True)
class OdometryStep:
    """One processed sweep: its pose ``T_world_lidar``, the match (None for the first sweep) and timing."""

    pose: np.ndarray
    result: RegistrationResult | None
    seconds: float
    n_source: int


def _as_points(cloud) -> tuple[np.ndarray, PointCloud | None]:
    if isinstance(cloud, PointCloud):
        return cloud.xyz.astype(np.float64), cloud
    p = np.asarray(cloud, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] not in (3, 4):
        raise MatchError(f"odometry: a sweep must be an (N, 3) array or a PointCloud, got shape {p.shape}")
    return p[:, :3], None


def _range_mask(p: np.ndarray, lo: float, hi: float) -> np.ndarray:
    r = np.linalg.norm(p, axis=1)
    return np.isfinite(r) & (r >= lo) & (r <= hi)


class SweepOdometry:
    """Sweep-to-local-map LiDAR odometry (see the module doc). Feed sweeps in order with :meth:`step`."""

    def __init__(self, config: OdometryConfig = OdometryConfig()) -> None:
        self.config = config
        self.poses: list[np.ndarray] = []
        self.results: list[RegistrationResult | None] = []
        self._map: deque[np.ndarray] = deque(maxlen=config.local_map_sweeps)
        self._edges: deque[np.ndarray] = deque(maxlen=config.local_map_sweeps)
        self._planes: deque[np.ndarray] = deque(maxlen=config.local_map_sweeps)

    # ----------------------------------------------------------------------------------------------
    def predict(self) -> np.ndarray:
        if not self.poses:
            return np.eye(4)
        if len(self.poses) == 1 or not self.config.constant_velocity:
            return self.poses[-1].copy()
        a, b = self.poses[-2], self.poses[-1]
        return b @ (np.linalg.inv(a) @ b)

    def step(self, sweep) -> OdometryStep:
        """Register one sweep (``(N, 3)`` array or PointCloud in the LiDAR frame); returns its pose and match."""
        t0 = time.perf_counter()
        if self.config.mode == "features":
            pose, res, n = self._step_features(sweep)
        else:
            pose, res, n = self._step_points(sweep)
        self.poses.append(pose)
        self.results.append(res)
        return OdometryStep(pose, res, time.perf_counter() - t0, n)

    def run(self, sweeps) -> np.ndarray:
        """Process an iterable of sweeps; returns their poses ``(n, 4, 4)``."""
        for s in sweeps:
            self.step(s)
        return np.stack(self.poses)

    # ---------------------------------------------------------------------------------------------- points
    def _step_points(self, sweep):
        cfg = self.config
        p, _ = _as_points(sweep)
        p = p[_range_mask(p, cfg.min_range, cfg.max_range)]
        if p.shape[0] < cfg.registration.min_points:
            raise MatchError(f"odometry: sweep {len(self.poses)} has {p.shape[0]} points in range")
        src = voxel_downsample(p, cfg.source_voxel_size)
        mapped = voxel_downsample(p, cfg.map_voxel_size)
        if not self._map:
            pose, res = np.eye(4), None
        else:
            reg = replace(cfg.registration, voxel_size=0.0)
            target_pts = voxel_downsample(np.concatenate(list(self._map)), cfg.map_voxel_size)
            target = prepare_target(target_pts, reg)
            T = self.predict()
            Cp = None
            if reg.method == "gicp":
                Cp = estimate_covariances(src, reg.k_neighbors, reg.gicp_epsilon)
            if cfg.coarse_distance > reg.max_correspondence_distance:
                coarse = replace(reg, max_correspondence_distance=cfg.coarse_distance, max_iterations=10,
                                 kernel_scale=max(reg.kernel_scale, cfg.coarse_distance / 3),
                                 compute_information=False)
                T = register_prepared(src, target, T, coarse, source_covariances=Cp).T
            res = register_prepared(src, target, T, reg, source_covariances=Cp)
            pose = res.T
        self._map.append(transform_points(pose, mapped))
        return pose, res, src.shape[0]

    # ---------------------------------------------------------------------------------------------- features
    def features(self, sweep) -> tuple[np.ndarray, np.ndarray]:
        """Edge and planar points ``(E, 3)``, ``(P, 3)`` of a sweep (needs a ``ring`` field or elevation binning)."""
        cfg = self.config
        p, cloud = _as_points(sweep)
        if cloud is None:
            cloud = PointCloud(p.astype(np.float32))
        keep = _range_mask(p, cfg.min_range, cfg.max_range)
        cloud = cloud[keep]
        f = ring_features(
            cloud, k=5, n_rings=cfg.n_rings, n_azimuth=cfg.n_azimuth, fov=cfg.fov,
            edge_threshold=cfg.edge_threshold, planar_threshold=cfg.planar_threshold, n_sectors=cfg.n_sectors,
            max_edges=cfg.max_edges, max_planar=cfg.max_planar, edge_nms=True,
        )
        xyz = cloud.xyz.astype(np.float64)
        edges = xyz[f.label == FEATURE_EDGE]
        planes = xyz[f.label == FEATURE_PLANAR]
        return edges, planes

    def _step_features(self, sweep):
        cfg = self.config
        edges, planes = self.features(sweep)
        if edges.shape[0] + planes.shape[0] < cfg.registration.min_points:
            raise MatchError(f"odometry: sweep {len(self.poses)} has too few features "
                             f"({edges.shape[0]} edge, {planes.shape[0]} planar)")
        e_src = voxel_downsample(edges, cfg.edge_voxel_size) if edges.shape[0] else edges
        p_src = voxel_downsample(planes, cfg.planar_voxel_size) if planes.shape[0] else planes
        if not self._planes:
            pose, res = np.eye(4), None
        else:
            emap = np.concatenate(list(self._edges))
            pmap = np.concatenate(list(self._planes))
            emap = voxel_downsample(emap, cfg.edge_voxel_size) if emap.shape[0] else emap
            pmap = voxel_downsample(pmap, cfg.planar_voxel_size)
            pose, res = match_features(e_src, p_src, emap, pmap, self.predict(), cfg)
        self._edges.append(transform_points(pose, e_src))
        self._planes.append(transform_points(pose, p_src))
        return pose, res, e_src.shape[0] + p_src.shape[0]


def _pca(neigh: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    mu = neigh.mean(axis=1)
    d = neigh - mu[:, None, :]
    cov = np.matmul(d.transpose(0, 2, 1), d) / neigh.shape[1]
    ev, V = np.linalg.eigh(cov)
    return mu, ev, V


def _feature_rows(ps_e, ps_p, etree, emap, ptree, pmap, cfg):
    """Rows (source index into ``[edges; planes]``, anchor, unit normal): two per edge-to-line match, one per
    planar-to-plane match."""
    rows_i, rows_q, rows_n = [], [], []
    k = cfg.feature_k
    ne = ps_e.shape[0]
    if ne and etree is not None and emap.shape[0] >= k:
        d, idx = etree.query(ps_e, k=k)
        ok = np.flatnonzero(d[:, -1] <= cfg.feature_distance)
        if ok.size:
            mu, ev, V = _pca(emap[idx[ok]])
            line = ev[:, 2] > cfg.line_ratio * np.maximum(ev[:, 1], 1e-12)
            for col in (0, 1):  # the two axes across the line
                rows_i.append(ok[line])
                rows_q.append(mu[line])
                rows_n.append(V[line][:, :, col])
    if ps_p.shape[0] and pmap.shape[0] >= k:
        d, idx = ptree.query(ps_p, k=k)
        ok = np.flatnonzero(d[:, -1] <= cfg.feature_distance)
        if ok.size:
            mu, ev, V = _pca(pmap[idx[ok]])
            flat = ev[:, 0] < cfg.plane_ratio * np.maximum(ev[:, 1], 1e-12)
            rows_i.append(ne + ok[flat])
            rows_q.append(mu[flat])
            rows_n.append(V[flat][:, :, 0])
    if not rows_i:
        return np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3))
    return (np.concatenate(rows_i), np.ascontiguousarray(np.concatenate(rows_q)),
            np.ascontiguousarray(np.concatenate(rows_n)))


def match_features(e_src, p_src, emap, pmap, init, cfg: OdometryConfig) -> tuple[np.ndarray, RegistrationResult]:
    """Eq. 9 of paper 001 as LOAM does it: Gauss–Newton on point-to-line and point-to-plane distances.

    e_src, p_src: edge / planar points of the sweep (LiDAR frame); emap, pmap: map features (world frame);
    init: initial ``T_world_lidar``. Lines and planes are re-fitted every iteration during the first half of
    ``feature_iterations`` and then frozen (so that switching matches cannot make the solution oscillate).
    Returns the pose and a :class:`RegistrationResult` (fitness = fraction of features with an accepted line or
    plane, rmse of their distances).
    """
    reg = cfg.registration
    etree = cKDTree(emap) if emap.shape[0] >= cfg.feature_k else None
    ptree = cKDTree(pmap)
    S = np.concatenate([e_src.reshape(-1, 3), p_src.reshape(-1, 3)])
    T = np.array(init, dtype=np.float64)
    converged = False
    it = 0
    H = None
    n_feat = S.shape[0]
    I = np.zeros(0, np.int64)
    Q = N = np.zeros((0, 3))
    while it < cfg.feature_iterations:
        it += 1
        if it <= max(1, cfg.feature_iterations // 2):
            ps_e = transform_points(T, e_src) if e_src.shape[0] else e_src
            ps_p = transform_points(T, p_src) if p_src.shape[0] else p_src
            I, Q, N = _feature_rows(ps_e, ps_p, etree, emap, ptree, pmap, cfg)
        if I.size < 6:
            break
        P = np.ascontiguousarray(transform_points(T, S[I]))
        r = np.einsum("ij,ij->i", N, P - Q)
        w = robust_weights(r, reg.kernel, reg.kernel_scale)
        H, g, _ = point_to_plane_system(P, Q, N, w)
        xi = -np.linalg.solve(H + 1e-9 * max(np.trace(H), 1e-12) * np.eye(6), g)
        if not np.all(np.isfinite(xi)):
            break
        T = make_transform(exp_so3(xi[:3]), xi[3:]) @ T
        U, _, Vt = np.linalg.svd(T[:3, :3])
        T[:3, :3] = U @ Vt
        if np.linalg.norm(xi[:3]) < reg.rotation_tolerance and np.linalg.norm(xi[3:]) < reg.translation_tolerance:
            converged = True
            break
    r = np.einsum("ij,ij->i", N, transform_points(T, S[I]) - Q) if I.size else np.zeros(0)
    fitness = np.unique(I).size / max(n_feat, 1)
    rmse = float(np.sqrt(np.mean(r**2))) if r.size else float("inf")
    if H is None or fitness < reg.min_fitness:
        converged = False
    return T, RegistrationResult(T, float(fitness), rmse, it, bool(converged), None)


def relative_pose_errors(est: np.ndarray, gt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Relative pose error of each consecutive pair: translation (m) and rotation (deg) of
    ``(gt_i⁻¹ gt_{i+1})⁻¹ (est_i⁻¹ est_{i+1})``. ``est`` and ``gt`` are ``(n, 4, 4)``."""
    est = np.asarray(est, dtype=np.float64)
    gt = np.asarray(gt, dtype=np.float64)
    if est.shape != gt.shape or est.ndim != 3 or est.shape[1:] != (4, 4):
        raise MatchError(f"relative_pose_errors: shapes {est.shape} and {gt.shape} must both be (n, 4, 4)")
    de = np.linalg.inv(est[:-1]) @ est[1:]
    dg = np.linalg.inv(gt[:-1]) @ gt[1:]
    E = np.linalg.inv(dg) @ de
    trans = np.linalg.norm(E[:, :3, 3], axis=1)
    rot = np.degrees([rotation_angle(e) for e in E])
    return trans, np.asarray(rot, dtype=np.float64)
