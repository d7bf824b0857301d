"""Dynamic Window Approach local planner (paper 004 §4.2, eqs. 6–14), driven by the 2D LiDAR scan.

Each control step:

1. **Dynamic window** (eq. 8): from the measured twist (v_c, ω_c) the velocities reachable within one
   control period Δt = 1 / ``controller_frequency`` are ``[v_c ± acc_lim_x·Δt] ∩ [min_vel_x, max_vel_x]``
   and ``[ω_c ± acc_lim_theta·Δt] ∩ [-max_vel_theta, max_vel_theta]`` (eq. 7 is the outer interval).
   ``vx_samples × vth_samples`` pairs are sampled on that rectangle (ω = 0 is always one of them when it
   lies in the window, so driving straight is possible).
2. **Rollout**: every pair is held constant for ``sim_time`` (a circular arc, eq. 6), checked every
   ``sim_granularity`` metres of travel against a circle of ``footprint_radius + footprint_padding``
   (the check radius is grown by half a step, so a contact between two checked poses is never missed).
   Obstacles are the scan's finite returns, transformed by ``lidar_mount`` into the base frame (NaN / inf
   / out-of-range readings are dropped here and never reach the scoring). The numba sweep measures
   distances below ``max(check radius, inflation_radius)`` exactly and takes farther ones (which only
   feed the eq. 13 clearance term) from a distance transform of the scan, within res·√2.
3. **Admissibility** (eq. 9, eq. 10): a pair is admissible when the robot, after holding it for one more
   control period, can still brake to a stop on its arc before the first contact::

       Δt + max(|v| / (2·acc_lim_x), |ω| / (2·acc_lim_theta)) <= t_hit

   i.e. ``|v|·Δt + v² / (2·acc_lim_x) <= dist(v, ω)`` (eq. 9, ``v <= sqrt(2·dist·acc)`` plus the one-period
   latency of a sampled controller) and the angular counterpart ``|ω| <= sqrt(2·φ·acc_lim_theta)`` for the
   angle φ swept before contact. With ``reject_collisions`` (the ROS behaviour, default) any arc whose
   footprint touches an obstacle within ``sim_time`` is dropped as well; without it the arc is scored
   up to its last free pose. An obstacle already inside the padded footprint only counts when the arc
   gets *closer* to it, so the robot can always back or turn away from a point it is touching.
4. **Score** (eq. 11): ``G = heading_bias·heading + clearance_bias·dist + velocity_bias·vel +
   goal_distance_bias·progress + path_distance_bias·path − occdist_scale·occ``, every term in [0, 1]:
   heading = 1 − |θ| / π (eq. 12, θ the angle between the arc's final heading and the way to the target
   from its final pose), dist = min(d / max_clearance, 1) (eq. 13, d the smallest clearance along the
   arc), vel = v / v_max (eq. 14, v_max the top of the dynamic window), progress = the distance gained
   towards the target over the arc (0.5 = none, normalised by max_vel_x·sim_time), path = closeness of
   the arc's end to the global path, occ = costmap-style inflation cost ``exp(−cost_scaling_factor·d)``
   while the arc passes within ``inflation_radius``. ``normalize=True`` additionally divides each positive
   term by its mean over the admissible pairs (Fox et al.'s normalisation).

   With ``use_navigation_function`` (default) "distance to the target" and "the way to the target" are
   read from an NF1 navigation function (Brock & Khatib's global dynamic window): a Dijkstra wavefront
   from the target over a ``local_costmap_size`` grid of the scan, cells within the padded footprint
   blocked and cells near obstacles made dearer (``nf_inflation_weight``), the grid world-aligned so it
   does not jitter as the robot turns. Progress is the drop of the NF value and the heading target is the
   NF's descent direction, so the robot heads around an obstacle instead of into the local minimum in
   front of it (ROS's goal_distance_bias is likewise a wavefront distance). Without it both are measured
   along the straight line to the target.

The target is a local goal ``lookahead_distance`` ahead of the robot along ``obs.path`` when a path is
given, else the goal itself. Once within the goal's ``xy_tolerance`` (latched) the robot stops
translating, turns in place to ``goal.yaw`` when one is given, then stops.

Safety rules: a missing scan or one older than ``max_scan_age`` gives ``Command(0, 0)`` with
``last_info["stopped"]`` naming the reason; so does a non-finite pose.

Recovery (``recovery_behavior="rotate"``, default): when no sampled pair is admissible, or the best one
is standing still away from the goal (stuck), the robot brakes to v = 0 and turns in place (safe for the
circular footprint) towards an *escape heading* — the direction with ``escape_distance`` of free straight
line whose probe point has the lowest NF value — until it faces it (``escape_yaw_tolerance``), DWA finds
a moving pair, or ``escape_timeout`` passes. ``recovery_behavior="stop"`` commands (0, 0) when nothing is
admissible. Either way ``last_info["mode"] == "recovery"`` and ``last_info["reason"]`` says why.

The helpers shared with pure pursuit and the wheel PID live here too: :class:`ControllerConfig`
(``from_dict`` / ``from_yaml`` with ROS-style aliases), :func:`scan_points_base`, :func:`scan_problem`.
"""

from __future__ import annotations

import dataclasses
import heapq
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numba as nb
import numpy as np
import yaml
from scipy import ndimage

from lidarnav.errors import ConfigError
from lidarnav.planning.base import Goal, Observation, register_controller
from lidarnav.robot import Command, RobotConfig, preset

__all__ = [
    "DWA",
    "ControllerConfig",
    "DWAConfig",
    "PathTracker",
    "dynamic_window",
    "resolve_robot",
    "navigation_function",
    "navigation_terms",
    "scan_points_base",
    "scan_problem",
    "sweep_clearance",
]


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
            raise ConfigError(f"{cls.__name__}: unknown parameter(s) {sorted(unknown)}; known: {sorted(names)}")
        try:
            return cls(**out)
        except TypeError as e:
            raise ConfigError(f"{cls.__name__}: {e}") from e

    @classmethod
    def from_yaml(cls, path, namespace: str | None = None):
        path = Path(path)
        try:
            d = yaml.safe_load(path.read_text())
        except (OSError, yaml.YAMLError) as e:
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


# ---------------------------------------------------------------------------------------------------------
# scan handling
# ---------------------------------------------------------------------------------------------------------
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
        ok = np.isfinite(r) & np.isfinite(a) & (r >= 0.0)
        lo = float(getattr(scan, "range_min", 0.0) or 0.0)
        hi = float(getattr(scan, "range_max", math.inf) or math.inf)
        if math.isfinite(lo):
            ok &= r >= lo
        if math.isfinite(hi):
            ok &= r < hi
        r, a = r[ok], a[ok]
        pts = np.column_stack([r * np.cos(a), r * np.sin(a)])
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
        self._seg = 0
        self.path = np.empty((0, 2))
        self._cum = np.zeros(0)

    def set_path(self, path) -> bool:
        """Use ``path`` (K, 2); returns False when it holds no finite point. A new path restarts the search."""
        p = np.asarray(path, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] < 2:
            return False
        p = p[:, :2]
        p = p[np.isfinite(p).all(axis=1)]
        if p.shape[0] == 0:
            return False
        if p.shape[0] > 1:  # drop repeated points: zero-length segments
            keep = np.ones(p.shape[0], bool)
            keep[1:] = np.any(np.diff(p, axis=0) != 0.0, axis=1)
            p = p[keep]
        key = (p.shape[0], p[0].tobytes(), p[-1].tobytes(), float(p.sum()))
        if key != self._key:
            self._key = key
            self.path = p
            seg = np.hypot(*np.diff(p, axis=0).T) if p.shape[0] > 1 else np.zeros(0)
            self._cum = np.concatenate([[0.0], np.cumsum(seg)])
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
        if s >= self._cum[-1]:
            return p[-1].copy()
        i = int(np.searchsorted(self._cum, s, side="right")) - 1
        f = (s - self._cum[i]) / max(self._cum[i + 1] - self._cum[i], 1e-18)
        return p[i] + f * (p[i + 1] - p[i])

    def between(self, s0: float, s1: float) -> np.ndarray:
        """The path between arc lengths s0 < s1 as a polyline (its end points interpolated)."""
        inner = self.path[(self._cum > s0) & (self._cum < s1)]
        return np.vstack([self.point_at(s0)[None], inner, self.point_at(s1)[None]])


# ---------------------------------------------------------------------------------------------------------
# configuration
# ---------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DWAConfig(ControllerConfig):
    """DWA parameters, named as in ROS ``dwa_local_planner`` where one exists. Velocity / acceleration
    limits left at None are taken from the robot (``RobotConfig``: max_v, min_v clipped at 0, max_omega,
    max_acc, max_alpha); the footprint radius from its radius (bounding radius for a rectangle)."""

    # limits (eq. 7, eq. 8)
    max_vel_x: float | None = None  # m/s
    min_vel_x: float | None = 0.0  # m/s; < 0 allows reversing; None = the robot's min_v
    max_vel_theta: float | None = None  # rad/s
    acc_lim_x: float | None = None  # m/s²
    acc_lim_theta: float | None = None  # rad/s²
    controller_frequency: float = 10.0  # Hz; Δt of the dynamic window = 1 / controller_frequency
    # rollout
    sim_time: float = 1.7  # s
    sim_granularity: float = 0.1  # m of travel between collision-checked poses (checks stay conservative)
    vx_samples: int = 20
    vth_samples: int = 20
    # footprint and obstacles
    footprint_radius: float | None = None  # m
    footprint_padding: float = 0.05  # m added to the footprint for collision checks
    inflation_radius: float = 0.6  # m from the robot centre; occ cost is zero beyond
    cost_scaling_factor: float = 5.0  # 1/m, occ = exp(-factor * clearance)
    max_clearance: float = 1.0  # m: D of eq. 13
    reject_collisions: bool = True  # drop arcs that touch an obstacle within sim_time (ROS); else eq. 9 only
    use_navigation_function: bool = True  # progress / heading along an NF1 grid, not the straight line
    local_costmap_size: float = 6.0  # m, side of the square NF grid centred on the robot
    local_costmap_resolution: float = 0.1  # m
    nf_inflation_weight: float = 1.0  # NF step cost 1 + weight·exp(-cost_scaling_factor·clearance) near obstacles
    # scoring (eq. 11-14 and the ROS biases)
    heading_bias: float = 0.4  # α
    clearance_bias: float = 0.3  # β
    velocity_bias: float = 0.2  # γ
    goal_distance_bias: float = 1.0  # progress towards the (local) goal
    path_distance_bias: float = 0.5  # closeness of the arc's end to the global path
    occdist_scale: float = 0.2  # weight of the inflation cost
    normalize: bool = False  # divide each positive term by its mean over the admissible pairs (Fox et al.)
    path_distance_max: float = 1.0  # m: path term reaches 0 this far from the path
    lookahead_distance: float = 1.5  # m along obs.path to the local goal
    # goal and safety
    latch_xy_goal_tolerance: bool = True
    rotate_to_goal_gain: float = 2.0  # 1/s, ω = gain · yaw error (bounded by limits and braking)
    max_scan_age: float = 0.5  # s
    recovery_behavior: str = "rotate"  # "rotate" | "stop" when no pair is admissible or the robot is stuck
    recovery_vel_theta: float = 1.0  # rad/s, top turn rate of the escape rotation
    escape_distance: float = 0.5  # m of free straight line the escape heading must offer
    escape_min_vel_theta: float = 0.1  # rad/s: best (0, |ω| below this) away from the goal = stuck
    escape_yaw_tolerance: float = 0.2  # rad: the escape rotation ends this close to its heading
    escape_timeout: float = 4.0  # s

    ALIASES: ClassVar[dict[str, str]] = {
        "max_rot_vel": "max_vel_theta",
        "max_vel_trans": "max_vel_x",
        "acc_lim_th": "acc_lim_theta",
        "acc_lim_trans": "acc_lim_x",
        "alpha": "heading_bias",
        "beta": "clearance_bias",
        "gamma": "velocity_bias",
        "vtheta_samples": "vth_samples",
        "forward_point_distance": "lookahead_distance",
        "inscribed_radius": "footprint_radius",
    }

    def __post_init__(self) -> None:
        self._check(
            positive=(
                "max_vel_x",
                "max_vel_theta",
                "acc_lim_x",
                "acc_lim_theta",
                "controller_frequency",
                "sim_time",
                "sim_granularity",
                "footprint_radius",
                "max_clearance",
                "path_distance_max",
                "lookahead_distance",
                "local_costmap_size",
                "local_costmap_resolution",
                "max_scan_age",
                "rotate_to_goal_gain",
                "recovery_vel_theta",
                "escape_distance",
                "escape_yaw_tolerance",
                "escape_timeout",
            ),
            nonnegative=(
                "footprint_padding",
                "inflation_radius",
                "cost_scaling_factor",
                "heading_bias",
                "clearance_bias",
                "velocity_bias",
                "goal_distance_bias",
                "path_distance_bias",
                "occdist_scale",
                "nf_inflation_weight",
                "escape_min_vel_theta",
            ),
            integers=("vx_samples", "vth_samples"),
        )
        if self.min_vel_x is not None:
            if not math.isfinite(self.min_vel_x):
                raise ConfigError(f"DWAConfig.min_vel_x must be finite, got {self.min_vel_x!r}")
            if self.max_vel_x is not None and self.min_vel_x > self.max_vel_x:
                raise ConfigError(f"DWAConfig.min_vel_x ({self.min_vel_x}) > max_vel_x ({self.max_vel_x})")
        if self.recovery_behavior not in ("rotate", "stop"):
            raise ConfigError(f"DWAConfig.recovery_behavior must be 'rotate' or 'stop', got {self.recovery_behavior!r}")

    def for_robot(self, robot: RobotConfig | str | None) -> DWAConfig:
        """A copy with every None limit / footprint filled from ``robot``."""
        r = resolve_robot(robot)
        fill = {
            "max_vel_x": r.max_v,
            "min_vel_x": min(r.min_v, 0.0),
            "max_vel_theta": r.max_omega,
            "acc_lim_x": r.max_acc,
            "acc_lim_theta": r.max_alpha,
            "footprint_radius": r.radius if r.footprint == "circle" else r.bounding_radius,
        }
        out = dataclasses.replace(self, **{k: v for k, v in fill.items() if getattr(self, k) is None})
        if out.min_vel_x > out.max_vel_x:
            raise ConfigError(f"DWAConfig.min_vel_x ({out.min_vel_x}) > max_vel_x ({out.max_vel_x})")
        return out

    @property
    def period(self) -> float:
        return 1.0 / self.controller_frequency


def dynamic_window(cfg: DWAConfig, v: float, w: float) -> tuple[float, float, float, float]:
    """(v_lo, v_hi, w_lo, w_hi): eq. 8 intersected with eq. 7. A measured twist outside the limits is first
    clipped to them, so the window is never empty."""
    dt = cfg.period
    v = min(max(v, cfg.min_vel_x), cfg.max_vel_x)
    w = min(max(w, -cfg.max_vel_theta), cfg.max_vel_theta)
    return (
        max(cfg.min_vel_x, v - cfg.acc_lim_x * dt),
        min(cfg.max_vel_x, v + cfg.acc_lim_x * dt),
        max(-cfg.max_vel_theta, w - cfg.acc_lim_theta * dt),
        min(cfg.max_vel_theta, w + cfg.acc_lim_theta * dt),
    )


def _axis(lo: float, hi: float, n: int, snap: float | None) -> np.ndarray:
    a = np.linspace(lo, hi, n) if n > 1 else np.array([0.5 * (lo + hi)])
    if snap is not None and lo <= snap <= hi and n > 1:
        a[int(np.argmin(np.abs(a - snap)))] = snap
    return a


# ---------------------------------------------------------------------------------------------------------
# the sweep kernel
# ---------------------------------------------------------------------------------------------------------
@nb.njit(cache=True, inline="always")
def _arc(v, w, t):
    """Pose (x, y) after holding (v, ω) for t from the origin heading +x (exact, also for ω -> 0)."""
    a = w * t
    if abs(a) < 1e-6:
        return v * t * (1.0 - a * a / 6.0), v * t * 0.5 * a
    return v / w * math.sin(a), v / w * (1.0 - math.cos(a))


@nb.njit(cache=True, fastmath={"reassoc", "nsz", "contract"})
def sweep_clearance(v, w, t, px, py, thr2, cap, exact, E, res):
    """Sweep N constant-twist arcs (v, w: (N,)) sampled at times t (T+1,), t[0] = 0, against points
    (px, py) sorted by px. Returns, per arc, the smallest distance from its poses 1..T to any point (capped
    at ``cap``) and the index of the first pose closer than ``sqrt(thr2[j])`` to some point j (T+1 when
    there is none); poses after the first contact are not examined.

    ``E`` (n, n) is the distance from each cell centre of a grid of cell size ``res`` centred on the origin
    to the nearest cell holding a point (see :func:`_point_distance_grid`). A pose whose lower bound
    ``E - res·√2`` is below ``exact`` (which must be >= every ``sqrt(thr2)``) is measured exactly against
    the points; farther poses take ``E`` itself, within res·√2 of the truth. So contacts and distances
    below ``exact`` are exact and the rest costs one lookup."""
    N = v.shape[0]
    T1 = t.shape[0]
    M = px.shape[0]
    n = E.shape[0]
    half = 0.5 * n * res
    slack = res * math.sqrt(2.0)
    dmin = np.full(N, cap)
    hit = np.full(N, T1, np.int64)
    cx = np.empty(M)
    cy = np.empty(M)
    ct = np.empty(M)
    qx = np.empty(T1)
    qy = np.empty(T1)
    for i in range(N):
        x0 = 0.0
        x1 = 0.0
        y0 = 0.0
        y1 = 0.0
        for k in range(T1):
            qx[k], qy[k] = _arc(v[i], w[i], t[k])
            x0 = min(x0, qx[k])
            x1 = max(x1, qx[k])
            y0 = min(y0, qy[k])
            y1 = max(y1, qy[k])
        m = 0  # points near this arc's bounding box, compacted and still sorted by x
        for j in range(M):
            if x0 - exact <= px[j] <= x1 + exact and y0 - exact <= py[j] <= y1 + exact:
                cx[m] = px[j]
                cy[m] = py[j]
                ct[m] = thr2[j]
                m += 1
        best2 = cap * cap  # exact squared distances, only below exact²
        approx = cap  # estimates from E for poses with nothing within ``exact``
        last = T1 if v[i] != 0.0 else min(T1, 2)  # turning in place: one position
        for k in range(1, last):
            x = qx[k]
            y = qy[k]
            ci = int(math.floor((x + half) / res))
            cj = int(math.floor((y + half) / res))
            inside = 0 <= ci < n and 0 <= cj < n
            if inside and E[ci, cj] - slack >= exact:
                approx = min(approx, E[ci, cj])
                continue
            lo = np.searchsorted(cx[:m], x - exact)
            hi = np.searchsorted(cx[:m], x + exact, side="right")
            coll = 0
            b = exact * exact
            for q in range(lo, hi):
                dx = cx[q] - x
                dy = cy[q] - y
                d2 = dx * dx + dy * dy
                b = min(b, d2)
                coll += d2 < ct[q]
            if b < exact * exact:
                best2 = min(best2, b)
            elif inside:
                approx = min(approx, max(E[ci, cj], exact))
            if coll > 0:
                hit[i] = k
                break
        dmin[i] = min(math.sqrt(best2), approx, cap)
    return dmin, hit


def _point_distance_grid(pts: np.ndarray, half: float, res: float) -> np.ndarray:
    """(n, n) distance from each cell centre (grid centred on the origin, side 2·half) to the nearest cell
    centre holding a point; inf everywhere when there is no point in the grid."""
    n = max(2, math.ceil(2.0 * half / res))
    h = 0.5 * n * res
    ij = np.floor((pts + h) / res).astype(np.int64)
    ok = ((ij >= 0) & (ij < n)).all(axis=1)
    if not ok.any():
        return np.full((n, n), np.inf)
    free = np.ones((n, n), bool)
    free[ij[ok, 0], ij[ok, 1]] = False
    return ndimage.distance_transform_edt(free) * res


@nb.njit(cache=True)
def navigation_function(px, py, n, res, infl, tx, ty, soft=0.0, scale=0.0, weight=0.0):
    """NF1 navigation function (Brock & Khatib's global DWA) on an n x n grid of cell size ``res`` centred
    on the origin: cells within ``infl`` of a point are blocked; the others get their 8-connected
    shortest distance to the target (tx, ty), each step costing its length times ``1 + weight·exp(-scale·
    (d - infl))`` for a cell at distance d < ``soft`` from the nearest point (a costmap-style inflation, so
    routes keep clear of obstacles where they can). A target outside the grid is reached through the
    border cells, each seeded with its straight-line distance to it (free space assumed outside).
    Returns (F (n, n) float64, inf = unreachable or blocked; blocked (n, n) bool). Index [i, j] is
    x = (i + 0.5 - n/2)·res, y = (j + 0.5 - n/2)·res."""
    half = 0.5 * n * res
    blocked = np.zeros((n, n), np.bool_)
    near2 = np.full((n, n), np.inf)  # squared distance to the nearest point, within ``soft``
    reach = max(infl, soft if weight > 0.0 else 0.0)
    rc = int(math.ceil(reach / res)) + 1
    infl2 = infl * infl
    reach2 = reach * reach
    for p in range(px.shape[0]):
        ci = int(math.floor((px[p] + half) / res))
        cj = int(math.floor((py[p] + half) / res))
        for i in range(max(ci - rc, 0), min(ci + rc + 1, n)):
            cx = (i + 0.5) * res - half - px[p]
            for j in range(max(cj - rc, 0), min(cj + rc + 1, n)):
                cy = (j + 0.5) * res - half - py[p]
                d2 = cx * cx + cy * cy
                if d2 <= infl2:
                    blocked[i, j] = True
                if d2 <= reach2 and d2 < near2[i, j]:
                    near2[i, j] = d2
    mult = np.ones((n, n))
    if weight > 0.0:
        for i in range(n):
            for j in range(n):
                if math.isfinite(near2[i, j]) and not blocked[i, j]:
                    mult[i, j] = 1.0 + weight * math.exp(-scale * max(math.sqrt(near2[i, j]) - infl, 0.0))
    F = np.full((n, n), np.inf)
    ti = int(math.floor((tx + half) / res))
    tj = int(math.floor((ty + half) / res))
    heap = [(0.0, 0)]
    heap.pop()
    if 0 <= ti < n and 0 <= tj < n:
        F[ti, tj] = math.hypot((ti + 0.5) * res - half - tx, (tj + 0.5) * res - half - ty)
        heap.append((F[ti, tj], ti * n + tj))
    else:
        for b in range(4 * (n - 1)):
            if b < n:
                i, j = b, 0
            elif b < 2 * n - 1:
                i, j = n - 1, b - n + 1
            elif b < 3 * n - 2:
                i, j = 3 * n - 3 - b, n - 1
            else:
                i, j = 0, 4 * n - 4 - b
            if not blocked[i, j]:
                F[i, j] = math.hypot((i + 0.5) * res - half - tx, (j + 0.5) * res - half - ty)
                heap.append((F[i, j], i * n + j))
        heapq.heapify(heap)
    diag = res * math.sqrt(2.0)
    while len(heap) > 0:
        d, k = heapq.heappop(heap)
        i = k // n
        j = k - i * n
        if d > F[i, j]:
            continue
        for di in range(-1, 2):
            for dj in range(-1, 2):
                if di == 0 and dj == 0:
                    continue
                a = i + di
                b = j + dj
                if a < 0 or a >= n or b < 0 or b >= n or blocked[a, b]:
                    continue
                nd = d + (diag if di != 0 and dj != 0 else res) * 0.5 * (mult[i, j] + mult[a, b])
                if nd < F[a, b]:
                    F[a, b] = nd
                    heapq.heappush(heap, (nd, a * n + b))
    return F, blocked


def _polyline_distance(qx: np.ndarray, qy: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Distance from each query point to the polyline (K, 2), vectorised over queries and segments."""
    if poly.shape[0] == 1:
        return np.hypot(qx - poly[0, 0], qy - poly[0, 1])
    a, d = poly[:-1], np.diff(poly, axis=0)
    L2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-18)
    rx = qx[:, None] - a[None, :, 0]
    ry = qy[:, None] - a[None, :, 1]
    t = np.clip((rx * d[None, :, 0] + ry * d[None, :, 1]) / L2[None], 0.0, 1.0)
    return np.hypot(rx - t * d[None, :, 0], ry - t * d[None, :, 1]).min(axis=1)


@nb.njit(cache=True)
def _interp_one(F, x, y, res, big):
    """Bilinear interpolation of the centred grid F at (x, y) over its finite cells (inf cells count as
    ``big``; with big = inf they are skipped, and inf is returned when all four are). Outside the grid
    the border value is used."""
    n = F.shape[0]
    fx = min(max(x / res + 0.5 * n - 0.5, 0.0), n - 1.0)
    fy = min(max(y / res + 0.5 * n - 0.5, 0.0), n - 1.0)
    i0 = min(int(math.floor(fx)), n - 2)
    j0 = min(int(math.floor(fy)), n - 2)
    ax = fx - i0
    ay = fy - j0
    num = 0.0
    den = 0.0
    for di in range(2):
        for dj in range(2):
            wgt = (ax if di else 1.0 - ax) * (ay if dj else 1.0 - ay)
            f = F[i0 + di, j0 + dj]
            if not math.isfinite(f):
                if not math.isfinite(big):
                    continue
                f = big
            num += wgt * f
            den += wgt
    return num / den if den > 1e-12 else math.inf


@nb.njit(cache=True, inline="always")
def _slope(fm, f0, fp):
    """Central difference of three samples spaced by one step, one-sided where a neighbour is inf."""
    if math.isfinite(fm) and math.isfinite(fp):
        return 0.5 * (fp - fm)
    if math.isfinite(fp) and math.isfinite(f0):
        return fp - f0
    if math.isfinite(fm) and math.isfinite(f0):
        return f0 - fm
    return 0.0


@nb.njit(cache=True)
def navigation_terms(F, ex, ey, res):
    """Per end pose (ex, ey): the NF value (bilinear over the finite cells, inf when unreachable) and its
    gradient (per grid step; central differences, one-sided next to blocked cells, 0 when unknown)."""
    N = ex.shape[0]
    f = np.empty(N)
    gx = np.empty(N)
    gy = np.empty(N)
    for i in range(N):
        x = ex[i]
        y = ey[i]
        f0 = _interp_one(F, x, y, res, math.inf)
        f[i] = f0
        gx[i] = _slope(_interp_one(F, x - res, y, res, math.inf), f0, _interp_one(F, x + res, y, res, math.inf))
        gy[i] = _slope(_interp_one(F, x, y - res, res, math.inf), f0, _interp_one(F, x, y + res, res, math.inf))
    return f, gx, gy


# ---------------------------------------------------------------------------------------------------------
# the controller
# ---------------------------------------------------------------------------------------------------------
@register_controller("dwa")
class DWA:
    """``DWA(config=None, robot="p3dx", **params)``; ``act(obs, goal) -> Command``. ``params`` are
    :class:`DWAConfig` fields (or their aliases) and override ``config``. After each call ``last_info``
    describes the decision (``mode``, ``reason``, ``n_admissible``, ``time_ms``, ...)."""

    def __init__(self, config: DWAConfig | dict | str | Path | None = None, robot=None, **params) -> None:
        if config is None:
            base = DWAConfig()
        elif isinstance(config, DWAConfig):
            base = config
        elif isinstance(config, dict):
            base = DWAConfig.from_dict(config)
        elif isinstance(config, str | Path):
            base = DWAConfig.from_yaml(config)
        else:
            raise ConfigError(f"DWA config must be a DWAConfig, dict or YAML path, got {type(config).__name__}")
        if params:
            base = DWAConfig.from_dict({**dataclasses.asdict(base), **params})
        self.robot = resolve_robot(robot)
        self.config = base.for_robot(self.robot)
        self.tracker = PathTracker()
        self.reset()

    def reset(self) -> None:
        self.tracker.reset()
        self._goal_key = None
        self._xy_reached = False
        self._last_cmd = (0.0, 0.0)
        self.last_info: dict = {}
        self.last_samples = np.empty((0, 2))
        self.last_scores = np.empty(0)
        self._escape: tuple[float, float] | None = None  # (world heading, time limit) while escaping

    # -- pieces, usable on their own -------------------------------------------------------------
    def window(self, twist: tuple[float, float]) -> tuple[float, float, float, float]:
        return dynamic_window(self.config, float(twist[0]), float(twist[1]))

    def samples(self, twist: tuple[float, float]) -> np.ndarray:
        """(vx_samples · vth_samples, 2) (v, ω) pairs on the dynamic window."""
        c = self.config
        v_lo, v_hi, w_lo, w_hi = self.window(twist)
        vs = _axis(v_lo, v_hi, c.vx_samples, 0.0)
        ws = _axis(w_lo, w_hi, c.vth_samples, 0.0)
        V, W = np.meshgrid(vs, ws, indexing="ij")
        return np.column_stack([V.ravel(), W.ravel()])

    def horizon(self, samples: np.ndarray) -> np.ndarray:
        """Rollout times (T+1,): ``sim_time`` cut so that no arc moves more than ``sim_granularity`` between
        two checked poses."""
        c = self.config
        vmax = float(np.abs(samples[:, 0]).max()) if samples.size else 0.0
        n = max(1, math.ceil(vmax * c.sim_time / c.sim_granularity - 1e-9))
        return np.linspace(0.0, c.sim_time, n + 1)

    def rollout(self, samples: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Constant-twist arcs from the base origin: (t (T+1,), x, y, θ each (N, T+1)). For inspection and
        plots; ``evaluate`` sweeps the same arcs without storing them."""
        t = self.horizon(samples)
        v, w = samples[:, :1], samples[:, 1:2]
        a = w * t[None]  # heading change
        vt = v * t[None]
        xs = vt * np.sinc(a / np.pi)  # v/ω sin(ωt), exact at ω = 0
        ys = vt * (0.5 * a) * np.sinc(a / (2.0 * np.pi)) ** 2  # v/ω (1 - cos ωt)
        return t, xs, ys, a

    def grid_frame(self, pose: tuple[float, float, float]) -> tuple[float, float, float]:
        """(θ, dx, dy) of the NF grid frame: world-aligned axes, origin at the robot's position snapped to
        the grid, so cells stay put in the world as the robot moves and turns (a base-aligned grid would
        re-rasterise every obstacle each step and make the field jitter). Base point p maps to R(θ)p + d."""
        res = self.config.local_costmap_resolution
        x, y, th = pose
        return (th, x - round(x / res) * res, y - round(y / res) * res)

    def navigation_field(
        self, points: np.ndarray, target: tuple[float, float], frame: tuple[float, float, float] = (0.0, 0.0, 0.0)
    ) -> np.ndarray | None:
        """The NF1 grid (local costmap around the robot, in the ``frame`` of :meth:`grid_frame`) towards
        ``target``; points and target in the base frame. None when ``use_navigation_function`` is off."""
        c = self.config
        if not c.use_navigation_function:
            return None
        res = c.local_costmap_resolution
        n = 2 * max(2, math.ceil(0.5 * c.local_costmap_size / res))  # even: cell edges on the world grid
        r_c = c.footprint_radius + c.footprint_padding
        infl = max(r_c, 0.5 * res)
        half = 0.5 * n * res + infl
        q = _to_grid(frame, points)
        q = q[(np.abs(q[:, 0]) < half) & (np.abs(q[:, 1]) < half)]
        tg = _to_grid(frame, np.array([target], dtype=np.float64))[0]
        qx, qy = np.ascontiguousarray(q[:, 0]), np.ascontiguousarray(q[:, 1])
        F, _ = navigation_function(
            qx, qy, n, res, infl, tg[0], tg[1], c.inflation_radius, c.cost_scaling_factor, c.nf_inflation_weight
        )
        return F

    def evaluate(
        self,
        points: np.ndarray,
        twist: tuple[float, float],
        target: tuple[float, float],
        path: np.ndarray | None = None,
        frame: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> dict:
        """Score every sample of the window. ``points`` (M, 2), ``target`` and ``path`` (K, 2) in the base
        frame; ``frame`` places the NF grid (:meth:`grid_frame`; the default is base-aligned). Returns the
        samples, the score (-inf = inadmissible) and every term, for inspection."""
        c = self.config
        S = self.samples(twist)
        v, w = np.ascontiguousarray(S[:, 0]), np.ascontiguousarray(S[:, 1])
        t = self.horizon(S)
        T = t.shape[0] - 1
        vmax = float(np.abs(v).max())
        step = vmax * c.sim_time / T  # longest move between two checked poses
        r_c = c.footprint_radius + c.footprint_padding
        # a contact between two checked poses is within this of one of them: the sweep never misses one
        r_chk = math.sqrt(r_c * r_c + 0.25 * step * step)
        cap = r_chk + max(c.max_clearance, c.inflation_radius - r_c, 0.0)
        exact = max(r_chk, c.inflation_radius) + 1e-6  # distances below this are exact
        reach = vmax * c.sim_time
        pts_all = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        pts_all = pts_all[np.isfinite(pts_all).all(axis=1)]
        d0 = np.hypot(pts_all[:, 0], pts_all[:, 1])
        keep = d0 <= reach + cap + 1e-9
        pts, d0 = pts_all[keep], d0[keep]
        order = np.argsort(pts[:, 0], kind="stable")
        pts, d0 = pts[order], d0[order]
        # a point already inside the footprint only blocks arcs that get closer to it
        thr = np.where(d0 < r_chk, np.maximum(d0 - 1e-3, 0.0), r_chk)
        px, py = np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1])
        E = _point_distance_grid(pts, reach + cap + c.local_costmap_resolution, c.local_costmap_resolution)
        dmin, hit = sweep_clearance(v, w, t, px, py, thr * thr, cap, exact, E, c.local_costmap_resolution)
        collides = hit <= T
        t_hit = np.where(collides, t[np.minimum(hit, T)], np.inf)
        # eq. 9 with one control period of latency: brake along the arc before the first contact
        t_brake = c.period + np.maximum(np.abs(v) / (2 * c.acc_lim_x), np.abs(w) / (2 * c.acc_lim_theta))
        moving = (v != 0.0) | (w != 0.0)
        admissible = ~moving | (t_brake <= t_hit)
        if c.reject_collisions:
            admissible &= ~collides
        # the scored end of each arc: its last free pose
        t_end = t[np.where(collides, np.maximum(hit - 1, 0), T)]
        a = w * t_end
        ex = v * t_end * np.sinc(a / np.pi)
        ey = v * t_end * (0.5 * a) * np.sinc(a / (2.0 * np.pi)) ** 2
        eth = a
        gx, gy = float(target[0]), float(target[1])
        to_g = np.hypot(gx - ex, gy - ey)
        bearing = np.arctan2(gy - ey, gx - ex)
        d_start = math.hypot(gx, gy)
        d_end = to_g
        F = self.navigation_field(pts_all, (gx, gy), frame)
        nf_used = False
        if F is not None:
            res = c.local_costmap_resolution
            q = _to_grid(frame, np.column_stack([ex, ey]))
            f_end, gxx, gyy = navigation_terms(F, np.ascontiguousarray(q[:, 0]), np.ascontiguousarray(q[:, 1]), res)
            f0 = _interp_one(F, frame[1], frame[2], res, math.inf)
            if np.isfinite(f_end).any():
                nf_used = True
                if not math.isfinite(f0):
                    f0 = float(f_end[np.isfinite(f_end)].min())
                d_start, d_end = f0, np.where(np.isfinite(f_end), f_end, f0 + c.max_vel_x * c.sim_time)
                # the NF's descent direction (grid frame -> base frame) replaces the straight bearing in eq. 12
                ok = np.hypot(gxx, gyy) > 1e-9
                bearing = np.where(ok, np.arctan2(-gyy, -gxx) - frame[0], bearing)
        err = _wrap(bearing - eth)
        heading = np.where(to_g > 1e-6, 1.0 - np.abs(err) / np.pi, 1.0)  # eq. 12
        clear = np.maximum(dmin - r_c, 0.0)
        dist = np.minimum(clear / c.max_clearance, 1.0)  # eq. 13
        v_top = float(v.max())
        v_top = v_top if v_top > 1e-9 else c.max_vel_x
        vel = v / v_top  # eq. 14
        prog = np.clip((d_start - d_end) / (c.max_vel_x * c.sim_time), -1.0, 1.0)
        progress = 0.5 * (1.0 + prog)
        if path is not None and len(path) > 0:
            pdist = _polyline_distance(ex, ey, np.asarray(path, dtype=np.float64).reshape(-1, 2))
            path_term = 1.0 - np.minimum(pdist / c.path_distance_max, 1.0)
        else:
            path_term = np.zeros(S.shape[0])
        occ = np.where(dmin < c.inflation_radius, np.exp(-c.cost_scaling_factor * clear), 0.0)
        terms = {"heading": heading, "dist": dist, "vel": vel, "progress": progress, "path": path_term}
        if c.normalize and admissible.any():
            for k, arr in terms.items():
                m = float(np.abs(arr[admissible]).mean())
                if m > 1e-12:
                    terms[k] = arr / m
        score = (
            c.heading_bias * terms["heading"]
            + c.clearance_bias * terms["dist"]
            + c.velocity_bias * terms["vel"]
            + c.goal_distance_bias * terms["progress"]
            + c.path_distance_bias * terms["path"]
            - c.occdist_scale * occ
        )
        score = np.where(admissible, score, -np.inf)
        return {
            "samples": S,
            "score": score,
            "admissible": admissible,
            "collides": collides,
            "t_hit": t_hit,
            "clearance": clear,
            "occ": occ,
            "end": np.column_stack([ex, ey, eth]),
            "n_points": int(pts.shape[0]),
            "navigation_function": nf_used,
            "nf": F,
            **{f"term_{k}": arr for k, arr in terms.items()},
        }

    def escape_heading(
        self,
        points: np.ndarray,
        target: tuple[float, float],
        F: np.ndarray | None = None,
        frame: tuple[float, float, float] = (0.0, 0.0, 0.0),
        n_dirs: int = 36,
    ) -> tuple[float, float]:
        """(heading in the base frame, free distance) to turn to when the robot is stuck: among the
        ``n_dirs`` directions whose straight line is free for ``escape_distance``, the one whose probe point
        that far out has the lowest NF value (straight-line distance to the target without an NF); when
        none is that free, the freest direction."""
        c = self.config
        r = c.footprint_radius + c.footprint_padding
        L = c.escape_distance
        phi = -np.pi + (2 * np.pi / n_dirs) * np.arange(n_dirs)
        u, uy = np.cos(phi), np.sin(phi)
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if pts.shape[0]:
            xa = u[:, None] * pts[None, :, 0] + uy[:, None] * pts[None, :, 1]  # along
            ya = -uy[:, None] * pts[None, :, 0] + u[:, None] * pts[None, :, 1]  # across
            ahead = (xa > 0.0) & (np.abs(ya) < r)
            s_free = np.where(ahead, xa - np.sqrt(np.maximum(r * r - ya * ya, 0.0)), np.inf).min(axis=1)
        else:
            s_free = np.full(n_dirs, np.inf)
        probe = np.column_stack([L * u, L * uy])
        if F is not None:
            q = _to_grid(frame, probe)
            f = np.array([_interp_one(F, a, b, c.local_costmap_resolution, math.inf) for a, b in q])
        else:
            f = np.hypot(target[0] - probe[:, 0], target[1] - probe[:, 1])
        free = s_free >= L
        if not free.any():
            k = int(np.argmax(s_free))
        else:
            f = np.where(free & np.isfinite(f), f, np.inf)
            if not np.isfinite(f).any():
                f = np.where(free, np.hypot(target[0] - probe[:, 0], target[1] - probe[:, 1]), np.inf)
            k = int(np.argmin(f + 1e-6 * np.abs(phi)))
        return float(phi[k]), float(s_free[k])

    # -- the control step ---------------------------------------------------------------------
    def _stop(self, reason: str, **info) -> Command:
        self.last_info = {"mode": "stopped", "stopped": reason, "reason": reason, **info}
        self._last_cmd = (0.0, 0.0)
        return Command(0.0, 0.0)

    def _rotate_towards(self, err: float, w_c: float, gain: float, w_cap: float) -> float:
        """A turn-in-place rate for yaw error ``err``: proportional, capped, able to brake before the
        target (ω <= sqrt(2·α·|err|)) and inside the angular dynamic window."""
        c = self.config
        mag = min(gain * abs(err), w_cap, math.sqrt(2.0 * c.acc_lim_theta * abs(err)))
        w = math.copysign(mag, err)
        dw = c.acc_lim_theta * c.period
        return min(max(w, w_c - dw), w_c + dw)

    def act(self, obs: Observation, goal: Goal) -> Command:
        t0 = time.perf_counter()
        c = self.config
        pose = tuple(float(p) for p in obs.pose)
        if len(pose) != 3 or not all(math.isfinite(p) for p in pose):
            return self._stop(f"invalid pose {obs.pose!r}")
        problem = scan_problem(obs, c.max_scan_age)
        if problem is not None:
            return self._stop(problem)
        try:
            v_c, w_c = (float(a) for a in obs.twist)
        except (TypeError, ValueError):
            v_c, w_c = self._last_cmd
        if not (math.isfinite(v_c) and math.isfinite(w_c)):
            v_c, w_c = self._last_cmd
        key = (goal.x, goal.y, goal.yaw)
        if key != self._goal_key:
            self._goal_key = key
            self._xy_reached = False
        x, y, th = pose
        d_goal = math.hypot(goal.x - x, goal.y - y)

        # goal reached: turn to the goal yaw, then stop
        if d_goal <= goal.xy_tolerance or (self._xy_reached and c.latch_xy_goal_tolerance):
            self._xy_reached = True
            err = 0.0 if goal.yaw is None else float(_wrap(goal.yaw - th))
            if goal.yaw is None or abs(err) <= goal.yaw_tolerance:
                self._last_cmd = (0.0, 0.0)
                self.last_info = {"mode": "goal_reached", "goal_reached": True, "distance": d_goal}
                return Command(0.0, 0.0)
            w = self._rotate_towards(err, w_c, c.rotate_to_goal_gain, c.max_vel_theta)
            self._last_cmd = (0.0, w)
            self.last_info = {"mode": "rotate_to_goal", "yaw_error": err, "distance": d_goal}
            return Command(0.0, w)

        # the target: a local goal on the global path, else the goal
        path_base = None
        target_w = np.array([goal.x, goal.y])
        if obs.path is not None and self.tracker.set_path(obs.path):
            s, _ = self.tracker.project(x, y)
            s1 = min(s + c.lookahead_distance, self.tracker.length)
            target_w = self.tracker.point_at(s1)
            path_base = _to_base(pose, self.tracker.between(s, s1))
        gb = _to_base(pose, target_w[None])[0]

        pts = scan_points_base(obs.scan, obs.lidar_mount)
        frame = self.grid_frame(pose)
        ev = self.evaluate(pts, (v_c, w_c), (gb[0], gb[1]), path_base, frame)
        score = ev["score"]
        n_adm = int(ev["admissible"].sum())
        self.last_samples, self.last_scores = ev["samples"], score
        win = self.window((v_c, w_c))
        info = {
            "window": win,
            "n_samples": int(score.shape[0]),
            "n_admissible": n_adm,
            "n_points": ev["n_points"],
            "target": (float(target_w[0]), float(target_w[1])),
            "min_obstacle_dist": float(np.hypot(pts[:, 0], pts[:, 1]).min()) if pts.shape[0] else math.inf,
        }
        k = int(np.argmax(score))
        v, w = (float(a) for a in ev["samples"][k]) if n_adm else (0.0, 0.0)
        stuck = n_adm == 0 or (abs(v) < 1e-3 and abs(w) < c.escape_min_vel_theta)
        if stuck and self._escape is None and c.recovery_behavior == "rotate":
            phi, _ = self.escape_heading(pts, (gb[0], gb[1]), ev["nf"], frame)
            self._escape = (th + phi, obs.t + c.escape_timeout)
        if self._escape is not None:
            err = float(_wrap(self._escape[0] - th))
            if abs(err) <= c.escape_yaw_tolerance or obs.t > self._escape[1]:
                self._escape = None  # facing a free way out (or out of time): back to DWA
            elif n_adm == 0 or stuck or abs(v) < 1e-3:
                w = self._rotate_towards(err, w_c, c.rotate_to_goal_gain, c.recovery_vel_theta)
                reason = (
                    "no admissible velocity: every sampled arc hits an obstacle before it can stop"
                    if n_adm == 0
                    else "stuck: the best admissible velocity is standing still"
                )
                self._last_cmd = (0.0, w)
                self.last_info = {
                    "mode": "recovery",
                    "recovery": "rotate",
                    "reason": reason,
                    "escape_heading": self._escape[0],
                    "time_ms": 1e3 * (time.perf_counter() - t0),
                    **info,
                }
                return Command(0.0, w)
            else:
                self._escape = None  # DWA found a way to move again
        if n_adm == 0:
            reason = "no admissible velocity: every sampled arc hits an obstacle before it can stop"
            self._last_cmd = (0.0, 0.0)
            self.last_info = {"mode": "recovery", "recovery": "stop", "reason": reason, **info}
            return Command(0.0, 0.0)
        self._last_cmd = (v, w)
        self.last_info = {
            "mode": "dwa",
            "best": (v, w),
            "score": float(score[k]),
            "clearance": float(ev["clearance"][k]),
            "time_ms": 1e3 * (time.perf_counter() - t0),
            **info,
        }
        return Command(v, w)
