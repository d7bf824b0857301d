"""Regulated pure pursuit (the idea of Nav2's ``RegulatedPurePursuitController``, Macenski et al. 2023),
following ``obs.path`` with the LiDAR scan as its only obstacle sense.

Each control step:

1. The robot's progress along the path is kept by a :class:`~lidarnav.planning.dwa.PathTracker` (closest
   point, searched forward). The **lookahead** is ``lookahead_dist``, or with
   ``use_velocity_scaled_lookahead_dist`` the measured speed times ``lookahead_time`` clamped to
   [``min_lookahead_dist``, ``max_lookahead_dist``]. The **carrot** is where a circle of that radius around
   the robot leaves the path ahead of the closest point (``use_interpolation``; else the first path vertex
   at least that far away); the path's end when it is nearer.
2. **Rotate to heading**: when the carrot lies more than ``rotate_to_heading_min_angle`` off the robot's
   heading (the path turns sharply or behind), the robot stops translating and turns in place at up to
   ``rotate_to_heading_angular_vel`` (with ``max_angular_accel``, braking so as not to overshoot).
3. Otherwise the pure pursuit **curvature** is κ = 2·y / (x² + y²) for the carrot (x, y) in the base frame,
   and the linear velocity ``desired_linear_vel`` is **regulated**: by curvature (radius 1/|κ| below
   ``regulated_linear_scaling_min_radius`` scales it by radius / min_radius), by **proximity** (the scan's
   nearest obstacle, as clearance from the footprint, below ``cost_scaling_dist`` scales it by
   ``cost_scaling_gain``·clearance / cost_scaling_dist) — both floored at
   ``regulated_linear_scaling_min_speed`` — and, within ``approach_velocity_scaling_dist`` of the path's end,
   by remaining distance / that distance (floored at ``min_approach_linear_velocity``). It is then held
   within the acceleration limits around the measured speed; ω = v·κ, both scaled down together when
   |ω| would exceed ``max_angular_vel`` so the curvature is kept.
4. **Collision detection** (``use_collision_detection``): the chosen arc is swept for up to
   ``max_allowed_time_to_collision_up_to_carrot`` (no farther than the carrot); if the padded footprint
   would touch a scan point, the command is (0, 0) and ``last_info["stopped"]`` says so.

At the goal (its ``xy_tolerance``, latched) the robot turns in place to ``goal.yaw`` when one is given,
then stops. With no path the goal itself is the carrot. A missing or stale scan (``scan_age >
max_scan_age``) or a non-finite pose gives ``Command(0, 0)`` with ``last_info["stopped"]`` naming the reason.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.planning.base import Goal, Observation, register_controller
from lidarnav.planning.controller_common import (
    ControllerConfig,
    PathTracker,
    checked_inputs,
    resolve_config,
    resolve_robot,
    scan_points_base,
)
from lidarnav.planning.dwa_kernels import sweep_clearance
from lidarnav.robot import Command, RobotConfig

__all__ = ["RegulatedPurePursuit", "RegulatedPurePursuitConfig", "carrot_on_path"]


@dataclass(frozen=True)
class RegulatedPurePursuitConfig(ControllerConfig):
    """Parameters, named as in Nav2's regulated pure pursuit. Limits left at None come from the robot."""

    desired_linear_vel: float = 0.5  # m/s
    lookahead_dist: float = 0.6  # m (used when the lookahead is not velocity-scaled)
    min_lookahead_dist: float = 0.3  # m
    max_lookahead_dist: float = 0.9  # m
    lookahead_time: float = 1.0  # s (Nav2: 1.5; 1.0 keeps a 90° corner within 0.1 m at 0.5 m/s)
    use_velocity_scaled_lookahead_dist: bool = True
    use_interpolation: bool = True
    use_regulated_linear_velocity_scaling: bool = True
    regulated_linear_scaling_min_radius: float = 0.9  # m
    regulated_linear_scaling_min_speed: float = 0.25  # m/s
    use_cost_regulated_linear_velocity_scaling: bool = True  # here: proximity to the scan's nearest point
    cost_scaling_dist: float = 0.6  # m of clearance below which the speed is scaled
    cost_scaling_gain: float = 1.0
    approach_velocity_scaling_dist: float = 0.6  # m from the path's end
    min_approach_linear_velocity: float = 0.05  # m/s
    use_rotate_to_heading: bool = True
    rotate_to_heading_min_angle: float = 0.785  # rad
    rotate_to_heading_angular_vel: float = 1.8  # rad/s
    max_angular_vel: float | None = None  # rad/s
    max_linear_accel: float | None = None  # m/s²
    max_linear_decel: float | None = None  # m/s²
    max_angular_accel: float | None = None  # rad/s²
    use_collision_detection: bool = True
    max_allowed_time_to_collision_up_to_carrot: float = 1.0  # s
    footprint_radius: float | None = None  # m
    footprint_padding: float = 0.05  # m, for the collision check
    controller_frequency: float = 10.0  # Hz
    max_scan_age: float = 0.5  # s
    latch_xy_goal_tolerance: bool = True

    ALIASES: ClassVar[dict[str, str]] = {"desired_speed": "desired_linear_vel", "lookahead_distance": "lookahead_dist"}

    def __post_init__(self) -> None:
        self._check(
            positive=(
                "desired_linear_vel",
                "lookahead_dist",
                "min_lookahead_dist",
                "max_lookahead_dist",
                "lookahead_time",
                "regulated_linear_scaling_min_radius",
                "cost_scaling_dist",
                "rotate_to_heading_min_angle",
                "rotate_to_heading_angular_vel",
                "max_angular_vel",
                "max_linear_accel",
                "max_linear_decel",
                "max_angular_accel",
                "max_allowed_time_to_collision_up_to_carrot",
                "footprint_radius",
                "controller_frequency",
                "max_scan_age",
            ),
            nonnegative=(
                "regulated_linear_scaling_min_speed",
                "cost_scaling_gain",
                "approach_velocity_scaling_dist",
                "min_approach_linear_velocity",
                "footprint_padding",
            ),
        )
        if self.min_lookahead_dist > self.max_lookahead_dist:
            raise ConfigError(
                f"RegulatedPurePursuitConfig.min_lookahead_dist ({self.min_lookahead_dist}) > "
                f"max_lookahead_dist ({self.max_lookahead_dist})"
            )

    def for_robot(self, robot: RobotConfig | str | None) -> RegulatedPurePursuitConfig:
        r = resolve_robot(robot)
        fill = {
            "max_angular_vel": r.max_omega,
            "max_linear_accel": r.max_acc,
            "max_linear_decel": r.max_acc,
            "max_angular_accel": r.max_alpha,
            "footprint_radius": r.radius if r.footprint == "circle" else r.bounding_radius,
        }
        return dataclasses.replace(self, **{k: v for k, v in fill.items() if getattr(self, k) is None})


def carrot_on_path(path: np.ndarray, start_seg: int, x: float, y: float, L: float, interpolate: bool = True):
    """The first point, from segment ``start_seg`` on, where a circle of radius L around (x, y) leaves the
    polyline ``path`` (K, 2) — or the first vertex at least L away without interpolation; the last
    vertex when the whole rest of the path lies inside the circle. Returns (point (2,), segment index)."""
    K = path.shape[0]
    if K == 1:
        return path[0].copy(), 0
    for i in range(max(start_seg, 0), K - 1):
        a, b = path[i], path[i + 1]
        if math.hypot(b[0] - x, b[1] - y) < L:
            continue
        if not interpolate:
            return b.copy(), i
        # far root of |a + t(b - a) - p| = L, t in [0, 1]; a lies inside (or the robot is off the path)
        d = b - a
        f = a - np.array([x, y])
        A = float(d @ d)
        B = 2.0 * float(f @ d)
        C = float(f @ f) - L * L
        disc = max(B * B - 4 * A * C, 0.0)
        t = (-B + math.sqrt(disc)) / (2 * A) if A > 0 else 1.0
        return a + min(max(t, 0.0), 1.0) * d, i
    return path[-1].copy(), K - 2


@register_controller("pure-pursuit")
class RegulatedPurePursuit:
    """``RegulatedPurePursuit(config=None, robot="p3dx", **params)``; ``act(obs, goal) -> Command``.
    ``last_info`` records the mode (``track``, ``rotate_to_heading``, ``rotate_to_goal``, ``goal_reached``,
    ``stopped``), the carrot, lookahead, curvature and the regulated speeds."""

    def __init__(self, config=None, robot=None, **params) -> None:
        base = resolve_config(RegulatedPurePursuitConfig, config, params, "pure pursuit")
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

    def _stop(self, reason: str, **info) -> Command:
        self.last_info = {"mode": "stopped", "stopped": reason, "reason": reason, **info}
        self._last_cmd = (0.0, 0.0)
        return Command(0.0, 0.0)

    def _turn(self, err: float, w_c: float, w_max: float) -> float:
        """Turn-in-place rate towards yaw error ``err``: at most ``w_max``, braking before the target
        (ω <= sqrt(2·α·|err|)), within one period of angular acceleration of the measured ω."""
        c = self.config
        dt = 1.0 / c.controller_frequency
        mag = min(w_max, math.sqrt(2.0 * c.max_angular_accel * abs(err)), abs(err) / dt)
        w = math.copysign(mag, err)
        dw = c.max_angular_accel * dt
        return min(max(w, w_c - dw), w_c + dw)

    def act(self, obs: Observation, goal: Goal) -> Command:
        c = self.config
        pose, twist, problem = checked_inputs(obs, c.max_scan_age, self._last_cmd)
        if problem is not None:
            return self._stop(problem)
        v_c, w_c = twist
        x, y, th = pose
        key = (goal.x, goal.y, goal.yaw)
        if key != self._goal_key:
            self._goal_key = key
            self._xy_reached = False
        d_goal = math.hypot(goal.x - x, goal.y - y)
        if d_goal <= goal.xy_tolerance or (self._xy_reached and c.latch_xy_goal_tolerance):
            self._xy_reached = True
            err = 0.0 if goal.yaw is None else math.remainder(goal.yaw - th, 2 * math.pi)
            if goal.yaw is None or abs(err) <= goal.yaw_tolerance:
                self._last_cmd = (0.0, 0.0)
                self.last_info = {"mode": "goal_reached", "goal_reached": True, "distance": d_goal}
                return Command(0.0, 0.0)
            w = self._turn(err, w_c, c.rotate_to_heading_angular_vel)
            self._last_cmd = (0.0, w)
            self.last_info = {"mode": "rotate_to_goal", "yaw_error": err, "distance": d_goal}
            return Command(0.0, w)

        # lookahead and carrot
        if c.use_velocity_scaled_lookahead_dist:
            L = min(max(abs(v_c) * c.lookahead_time, c.min_lookahead_dist), c.max_lookahead_dist)
        else:
            L = c.lookahead_dist
        if obs.path is not None and self.tracker.set_path(obs.path):
            s, cross_track = self.tracker.project(x, y)
            carrot, _ = carrot_on_path(self.tracker.path, self.tracker.segment, x, y, L, c.use_interpolation)
            remaining = self.tracker.length - s
        else:
            carrot, cross_track = np.array([goal.x, goal.y]), math.nan
            remaining = d_goal
        cs, sn = math.cos(th), math.sin(th)
        dx, dy = carrot[0] - x, carrot[1] - y
        cx, cy = float(cs * dx + sn * dy), float(-sn * dx + cs * dy)
        angle = math.atan2(cy, cx)
        pts = scan_points_base(obs.scan, obs.lidar_mount)
        r_fp = c.footprint_radius
        nearest = float(np.hypot(pts[:, 0], pts[:, 1]).min()) if pts.shape[0] else math.inf
        clearance = nearest - r_fp
        info = {
            "carrot": (float(carrot[0]), float(carrot[1])),
            "lookahead": L,
            "cross_track": cross_track,
            "remaining": remaining,
            "clearance": clearance,
        }

        if c.use_rotate_to_heading and abs(angle) > c.rotate_to_heading_min_angle:
            w = self._turn(angle, w_c, c.rotate_to_heading_angular_vel)
            self._last_cmd = (0.0, w)
            self.last_info = {"mode": "rotate_to_heading", "angle_to_carrot": angle, **info}
            return Command(0.0, w)

        d2 = cx * cx + cy * cy
        kappa = 2.0 * cy / d2 if d2 > 1e-12 else 0.0
        v = c.desired_linear_vel
        if c.use_regulated_linear_velocity_scaling or c.use_cost_regulated_linear_velocity_scaling:
            v_reg = v
            if c.use_regulated_linear_velocity_scaling and abs(kappa) > 1e-9:
                radius = 1.0 / abs(kappa)
                if radius < c.regulated_linear_scaling_min_radius:
                    v_reg = min(v_reg, v * radius / c.regulated_linear_scaling_min_radius)
            if c.use_cost_regulated_linear_velocity_scaling and clearance < c.cost_scaling_dist:
                v_reg = min(v_reg, v * c.cost_scaling_gain * max(clearance, 0.0) / c.cost_scaling_dist)
            v = min(v, max(v_reg, c.regulated_linear_scaling_min_speed))
        if remaining < c.approach_velocity_scaling_dist and c.approach_velocity_scaling_dist > 0:
            v = min(v, max(v * remaining / c.approach_velocity_scaling_dist, c.min_approach_linear_velocity))
        dt = 1.0 / c.controller_frequency
        v = min(max(v, v_c - c.max_linear_decel * dt), v_c + c.max_linear_accel * dt)
        v = max(v, 0.0)
        w = v * kappa
        if abs(w) > c.max_angular_vel:  # keep the curvature: slow both down
            k = c.max_angular_vel / abs(w)
            v, w = v * k, w * k
        info.update({"curvature": kappa, "v_regulated": v})

        if c.use_collision_detection and v > 0.0 and pts.shape[0]:
            horizon = min(c.max_allowed_time_to_collision_up_to_carrot, math.sqrt(d2) / max(v, 1e-6))
            n = max(1, math.ceil(v * horizon / 0.05))
            t = np.linspace(0.0, horizon, n + 1)
            r_c = r_fp + c.footprint_padding
            step = v * horizon / n
            r_chk = math.sqrt(r_c * r_c + 0.25 * step * step)
            order = np.argsort(pts[:, 0], kind="stable")
            px, py = np.ascontiguousarray(pts[order, 0]), np.ascontiguousarray(pts[order, 1])
            d0 = np.hypot(px, py)
            thr = np.where(d0 < r_chk, np.maximum(d0 - 1e-3, 0.0), r_chk)
            E = np.zeros((1, 1))  # a distance grid that bounds nothing: every pose is checked exactly
            _, hit = sweep_clearance(np.array([v]), np.array([w]), t, px, py, thr * thr, r_chk, r_chk + 1e-6, E, 1.0)
            if hit[0] <= n:
                return self._stop(
                    f"collision ahead: the arc (v={v:.2f}, ω={w:.2f}) touches an obstacle in {t[hit[0]]:.2f} s",
                    **info,
                )
        v, w = float(v), float(w)
        self._last_cmd = (v, w)
        self.last_info = {"mode": "track", **info}
        return Command(v, w)
