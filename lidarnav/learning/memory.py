"""Short-term point memory for the paper-000 input: what the LiDAR saw a moment ago and cannot see now.

Why. A VLP-16 mounted 0.6 m high has its lowest beam 15° below the horizon: at horizontal range ``d`` it sees
nothing lower than ``z = -d tan 15°`` (LiDAR frame). A 0.4 m box on the floor leaves the sweep once the robot is
within ~0.75 m of it, a 0.2 m one within ~1.5 m — and paper 000's input (one sweep, crop box, 1080 random points)
has no memory, so a policy that saw the box two seconds ago drives into it. (Measured on our held-out episodes:
about half of the learned controller's collisions were such floor items.)

What. The input keeps the paper's 1080 points of the current sweep and appends ``points`` (M) *memory points*:
the points of the last ``steps`` model inputs (their 1080-point clouds, each in the LiDAR frame of its own
time), moved into the current LiDAR frame by the pose change, that

- lie within ``radius`` (horizontal) of the LiDAR now, and
- lie below the current lowest beam's cone: ``z < -slope * d + margin`` (``slope = tan 15°`` for a VLP-16) —
  points the sensor could not see from here even if nothing occluded them.

The candidates, ordered by azimuth (then range), are reduced to M by taking every (c / M)-th one (deterministic: no
random draw, so the dataset's offline memory and the controller's online memory are the same numbers); fewer than
M candidates are repeated in that order (as ``random_sample`` pads), none gives M zeros (the LiDAR origin, a point
no return can have).

Where. Training builds the memory of every sample offline from the dataset's own consecutive samples
(``dataset_memory``: the clouds, the poses the targets came from, the tour index and the time stamps, so no
re-collection is needed); :class:`~lidarnav.learning.il_controller.ILController` keeps a ring buffer of its
last inputs and poses (``MemoryBuffer``) and calls the same kernel. The LiDAR pose is the robot pose composed with
the mount; motion over a few seconds is taken from the pose estimate (ground truth or odometry).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numba as nb
import numpy as np

from lidarnav.errors import ConfigError

__all__ = ["MemoryBuffer", "MemoryConfig", "dataset_memory", "lidar_poses", "memory_points"]


@dataclass(frozen=True)
class MemoryConfig:
    """``points`` memory points from the last ``steps`` inputs (``dt`` apart); see the module docstring."""

    points: int = 192
    steps: int = 30  # 3 s at 10 Hz: a 0.2 m box leaves the sweep ~1.5 m away, 3 s before the robot reaches it
    radius: float = 2.0  # m, horizontal, around the LiDAR now
    slope: float = math.tan(math.radians(15.0))  # the lowest beam of a VLP-16
    margin: float = -0.02  # m: unseen = below (cone + margin); < 0 leaves out the lowest ring, seen now
    dt: float = 0.1  # s between inputs (the VLP-16 rate); an input older than (steps + 0.5) dt is dropped

    def __post_init__(self) -> None:
        if self.points < 1 or self.steps < 1:
            raise ConfigError(f"MemoryConfig needs points >= 1 and steps >= 1, got {self.points}, {self.steps}")
        if not (self.radius > 0 and self.dt > 0 and self.slope >= 0 and math.isfinite(self.margin)):
            raise ConfigError(
                f"MemoryConfig needs radius > 0, dt > 0, slope >= 0, finite margin; got {self.radius}, {self.dt}, "
                f"{self.slope}, {self.margin}"
            )

    @property
    def horizon(self) -> float:
        return (self.steps + 0.5) * self.dt

    @classmethod
    def from_model(cls, model_config) -> MemoryConfig | None:
        """The memory a ``NavCNNConfig`` asks for (``memory_points`` > 0), else None."""
        m = int(getattr(model_config, "memory_points", 0) or 0)
        if m <= 0:
            return None
        return cls(
            points=m,
            steps=int(model_config.memory_steps),
            radius=float(model_config.memory_radius),
            slope=float(model_config.memory_slope),
            margin=float(model_config.memory_margin),
        )


def lidar_poses(poses: np.ndarray, mount: tuple[float, float, float]) -> np.ndarray:
    """World poses (N, 3) of the LiDAR frame: each robot pose composed with the mount (x, y, yaw)."""
    p = np.asarray(poses, np.float64).reshape(-1, 3)
    mx, my, myaw = (float(v) for v in mount)
    c, s = np.cos(p[:, 2]), np.sin(p[:, 2])
    return np.stack([p[:, 0] + c * mx - s * my, p[:, 1] + s * mx + c * my, p[:, 2] + myaw], axis=1)


@nb.njit(cache=True)
def _select(clouds, poses, js, cur, m, radius, slope, margin):  # pragma: no cover - numba
    """Memory points of the inputs ``js`` (indices into clouds / poses) seen from LiDAR pose ``cur``."""
    n_pts = clouds.shape[1]
    cap = len(js) * n_pts
    buf = np.empty((cap, 3), np.float32)
    key = np.empty(cap, np.float64)
    c = 0
    ci, si = math.cos(cur[2]), math.sin(cur[2])
    r2 = radius * radius
    for jj in range(len(js)):
        j = js[jj]
        cj, sj = math.cos(poses[j, 2]), math.sin(poses[j, 2])
        dx0, dy0 = poses[j, 0] - cur[0], poses[j, 1] - cur[1]
        for k in range(n_pts):
            px, py, pz = clouds[j, k, 0], clouds[j, k, 1], clouds[j, k, 2]
            if not (math.isfinite(px) and math.isfinite(py) and math.isfinite(pz)):
                continue
            wx = cj * px - sj * py + dx0
            wy = sj * px + cj * py + dy0
            x = ci * wx + si * wy
            y = -si * wx + ci * wy
            d2 = x * x + y * y
            if d2 > r2:
                continue
            d = math.sqrt(d2)
            if pz >= margin - slope * d:
                continue
            buf[c, 0], buf[c, 1], buf[c, 2] = x, y, pz
            # azimuth bins of 0.5 deg, range inside a bin: a stable order for the stride reduction
            key[c] = math.floor((math.atan2(y, x) + math.pi) / 0.008726646259971648) * 16.0 + d
            c += 1
    out = np.zeros((m, 3), np.float32)
    if c == 0:
        return out
    order = np.argsort(key[:c], kind="mergesort")
    for i in range(m):
        if c >= m:
            src = order[(i * c) // m]
        else:
            src = order[i % c]
        out[i, 0], out[i, 1], out[i, 2] = buf[src, 0], buf[src, 1], buf[src, 2]
    return out


@nb.njit(cache=True, parallel=True)
def _dataset_kernel(clouds, poses, episode, t, steps, horizon, m, radius, slope, margin):  # pragma: no cover
    n = clouds.shape[0]
    out = np.zeros((n, m, 3), np.float32)
    for i in nb.prange(n):
        js = np.empty(steps, np.int64)
        c = 0
        j = i - 1
        while j >= 0 and c < steps and episode[j] == episode[i] and t[i] - t[j] <= horizon and t[j] < t[i]:
            js[c] = j
            c += 1
            j -= 1
        if c > 0:
            out[i] = _select(clouds, poses, js[:c], poses[i], m, radius, slope, margin)
    return out


def memory_points(clouds, poses, current_pose, config: MemoryConfig) -> np.ndarray:
    """(M, 3) memory points from past inputs ``clouds`` (K, P, 3) at LiDAR poses ``poses`` (K, 3), seen from
    LiDAR pose ``current_pose``; ``K = 0`` gives zeros."""
    if len(clouds) == 0:
        return np.zeros((config.points, 3), np.float32)
    cl = np.ascontiguousarray(clouds, np.float32)
    po = np.ascontiguousarray(poses, np.float64).reshape(-1, 3)
    if cl.ndim != 3 or cl.shape[2] != 3 or len(cl) != len(po):
        raise ConfigError(f"memory_points: clouds (K, P, 3) and poses (K, 3) needed, got {cl.shape}, {po.shape}")
    cur = np.ascontiguousarray(current_pose, np.float64).reshape(3)
    js = np.arange(len(cl), dtype=np.int64)
    c = config
    return _select(cl, po, js, cur, c.points, c.radius, c.slope, c.margin)


def dataset_memory(clouds, lidar_pose, episode, t, config: MemoryConfig) -> np.ndarray:
    """(N, M, 3) memory of every sample of a dataset: sample ``i`` remembers the samples ``i-1, i-2, …`` of its
    own tour (same ``episode``, earlier ``t`` within the horizon), at most ``steps`` of them. The samples of a tour
    must be consecutive and in time order (shards are written so)."""
    cl = np.asarray(clouds, np.float32)  # a view (the first columns of a wider input) is read in place
    po = np.ascontiguousarray(lidar_pose, np.float64)
    ep = np.ascontiguousarray(episode, np.int64)
    tt = np.ascontiguousarray(t, np.float64)
    n = len(cl)
    if cl.ndim != 3 or cl.shape[2] != 3 or po.shape != (n, 3) or ep.shape != (n,) or tt.shape != (n,):
        raise ConfigError(
            f"dataset_memory: clouds (N, P, 3), poses (N, 3), episode (N,), t (N,) needed; got {cl.shape}, "
            f"{po.shape}, {ep.shape}, {tt.shape}"
        )
    if not np.isfinite(po).all():
        raise ConfigError("dataset_memory: non-finite pose in the dataset")
    c = config
    return _dataset_kernel(cl, po, ep, tt, c.steps, c.horizon, c.points, c.radius, c.slope, c.margin)


class MemoryBuffer:
    """The controller's side: the last ``steps`` inputs and LiDAR poses, ``dt``-stamped."""

    def __init__(self, config: MemoryConfig) -> None:
        self.config = config
        self._items: deque = deque(maxlen=config.steps)

    def reset(self) -> None:
        self._items.clear()

    def __len__(self) -> int:
        return len(self._items)

    def step(self, t: float, cloud: np.ndarray, lidar_pose) -> np.ndarray:
        """Memory points for the input ``cloud`` taken at time ``t`` from ``lidar_pose``; then remember it."""
        cur = np.asarray(lidar_pose, np.float64).reshape(3)
        if self._items and t <= self._items[-1][0]:  # time went back (a reset the caller did not make): forget
            self._items.clear()
        while self._items and t - self._items[0][0] > self.config.horizon:
            self._items.popleft()
        if self._items:
            recent = list(self._items)[::-1]  # newest first, as the dataset's i-1, i-2, ...
            mem = memory_points(np.stack([c for _, c, _ in recent]), np.stack([p for _, _, p in recent]), cur,
                                self.config)
        else:
            mem = np.zeros((self.config.points, 3), np.float32)
        self._items.append((float(t), np.asarray(cloud, np.float32), cur))
        return mem
