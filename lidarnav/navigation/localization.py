"""The robot's own pose estimate, from what its sensors told it.

Modes:

- ``ground_truth`` — the true pose (an oracle: unit tests, experts; never the default of an evaluation).
- ``odometry`` — wheel odometry alone: it drifts with slip and calibration error.
- ``lidar_odometry`` — wheel odometry corrected by the 3D LiDAR's odometry (:class:`~lidarnav.slam.voxel_odometry.
  VoxelOdometry`, KISS-ICP's recipe: each sweep registered against a voxel map of the sweeps before it), the wheel
  odometry's motion since the last sweep as the initial guess; the sweep's registered pose, projected to the plane
  and moved from the LiDAR to the base by the mount, gives the estimate at the sweep's stamp (paper 001's LiDAR
  odometry: a planar scanner slides along a featureless street, a multi-line one sees kerbs, poles and façades).
  Each sweep is first deskewed to its stamp with the wheels' twist (per-point times) and its floor removed (points
  less than ``FLOOR_CLEARANCE`` above a flat floor at the mount's height: the floor's rings are circles about the
  sensor that move with it, and matched they pull the estimate back to standing still — along a generated street
  the forward motion read 0.85× the true one with them, 0.99× without). Needs the sweeps (``update(...,
  sweep=...)``) and the LiDAR's mount; a failed registration leaves the correction.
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

MODES = ("ground_truth", "odometry", "scan_matching", "lidar_odometry")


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
        lidar_mount=None,
        voxel_config=None,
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
        if mode == "lidar_odometry" and lidar_mount is None:
            raise ConfigError("localization lidar_odometry needs the 3D LiDAR's mount (x, y, z, yaw) on the base")
        self.lidar_mount = None if lidar_mount is None else np.array([float(lidar_mount[0]), float(lidar_mount[1]),
                                                                         float(lidar_mount[3])])  # fmt: skip
        self._mount_z = 0.0 if lidar_mount is None else float(lidar_mount[2])
        self.voxel_config = voxel_config
        self._vo = None
        self._vo_last: tuple[float, np.ndarray] | None = None  # (stamp, T_anchor_lidar) of the last registered sweep
        self._anchor = None  # the first sweep's LiDAR pose in the map (SE2)

    @property
    def pose(self) -> tuple[float, float, float]:
        return self._pose

    def reset(self, t: float, odom_pose, start_pose=None, scan_points=None, scan_t: float | None = None) -> None:
        """``start_pose``: the start the task gives the robot (BARN's start; an episode's start), None = the
        odometry's own first pose; for the ``ground_truth`` oracle it is the true pose."""
        self._hist.clear()
        self._keyframe = None
        self.stats = {"matches": 0, "failed": 0}
        self._vo, self._vo_last, self._anchor = None, None, None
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

    def update(self, t: float, odom_pose, scan_points=None, scan_t: float | None = None, oracle_pose=None,
               sweep=None, sweep_t: float | None = None):
        """Add the odometry reading at ``t`` (and a scan taken at ``scan_t``, default ``t``); returns the estimate.
        ``oracle_pose``: the true pose, required by and only accepted in the ``ground_truth`` mode. ``sweep``: the
        3D LiDAR's points ``(N, 3)`` in its frame (or a PointCloud), taken at ``sweep_t`` (``lidar_odometry``)."""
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
        if self.mode == "lidar_odometry" and sweep is not None:
            self._lidar_odometry(sweep, float(t if sweep_t is None else sweep_t))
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

    def _lidar_odometry(self, sweep, ts: float) -> None:
        from lidarnav.errors import MatchError
        from lidarnav.slam.voxel_odometry import VoxelOdometry

        m = self.lidar_mount
        odom_ts = self.odom_at(ts)
        sweep = self._above_floor(self._deskewed(sweep, ts))
        if self._vo is None:  # the first sweep anchors the LiDAR odometry's frame at the estimate
            self._vo = VoxelOdometry(self.voxel_config)
            self._anchor = se2_compose(se2_compose(self._corr, odom_ts), m)
            try:
                step = self._vo.step(sweep)
            except MatchError:
                self._vo = None
                return
            self._vo_last = (ts, step.pose)
            return
        t_prev, T_prev = self._vo_last
        # the wheels' motion of the LiDAR since the last sweep, on top of its last registered pose
        d_base = se2_between(self.odom_at(t_prev), odom_ts)
        d_lidar = se2_compose(se2_compose(se2_inverse(m), d_base), m)
        guess = T_prev @ _se3_from_se2(d_lidar)
        self.stats["matches"] += 1
        try:
            step = self._vo.step(sweep, guess=guess)
        except MatchError:  # the wheels' guess stands in as the reference, so the next delta stays short
            self.stats["failed"] += 1
            self._vo_last = (ts, guess)
            return
        T = step.pose
        lidar_in_anchor = np.array([T[0, 3], T[1, 3], math.atan2(T[1, 0], T[0, 0])])
        est = se2_compose(se2_compose(self._anchor, lidar_in_anchor), se2_inverse(m))
        self._corr = se2_compose(est, se2_inverse(odom_ts))
        self._vo_last = (ts, T)

    def _deskewed(self, sweep, ts: float):
        """A sweep with per-point times (a PointCloud with a ``t`` field, 0 … one period, its stamp at the end)
        re-expressed at its stamp with the wheels' twist over the last period (KISS-ICP deskews with a constant
        velocity the same way); other sweeps as they are."""
        from lidarnav.perception.deskew import deskew
        from lidarnav.pointcloud import PointCloud

        if not isinstance(sweep, PointCloud) or "t" not in sweep.fields or len(sweep) == 0:
            return sweep
        t = np.asarray(sweep.fields["t"], dtype=float)
        period = float(t.max()) * len(np.unique(t)) / max(len(np.unique(t)) - 1, 1) if t.size else 0.1
        period = period if period > 0 else 0.1
        d = se2_between(self.odom_at(ts - period), self.odom_at(ts))
        v = math.copysign(math.hypot(float(d[0]), float(d[1])), float(d[0])) / period
        w = _wrap(float(d[2])) / period
        mx, my, myaw = (float(x) for x in self.lidar_mount)
        return deskew(sweep, (v, w), sweep_period=period, mount=(mx, my, self._mount_z, myaw))

    def _above_floor(self, sweep):
        """The sweep's points higher than ``FLOOR_CLEARANCE`` above a flat floor at the mount's height below: the
        floor's rings are circles about the sensor that move with it, and matched against the map they pull the
        estimate back to standing still (along a street nothing else constrains the motion that strongly)."""
        from lidarnav.pointcloud import PointCloud

        xyz = sweep.xyz if isinstance(sweep, PointCloud) else np.asarray(sweep, dtype=float)
        keep = xyz[:, 2] > -self._mount_z + FLOOR_CLEARANCE
        return xyz[keep]


FLOOR_CLEARANCE = 0.15  # m


def _se3_from_se2(p) -> np.ndarray:
    c, s = math.cos(float(p[2])), math.sin(float(p[2]))
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[0, 3], T[1, 3] = float(p[0]), float(p[1])
    return T
