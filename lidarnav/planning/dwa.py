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
given, else the goal itself. Within ``final_approach_distance`` of the goal the robot stops chasing the
path: it turns in place towards the goal point (bearing error above ``final_approach_yaw_tolerance``), then
drives straight onto it with v <= sqrt(2·acc_lim_x·d) so that it can stop there — as long as that arc is
free of scan points, else the DWA decides as usual. Once within the goal's ``xy_tolerance`` (latched) the
robot stops translating, turns in place to ``goal.yaw`` when one is given, then stops; with
``stopped_goal_check`` (Nav2's stopped_goal_checker) ``last_info["goal_reached"]`` becomes True only once
|v| <= ``trans_stopped_velocity`` and |ω| <= ``rot_stopped_velocity`` as well (mode "stopping" before).

Speed (every step): the scan points, the exact distance grid (a Felzenszwalb EDT), the sweep (a bucket grid
of the points for the exact checks), the NF1 Dijkstra (a bucket queue: every step costs >= one cell) and the
scoring of all pairs are numba kernels; the Python layer only moves arrays between them.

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

import bisect
import dataclasses
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numba as nb
import numpy as np
import yaml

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
    # stopped goal check (Nav2's stopped_goal_checker): "goal_reached" only once the robot is also at rest
    stopped_goal_check: bool = True
    trans_stopped_velocity: float = 0.05  # m/s
    rot_stopped_velocity: float = 0.1  # rad/s
    # straight final approach: this close to the goal, stop chasing the path and turn / drive straight onto
    # the goal (braking so that it stops there), as long as that arc is free; 0 turns it off
    final_approach_distance: float = 0.6  # m
    final_approach_yaw_tolerance: float = 0.35  # rad: a larger bearing error to the goal first turns in place
    final_approach_gain: float = 1.0  # 1/s: v = gain · distance (capped by max_vel_x and the braking distance)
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
                "final_approach_yaw_tolerance",
                "final_approach_gain",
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
                "trans_stopped_velocity",
                "rot_stopped_velocity",
                "final_approach_distance",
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
    (px, py). Returns, per arc, the smallest distance from its poses 1..T to any point (capped at ``cap``)
    and the index of the first pose closer than ``sqrt(thr2[j])`` to some point j (T+1 when there is
    none); poses after the first contact are not examined.

    ``E`` (n, n) is the distance from each cell centre of a grid of cell size ``res`` centred on the origin
    to the nearest cell holding a point (see :func:`_point_distance_grid`). A pose whose lower bound
    ``E - res·√2`` is below ``exact`` (which must be >= every ``sqrt(thr2)``) is measured exactly against
    the points in the cells of a bucket grid (cell size about ``exact`` / 3) that overlap the square of
    side 2·``exact`` around it (every point within ``exact`` is there); farther poses take ``E`` itself,
    within res·√2 of the truth. So contacts and distances below ``exact`` are exact and the rest costs one
    lookup. The points need not be sorted."""
    N = v.shape[0]
    T1 = t.shape[0]
    M = px.shape[0]
    n = E.shape[0]
    half = 0.5 * n * res
    slack = res * math.sqrt(2.0)
    dmin = np.full(N, cap)
    hit = np.full(N, T1, np.int64)
    # bucket grid of the points (counting sort), cells at least ``exact`` wide
    bx0 = 0.0
    by0 = 0.0
    bx1 = 0.0
    by1 = 0.0
    for j in range(M):
        bx0 = min(bx0, px[j])
        bx1 = max(bx1, px[j])
        by0 = min(by0, py[j])
        by1 = max(by1, py[j])
    g = max(exact / 3.0, (bx1 - bx0) / 200.0, (by1 - by0) / 200.0, 1e-9)
    gnx = int((bx1 - bx0) / g) + 1
    gny = int((by1 - by0) / g) + 1
    start = np.zeros(gnx * gny + 1, np.int64)
    cell = np.empty(M, np.int64)
    for j in range(M):
        cell[j] = int((px[j] - bx0) / g) * gny + int((py[j] - by0) / g)
        start[cell[j] + 1] += 1
    for q in range(gnx * gny):
        start[q + 1] += start[q]
    fill = start[:-1].copy()
    cx = np.empty(M)
    cy = np.empty(M)
    ct = np.empty(M)
    for j in range(M):
        q = fill[cell[j]]
        fill[cell[j]] += 1
        cx[q] = px[j]
        cy[q] = py[j]
        ct[q] = thr2[j]
    ex2 = exact * exact
    for i in range(N):
        best2 = cap * cap  # exact squared distances, only below exact²
        approx = cap  # estimates from E for poses with nothing within ``exact``
        last = T1 if v[i] != 0.0 else min(T1, 2)  # turning in place: one position
        for k in range(1, last):
            x, y = _arc(v[i], w[i], t[k])
            ci = int(math.floor((x + half) / res))
            cj = int(math.floor((y + half) / res))
            inside = 0 <= ci < n and 0 <= cj < n
            if inside and E[ci, cj] - slack >= exact:
                approx = min(approx, E[ci, cj])
                continue
            coll = 0
            b = ex2
            a0 = max(int(math.floor((x - exact - bx0) / g)), 0)
            a1 = min(int(math.floor((x + exact - bx0) / g)), gnx - 1)
            c0 = max(int(math.floor((y - exact - by0) / g)), 0)
            c1 = min(int(math.floor((y + exact - by0) / g)), gny - 1)
            for a in range(a0, a1 + 1):
                if c0 <= c1:
                    q0 = start[a * gny + c0]  # the cells c0..c1 of one column are contiguous
                    q1 = start[a * gny + c1 + 1]
                    for q in range(q0, q1):
                        dx = cx[q] - x
                        dy = cy[q] - y
                        d2 = dx * dx + dy * dy
                        b = min(b, d2)
                        coll += d2 < ct[q]
            if b < ex2:
                best2 = min(best2, b)
            elif inside:
                approx = min(approx, max(E[ci, cj], exact))
            if coll > 0:
                hit[i] = k
                break
        dmin[i] = min(math.sqrt(best2), approx, cap)
    return dmin, hit


@nb.njit(cache=True)
def _linspace(lo, hi, n):
    """``np.linspace(lo, hi, n)``, value for value (numpy's own arithmetic), without its call overhead."""
    y = np.empty(n)
    if n == 1:
        y[0] = lo
        return y
    div = n - 1
    delta = hi - lo
    step = delta / div
    for k in range(n):
        y[k] = (k / div) * delta + lo if step == 0.0 else k * step + lo
    y[n - 1] = hi
    return y


@nb.njit(cache=True)
def _axis_nb(lo, hi, n):
    """The sample axis of the window: ``n`` values on [lo, hi] (the middle when n == 1), the one nearest
    to 0 replaced by 0 when 0 lies in the interval, so that standing still / driving straight is sampled."""
    if n == 1:
        a = np.empty(1)
        a[0] = 0.5 * (lo + hi)
        return a
    a = _linspace(lo, hi, n)
    if lo <= 0.0 <= hi:
        k = 0
        for i in range(1, n):
            if abs(a[i]) < abs(a[k]):
                k = i
        a[k] = 0.0
    return a


@nb.njit(cache=True)
def _window_samples(v_lo, v_hi, w_lo, w_hi, nv, nw):
    vs = _axis_nb(v_lo, v_hi, nv)
    ws = _axis_nb(w_lo, w_hi, nw)
    S = np.empty((nv * nw, 2))
    for i in range(nv):
        for j in range(nw):
            S[i * nw + j, 0] = vs[i]
            S[i * nw + j, 1] = ws[j]
    return S


@nb.njit(cache=True)
def _sweep_points(pts, lim, r_chk, half, res):
    """From (M, 2) base-frame points: the finite ones (pts_f), those within ``lim`` of the origin (px, py)
    with their squared contact thresholds (r_chk², or for a point already inside the check circle just
    under its own distance, so that it only blocks arcs that get closer), the distance grid of the kept
    points (:func:`_point_distance_grid` with ``half``, ``res``) and the distance to the nearest point."""
    M = pts.shape[0]
    fin = np.empty((M, 2))
    px = np.empty(M)
    py = np.empty(M)
    thr2 = np.empty(M)
    nf = 0
    m = 0
    near = math.inf
    for j in range(M):
        x = pts[j, 0]
        y = pts[j, 1]
        if not (math.isfinite(x) and math.isfinite(y)):
            continue
        fin[nf, 0] = x
        fin[nf, 1] = y
        nf += 1
        d0 = math.hypot(x, y)
        near = min(near, d0)
        if d0 <= lim:
            px[m] = x
            py[m] = y
            th = max(d0 - 1e-3, 0.0) if d0 < r_chk else r_chk
            thr2[m] = th * th
            m += 1
    n = max(2, int(math.ceil(2.0 * half / res)))
    h = 0.5 * n * res
    ci = np.empty(m, np.int64)
    cj = np.empty(m, np.int64)
    for j in range(m):
        ci[j] = int(math.floor((px[j] + h) / res))
        cj[j] = int(math.floor((py[j] + h) / res))
    E = _edt_cells(ci, cj, n, res)
    return fin[:nf], px[:m], py[:m], thr2[:m], E, near


@nb.njit(cache=True)
def _grid_points(pts, th, dx, dy, half):
    """Base-frame points mapped into the NF grid frame (R(th)·p + d), kept when inside the square of
    half-side ``half``; as two coordinate arrays."""
    c = math.cos(th)
    s = math.sin(th)
    M = pts.shape[0]
    qx = np.empty(M)
    qy = np.empty(M)
    m = 0
    for j in range(M):
        x = c * pts[j, 0] - s * pts[j, 1] + dx
        y = s * pts[j, 0] + c * pts[j, 1] + dy
        if abs(x) < half and abs(y) < half:
            qx[m] = x
            qy[m] = y
            m += 1
    return qx[:m], qy[:m]


def _point_distance_grid(pts: np.ndarray, half: float, res: float) -> np.ndarray:
    """(n, n) distance from each cell centre (grid centred on the origin, side 2·half) to the nearest cell
    centre holding a point; inf everywhere when there is no point in the grid (an exact Euclidean distance
    transform, :func:`_edt_cells`)."""
    n = max(2, math.ceil(2.0 * half / res))
    h = 0.5 * n * res
    ij = np.floor((pts + h) / res).astype(np.int64)
    return _edt_cells(np.ascontiguousarray(ij[:, 0]), np.ascontiguousarray(ij[:, 1]), n, res)


@nb.njit(cache=True)
def _edt_cells(ci, cj, n, res):
    """Exact Euclidean distance transform (Felzenszwalb & Huttenlocher's lower envelope of parabolas, one
    axis after the other) of an n x n grid whose cells (ci[k], cj[k]) are occupied (indices outside the
    grid are ignored): ``res`` times the distance from each cell centre to the nearest occupied centre,
    inf everywhere when no cell is occupied. Same values as ``scipy.ndimage.distance_transform_edt``."""
    big = 1e18
    g = np.full((n, n), big)
    any_pt = False
    for k in range(ci.shape[0]):
        if 0 <= ci[k] < n and 0 <= cj[k] < n:
            g[ci[k], cj[k]] = 0.0
            any_pt = True
    out = np.full((n, n), np.inf)
    if not any_pt:
        return out
    # pass 1, along j: squared distance to the nearest occupied cell in the same row
    for i in range(n):
        last = -1
        for j in range(n):
            if g[i, j] == 0.0:
                last = j
            elif last >= 0:
                g[i, j] = float((j - last) * (j - last))
        last = -1
        for j in range(n - 1, -1, -1):
            if g[i, j] == 0.0:
                last = j
            elif last >= 0:
                d = float((last - j) * (last - j))
                if d < g[i, j]:
                    g[i, j] = d
    # pass 2, along i: lower envelope of the parabolas (i - q)² + g[q, j]
    v = np.empty(n, np.int64)
    z = np.empty(n + 1)
    for j in range(n):
        k = 0
        v[0] = 0
        z[0] = -np.inf
        z[1] = np.inf
        for q in range(1, n):
            while True:
                p = v[k]
                s = ((g[q, j] + q * q) - (g[p, j] + p * p)) / (2.0 * (q - p))
                if s <= z[k] and k > 0:
                    k -= 1
                    continue
                break
            if s <= z[k]:  # k == 0: the new parabola is lower everywhere
                v[0] = q
                z[1] = np.inf
            else:
                k += 1
                v[k] = q
                z[k] = s
                z[k + 1] = np.inf
        k = 0
        for q in range(n):
            while z[k + 1] < q:
                k += 1
            p = v[k]
            d = (q - p) * (q - p) + g[p, j]
            out[q, j] = math.sqrt(d) * res if d < 0.5 * big else np.inf
    return out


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
    near2 = np.full((n, n), np.inf)  # squared distance to the nearest point (only read within ``soft``)
    reach = max(infl, soft if weight > 0.0 else 0.0)
    rc = int(math.ceil(reach / res)) + 1
    infl2 = infl * infl
    reach2 = reach * reach
    for p in range(px.shape[0]):
        ci = int(math.floor((px[p] + half) / res))
        cj = int(math.floor((py[p] + half) / res))
        for i in range(max(ci - rc, 0), min(ci + rc + 1, n)):
            cx = (i + 0.5) * res - half - px[p]
            r2 = reach2 - cx * cx
            if r2 < 0.0:
                continue
            # only the cells of this row within ``reach`` of the point (a disk, not the whole square)
            ry = math.sqrt(r2)
            j0 = max(int(math.floor((py[p] - ry + half) / res - 0.5)), cj - rc, 0)
            j1 = min(int(math.ceil((py[p] + ry + half) / res - 0.5)), cj + rc, n - 1)
            for j in range(j0, j1 + 1):
                cy = (j + 0.5) * res - half - py[p]
                d2 = cx * cx + cy * cy
                blocked[i, j] |= d2 <= infl2
                near2[i, j] = min(near2[i, j], d2)
    mult = np.ones((n, n))
    wmax = 1.0
    if weight > 0.0:
        for i in range(n):
            for j in range(n):
                if near2[i, j] <= reach2 and not blocked[i, j]:
                    mult[i, j] = 1.0 + weight * math.exp(-scale * max(math.sqrt(near2[i, j]) - infl, 0.0))
                    wmax = max(wmax, mult[i, j])
    # seeds: the target cell, or every free border cell when the target lies outside the grid
    F = np.full((n, n), np.inf)
    ti = int(math.floor((tx + half) / res))
    tj = int(math.floor((ty + half) / res))
    seed_k = np.empty(4 * n, np.int64)
    seed_d = np.empty(4 * n)
    ns = 0
    if 0 <= ti < n and 0 <= tj < n:
        F[ti, tj] = math.hypot((ti + 0.5) * res - half - tx, (tj + 0.5) * res - half - ty)
        seed_k[0] = ti * n + tj
        seed_d[0] = F[ti, tj]
        ns = 1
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
                seed_k[ns] = i * n + j
                seed_d[ns] = F[i, j]
                ns += 1
    if ns == 0:
        return F, blocked
    order = np.argsort(seed_d[:ns])
    # Dijkstra with a bucket queue (Dial): every step costs >= res (mult >= 1), so the labels in the bucket
    # [b·res, (b+1)·res) cannot improve one another and are final when it is emptied, in any order; the
    # buckets are a ring longer than the dearest step, and seeds enter when the sweep reaches their bucket
    diag = res * math.sqrt(2.0)
    C = int(math.ceil(diag * wmax / res)) + 3
    head = np.full(C, -1, np.int64)
    cap = ns + 16 * n * n
    e_node = np.empty(cap, np.int64)
    e_val = np.empty(cap)
    e_next = np.empty(cap, np.int64)
    used = 0
    pending = 0
    si = 0
    cur = int(seed_d[order[0]] / res)
    while pending > 0 or si < ns:
        if pending == 0:
            cur = max(cur, int(seed_d[order[si]] / res))
        while si < ns and int(seed_d[order[si]] / res) <= cur:
            k = seed_k[order[si]]
            if used < cap:
                slot = cur % C
                e_node[used] = k
                e_val[used] = seed_d[order[si]]
                e_next[used] = head[slot]
                head[slot] = used
                used += 1
                pending += 1
            si += 1
        slot = cur % C
        while head[slot] >= 0:
            e = head[slot]
            head[slot] = e_next[e]
            pending -= 1
            d = e_val[e]
            k = e_node[e]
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
                    if nd < F[a, b] and used < cap:
                        F[a, b] = nd
                        s2 = max(int(nd / res), cur) % C
                        e_node[used] = a * n + b
                        e_val[used] = nd
                        e_next[used] = head[s2]
                        head[s2] = used
                        used += 1
                        pending += 1
        cur += 1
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


@nb.njit(cache=True)
def _polyline_distance_one(x, y, poly):
    """Distance from (x, y) to the polyline (K, 2) (to its point when K == 1)."""
    K = poly.shape[0]
    if K == 1:
        return math.hypot(x - poly[0, 0], y - poly[0, 1])
    best = math.inf
    for s in range(K - 1):
        ax = poly[s, 0]
        ay = poly[s, 1]
        dx = poly[s + 1, 0] - ax
        dy = poly[s + 1, 1] - ay
        L2 = max(dx * dx + dy * dy, 1e-18)
        rx = x - ax
        ry = y - ay
        u = min(max((rx * dx + ry * dy) / L2, 0.0), 1.0)
        best = min(best, math.hypot(rx - u * dx, ry - u * dy))
    return best


@nb.njit(cache=True, inline="always")
def _sinc(x):
    """numpy's sinc, value for value (sin(πx) / (πx), 1e-20 standing in for 0)."""
    y = math.pi * (x if x != 0.0 else 1.0e-20)
    return math.sin(y) / y


@nb.njit(cache=True)
def _score_arcs(v, w, t, hit, dmin, admissible, gx, gy, F, fth, fdx, fdy, res, poly, has_path, P, normalize):
    """The scoring of :meth:`DWA.evaluate` (eqs. 11-14 plus progress, path and occ terms) for every arc.
    ``P`` holds (r_c, max_clearance, max_vel_x, sim_time, path_distance_max, inflation_radius,
    cost_scaling_factor, and the seven biases in eq. 11 order). ``F`` is the NF grid (0 x 0 for none) in the
    frame (fth, fdx, fdy). Returns (score, heading, dist, vel, progress, path, occ, clearance, ex, ey, eth,
    nf_used); inadmissible arcs score -inf."""
    r_c = P[0]
    max_clear = P[1]
    max_vx = P[2]
    sim_time = P[3]
    pd_max = P[4]
    infl = P[5]
    csf = P[6]
    N = v.shape[0]
    T = t.shape[0] - 1
    ex = np.empty(N)
    ey = np.empty(N)
    eth = np.empty(N)
    to_g = np.empty(N)
    bearing = np.empty(N)
    d_end = np.empty(N)
    for i in range(N):
        te = t[max(hit[i] - 1, 0)] if hit[i] <= T else t[T]
        a = w[i] * te
        ex[i] = v[i] * te * _sinc(a / math.pi)
        s2 = _sinc(a / (2.0 * math.pi))
        ey[i] = v[i] * te * (0.5 * a) * s2 * s2
        eth[i] = a
        to_g[i] = math.hypot(gx - ex[i], gy - ey[i])
        bearing[i] = math.atan2(gy - ey[i], gx - ex[i])
        d_end[i] = to_g[i]
    d_start = math.hypot(gx, gy)
    nf_used = False
    if F.shape[0] > 0:
        c = math.cos(fth)
        s = math.sin(fth)
        qx = np.empty(N)
        qy = np.empty(N)
        for i in range(N):
            qx[i] = c * ex[i] - s * ey[i] + fdx
            qy[i] = s * ex[i] + c * ey[i] + fdy
        f_end, ggx, ggy = navigation_terms(F, qx, qy, res)
        f0 = _interp_one(F, fdx, fdy, res, math.inf)
        fmin = math.inf
        for i in range(N):
            if math.isfinite(f_end[i]):
                nf_used = True
                fmin = min(fmin, f_end[i])
        if nf_used:
            if not math.isfinite(f0):
                f0 = fmin
            d_start = f0
            for i in range(N):
                d_end[i] = f_end[i] if math.isfinite(f_end[i]) else f0 + max_vx * sim_time
                if math.hypot(ggx[i], ggy[i]) > 1e-9:  # the NF's descent direction, grid -> base frame
                    bearing[i] = math.atan2(-ggy[i], -ggx[i]) - fth
    v_top = -math.inf
    for i in range(N):
        v_top = max(v_top, v[i])
    if not v_top > 1e-9:
        v_top = max_vx
    heading = np.empty(N)
    dist = np.empty(N)
    vel = np.empty(N)
    progress = np.empty(N)
    path = np.zeros(N)
    occ = np.empty(N)
    clear = np.empty(N)
    for i in range(N):
        e = bearing[i] - eth[i]
        e = (e + math.pi) % (2.0 * math.pi) - math.pi
        heading[i] = 1.0 - abs(e) / math.pi if to_g[i] > 1e-6 else 1.0  # eq. 12
        clear[i] = max(dmin[i] - r_c, 0.0)
        dist[i] = min(clear[i] / max_clear, 1.0)  # eq. 13
        vel[i] = v[i] / v_top  # eq. 14
        prog = min(max((d_start - d_end[i]) / (max_vx * sim_time), -1.0), 1.0)
        progress[i] = 0.5 * (1.0 + prog)
        if has_path:
            path[i] = 1.0 - min(_polyline_distance_one(ex[i], ey[i], poly) / pd_max, 1.0)
        occ[i] = math.exp(-csf * clear[i]) if dmin[i] < infl else 0.0
    n_adm = 0
    for i in range(N):
        n_adm += admissible[i]
    if normalize and n_adm > 0:
        for arr in (heading, dist, vel, progress, path):
            m = 0.0
            for i in range(N):
                if admissible[i]:
                    m += abs(arr[i])
            m /= n_adm
            if m > 1e-12:
                for i in range(N):
                    arr[i] /= m
    score = np.empty(N)
    for i in range(N):
        if admissible[i]:
            score[i] = (
                P[7] * heading[i]
                + P[8] * dist[i]
                + P[9] * vel[i]
                + P[10] * progress[i]
                + P[11] * path[i]
                - P[12] * occ[i]
            )
        else:
            score[i] = -math.inf
    return score, heading, dist, vel, progress, path, occ, clear, ex, ey, eth, nf_used


# ---------------------------------------------------------------------------------------------------------
# the controller
# ---------------------------------------------------------------------------------------------------------
@register_controller("dwa")
class DWA:
    """``DWA(config=None, robot="p3dx", **params)``; ``act(obs, goal) -> Command``. ``params`` are
    :class:`DWAConfig` fields (or their aliases) and override ``config``. After each call ``last_info``
    describes the decision (``mode``, ``reason``, ``n_admissible``, ``time_ms``, ...)."""

    def __init__(self, config: DWAConfig | dict | str | Path | None = None, robot=None, **params) -> None:
        base = resolve_config(DWAConfig, config, params, "DWA")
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
        return _window_samples(v_lo, v_hi, w_lo, w_hi, c.vx_samples, c.vth_samples)

    def horizon(self, samples: np.ndarray) -> np.ndarray:
        """Rollout times (T+1,): ``sim_time`` cut so that no arc moves more than ``sim_granularity`` between
        two checked poses."""
        c = self.config
        vmax = float(np.abs(samples[:, 0]).max()) if samples.size else 0.0
        n = max(1, math.ceil(vmax * c.sim_time / c.sim_granularity - 1e-9))
        return _linspace(0.0, c.sim_time, n + 1)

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
        qx, qy = _grid_points(np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2), *frame, half)
        tg = _to_grid(frame, np.array([target], dtype=np.float64))[0]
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
        pts_all = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 2))
        # finite points within reach of an arc; a point already inside the footprint only blocks arcs that
        # get closer to it (its threshold is its own distance); E: the distance grid of those points
        pts_all, px, py, thr2, E, d_near = _sweep_points(
            pts_all, reach + cap + 1e-9, r_chk, reach + cap + c.local_costmap_resolution, c.local_costmap_resolution
        )
        dmin, hit = sweep_clearance(v, w, t, px, py, thr2, cap, exact, E, c.local_costmap_resolution)
        collides = hit <= T
        t_hit = np.where(collides, t[np.minimum(hit, T)], np.inf)
        # eq. 9 with one control period of latency: brake along the arc before the first contact
        t_brake = c.period + np.maximum(np.abs(v) / (2 * c.acc_lim_x), np.abs(w) / (2 * c.acc_lim_theta))
        moving = (v != 0.0) | (w != 0.0)
        admissible = ~moving | (t_brake <= t_hit)
        if c.reject_collisions:
            admissible &= ~collides
        gx, gy = float(target[0]), float(target[1])
        F = self.navigation_field(pts_all, (gx, gy), frame)
        if path is not None and len(path) > 0:
            poly = np.ascontiguousarray(np.asarray(path, dtype=np.float64).reshape(-1, 2))
            has_path = True
        else:
            poly = np.zeros((1, 2))
            has_path = False
        # every term of eq. 11 for every arc, in one kernel (no per-step numpy temporaries)
        out = _score_arcs(
            v,
            w,
            t,
            hit,
            dmin,
            admissible,
            gx,
            gy,
            F if F is not None else np.zeros((0, 0)),
            float(frame[0]),
            float(frame[1]),
            float(frame[2]),
            c.local_costmap_resolution,
            poly,
            has_path,
            np.array(
                [
                    r_c,
                    c.max_clearance,
                    c.max_vel_x,
                    c.sim_time,
                    c.path_distance_max,
                    c.inflation_radius,
                    c.cost_scaling_factor,
                    c.heading_bias,
                    c.clearance_bias,
                    c.velocity_bias,
                    c.goal_distance_bias,
                    c.path_distance_bias,
                    c.occdist_scale,
                ]
            ),
            c.normalize,
        )
        score, heading, dist, vel, progress, path_term, occ, clear, ex, ey, eth, nf_flag = out
        nf_used = bool(nf_flag)
        terms = {"heading": heading, "dist": dist, "vel": vel, "progress": progress, "path": path_term}
        return {
            "samples": S,
            "score": score,
            "admissible": admissible,
            "collides": collides,
            "t_hit": t_hit,
            "clearance": clear,
            "occ": occ,
            "end": np.column_stack([ex, ey, eth]),
            "n_points": int(px.shape[0]),
            "min_obstacle_dist": d_near,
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

    def arc_is_free(self, points: np.ndarray, v: float, w: float, horizon: float | None = None) -> bool:
        """Whether holding (v, ω) for ``horizon`` (default ``sim_time``) keeps the padded footprint off every
        point (base frame), checked as in :meth:`evaluate` (a point already inside only blocks getting closer)."""
        c = self.config
        T_h = c.sim_time if horizon is None else max(float(horizon), 1e-3)
        n = max(1, math.ceil(abs(v) * T_h / c.sim_granularity - 1e-9))
        t = _linspace(0.0, T_h, n + 1)
        r_c = c.footprint_radius + c.footprint_padding
        step = abs(v) * T_h / n
        r_chk = math.sqrt(r_c * r_c + 0.25 * step * step)
        pts = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 2))
        _, px, py, thr2, _, _ = _sweep_points(pts, abs(v) * T_h + r_chk + 1e-9, r_chk, 0.5, 1.0)
        E = np.zeros((1, 1))  # bounds nothing: every pose is checked exactly
        _, hit = sweep_clearance(np.array([v]), np.array([w]), t, px, py, thr2, r_chk, r_chk + 1e-6, E, 1.0)
        return bool(hit[0] > n)

    def _final_approach(self, obs: Observation, goal: Goal, pose, twist, d_goal: float, t0: float) -> Command | None:
        """Within ``final_approach_distance``: turn in place towards the goal point while the bearing error
        exceeds ``final_approach_yaw_tolerance``, else drive straight at it with v <= sqrt(2·acc_lim_x·d)
        (so it can stop on the goal) and a proportional turn. None when that arc is not free (the DWA then
        decides as usual)."""
        c = self.config
        x, y, th = pose
        v_c, w_c = twist
        err = float(_wrap(math.atan2(goal.y - y, goal.x - x) - th))
        v_lo, v_hi, w_lo, w_hi = self.window(twist)
        if abs(err) > c.final_approach_yaw_tolerance:
            phase = "turn"
            v = min(max(0.0, v_lo), v_hi)  # brake as hard as the window allows
            w = self._rotate_towards(err, w_c, c.rotate_to_goal_gain, c.max_vel_theta)
        else:
            phase = "drive"
            v_ref = min(c.max_vel_x, c.final_approach_gain * d_goal, math.sqrt(2.0 * c.acc_lim_x * d_goal))
            v = min(max(v_ref, v_lo), v_hi)
            w = min(max(c.rotate_to_goal_gain * err, w_lo), w_hi)
        pts = scan_points_base(obs.scan, obs.lidar_mount)
        horizon = min(c.sim_time, d_goal / v) if v > 1e-6 else c.sim_time
        if not self.arc_is_free(pts, v, w, horizon):
            return None
        self._escape = None
        self._last_cmd = (v, w)
        self.last_info = {
            "mode": "final_approach",
            "phase": phase,
            "bearing_error": err,
            "distance": d_goal,
            "time_ms": 1e3 * (time.perf_counter() - t0),
        }
        return Command(v, w)

    def act(self, obs: Observation, goal: Goal) -> Command:
        t0 = time.perf_counter()
        c = self.config
        pose, twist, problem = checked_inputs(obs, c.max_scan_age, self._last_cmd)
        if problem is not None:
            return self._stop(problem)
        v_c, w_c = twist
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
                stopped = abs(v_c) <= c.trans_stopped_velocity and abs(w_c) <= c.rot_stopped_velocity
                if c.stopped_goal_check and not stopped:
                    self.last_info = {
                        "mode": "stopping",
                        "goal_reached": False,
                        "reason": f"within tolerance but still moving (v={v_c:.3f} m/s, ω={w_c:.3f} rad/s)",
                        "distance": d_goal,
                    }
                    return Command(0.0, 0.0)
                self.last_info = {"mode": "goal_reached", "goal_reached": True, "distance": d_goal}
                return Command(0.0, 0.0)
            w = self._rotate_towards(err, w_c, c.rotate_to_goal_gain, c.max_vel_theta)
            self._last_cmd = (0.0, w)
            self.last_info = {"mode": "rotate_to_goal", "yaw_error": err, "distance": d_goal}
            return Command(0.0, w)

        # straight final approach onto the goal (falls through to the DWA when that arc is not free)
        if d_goal <= c.final_approach_distance:
            cmd = self._final_approach(obs, goal, pose, (v_c, w_c), d_goal, t0)
            if cmd is not None:
                return cmd

        # the target: a local goal on the global path, else the goal
        path_base = None
        target_w = np.array([goal.x, goal.y])
        if obs.path is not None and self.tracker.set_path(obs.path):
            s, _ = self.tracker.project(x, y)
            s1 = min(s + c.lookahead_distance, self.tracker.length)
            target_w = self.tracker.point_at(s1)
            path_base = _to_base(pose, self.tracker.between(s, s1))
        cth, sth = math.cos(th), math.sin(th)
        tdx, tdy = float(target_w[0]) - x, float(target_w[1]) - y
        gb = (cth * tdx + sth * tdy, -sth * tdx + cth * tdy)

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
            "min_obstacle_dist": float(ev["min_obstacle_dist"]),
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
