"""An RGB camera on an actuated pan-tilt unit (paper 001 §3, issue 20).

The paper's robot carries its camera on a pan-tilt mechanism that points it at the frontier or goal it is heading
for. Here the unit is a :class:`PanTiltCamera`: the pinhole :class:`~lidarnav.sensors.camera.Camera` whose
optical axis is turned by two joints on its mount —

- **pan** about the mount's vertical axis (0 = the mount's yaw, + to the left), within
  ``[pan_min_deg, pan_max_deg]``;
- **tilt**, the optical axis' elevation above the horizontal after the pan (+ up), within
  ``[tilt_min_deg, tilt_max_deg]``.

Each joint moves towards its commanded angle at no more than its rate limit (``pan_rate_deg``,
``tilt_rate_deg``, deg/s; a servo unit, not an instantaneous change): the unit integrates its motion up to the
time stamp of each frame it renders (:meth:`PanTiltCamera.advance`), so a frame shows the joints where they were
at that instant. Both joints are part of the camera's extrinsics (:meth:`PanTiltCamera.extrinsics`, the
4 × 4 base → optical transform at the current angles), which is what turns a camera pose recovered from known
landmarks (the normalised DLT of :mod:`lidarnav.slam.camera_pose`) into the robot's pose
(:func:`base_pose_from_camera`), and what :meth:`PanTiltCamera.aim` inverts to point the camera at a world point
from an estimated base pose. A command or aim outside the joint limits, or non-finite, raises
:class:`~lidarnav.errors.SensorError` naming the value and the limit (``clip=True`` saturates instead).

Defaults are those of a small servo pan-tilt unit (±170° pan at 90°/s, −60° … +30° tilt at 60°/s); set yours.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lidarnav.errors import SensorError
from lidarnav.sensors.base import Faults
from lidarnav.sensors.camera import Camera, CameraConfig, camera_rays

__all__ = ["PanTiltCamera", "PanTiltConfig", "base_pose_from_camera"]

# optical (x right, y down, z forward) → camera body (x forward, y left, z up)
_OPT_TO_BODY = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


@dataclass(frozen=True)
class PanTiltConfig:
    pan_min_deg: float = -170.0
    pan_max_deg: float = 170.0
    tilt_min_deg: float = -60.0
    tilt_max_deg: float = 30.0
    pan_rate_deg: float = 90.0  # deg/s
    tilt_rate_deg: float = 60.0  # deg/s
    pan0_deg: float = 0.0  # the joints' angles at reset
    tilt0_deg: float = 0.0

    def __post_init__(self) -> None:
        vals = [getattr(self, f) for f in self.__dataclass_fields__]
        if not all(math.isfinite(v) for v in vals):
            raise SensorError(f"PanTiltConfig needs finite values, got {vals}")
        if not (-180.0 < self.pan_min_deg <= self.pan0_deg <= self.pan_max_deg < 180.0):
            raise SensorError(f"PanTiltConfig needs -180 < pan_min <= pan0 <= pan_max < 180, got "
                              f"{self.pan_min_deg}, {self.pan0_deg}, {self.pan_max_deg}")  # fmt: skip
        if not (-90.0 < self.tilt_min_deg <= self.tilt0_deg <= self.tilt_max_deg < 90.0):
            raise SensorError(f"PanTiltConfig needs -90 < tilt_min <= tilt0 <= tilt_max < 90, got "
                              f"{self.tilt_min_deg}, {self.tilt0_deg}, {self.tilt_max_deg}")  # fmt: skip
        if not (self.pan_rate_deg > 0 and self.tilt_rate_deg > 0):
            raise SensorError(f"PanTiltConfig rates must be > 0, got {self.pan_rate_deg}, {self.tilt_rate_deg}")


class PanTiltCamera(Camera):
    """A :class:`Camera` whose optical axis is turned by a rate-limited pan and tilt (module docstring)."""

    name = "pantilt_camera"

    def __init__(
        self,
        config: CameraConfig | None = None,
        pantilt: PanTiltConfig | None = None,
        faults: Faults | None = None,
        **kw,
    ) -> None:
        super().__init__(config, faults, **kw)
        self.pantilt = pantilt or PanTiltConfig()
        self._fan_tilt = 0.0  # the tilt the cached rays (self.fan, self._dirs) were built for
        self._reset_joints()

    def _reset_joints(self) -> None:
        p = self.pantilt
        self.pan = self.pan_target = math.radians(p.pan0_deg)
        self.tilt = self.tilt_target = math.radians(p.tilt0_deg)
        self._t: float | None = None

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self._reset_joints()

    # -- the joints ------------------------------------------------------------------------------
    def _check(self, what: str, value: float, lo_deg: float, hi_deg: float, clip: bool) -> float:
        if not math.isfinite(value):
            raise SensorError(f"pan-tilt {what} target must be finite, got {value!r}")
        lo, hi = math.radians(lo_deg), math.radians(hi_deg)
        if clip or lo - 1e-12 <= value <= hi + 1e-12:
            return min(max(value, lo), hi)
        raise SensorError(
            f"pan-tilt {what} target {math.degrees(value):.2f}° is outside the joint's range [{lo_deg:g}°, {hi_deg:g}°]"
        )

    def command(self, pan: float, tilt: float, clip: bool = False) -> tuple[float, float]:
        """Set the joints' targets (rad); returns them (saturated when ``clip``)."""
        p = self.pantilt
        self.pan_target = self._check("pan", float(pan), p.pan_min_deg, p.pan_max_deg, clip)
        self.tilt_target = self._check("tilt", float(tilt), p.tilt_min_deg, p.tilt_max_deg, clip)
        return self.pan_target, self.tilt_target

    def advance(self, t: float) -> None:
        """Move both joints towards their targets up to time ``t`` (s) at their rate limits."""
        if self._t is None or t <= self._t:
            self._t = float(t) if self._t is None else max(self._t, float(t))
            return
        dt = float(t) - self._t
        self._t = float(t)
        for joint, rate in (("pan", self.pantilt.pan_rate_deg), ("tilt", self.pantilt.tilt_rate_deg)):
            cur, tgt = getattr(self, joint), getattr(self, joint + "_target")
            step = math.radians(rate) * dt
            setattr(self, joint, tgt if abs(tgt - cur) <= step else cur + math.copysign(step, tgt - cur))

    def settle_time(self) -> float:
        """Seconds until both joints reach their targets."""
        p = self.pantilt
        return max(abs(self.pan_target - self.pan) / math.radians(p.pan_rate_deg),
                   abs(self.tilt_target - self.tilt) / math.radians(p.tilt_rate_deg))  # fmt: skip

    def aim(self, target_xyz, base_pose, clip: bool = False) -> tuple[float, float]:
        """Command the joints so the optical axis passes through the world point ``target_xyz`` seen from the
        base pose ``base_pose`` = (x, y, yaw) — the robot's *estimate*, not the truth; returns (pan, tilt)."""
        tx, ty, tz = (float(v) for v in target_xyz)
        x, y, yaw = (float(v) for v in base_pose)
        if not all(math.isfinite(v) for v in (tx, ty, tz, x, y, yaw)):
            raise SensorError(f"pan-tilt aim needs a finite target and pose, got {target_xyz!r}, {base_pose!r}")
        m = self.mount
        cx = x + math.cos(yaw) * m.x - math.sin(yaw) * m.y
        cy = y + math.sin(yaw) * m.x + math.cos(yaw) * m.y
        dx, dy, dz = tx - cx, ty - cy, tz - m.z
        if math.hypot(dx, dy) < 1e-6:
            raise SensorError(f"pan-tilt aim: target {target_xyz!r} is straight above or below the camera")
        pan = _wrap(math.atan2(dy, dx) - yaw - m.yaw)
        tilt = math.atan2(dz, math.hypot(dx, dy))
        return self.command(pan, tilt, clip)

    # -- geometry --------------------------------------------------------------------------------
    def body_rotation(self) -> np.ndarray:
        """Camera body frame (x along the optical axis, y left, z up) → base frame at the current angles."""
        a = self.mount.yaw + self.pan
        ca, sa, ct, st = math.cos(a), math.sin(a), math.cos(self.tilt), math.sin(self.tilt)
        Rz = np.array([[ca, -sa, 0.0], [sa, ca, 0.0], [0.0, 0.0, 1.0]])
        Ry = np.array([[ct, 0.0, -st], [0.0, 1.0, 0.0], [st, 0.0, ct]])  # raises x towards +z by the tilt
        return Rz @ Ry

    def extrinsics(self) -> np.ndarray:
        """4 × 4 T_base_optical at the current pan and tilt (optical: x right, y down, z forward)."""
        T = np.eye(4)
        T[:3, :3] = self.body_rotation() @ _OPT_TO_BODY
        T[:3, 3] = (self.mount.x, self.mount.y, self.mount.z)
        return T

    # -- rendering -------------------------------------------------------------------------------
    def render_at(self, packed, scene_id: int, state) -> tuple[np.ndarray, np.ndarray]:
        """RGB and depth at the joints' current angles (without advancing them)."""
        if self.tilt != self._fan_tilt:
            self.fan, self._dirs = camera_rays(self.config, self.tilt)
            self._fan_tilt = self.tilt
        origin = self.mount.world_origin(state)
        origin[3] += self.pan
        return self.render(packed, scene_id, origin)

    def base_points(self, depth, stride: int = 1, max_range: float = math.inf) -> np.ndarray:
        """(N, 3) base-frame points of a depth frame (the ray lengths :meth:`render_at` returns) rendered at the
        joints' current angles: every ``stride``-th pixel on both axes whose depth is finite and ≤ ``max_range``.
        ``SensorError`` for a frame of another size or a stride < 1."""
        d = np.asarray(depth, dtype=np.float64)
        c = self.config
        if d.shape != (c.height, c.width):
            raise SensorError(f"pan-tilt depth frame has shape {d.shape}, expected (height, width) = "
                              f"{(c.height, c.width)}")
        if not (isinstance(stride, int) and stride >= 1):
            raise SensorError(f"base_points: stride must be an integer >= 1, got {stride!r}")
        if self.tilt != self._fan_tilt:  # the rays of the current tilt (render_at builds them the same way)
            self.fan, self._dirs = camera_rays(self.config, self.tilt)
            self._fan_tilt = self.tilt
        idx = (np.arange(0, c.height, stride)[:, None] * c.width + np.arange(0, c.width, stride)[None, :]).ravel()
        r = d.reshape(-1)[idx]
        ok = np.isfinite(r) & (r > 0) & (r <= max_range)
        dirs = self._dirs[idx[ok]] * r[ok, None]
        a = self.mount.yaw + self.pan
        ca, sa = math.cos(a), math.sin(a)
        m = self.mount
        return np.column_stack([m.x + ca * dirs[:, 0] - sa * dirs[:, 1], m.y + sa * dirs[:, 0] + ca * dirs[:, 1],
                                m.z + dirs[:, 2]])

    def view(self, packed, scene_id: int, state) -> np.ndarray:
        """The frame at ``state``: the joints moved on to its time stamp first (``read`` adds the faults)."""
        self.advance(state.t)
        return self.render_at(packed, scene_id, state)[0]


def base_pose_from_camera(R: np.ndarray, t: np.ndarray, T_base_optical: np.ndarray) -> tuple[float, float, float]:
    """The robot's planar pose (x, y, yaw) from a camera pose ``x_cam = R X_world + t`` (as
    :mod:`lidarnav.slam.camera_pose` returns it) and the camera's extrinsics at the frame's pan and tilt."""
    T_opt_world = np.eye(4)
    T_opt_world[:3, :3], T_opt_world[:3, 3] = np.asarray(R, float), np.asarray(t, float).ravel()
    T_world_base = np.linalg.inv(T_opt_world) @ np.linalg.inv(np.asarray(T_base_optical, float))
    if not np.isfinite(T_world_base).all():
        raise SensorError("base_pose_from_camera: non-finite camera pose or extrinsics")
    return float(T_world_base[0, 3]), float(T_world_base[1, 3]), math.atan2(T_world_base[1, 0], T_world_base[0, 0])
