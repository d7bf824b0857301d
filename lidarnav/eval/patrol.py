"""Patrol on the robot's own map (paper 004 §5, Table 3; issue 22): inspection points, repeated laps, arrival
errors judged on the true pose.

The map: one written by ``lidarnav map build`` (:mod:`lidarnav.eval.mapbuild`: the crawler's VLP-16 + depth camera
+ LiDAR odometry + loop closures → ``map.yaml`` / ``map.pgm``), read back with the ROS map_server rules
(:func:`lidarnav.world.importers.load_ros_map`) and given to the Navigator as its static layer (``map="given"``).
The true world (the same generated warehouse) only moves the robot and judges it.

The robot (:func:`patrol_navigator_config`): the ``crawler`` preset at the paper's limits (1 m/s, 1.5 rad/s)
through the realism layer (latency, motor lag, eq. 6 track slip); localisation ``map_matching`` — scan-to-map
matching of the planar scan on the map's likelihood field (:mod:`lidarnav.navigation.map_localization`; a lost
localisation stops the robot, the leg ends "localisation lost" and the patrol stops); global planner improved
bidirectional A* (``planner="improved_astar"``) or plain A* (``"astar"``); DWA local planner; 3D obstacles from the
live VLP-16 sweep and the depth image, ground removed by the line fit (:mod:`lidarnav.navigation.obstacles3d`),
in the voxel layer over the given map. The robot starts at the pose where the map build started (its dock: the map
frame's origin pose is known to it).

Route (:func:`load_route`): a YAML file ``points: [{name: A, x: 3.0, y: 2.0, yaw: 3.14}, ...]`` (a point may also be
a list ``[x, y, yaw]``; ``yaw`` optional, default 0). Every point is checked against the *map* (what the robot
knows): a point off the map or on an unknown cell, or whose centre cell lies within ``clearance`` (the circle the
DWA checks, :func:`lidarnav.eval.obstacles.plan_radius`: 0.48 m — the robot cannot stand closer) of an occupied
cell, is refused with a :class:`~lidarnav.errors.ConfigError` naming the point.
``auto`` (:func:`auto_route`): ``n`` points drawn (seeded) in known free space at least ``clearance + 0.25`` m
from any occupied or unknown cell, reachable from the start on the map, at least ``min_separation`` apart.

A lap visits the points in order; ``laps`` laps. Each leg starts where the last one stopped, with the localisation
carried over (the odometry is set to the robot's last estimate; the simulator's true pose continues). After each
leg the robot is brought to rest (zero commands, at most 2 s) and the **true** pose is compared with the point:
errors x, y (absolute, m) and yaw (absolute, wrapped, rad). A point is *reached* when the robot stopped there by
its own goal check (pose estimate within ``xy_tolerance`` / ``yaw_tolerance``) and the true position is within
``reach_tolerance`` (0.25 m: an inspection point the robot is at). The means are over the reached points.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from scipy import ndimage

from lidarnav.errors import ConfigError, WorldFileError

__all__ = [
    "PatrolConfig",
    "PatrolResult",
    "RoutePoint",
    "auto_route",
    "load_map_dir",
    "load_route",
    "patrol_navigator_config",
    "run_patrol",
]


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


@dataclass(frozen=True)
class RoutePoint:
    name: str
    x: float
    y: float
    yaw: float = 0.0


@dataclass(frozen=True)
class PatrolConfig:
    world: str = "warehouse"
    scene: str | None = "medium"  # a mapbuild.SCENES name
    seed: int = 0
    laps: int = 1
    planner: str = "improved_astar"  # improved_astar | astar
    localization: str = "map_matching"
    realism: bool = True
    lidar3d: bool = True  # the VLP-16 + depth camera obstacle pipeline (False: the planar scan only)
    xy_tolerance: float = 0.05
    yaw_tolerance: float = 0.05
    reach_tolerance: float = 0.25
    time_limit: float = 120.0  # s per leg
    n_azimuth: int = 450  # VLP-16 columns of the live sweep (the real one has 1800; 450 for speed)
    depth_width: int = 106
    depth_height: int = 60
    lidar_height: float = 0.35  # the planar scanner used for localisation (m above the floor)
    controller_params: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.world != "warehouse":
            raise ConfigError(f"patrol: world must be 'warehouse' (the map comes from map build), got {self.world!r}")
        if self.planner not in ("improved_astar", "astar"):
            raise ConfigError(f"patrol: planner must be improved_astar or astar, got {self.planner!r}")
        if not (isinstance(self.laps, int) and self.laps >= 1):
            raise ConfigError(f"patrol: laps must be an integer >= 1, got {self.laps!r}")
        for name in ("xy_tolerance", "yaw_tolerance", "reach_tolerance", "time_limit"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"PatrolConfig.{name} must be a finite number > 0, got {v!r}")


def patrol_navigator_config(pc: PatrolConfig):
    """The NavigatorConfig of a patrol (module docstring)."""
    from lidarnav.eval.obstacles import plan_radius
    from lidarnav.navigation.navigator import NavigatorConfig

    params = {"max_vel_x": 1.0, "max_vel_theta": 1.5, **pc.controller_params}
    return NavigatorConfig(
        planner=pc.planner,
        map="given",
        localization=pc.localization,
        realism=pc.realism,
        lidar3d=pc.lidar3d,
        ground_segmentation=pc.lidar3d,
        depth_camera=pc.lidar3d,
        lidar3d_params={"n_azimuth": pc.n_azimuth},
        depth_params={"width": pc.depth_width, "height": pc.depth_height},
        depth_stride=1,
        lidar_height=pc.lidar_height,
        xy_goal_tolerance=pc.xy_tolerance,
        yaw_goal_tolerance=pc.yaw_tolerance,
        progress_distance=0.02,
        time_limit=pc.time_limit,
        plan_radius=plan_radius(),
        controller_params=params,
    )


# ---------------------------------------------------------------------------------------------------------
# the map and the route
# ---------------------------------------------------------------------------------------------------------
def load_map_dir(map_dir, resolution: float = 0.05):
    """(occupancy grid, unknown mask, summary dict) of a ``map build`` output folder (``map.yaml`` + image,
    ``summary.json`` if present). A file that does not parse raises :class:`~lidarnav.errors.WorldFileError`
    naming the field."""
    from lidarnav.navigation.costmap_layers import given_map
    from lidarnav.world.importers import load_ros_map

    d = Path(map_dir)
    yml = d / "map.yaml"
    if not yml.is_file():
        raise ConfigError(f"patrol: no map.yaml in {d} (write one with `lidarnav map build --out {d}`)")
    scene = load_ros_map(yml)
    res = float(scene.meta.get("resolution", resolution))
    grid, unknown = given_map(scene, res, (0.0, 2.0))
    summary: dict = {}
    sj = d / "summary.json"
    if sj.is_file():
        try:
            summary = json.loads(sj.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise WorldFileError(sj, "<root>", f"not JSON: {e}") from None
        if not isinstance(summary, dict):
            raise WorldFileError(sj, "<root>", "expected a JSON object")
    return grid, unknown, summary


class _MapCheck:
    """Cell lookups on the robot's map: occupied / unknown / distance to the nearest occupied cell."""

    def __init__(self, grid, unknown) -> None:
        self.occ = np.asarray(grid.data, bool)
        self.unknown = np.asarray(unknown, bool)
        self.res = float(grid.resolution)
        self.origin = (float(grid.origin[0]), float(grid.origin[1]))
        self.dist = ndimage.distance_transform_edt(~self.occ) * self.res
        h, w = self.occ.shape
        self.extent = (self.origin[0], self.origin[1], self.origin[0] + w * self.res, self.origin[1] + h * self.res)

    def cell(self, x: float, y: float) -> tuple[int, int] | None:
        i = int(math.floor((x - self.origin[0]) / self.res))
        j = int(math.floor((y - self.origin[1]) / self.res))
        h, w = self.occ.shape
        return (j, i) if 0 <= i < w and 0 <= j < h else None

    def problem(self, x: float, y: float, clearance: float) -> str | None:
        c = self.cell(x, y)
        if c is None:
            e = self.extent
            return f"is off the map (the map covers x {e[0]:.2f}..{e[2]:.2f}, y {e[1]:.2f}..{e[3]:.2f})"
        if self.occ[c]:
            return "is inside an obstacle (an occupied cell of the map)"
        if self.unknown[c]:
            return "is off the map (an unknown cell: the map build never saw it)"
        if self.dist[c] < clearance:
            return f"is inside an obstacle's reach ({self.dist[c]:.2f} m from one, the robot needs {clearance:.2f} m)"
        return None


def _num(v, what: str) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ConfigError(f"{what} must be a finite number, got {v!r}")
    return float(v)


def load_route(path, grid, unknown, clearance: float) -> list[RoutePoint]:
    """The inspection points of a route YAML file, each checked against the map (module docstring)."""
    import yaml

    p = Path(path)
    try:
        data = yaml.safe_load(p.read_text())
    except FileNotFoundError:
        raise ConfigError(f"route file {p} does not exist") from None
    except (yaml.YAMLError, UnicodeDecodeError) as e:
        raise WorldFileError(p, "<root>", f"not YAML: {e}") from None
    pts = data.get("points") if isinstance(data, dict) else data
    if not isinstance(pts, list) or not pts:
        raise WorldFileError(p, "points", "expected a non-empty list of points")
    check = _MapCheck(grid, unknown)
    out = []
    for k, e in enumerate(pts):
        where = f"route {p.name}: point {k}"
        if isinstance(e, dict):
            name = str(e.get("name", f"P{k}"))
            where += f" {name!r}"
            if "x" not in e or "y" not in e:
                raise ConfigError(f"{where}: needs x and y")
            x, y = _num(e["x"], f"{where} x"), _num(e["y"], f"{where} y")
            yaw = _num(e.get("yaw", 0.0), f"{where} yaw")
        elif isinstance(e, list | tuple) and len(e) in (2, 3):
            name = f"P{k}"
            x, y = _num(e[0], f"{where} x"), _num(e[1], f"{where} y")
            yaw = _num(e[2], f"{where} yaw") if len(e) == 3 else 0.0
        else:
            raise ConfigError(f"{where}: expected {{name, x, y, yaw}} or [x, y, yaw], got {e!r}")
        why = check.problem(x, y, clearance)
        if why is not None:
            raise ConfigError(f"{where} at ({x:.2f}, {y:.2f}) {why}")
        out.append(RoutePoint(name, x, y, _wrap(yaw)))
    return out


def auto_route(
    grid, unknown, start, n: int = 6, seed: int = 0, clearance: float = 0.3, min_separation: float = 2.5
) -> list[RoutePoint]:
    """``n`` inspection points in the map's known free space (module docstring), seeded."""
    check = _MapCheck(grid, unknown)
    # away from unknown space too: the robot cannot know what is there
    blocked = check.occ | check.unknown
    free = ~blocked & (ndimage.distance_transform_edt(~blocked) * check.res >= clearance + 0.25)
    reach = ~check.occ & ~check.unknown & (check.dist >= clearance)
    lab, _ = ndimage.label(reach)
    c = check.cell(start[0], start[1])
    if c is None or lab[c] == 0:
        raise ConfigError(f"auto route: the start ({start[0]:.2f}, {start[1]:.2f}) is not in the map's free space")
    cand = np.argwhere(free & (lab == lab[c]))
    if not len(cand):
        raise ConfigError("auto route: no free space on the map with the robot's clearance")
    rng = np.random.default_rng(seed)
    order = rng.permutation(len(cand))
    chosen: list[tuple[float, float]] = [(float(start[0]), float(start[1]))]
    out: list[RoutePoint] = []
    for idx in order:
        j, i = cand[idx]
        x = float(check.origin[0] + (i + 0.5) * check.res)
        y = float(check.origin[1] + (j + 0.5) * check.res)
        if all(math.hypot(x - a, y - b) >= min_separation for a, b in chosen):
            chosen.append((x, y))
            out.append(
                RoutePoint(f"P{len(out)}", round(x, 3), round(y, 3), round(float(rng.uniform(-math.pi, math.pi)), 3))
            )
            if len(out) == n:
                break
    if len(out) < n:
        raise ConfigError(f"auto route: only {len(out)} of {n} points fit {min_separation} m apart in free space")
    return out


# ---------------------------------------------------------------------------------------------------------
# the patrol
# ---------------------------------------------------------------------------------------------------------
@dataclass
class LegArrival:
    lap: int
    point: str
    target: tuple[float, float, float]
    arrived: bool  # the robot stopped there by its own goal check
    reached: bool
    reason: str
    err_x: float
    err_y: float
    err_yaw: float
    estimate_error_m: float
    time_s: float
    wall_s: float
    collided: bool


@dataclass
class PatrolResult:
    config: PatrolConfig
    route: list[RoutePoint]
    arrivals: list[LegArrival]
    map_summary: dict
    wall_s: float
    stopped: str = ""  # why the patrol ended early ("" = all laps driven)

    def summary(self) -> dict:
        reached = [a for a in self.arrivals if a.reached]

        def mean(k: str) -> float:
            return round(float(np.mean([getattr(a, k) for a in reached])), 4) if reached else float("nan")

        return {
            "targets": len(self.route) * self.config.laps,
            "reached": len(reached),
            "collisions": sum(a.collided for a in self.arrivals),
            "mean_err_x_m": mean("err_x"),
            "mean_err_y_m": mean("err_y"),
            "mean_err_yaw_rad": mean("err_yaw"),
        }

    def details(self) -> dict:
        return {
            **self.summary(),
            "max_err_xy_m": round(
                max((math.hypot(a.err_x, a.err_y) for a in self.arrivals if a.reached), default=float("nan")), 4
            ),
            "stopped": self.stopped,
            "wall_s": round(self.wall_s, 1),
            "conditions": {
                "map": "given: built by map build",
                "localization": self.config.localization,
                "realism": self.config.realism,
                "planner": self.config.planner,
                "obstacles": "VLP-16 + depth, line-fit ground" if self.config.lidar3d else "planar scan",
            },
            "map": {k: self.map_summary.get(k) for k in ("scene", "seed", "map_iou", "ate_m")},
            "config": asdict(self.config),
            "route": [asdict(p) for p in self.route],
            "arrivals": [asdict(a) for a in self.arrivals],
        }


class PatrolSession:
    """One Navigator on the given map, driving legs with the localisation carried over."""

    def __init__(self, scene, robot, nav_config, grid, unknown, seed: int = 0) -> None:
        from lidarnav.navigation.navigator import Navigator

        self.nav = Navigator(scene, robot, nav_config, seed=seed, static_map=grid, static_unknown=unknown)
        self.config = nav_config
        self._leg_seed = seed
        self._carry: np.ndarray | None = None
        reset = self.nav.sim.reset

        def seeded_reset(pose=None, goal=None, seed=None):
            obs = reset(pose, goal, seed=self._leg_seed)
            if self._carry is not None and self.nav.odom.pose is not None:
                self.nav.odom.pose = self._carry.copy()  # the estimate survives the leg boundary
            return obs

        self.nav.sim.reset = seeded_reset  # Navigator.run resets the simulator (and its sensors) every leg

    def settle(self, max_time: float = 2.0) -> None:
        from lidarnav.robot import Command

        sim = self.nav.sim
        for _ in range(int(math.ceil(max_time / self.config.dt))):
            if abs(sim.state.v) < 1e-3 and abs(sim.state.omega) < 1e-3:
                break
            obs = sim.step(Command(0.0, 0.0)).observation
            self.nav.sense(obs["scan"])

    def leg(self, pose, target: RoutePoint, seed: int, carry):
        from lidarnav.planning.base import Goal

        c = self.config
        f = 0.8  # the DWA's own goal checker a little inside the Navigator's tolerances
        goal = Goal(
            target.x, target.y, target.yaw, xy_tolerance=f * c.xy_goal_tolerance, yaw_tolerance=f * c.yaw_goal_tolerance
        )
        self._leg_seed, self._carry = seed, carry
        res = self.nav.run(pose, goal)
        if not res.collided:
            self.settle()
        st = self.nav.sim.state
        est = self.nav.pose_estimate()
        return res, (st.x, st.y, st.theta), np.array(est, dtype=float)


def dock_pose(scene, robot) -> tuple[float, float, float]:
    """Where ``map build`` starts its route (the map frame's known start pose): the robot's dock."""
    from lidarnav.eval.mapbuild import mapping_route

    route = mapping_route(scene, robot)
    k = min(5, len(route) - 1)
    return (float(route[0, 0]), float(route[0, 1]), math.atan2(route[k, 1] - route[0, 1], route[k, 0] - route[0, 0]))


def run_patrol(pc: PatrolConfig, map_dir, route="auto", n_auto: int = 6, progress=None) -> PatrolResult:
    """Patrol ``route`` (a YAML path, a list of :class:`RoutePoint`, or "auto") on the map in ``map_dir``."""
    from lidarnav.eval.mapbuild import config_for, make_scene
    from lidarnav.robot import preset

    t0 = time.perf_counter()
    grid, unknown, summary = load_map_dir(map_dir)
    for k, want in (("seed", pc.seed), ("scene", pc.scene)):
        if k in summary and summary[k] != want:
            raise ConfigError(f"patrol: the map in {map_dir} was built for {k} {summary[k]!r}, not {want!r}")
    robot = preset("crawler")
    scene = make_scene(config_for(pc.world, pc.seed, pc.scene), robot)
    start = dock_pose(scene, robot)
    nav_cfg = patrol_navigator_config(pc)
    clearance = nav_cfg.plan_radius  # the DWA's circle: a point nearer an obstacle is one the robot cannot stop at
    if isinstance(route, list):
        points = route
    elif str(route) == "auto":
        points = auto_route(grid, unknown, start, n_auto, pc.seed + 17, clearance)
    else:
        points = load_route(route, grid, unknown, clearance)
    ses = PatrolSession(scene, robot, nav_cfg, grid, unknown, seed=pc.seed)
    pose, carry = start, None
    arrivals: list[LegArrival] = []
    stopped = ""
    for lap in range(pc.laps):
        for k, pt in enumerate(points):
            s = pc.seed * 1_000_003 + 7919 * lap + 101 * k
            res, pose, carry = ses.leg(pose, pt, s, carry)
            ex, ey = abs(pose[0] - pt.x), abs(pose[1] - pt.y)
            eyaw = abs(_wrap(pose[2] - pt.yaw))
            arrived = res.reason == "goal reached" or res.reason.startswith("stopped off the goal")
            a = LegArrival(
                lap,
                pt.name,
                (pt.x, pt.y, pt.yaw),
                arrived,
                arrived and math.hypot(ex, ey) <= pc.reach_tolerance,
                res.reason,
                round(ex, 4),
                round(ey, 4),
                round(eyaw, 4),
                round(res.estimate_error_m, 4),
                round(res.time_s, 2),
                round(res.wall_s, 2),
                bool(res.collided),
            )
            arrivals.append(a)
            if progress is not None:
                progress(a)
            if res.collided:
                stopped = f"collision on the way to {pt.name} (lap {lap + 1})"
            elif res.reason.startswith("localisation lost"):
                stopped = f"{res.reason} on the way to {pt.name} (lap {lap + 1})"
            if stopped:
                break
        if stopped:
            break
    return PatrolResult(pc, points, arrivals, summary, time.perf_counter() - t0, stopped)
