"""A voxel map for 3D mapping: per-voxel centroid and point count, accumulated sweep by sweep.

Each voxel (cube of ``voxel_size`` metres, aligned to the world origin) keeps the running sum of the points
that fell in it and their count, so its centroid is the mean of everything seen there. The map is a sorted
array of packed integer voxel keys with parallel sum / count arrays; integrating a sweep is a vectorised
``np.unique`` + ``np.searchsorted`` merge. ``to_cloud`` gives one point per voxel (the centroid) with a
``count`` field, ``save_ply`` writes it atomically through :func:`lidarnav.io.pointcloud_io.write_cloud`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lidarnav.errors import ConfigError, MatchError
from lidarnav.pointcloud import PointCloud

_BITS = 21  # bits per axis in a packed key: ±2^20 voxels per axis (±104 km at 0.1 m)
_OFFSET = 1 << (_BITS - 1)
_MASK = (1 << _BITS) - 1


@dataclass(frozen=True)
class VoxelMapConfig:
    """voxel_size: edge of a voxel (m). max_range: points farther than this from the sensor are skipped
    (inf = keep all). min_count: voxels with fewer points are left out of ``to_cloud`` / ``save_ply``."""

    voxel_size: float = 0.1
    max_range: float = math.inf
    min_count: int = 1

    def __post_init__(self) -> None:
        if not (math.isfinite(self.voxel_size) and self.voxel_size > 0):
            raise ConfigError(f"VoxelMapConfig.voxel_size must be a finite value > 0, got {self.voxel_size}")
        if not self.max_range > 0:
            raise ConfigError(f"VoxelMapConfig.max_range must be > 0, got {self.max_range}")
        if self.min_count < 1:
            raise ConfigError(f"VoxelMapConfig.min_count must be >= 1, got {self.min_count}")


def voxel_keys(xyz: np.ndarray, voxel_size: float) -> np.ndarray:
    """Packed int64 keys of the voxels holding ``xyz`` (N, 3)."""
    idx = np.floor(np.asarray(xyz, np.float64) / voxel_size).astype(np.int64)
    if idx.size and (idx.min() < -_OFFSET or idx.max() >= _OFFSET):
        raise MatchError(f"points beyond ±{_OFFSET * voxel_size:.0f} m cannot be stored at voxel size {voxel_size} m")
    u = idx + _OFFSET
    return (u[:, 0] << (2 * _BITS)) | (u[:, 1] << _BITS) | u[:, 2]


def keys_to_index(keys: np.ndarray) -> np.ndarray:
    """(N, 3) integer voxel indices of packed keys."""
    keys = np.asarray(keys, np.int64)
    return np.column_stack([(keys >> (2 * _BITS)) & _MASK, (keys >> _BITS) & _MASK, keys & _MASK]) - _OFFSET


def transform_points(T: np.ndarray, xyz: np.ndarray) -> np.ndarray:
    """Apply a 4x4 homogeneous transform to (N, 3) points (float64 result)."""
    T = np.asarray(T, np.float64)
    return np.asarray(xyz, np.float64) @ T[:3, :3].T + T[:3, 3]


class VoxelMap:
    """``VoxelMap(config)``; ``integrate(points, T_world_sensor)`` per sweep; ``to_cloud()``, ``save_ply(path)``."""

    def __init__(self, config: VoxelMapConfig | None = None, **kw) -> None:
        self.config = config or VoxelMapConfig(**kw)
        self.keys = np.empty(0, np.int64)
        self.sums = np.empty((0, 3), np.float64)
        self.counts = np.empty(0, np.int64)
        self.n_sweeps = 0

    def __len__(self) -> int:
        return int(self.keys.shape[0])

    def clear(self) -> None:
        self.__init__(self.config)

    def integrate(self, points, T_world_sensor: np.ndarray | None = None) -> int:
        """Add a sweep (``PointCloud`` or (N, 3) array in the sensor frame) seen from ``T_world_sensor``
        (4x4, identity when None). Non-finite points are skipped. Returns the number of points added."""
        xyz = points.xyz if isinstance(points, PointCloud) else np.asarray(points)
        if xyz.ndim != 2 or xyz.shape[1] != 3:
            raise MatchError(f"points must be (N, 3), got shape {xyz.shape}")
        T = np.eye(4) if T_world_sensor is None else np.asarray(T_world_sensor, np.float64)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise MatchError(f"T_world_sensor must be a finite 4x4 matrix, got shape {T.shape}")
        xyz = np.asarray(xyz, np.float64)
        ok = np.all(np.isfinite(xyz), axis=1)
        if math.isfinite(self.config.max_range):
            ok &= np.einsum("ij,ij->i", xyz, xyz) <= self.config.max_range**2
        w = transform_points(T, xyz[ok])
        self.n_sweeps += 1
        if w.shape[0] == 0:
            return 0
        k = voxel_keys(w, self.config.voxel_size)
        uk, inv = np.unique(k, return_inverse=True)
        s = np.zeros((uk.shape[0], 3))
        for d in range(3):
            s[:, d] = np.bincount(inv, weights=w[:, d], minlength=uk.shape[0])
        c = np.bincount(inv, minlength=uk.shape[0]).astype(np.int64)
        pos = np.searchsorted(self.keys, uk)
        hit = pos < self.keys.shape[0]
        hit[hit] = self.keys[pos[hit]] == uk[hit]
        self.sums[pos[hit]] += s[hit]
        self.counts[pos[hit]] += c[hit]
        new = ~hit
        if new.any():
            keys = np.concatenate([self.keys, uk[new]])
            order = np.argsort(keys, kind="stable")
            self.keys = keys[order]
            self.sums = np.concatenate([self.sums, s[new]])[order]
            self.counts = np.concatenate([self.counts, c[new]])[order]
        return int(w.shape[0])

    def centroids(self, min_count: int | None = None) -> np.ndarray:
        m = self._mask(min_count)
        return self.sums[m] / self.counts[m, None]

    def _mask(self, min_count: int | None) -> np.ndarray:
        return self.counts >= (self.config.min_count if min_count is None else min_count)

    def voxel_centers(self, min_count: int | None = None) -> np.ndarray:
        return (keys_to_index(self.keys[self._mask(min_count)]) + 0.5) * self.config.voxel_size

    def to_cloud(self, min_count: int | None = None) -> PointCloud:
        """One point per voxel (its centroid, float32, world frame) with an int32 ``count`` field."""
        m = self._mask(min_count)
        xyz = (self.sums[m] / np.maximum(self.counts[m, None], 1)).astype(np.float32)
        return PointCloud(xyz, {"count": self.counts[m].astype(np.int32)}, frame="world")

    def save_ply(self, path, min_count: int | None = None, *, format: str = "binary_little_endian") -> Path:
        from lidarnav.io.pointcloud_io import write_cloud

        return write_cloud(path, self.to_cloud(min_count), format=format)
