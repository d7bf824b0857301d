"""A depth camera (stereo, RealSense D435i-like) rendered by ray casting the same Scene the LiDARs see.

One ray per pixel of a pinhole camera mounted at ``(x, y, z)`` on the base with a ``yaw`` and a downward
``pitch`` (a camera looking forward and down sees the floor in front of the robot and obstacles lower than a
LiDAR's lowest ring). The output is a **z-depth image** as a RealSense driver publishes it: ``(H, W) float32``,
metres along the optical axis (not along the ray), and **0.0 where there is no valid depth** (nothing within
``[min_range, max_range]`` along the ray, or dropped by a fault) — the RealSense convention. Only faults that inject
NaN / inf (:class:`~lidarnav.sensors.base.Faults` ``nan_prob``, ``inf_prob``) put non-finite values in the image;
consumers (:meth:`DepthCamera.points`) treat anything non-finite or <= 0 as no return. Dropped pixels
(``drop_prob``) read 0, a black-out is an all-0 frame, ``frozen`` repeats the last frame with its stamp, ``scale``
and ``bias`` act on valid depths only.

Noise: stereo depth error grows with the square of the distance, σ(z) = a·z², a = subpixel / (f_px · baseline)
(the disparity error of a stereo matcher, mapped to depth). D435i datasheet-like numbers at its native 848 × 480
depth mode: 87° × 58° field of view, baseline 50 mm, focal length f_px = 424 / tan(43.5°) ≈ 447 px, subpixel
RMS 0.08 px → a ≈ 0.08 / (447 · 0.050) ≈ 3.6e-3 m⁻¹ (σ = 14 mm at 2 m, 0.36 m at 10 m; Intel quotes < 2 % at
2 m). The coefficient is that of the physical sensor and does not change with the rendering resolution, which
is 212 × 120 by default (a quarter of 848 × 480 on each axis, 25k rays) for speed; ``DepthCameraConfig.d435i(
width=848, height=480)`` renders the native mode. Range 0.3–10 m (the D435i's ideal range is 0.3–3 m; 10 m is the
limit beyond which its depth is not used).

Frames: optical (x right, y down, z forward) for :meth:`DepthCamera.intrinsics`; base frame (x forward, y left,
z up, z = 0 on the floor) for :meth:`DepthCamera.points`; :meth:`DepthCamera.project` is the inverse
(base-frame points → pixels and depths).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from lidarnav.errors import SensorError
from lidarnav.sensors.base import Faults, Mount, Sensor
from lidarnav.sensors.raycast import RayFan, cast_fan

__all__ = ["D435I_NOISE_COEFF", "DepthCamera", "DepthCameraConfig", "DepthFrame"]

# σ(z) = a z²: subpixel 0.08 px / (f 447 px at 848 px and 87° · baseline 0.050 m)
D435I_NOISE_COEFF = 0.08 / ((424.0 / math.tan(math.radians(43.5))) * 0.050)


@dataclass(frozen=True)
class DepthCameraConfig:
    """Pinhole depth camera: ``width`` × ``height`` pixels over ``hfov_deg`` × ``vfov_deg``; valid depth in
    [``min_range``, ``max_range``] (m, along the optical axis); noise σ(z) = ``noise_coeff`` · z² (m);
    mounted at ``mount`` (x, y, z, yaw on the base) tilted down by ``pitch_deg``."""

    width: int = 212
    height: int = 120
    hfov_deg: float = 87.0
    vfov_deg: float = 58.0
    min_range: float = 0.3
    max_range: float = 10.0
    noise_coeff: float = D435I_NOISE_COEFF
    pitch_deg: float = 20.0
    mount: Mount = field(default_factory=lambda: Mount(0.33, 0.0, 0.35, 0.0))
    seed: int | None = 0

    def __post_init__(self) -> None:
        if not (isinstance(self.width, int) and isinstance(self.height, int) and self.width >= 1
                and self.height >= 1):
            raise SensorError(f"DepthCamera needs integer width, height >= 1, got {self.width!r}x{self.height!r}")
        if not (0 < self.hfov_deg < 180 and 0 < self.vfov_deg < 180):
            raise SensorError(f"DepthCamera fov must be in (0, 180) deg, got {self.hfov_deg} x {self.vfov_deg}")
        if not (0 <= self.min_range < self.max_range and math.isfinite(self.max_range)):
            raise SensorError(f"DepthCamera needs 0 <= min_range < max_range < inf, got {self.min_range}, "
                              f"{self.max_range}")
        if not (math.isfinite(self.noise_coeff) and self.noise_coeff >= 0):
            raise SensorError(f"DepthCamera noise_coeff must be >= 0, got {self.noise_coeff}")
        if not abs(self.pitch_deg) + 0.5 * self.vfov_deg < 89.0:
            raise SensorError(f"DepthCamera pitch_deg {self.pitch_deg} + half the vertical fov must stay below 89°")

    @classmethod
    def d435i(cls, **kw) -> DepthCameraConfig:
        """The RealSense D435i preset (the defaults); ``kw`` overrides fields (e.g. width=848, height=480)."""
        return cls(**kw)

    @property
    def fx(self) -> float:
        return 0.5 * self.width / math.tan(math.radians(self.hfov_deg) / 2)

    @property
    def fy(self) -> float:
        return 0.5 * self.height / math.tan(math.radians(self.vfov_deg) / 2)


@dataclass
class DepthFrame:
    """A depth image ``(H, W) float32`` (m along the optical axis, 0 = no return) and its time stamp."""

    depth: np.ndarray
    stamp: float


def _rot(yaw: float, pitch: float) -> np.ndarray:
    """Camera body frame (x forward, y left, z up) → base frame: yaw about z after a downward pitch about y."""
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    Ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])  # +pitch turns forward towards -z
    Rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    return Rz @ Ry


# optical (x right, y down, z forward) → camera body (x forward, y left, z up)
_OPT_TO_BODY = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


class DepthCamera(Sensor):
    name = "depth_camera"
    exteroceptive = True

    def __init__(self, config: DepthCameraConfig | None = None, faults: Faults | None = None, **kw) -> None:
        self.config = config or DepthCameraConfig(**kw)
        super().__init__(self.config.mount, self.config.seed, faults)
        c = self.config
        u = (np.arange(c.width) + 0.5 - 0.5 * c.width) / c.fx
        v = (np.arange(c.height) + 0.5 - 0.5 * c.height) / c.fy
        U, V = np.meshgrid(u, v)  # (H, W)
        d_opt = np.stack([U, V, np.ones_like(U)], -1).reshape(-1, 3)  # z = 1: depth is the z coordinate
        # rotation without the mount's yaw: the caster applies the yaw of the sensor origin
        self._R_cast = _rot(0.0, math.radians(c.pitch_deg)) @ _OPT_TO_BODY
        self._R = _rot(c.mount.yaw, math.radians(c.pitch_deg)) @ _OPT_TO_BODY  # optical → base
        self._t = np.array([c.mount.x, c.mount.y, c.mount.z])
        d = d_opt @ self._R_cast.T
        hn = np.hypot(d[:, 0], d[:, 1])
        # rays are parametrised by horizontal distance s; depth z = s / hn (d has optical z = 1)
        self._inv_hn = 1.0 / hn
        self.fan = RayFan(np.arctan2(d[:, 1], d[:, 0]), d[:, 2] / hn, c.max_range * hn * (1.0 + 1e-9))
        self._d_opt = d_opt

    @property
    def shape(self) -> tuple[int, int]:
        return (self.config.height, self.config.width)

    def intrinsics(self) -> np.ndarray:
        """K for the optical frame (x right, y down, z forward)."""
        c = self.config
        return np.array([[c.fx, 0.0, c.width / 2], [0.0, c.fy, c.height / 2], [0.0, 0.0, 1.0]])

    def extrinsics(self) -> np.ndarray:
        """4 × 4 T_base_optical."""
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = self._R, self._t
        return T

    def render(self, packed, scene_id: int, origin: np.ndarray) -> np.ndarray:
        """Noise-free z-depth (H, W) float64 from sensor origin [x, y, z, yaw] (0 where nothing is in range)."""
        c = self.config
        s, _, _ = cast_fan(packed, scene_id, np.asarray(origin, float)[None], self.fan)
        z = s[0] * self._inv_hn
        z[~(np.isfinite(z) & (z >= c.min_range) & (z <= c.max_range))] = 0.0
        return z.reshape(c.height, c.width)

    def read(self, packed, scene_id: int, state) -> DepthFrame:
        c = self.config
        z = self.render(packed, scene_id, self.mount.world_origin(state))
        valid = z > 0
        if c.noise_coeff > 0:
            zn = z + self.rng.normal(0.0, 1.0, z.shape) * (c.noise_coeff * z * z)
            zn[~((zn >= c.min_range) & (zn <= c.max_range))] = 0.0
            z = np.where(valid, zn, 0.0)
        f = self.faults
        if f.any and f.active(state.t):
            if f.blackout:
                z[...] = 0.0
            else:
                none = z <= 0  # no return stays no return under scale / bias
                z[none] = np.nan
                z = self._corrupt(z, state.t)
                z[none & np.isnan(z)] = 0.0
                if f.inf_prob == 0:
                    z[np.isposinf(z)] = 0.0  # dropped pixels read as no return
        return self._freeze(DepthFrame(z.astype(np.float32), float(state.t)), state.t)

    def check_frame(self, depth) -> np.ndarray:
        """The frame as a float array, or a SensorError naming the expected and the received sizes."""
        d = np.asarray(depth)
        if d.ndim != 2 or d.shape != self.shape:
            raise SensorError(
                f"depth frame has shape {tuple(d.shape)}, expected (height, width) = {self.shape} "
                f"for this {self.config.width}x{self.config.height} camera"
            )
        if not np.issubdtype(d.dtype, np.floating):
            raise SensorError(f"depth frame has dtype {d.dtype}, expected float32 metres")
        return d

    def points(self, depth, stride: int = 1) -> np.ndarray:
        """Back-project a depth image to ``(N, 3)`` float64 points in the base frame (valid pixels only; every
        ``stride``-th pixel on both axes). Raises SensorError for a frame of the wrong size."""
        d = self.check_frame(depth)
        if stride < 1:
            raise SensorError(f"points: stride must be >= 1, got {stride}")
        c = self.config
        if stride > 1:
            rows = np.arange(0, c.height, stride)
            cols = np.arange(0, c.width, stride)
            idx = (rows[:, None] * c.width + cols[None, :]).ravel()
            z = d.reshape(-1)[idx].astype(np.float64)
        else:
            idx = None
            z = d.reshape(-1).astype(np.float64)
        ok = np.isfinite(z) & (z > 0)
        rays = self._d_opt if idx is None else self._d_opt[idx]
        p_opt = rays[ok] * z[ok, None]
        return p_opt @ self._R.T + self._t

    def project(self, points_base) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Base-frame points (N, 3) → pixel columns u, rows v (float, pixel centres at k + 0.5) and depths z;
        points behind the camera get z <= 0."""
        p = (np.asarray(points_base, float).reshape(-1, 3) - self._t) @ self._R  # base → optical
        c = self.config
        z = p[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = c.fx * p[:, 0] / z + 0.5 * c.width
            v = c.fy * p[:, 1] / z + 0.5 * c.height
        return u, v, z
