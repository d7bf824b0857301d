"""Localisation against a given map (paper 004 §5, issue 22): scan-to-map matching on a likelihood field.

Chosen over a particle filter (AMCL): the start pose is given and the map is the robot's own (``lidarnav map
build``), so the pose is tracked, not searched for; one registration per scan is cheap and precise enough for
the paper's 5 cm arrival figures, and a particle filter's spread would add noise at the goal.

How it works (mode ``"map_matching"``, the same interface as :class:`~lidarnav.navigation.localization.Localizer`):

- The map's occupied cells give a **distance field** D (metres from each cell centre to the nearest occupied
  cell, capped at ``max_distance``) and its gradient, computed once.
- The estimate is kept as a correction ``C`` on the wheel odometry (``estimate(t) = C ⊕ odom(t)``, the ``map →
  odom`` transform of a ROS system). Each fresh scan is matched at its own time stamp: the guess is ``C ⊕
  odom(t_scan)``; Gauss–Newton on (x, y, θ) minimises Σ w_i D(T p_i)² over the scan's end points p_i (base frame),
  with Huber weights (``huber``) and points whose distance exceeds ``max_distance`` left out (what the map does
  not have: people, new clutter). At most ``iterations`` steps.
- **Score**: the fraction of the scan's end points inside the map that lie within ``score_distance`` of an
  occupied cell after the match. A match with score ≥ ``accept_score`` and a correction within
  ``max_correction`` / ``max_rotation`` of the guess moves ``C`` (by ``gain`` of the way: a low-pass on the
  correction, not on the pose); otherwise the odometry carries the estimate.
- **Lost**: ``lost_scans`` scans in a row scoring below ``lost_score`` set :attr:`lost` (the Navigator stops the
  robot and says so). A good match clears it.

The true world never enters here: only the map the task gives (an :class:`~lidarnav.world.grid.OccupancyGrid`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from lidarnav.errors import ConfigError
from lidarnav.geometry import se2_compose, se2_inverse
from lidarnav.navigation.localization import Localizer, _wrap
from lidarnav.world.grid import OccupancyGrid


@dataclass(frozen=True)
class MapMatchConfig:
    max_distance: float = 0.5  # m: distance field cap; points farther from the map are outliers
    huber: float = 0.05  # m
    iterations: int = 12
    max_points: int = 240  # scan end points used per match (evenly subsampled)
    score_distance: float = 0.1  # m: a point within this of an occupied cell counts as explained
    accept_score: float = 0.45
    lost_score: float = 0.25
    lost_scans: int = 15
    max_correction: float = 0.5  # m between the guess and the match
    max_rotation: float = 0.35  # rad
    gain: float = 0.7  # fraction of the correction taken per scan

    def __post_init__(self) -> None:
        for name in ("max_distance", "huber", "score_distance", "max_correction", "max_rotation"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"MapMatchConfig.{name} must be a finite number > 0, got {v!r}")
        if not (0 < self.gain <= 1):
            raise ConfigError(f"MapMatchConfig.gain must be in (0, 1], got {self.gain!r}")
        if not (0 <= self.lost_score <= self.accept_score <= 1):
            raise ConfigError("MapMatchConfig: need 0 <= lost_score <= accept_score <= 1")
        if not (self.iterations >= 1 and self.max_points >= 10 and self.lost_scans >= 1):
            raise ConfigError("MapMatchConfig: iterations >= 1, max_points >= 10 and lost_scans >= 1 needed")


class LikelihoodField:
    """Distance field of a map's occupied cells with bilinear lookup and gradient."""

    def __init__(self, grid: OccupancyGrid, max_distance: float) -> None:
        occ = np.asarray(grid.data, bool)
        if occ.ndim != 2 or not occ.any():
            raise ConfigError("map localisation: the given map has no occupied cell to match against")
        self.res = float(grid.resolution)
        self.origin = (float(grid.origin[0]), float(grid.origin[1]))
        d = ndimage.distance_transform_edt(~occ) * self.res
        self.d = np.minimum(d, max_distance).astype(np.float64)
        gy, gx = np.gradient(self.d, self.res)
        self.gx, self.gy = gx, gy
        self.max_distance = float(max_distance)
        self.h, self.w = occ.shape

    def lookup(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(distance, d/dx, d/dy, inside) at world points; outside the map: max_distance, 0 gradient."""
        u = (np.asarray(x, np.float64) - self.origin[0]) / self.res - 0.5
        v = (np.asarray(y, np.float64) - self.origin[1]) / self.res - 0.5
        inside = (u >= 0) & (v >= 0) & (u < self.w - 1) & (v < self.h - 1)
        u = np.clip(u, 0, self.w - 1.000001)
        v = np.clip(v, 0, self.h - 1.000001)
        i = np.minimum(np.floor(u).astype(np.int64), self.w - 2)
        j = np.minimum(np.floor(v).astype(np.int64), self.h - 2)
        fu, fv = u - i, v - j
        out = []
        for f in (self.d, self.gx, self.gy):
            a = f[j, i] * (1 - fu) + f[j, i + 1] * fu
            b = f[j + 1, i] * (1 - fu) + f[j + 1, i + 1] * fu
            out.append(a * (1 - fv) + b * fv)
        dist, gx, gy = out
        dist = np.where(inside, dist, self.max_distance)
        return dist, np.where(inside, gx, 0.0), np.where(inside, gy, 0.0), inside


def match_to_map(field: LikelihoodField, pts: np.ndarray, guess, cfg: MapMatchConfig) -> tuple[np.ndarray, float]:
    """Register base-frame points ``pts`` (M, 2) against the field from ``guess`` (x, y, θ); returns the pose
    and its score (fraction of in-map points within ``score_distance`` of an occupied cell)."""
    x, y, th = (float(v) for v in guess)
    for _ in range(cfg.iterations):
        c, s = math.cos(th), math.sin(th)
        wx = x + c * pts[:, 0] - s * pts[:, 1]
        wy = y + s * pts[:, 0] + c * pts[:, 1]
        d, gx, gy, inside = field.lookup(wx, wy)
        use = inside & (d < field.max_distance * 0.999)
        if use.sum() < 10:
            break
        d, gx, gy = d[use], gx[use], gy[use]
        px, py = pts[use, 0], pts[use, 1]
        jt = gx * (-s * px - c * py) + gy * (c * px - s * py)
        J = np.stack([gx, gy, jt], 1)
        w = np.where(d <= cfg.huber, 1.0, cfg.huber / np.maximum(d, 1e-12))
        H = (J * w[:, None]).T @ J + np.diag([1e-6, 1e-6, 1e-6])
        g = (J * w[:, None]).T @ d
        try:
            step = -np.linalg.solve(H, g)
        except np.linalg.LinAlgError:
            break
        x, y, th = x + step[0], y + step[1], _wrap(th + step[2])
        if abs(step[0]) < 1e-4 and abs(step[1]) < 1e-4 and abs(step[2]) < 1e-4:
            break
    c, s = math.cos(th), math.sin(th)
    d, _, _, inside = field.lookup(x + c * pts[:, 0] - s * pts[:, 1], y + s * pts[:, 0] + c * pts[:, 1])
    n = int(inside.sum())
    score = float((d[inside] <= cfg.score_distance).sum()) / n if n else 0.0
    return np.array([x, y, th]), score


class MapLocalizer(Localizer):
    """``MapLocalizer(grid, config)``: the ``"map_matching"`` mode (module docstring). :attr:`score` is the last
    match's score, :attr:`lost` whether the localisation is lost."""

    def __init__(
        self, grid: OccupancyGrid, config: MapMatchConfig | dict | None = None, history_s: float = 1.0
    ) -> None:
        super().__init__("odometry", history_s=history_s)
        self.mode = "map_matching"
        self.cfg = config if isinstance(config, MapMatchConfig) else MapMatchConfig(**(config or {}))
        self.field = LikelihoodField(grid, self.cfg.max_distance)
        self.score = 1.0
        self.lost = False
        self._bad = 0

    def reset(self, t: float, odom_pose, start_pose=None, scan_points=None, scan_t: float | None = None) -> None:
        self.score, self.lost, self._bad = 1.0, False, 0
        super().reset(t, odom_pose, start_pose, None, scan_t)
        self.stats = {"matches": 0, "failed": 0, "lost_events": 0}
        if scan_points is not None:
            self.update(t, odom_pose, scan_points, scan_t)

    def update(self, t: float, odom_pose, scan_points=None, scan_t: float | None = None, oracle_pose=None):
        if oracle_pose is not None:
            raise ConfigError("Localizer(map_matching) estimates the pose from sensors; it takes no true pose")
        odom = np.asarray(odom_pose, dtype=float).copy()
        self._hist.append((float(t), odom))
        while len(self._hist) > 2 and self._hist[0][0] < t - self.history_s:
            self._hist.popleft()
        if scan_points is not None:
            self._match_map(np.asarray(scan_points, dtype=float), float(t if scan_t is None else scan_t))
        est = se2_compose(self._corr, odom)
        self._pose = (float(est[0]), float(est[1]), _wrap(float(est[2])))
        return self._pose

    def _match_map(self, pts: np.ndarray, ts: float) -> None:
        c = self.cfg
        pts = pts[np.isfinite(pts).all(axis=1)]
        if len(pts) > c.max_points:
            pts = pts[np.linspace(0, len(pts) - 1, c.max_points).astype(np.int64)]
        self.stats["matches"] += 1
        odom_ts = self.odom_at(ts)
        guess = se2_compose(self._corr, odom_ts)
        if len(pts) < 10:
            pose, score = guess, 0.0
        else:
            pose, score = match_to_map(self.field, pts, guess, c)
        self.score = score
        dx, dy = pose[0] - guess[0], pose[1] - guess[1]
        dth = _wrap(float(pose[2] - guess[2]))
        ok = score >= c.accept_score and math.hypot(dx, dy) <= c.max_correction and abs(dth) <= c.max_rotation
        if ok:
            target = np.array([guess[0] + c.gain * dx, guess[1] + c.gain * dy, _wrap(guess[2] + c.gain * dth)])
            self._corr = se2_compose(target, se2_inverse(odom_ts))
        else:
            self.stats["failed"] += 1
        if score < c.lost_score:
            self._bad += 1
            if self._bad >= c.lost_scans and not self.lost:
                self.lost = True
                self.stats["lost_events"] += 1
        elif ok:
            self._bad = 0
            self.lost = False
