"""The pieces every local controller shares (DWA, regulated pure pursuit, the wheel PID): :class:`ControllerConfig`
(``from_dict`` / ``from_yaml`` with ROS-style aliases), the robot and config resolution, the scan checks
(:func:`checked_inputs`, :func:`scan_problem`), the scan's points in the base frame (:func:`scan_points_base`) and
the global-path tracker :class:`PathTracker`. Split out of :mod:`lidarnav.planning.dwa`, which re-exports them."""

from __future__ import annotations

import bisect
import dataclasses
import math
from pathlib import Path
from typing import Any, ClassVar

import numba as nb
import numpy as np
import yaml

from lidarnav.errors import ConfigError
from lidarnav.planning.base import Observation
from lidarnav.robot import RobotConfig, preset

__all__ = ["ControllerConfig", "PathTracker", "checked_inputs", "resolve_config", "resolve_robot", "scan_points_base",
           "scan_problem"]

# ---------------------------------------------------------------------------------------------------------
# shared configuration helpers
# ---------------------------------------------------------------------------------------------------------
class ControllerConfig:
    """Mixin for controller config dataclasses: ``from_dict`` (unknown keys raise ``ConfigError``;
    ``ALIASES`` maps other ROS spellings to field names), ``from_yaml`` and ``to_dict``.

    A YAML file may hold the parameters at top level or under one namespace key, as ROS parameter
    files do (``DWAPlannerROS: {max_vel_x: 0.8, ...}``)."""

    ALIASES: ClassVar[dict[str, str]] = {}

    @classmethod
    def from_dict(cls, d: dict | None = None, **overrides):
        d = dict(d or {})
        d.update(overrides)
        names = {f.name for f in dataclasses.fields(cls)}
        out: dict[str, Any] = {}
        unknown = []
        for k, v in d.items():
            key = cls.ALIASES.get(k, k)
            if key not in names:
                unknown.append(k)
                continue
            out[key] = tuple(v) if isinstance(v, list) else v
        if unknown:
            raise ConfigError(
                f"{cls.__name__}: unknown parameter(s) {sorted(map(str, unknown))}; known: {sorted(names)}"
            )
        try:
            return cls(**out)
        except TypeError as e:
            raise ConfigError(f"{cls.__name__}: {e}") from e

    @classmethod
    def from_yaml(cls, path, namespace: str | None = None):
        path = Path(path)
        try:
            d = yaml.safe_load(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, yaml.YAMLError) as e:
            raise ConfigError(f"{path}: cannot read {cls.__name__} config: {e}") from e
        if d is None:
            d = {}
        if not isinstance(d, dict):
            raise ConfigError(f"{path}: expected a mapping of parameters, got {type(d).__name__}")
        if namespace is not None:
            if not isinstance(d.get(namespace), dict):
                raise ConfigError(f"{path}: no parameter mapping under {namespace!r}")
            d = d[namespace]
        elif len(d) == 1:
            (key, value), names = next(iter(d.items())), {f.name for f in dataclasses.fields(cls)}
            if isinstance(value, dict) and cls.ALIASES.get(key, key) not in names:
                d = value
        try:
            return cls.from_dict(d)
        except ConfigError as e:
            raise ConfigError(f"{path}: {e}") from e

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def replace(self, **kw):
        return dataclasses.replace(self, **kw)

    def _check(self, positive=(), nonnegative=(), integers=()) -> None:
        for f in positive:
            v = getattr(self, f)
            if v is not None and not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"{type(self).__name__}.{f} must be > 0, got {v!r}")
        for f in nonnegative:
            v = getattr(self, f)
            if v is not None and not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"{type(self).__name__}.{f} must be >= 0, got {v!r}")
        for f in integers:
            v = getattr(self, f)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                raise ConfigError(f"{type(self).__name__}.{f} must be an integer >= 1, got {v!r}")


def resolve_robot(robot: RobotConfig | str | None) -> RobotConfig:
    """A RobotConfig from a config, a preset name or None (the p3dx)."""
    if robot is None:
        return preset("p3dx")
    if isinstance(robot, RobotConfig):
        return robot
    if isinstance(robot, str):
        return preset(robot)
    raise ConfigError(f"robot must be a RobotConfig or a preset name, got {robot!r}")


def resolve_config(cls, config, params: dict, what: str):
    """A ``cls`` config (dataclass with ``from_dict`` / ``from_yaml``) from None, an instance, a dict or a YAML path,
    with ``params`` (field names or their aliases) overriding it."""
    if config is None:
        base = cls()
    elif isinstance(config, cls):
        base = config
    elif isinstance(config, dict):
        base = cls.from_dict(config)
    elif isinstance(config, str | Path):
        base = cls.from_yaml(config)
    else:
        raise ConfigError(f"{what} config must be a {cls.__name__}, dict or YAML path, got {type(config).__name__}")
    if params:
        base = cls.from_dict({**dataclasses.asdict(base), **params})
    return base


# ---------------------------------------------------------------------------------------------------------
# scan handling
# ---------------------------------------------------------------------------------------------------------
def checked_inputs(obs: Observation, max_scan_age: float, last_cmd: tuple[float, float]):
    """``(pose, (v, ω), None)`` from an observation a controller may use, or ``(None, None, reason)`` when it must
    stop (pose not finite, scan missing or stale). A twist that is missing or not finite is replaced by
    ``last_cmd``, the controller's previous command."""
    pose = tuple(float(p) for p in obs.pose)
    if len(pose) != 3 or not all(math.isfinite(p) for p in pose):
        return None, None, f"invalid pose {obs.pose!r}"
    problem = scan_problem(obs, max_scan_age)
    if problem is not None:
        return None, None, problem
    try:
        v_c, w_c = (float(a) for a in obs.twist)
    except (TypeError, ValueError):
        v_c, w_c = last_cmd
    if not (math.isfinite(v_c) and math.isfinite(w_c)):
        v_c, w_c = last_cmd
    return pose, (v_c, w_c), None


def scan_problem(obs: Observation, max_scan_age: float) -> str | None:
    """Why the scan in ``obs`` must not be used (missing, stale, bad mount), or None when it is fine."""
    if obs.scan is None:
        return "no scan"
    age = obs.scan_age
    try:
        age = float(age)
    except (TypeError, ValueError):
        return f"scan age {age!r} is not a number"
    if not math.isfinite(age) or age > max_scan_age:
        return f"stale scan: age {age:.3f} s > max_scan_age {max_scan_age:.3f} s"
    m = obs.lidar_mount
    if m is None or len(m) < 3 or not all(math.isfinite(float(c)) for c in m[:3]):
        return f"invalid lidar_mount {m!r}"
    return None


def scan_points_base(scan, mount=(0.0, 0.0, 0.0)) -> np.ndarray:
    """(M, 2) float64 obstacle points in the base frame from a LaserScan (ranges / angles), an (M, 2+) array
    of sensor-frame points, or any object with ``points()``. NaN / inf ranges, non-finite angles and
    readings outside [range_min, range_max) are dropped; ``mount`` is the LiDAR's (x, y, yaw) on the base."""
    if isinstance(scan, np.ndarray):
        pts = np.asarray(scan, dtype=np.float64)
        pts = pts.reshape(-1, pts.shape[-1] if pts.ndim > 1 else 2)[:, :2]
    elif hasattr(scan, "ranges") and hasattr(scan, "angles"):
        r = np.asarray(scan.ranges, dtype=np.float64).reshape(-1)
        a = np.asarray(scan.angles, dtype=np.float64).reshape(-1)
        if r.shape != a.shape:
            return np.empty((0, 2))
        lo = float(getattr(scan, "range_min", 0.0) or 0.0)
        hi = float(getattr(scan, "range_max", math.inf) or math.inf)
        mx, my, myaw = (float(c) for c in mount[:3])
        return _scan_xy(r, a, lo, hi, mx, my, myaw)
    elif hasattr(scan, "points"):
        pts = np.asarray(scan.points(), dtype=np.float64)
        pts = pts.reshape(-1, pts.shape[-1] if pts.ndim > 1 else 2)[:, :2]
    else:
        return np.empty((0, 2))
    pts = pts[np.isfinite(pts).all(axis=1)]
    mx, my, myaw = (float(c) for c in mount[:3])
    if mx or my or myaw:
        c, s = math.cos(myaw), math.sin(myaw)
        pts = np.column_stack([mx + c * pts[:, 0] - s * pts[:, 1], my + s * pts[:, 0] + c * pts[:, 1]])
    return np.ascontiguousarray(pts)


@nb.njit(cache=True)
def _scan_xy(r, a, lo, hi, mx, my, myaw):
    """Ranges / angles -> (M, 2) base-frame points: readings that are NaN / inf, negative, below ``lo`` or
    at / above ``hi`` (when finite) are dropped, then the LiDAR mount (mx, my, myaw) is applied."""
    n = r.shape[0]
    out = np.empty((n, 2))
    c = math.cos(myaw)
    s = math.sin(myaw)
    moved = mx != 0.0 or my != 0.0 or myaw != 0.0
    m = 0
    for k in range(n):
        rk = r[k]
        ak = a[k]
        if not (math.isfinite(rk) and math.isfinite(ak) and rk >= 0.0):
            continue
        if math.isfinite(lo) and rk < lo:
            continue
        if math.isfinite(hi) and rk >= hi:
            continue
        x = rk * math.cos(ak)
        y = rk * math.sin(ak)
        if not (math.isfinite(x) and math.isfinite(y)):
            continue
        if moved:
            x, y = mx + c * x - s * y, my + s * x + c * y
        out[m, 0] = x
        out[m, 1] = y
        m += 1
    return out[:m].copy()


def _wrap(a):
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def _to_grid(frame: tuple[float, float, float], pts: np.ndarray) -> np.ndarray:
    th, dx, dy = frame
    c, s = math.cos(th), math.sin(th)
    return np.column_stack([c * pts[:, 0] - s * pts[:, 1] + dx, s * pts[:, 0] + c * pts[:, 1] + dy])


def _to_base(pose: tuple[float, float, float], pts: np.ndarray) -> np.ndarray:
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    dx, dy = pts[:, 0] - x, pts[:, 1] - y
    return np.column_stack([c * dx + s * dy, -s * dx + c * dy])


# ---------------------------------------------------------------------------------------------------------
# path following helper (shared with pure pursuit)
# ---------------------------------------------------------------------------------------------------------
class PathTracker:
    """Keeps the robot's progress along a global path: the closest point (searched forward from the last
    one, so a path that passes near itself is not short-cut) and points a given arc length ahead."""

    def __init__(self, search_window: float = 2.0) -> None:
        self.search_window = search_window
        self.reset()

    def reset(self) -> None:
        self._key = None
        self._raw = None
        self._seg = 0
        self.path = np.empty((0, 2))
        self._cum = np.zeros(0)
        self._cum_list: list[float] = []

    def set_path(self, path) -> bool:
        """Use ``path`` (K, 2); returns False when it holds no finite point. A new path restarts the search."""
        p = np.asarray(path, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] < 2:
            return False
        raw = (p.shape, p.tobytes())
        if raw == self._raw:  # the same path as last time (the Navigator passes it every step): nothing to do
            return True
        p = p[:, :2]
        p = p[np.isfinite(p).all(axis=1)]
        if p.shape[0] == 0:
            return False
        if p.shape[0] > 1:  # drop repeated points: zero-length segments
            keep = np.ones(p.shape[0], bool)
            keep[1:] = np.any(np.diff(p, axis=0) != 0.0, axis=1)
            p = p[keep]
        key = (p.shape[0], p[0].tobytes(), p[-1].tobytes(), float(p.sum()))
        self._raw = raw
        if key != self._key:
            self._key = key
            self.path = p
            seg = np.hypot(*np.diff(p, axis=0).T) if p.shape[0] > 1 else np.zeros(0)
            self._cum = np.concatenate([[0.0], np.cumsum(seg)])
            self._cum_list = self._cum.tolist()
            self._seg = -1
        return True

    @property
    def segment(self) -> int:
        """Index of the segment holding the last projected closest point (0 before any projection)."""
        return max(self._seg, 0)

    @property
    def length(self) -> float:
        return float(self._cum[-1]) if self._cum.size else 0.0

    def project(self, x: float, y: float) -> tuple[float, float]:
        """(arc length s of the closest path point, distance to it); updates the forward search position."""
        p = self.path
        if p.shape[0] == 1:
            return 0.0, math.hypot(x - p[0, 0], y - p[0, 1])
        n_seg = p.shape[0] - 1
        if self._seg < 0:
            lo, hi = 0, n_seg
        else:  # search forward over a window of arc length (and a little back)
            s0 = self._cum[self._seg]
            lo = max(0, int(np.searchsorted(self._cum, s0 - 0.5, side="right")) - 1)
            hi = min(n_seg, int(np.searchsorted(self._cum, s0 + self.search_window, side="right")) + 1)
        a, b = p[lo:hi], p[lo + 1 : hi + 1]
        d = b - a
        L2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-18)
        t = np.clip(((x - a[:, 0]) * d[:, 0] + (y - a[:, 1]) * d[:, 1]) / L2, 0.0, 1.0)
        qx, qy = a[:, 0] + t * d[:, 0], a[:, 1] + t * d[:, 1]
        dist = np.hypot(x - qx, y - qy)
        k = int(np.argmin(dist))
        if self._seg >= 0 and dist[k] > self.search_window:  # lost (e.g. teleported): global search
            self._seg = -1
            return self.project(x, y)
        self._seg = lo + k
        return float(self._cum[lo + k] + t[k] * math.sqrt(L2[k])), float(dist[k])

    def point_at(self, s: float) -> np.ndarray:
        """The path point at arc length s (clamped to the path)."""
        p = self.path
        if p.shape[0] == 1 or s <= 0.0:
            return p[0].copy()
        cum = self._cum
        if s >= cum[-1]:
            return p[-1].copy()
        i = bisect.bisect_right(self._cum_list, s) - 1
        c0, c1 = self._cum_list[i], self._cum_list[i + 1]
        f = (s - c0) / max(c1 - c0, 1e-18)
        return p[i] + f * (p[i + 1] - p[i])

    def between(self, s0: float, s1: float) -> np.ndarray:
        """The path between arc lengths s0 < s1 as a polyline (its end points interpolated)."""
        inner = self.path[(self._cum > s0) & (self._cum < s1)]
        return np.vstack([self.point_at(s0)[None], inner, self.point_at(s1)[None]])
