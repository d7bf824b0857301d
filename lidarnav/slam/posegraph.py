"""A small planar pose graph over GTSAM: Pose2 nodes, odometry / loop edges, robust loop kernels, LM or iSAM2.

Edges store the measured pose of node ``j`` in the frame of node ``i`` and its information matrix (or
covariance), ordered (x, y, theta) as GTSAM's Pose2 tangent. Loop edges can take a robust kernel
(``"huber"``, ``"cauchy"``, ``"dcs"``, ``"gm"`` Geman–McClure, ``"tukey"``) via ``gtsam.noiseModel.Robust``, so
one wrong loop closure is down-weighted instead of pulling the whole map.

Two ways to optimise:

- :meth:`PoseGraph2D.optimize` — batch Levenberg–Marquardt over every node and edge (rebuilds the factor
  graph from the stored edges; cheap for a few thousand nodes);
- :meth:`PoseGraph2D.update_incremental` — iSAM2: only the edges and nodes added since the last call are
  pushed, and iSAM2 relinearises what changed.

Both write the new estimate back into the graph (:meth:`poses`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.geometry import se2_between, se2_log
from lidarnav.io.g2o import G2OGraph2D

KERNELS = ("huber", "cauchy", "dcs", "gm", "tukey")


@dataclass(frozen=True)
class Edge2D:
    i: int
    j: int
    measurement: np.ndarray  # (3,) pose of j in the frame of i
    information: np.ndarray  # (3, 3)
    kind: str = "odometry"  # "odometry" | "loop" | "prior"
    kernel: str | None = None
    kernel_param: float = 1.0


def information_from(cov=None, information=None, sigmas=None) -> np.ndarray:
    """A (3, 3) information matrix from exactly one of: covariance, information, or per-axis sigmas."""
    given = [x is not None for x in (cov, information, sigmas)]
    if sum(given) != 1:
        raise ConfigError("give exactly one of cov, information or sigmas")
    if sigmas is not None:
        s = np.asarray(sigmas, float).reshape(-1)
        if s.shape != (3,) or not np.all(s > 0):
            raise ConfigError(f"sigmas must be 3 positive numbers, got {sigmas!r}")
        return np.diag(1.0 / s**2)
    m = np.asarray(cov if cov is not None else information, float)
    if m.shape != (3, 3) or not np.all(np.isfinite(m)):
        raise ConfigError(f"{'cov' if cov is not None else 'information'} must be a finite (3, 3) matrix")
    m = 0.5 * (m + m.T)
    if np.linalg.eigvalsh(m)[0] <= 0:
        raise ConfigError("covariance / information matrix must be positive definite")
    return np.linalg.inv(m) if cov is not None else m


def _noise(information: np.ndarray, kernel: str | None, param: float):
    import gtsam

    base = gtsam.noiseModel.Gaussian.Information(information)
    if kernel is None:
        return base
    m = gtsam.noiseModel.mEstimator
    est = {
        "huber": m.Huber.Create,
        "cauchy": m.Cauchy.Create,
        "dcs": m.DCS.Create,
        "gm": m.GemanMcClure.Create,
        "tukey": m.Tukey.Create,
    }[kernel](float(param))
    return gtsam.noiseModel.Robust.Create(est, base)


class PoseGraph2D:
    """Planar pose graph. Node keys are non-negative ints; :meth:`poses` returns them in insertion order."""

    def __init__(self) -> None:
        self._keys: list[int] = []
        self._index: dict[int, int] = {}
        self._poses: list[np.ndarray] = []
        self.edges: list[Edge2D] = []
        self._priors: list[tuple[int, np.ndarray, np.ndarray]] = []
        self._isam = None
        self._pending_edges = 0  # edges[: len - pending] are already in iSAM2
        self._pending_priors = 0
        self._pending_nodes: list[int] = []

    # ------------------------------------------------------------------ building
    def __len__(self) -> int:
        return len(self._keys)

    @property
    def keys(self) -> list[int]:
        return list(self._keys)

    def has_node(self, key: int) -> bool:
        return key in self._index

    def add_node(self, key: int, pose) -> None:
        key = int(key)
        if key < 0:
            raise ConfigError(f"node key must be >= 0, got {key}")
        if key in self._index:
            raise ConfigError(f"node {key} already exists")
        p = np.asarray(pose, float).reshape(-1)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ConfigError(f"pose of node {key} must be 3 finite numbers, got {pose!r}")
        self._index[key] = len(self._keys)
        self._keys.append(key)
        self._poses.append(p.copy())
        self._pending_nodes.append(key)

    def add_prior(self, key: int, pose, sigmas=(1e-3, 1e-3, 1e-4)) -> None:
        self._need(key)
        self._priors.append((int(key), np.asarray(pose, float).copy(), information_from(sigmas=sigmas)))
        self._pending_priors += 1

    def _need(self, *keys: int) -> None:
        for k in keys:
            if int(k) not in self._index:
                raise ConfigError(f"node {k} is not in the graph")

    def add_edge(self, i: int, j: int, measurement, *, cov=None, information=None, sigmas=None,
                 kind: str = "odometry", kernel: str | None = None, kernel_param: float = 1.0) -> Edge2D:
        self._need(i, j)
        if kernel is not None and kernel not in KERNELS:
            raise ConfigError(f"kernel must be one of {KERNELS} or None, got {kernel!r}")
        if kernel_param <= 0:
            raise ConfigError(f"kernel_param must be > 0, got {kernel_param}")
        z = np.asarray(measurement, float).reshape(-1)
        if z.shape != (3,) or not np.all(np.isfinite(z)):
            raise ConfigError(f"measurement of edge {i}->{j} must be 3 finite numbers, got {measurement!r}")
        e = Edge2D(int(i), int(j), z.copy(), information_from(cov, information, sigmas), kind, kernel, kernel_param)
        self.edges.append(e)
        self._pending_edges += 1
        return e

    def add_odometry(self, i: int, j: int, measurement, **kw) -> Edge2D:
        return self.add_edge(i, j, measurement, kind="odometry", **kw)

    def add_loop(self, i: int, j: int, measurement, kernel: str | None = "cauchy", kernel_param: float = 1.0,
                 **kw) -> Edge2D:
        return self.add_edge(i, j, measurement, kind="loop", kernel=kernel, kernel_param=kernel_param, **kw)

    # ------------------------------------------------------------------ estimates
    def pose(self, key: int) -> np.ndarray:
        self._need(key)
        return self._poses[self._index[int(key)]].copy()

    def poses(self) -> np.ndarray:
        return np.array(self._poses, float).reshape(-1, 3)

    def set_poses(self, poses: np.ndarray) -> None:
        poses = np.asarray(poses, float)
        if poses.shape != (len(self), 3):
            raise ConfigError(f"set_poses expects ({len(self)}, 3), got {poses.shape}")
        self._poses = [p.copy() for p in poses]

    def edge_errors(self, kinds: tuple[str, ...] | None = None) -> tuple[np.ndarray, list[Edge2D]]:
        """Whitened squared errors eᵀΩe (without kernels) of the edges (optionally of some kinds)."""
        sel = [e for e in self.edges if kinds is None or e.kind in kinds]
        if not sel:
            return np.zeros(0), sel
        P = self.poses()
        ii = np.array([self._index[e.i] for e in sel])
        jj = np.array([self._index[e.j] for e in sel])
        Z = np.array([e.measurement for e in sel])
        Om = np.array([e.information for e in sel])
        r = se2_log(se2_between(Z, se2_between(P[ii], P[jj])))
        return np.einsum("ei,eij,ej->e", r, Om, r), sel

    def chi2(self, kinds: tuple[str, ...] | None = None) -> float:
        return float(self.edge_errors(kinds)[0].sum())

    # ------------------------------------------------------------------ GTSAM
    def _factor(self, e: Edge2D):
        import gtsam

        return gtsam.BetweenFactorPose2(e.i, e.j, gtsam.Pose2(*e.measurement), _noise(e.information, e.kernel,
                                                                                       e.kernel_param))

    def _prior_factor(self, key, pose, info):
        import gtsam

        return gtsam.PriorFactorPose2(key, gtsam.Pose2(*pose), gtsam.noiseModel.Gaussian.Information(info))

    def factor_graph(self):
        """(NonlinearFactorGraph, Values) of the whole graph; the first node is anchored when there is no prior."""
        import gtsam

        fg = gtsam.NonlinearFactorGraph()
        priors = self._priors or ([(self._keys[0], self._poses[0], information_from(sigmas=(1e-6, 1e-6, 1e-6)))]
                                  if self._keys else [])
        for k, p, info in priors:
            fg.add(self._prior_factor(k, p, info))
        for e in self.edges:
            fg.add(self._factor(e))
        vals = gtsam.Values()
        for k, p in zip(self._keys, self._poses, strict=True):
            vals.insert(k, gtsam.Pose2(*p))
        return fg, vals

    def _read_back(self, values) -> None:
        for n, k in enumerate(self._keys):
            p = values.atPose2(k)
            self._poses[n] = np.array([p.x(), p.y(), p.theta()])

    def optimize(self, iterations: int = 100, method: str = "lm") -> dict:
        """Batch optimisation of the whole graph; returns {"chi2_before", "chi2_after", "iterations"}."""
        import gtsam

        if not self._keys:
            return {"chi2_before": 0.0, "chi2_after": 0.0, "iterations": 0}
        fg, vals = self.factor_graph()
        before = 2.0 * fg.error(vals)
        if method == "lm":
            params = gtsam.LevenbergMarquardtParams()
            params.setMaxIterations(int(iterations))
            params.setRelativeErrorTol(1e-7)
            opt = gtsam.LevenbergMarquardtOptimizer(fg, vals, params)
        elif method == "gn":
            params = gtsam.GaussNewtonParams()
            params.setMaxIterations(int(iterations))
            params.setRelativeErrorTol(1e-7)
            opt = gtsam.GaussNewtonOptimizer(fg, vals, params)
        else:
            raise ConfigError(f"method must be 'lm' or 'gn', got {method!r}")
        res = opt.optimize()
        self._read_back(res)
        # batch results supersede iSAM2's state: start it afresh from here on the next incremental call
        self._isam = None
        self._pending_edges = len(self.edges)
        self._pending_priors = len(self._priors)
        self._pending_nodes = list(self._keys)
        return {"chi2_before": float(before), "chi2_after": float(2.0 * fg.error(res)),
                "iterations": int(opt.iterations())}

    def update_incremental(self, extra_iterations: int = 0, relinearize_threshold: float = 0.01) -> None:
        """Push new nodes and edges to iSAM2 and read the estimate back."""
        import gtsam

        if not self._keys:
            return
        fg = gtsam.NonlinearFactorGraph()
        vals = gtsam.Values()
        if self._isam is None:
            p = gtsam.ISAM2Params()
            p.setRelinearizeThreshold(relinearize_threshold)
            p.relinearizeSkip = 1
            self._isam = gtsam.ISAM2(p)
            if not self._priors:
                fg.add(self._prior_factor(self._keys[0], self._poses[0], information_from(sigmas=(1e-6,) * 3)))
        for k, pose, info in self._priors[len(self._priors) - self._pending_priors:]:
            fg.add(self._prior_factor(k, pose, info))
        for e in self.edges[len(self.edges) - self._pending_edges:]:
            fg.add(self._factor(e))
        for k in self._pending_nodes:
            vals.insert(k, gtsam.Pose2(*self._poses[self._index[k]]))
        self._isam.update(fg, vals)
        for _ in range(int(extra_iterations)):
            self._isam.update()
        self._pending_edges = 0
        self._pending_priors = 0
        self._pending_nodes = []
        self._read_back(self._isam.calculateEstimate())

    # ------------------------------------------------------------------ export
    def to_g2o(self) -> G2OGraph2D:
        ids = np.array(self._keys, dtype=np.int64)
        es = [e for e in self.edges]
        return G2OGraph2D(
            ids, self.poses(),
            np.array([e.i for e in es], dtype=np.int64), np.array([e.j for e in es], dtype=np.int64),
            np.array([e.measurement for e in es], float).reshape(-1, 3),
            np.array([e.information for e in es], float).reshape(-1, 3, 3),
            {self._keys[0]} if self._keys else set(),
        )
