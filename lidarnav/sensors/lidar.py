"""LiDARs: a planar ``Lidar2D`` and a multi-ring ``Lidar3D`` with a Velodyne VLP-16 profile.

Ranges are metres; a beam that returns nothing reads ``inf``. A 3D sweep is simulated column by
column while the robot moves (each azimuth column is cast from the pose at its own time stamp),
so a sweep taken while turning is motion-distorted exactly like a real one; points are expressed in
the sensor frame at their capture time, with per-point ``ring``, ``azimuth`` and ``t`` (s since
the sweep start) fields. ``organised`` range images are (rings, azimuths), ring 0 the lowest beam,
column 0 at azimuth -π (behind), azimuth increasing counter-clockwise with time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from lidarnav.errors import SensorError
from lidarnav.pointcloud import PointCloud
from lidarnav.sensors.base import Faults, Mount, Sensor
from lidarnav.sensors.raycast import FACE_GROUND, RayFan, cast_fan


@dataclass(frozen=True)
class LaserScan:
    ranges: np.ndarray  # (B,) float32, inf = no return
    angles: np.ndarray  # (B,) float32, radians in the sensor frame
    range_min: float
    range_max: float
    t: float = 0.0

    def points(self) -> np.ndarray:
        """(M, 2) finite returns in the sensor frame."""
        ok = np.isfinite(self.ranges)
        return np.column_stack([self.ranges[ok] * np.cos(self.angles[ok]), self.ranges[ok] * np.sin(self.angles[ok])])


@dataclass(frozen=True)
class Lidar2DConfig:
    fov: float = 2 * math.pi
    n_beams: int = 360
    max_range: float = 12.0
    min_range: float = 0.05
    noise_std: float = 0.0
    dropout: float = 0.0  # probability a beam returns nothing
    mount: Mount = field(default_factory=lambda: Mount(0.0, 0.0, 0.3, 0.0))
    seed: int | None = 0

    def __post_init__(self) -> None:
        if self.n_beams < 1:
            raise SensorError(f"Lidar2D needs n_beams >= 1, got {self.n_beams}")
        if not (0 < self.fov <= 2 * math.pi + 1e-9):
            raise SensorError(f"Lidar2D fov must be in (0, 2π], got {self.fov}")
        if not (self.max_range > self.min_range >= 0):
            raise SensorError(f"Lidar2D needs max_range > min_range >= 0, got {self.max_range}, {self.min_range}")
        if self.noise_std < 0 or not 0 <= self.dropout <= 1:
            raise SensorError("Lidar2D noise_std must be >= 0 and dropout in [0, 1]")


def beam_angles(fov: float, n: int) -> np.ndarray:
    if fov >= 2 * math.pi - 1e-9:
        return -math.pi + np.arange(n) * (2 * math.pi / n)
    if n == 1:
        return np.zeros(1)
    return np.linspace(-fov / 2, fov / 2, n)


class Lidar2D(Sensor):
    """A planar scanner at the mount height: it sees only solids that span that height."""

    name = "lidar2d"
    exteroceptive = True
    _nonnegative = True

    def __init__(self, config: Lidar2DConfig | None = None, faults: Faults | None = None, **kw) -> None:
        self.config = config or Lidar2DConfig(**kw)
        super().__init__(self.config.mount, self.config.seed, faults)
        self.angles = beam_angles(self.config.fov, self.config.n_beams)
        self._angles32 = self.angles.astype(np.float32)
        self.fan = RayFan(self.angles, 0.0, self.config.max_range)

    def ranges_from(self, s: np.ndarray) -> np.ndarray:
        """Post-process raw hit distances (S, B): noise, dropouts, max range -> float32 ranges."""
        c = self.config
        r = s.astype(np.float32)
        if c.noise_std > 0:
            finite = np.isfinite(r)
            r[finite] = np.maximum(r[finite] + self.rng.normal(0.0, c.noise_std, finite.sum()), 0.0)
            r[r > c.max_range] = np.inf
        if c.dropout > 0:
            r[self.rng.random(r.shape) < c.dropout] = np.inf
        return r

    def read(self, packed, scene_id: int, state) -> LaserScan:
        origin = self.mount.world_origin(state)[None]
        u = self.rng.random((1, self.angles.shape[0])) if packed.has_partial else None
        s, _, _ = cast_fan(packed, scene_id, origin, self.fan, u)
        r = self._corrupt(self.ranges_from(s)[0], state.t)
        return self._freeze(
            LaserScan(r, self._angles32, self.config.min_range, self.config.max_range, state.t), state.t
        )


@nb.njit(cache=True)
def _assemble(rng, ground, dirs, azimuths, col_time, min_range, xyz, ring, az, tt, inten):
    """Valid returns of an (A, R) range array into flat point arrays, in firing order; returns the count.
    NaN readings (faults) are kept as NaN points; inf and below-min_range readings are dropped."""
    m = 0
    for a in range(rng.shape[0]):
        for r in range(rng.shape[1]):
            v = rng[a, r]
            if np.isinf(v) or v < min_range:
                continue
            xyz[m, 0] = dirs[a, r, 0] * v
            xyz[m, 1] = dirs[a, r, 1] * v
            xyz[m, 2] = dirs[a, r, 2] * v
            ring[m] = r
            az[m] = azimuths[a]
            tt[m] = col_time[a]
            inten[m] = 0.2 if ground[a, r] else 0.6
            m += 1
    return m


@dataclass(frozen=True)
class Lidar3DConfig:
    """Defaults: Velodyne VLP-16 — 16 rings from -15° to +15°, 1800 azimuths, 10 Hz, 100 m."""

    elevations_deg: tuple[float, ...] = tuple(float(e) for e in np.linspace(-15.0, 15.0, 16))
    n_azimuth: int = 1800
    rate_hz: float = 10.0
    max_range: float = 100.0
    min_range: float = 0.4
    noise_std: float = 0.0
    dropout: float = 0.0
    motion_distortion: bool = True
    mount: Mount = field(default_factory=lambda: Mount(0.0, 0.0, 0.6, 0.0))
    seed: int | None = 0
    # (pitch, roll) in degrees of the sensor as mounted, which the sensor does not know: its beams leave tilted
    # (elevation + pitch·cos(azimuth) + roll·sin(azimuth), small angles, in steps of 1/16°), its points are
    # reported along its nominal rings — a sensor a few degrees off its drawing (issue 26's mounting diversity)
    tilt_deg: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        if len(self.elevations_deg) < 1 or self.n_azimuth < 1:
            raise SensorError("Lidar3D needs at least one ring and one azimuth")
        if not (self.max_range > self.min_range >= 0) or self.rate_hz <= 0:
            raise SensorError("Lidar3D needs max_range > min_range >= 0 and rate_hz > 0")
        if len(self.tilt_deg) != 2 or not all(math.isfinite(v) and abs(v) <= 10.0 for v in self.tilt_deg):
            raise SensorError(f"Lidar3D tilt_deg must be (pitch, roll) within ±10°, got {self.tilt_deg!r}")


VLP16 = Lidar3DConfig()


@dataclass(frozen=True)
class Lidar3DScan:
    cloud: PointCloud  # valid returns, sensor frame at each point's capture time
    range_image: np.ndarray  # (rings, n_azimuth) float32, inf = no return
    elevations: np.ndarray  # (rings,) rad
    azimuths: np.ndarray  # (n_azimuth,) rad
    ground: np.ndarray  # (rings, n_azimuth) bool: the return is from the ground plane
    t: float = 0.0


class Lidar3D(Sensor):
    name = "lidar3d"
    exteroceptive = True
    _nonnegative = True

    def __init__(self, config: Lidar3DConfig | None = None, faults: Faults | None = None, **kw) -> None:
        self.config = config or Lidar3DConfig(**kw)
        super().__init__(self.config.mount, self.config.seed, faults)
        c = self.config
        self.elevations = np.deg2rad(np.asarray(c.elevations_deg, dtype=float))
        self.azimuths = -math.pi + np.arange(c.n_azimuth) * (2 * math.pi / c.n_azimuth)
        self._tz = np.tan(self.elevations)
        self._cos_el = np.cos(self.elevations)
        self.fan = RayFan(np.zeros(len(self.elevations)), self._tz, c.max_range * self._cos_el)
        self.col_time = np.arange(c.n_azimuth) / c.n_azimuth / c.rate_hz
        # unit directions in the sensor frame, (rings, az, 3)
        ce = self._cos_el[:, None]
        self._dirs = np.stack(
            [
                ce * np.cos(self.azimuths)[None],
                ce * np.sin(self.azimuths)[None],
                np.broadcast_to(np.sin(self.elevations)[:, None], (len(self.elevations), c.n_azimuth)),
            ],
            axis=-1,
        ).astype(np.float32)
        R, A = len(self.elevations), c.n_azimuth
        self._inv_cos = 1.0 / self._cos_el
        self._dirs_ar = np.ascontiguousarray(self._dirs.transpose(1, 0, 2))  # (A, R, 3)
        self._ring = np.broadcast_to(np.arange(R, dtype=np.uint16)[:, None], (R, A))
        self._az32 = np.broadcast_to(self.azimuths.astype(np.float32)[None], (R, A))
        self._t32 = np.broadcast_to(self.col_time.astype(np.float32)[None], (R, A))
        self._tilt_groups = self._tilt_fans() if any(c.tilt_deg) else None

    _TILT_STEP = math.radians(1.0 / 16.0)

    def _tilt_fans(self) -> list[tuple[np.ndarray, RayFan, np.ndarray]]:
        """A tilted sensor's columns grouped by their elevation offset (steps of 1/16°): per group the columns,
        the fan of their true beams and those beams' 1 / cos(elevation)."""
        c = self.config
        pitch, roll = (math.radians(v) for v in c.tilt_deg)
        off = pitch * np.cos(self.azimuths) + roll * np.sin(self.azimuths)
        q = np.round(off / self._TILT_STEP).astype(np.int64)
        out = []
        for k in np.unique(q):
            el = self.elevations + k * self._TILT_STEP
            fan = RayFan(np.zeros(len(el)), np.tan(el), c.max_range * np.cos(el))
            out.append((np.flatnonzero(q == k), fan, 1.0 / np.cos(el)))
        return out

    def _cast(self, packed, scene_id: int, origins: np.ndarray, u):
        """(A, R) slant ranges of the sweep and the faces hit: the nominal fan, or a tilted sensor's true beams."""
        if self._tilt_groups is None:
            s, _, face = cast_fan(packed, scene_id, origins, self.fan, u)
            return s * self._inv_cos[None, :], face
        A, R = origins.shape[0], len(self.elevations)
        rng = np.empty((A, R))
        face = np.empty((A, R), np.int32)
        for cols, fan, inv_cos in self._tilt_groups:
            s, _, f = cast_fan(packed, scene_id, np.ascontiguousarray(origins[cols]), fan,
                               None if u is None else np.ascontiguousarray(u[cols]))
            rng[cols] = s * inv_cos[None, :]
            face[cols] = f
        return rng, face

    @property
    def n_rays(self) -> int:
        return len(self.elevations) * self.config.n_azimuth

    def origins(self, state) -> np.ndarray:
        """(n_azimuth, 4) sensor origins [x, y, z, yaw + azimuth] per column over the sweep that ends now."""
        c = self.config
        period = 1.0 / c.rate_hz
        if c.motion_distortion and (state.v != 0.0 or state.omega != 0.0):
            dts = self.col_time - period  # column times relative to now (<= 0)
            th = state.theta + state.omega * dts
            if abs(state.omega) < 1e-9:
                px = state.x + state.v * dts * math.cos(state.theta)
                py = state.y + state.v * dts * math.sin(state.theta)
            else:
                R = state.v / state.omega
                px = state.x + R * (np.sin(th) - math.sin(state.theta))
                py = state.y - R * (np.cos(th) - math.cos(state.theta))
            cth, sth = np.cos(th), np.sin(th)
            m = self.mount
            o = np.empty((c.n_azimuth, 4))
            o[:, 0] = px + cth * m.x - sth * m.y
            o[:, 1] = py + sth * m.x + cth * m.y
            o[:, 2] = m.z
            o[:, 3] = th + m.yaw + self.azimuths
        else:
            o = np.repeat(self.mount.world_origin(state)[None], c.n_azimuth, axis=0)
            o[:, 3] += self.azimuths
        return o

    def read(self, packed, scene_id: int, state) -> Lidar3DScan:
        c = self.config
        origins = self.origins(state)
        R = len(self.elevations)
        u = self.rng.random((c.n_azimuth, R)) if packed.has_partial else None
        slant, face = self._cast(packed, scene_id, origins, u)
        rng = slant.astype(np.float32)  # (A, R): column (firing) order
        ground = face == FACE_GROUND
        if c.noise_std > 0:
            fin = np.isfinite(rng)
            rng[fin] = np.maximum(rng[fin] + self.rng.normal(0.0, c.noise_std, fin.sum()), 0.0)
        if c.dropout > 0:
            rng[self.rng.random(rng.shape) < c.dropout] = np.inf
        rng = self._corrupt(rng, state.t)
        n = rng.size
        xyz = np.empty((n, 3), np.float32)
        ring = np.empty(n, np.uint16)
        az = np.empty(n, np.float32)
        tt = np.empty(n, np.float32)
        inten = np.empty(n, np.float32)
        m = _assemble(rng, ground, self._dirs_ar, self.azimuths, self.col_time, c.min_range, xyz, ring, az, tt, inten)
        cloud = PointCloud(
            xyz[:m],
            {"ring": ring[:m], "azimuth": az[:m], "t": tt[:m], "intensity": inten[:m]},
            frame="lidar",
            stamp=state.t,
        )
        rng3 = np.ascontiguousarray(rng.T)
        rng3[(rng3 < c.min_range)] = np.inf
        ground = np.ascontiguousarray(ground.T) & np.isfinite(rng3)
        scan = Lidar3DScan(cloud, rng3, self.elevations, self.azimuths, ground, state.t)
        return self._freeze(scan, state.t)
