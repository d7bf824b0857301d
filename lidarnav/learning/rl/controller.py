"""The ``td3`` controller: a trained TD3 actor (paper 003) behind the one ``Controller`` protocol, so it drives
wherever a controller does (``navigate``, BARN, ``eval``, the exploration of :mod:`.explore`).

``make_controller("td3", model="td3-nav")`` (after ``import lidarnav.learning.rl.controller``; ``make_controller``
imports it for the name ``td3``) or ``TD3Controller(model=PATH)``; ``model`` is a weights file of
:mod:`lidarnav.learning.rl.weights` (``best.pt`` of a run, a run directory) or a shipped name (``td3-nav``).

Each step:

- **scan → bins**: the beams of ``observation.scan`` (a 2D LaserScan in the LiDAR frame), turned by the mount yaw
  into the base frame, are put on the training scanner's beam grid (``n_beams`` beams over the front ``fov``) and
  reduced to its ``n_bins`` minimum ranges / ``max_range`` (as ``lidarnav.sim.task.scan_bins``): no return
  (inf, or beyond ``max_range``) reads as ``max_range``, as in training; NaN and negative beams carry nothing and
  are left out; a bin with no valid beam at all (a scanner narrower than the training one, a blinded sector)
  stops the robot.
- **waypoint**: the goal, or with ``observation.path`` (the navigator's global plan) the point of the path
  ``lookahead`` metres ahead of the path point nearest the robot; one farther than ``max_waypoint_distance`` (5 m)
  is pulled in to that distance along the same bearing (the actor was trained on goals 1–8 m away); polar
  (distance / ``goal_norm`` clipped to 1, bearing / π) from the *pose estimate*.
- one batch-1 forward pass (TorchScript by default), eq. 3 scaling, clamped to the robot's limits.

Safe reactions (``Command(0, 0)`` and ``last_info["stopped"]`` saying why): non-finite pose, missing / stale
scan (older than ``max_input_age``), a bin without a valid beam, non-finite network output, within
``goal.xy_tolerance`` of the goal (``stop_at_goal``). :meth:`TD3Controller.act_vector` takes a ready observation
vector (``obs_dim`` values): a wrong length is an :class:`~lidarnav.errors.InvalidCommandError`, NaN / inf values
stop. A weights file of another observation layout (bins, field of view, range, goal scaling) than the
controller's task is refused with a :class:`~lidarnav.errors.CheckpointError` naming the field.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lidarnav.errors import ConfigError, InvalidCommandError
from lidarnav.planning.base import Goal, Observation, register_controller
from lidarnav.robot import Command, RobotConfig
from lidarnav.robot import preset as robot_preset

__all__ = ["TD3Controller", "TD3ControllerConfig", "lookahead_point", "scan_to_bins"]


@dataclass(frozen=True)
class TD3ControllerConfig:
    model: str = "td3-nav"
    robot: str | RobotConfig = "p3dx"
    threads: int | None = 1
    jit: bool = True
    max_input_age: float = 0.5  # s
    stop_at_goal: bool = True
    lookahead: float = 1.5  # m along observation.path (when it has one)
    use_path: bool = True  # False: always drive to the goal itself (mapless)
    # a waypoint farther than this is replaced by the point this far towards it: the actor was trained on goals
    # 1-8 m away (NavTaskConfig.min/max_goal_dist), a far goal or a 10 m IDLE waypoint lies outside that (None: off)
    max_waypoint_distance: float | None = 5.0

    def __post_init__(self) -> None:
        if self.threads is not None and self.threads < 1:
            raise ConfigError(f"TD3ControllerConfig.threads must be >= 1 or None, got {self.threads}")
        if not (self.max_input_age > 0 and self.lookahead > 0):
            raise ConfigError("TD3ControllerConfig: max_input_age and lookahead must be > 0")
        if self.max_waypoint_distance is not None and not self.max_waypoint_distance > 0:
            raise ConfigError("TD3ControllerConfig: max_waypoint_distance must be > 0 or None")


def scan_to_bins(ranges, angles, meta: dict, mount_yaw: float = 0.0) -> tuple[np.ndarray | None, str | None]:
    """The ``n_bins`` normalised minimum ranges of a scan on the training grid of ``meta``; (None, reason) when
    a bin has no valid beam."""
    r = np.asarray(ranges, np.float64).ravel()
    a = np.asarray(angles, np.float64).ravel()
    if r.shape != a.shape:
        return None, f"scan has {r.size} ranges but {a.size} angles"
    nb, n_beams, fov, rmax = int(meta["n_bins"]), int(meta["n_beams"]), float(meta["fov"]), float(meta["max_range"])
    a = (a + mount_yaw + math.pi) % (2 * math.pi) - math.pi
    u = np.rint((a + fov / 2) / fov * (n_beams - 1)) if n_beams > 1 else np.zeros_like(a)
    ok = (u >= 0) & (u <= n_beams - 1) & ~np.isnan(r) & ~(r < 0)
    edges = np.linspace(0, n_beams, nb + 1).astype(np.int64)[:-1]
    k = np.searchsorted(edges, u[ok].astype(np.int64), side="right") - 1
    vals = np.minimum(np.where(np.isfinite(r[ok]), r[ok], rmax), rmax)
    out = np.full(nb, np.inf)
    np.minimum.at(out, k, vals)
    if not np.all(np.isfinite(out)):
        bad = np.flatnonzero(~np.isfinite(out))
        return None, f"no valid beam in scan bins {bad.tolist()} of the front {math.degrees(fov):.0f} deg"
    return (out / rmax).astype(np.float32), None


def lookahead_point(path: np.ndarray, xy: tuple[float, float], dist: float) -> tuple[float, float]:
    """The point ``dist`` metres along ``path`` (K, 2) after the path point nearest ``xy`` (the end if shorter)."""
    p = np.asarray(path, np.float64)
    i = int(np.argmin(np.hypot(p[:, 0] - xy[0], p[:, 1] - xy[1])))
    seg = np.hypot(*np.diff(p[i:], axis=0).T) if p.shape[0] - i > 1 else np.zeros(0)
    acc = 0.0
    for j, s in enumerate(seg):
        if acc + s >= dist:
            f = (dist - acc) / max(s, 1e-12)
            q = p[i + j] + f * (p[i + j + 1] - p[i + j])
            return float(q[0]), float(q[1])
        acc += s
    return float(p[-1, 0]), float(p[-1, 1])


class TD3Controller:
    def __init__(self, config: TD3ControllerConfig | None = None, task=None, **kw) -> None:
        import torch

        from lidarnav.learning.rl.weights import LAYOUT_KEYS, load_actor, resolve_rl_weights, task_meta

        if config is not None and kw:
            raise ConfigError("TD3Controller: pass either a config or keyword fields, not both")
        self.config = c = config or TD3ControllerConfig(**kw)
        self.robot = robot_preset(c.robot) if isinstance(c.robot, str) else c.robot
        self._torch = torch
        if c.threads:
            torch.set_num_threads(c.threads)
        expect = None if task is None else {k: v for k, v in task_meta(task).items() if k in LAYOUT_KEYS}
        self.weights_path: Path = resolve_rl_weights(c.model)
        self.model, self.meta = load_actor(self.weights_path, expect)
        self._net = self.model
        if c.jit:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                self._net = torch.jit.freeze(torch.jit.script(self.model))
        self.obs_dim = int(self.meta["obs_dim"])
        self.last_info: dict = {}

    def reset(self) -> None:
        self.last_info = {}

    # -- protocol -----------------------------------------------------------------------------------------
    def act(self, observation: Observation, goal: Goal) -> Command:
        t0 = time.perf_counter()
        pose = tuple(float(p) for p in observation.pose)
        if len(pose) != 3 or not all(math.isfinite(p) for p in pose):
            return self._stop(f"non-finite pose {pose!r}", t0)
        if not (math.isfinite(goal.x) and math.isfinite(goal.y)):
            return self._stop("non-finite goal", t0)
        if self.config.stop_at_goal and math.hypot(goal.x - pose[0], goal.y - pose[1]) <= goal.xy_tolerance:
            return self._stop("goal reached", t0)
        scan = observation.scan
        if scan is None or not (hasattr(scan, "ranges") and hasattr(scan, "angles")):
            return self._stop("no scan: td3 needs observation.scan", t0)
        age = observation.scan_age
        if not (isinstance(age, int | float) and math.isfinite(age) and age <= self.config.max_input_age):
            return self._stop(f"stale or bad scan age {age!r} (max_input_age {self.config.max_input_age})", t0)
        bins, problem = scan_to_bins(scan.ranges, scan.angles, self.meta, float(observation.lidar_mount[2]))
        if problem:
            return self._stop(problem, t0)
        wx, wy = goal.x, goal.y
        path = observation.path
        if self.config.use_path and path is not None and len(path) >= 2:
            wx, wy = lookahead_point(path, pose[:2], self.config.lookahead)
        obs = np.empty(self.obs_dim, np.float32)
        obs[:-2] = bins
        dx, dy = wx - pose[0], wy - pose[1]
        dmax = self.config.max_waypoint_distance
        d = math.hypot(dx, dy)
        if dmax is not None and d > dmax:
            dx, dy = dx * dmax / d, dy * dmax / d
        obs[-2] = min(math.hypot(dx, dy) / float(self.meta["goal_norm"]), 1.0)
        obs[-1] = ((math.atan2(dy, dx) - pose[2] + math.pi) % (2 * math.pi) - math.pi) / math.pi
        cmd = self._drive(obs, t0)
        self.last_info["waypoint"] = (wx, wy)
        return cmd

    def act_vector(self, obs) -> Command:
        """One step on a ready observation vector (``obs_dim`` values: bins, distance, bearing)."""
        t0 = time.perf_counter()
        x = np.asarray(obs, dtype=np.float32).ravel()
        if x.shape != (self.obs_dim,):
            raise InvalidCommandError(f"td3 observation must have {self.obs_dim} values, got shape {x.shape}")
        if not np.all(np.isfinite(x)):
            return self._stop(f"non-finite observation values at {np.flatnonzero(~np.isfinite(x)).tolist()}", t0)
        return self._drive(x, t0)

    def action(self, obs_batch: np.ndarray) -> np.ndarray:
        """Raw actions (N, 2) in [-1, 1] for a batch of observation vectors (the evaluation's batched path)."""
        torch = self._torch
        with torch.inference_mode():
            return self._net(torch.as_tensor(np.asarray(obs_batch, np.float32))).numpy().astype(np.float64)

    def _drive(self, x: np.ndarray, t0: float) -> Command:
        torch = self._torch
        with torch.inference_mode():
            a = self._net(torch.from_numpy(x)[None])[0].numpy()
        if not np.all(np.isfinite(a)):
            return self._stop(f"non-finite network output {a.tolist()}", t0)
        v = float(self.meta["v_max"]) * 0.5 * (float(a[0]) + 1.0)
        w = float(self.meta["omega_max"]) * float(a[1])
        r = self.robot
        cmd = Command(min(max(v, r.min_v), r.max_v), min(max(w, -r.max_omega), r.max_omega))
        self.last_info = {"raw": (float(a[0]), float(a[1])), "ms": (time.perf_counter() - t0) * 1e3}
        return cmd

    def _stop(self, reason: str, t0: float) -> Command:
        self.last_info = {"stopped": reason, "ms": (time.perf_counter() - t0) * 1e3}
        return Command(0.0, 0.0)


@register_controller("td3")
def make_td3(**config) -> TD3Controller:
    """``td3``: a TD3 actor of paper 003; ``model`` defaults to the shipped ``td3-nav``."""
    return TD3Controller(TD3ControllerConfig(**config))
