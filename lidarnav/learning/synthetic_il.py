"""A small synthetic imitation dataset with the schema of ``lidarnav.learning.dataset`` (for tests, smoke runs and
the default of the Fig. 8 ablation script when no recorded dataset is given).

Each sample is a robot facing one round obstacle (bearing ``phi``, range ``r``) in a ring of walls 6 m away, with
a relative target C_d. The "expert" command is a fixed smooth function of both, so a model can learn it:
``v = min(0.3 |C_d|, 1) * clip((r - 0.5) / 1.5, 0, 1)``, ``ω = clip(1.2 atan2(Y_d, X_d) - 1.5 s(phi) exp(-r), ±2.6)``
where ``s(phi)`` is +1 for an obstacle on the left (turn right) and -1 on the right. Fields: ``cloud``
(N, 1080, 3) float32 (base frame), ``scan`` (N, 720) float32 (360° at 0.5°, bin ``i`` centred at
``-π + (i + 0.5) 0.5°``), ``target_gt``/``target_odom`` (N, 3) float32 (odom = gt + noise), ``cmd`` (N, 2)
float32, ``episode``/``segment``/``behaviour`` (N,) int32.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["SyntheticILDataset"]


class SyntheticILDataset:
    def __init__(self, episodes: int = 8, steps: int = 32, seed: int = 0, n_points: int = 1080, n_beams: int = 720):
        self.manifest = {
            "kind": "synthetic",
            "episodes": int(episodes),
            "steps": int(steps),
            "seed": int(seed),
            "n_points": int(n_points),
            "n_beams": int(n_beams),
        }
        rng = np.random.default_rng(seed)
        n = episodes * steps
        ep = np.repeat(np.arange(episodes, dtype=np.int32), steps)
        phi = rng.uniform(-math.pi, math.pi, n)
        r = rng.uniform(0.6, 4.0, n)
        tx, ty = rng.uniform(-2.0, 6.0, n), rng.uniform(-4.0, 4.0, n)
        tth = rng.uniform(-math.pi, math.pi, n)
        target = np.stack([tx, ty, tth], axis=1).astype(np.float32)
        side = np.where(np.sin(phi) >= 0, 1.0, -1.0) * (np.cos(phi) > -0.2)
        v = np.minimum(0.3 * np.hypot(tx, ty), 1.0) * np.clip((r - 0.5) / 1.5, 0.0, 1.0)
        w = np.clip(1.2 * np.arctan2(ty, tx) - 1.5 * side * np.exp(-r), -2.6, 2.6)
        # cloud: half the points on the wall ring (6 m), half on the obstacle (radius 0.3 m), z in [-0.4, 1.0]
        k_obs = n_points // 2
        a_wall = rng.uniform(-math.pi, math.pi, (n, n_points - k_obs))
        a_obs = rng.uniform(-math.pi, math.pi, (n, k_obs))
        ox, oy = r * np.cos(phi), r * np.sin(phi)
        xs = np.concatenate([6.0 * np.cos(a_wall), ox[:, None] + 0.3 * np.cos(a_obs)], axis=1)
        ys = np.concatenate([6.0 * np.sin(a_wall), oy[:, None] + 0.3 * np.sin(a_obs)], axis=1)
        zs = rng.uniform(-0.4, 1.0, (n, n_points))
        cloud = np.stack([xs, ys, zs], axis=2).astype(np.float32)
        # scan: walls at 6 m, the obstacle's angular extent at its range
        ang = -math.pi + (np.arange(n_beams) + 0.5) * (2 * math.pi / n_beams)
        d = np.abs((ang[None, :] - phi[:, None] + math.pi) % (2 * math.pi) - math.pi)
        half = np.arcsin(np.minimum(0.3 / r, 1.0))[:, None]
        scan = np.where(d <= half, (r - 0.3)[:, None], 6.0).astype(np.float32)
        self._data = {
            "cloud": cloud,
            "scan": scan,
            "target_gt": target,
            "target_odom": (target + rng.normal(0.0, 0.05, target.shape)).astype(np.float32),
            "cmd": np.stack([v, w], axis=1).astype(np.float32),
            "episode": ep,
            "pose_gt": np.zeros((n, 3)),  # a robot at rest: memory (``memory_points``) sees the past inputs as they are
            "pose_odom": np.zeros((n, 3)),
            "t": np.tile(np.arange(steps, dtype=np.float32) * 0.1, episodes),
            "segment": np.zeros(n, dtype=np.int32),
            "behaviour": np.zeros(n, dtype=np.int32),
        }

    def __len__(self) -> int:
        return len(self._data["episode"])

    def arrays(self, fields, out: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
        """The fields (the stored arrays); a field in ``out`` is copied into that array, as the on-disk datasets do."""
        missing = [f for f in fields if f not in self._data]
        if missing:
            raise KeyError(f"synthetic dataset has no field(s) {missing}; fields: {sorted(self._data)}")
        res = {f: self._data[f] for f in fields}
        for f, a in (out or {}).items():
            a[...] = self._data[f]
            res[f] = a
        return res
