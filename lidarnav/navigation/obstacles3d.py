"""3D obstacles for the local costmap (paper 004 §3.3–3.4, issue 22): the live VLP-16 sweep and the depth image,
ground removed by the sector line-fit segmentation (:class:`~lidarnav.perception.ground.GroundLineFit`).

Per control step (:meth:`Obstacles3D.process`): the sweep's valid returns (LiDAR frame) and the depth frame's
points (back-projected to the base frame, up to ``depth_max_range`` from the camera, every ``depth_stride``-th
pixel, moved into the LiDAR frame where the line fit works) are segmented *together* (as in ``map build``); a
point is ground when the line fit says so *and* it lies within ``ground_tolerance`` of the fit's prior plane (a
new ground line may start on a pallet's top; a 0.12 m pallet must stay an obstacle). What comes out:

- ``no_mark``: a (rings, azimuths) mask of the sweep's range image, True where the return is ground — the voxel
  layer (:meth:`~lidarnav.navigation.costmap_layers.SensedMap.update_cloud`) clears along those rays but never
  marks their end points;
- ``points``: the non-ground points (LiDAR and camera) inside the robot's height ``band`` above the floor, in the
  base frame — merged into the controller's scan; the camera's share (:attr:`Obstacles3D.camera_points`) is marked
  into the voxel layer (the sweep's own points are marked by its rays).

Only sensor data enters here (the simulator's own ground labels are not used).
"""

from __future__ import annotations

import math

import numpy as np

from lidarnav.errors import ConfigError


class Obstacles3D:
    """``Obstacles3D(lidar_mount, band, camera=None, ...)``; ``process(sweep, depth)`` → (no_mark, points)."""

    def __init__(
        self,
        lidar_mount,
        band: tuple[float, float],
        camera=None,
        ground_tolerance: float = 0.05,
        depth_stride: int = 2,
        depth_max_range: float = 3.0,
        r_max: float = 15.0,
    ) -> None:
        from lidarnav.perception.ground import GroundLineFit

        lo, hi = (float(v) for v in band)
        if not (0 <= lo < hi):
            raise ConfigError(f"Obstacles3D: band must be (low, high) with 0 <= low < high, got {band!r}")
        if not (depth_stride >= 1 and depth_max_range > 0 and ground_tolerance > 0):
            raise ConfigError("Obstacles3D: depth_stride >= 1, depth_max_range > 0, ground_tolerance > 0 needed")
        self.mount = lidar_mount
        self.band = (lo, hi)
        self.camera = camera
        self.ground_tolerance = float(ground_tolerance)
        self.depth_stride = int(depth_stride)
        self.depth_max_range = float(depth_max_range)
        self.fit = GroundLineFit(
            sensor_height=float(lidar_mount.z), max_dist_to_line=self.ground_tolerance, r_max=r_max
        )
        self.last_info: dict = {}
        self.camera_points = np.zeros((0, 3))  # the camera's share of the last ``points``
        self.camera_returns = np.zeros((0, 3))  # every camera return of the last frame (base frame), for clearing

    def _to_lidar(self, pb: np.ndarray) -> np.ndarray:
        m = self.mount
        dx, dy = pb[:, 0] - m.x, pb[:, 1] - m.y
        c, s = math.cos(m.yaw), math.sin(m.yaw)
        return np.stack([c * dx + s * dy, -s * dx + c * dy, pb[:, 2] - m.z], 1)

    def _to_base(self, pl: np.ndarray) -> np.ndarray:
        m = self.mount
        c, s = math.cos(m.yaw), math.sin(m.yaw)
        return np.stack([c * pl[:, 0] - s * pl[:, 1] + m.x, s * pl[:, 0] + c * pl[:, 1] + m.y, pl[:, 2] + m.z], 1)

    def process(self, sweep=None, depth=None) -> tuple[np.ndarray | None, np.ndarray]:
        """``sweep``: a :class:`~lidarnav.sensors.lidar.Lidar3DScan` or None; ``depth``: a DepthFrame / (H, W)
        image or None (a frame of the wrong size raises :class:`~lidarnav.errors.SensorError`)."""
        parts = []
        ring = az = None
        self.camera_returns = np.zeros((0, 3))
        if sweep is not None:
            cl = sweep.cloud
            xyz = np.asarray(cl.xyz, np.float64)
            ok = np.isfinite(xyz).all(axis=1)
            parts.append(xyz[ok])
            ring = np.asarray(cl.fields["ring"])[ok].astype(np.int64)
            A = len(sweep.azimuths)
            az = (
                np.round((np.asarray(cl.fields["azimuth"], np.float64)[ok] + math.pi) / (2 * math.pi / A)).astype(
                    np.int64
                )
                % A
            )
        n_l = parts[0].shape[0] if parts else 0
        if depth is not None and self.camera is not None:
            img = getattr(depth, "depth", depth)
            pb = self.camera.points(img, stride=self.depth_stride)
            cm = self.camera.mount
            pb = pb[np.hypot(pb[:, 0] - cm.x, pb[:, 1] - cm.y) <= self.depth_max_range]
            self.camera_returns = pb
            parts.append(self._to_lidar(pb))
        xyz = np.concatenate(parts) if parts else np.zeros((0, 3))
        if xyz.shape[0]:
            ground, _, (pa, pb_, pc) = self.fit.segment(xyz)
            ground &= np.abs(xyz[:, 2] - (pa * xyz[:, 0] + pb_ * xyz[:, 1] + pc)) <= self.ground_tolerance
        else:
            ground = np.zeros(0, bool)
        no_mark = None
        if sweep is not None:
            no_mark = np.zeros(np.asarray(sweep.range_image).shape, bool)
            g = ground[:n_l]
            no_mark[ring[g], az[g]] = True
        base = self._to_base(xyz)
        lo, hi = self.band
        keep = ~ground & (base[:, 2] >= lo) & (base[:, 2] <= hi)
        self.last_info = {"points": int(xyz.shape[0]), "ground": int(ground.sum()), "obstacle": int(keep.sum())}
        cam = np.zeros(xyz.shape[0], bool)
        cam[n_l:] = True
        self.camera_points = base[keep & cam]
        return no_mark, base[keep]
