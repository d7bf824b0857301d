"""The pan-tilt camera's frames into the robot's 3D map (paper 001 §3.8–3.9: "the captured images are converted into
3D maps"; issue 20).

The robot's pan-tilt camera is modelled as an RGB-D unit (an RGB camera alone gives no range; the paper does not say
how its images become 3D — a stereo or time-of-flight head is the usual answer): every ``period`` s of the
:class:`~lidarnav.navigation.landmark_aim.LandmarkAimer` it renders a frame at the joints' angles of that instant,
adds range noise ``σ = depth_noise · r²`` (a structured-light / stereo head's growth with range), back-projects every
``stride``-th pixel within ``max_range`` (:meth:`~lidarnav.sensors.pantilt.PanTiltCamera.base_points`) and puts it
into the map at the robot's *estimated* pose: each ``clear_every``-th ray clears the voxels it crosses, and the
points at least ``min_height`` above the floor (below that, a ground pixel's noise would read as an obstacle; the
VLP-16's ground segmentation sees kerbs) are marked — the path the fixed depth camera of paper 004 takes
(``NavigatorConfig.depth_camera``). The same frame gives the aimer its landmarks; then the aimer turns the joints
towards the navigator's frontier (else the goal).

Switch it on with ``NavigatorConfig(pantilt=True, pantilt_params={...})`` (:class:`PanTiltMapConfig` fields); the
landmark list the aimer is given is the street's surveyed poles (:func:`~lidarnav.navigation.landmark_aim.
scene_landmarks`). The true state enters only where the simulator renders the frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lidarnav.errors import ConfigError

__all__ = ["PanTiltMapConfig", "PanTiltMapper", "map_frame"]


@dataclass(frozen=True)
class PanTiltMapConfig:
    depth_noise: float = 0.0025  # m⁻¹: range σ = depth_noise · r² (about a D435i's)
    max_range: float = 6.0  # m: farther pixels are not mapped
    stride: int = 4  # every n-th pixel on both axes
    min_height: float = 0.15  # m above the floor: lower points are not marked (ground noise)
    clear_every: int = 2  # every n-th mapped ray clears the voxels it crosses

    def __post_init__(self) -> None:
        if not (self.depth_noise >= 0 and self.max_range > 0 and isinstance(self.stride, int) and self.stride >= 1
                and math.isfinite(self.min_height) and isinstance(self.clear_every, int) and self.clear_every >= 1):
            raise ConfigError(f"PanTiltMapConfig needs depth_noise >= 0, max_range > 0, integer stride >= 1 and "
                              f"clear_every >= 1, a finite min_height; got {self}")  # fmt: skip


def map_frame(sensed, cam, depth, pose, config: PanTiltMapConfig, band) -> int:
    """One frame's ray depths (rendered at ``cam``'s current joint angles) into ``sensed`` from the base pose
    ``pose`` = (x, y, yaw): every ``clear_every``-th ray clears the voxels it crosses, the points at least
    ``min_height`` above the floor are marked; returns the points marked. The robot's frames (noisy, at its
    estimate) and the judge's (clean, at the truth) go through here alike."""
    pts = cam.base_points(depth, config.stride, config.max_range)
    if not len(pts):
        return 0
    x, y, th = (float(v) for v in pose)
    cth, sth = math.cos(th), math.sin(th)
    w = np.column_stack([x + cth * pts[:, 0] - sth * pts[:, 1], y + sth * pts[:, 0] + cth * pts[:, 1], pts[:, 2]])
    m = cam.mount
    sensed.clear_rays((x + cth * m.x - sth * m.y, y + sth * m.x + cth * m.y, m.z), w[:: config.clear_every], band)
    return sensed.mark_points(w[w[:, 2] >= max(config.min_height, band[0])], band)


class PanTiltMapper:
    """The navigator's pan-tilt camera: frames into the map, landmarks and aiming (the module docstring).
    ``frames`` and ``points_marked`` count what it contributed; ``aimer.log`` is the judge's record of the aims."""

    def __init__(self, cam, landmarks, aim=None, config: PanTiltMapConfig | dict | None = None, seed: int = 0):
        from lidarnav.navigation.landmark_aim import LandmarkAimer

        self.cam = cam
        self.config = config if isinstance(config, PanTiltMapConfig) else PanTiltMapConfig(**(config or {}))
        self.aimer = LandmarkAimer(cam, landmarks, aim, seed=seed)
        self.rng = np.random.default_rng(seed + 1)
        self.frames = 0
        self.points_marked = 0
        self.frame_log: list[tuple[float, float, float]] = []  # (t, pan, tilt) of each frame: the judge's replay
        self._next = 0.0

    def reset(self) -> None:
        self.cam.reset()
        self.aimer.reset()
        self.frames = self.points_marked = 0
        self.frame_log.clear()
        self._next = 0.0

    def step(self, nav, target_xy) -> None:
        """After a sensing step of ``nav``: when a frame is due, render it, map it, find its landmarks and aim."""
        sim = nav.sim
        t = float(sim.state.t)
        if t < self._next - 1e-9 or target_xy is None:
            return
        self._next = t + self.aimer.config.period
        c = self.config
        self.cam.advance(t)
        _, depth = self.cam.render_at(sim.packed, 0, sim.state)  # the sensor's frame (the simulator renders it)
        self.frame_log.append((t, float(self.cam.pan), float(self.cam.tilt)))
        if nav.sensed is not None:
            r = depth.astype(np.float64)
            fin = np.isfinite(r)
            if c.depth_noise > 0:
                r[fin] = np.maximum(r[fin] + self.rng.normal(0.0, 1.0, int(fin.sum())) * c.depth_noise * r[fin] ** 2,
                                    1e-3)  # fmt: skip
            band = (nav.config.obstacle_band_low, nav.robot.height)
            self.points_marked += map_frame(nav.sensed, self.cam, r, nav.localizer.pose, c, band)
            self.frames += 1
        self.aimer.step(t, sim.packed, sim.state, nav.localizer.pose, target_xy, depth=depth)
