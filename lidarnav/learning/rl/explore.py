"""``lidarnav eval explore``: reaching a far goal in an unknown world (paper 003 §3.1), four ways compared on
the same episodes.

The robot knows only what its LiDAR has shown it: the navigator's occupancy map built online from its scans
(:class:`~lidarnav.navigation.costmap_layers.SensedMap`, unknown space kept as unknown), its pose estimated by
scan matching on wheel odometry, the realism layer on. The true world judges (success: the true position within
0.25 m of the goal at rest; collision: the true footprint touching a solid).

Controllers (``--controller``):

- ``td3-idle``: IDLE (:class:`~lidarnav.planning.idle.IdleWaypointSelector`, eq. 2, on the last scan and the
  sensed map) picks the next waypoint every re-planning period (1 s); the ``td3`` controller drives to it;
- ``td3``: the ``td3`` controller straight to the far goal (no map, no waypoints: local minima show here);
- ``dwa-idle``: the same IDLE waypoints, driven by DWA;
- ``classic``: the classic navigator (A* + DWA) on the **true** map (privileged: a comparison, not a robot);
- ``frontier``: nearest-frontier exploration (Yamauchi 1997: :class:`~lidarnav.navigation.frontier.FrontierNavigator`,
  A* to the nearest frontier of the sensed map until the map knows a way to the goal, then to the goal; DWA) —
  the exploration baseline of paper 001 (issue 20).

Coverage (the judge's, :class:`~lidarnav.navigation.frontier.CoverageRecorder`): the share of the true traversable
cells reachable from the start that the robot's map knows, sampled every second; each record has ``coverage``
(at the end), ``coverage_series`` [[t, coverage], ...] and the area judged (``coverage_area_m2``); None for
``classic``, which has no map of its own. ``lidar3d`` adds the VLP-16 to the map with the line-fit ground
segmentation (street worlds: a planar scanner at 0.2 m does not see a kerb).

IDLE and the straight ``td3`` take the navigator's place of the global planner: the "plan" handed to the
controller is the segment from the pose estimate to the waypoint (or the goal), so progress checks, recoveries,
sensing, localisation and judging are the navigator's, the same for all four (``PROGRESS_TIMEOUT`` 30 s for all
four, not the navigator's 8 s: see there). Time limit: 60 s + 3 x the length of
the A* route on the true map at 0.5 m/s (the judge's yardstick, not the robot's knowledge).

Episodes: world ``i`` of kind ``kinds[i % len(kinds)]`` has seed ``eval_world_seed(S, i)`` (>= 10⁹: never a
training world), start and goal are the world's own start and goal regions (opposite ends of the world).
"""

from __future__ import annotations

import math

import numpy as np

from lidarnav.errors import ConfigError

__all__ = ["EXPLORE_CONTROLLERS", "IdleNavigator", "evaluate_explore", "explore_task", "summarise_explore"]

EXPLORE_CONTROLLERS = ("td3-idle", "td3", "dwa-idle", "classic", "frontier")
# s without progress before a recovery, for all four. The navigator measures progress as the decrease of the distance
# left along its plan since the best so far; with IDLE the plan ends at the current waypoint, so a switch to a farther
# waypoint counts as no progress until the robot is closer to it than it ever was to the last one. The navigator's
# 8 s then fired recoveries (and "no progress after all recoveries") on IDLE runs that were moving on.
PROGRESS_TIMEOUT = 30.0
MAX_WAYPOINT = 5.0  # m: td3 drives to a point at most this far along the bearing of its waypoint (controller.py)


def _idle_navigator_class():
    from lidarnav.navigation.navigator import Navigator
    from lidarnav.planning.base import PlanResult
    from lidarnav.planning.idle import IdleWaypointSelector

    class IdleNavigator(Navigator):
        """A navigator whose global planner is IDLE (``waypoints="idle"``) or the straight line to the goal
        (``waypoints="goal"``): the plan is the segment pose estimate → waypoint."""

        def __init__(self, *a, waypoints: str = "idle", **kw) -> None:
            super().__init__(*a, **kw)
            m = self.lidar.mount
            self.waypoints = waypoints
            self.idle = IdleWaypointSelector(mount=(m.x, m.y, m.yaw))
            self.waypoint_log: list[tuple[float, float, str]] = []

        def run(self, start, goal, frames=None, frame_every: int = 5):
            self.idle.reset()
            self.waypoint_log = []
            return super().run(start, goal, frames, frame_every)

        def plan(self, start_xy, goal):
            import time

            t0 = time.perf_counter()
            pose = self.pose_estimate()
            if self.waypoints == "goal" or self._last_scan is None:
                wx, wy, kind = goal.x, goal.y, "goal"
            else:
                wp = self.idle.next_waypoint(self._last_scan, pose, (goal.x, goal.y), self._current_costmap())
                wx, wy, kind = wp.x, wp.y, wp.kind
            if not self.waypoint_log or self.waypoint_log[-1][:2] != (wx, wy):
                self.waypoint_log.append((float(wx), float(wy), str(kind)))
            path = np.array([[start_xy[0], start_xy[1]], [wx, wy]], dtype=float)
            ms = (time.perf_counter() - t0) * 1e3
            return PlanResult(True, path, float(np.hypot(*(path[1] - path[0]))), time_ms=ms, planner="idle")

    return IdleNavigator


def IdleNavigator(*a, **kw):  # noqa: N802 - a factory named as the class it builds (navigator imports stay lazy)
    return _idle_navigator_class()(*a, **kw)


def _route_length(scene, robot) -> float:
    from lidarnav.planning.astar import GridPlanner
    from lidarnav.planning.costmap import Costmap

    band = (scene.ground_z + 0.02, scene.ground_z + robot.height)
    cm = Costmap.from_scene(scene, 0.1, band, robot, inflation_radius=0.55)
    r = GridPlanner("astar").plan(cm, tuple(scene.start.center), tuple(scene.goal.center))
    if not r.success:
        return float(math.hypot(*(np.subtract(scene.goal.center, scene.start.center))))
    return float(np.sum(np.hypot(*np.diff(r.path, axis=0).T)))


def explore_task(spec: dict) -> dict:
    """Runner task: one episode of one controller (module-level, pickled by reference)."""
    import torch

    torch.set_num_threads(1)
    import lidarnav.learning.rl.controller  # noqa: F401  (registers td3)
    from lidarnav.navigation.navigator import Navigator, NavigatorConfig
    from lidarnav.planning.base import Goal
    from lidarnav.robot import preset
    from lidarnav.world.generators import generate

    scene = generate(spec["kind"], spec["world_seed"])
    robot = preset(spec["robot"])
    route = _route_length(scene, robot)
    limit = 60.0 + 3.0 * route / 0.5
    ctl = spec["controller"]
    common = {"realism": spec["realism"], "time_limit": limit, "localization": spec["localization"],
              "progress_timeout": spec["progress_timeout"]}  # fmt: skip
    if spec.get("lidar3d"):
        common.update(lidar3d=True, ground_segmentation=True)
    if ctl == "classic":
        nav = Navigator(scene, robot, NavigatorConfig(controller="dwa", map="true", **common), spec["seed"])
    elif ctl == "frontier":
        from lidarnav.navigation.frontier import FrontierNavigator

        nav = FrontierNavigator(scene, robot, NavigatorConfig(controller="dwa", **common), spec["seed"])
    else:
        if ctl == "dwa-idle":
            cfg = NavigatorConfig(controller="dwa", **common)
        else:  # td3 drives to the end of the handed segment: the IDLE waypoint, or the far goal
            params = {"model": spec["model"], "use_path": True, "lookahead": 1e6,
                      "max_waypoint_distance": spec["max_waypoint_distance"]}  # fmt: skip
            cfg = NavigatorConfig(controller="td3", controller_params=params, **common)
        nav = IdleNavigator(scene, robot, cfg, spec["seed"], waypoints="goal" if ctl == "td3" else "idle")
    start = (*scene.start.center, scene.start_yaw or 0.0)
    cov = None
    if ctl != "classic":  # the judge's coverage of the robot's own map (nothing flows back)
        from lidarnav.navigation.frontier import CoverageRecorder, record_coverage

        cov = CoverageRecorder(scene, robot, start[:2])
        record_coverage(nav, cov)
    res = nav.run(start, Goal(*scene.goal.center))
    if cov is not None:
        cov.sample(res.time_s, nav.sensed, force=True)
    tr = res.trajectory
    end = tr[-1, 1:3].round(3).tolist() if len(tr) else list(start[:2])  # rows [t, x, y, θ, v, ω]
    out = {k: v for k, v in res.to_dict().items() if k in (
        "success", "reason", "time_s", "path_length_m", "goal_error_m", "min_clearance_m", "collided", "recoveries",
        "estimate_error_m", "control_ms_mean")}  # fmt: skip
    out.update(route_m=round(route, 3), time_limit_s=round(limit, 2), end_xy=end,
               waypoints=len(getattr(nav, "waypoint_log", getattr(nav, "target_log", []))),
               coverage=cov.final if cov is not None else None,
               coverage_series=[list(v) for v in cov.series] if cov is not None else None,
               coverage_area_m2=round(cov.area_m2, 1) if cov is not None else None)  # fmt: skip
    return out


def _outcome(rec: dict) -> str:
    if rec["success"]:
        return "success"
    return "collision" if rec["collided"] else "timeout"


def summarise_explore(records: list[dict]) -> dict:
    n = len(records)
    if n == 0:
        return {"episodes": 0, "success": 0.0, "collision": 0.0, "timeout": 0.0, "mean_path_m": None}
    oc = [_outcome(r) for r in records]
    paths = [r["path_length_m"] for r, o in zip(records, oc, strict=True) if o == "success"]
    times = [r["time_s"] for r, o in zip(records, oc, strict=True) if o == "success"]
    return {
        "episodes": n,
        "success": round(oc.count("success") / n, 4),
        "collision": round(oc.count("collision") / n, 4),
        "timeout": round(oc.count("timeout") / n, 4),  # every end that is neither: time limit, no progress
        "mean_path_m": round(float(np.mean(paths)), 3) if paths else None,
        "mean_time_s": round(float(np.mean(times)), 3) if times else None,
        "mean_coverage": (round(float(np.mean(covs)), 4) if (covs := [r["coverage"] for r in records
                                                                      if r.get("coverage") is not None]) else None),
    }


def evaluate_explore(controller: str, kinds: tuple[str, ...], episodes: int, seed: int, workers: int = 1,
                     model: str = "td3-nav", robot: str = "p3dx", realism: bool = True,
                     localization: str = "scan_matching", record_file=None, lidar3d: bool = False,
                     progress: bool = True, backend: str = "local",
                     ray_address: str | None = None) -> tuple[dict, list[dict]]:  # fmt: skip
    from lidarnav.eval.runner import run_tasks
    from lidarnav.learning.collect import eval_world_seed

    if controller not in EXPLORE_CONTROLLERS:
        raise ConfigError(f"--controller must be one of {', '.join(EXPLORE_CONTROLLERS)}, got {controller!r}")
    if not kinds:
        raise ConfigError("--kinds must name at least one world kind")
    if episodes < 1:
        raise ConfigError("--episodes must be >= 1")
    sha = None
    if controller.startswith("td3"):
        from lidarnav.learning.dataset import file_sha256
        from lidarnav.learning.rl.weights import resolve_rl_weights

        path = resolve_rl_weights(model)
        model, sha = str(path), file_sha256(path)
    specs = []
    for i in range(episodes):
        kind = kinds[i % len(kinds)]
        ws = eval_world_seed(seed, i)
        spec = {"key": f"explore/{controller}/{kind}/{ws}", "controller": controller, "kind": kind, "world_seed": ws}
        spec.update(seed=int(seed) * 1000 + i, robot=robot, realism=bool(realism), localization=localization,
                    progress_timeout=PROGRESS_TIMEOUT)  # fmt: skip
        if lidar3d:  # only when asked: the task keys (and resumed records) of earlier runs stay valid
            spec["lidar3d"] = True
        specs.append({**spec, "model": model if sha else None, "weights_sha256": sha,
                      "max_waypoint_distance": MAX_WAYPOINT if sha else None})  # fmt: skip
    recs = run_tasks(specs, explore_task, backend=backend, workers=workers, ray_address=ray_address,
                     record_file=record_file, progress=progress, desc=f"explore {controller}",
                     header={"eval": "explore"})  # fmt: skip
    for s, r in zip(specs, recs, strict=True):
        r["kind"] = s["kind"]
    return summarise_explore(recs), recs
