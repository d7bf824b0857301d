"""The point cloud container shared by sensors, perception, SLAM and I/O.

``xyz`` is ``(N, 3) float32``; named per-point fields (``intensity``, ``ring``, ``azimuth``, ``t``, ...)
are 1D arrays of length N. Slicing and boolean masks return new clouds whose arrays are numpy
views where numpy allows it (slices), copies only where it must (masks, index arrays).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class PointCloud:
    xyz: np.ndarray
    fields: dict[str, np.ndarray] = field(default_factory=dict)
    frame: str = "lidar"
    stamp: float = 0.0

    def __post_init__(self) -> None:
        xyz = np.asarray(self.xyz)
        if xyz.ndim != 2 or xyz.shape[1] != 3:
            raise ValueError(f"PointCloud.xyz must be (N, 3), got shape {xyz.shape}")
        if xyz.dtype != np.float32:
            xyz = xyz.astype(np.float32)
        self.xyz = xyz
        for k, v in self.fields.items():
            v = np.asarray(v)
            if v.shape[:1] != (xyz.shape[0],):
                raise ValueError(f"PointCloud field {k!r} has length {v.shape[:1]}, expected {xyz.shape[0]}")
            self.fields[k] = v

    def __len__(self) -> int:
        return self.xyz.shape[0]

    def __getitem__(self, idx) -> PointCloud:
        return PointCloud(self.xyz[idx], {k: v[idx] for k, v in self.fields.items()}, self.frame, self.stamp)

    def __getattr__(self, name: str) -> np.ndarray:
        fields = self.__dict__.get("fields", {})
        if name in fields:
            return fields[name]
        raise AttributeError(name)

    def with_xyz(self, xyz: np.ndarray) -> PointCloud:
        return PointCloud(xyz, dict(self.fields), self.frame, self.stamp)
