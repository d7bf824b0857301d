"""Motion-distortion correction (deskew) of a LiDAR sweep (paper 001, §3.4).

A spinning LiDAR captures each point from the pose the sensor had at that point's time ``t`` (the per-point
``t`` field: seconds since the sweep start; lidarnav's Lidar3D sweeps last ``sweep_period`` = 0.1 s and end at
the cloud's ``stamp``). :func:`deskew` re-expresses every point in the sensor frame at one reference time,
given the robot's motion over the sweep as

* a constant body twist: ``(v, ω)`` (wheel-odometry speed and IMU gyro z, the unicycle case), ``(vx, vy, ω)``
  or the full ``(vx, vy, vz, ωx, ωy, ωz)`` in the base frame; the motion is the exact SE(3) exponential, so a
  robot driving an arc at constant (v, ω) is undone exactly; or
* base poses over time: ``(M, 3)`` planar ``[x, y, θ]`` or ``(M, 4, 4)`` homogeneous poses in any fixed frame
  (odometry), at ``pose_times`` on the clock of the ``t`` field; between samples the planar motion is taken
  at constant twist (exact for piecewise-constant v and ω, e.g. from :func:`integrate_twists`), 3D poses are
  interpolated by slerp and linearly in translation; outside the samples the end segments are extrapolated.

With the sensor mounted at ``M`` (``Mount`` or 4x4) on the base, a point ``p`` taken at time ``t`` becomes
``M⁻¹ · T(t_ref)⁻¹ · T(t) · M · p``, ``T`` the base pose.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.geometry import se2_between, se2_compose, se2_exp, se2_log
from lidarnav.perception.base import Stage, positive, register_stage
from lidarnav.pointcloud import PointCloud
from lidarnav.robot import integrate_arc
from lidarnav.sensors.base import Mount


def mount_matrix(mount) -> np.ndarray:
    """4x4 pose of the sensor on the base from a :class:`Mount`, an (x, y, z, yaw) tuple, a 4x4 array or None."""
    if mount is None:
        return np.eye(4)
    if isinstance(mount, Mount):
        x, y, z, yaw = mount.x, mount.y, mount.z, mount.yaw
    else:
        m = np.asarray(mount, dtype=np.float64)
        if m.shape == (4, 4):
            if not np.all(np.isfinite(m)) or not np.allclose(m[3], [0, 0, 0, 1]):
                raise ConfigError("deskew: a 4x4 mount must be a finite homogeneous transform")
            return m.copy()
        if m.shape != (4,) or not np.all(np.isfinite(m)):
            raise ConfigError(f"deskew: mount must be a Mount, (x, y, z, yaw) or a 4x4 matrix, got {mount!r}")
        x, y, z, yaw = (float(v) for v in m)
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0, x], [s, c, 0.0, y], [0.0, 0.0, 1.0, z], [0.0, 0.0, 0.0, 1.0]])


def _twist6(twist) -> np.ndarray:
    t = np.asarray(twist, dtype=np.float64).ravel()
    if not np.all(np.isfinite(t)):
        raise ConfigError(f"deskew: twist must be finite, got {twist!r}")
    if t.shape == (2,):
        return np.array([t[0], 0.0, 0.0, 0.0, 0.0, t[1]])
    if t.shape == (3,):
        return np.array([t[0], t[1], 0.0, 0.0, 0.0, t[2]])
    if t.shape == (6,):
        return t
    raise ConfigError(f"deskew: twist must be (v, ω), (vx, vy, ω) or (vx, vy, vz, ωx, ωy, ωz), got {twist!r}")


@nb.njit(cache=True, inline="always")
def _se3_exp(v0, v1, v2, w0, w1, w2, e):
    """exp of the twist (v, w) (already scaled by dt) into e (3x4, [R | t]):
    R = I + a K + b K², t = (I + b K + c K²) v with K = [w]x, K² = w wᵀ - θ² I."""
    th2 = w0 * w0 + w1 * w1 + w2 * w2
    if th2 < 1e-12:
        a = 1.0 - th2 / 6.0
        b = 0.5 - th2 / 24.0
        c = 1.0 / 6.0 - th2 / 120.0
    else:
        th = math.sqrt(th2)
        a = math.sin(th) / th
        b = (1.0 - math.cos(th)) / th2
        c = (th - math.sin(th)) / (th2 * th)
    k01, k02, k12 = -w2, w1, -w0  # K is antisymmetric: K[1,0] = w2, K[2,0] = -w1, K[2,1] = w0
    q00, q11, q22 = w0 * w0 - th2, w1 * w1 - th2, w2 * w2 - th2
    q01, q02, q12 = w0 * w1, w0 * w2, w1 * w2
    e[0, 0] = 1.0 + b * q00
    e[0, 1] = a * k01 + b * q01
    e[0, 2] = a * k02 + b * q02
    e[1, 0] = -a * k01 + b * q01
    e[1, 1] = 1.0 + b * q11
    e[1, 2] = a * k12 + b * q12
    e[2, 0] = -a * k02 + b * q02
    e[2, 1] = -a * k12 + b * q12
    e[2, 2] = 1.0 + b * q22
    e[0, 3] = (1.0 + c * q00) * v0 + (b * k01 + c * q01) * v1 + (b * k02 + c * q02) * v2
    e[1, 3] = (-b * k01 + c * q01) * v0 + (1.0 + c * q11) * v1 + (b * k12 + c * q12) * v2
    e[2, 3] = (-b * k02 + c * q02) * v0 + (-b * k12 + c * q12) * v1 + (1.0 + c * q22) * v2


@nb.njit(cache=True)
def _deskew_twist(xyz, tt, t_ref, xi, m, minv, out):
    e = np.empty((3, 4))
    for i in range(xyz.shape[0]):
        dt = float(tt[i]) - t_ref
        _se3_exp(xi[0] * dt, xi[1] * dt, xi[2] * dt, xi[3] * dt, xi[4] * dt, xi[5] * dt, e)
        px = float(xyz[i, 0])
        py = float(xyz[i, 1])
        pz = float(xyz[i, 2])
        # base frame at capture time
        bx = m[0, 0] * px + m[0, 1] * py + m[0, 2] * pz + m[0, 3]
        by = m[1, 0] * px + m[1, 1] * py + m[1, 2] * pz + m[1, 3]
        bz = m[2, 0] * px + m[2, 1] * py + m[2, 2] * pz + m[2, 3]
        # base frame at the reference time
        rx = e[0, 0] * bx + e[0, 1] * by + e[0, 2] * bz + e[0, 3]
        ry = e[1, 0] * bx + e[1, 1] * by + e[1, 2] * bz + e[1, 3]
        rz = e[2, 0] * bx + e[2, 1] * by + e[2, 2] * bz + e[2, 3]
        out[i, 0] = minv[0, 0] * rx + minv[0, 1] * ry + minv[0, 2] * rz + minv[0, 3]
        out[i, 1] = minv[1, 0] * rx + minv[1, 1] * ry + minv[1, 2] * rz + minv[1, 3]
        out[i, 2] = minv[2, 0] * rx + minv[2, 1] * ry + minv[2, 2] * rz + minv[2, 3]


@nb.njit(cache=True)
def _apply_per_point(xyz, rel, which, out):
    """out_i = rel[which_i] (3x4) · xyz_i."""
    for i in range(xyz.shape[0]):
        px = float(xyz[i, 0])
        py = float(xyz[i, 1])
        pz = float(xyz[i, 2])
        k = which[i]
        for r in range(3):
            out[i, r] = rel[k, r, 0] * px + rel[k, r, 1] * py + rel[k, r, 2] * pz + rel[k, r, 3]


# ---------------------------------------------------------------------------------------------------------
# poses over time
# ---------------------------------------------------------------------------------------------------------
def _planar_at(poses: np.ndarray, times: np.ndarray, tq: np.ndarray) -> np.ndarray:
    """Planar poses (K, 3) at query times (θ wrapped): constant twist between samples, end segments extrapolated."""
    seg = np.clip(np.searchsorted(times, tq, side="right") - 1, 0, len(times) - 2)
    p0 = poses[:-1]
    xi = se2_log(se2_between(p0, poses[1:])) / np.diff(times)[:, None]
    return se2_compose(p0[seg], se2_exp(xi[seg] * (tq - times[seg])[:, None]))


def _planar_matrices(p: np.ndarray) -> np.ndarray:
    n = p.shape[0]
    T = np.zeros((n, 4, 4))
    c, s = np.cos(p[:, 2]), np.sin(p[:, 2])
    T[:, 0, 0], T[:, 0, 1], T[:, 1, 0], T[:, 1, 1] = c, -s, s, c
    T[:, 0, 3], T[:, 1, 3] = p[:, 0], p[:, 1]
    T[:, 2, 2] = T[:, 3, 3] = 1.0
    return T


def _se3_at(poses: np.ndarray, times: np.ndarray, tq: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation, Slerp

    seg = np.clip(np.searchsorted(times, tq, side="right") - 1, 0, len(times) - 2)
    u = (tq - times[seg]) / (times[seg + 1] - times[seg])
    rots = Rotation.from_matrix(poses[:, :3, :3])
    out = np.zeros((tq.shape[0], 4, 4))
    out[:, 3, 3] = 1.0
    inside = (u >= 0) & (u <= 1)
    if np.any(inside):
        out[inside, :3, :3] = Slerp(times, rots)(np.clip(tq[inside], times[0], times[-1])).as_matrix()
    if np.any(~inside):  # extrapolate the segment's rotation rate
        k = seg[~inside]
        rel = (rots[k].inv() * rots[k + 1]).as_rotvec()
        out[~inside, :3, :3] = (rots[k] * Rotation.from_rotvec(rel * u[~inside, None])).as_matrix()
    out[:, :3, 3] = poses[seg, :3, 3] + u[:, None] * (poses[seg + 1, :3, 3] - poses[seg, :3, 3])
    return out


def _check_poses(poses, pose_times) -> tuple[np.ndarray, np.ndarray]:
    p = np.asarray(poses, dtype=np.float64)
    if pose_times is None:
        raise ConfigError("deskew: poses need pose_times")
    tm = np.asarray(pose_times, dtype=np.float64).ravel()
    if not ((p.ndim == 2 and p.shape[1] == 3) or (p.ndim == 3 and p.shape[1:] == (4, 4))):
        raise ConfigError(f"deskew: poses must be (M, 3) [x, y, θ] or (M, 4, 4), got shape {p.shape}")
    if p.shape[0] < 2 or tm.shape[0] != p.shape[0]:
        raise ConfigError(f"deskew: need M >= 2 poses and as many pose_times, got {p.shape[0]} and {tm.shape[0]}")
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(tm)) and np.all(np.diff(tm) > 0)):
        raise ConfigError("deskew: poses must be finite and pose_times finite and strictly increasing")
    return p, tm


def integrate_twists(times, v, omega, pose0=(0.0, 0.0, 0.0)) -> np.ndarray:
    """(M, 3) planar poses at ``times`` from speed ``v`` (wheel odometry) and yaw rate ``omega`` (IMU gyro z)
    samples, each held constant until the next sample (exact arcs, :func:`lidarnav.robot.integrate_arc`)."""
    t = np.asarray(times, dtype=np.float64).ravel()
    vv = np.broadcast_to(np.asarray(v, dtype=np.float64), t.shape)
    ww = np.broadcast_to(np.asarray(omega, dtype=np.float64), t.shape)
    out = np.empty((t.shape[0], 3))
    x, y, th = (float(c) for c in pose0)
    for k in range(t.shape[0]):
        if k:
            x, y, th = integrate_arc(x, y, th, float(vv[k - 1]), float(ww[k - 1]), float(t[k] - t[k - 1]))
            th = out[k - 1, 2] + ((th - out[k - 1, 2] + math.pi) % (2 * math.pi) - math.pi)  # keep θ unwrapped
        out[k] = (x, y, th)
    return out


def _reference_time(reference, sweep_period: float) -> float:
    if reference == "end":
        return sweep_period
    if reference == "start":
        return 0.0
    if isinstance(reference, int | float) and not isinstance(reference, bool) and math.isfinite(reference):
        return float(reference)
    raise ConfigError(f"deskew: reference must be 'end', 'start' or a time in seconds, got {reference!r}")


def deskew(
    cloud: PointCloud,
    twist=None,
    *,
    poses=None,
    pose_times=None,
    reference="end",
    sweep_period: float = 0.1,
    mount=None,
    time_field: str = "t",
) -> PointCloud:
    """The cloud re-expressed in the sensor frame at the reference time (a new cloud; the input is untouched).

    twist: constant base twist over the sweep, ``(v, ω)``, ``(vx, vy, ω)`` or ``(vx, vy, vz, ωx, ωy, ωz)``
      (m/s, rad/s, base frame); or give ``poses`` (``(M, 3)`` or ``(M, 4, 4)``, base in a fixed frame) at
      ``pose_times`` (s, the clock of the ``t`` field).
    reference: "end" (t = sweep_period, the sweep's ``stamp``), "start" (t = 0) or a time in seconds.
    mount: the sensor's pose on the base (``Mount``, (x, y, z, yaw), 4x4; None: the base frame).
    Returns xyz in the reference sensor frame; ``t`` and the other fields are kept, ``azimuth`` (when present)
    is recomputed from the new xyz, and ``stamp`` moves to the reference time.
    """
    if (twist is None) == (poses is None):
        raise ConfigError("deskew: give exactly one of twist or poses")
    sweep_period = positive("deskew", "sweep_period", sweep_period)
    t_ref = _reference_time(reference, sweep_period)
    m = mount_matrix(mount)
    minv = np.linalg.inv(m)
    if len(cloud) == 0:
        return PointCloud(cloud.xyz, dict(cloud.fields), cloud.frame, cloud.stamp + (t_ref - sweep_period))
    if time_field not in cloud.fields:
        raise ConfigError(f"deskew: the cloud has no per-point time field {time_field!r}")
    tt = np.asarray(cloud.fields[time_field])
    out = np.empty((len(cloud), 3), np.float64)
    if twist is not None:
        _deskew_twist(cloud.xyz, tt, t_ref, _twist6(twist), m, minv, out)
    else:
        p, tm = _check_poses(poses, pose_times)
        # base poses are looked up once per distinct time stamp (one per LiDAR column)
        uniq, inv = np.unique(tt.astype(np.float64), return_inverse=True)
        q = np.concatenate([[t_ref], uniq])
        if p.ndim == 2:
            T = _planar_matrices(_planar_at(p, tm, q))
        else:
            T = _se3_at(p, tm, q)
        rel = np.linalg.inv(T[0])[None] @ T[1:]  # base at the reference time <- base at each time
        rel = minv[None] @ rel @ m[None]
        _apply_per_point(cloud.xyz, np.ascontiguousarray(rel[:, :3, :]), inv.ravel().astype(np.int64), out)
    xyz = out.astype(np.float32)
    fields = dict(cloud.fields)
    if "azimuth" in fields:
        fields["azimuth"] = np.arctan2(xyz[:, 1], xyz[:, 0]).astype(np.float32)
    return PointCloud(xyz, fields, cloud.frame, cloud.stamp + (t_ref - sweep_period))


@register_stage("deskew")
class Deskew(Stage):
    """Deskew each sweep with a constant twist (see :func:`deskew`).

    Parameters: twist ((v, ω) or a 3- or 6-vector; update it per sweep with :meth:`set_twist` from odometry
    and the IMU), reference ("end" | "start" | seconds), sweep_period (s), mount ((x, y, z, yaw) of the
    sensor on the base), time_field (the per-point time field).
    """

    def __init__(
        self,
        twist: tuple[float, ...] = (0.0, 0.0),
        reference: str | float = "end",
        sweep_period: float = 0.1,
        mount: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
        time_field: str = "t",
    ) -> None:
        super().__init__()
        _twist6(twist)
        self.twist = [float(v) for v in np.asarray(twist, dtype=float).ravel()]
        self.sweep_period = positive("deskew", "sweep_period", sweep_period)
        _reference_time(reference, self.sweep_period)
        self.reference = reference
        mount_matrix(mount)
        self.mount = [float(v) for v in np.asarray(mount, dtype=float).ravel()]
        if not isinstance(time_field, str) or not time_field:
            raise ConfigError(f"deskew: time_field must be a field name, got {time_field!r}")
        self.time_field = time_field

    def set_twist(self, *twist: float) -> None:
        """The motion of the next sweep(s): ``set_twist(v, omega)`` or a 3- / 6-vector."""
        t = twist[0] if len(twist) == 1 else twist
        _twist6(t)
        self.twist = [float(v) for v in np.asarray(t, dtype=float).ravel()]

    def apply(self, cloud: PointCloud) -> PointCloud:
        out = deskew(
            cloud,
            self.twist,
            reference=self.reference,
            sweep_period=self.sweep_period,
            mount=self.mount,
            time_field=self.time_field,
        )
        moved = np.linalg.norm(out.xyz.astype(np.float64) - cloud.xyz, axis=1)
        ok = np.isfinite(moved)
        self.last_info = {"max_shift_m": round(float(moved[ok].max()), 6) if ok.any() else 0.0}
        return out
