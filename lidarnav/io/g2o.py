"""g2o pose-graph files: read, write, χ², and optimisation with GTSAM.

2D graphs (``VERTEX_SE2 id x y theta``, ``EDGE_SE2 i j dx dy dth I11 I12 I13 I22 I23 I33``, ``FIX id ...``) are
read into a :class:`G2OGraph2D`; 3D graphs (``VERTEX_SE3:QUAT id x y z qx qy qz qw``,
``EDGE_SE3:QUAT i j dx dy dz qx qy qz qw`` + 21 upper-triangular information entries) into a
:class:`G2OGraph3D`. Any other tag raises :class:`~lidarnav.errors.LogFileError` naming the tag and line.

Conventions: an edge measurement is the pose of vertex ``j`` expressed in the frame of vertex ``i``; the
information matrix is ordered (x, y, theta) in 2D and (x, y, z, rx, ry, rz) in 3D, as g2o writes them.
The χ² of a 2D graph is Σ eᵀ Ω e with e = Log(z⁻¹ (x_i⁻¹ x_j)) (GTSAM's error, ``kind="log"``, the default)
or g2o's e = toVector(z⁻¹ (x_i⁻¹ x_j)) (``kind="g2o"``: translation and angle without the SE(2) log map);
the two agree to first order.
Files without vertex lines (CSAIL, manhattan, kitti_00) get an initial guess by composing edge
measurements along a breadth-first spanning tree from the smallest vertex id.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lidarnav.errors import ConfigError, LogFileError
from lidarnav.fileio import atomic_write_text
from lidarnav.geometry import se2_between, se2_compose, se2_inverse, se2_log  # noqa: F401 (re-exported)

TAGS_2D = ("VERTEX_SE2", "EDGE_SE2", "FIX")
TAGS_3D = ("VERTEX_SE3:QUAT", "EDGE_SE3:QUAT")


# --------------------------------------------------------------------------------------------- information matrices
def info_from_upper(v) -> np.ndarray:
    """Symmetric (n, n) matrix from its row-major upper triangle (n(n+1)/2 values)."""
    v = np.asarray(v, dtype=float)
    n = int(round((np.sqrt(8 * v.size + 1) - 1) / 2))
    m = np.zeros((n, n))
    m[np.triu_indices(n)] = v
    return m + np.triu(m, 1).T


def upper_from_info(m: np.ndarray) -> np.ndarray:
    return np.asarray(m, dtype=float)[np.triu_indices(m.shape[0])]


# --------------------------------------------------------------------------------------------- graphs
@dataclass
class G2OGraph2D:
    """A planar pose graph. ``ids`` (N,) vertex ids; ``poses`` (N, 3) world poses; edges as parallel arrays."""

    ids: np.ndarray
    poses: np.ndarray
    edge_i: np.ndarray  # (E,) vertex ids
    edge_j: np.ndarray
    measurements: np.ndarray  # (E, 3) pose of j in frame of i
    information: np.ndarray  # (E, 3, 3)
    fixed: set[int] = field(default_factory=set)
    source: str = ""
    had_vertices: bool = True

    @property
    def num_vertices(self) -> int:
        return int(self.ids.shape[0])

    @property
    def num_edges(self) -> int:
        return int(self.edge_i.shape[0])

    def index_of(self) -> dict[int, int]:
        return {int(v): k for k, v in enumerate(self.ids)}

    def edge_index_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """Edge endpoints as row indices into ``poses``."""
        lut = self.index_of()
        ii = np.fromiter((lut[int(v)] for v in self.edge_i), dtype=np.int64, count=self.num_edges)
        jj = np.fromiter((lut[int(v)] for v in self.edge_j), dtype=np.int64, count=self.num_edges)
        return ii, jj

    def with_poses(self, poses: np.ndarray) -> G2OGraph2D:
        return G2OGraph2D(
            self.ids.copy(), np.asarray(poses, float).copy(), self.edge_i, self.edge_j, self.measurements,
            self.information, set(self.fixed), self.source, True,
        )


@dataclass
class G2OGraph3D:
    """A 3D pose graph: poses (N, 7) as x y z qx qy qz qw; information (E, 6, 6) ordered (t, r) as g2o."""

    ids: np.ndarray
    poses: np.ndarray
    edge_i: np.ndarray
    edge_j: np.ndarray
    measurements: np.ndarray  # (E, 7)
    information: np.ndarray  # (E, 6, 6)
    fixed: set[int] = field(default_factory=set)
    source: str = ""

    @property
    def num_vertices(self) -> int:
        return int(self.ids.shape[0])

    @property
    def num_edges(self) -> int:
        return int(self.edge_i.shape[0])


# --------------------------------------------------------------------------------------------- reading
def _floats(path, lineno: int, tag: str, toks: list[str], n: int) -> np.ndarray:
    if len(toks) < n:
        raise LogFileError(path, lineno, f"{tag} needs {n} values, got {len(toks)}")
    try:
        v = np.array([float(t) for t in toks[:n]])
    except ValueError as e:
        raise LogFileError(path, lineno, f"{tag}: not a number ({e})") from None
    if not np.all(np.isfinite(v)):
        raise LogFileError(path, lineno, f"{tag}: non-finite value")
    return v


def _int(path, lineno: int, tag: str, tok: str) -> int:
    try:
        v = int(tok)
    except ValueError:
        raise LogFileError(path, lineno, f"{tag}: vertex id {tok!r} is not an integer") from None
    if not -(2**63) <= v < 2**63:
        raise LogFileError(path, lineno, f"{tag}: vertex id {tok!r} does not fit in 64 bits")
    return v


def read_g2o(path) -> G2OGraph2D | G2OGraph3D:
    """Read a 2D or 3D g2o file (dimension from the tags it contains; mixing them is an error)."""
    path = Path(path)
    if not path.is_file():
        raise LogFileError(path, 0, "file not found")
    verts: dict[int, np.ndarray] = {}
    ei: list[int] = []
    ej: list[int] = []
    meas: list[np.ndarray] = []
    infos: list[np.ndarray] = []
    fixed: set[int] = set()
    edge_lines: list[int] = []
    dim = 0
    with open(path, encoding="utf-8", errors="replace") as f:
        for lineno, line in enumerate(f, 1):
            toks = line.split()
            if not toks or toks[0].startswith("#"):
                continue
            tag = toks[0]
            if tag in ("VERTEX_SE2", "EDGE_SE2"):
                d = 2
            elif tag in TAGS_3D:
                d = 3
            elif tag == "FIX":
                for t in toks[1:]:
                    fixed.add(_int(path, lineno, tag, t))
                continue
            else:
                raise LogFileError(path, lineno, f"unknown tag {tag!r} (known: {', '.join(TAGS_2D + TAGS_3D)})")
            if dim and d != dim:
                raise LogFileError(path, lineno, f"tag {tag!r} mixes {d}D with the {dim}D graph above")
            dim = d
            if tag == "VERTEX_SE2" or tag == "VERTEX_SE3:QUAT":
                n = 3 if d == 2 else 7
                if len(toks) < 2 + n:
                    raise LogFileError(path, lineno, f"{tag} needs id + {n} values, got {len(toks) - 1} fields")
                vid = _int(path, lineno, tag, toks[1])
                if vid in verts:
                    raise LogFileError(path, lineno, f"{tag}: duplicate vertex id {vid}")
                verts[vid] = _floats(path, lineno, tag, toks[2:], n)
            else:
                n, ni = (3, 6) if d == 2 else (7, 21)
                if len(toks) < 3 + n + ni:
                    raise LogFileError(
                        path, lineno, f"{tag} needs i j + {n} measurement + {ni} information values, "
                        f"got {len(toks) - 1} fields")
                ei.append(_int(path, lineno, tag, toks[1]))
                ej.append(_int(path, lineno, tag, toks[2]))
                vals = _floats(path, lineno, tag, toks[3:], n + ni)
                meas.append(vals[:n])
                infos.append(info_from_upper(vals[n:]))
                edge_lines.append(lineno)
    if not ei and not verts:
        raise LogFileError(path, 0, "no vertices or edges")
    n = 3 if dim == 2 else 7
    edge_i = np.array(ei, dtype=np.int64)
    edge_j = np.array(ej, dtype=np.int64)
    measurements = np.array(meas, dtype=float).reshape(-1, n)
    information = np.array(infos, dtype=float).reshape(-1, n if dim == 2 else 6, n if dim == 2 else 6)
    if len(infos):
        bad = np.nonzero(np.linalg.eigvalsh(information)[:, 0] <= 0.0)[0]
        if bad.size:
            raise LogFileError(path, edge_lines[bad[0]], "edge information matrix is not positive definite")
    if dim == 3:
        ids = np.array(sorted(verts), dtype=np.int64)
        missing = (set(ei) | set(ej)) - set(verts)
        if missing:
            raise LogFileError(path, 0, f"edges reference {len(missing)} vertices without VERTEX_SE3:QUAT lines")
        poses = np.array([verts[int(k)] for k in ids]).reshape(-1, 7)
        return G2OGraph3D(ids, poses, edge_i, edge_j, measurements, information, fixed, str(path))
    had_vertices = bool(verts)
    all_ids = sorted(set(verts) | set(ei) | set(ej))
    ids = np.array(all_ids, dtype=np.int64)
    if had_vertices:
        missing = set(all_ids) - set(verts)
        if missing:
            raise LogFileError(path, 0, f"edges reference vertices without VERTEX_SE2 lines, e.g. {min(missing)}")
        poses = np.array([verts[k] for k in all_ids]).reshape(-1, 3)
    else:
        poses = spanning_tree_guess(ids, edge_i, edge_j, measurements)
    return G2OGraph2D(ids, poses, edge_i, edge_j, measurements, information, fixed, str(path), had_vertices)


def spanning_tree_guess(ids, edge_i, edge_j, measurements) -> np.ndarray:
    """Initial poses by composing measurements along a BFS tree from the smallest id (others start at 0)."""
    lut = {int(v): k for k, v in enumerate(ids)}
    adj: list[list[tuple[int, int, bool]]] = [[] for _ in ids]
    for e, (a, b) in enumerate(zip(edge_i, edge_j, strict=True)):
        adj[lut[int(a)]].append((lut[int(b)], e, True))
        adj[lut[int(b)]].append((lut[int(a)], e, False))
    poses = np.zeros((len(ids), 3))
    seen = np.zeros(len(ids), dtype=bool)
    for root in range(len(ids)):
        if seen[root]:
            continue
        seen[root] = True
        q = deque([root])
        while q:
            u = q.popleft()
            for v, e, forward in adj[u]:
                if seen[v]:
                    continue
                z = measurements[e] if forward else se2_inverse(measurements[e])
                poses[v] = se2_compose(poses[u], z)
                seen[v] = True
                q.append(v)
    return poses


# --------------------------------------------------------------------------------------------- writing
def format_g2o(graph: G2OGraph2D) -> str:
    vz = zip(graph.ids, graph.poses, strict=True)
    lines = [f"VERTEX_SE2 {int(v)} {p[0]:.9g} {p[1]:.9g} {p[2]:.9g}" for v, p in vz]
    for a, b, z, info in zip(graph.edge_i, graph.edge_j, graph.measurements, graph.information, strict=True):
        u = " ".join(f"{x:.9g}" for x in upper_from_info(info))
        lines.append(f"EDGE_SE2 {int(a)} {int(b)} {z[0]:.9g} {z[1]:.9g} {z[2]:.9g} {u}")
    if graph.fixed:
        lines.append("FIX " + " ".join(str(int(v)) for v in sorted(graph.fixed)))
    return "\n".join(lines) + "\n"


def write_g2o(path, graph: G2OGraph2D) -> Path:
    """Write a 2D graph (vertices, edges, FIX) atomically."""
    if not isinstance(graph, G2OGraph2D):
        raise ConfigError("write_g2o writes 2D graphs (G2OGraph2D) only")
    return atomic_write_text(path, format_g2o(graph))


# --------------------------------------------------------------------------------------------- χ²
def edge_errors(graph: G2OGraph2D, poses: np.ndarray | None = None, kind: str = "log") -> np.ndarray:
    """(E, 3) residuals of every edge at ``poses`` (default: the graph's own)."""
    poses = graph.poses if poses is None else np.asarray(poses, float)
    ii, jj = graph.edge_index_arrays()
    d = se2_between(graph.measurements, se2_between(poses[ii], poses[jj]))
    if kind == "log":
        return se2_log(d)
    if kind == "g2o":
        return d
    raise ConfigError(f"chi2 kind must be 'log' or 'g2o', got {kind!r}")


def chi2(graph: G2OGraph2D, poses: np.ndarray | None = None, kind: str = "log") -> float:
    """Σ eᵀ Ω e over all edges."""
    e = edge_errors(graph, poses, kind)
    return float(np.einsum("ei,eij,ej->", e, graph.information, e))


# --------------------------------------------------------------------------------------------- optimisation
@dataclass
class OptimizeReport:
    chi2_before: float
    chi2_after: float
    iterations: int
    time_s: float
    vertices: int
    edges: int
    method: str

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def _gtsam_2d(graph: G2OGraph2D, poses: np.ndarray):
    import gtsam

    fg = gtsam.NonlinearFactorGraph()
    for a, b, z, info in zip(graph.edge_i, graph.edge_j, graph.measurements, graph.information, strict=True):
        fg.add(gtsam.BetweenFactorPose2(int(a), int(b), gtsam.Pose2(*z), gtsam.noiseModel.Gaussian.Information(info)))
    anchors = sorted(graph.fixed & {int(v) for v in graph.ids}) or [int(graph.ids[0])]
    lut = graph.index_of()
    prior = gtsam.noiseModel.Isotropic.Sigma(3, 1e-6)
    for v in anchors:
        fg.add(gtsam.PriorFactorPose2(v, gtsam.Pose2(*poses[lut[v]]), prior))
    values = gtsam.Values()
    for v, p in zip(graph.ids, poses, strict=True):
        values.insert(int(v), gtsam.Pose2(*p))
    return fg, values


def optimize_g2o(
    graph: G2OGraph2D | G2OGraph3D, iterations: int = 100, method: str = "lm", kind: str = "log"
) -> tuple[G2OGraph2D | G2OGraph3D, OptimizeReport]:
    """Optimise with GTSAM (``method`` "lm" Levenberg–Marquardt or "gn" Gauss–Newton).

    Returns the graph with optimised poses and a report with χ² before/after (2D: our :func:`chi2`; 3D: twice
    GTSAM's factor-graph error without the gauge prior).
    """
    import gtsam

    if iterations < 1:
        raise ConfigError(f"iterations must be >= 1, got {iterations}")
    if method not in ("lm", "gn"):
        raise ConfigError(f"method must be 'lm' or 'gn', got {method!r}")
    t0 = time.perf_counter()
    if isinstance(graph, G2OGraph3D):
        fg, values, edges_only = _gtsam_3d(graph)
        before = 2.0 * edges_only.error(values)
    else:
        fg, values = _gtsam_2d(graph, graph.poses)
        before = chi2(graph, kind=kind)
    if method == "lm":
        params = gtsam.LevenbergMarquardtParams()
        params.setMaxIterations(iterations)
        params.setRelativeErrorTol(1e-9)
        params.setAbsoluteErrorTol(1e-9)
        opt = gtsam.LevenbergMarquardtOptimizer(fg, values, params)
    else:
        params = gtsam.GaussNewtonParams()
        params.setMaxIterations(iterations)
        params.setRelativeErrorTol(1e-9)
        params.setAbsoluteErrorTol(1e-9)
        opt = gtsam.GaussNewtonOptimizer(fg, values, params)
    result = opt.optimize()
    its = int(opt.iterations())
    if isinstance(graph, G2OGraph3D):
        after = 2.0 * edges_only.error(result)
        poses = np.zeros_like(graph.poses)
        for k, v in enumerate(graph.ids):
            p = result.atPose3(int(v))
            q = p.rotation().toQuaternion()
            poses[k] = [*p.translation(), q.x(), q.y(), q.z(), q.w()]
        out = G2OGraph3D(graph.ids, poses, graph.edge_i, graph.edge_j, graph.measurements, graph.information,
                         set(graph.fixed), graph.source)
    else:
        poses = np.array([[(p := result.atPose2(int(v))).x(), p.y(), p.theta()] for v in graph.ids]).reshape(-1, 3)
        out = graph.with_poses(poses)
        after = chi2(out, kind=kind)
    rep = OptimizeReport(float(before), float(after), its, time.perf_counter() - t0, graph.num_vertices,
                         graph.num_edges, method)
    return out, rep


def _pose3(v) -> object:
    import gtsam

    x, y, z, qx, qy, qz, qw = v
    return gtsam.Pose3(gtsam.Rot3.Quaternion(qw, qx, qy, qz), np.array([x, y, z]))


def _gtsam_3d(graph: G2OGraph3D):
    import gtsam

    fg = gtsam.NonlinearFactorGraph()
    edges_only = gtsam.NonlinearFactorGraph()
    perm = np.array([3, 4, 5, 0, 1, 2])  # g2o (t, r) → GTSAM Pose3 tangent (r, t)
    for a, b, z, info in zip(graph.edge_i, graph.edge_j, graph.measurements, graph.information, strict=True):
        f = gtsam.BetweenFactorPose3(int(a), int(b), _pose3(z), gtsam.noiseModel.Gaussian.Information(
            info[np.ix_(perm, perm)]))
        fg.add(f)
        edges_only.add(f)
    lut = {int(v): k for k, v in enumerate(graph.ids)}
    anchors = sorted(graph.fixed & set(lut)) or [int(graph.ids[0])]
    for v in anchors:
        fg.add(gtsam.PriorFactorPose3(v, _pose3(graph.poses[lut[v]]), gtsam.noiseModel.Isotropic.Sigma(6, 1e-6)))
    values = gtsam.Values()
    for v, p in zip(graph.ids, graph.poses, strict=True):
        values.insert(int(v), _pose3(p))
    return fg, values, edges_only
