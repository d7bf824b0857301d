"""A 3D pose graph over GTSAM: Pose3 nodes, odometry and loop-closure ``BetweenFactorPose3`` edges, LM.

Poses are 4x4 homogeneous matrices ``T_world_node``; an edge (i, j, T_ij) says node j seen from node i is
``T_ij = T_i^-1 T_j``. Uncertainty is given either as six standard deviations or as a 6x6 information
matrix, both in GTSAM's ``Pose3`` tangent order ``(rx, ry, rz, tx, ty, tz)`` (rad, m) — the order
:mod:`lidarnav.slam.icp3d` reports its ``information`` in. Loop edges are wrapped in a robust kernel
(``gtsam.noiseModel.Robust``: Huber, Cauchy, DCS, Geman–McClure or Tukey), so a false loop closure is
down-weighted instead of bending the whole trajectory (paper 003 §2.1: loop closures with GTSAM).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import gtsam
import numpy as np

from lidarnav.errors import ConfigError, MatchError

KERNELS = ("none", "huber", "cauchy", "dcs", "gm", "tukey")


@dataclass(frozen=True)
class PoseGraph3DConfig:
    """loop_kernel / loop_kernel_scale: robust kernel of loop edges (scale on the whitened error).
    prior_sigmas: of the anchor on the first node. max_iterations / relative_tolerance: Levenberg–Marquardt."""

    loop_kernel: str = "dcs"
    loop_kernel_scale: float = 1.0
    prior_sigmas: tuple[float, ...] = (1e-4, 1e-4, 1e-4, 1e-4, 1e-4, 1e-4)
    max_iterations: int = 100
    relative_tolerance: float = 1e-6

    def __post_init__(self) -> None:
        if self.loop_kernel not in KERNELS:
            raise ConfigError(f"PoseGraph3DConfig.loop_kernel must be one of {KERNELS}, got {self.loop_kernel!r}")
        if not (math.isfinite(self.loop_kernel_scale) and self.loop_kernel_scale > 0):
            raise ConfigError(f"PoseGraph3DConfig.loop_kernel_scale must be > 0, got {self.loop_kernel_scale}")
        _sigmas(self.prior_sigmas, "PoseGraph3DConfig.prior_sigmas")
        if self.max_iterations < 1 or not self.relative_tolerance > 0:
            raise ConfigError("PoseGraph3DConfig needs max_iterations >= 1 and relative_tolerance > 0")


@dataclass(frozen=True)
class Edge3D:
    i: int
    j: int
    T: np.ndarray  # (4, 4) pose of j in the frame of i
    information: np.ndarray  # (6, 6), GTSAM Pose3 tangent order
    kind: str = "odometry"  # "odometry" | "loop"


@dataclass
class OptimizeResult:
    poses: dict[int, np.ndarray]
    initial_error: float
    final_error: float
    iterations: int
    loop_weights: dict[tuple[int, int], float] = field(default_factory=dict)  # robust weight of each loop edge


def _sigmas(s, name: str) -> np.ndarray:
    a = np.asarray(s, float)
    if a.shape != (6,) or not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise ConfigError(f"{name} must be six finite values > 0 (rx, ry, rz, tx, ty, tz), got {s!r}")
    return a


def _check_T(T, what: str) -> np.ndarray:
    T = np.asarray(T, float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise MatchError(f"{what} must be a finite 4x4 transform, got shape {T.shape}")
    R = T[:3, :3]
    if np.abs(R.T @ R - np.eye(3)).max() > 1e-4 or abs(np.linalg.det(R) - 1.0) > 1e-4:
        raise MatchError(f"{what} has a rotation block that is not a rotation")
    return T


def _pose3(T: np.ndarray) -> gtsam.Pose3:
    u, _, vt = np.linalg.svd(T[:3, :3])  # re-orthonormalise: GTSAM wants an exact rotation
    R = u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt
    return gtsam.Pose3(gtsam.Rot3(R), np.asarray(T[:3, 3], float))


def information_from(sigmas=None, information=None) -> np.ndarray:
    if (sigmas is None) == (information is None):
        raise ConfigError("give exactly one of sigmas or information")
    if sigmas is not None:
        return np.diag(1.0 / _sigmas(sigmas, "sigmas") ** 2)
    info = np.asarray(information, float)
    if info.shape != (6, 6) or not np.all(np.isfinite(info)):
        raise ConfigError(f"information must be a finite 6x6 matrix, got shape {info.shape}")
    info = 0.5 * (info + info.T)
    if np.linalg.eigvalsh(info).min() <= 0:
        raise ConfigError("information matrix must be positive definite")
    return info


class PoseGraph3D:
    """``add_node(key, T)``, ``add_odometry(i, j, T_ij, sigmas=...)``, ``add_loop(...)``, then ``optimize()``."""

    def __init__(self, config: PoseGraph3DConfig | None = None) -> None:
        self.config = config or PoseGraph3DConfig()
        self.nodes: dict[int, np.ndarray] = {}
        self.edges: list[Edge3D] = []

    def __len__(self) -> int:
        return len(self.nodes)

    def add_node(self, key: int, T) -> None:
        self.nodes[int(key)] = _check_T(T, f"node {key}").copy()

    def _edge(self, i, j, T, sigmas, information, kind) -> Edge3D:
        for k in (i, j):
            if int(k) not in self.nodes:
                raise MatchError(f"{kind} edge ({i}, {j}): node {k} was not added")
        if int(i) == int(j):
            raise MatchError(f"{kind} edge ({i}, {j}) joins a node to itself")
        e = Edge3D(int(i), int(j), _check_T(T, f"{kind} edge ({i}, {j})").copy(),
                   information_from(sigmas, information), kind)
        self.edges.append(e)
        return e

    def add_odometry(self, i: int, j: int, T_ij, *, sigmas=None, information=None) -> Edge3D:
        return self._edge(i, j, T_ij, sigmas, information, "odometry")

    def add_loop(self, i: int, j: int, T_ij, *, sigmas=None, information=None) -> Edge3D:
        return self._edge(i, j, T_ij, sigmas, information, "loop")

    @property
    def loops(self) -> list[Edge3D]:
        return [e for e in self.edges if e.kind == "loop"]

    def _noise(self, e: Edge3D, kernel: str):
        base = gtsam.noiseModel.Gaussian.Information(e.information)
        if e.kind != "loop" or kernel == "none":
            return base
        M = gtsam.noiseModel.mEstimator
        est = {
            "huber": M.Huber,
            "cauchy": M.Cauchy,
            "dcs": M.DCS,
            "gm": M.GemanMcClure,
            "tukey": M.Tukey,
        }[kernel].Create(self.config.loop_kernel_scale)
        return gtsam.noiseModel.Robust.Create(est, base)

    def _solve(self, values, kernel: str):
        graph = gtsam.NonlinearFactorGraph()
        first = min(self.nodes)
        prior = gtsam.noiseModel.Diagonal.Sigmas(np.asarray(self.config.prior_sigmas, float))
        graph.add(gtsam.PriorFactorPose3(first, _pose3(self.nodes[first]), prior))
        loop_factors = []
        for e in self.edges:
            f = gtsam.BetweenFactorPose3(e.i, e.j, _pose3(e.T), self._noise(e, kernel))
            graph.add(f)
            if e.kind == "loop":
                loop_factors.append((e, f))
        params = gtsam.LevenbergMarquardtParams()
        params.setMaxIterations(self.config.max_iterations)
        params.setRelativeErrorTol(self.config.relative_tolerance)
        opt = gtsam.LevenbergMarquardtOptimizer(graph, values, params)
        e0 = float(graph.error(values))
        result = opt.optimize()
        return result, e0, float(graph.error(result)), int(opt.iterations()), loop_factors

    def optimize(self) -> OptimizeResult:
        """Batch Levenberg–Marquardt from the stored node poses; the first node is anchored by a prior.

        With a redescending loop kernel (Cauchy, DCS, Geman–McClure, Tukey) a first pass uses Huber (convex, so
        loops whose error is large only because of accumulated drift still pull the graph into the right
        basin), a second pass the chosen kernel from there (outliers lose their weight). Writes the optimised
        poses back into ``nodes``."""
        if not self.nodes:
            raise MatchError("pose graph has no nodes")
        values = gtsam.Values()
        for k, T in self.nodes.items():
            values.insert(k, _pose3(T))
        kernel = self.config.loop_kernel
        iterations = 0
        e_init = None
        if kernel in ("cauchy", "dcs", "gm", "tukey") and self.loops:
            values, e_init, _, iterations, _ = self._solve(values, "huber")
        result, e0, e1, it, loop_factors = self._solve(values, kernel)
        if e_init is None:
            e_init = e0
        for k in self.nodes:
            self.nodes[k] = result.atPose3(k).matrix()
        sc = self.config.loop_kernel_scale
        weights = {(e.i, e.j): _robust_weight(f, result, e, kernel, sc) for e, f in loop_factors}
        return OptimizeResult(dict(self.nodes), e_init, e1, iterations + it, weights)


def robust_weight(r: float, kernel: str, k: float) -> float:
    """IRLS weight of a residual of whitened norm ``r`` under ``kernel`` with scale ``k`` (1 = fully trusted)."""
    if kernel == "none":
        return 1.0
    if kernel == "huber":
        return 1.0 if r <= k else k / r
    if kernel == "cauchy":
        return 1.0 / (1.0 + (r / k) ** 2)
    if kernel == "gm":
        return k**4 / (k * k + r * r) ** 2
    if kernel == "tukey":
        return (1.0 - (r / k) ** 2) ** 2 if r < k else 0.0
    if kernel == "dcs":
        return min(1.0, 2.0 * k / (k + r * r)) ** 2
    raise ConfigError(f"unknown kernel {kernel!r}")


def _robust_weight(factor, values, e: Edge3D, kernel: str, scale: float) -> float:
    err = np.asarray(factor.unwhitenedError(values), float)
    return robust_weight(float(np.sqrt(err @ e.information @ err)), kernel, scale)


def relative(Ti: np.ndarray, Tj: np.ndarray) -> np.ndarray:
    """``T_i^-1 T_j`` for rigid 4x4 transforms."""
    Ri, ti = Ti[:3, :3], Ti[:3, 3]
    out = np.eye(4)
    out[:3, :3] = Ri.T @ Tj[:3, :3]
    out[:3, 3] = Ri.T @ (Tj[:3, 3] - ti)
    return out


def se2_to_T(x: float, y: float, theta: float, z: float = 0.0) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = [x, y, z]
    return T
