"""A pinhole RGB camera rendered by ray casting the same Scene the LiDARs see.

One ray per pixel; faces are coloured by material and shaded by a fixed directional light
(Lambert + ambient), the floor carries a 1 m checkerboard so that motion is visible, the ceiling
is plain, and colours fade slightly with distance. Output: (H, W, 3) uint8.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from lidarnav.errors import SensorError
from lidarnav.sensors.base import Faults, Mount, Sensor
from lidarnav.sensors.raycast import (
    FACE_BOTTOM,
    FACE_CEILING,
    FACE_CIRCLE,
    FACE_GROUND,
    FACE_NONE,
    FACE_TOP,
    cast_rays,
)

_LIGHT = np.array([0.45, 0.30, 0.84]) / np.linalg.norm([0.45, 0.30, 0.84])
_SKY = np.array([0.70, 0.80, 0.95])


@dataclass(frozen=True)
class CameraConfig:
    width: int = 160
    height: int = 120
    hfov_deg: float = 72.0
    max_range: float = 40.0
    ambient: float = 0.45
    fog: float = 0.02  # fraction of brightness lost per metre (saturating)
    noise_std: float = 0.0  # pixel noise, in 0..255 units
    mount: Mount = field(default_factory=lambda: Mount(0.1, 0.0, 0.5, 0.0))
    seed: int | None = 0

    def __post_init__(self) -> None:
        if self.width < 1 or self.height < 1:
            raise SensorError(f"Camera needs width, height >= 1, got {self.width}x{self.height}")
        if not 0 < self.hfov_deg < 180:
            raise SensorError(f"Camera hfov_deg must be in (0, 180), got {self.hfov_deg}")

    @property
    def focal(self) -> float:
        return 0.5 * self.width / math.tan(math.radians(self.hfov_deg) / 2)


class Camera(Sensor):
    name = "camera"

    def __init__(self, config: CameraConfig | None = None, faults: Faults | None = None, **kw) -> None:
        self.config = config or CameraConfig(**kw)
        super().__init__(self.config.mount, self.config.seed, faults)
        c = self.config
        f = c.focal
        u = (np.arange(c.width) + 0.5 - 0.5 * c.width) / f
        v = (np.arange(c.height) + 0.5 - 0.5 * c.height) / f
        U, V = np.meshgrid(u, v)  # (H, W)
        dy, dz = -U, -V  # camera x forward, y left, z up
        hn = np.sqrt(1.0 + dy * dy)
        self._az = np.arctan2(dy, 1.0).ravel()
        self._tz = (dz / hn).ravel()
        self._smax = np.full(self._az.shape, c.max_range)
        d = np.stack([np.ones_like(dy), dy, dz], -1).reshape(-1, 3)
        self._dirs = d / np.linalg.norm(d, axis=1, keepdims=True)  # camera frame, unit

    def intrinsics(self) -> np.ndarray:
        """K for the optical frame (x right, y down, z forward)."""
        c = self.config
        return np.array([[c.focal, 0, c.width / 2], [0, c.focal, c.height / 2], [0, 0, 1.0]])

    def render(self, packed, scene_id: int, origin: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """RGB (H, W, 3) uint8 and depth along the ray (H, W) float32 from origin [x, y, z, yaw]."""
        c = self.config
        A = packed.arrays
        s, prim, face = cast_rays(packed, scene_id, origin[None], self._az, self._tz, self._smax)
        s, prim, face = s[0], prim[0], face[0]
        yaw = origin[3]
        cy, sy = math.cos(yaw), math.sin(yaw)
        d = self._dirs
        dw = np.column_stack([cy * d[:, 0] - sy * d[:, 1], sy * d[:, 0] + cy * d[:, 1], d[:, 2]])
        hn = np.hypot(dw[:, 0], dw[:, 1])
        dist = np.where(np.isfinite(s), s / np.maximum(hn, 1e-12), np.inf)
        hit = np.where(
            np.isfinite(dist)[:, None], origin[None, :3] + dw * np.where(np.isfinite(dist), dist, 0)[:, None], 0
        )
        n = np.zeros((s.shape[0], 3))
        color = np.tile(_SKY, (s.shape[0], 1))
        scene = packed.scenes[scene_id]
        mats = packed.material_colors[scene_id]
        side = face >= 0
        n[side, 0] = A.hp_nx[face[side]]
        n[side, 1] = A.hp_ny[face[side]]
        circ = face == FACE_CIRCLE
        if circ.any():
            p = prim[circ]
            cx, cyy = A.p_cx[p], A.p_cy[p]
            nn = np.column_stack([hit[circ, 0] - cx, hit[circ, 1] - cyy])
            n[circ, :2] = nn / np.maximum(np.linalg.norm(nn, axis=1, keepdims=True), 1e-12)
        n[(face == FACE_TOP) | (face == FACE_GROUND)] = (0, 0, 1)
        n[(face == FACE_BOTTOM) | (face == FACE_CEILING)] = (0, 0, -1)
        solid = prim >= 0
        color[solid] = mats[A.p_mat[prim[solid]]]
        g = face == FACE_GROUND
        if g.any():
            checker = (np.floor(hit[g, 0]) + np.floor(hit[g, 1])) % 2 == 0
            color[g] = np.asarray(scene.ground_color) * np.where(checker, 1.12, 0.88)[:, None]
        color[face == FACE_CEILING] = scene.ceiling_color
        lit = face != FACE_NONE
        shade = c.ambient + (1 - c.ambient) * np.abs(n @ _LIGHT)
        fade = 1.0 / (1.0 + c.fog * np.where(lit, dist, 0.0))
        color[lit] *= (shade * fade)[lit, None]
        img = np.clip(color * 255.0, 0, 255).reshape(c.height, c.width, 3)
        if c.noise_std > 0:
            img = np.clip(img + self.rng.normal(0, c.noise_std, img.shape), 0, 255)
        depth = dist.reshape(c.height, c.width).astype(np.float32)
        return img.astype(np.uint8), depth

    def read(self, packed, scene_id: int, state) -> np.ndarray:
        img, _ = self.render(packed, scene_id, self.mount.world_origin(state))
        f = self.faults
        if f.any and f.active(state.t):
            if f.blackout:
                img = np.zeros_like(img)
            elif f.drop_prob > 0:
                img[self.rng.random(img.shape[:2]) < f.drop_prob] = 0
        return self._freeze(img, state.t)
