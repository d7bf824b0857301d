"""Detection on the robot's whole 3D map, judged against a truth of the same sensors (paper 001 §3.8–3.9; issue 20).

:func:`lidarnav.eval.map_detection.score_maps` judges the planar layer against noise-free planar scans from the
true poses. The robot's map holds more: the VLP-16's voxel layer (what passes under the planar scan: pallets, table
tops) and, with ``NavigatorConfig.pantilt``, the pan-tilt camera's frames. :func:`truth_map_3d` builds the judge's
map of the same sensors — the planar scans, the VLP-16 sweeps (noise-free, no motion distortion, its ground returns
clearing but not marking, as the robot's ground segmentation intends) and the pan-tilt frames at the joint angles
each frame had (the mapper's ``frame_log``), all cast in the true scene from the true poses with the robot's map
rules (band, ranges, the camera's ``min_height``) — and :func:`whole_map` reads a map as one obstacle / unknown
layer, so ``score_maps(whole_map(robot), whole_map(truth))`` scores obstacle and frontier detection from the 3D map
and the images. The truth is the judge's, never the robot's.
"""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np

from lidarnav.errors import ConfigError

__all__ = ["truth_map_3d", "whole_map"]


def whole_map(sensed) -> SimpleNamespace:
    """A SensedMap as ``score_maps`` reads it, all its layers together (planar, voxel; obstacles and unknown)."""
    return SimpleNamespace(config=sensed.config, grid=sensed.grid, obstacles=sensed.obstacles, unknown=sensed.unknown)


def truth_map_3d(scene, trajectory, nav, bounds, every: int = 1, frames=(), planar=None):
    """The judge's SensedMap of ``nav``'s sensors (planar LiDAR, VLP-16, pan-tilt ``frames`` = [(t, pan, tilt)])
    cast noise-free in the true ``scene`` at the true poses ``trajectory`` (rows [t, x, y, theta, ...]); ``every``:
    a VLP-16 sweep at every n-th row (the planar scans at all). ``planar``: the planar truth of the same drive
    already cast (:func:`~lidarnav.eval.map_detection.truth_map`'s, or the local recorder's ``truth``): it is
    taken as it is (and extended in place) instead of casting the planar scans again — the layers are separate."""
    from lidarnav.eval.map_detection import _truth_caster
    from lidarnav.navigation.costmap_layers import SensedMap
    from lidarnav.robot import RobotState
    from lidarnav.sensors import packed_for
    from lidarnav.sensors.lidar import Lidar3D

    tr = np.asarray(trajectory, float)
    if tr.ndim != 2 or tr.shape[1] < 4 or len(tr) == 0 or not np.isfinite(tr[:, :4]).all():
        raise ConfigError(f"truth_map_3d: trajectory must be finite rows [t, x, y, theta, ...], got {tr.shape}")
    if nav.sensed is None or nav.lidar3d is None:
        raise ConfigError("truth_map_3d: the robot needs its own map and a VLP-16 (NavigatorConfig lidar3d=True)")
    if not (isinstance(every, int) and every >= 1):
        raise ConfigError(f"truth_map_3d: every must be an integer >= 1, got {every!r}")
    m = planar if planar is not None else SensedMap(nav.sensed.config, bounds=bounds)
    cast = None if planar is not None else _truth_caster(scene, nav.lidar, m)
    packed = packed_for(scene)
    l3 = Lidar3D(dataclasses.replace(nav.lidar3d.config, noise_std=0.0, dropout=0.0, motion_distortion=False,
                                     seed=0))  # fmt: skip
    m3 = l3.mount
    band = (nav.config.obstacle_band_low, nav.robot.height)
    for k, row in enumerate(tr):
        if cast is not None:
            cast(row)
        if k % every == 0:
            st = RobotState(float(row[1]), float(row[2]), float(row[3]), t=float(row[0]))
            sw = l3.read(packed, 0, st)
            x, y, _, yaw = m3.world_origin(st)
            m.update_cloud((x, y, yaw), m3.z, sw.range_image, sw.elevations, sw.azimuths, band,
                           max_range=m.config.obstacle_range, no_mark=sw.ground)  # fmt: skip
    if len(frames) and nav.pantilt is not None:
        _truth_frames(m, tr, nav, packed, frames, band)
    return m


def _truth_frames(m, tr, nav, packed, frames, band) -> None:
    """The pan-tilt frames noise-free at the logged joint angles and the true poses of their times."""
    from lidarnav.navigation.pantilt_mapping import map_frame
    from lidarnav.robot import RobotState
    from lidarnav.sensors import PanTiltCamera

    pm = nav.pantilt
    cam = PanTiltCamera(pm.cam.config, pm.cam.pantilt)
    times = tr[:, 0]
    for t, pan, tilt in frames:
        row = tr[int(np.clip(np.searchsorted(times, float(t) - 1e-9), 0, len(tr) - 1))]
        st = RobotState(float(row[1]), float(row[2]), float(row[3]), t=float(row[0]))
        cam.pan = cam.pan_target = float(pan)
        cam.tilt = cam.tilt_target = float(tilt)
        _, depth = cam.render_at(packed, 0, st)
        map_frame(m, cam, depth, (st.x, st.y, st.theta), pm.config, band)
