"""Planar-scan filters applied before a scan reaches mapping, localisation and the local controller
(as ROS's ``laser_filters`` chain on a real robot).

``median_ranges``: each beam's range becomes the median over ``window`` neighbouring beams (odd, in beam
order; the ends repeat the edge beam). Range noise shrinks (σ by about 0.55 for 5 beams) while the edges
of objects stay where they are: a median does not smear a step between a near and a far return, and an
object narrower than half the window (a lone spurious return) disappears. NaN readings count as no
return (inf).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy import ndimage

from lidarnav.errors import ConfigError


def median_ranges(ranges, window: int = 5) -> np.ndarray:
    """(B,) ranges filtered by a running median over ``window`` beams (odd >= 1); float32 like a scan."""
    if not (isinstance(window, int) and window >= 1 and window % 2 == 1):
        raise ConfigError(f"median window must be an odd integer >= 1, got {window!r}")
    r = np.asarray(ranges, dtype=np.float32).reshape(-1)
    r = np.where(np.isnan(r), np.float32(np.inf), r)
    if window == 1 or r.size < window:
        return r.copy()
    return ndimage.median_filter(r, size=window, mode="nearest")


def filter_scan(scan, window: int = 5):
    """A copy of a :class:`~lidarnav.sensors.lidar.LaserScan` with median-filtered ranges."""
    if window == 1:
        return scan
    return dataclasses.replace(scan, ranges=median_ranges(scan.ranges, window))
