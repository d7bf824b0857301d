"""The robot's own pose estimate, from what its sensors told it.

Modes:

- ``ground_truth`` — the true pose (an oracle: unit tests, experts; never the default of an evaluation).
- ``odometry`` — wheel odometry alone: it drifts with slip and calibration error.
- ``scan_matching`` — wheel odometry corrected by scan matching (as laser_scan_matcher / a LiDAR odometry
  front end): each scan is registered by PL-ICP (:mod:`lidarnav.slam.icp2d`) against the last keyframe scan,
  with the odometry as the initial guess. The estimate is kept as a correction ``C`` on top of the raw
  odometry (the ``odom → map`` transform of a ROS system): ``estimate(t) = C ⊕ odom(t)``. A scan is matched
  at its own time stamp (it is ``scan_delay`` old under the realism layer): the odometry is interpolated to
  that time, the match gives the estimate there, and ``C`` carries the correction to the present. A failed
  match (degenerate geometry, too few points) leaves ``C`` as it is. A new keyframe is taken after
  ``keyframe_distance`` / ``keyframe_angle`` of motion.

The start pose is given (the task gives it to a real robot too: BARN's start, an episode's start); from there
on only odometry and scans move the estimate.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.geometry import se2_between, se2_compose, se2_inverse

MODES = ("ground_truth", "odometry", "scan_matching")


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class Localizer:
    """``reset(t, odom_pose, start_pose, scan_points, scan_t)`` at the start, then ``update(...)`` every step;
    :attr:`pose` is the estimate. ``scan_points`` are (M, 2) obstacle points in the base frame. Only the
    ``ground_truth`` oracle takes the true pose (``oracle_pose``); any other mode refuses it, so a caller cannot
    let the truth into an estimate by accident."""

    def __init__(
        self,
        mode: str = "scan_matching",
        keyframe_distance: float = 0.3,
        keyframe_angle: float = 0.3,
        icp_config=None,
        history_s: float = 1.0,
    ) -> None:
        if mode not in MODES:
            raise ConfigError(f"localization must be one of {MODES}, got {mode!r}")
        if not (keyframe_distance > 0 and keyframe_angle > 0):
            raise ConfigError("keyframe_distance and keyframe_angle must be > 0")
        self.mode = mode
        self.keyframe_distance = float(keyframe_distance)
        self.keyframe_angle = float(keyframe_angle)
        self.icp_config = icp_config
        self.history_s = float(history_s)
        self._hist: deque = deque()
        self._corr = np.zeros(3)
        self._keyframe = None
        self._pose = (0.0, 0.0, 0.0)
        self.stats = {"matches": 0, "failed": 0}

    @property
    def pose(self) -> tuple[float, float, float]:
        return self._pose

    def reset(self, t: float, odom_pose, start_pose=None, scan_points=None, scan_t: float | None = None) -> None:
        """``start_pose``: the start the task gives the robot (BARN's start; an episode's start), None = the
        odometry's own first pose; for the ``ground_truth`` oracle it is the true pose."""
        self._hist.clear()
        self._keyframe = None
        self.stats = {"matches": 0, "failed": 0}
        odom = np.asarray(odom_pose, dtype=float)
        # the start is known: the correction maps the odometry's first pose onto it
        start = odom if start_pose is None else np.asarray(start_pose, dtype=float)
        self._corr = se2_compose(start, se2_inverse(odom))
        oracle = start_pose if self.mode == "ground_truth" else None
        self.update(t, odom_pose, scan_points, scan_t, oracle_pose=oracle)

    def odom_at(self, t: float) -> np.ndarray:
        """The raw odometry pose at time ``t`` (linear between recorded readings)."""
        h = self._hist
        if not h:
            raise ConfigError("Localizer: no odometry yet (call reset first)")
        if t >= h[-1][0]:
            return h[-1][1]
        if t <= h[0][0]:
            return h[0][1]
        for i in range(len(h) - 1, 0, -1):
            if h[i - 1][0] <= t:
                (ta, a), (tb, b) = h[i - 1], h[i]
                f = (t - ta) / max(tb - ta, 1e-12)
                return np.array([a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), a[2] + f * _wrap(b[2] - a[2])])
        return h[0][1]

    def pose_at(self, t: float) -> np.ndarray:
        """The estimate at an earlier time ``t`` (the correction on the odometry interpolated to ``t``): where a
        delayed scan was taken from. Not for the oracle, which keeps no history."""
        if self.mode == "ground_truth":
            raise ConfigError("Localizer(ground_truth) keeps no history; ask the simulator for the past true pose")
        return se2_compose(self._corr, self.odom_at(t))

    def update(self, t: float, odom_pose, scan_points=None, scan_t: float | None = None, oracle_pose=None):
        """Add the odometry reading at ``t`` (and a scan taken at ``scan_t``, default ``t``); returns the estimate.
        ``oracle_pose``: the true pose, required by and only accepted in the ``ground_truth`` mode."""
        if self.mode == "ground_truth":
            if oracle_pose is None:
                raise ConfigError("Localizer(ground_truth) needs the true pose")
            self._pose = tuple(float(v) for v in oracle_pose)
            return self._pose
        if oracle_pose is not None:
            raise ConfigError(f"Localizer({self.mode}) estimates the pose from sensors; it takes no true pose")
        odom = np.asarray(odom_pose, dtype=float).copy()
        self._hist.append((float(t), odom))
        while len(self._hist) > 2 and self._hist[0][0] < t - self.history_s:
            self._hist.popleft()
        if self.mode == "scan_matching" and scan_points is not None:
            self._match(np.asarray(scan_points, dtype=float), float(t if scan_t is None else scan_t))
        est = se2_compose(self._corr, odom)
        self._pose = (float(est[0]), float(est[1]), _wrap(float(est[2])))
        return self._pose

    def _match(self, pts: np.ndarray, ts: float) -> None:
        from lidarnav.slam.icp2d import ReferenceScan, match_scans

        odom_ts = self.odom_at(ts)
        guess = se2_compose(self._corr, odom_ts)
        if self._keyframe is None:
            if len(pts) >= 10:
                self._keyframe = (ReferenceScan(pts, self.icp_config), guess.copy())
            return
        ref, kf = self._keyframe
        init = se2_between(kf, guess)
        self.stats["matches"] += 1
        res = match_scans(ref, pts, tuple(float(v) for v in init), self.icp_config) if len(pts) >= 10 else None
        if res is None or not res.valid:
            self.stats["failed"] += 1
            est = guess
        else:
            est = se2_compose(kf, np.asarray(res.pose, dtype=float))
            self._corr = se2_compose(est, se2_inverse(odom_ts))
        moved = math.hypot(est[0] - kf[0], est[1] - kf[1])
        turned = abs(_wrap(float(est[2] - kf[2])))
        if moved >= self.keyframe_distance or turned >= self.keyframe_angle:
            self._keyframe = (ReferenceScan(pts, self.icp_config), np.asarray(est, dtype=float).copy())
