"""The in-memory form of a recorded 2D laser log, shared by the CARMEN and ROS-bag readers and by SLAM.

A log is a time-ordered list of :class:`ScanRecord`: one planar scan (ranges at known bearings in the
laser frame) with the wheel-odometry pose and, when the log has one, the pose its recorder estimated.
Frames: ``odom`` is the robot base in the odometry frame; ``laser_offset`` is the laser in the base frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class ScanRecord:
    t: float  # timestamp (s); for CARMEN logs the ipc_timestamp, which the relation files use
    ranges: np.ndarray  # (n,) float64 metres; invalid readings are NaN or >= range_max
    angles: np.ndarray  # (n,) float64 bearings (rad) in the laser frame, increasing
    odom: np.ndarray  # (3,) base pose (x, y, theta) in the odom frame from wheel odometry
    range_max: float = 80.0
    range_min: float = 0.0
    laser_offset: np.ndarray = field(default_factory=lambda: np.zeros(3))  # laser pose in the base frame
    recorded_pose: np.ndarray | None = None  # (3,) pose the log's own SLAM/localiser wrote, if any

    def valid_mask(self) -> np.ndarray:
        r = self.ranges
        return np.isfinite(r) & (r > self.range_min) & (r < self.range_max)

    def points(self, frame: str = "base") -> np.ndarray:
        """Valid returns as (k, 2) float64 points in the ``laser`` or ``base`` frame."""
        m = self.valid_mask()
        r, a = self.ranges[m], self.angles[m]
        pts = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
        if frame == "laser":
            return pts
        if frame != "base":
            raise ValueError(f"frame must be 'laser' or 'base', got {frame!r}")
        x, y, th = self.laser_offset
        c, s = np.cos(th), np.sin(th)
        return pts @ np.array([[c, s], [-s, c]]) + np.array([x, y])


@dataclass
class LaserLog:
    scans: list[ScanRecord]
    source: str = ""
    meta: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.scans)

    @property
    def times(self) -> np.ndarray:
        return np.array([s.t for s in self.scans], dtype=float)

    @property
    def odometry(self) -> np.ndarray:
        return np.array([s.odom for s in self.scans], dtype=float).reshape(-1, 3)

    @property
    def duration(self) -> float:
        return float(self.scans[-1].t - self.scans[0].t) if len(self.scans) > 1 else 0.0


def read_laser_log(path, **kw) -> LaserLog:
    """Read a laser log by its suffix: ``.bag`` (ROS1, :func:`lidarnav.io.rosbag.read_rosbag`), a ROS 2 bag (``.mcap``,
    ``.db3`` or a rosbag2 directory: :func:`lidarnav.io.ros2bag.read_ros2bag`) or a CARMEN log (``.clf``, ``.clf.bz2``,
    ``.log``, ``.gz``: :func:`lidarnav.io.carmen.read_carmen`). ``kw`` go to the reader."""
    from pathlib import Path

    from lidarnav.errors import LogFileError

    p = Path(path)
    name = p.name.lower()
    if name.endswith((".mcap", ".db3")) or (p.is_dir() and (p / "metadata.yaml").is_file()):
        from lidarnav.io.ros2bag import read_ros2bag

        return read_ros2bag(p, **kw)
    if name.endswith(".bag"):
        from lidarnav.io.rosbag import read_rosbag

        return read_rosbag(p, **kw)
    if name.endswith((".clf", ".clf.bz2", ".clf.gz", ".log", ".log.bz2", ".log.gz")):
        from lidarnav.io.carmen import read_carmen

        return read_carmen(p, **kw)
    raise LogFileError(p, 0, "unknown laser log type (expected .bag, .mcap, .db3, a rosbag2 directory, .clf, .clf.bz2, "
                            ".clf.gz or .log)")
