"""The distortion fitness that selects the IMU correction parameters of deskew (paper 001, §3.4, eq. 4).

The robot deskews each sweep with the twist its sensors report at the sweep's stamp: speed ``v`` from the wheel
odometry and yaw rate from the gyro, and moves sweep to sweep by pre-integrating the same readings. The gyro is
uncalibrated: it reads ``ω_meas = (1 + k) (ω + b) + noise`` on a clock that is ``δ`` ahead of the LiDAR's. The
correction parameters are ``x = (b, k, δ)`` — gyro z bias (rad/s), gyro scale error (1), IMU-to-LiDAR time offset
(s) — and the corrected yaw rate at LiDAR time ``t`` is ``ω̂(t) = ω_meas(stamp = t + δ) / (1 + k) − b``
(piecewise-linear in the IMU's own samples).

**Fitness** ``Ds(x)`` (what BD-GOA minimises): over consecutive sweep pairs (k−1, k),

1. deskew both sweeps with ``(v, ω̂)`` at their stamps (the planar case of :func:`lidarnav.perception.deskew.deskew`,
   one rigid transform per LiDAR column; ``column_step`` thins the columns, 2 by default);
2. move sweep k into the sensor frame of sweep k−1 with the pose pre-integrated from ``(v, ω̂)`` between the stamps;
3. project its points on steep surfaces (every ``stride``-th) into the organised grid of the corrected sweep k−1 (ring ×
   azimuth column, the point closest to the sensor kept per cell, normals from the grid neighbours' cross
   product: projective association, no k-d tree), take the nearest grid point within ±``window`` columns and ±1
   ring and the point-to-plane distance ``|n · (q − p)|``;
4. truncate each distance at ``cap`` (a point with no neighbour within ``gate``, or no normal, counts ``cap``), so a
   candidate cannot win by pushing points out of view, and average over every point of every pair (metres).

Wrong parameters bend the straight walls of each corrected sweep and misplace it against the previous one, so
the residual grows with the parameter error; at the true parameters what is left is range noise, the grid's
discretisation and the gyro and wheel noise. Only sensor data enter the fitness; ground truth is used only by the
evaluation (:func:`distortion_error`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.perception.deskew import mount_matrix
from lidarnav.pointcloud import PointCloud

#: default search box of (gyro bias rad/s, gyro scale error, time offset s)
PARAM_NAMES = ("gyro_bias", "gyro_scale", "time_offset")
DEFAULT_BOUNDS = ((-0.1, 0.1), (-0.1, 0.1), (-0.05, 0.05))


@dataclass(frozen=True)
class DeskewSequence:
    """What the robot recorded: consecutive LiDAR sweeps (``t`` field, stamps on the LiDAR clock), gyro z readings
    on the IMU's clock, wheel-odometry speeds on the LiDAR clock, and the LiDAR's mount and ring elevations."""

    clouds: tuple[PointCloud, ...]
    imu_stamps: np.ndarray  # (M,) s, IMU clock
    gyro_z: np.ndarray  # (M,) rad/s as measured
    odo_times: np.ndarray  # (K,) s, LiDAR clock
    odo_v: np.ndarray  # (K,) m/s from the wheels
    mount: tuple[float, float, float, float]  # x, y, z, yaw of the LiDAR on the base
    elevations: np.ndarray  # (R,) rad, ring 0 the lowest
    n_azimuth: int
    sweep_period: float = 0.1

    def __post_init__(self) -> None:
        if len(self.clouds) < 2:
            raise ConfigError(f"a deskew sequence needs at least 2 sweeps, got {len(self.clouds)}")
        for name in ("imu_stamps", "gyro_z", "odo_times", "odo_v", "elevations"):
            a = np.asarray(getattr(self, name), dtype=np.float64)
            if a.ndim != 1 or a.size < 2 or not np.all(np.isfinite(a)):
                raise ConfigError(f"DeskewSequence.{name} must be a finite 1D array of >= 2 values")
        if self.imu_stamps.shape != self.gyro_z.shape or self.odo_times.shape != self.odo_v.shape:
            raise ConfigError("DeskewSequence: IMU stamps / gyro and odometry times / speeds must have equal lengths")
        if np.any(np.diff(self.imu_stamps) <= 0) or np.any(np.diff(self.odo_times) <= 0):
            raise ConfigError("DeskewSequence: IMU stamps and odometry times must be strictly increasing")
        for i, c in enumerate(self.clouds):
            if "t" not in c.fields or "ring" not in c.fields:
                raise ConfigError(f"DeskewSequence.clouds[{i}] needs the per-point fields 't' and 'ring'")

    @property
    def stamps(self) -> np.ndarray:
        return np.array([c.stamp for c in self.clouds])


def check_params(x) -> np.ndarray:
    p = np.asarray(x, dtype=np.float64).ravel()
    if p.shape != (3,) or not np.all(np.isfinite(p)) or p[1] <= -0.5:
        raise ConfigError(f"deskew parameters must be finite (gyro_bias, gyro_scale > -0.5, time_offset), got {x!r}")
    return p


def yaw_rate(seq: DeskewSequence, x, t) -> np.ndarray:
    """The corrected yaw rate ω̂ at LiDAR times ``t``: ω_meas(t + δ) / (1 + k) − b."""
    b, k, d = check_params(x)
    return np.interp(np.asarray(t, dtype=np.float64) + d, seq.imu_stamps, seq.gyro_z) / (1.0 + k) - b


def twists(seq: DeskewSequence, x) -> np.ndarray:
    """(S, 2) deskew twists (v, ω̂) at the sweep stamps."""
    st = seq.stamps
    return np.column_stack([np.interp(st, seq.odo_times, seq.odo_v), yaw_rate(seq, x, st)])


def relative_poses(seq: DeskewSequence, x, substeps: int = 20) -> np.ndarray:
    """(S − 1, 3) planar base motion [dx, dy, dθ] from sweep k−1 to sweep k, expressed in the base frame at k−1,
    pre-integrated from (v, ω̂) on a grid of ``substeps`` per interval (midpoint rule)."""
    st = seq.stamps
    u = np.linspace(0.0, 1.0, substeps + 1)
    t = st[:-1, None] + (st[1:] - st[:-1])[:, None] * u[None, :]  # (S - 1, substeps + 1)
    tm = 0.5 * (t[:, 1:] + t[:, :-1])
    dt = np.diff(t, axis=1)
    w = yaw_rate(seq, x, tm.ravel()).reshape(tm.shape)
    v = np.interp(tm.ravel(), seq.odo_times, seq.odo_v).reshape(tm.shape)
    th = np.cumsum(w * dt, axis=1)
    mid = th - 0.5 * w * dt
    return np.column_stack([np.sum(v * dt * np.cos(mid), axis=1), np.sum(v * dt * np.sin(mid), axis=1), th[:, -1]])


def _planar4(p) -> np.ndarray:
    c, s = math.cos(p[2]), math.sin(p[2])
    return np.array([[c, -s, 0.0, p[0]], [s, c, 0.0, p[1]], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


@nb.njit(cache=True, inline="always")
def _column_transform(t, t_ref, v, w, m, minv, A):
    """A (3x4) = M⁻¹ · exp((t − t_ref) [v, 0, ω]) · M."""
    dt = t - t_ref
    th = w * dt
    c, s = math.cos(th), math.sin(th)
    if abs(w) > 1e-9:
        ex, ey = v / w * s, v / w * (1.0 - c)
    else:
        ex, ey = v * dt, 0.0
    for r in range(3):
        e0 = minv[r, 0] * c + minv[r, 1] * s
        e1 = -minv[r, 0] * s + minv[r, 1] * c
        e2 = minv[r, 2]
        e3 = minv[r, 0] * ex + minv[r, 1] * ey + minv[r, 3]
        for j in range(4):
            A[r, j] = e0 * m[0, j] + e1 * m[1, j] + e2 * m[2, j]
        A[r, 3] += e3


@nb.njit(cache=True)
def _deskew_into_grid(xyz, tt, nrm, nok, ring, t_ref, v, w, m, minv, grid, best, gnormals, gok):
    """Deskew a sweep (planar twist) straight into its (R, A) grid: the closest point per (ring, azimuth column)
    cell, with its normal (the raw sweep's grid normal turned with the point's column)."""
    R, n_az = best.shape
    for r in range(R):
        for c in range(n_az):
            best[r, c] = np.inf
            gok[r, c] = False
    step = 2.0 * math.pi / n_az
    A = np.empty((3, 4))
    last = np.nan
    for i in range(xyz.shape[0]):
        if tt[i] != last:
            last = tt[i]
            _column_transform(last, t_ref, v, w, m, minv, A)
        px, py, pz = xyz[i, 0], xyz[i, 1], xyz[i, 2]
        x = A[0, 0] * px + A[0, 1] * py + A[0, 2] * pz + A[0, 3]
        y = A[1, 0] * px + A[1, 1] * py + A[1, 2] * pz + A[1, 3]
        z = A[2, 0] * px + A[2, 1] * py + A[2, 2] * pz + A[2, 3]
        d = x * x + y * y + z * z
        if not math.isfinite(d):
            continue
        c = int(math.floor((math.atan2(y, x) + math.pi) / step + 0.5)) % n_az
        r = ring[i]
        if d < best[r, c]:
            best[r, c] = d
            grid[r, c, 0], grid[r, c, 1], grid[r, c, 2] = x, y, z
            gok[r, c] = nok[i]
            for j in range(3):
                gnormals[r, c, j] = A[j, 0] * nrm[i, 0] + A[j, 1] * nrm[i, 1] + A[j, 2] * nrm[i, 2]


@nb.njit(cache=True)
def _deskew_planar(xyz, tt, t_ref, v, w, m, minv, out):
    """deskew's twist kernel for a planar twist (v, ω), one transform per distinct time stamp (LiDAR column)."""
    A = np.empty((3, 4))
    last = np.nan
    for i in range(xyz.shape[0]):
        if tt[i] != last:
            last = tt[i]
            _column_transform(last, t_ref, v, w, m, minv, A)
        px, py, pz = xyz[i, 0], xyz[i, 1], xyz[i, 2]
        for r in range(3):
            out[i, r] = A[r, 0] * px + A[r, 1] * py + A[r, 2] * pz + A[r, 3]


@nb.njit(cache=True)
def _grid(xyz, ring, n_rings, n_az, grid, best):
    """Scatter points into an (R, A) grid by (ring, azimuth column); the closest point per cell wins."""
    for r in range(n_rings):
        for c in range(n_az):
            best[r, c] = np.inf
    step = 2.0 * math.pi / n_az
    for i in range(xyz.shape[0]):
        x, y, z = xyz[i, 0], xyz[i, 1], xyz[i, 2]
        d = x * x + y * y + z * z
        if not math.isfinite(d):
            continue
        c = int(math.floor((math.atan2(y, x) + math.pi) / step + 0.5)) % n_az
        r = ring[i]
        if d < best[r, c]:
            best[r, c] = d
            grid[r, c, 0], grid[r, c, 1], grid[r, c, 2] = x, y, z


@nb.njit(cache=True, inline="always")
def _tangent(grid, best, r0, c0, r1, c1, gate, out):
    if not (math.isfinite(best[r0, c0]) and math.isfinite(best[r1, c1])):
        return False
    for j in range(3):
        out[j] = grid[r1, c1, j] - grid[r0, c0, j]
    return out[0] * out[0] + out[1] * out[1] + out[2] * out[2] < gate * gate


@nb.njit(cache=True)
def _normals(grid, best, normals, ok):
    """Normals from the cross product of the horizontal and vertical grid tangents (central, else one-sided
    differences), neighbours farther than a range-dependent gate rejected."""
    R, A = best.shape
    h = np.empty(3)
    v = np.empty(3)
    for r in range(R):
        for c in range(A):
            ok[r, c] = False
            if not math.isfinite(best[r, c]):
                continue
            rng = math.sqrt(best[r, c])
            hg = 0.1 + 0.03 * rng
            vg = 0.3 + 0.1 * rng
            cl, cr = (c - 1) % A, (c + 1) % A
            if not (
                _tangent(grid, best, r, cl, r, cr, 2 * hg, h)
                or _tangent(grid, best, r, c, r, cr, hg, h)
                or _tangent(grid, best, r, cl, r, c, hg, h)
            ):
                continue
            found = False
            if r > 0 and r < R - 1:
                found = _tangent(grid, best, r - 1, c, r + 1, c, 2 * vg, v)
            if not found and r < R - 1:
                found = _tangent(grid, best, r, c, r + 1, c, vg, v)
            if not found and r > 0:
                found = _tangent(grid, best, r - 1, c, r, c, vg, v)
            if not found:
                continue
            nx = h[1] * v[2] - h[2] * v[1]
            ny = h[2] * v[0] - h[0] * v[2]
            nz = h[0] * v[1] - h[1] * v[0]
            nn = math.sqrt(nx * nx + ny * ny + nz * nz)
            if nn < 1e-9:
                continue
            normals[r, c, 0], normals[r, c, 1], normals[r, c, 2] = nx / nn, ny / nn, nz / nn
            ok[r, c] = True


@nb.njit(cache=True)
def _residual_sum(q, T, grid, best, normals, ok, elevations, window, gate, cap):
    """Σ over the query points (moved by the 3x4 T) of the truncated point-to-plane distance to the grid."""
    R, A = best.shape
    step = 2.0 * math.pi / A
    total = 0.0
    for i in range(q.shape[0]):
        x = T[0, 0] * q[i, 0] + T[0, 1] * q[i, 1] + T[0, 2] * q[i, 2] + T[0, 3]
        y = T[1, 0] * q[i, 0] + T[1, 1] * q[i, 1] + T[1, 2] * q[i, 2] + T[1, 3]
        z = T[2, 0] * q[i, 0] + T[2, 1] * q[i, 1] + T[2, 2] * q[i, 2] + T[2, 3]
        el = math.atan2(z, math.sqrt(x * x + y * y))
        r = np.searchsorted(elevations, el)
        if r >= R or (r > 0 and el - elevations[r - 1] < elevations[r] - el):
            r -= 1
        c = int(math.floor((math.atan2(y, x) + math.pi) / step + 0.5))
        bd = gate * gate
        bn = -1
        bc = -1
        for rr in range(max(r - 1, 0), min(r + 2, R)):
            for dc in range(-window, window + 1):
                cc = (c + dc) % A
                if not ok[rr, cc]:
                    continue
                dx, dy, dz = x - grid[rr, cc, 0], y - grid[rr, cc, 1], z - grid[rr, cc, 2]
                d = dx * dx + dy * dy + dz * dz
                if d < bd:
                    bd, bn, bc = d, rr, cc
        if bn < 0:
            total += cap
            continue
        e = abs(
            normals[bn, bc, 0] * (x - grid[bn, bc, 0])
            + normals[bn, bc, 1] * (y - grid[bn, bc, 1])
            + normals[bn, bc, 2] * (z - grid[bn, bc, 2])
        )
        total += min(e, cap)
    return total


class DistortionFitness:
    """``Ds(x)``, the mean truncated point-to-plane residual of the corrected sweeps (module docstring); call it
    with ``x = (gyro_bias, gyro_scale, time_offset)``. Query points are those whose normal has
    ``|n_z| < max_normal_z`` (steep surfaces: yaw and planar motion errors move them, not the ground's), every
    ``stride``-th; ``column_step`` thins the azimuth columns of both sweeps (a 900-column sensor for 2); ``cap``
    and ``gate`` in metres, ``window`` in azimuth columns.

    The reference normals are computed once per sweep on the raw (distorted) organised sweep and turned with each
    point's column by the deskew: deskew moves every column rigidly, and neighbouring columns are 1/1800 of a
    sweep apart, so the raw grid's normals are those of the corrected sweep to within that."""

    def __init__(
        self,
        seq: DeskewSequence,
        stride: int = 4,
        cap: float = 0.3,
        gate: float = 1.0,
        window: int = 2,
        column_step: int = 2,
        max_normal_z: float = 0.7,
    ) -> None:
        ints = (stride, window, column_step)
        if not all(isinstance(v, int) and v >= 0 for v in ints) or stride < 1 or column_step < 1:
            raise ConfigError(f"DistortionFitness needs stride >= 1, window >= 0, column_step >= 1, got {ints}")
        if seq.n_azimuth % column_step:
            raise ConfigError(f"DistortionFitness: column_step {column_step} must divide n_azimuth {seq.n_azimuth}")
        if not (0 < cap <= gate and math.isfinite(gate)):
            raise ConfigError(f"DistortionFitness needs 0 < cap <= gate (finite), got cap {cap}, gate {gate}")
        if not 0 < max_normal_z <= 1:
            raise ConfigError(f"DistortionFitness needs 0 < max_normal_z <= 1, got {max_normal_z}")
        self.max_normal_z = float(max_normal_z)
        self.seq = seq
        self.stride, self.cap, self.gate, self.window = stride, float(cap), float(gate), window
        self.m = mount_matrix(seq.mount)
        self.minv = np.linalg.inv(self.m)
        self.elev = np.ascontiguousarray(seq.elevations, dtype=np.float64)
        if np.any(np.diff(self.elev) <= 0):
            raise ConfigError("DistortionFitness: ring elevations must be strictly increasing")
        R, A = self.elev.shape[0], int(seq.n_azimuth)
        self._xyz = [np.ascontiguousarray(c.xyz, dtype=np.float64) for c in seq.clouds]
        self._t = [np.ascontiguousarray(c.fields["t"], dtype=np.float64) for c in seq.clouds]
        self._ring = [np.ascontiguousarray(c.fields["ring"], dtype=np.int64) for c in seq.clouds]
        if any(r.size and (r.min() < 0 or r.max() >= R) for r in self._ring):
            raise ConfigError(f"DistortionFitness: a ring index is outside 0..{R - 1}")
        grid, best = np.zeros((R, A, 3)), np.zeros((R, A))
        normals, ok = np.zeros((R, A, 3)), np.zeros((R, A), dtype=np.bool_)
        self._nrm, self._nok = [], []
        step = 2.0 * math.pi / A
        for i, (xyz, ring) in enumerate(zip(self._xyz, self._ring, strict=True)):  # raw normals, per point
            _grid(xyz, ring, R, A, grid, best)
            _normals(grid, best, normals, ok)
            col = np.floor((np.arctan2(xyz[:, 1], xyz[:, 0]) + math.pi) / step + 0.5).astype(np.int64) % A
            keep = col % column_step == 0  # thin the columns: a sensor with n_azimuth / column_step columns
            self._nrm.append(np.ascontiguousarray(normals[ring[keep], col[keep]]))
            self._nok.append(np.ascontiguousarray(ok[ring[keep], col[keep]]))
            self._xyz[i], self._t[i], self._ring[i] = xyz[keep], self._t[i][keep], ring[keep]
        A //= column_step
        self._grid = np.zeros((R, A, 3))
        self._best = np.zeros((R, A))
        self._normals = np.zeros((R, A, 3))
        self._ok = np.zeros((R, A), dtype=np.bool_)
        # query points: on steep surfaces (walls, poles, shelf fronts), where planar motion errors show; ground
        # and ceiling points do not move under yaw and would only add their noise
        steep = [ok & (np.abs(n[:, 2]) < self.max_normal_z) for n, ok in zip(self._nrm, self._nok, strict=True)]
        self._qxyz = [np.ascontiguousarray(x[m][::stride]) for x, m in zip(self._xyz, steep, strict=True)]
        self._qt = [np.ascontiguousarray(t[m][::stride]) for t, m in zip(self._t, steep, strict=True)]
        self.n_query = sum(len(x) for x in self._qxyz[1:])
        if self.n_query == 0:
            raise ConfigError("DistortionFitness: the sweeps have no points")

    def corrected(self, x) -> list[np.ndarray]:
        """Each sweep's xyz (float64) deskewed to its stamp with the parameters ``x``."""
        return [
            self._deskew(xyz, t, v, w) for xyz, t, (v, w) in zip(self._xyz, self._t, twists(self.seq, x), strict=True)
        ]

    def _deskew(self, xyz, t, v, w) -> np.ndarray:
        o = np.empty_like(xyz)
        _deskew_planar(xyz, t, self.seq.sweep_period, float(v), float(w), self.m, self.minv, o)
        return o

    def __call__(self, x) -> float:
        tw = twists(self.seq, x)
        rel = relative_poses(self.seq, x)
        total = 0.0
        for k in range(1, len(self._xyz)):
            (v0, w0), (v1, w1) = tw[k - 1], tw[k]
            _deskew_into_grid(
                self._xyz[k - 1], self._t[k - 1], self._nrm[k - 1], self._nok[k - 1], self._ring[k - 1],
                self.seq.sweep_period, float(v0), float(w0), self.m, self.minv,
                self._grid, self._best, self._normals, self._ok,
            )  # fmt: skip
            q = self._deskew(self._qxyz[k], self._qt[k], v1, w1)
            T = self.minv @ _planar4(rel[k - 1]) @ self.m  # sensor at k → sensor at k−1
            total += _residual_sum(
                q, T[:3], self._grid, self._best, self._normals, self._ok, self.elev, self.window, self.gate, self.cap
            )
        return total / self.n_query


def distortion_error(seq: DeskewSequence, x, true_twists) -> float:
    """Ground-truth measure (evaluation only): mean distance (m) between each point deskewed with the parameters
    ``x`` and the same point deskewed with the true twists ``(S, 2)`` at the stamps (which undo the simulator's
    distortion exactly). ``x = None``: the raw sweeps (no correction) against the truth."""
    fit = DistortionFitness(seq, stride=1, column_step=1)
    tw = np.asarray(true_twists, dtype=float)
    if tw.shape != (len(seq.clouds), 2):
        raise ConfigError(f"distortion_error needs one true (v, ω) per sweep, got shape {tw.shape}")
    truth = [fit._deskew(xyz, t, v, w) for xyz, t, (v, w) in zip(fit._xyz, fit._t, tw, strict=True)]
    est = fit._xyz if x is None else fit.corrected(x)
    d = np.concatenate([np.linalg.norm(a - b, axis=1) for a, b in zip(est, truth, strict=True)])
    return float(np.mean(d))


def select_parameters(
    seq: DeskewSequence,
    algorithm: str = "bd-goa",
    population: int = 20,
    iterations: int = 40,
    seed: int = 0,
    bounds=DEFAULT_BOUNDS,
    fitness: DistortionFitness | None = None,
):
    """The correction parameters (gyro_bias, gyro_scale, time_offset) that minimise ``Ds`` (paper 001 eq. 4, the
    minimum distortion M_d), found by ``algorithm`` (:data:`lidarnav.optim.ALGORITHMS`); returns (x, OptimResult)."""
    from lidarnav.optim import minimize

    fit = fitness if fitness is not None else DistortionFitness(seq)
    res = minimize(algorithm, fit, bounds, population, iterations, seed=seed)
    return res.best_x, res
