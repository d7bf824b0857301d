"""The robot's own pose estimate in the demonstrations (issue 26: relative targets from the estimated pose).

A policy evaluated with the target from the robot's estimate (``lidarnav eval il --localization scan_matching``,
the paper's laser_scan_matcher) was trained on targets from the true pose (``target_gt``) or from the wheels alone
(``target_odom``). ``ExpertConfig.pose_estimate = "scan_matching"`` records instead, as ``pose_odom`` /
``target_odom``, the estimate the evaluation gives the robot: wheel odometry corrected by PL-ICP on the VLP-16's
most horizontal ring, deskewed with the measured wheel twist — the same :class:`~lidarnav.navigation.localization.
Localizer` and ring extraction as ``eval il`` (``il_rollout._planar_points``). Train on it with
``train.target_source: odom``.
"""

from __future__ import annotations

import numpy as np

from lidarnav.errors import ConfigError

POSE_ESTIMATES = ("wheels", "scan_matching")


class PoseEstimator:
    """One tour's pose estimate: ``update(t, odom_pose, sweep, twist)`` after each odometry reading."""

    def __init__(self, mode: str, lidar3d) -> None:
        if mode not in POSE_ESTIMATES:
            raise ConfigError(f"pose_estimate must be one of {', '.join(POSE_ESTIMATES)}, got {mode!r}")
        self.mode = mode
        self.lidar = lidar3d
        self.ring = int(np.argmin(np.abs(lidar3d.elevations)))  # the scan matcher's planar scan
        self.loc = None

    def update(self, t: float, odom_pose, sweep, twist=(0.0, 0.0)) -> tuple[float, float, float]:
        """The estimate at ``t``: the wheels' pose, or the scan-matching localiser fed this sweep's ring."""
        if self.mode == "wheels":
            return tuple(float(v) for v in odom_pose)
        from lidarnav.eval.il_rollout import _planar_points
        from lidarnav.navigation.localization import Localizer

        pts = _planar_points(sweep, self.lidar, self.ring, twist=tuple(float(v) for v in twist))
        if self.loc is None:
            self.loc = Localizer("scan_matching")
            self.loc.reset(t, odom_pose, None, pts, t)
        else:
            self.loc.update(t, odom_pose, pts, t)
        return tuple(float(v) for v in self.loc.pose)
