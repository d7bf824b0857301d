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

The helpers shared with pure pursuit and the wheel PID live in :mod:`lidarnav.planning.controller_common`
(:class:`ControllerConfig` with ROS-style aliases, :func:`scan_points_base`, :func:`scan_problem`, :class:`PathTracker`)
and the numba kernels in :mod:`lidarnav.planning.dwa_kernels`; this module re-exports the public ones.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.planning.base import Goal, Observation, register_controller
from lidarnav.planning.controller_common import (
    ControllerConfig,
    PathTracker,
    _to_base,
    _to_grid,
    _wrap,
    checked_inputs,
    resolve_config,
    resolve_robot,
    scan_points_base,
    scan_problem,
)
from lidarnav.planning.dwa_kernels import (
    _grid_points,
    _interp_one,
    _linspace,
    _score_arcs,
    _sweep_points,
    _window_samples,
    navigation_function,
    navigation_terms,
    sweep_clearance,
)
from lidarnav.robot import Command, RobotConfig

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
