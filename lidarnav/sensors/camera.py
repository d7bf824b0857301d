"""A pinhole RGB camera rendered by ray casting the same Scene the LiDARs see.

One ray per pixel; faces are coloured by material and shaded by a fixed directional light
(Lambert + ambient), the floor carries a 1 m checkerboard so that motion is visible, the ceiling
is plain, and colours fade slightly with distance. Output: (H, W, 3) uint8 and a depth image.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba as nb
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
    RayFan,
    cast_fan,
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
    fog: float = 0.02  # brightness lost per metre (saturating: 1 / (1 + fog * d))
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


@nb.njit(cache=True, _nrt=False)
def _shade(
    s,
    prim,
    face,
    hp_nx,
    hp_ny,
    p_cx,
    p_cy,
    p_mat,
    dirs,
    yaw,
    ox,
    oy,
    oz,
    mat_colors,
    ground,
    ceil,
    sky,
    light,
    ambient,
    fog,
    out,
    depth,
):
    cy = math.cos(yaw)
    sy = math.sin(yaw)
    for k in range(s.shape[0]):
        f = face[k]
        if f == FACE_NONE:
            out[k, 0] = sky[0]
            out[k, 1] = sky[1]
            out[k, 2] = sky[2]
            depth[k] = np.inf
            continue
        dx = cy * dirs[k, 0] - sy * dirs[k, 1]
        dy = sy * dirs[k, 0] + cy * dirs[k, 1]
        dz = dirs[k, 2]
        hn = math.sqrt(dx * dx + dy * dy)
        dist = s[k] / hn if hn > 1e-12 else 0.0
        hx = ox + dx * dist
        hy = oy + dy * dist
        nx = 0.0
        ny = 0.0
        nz = 0.0
        if f >= 0:
            nx = hp_nx[f]
            ny = hp_ny[f]
        elif f == FACE_CIRCLE:
            p = prim[k]
            nx = hx - p_cx[p]
            ny = hy - p_cy[p]
            nn = math.sqrt(nx * nx + ny * ny)
            if nn > 0:
                nx /= nn
                ny /= nn
        elif f == FACE_TOP or f == FACE_GROUND:
            nz = 1.0
        elif f == FACE_BOTTOM or f == FACE_CEILING:
            nz = -1.0
        if f == FACE_GROUND:
            chk = 1.12 if (math.floor(hx) + math.floor(hy)) % 2 == 0 else 0.88
            r, g, b = ground[0] * chk, ground[1] * chk, ground[2] * chk
        elif f == FACE_CEILING:
            r, g, b = ceil[0], ceil[1], ceil[2]
        else:
            m = p_mat[prim[k]]
            r, g, b = mat_colors[m, 0], mat_colors[m, 1], mat_colors[m, 2]
        lam = abs(nx * light[0] + ny * light[1] + nz * light[2])
        k_shade = (ambient + (1.0 - ambient) * lam) / (1.0 + fog * dist)
        out[k, 0] = min(r * k_shade, 1.0)
        out[k, 1] = min(g * k_shade, 1.0)
        out[k, 2] = min(b * k_shade, 1.0)
        depth[k] = dist
        _ = dz


def camera_rays(c: CameraConfig, tilt: float = 0.0) -> tuple[RayFan, np.ndarray]:
    """The pixel rays of ``c`` with the optical axis raised ``tilt`` rad above the horizontal (0: level): the
    fan (azimuth, tan elevation, horizontal limit ``max_range``) and the unit directions (H*W, 3) in the camera
    body frame before its yaw (x forward, y left, z up)."""
    f = c.focal
    u = (np.arange(c.width) + 0.5 - 0.5 * c.width) / f
    v = (np.arange(c.height) + 0.5 - 0.5 * c.height) / f
    U, V = np.meshgrid(u, v)  # (H, W)
    d = np.stack([np.ones_like(U), -U, -V], -1).reshape(-1, 3)  # level body frame: x forward, y left, z up
    if tilt:
        ct, st = math.cos(tilt), math.sin(tilt)
        d = d @ np.array([[ct, 0.0, st], [0.0, 1.0, 0.0], [-st, 0.0, ct]])  # x_new = ct x - st z, z_new = st x + ct z
    hn = np.hypot(d[:, 0], d[:, 1])
    if not (hn > 1e-9).all():
        raise SensorError(f"camera tilt {math.degrees(tilt):.1f}° puts pixel rays straight up or down")
    fan = RayFan(np.arctan2(d[:, 1], d[:, 0]), d[:, 2] / hn, c.max_range)
    return fan, np.ascontiguousarray(d / np.linalg.norm(d, axis=1, keepdims=True))


class Camera(Sensor):
    name = "camera"
    exteroceptive = True

    def __init__(self, config: CameraConfig | None = None, faults: Faults | None = None, **kw) -> None:
        self.config = config or CameraConfig(**kw)
        super().__init__(self.config.mount, self.config.seed, faults)
        self.fan, self._dirs = camera_rays(self.config)

    def intrinsics(self) -> np.ndarray:
        """K for the optical frame (x right, y down, z forward)."""
        c = self.config
        return np.array([[c.focal, 0, c.width / 2], [0, c.focal, c.height / 2], [0, 0, 1.0]])

    def render(self, packed, scene_id: int, origin: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """RGB (H, W, 3) uint8 and ray depth (H, W) float32 (inf: sky) from origin [x, y, z, yaw]."""
        c = self.config
        A = packed.arrays
        s, prim, face = cast_fan(packed, scene_id, np.asarray(origin, float)[None], self.fan)
        scene = packed.scenes[scene_id]
        n = s.shape[1]
        rgb = np.empty((n, 3))
        depth = np.empty(n)
        _shade(
            s[0],
            prim[0],
            face[0],
            A.hp_nx,
            A.hp_ny,
            A.p_cx,
            A.p_cy,
            A.p_mat,
            self._dirs,
            float(origin[3]),
            float(origin[0]),
            float(origin[1]),
            float(origin[2]),
            packed.material_colors[scene_id],
            np.asarray(scene.ground_color, float),
            np.asarray(scene.ceiling_color, float),
            _SKY,
            _LIGHT,
            c.ambient,
            c.fog,
            rgb,
            depth,
        )
        img = (rgb * 255.0).reshape(c.height, c.width, 3)
        if c.noise_std > 0:
            img = np.clip(img + self.rng.normal(0, c.noise_std, img.shape), 0, 255)
        return img.astype(np.uint8), depth.reshape(c.height, c.width).astype(np.float32)

    def view(self, packed, scene_id: int, state) -> np.ndarray:
        """The clean RGB frame the camera sees at ``state`` (a subclass that moves the camera overrides this)."""
        return self.render(packed, scene_id, self.mount.world_origin(state))[0]

    def read(self, packed, scene_id: int, state) -> np.ndarray:
        img = self.view(packed, scene_id, state)
        f = self.faults
        if f.any and f.active(state.t):
            if f.blackout:
                img = np.zeros_like(img)
            elif f.drop_prob > 0:
                img[self.rng.random(img.shape[:2]) < f.drop_prob] = 0
        return self._freeze(img, state.t)
