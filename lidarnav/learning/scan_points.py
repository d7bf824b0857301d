"""The planar scan as points: a dense, ordered near-range block appended to the paper-000 point input.

Why. Paper 000's input is 1080 points drawn at random from the cropped sweep. A VLP-16 sweep has ~29,000 returns;
the draw keeps ~4 % of them, spread over the whole 12 m x 12 m crop box, so a door jamb or a table leg 0.5 m from
the robot is often one or two points or none. Our baseline (ref. [17], a CNN on the dense 720-bin planar scan)
beat the NavCNN in offices on the same data (docs/BENCHMARKS.md, 2026-12-20): the dense scan sees the narrow
things the sparse random points miss.

What. ``scan_points(scan, k)`` turns the dataset's 720-bin scan (``lidarnav.learning.dataset``: per 0.5° bin the
smallest horizontal range of the points in the robot's height band, no return = 10 m) into ``k`` points ordered by
bearing: bins are grouped ``720 / k`` at a time, each group keeps its smallest range (clipped to ``r_max``, the crop
box half-size: "nothing nearer"), placed at the group's centre bearing and height ``z`` (LiDAR frame). The groups'
centres are symmetric about 0, so a left/right mirror of the scene is the reversed block with y negated
(``train_il.mirror_batch``). A ``NavCNN`` with ``scan_points = k > 0`` reads ``[1080 sweep points | memory points |
k scan points]``; training builds the block from the dataset's ``scan`` field and the controller from the same
scan of the sweep it drives on, so they agree to the bit.
"""

from __future__ import annotations

import math

import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.learning.dataset import SCAN_BINS

__all__ = ["scan_points"]


def scan_points(scan, k: int, r_max: float = 6.0, z: float = 0.0) -> np.ndarray:
    """``(..., 720)`` ranges [m] -> ``(..., k, 3)`` float32 points (see the module docstring). NaN / inf / ranges
    beyond ``r_max`` become ``r_max``; negative ranges are refused."""
    s = np.asarray(scan, dtype=np.float32)
    if s.ndim < 1 or s.shape[-1] != SCAN_BINS:
        raise ConfigError(f"scan_points: scans of {SCAN_BINS} bins needed, got shape {s.shape}")
    if k < 1 or SCAN_BINS % k:
        raise ConfigError(f"scan_points: k must divide {SCAN_BINS}, got {k}")
    if not (math.isfinite(r_max) and r_max > 0):
        raise ConfigError(f"scan_points: r_max must be finite and > 0, got {r_max}")
    if (s < 0).any():
        raise ConfigError("scan_points: negative range in the scan")
    r = np.where(np.isfinite(s), s, np.float32(r_max))
    r = np.minimum(r.reshape(*s.shape[:-1], k, SCAN_BINS // k).min(axis=-1), np.float32(r_max))
    phi = -math.pi + (np.arange(k) + 0.5) * (2.0 * math.pi / k)
    out = np.empty((*r.shape, 3), np.float32)
    out[..., 0] = r * np.cos(phi).astype(np.float32)
    out[..., 1] = r * np.sin(phi).astype(np.float32)
    out[..., 2] = np.float32(z)
    return out
