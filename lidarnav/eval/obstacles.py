"""Paper 004 Fig. 12 (issue 22): floor-level obstacles that a 2D LiDAR at its mounting height misses — the 3D
pipeline against a 2D-LiDAR-only costmap on the same episodes, static and with moving people and forklifts.

**Episodes** (:func:`make_episode`, all seeded by the episode's world seed): a generated warehouse (the ``small``
scene of :data:`lidarnav.eval.mapbuild.SCENES`: 16 × 12 m, one shelf block, its own pallets 0.12–0.15 m high in the
aisles); start and goal are the generator's start (west staging area) and goal (east cross aisle) regions' centres.
On the route a person would take (A* on the *true* map, only to place things) ``n_low`` floor-level obstacles are
put 1.5 m or more from start and goal, 2 m apart, shifted sideways up to ``lateral`` m: a **pallet** (1.2 × 0.8 or
0.8 × 0.6 m, 0.12–0.15 m high), a pair of **forks** (two 1.1 × 0.15 m tines 0.55 m apart, 0.1 m high: a pallet
jack's) or a **box** (0.3–0.5 m square, 0.1–0.3 m high); one that overlaps a solid, or after which the true map has
no path for the robot (inscribed radius + 5 cm), is drawn again (at most 20 tries) or left out. Every obstacle is
lower than the 2D LiDAR's plane (``lidar_height`` 0.35 m), higher than the crawler's ground clearance (it hits it).

**Dynamic set** (``dynamic=True``, :mod:`lidarnav.sim.movers`): the same episodes plus ``n_people`` people (circles
r = 0.25 m, 1.75 m tall, 0.8–1.4 m/s) walking back and forth across or along the route, and ``n_forklifts``
forklifts (1.0 × 1.8 m, 2 m tall, 0.6–1.2 m/s) driving back and forth along it over up to 6 m (on it or up to 0.8 m
to one side), each at a seeded point of the route; a mover's path is shortened (to 1.5 m) until it is free of static
solids, and a mover with no free place is left out (``info["movers"]`` lists those placed; in the small warehouse's
2.5 m aisles a forklift fits in about one episode in four). Movers yield (they stop rather than walk into the robot,
and turn back after 3 s held: see :mod:`lidarnav.sim.movers`), so a collision is the robot driving into something.
A forklift's lane (the rectangle its footprint sweeps) keeps :data:`FORKLIFT_GOAL_CLEARANCE` from the goal (the
inspection point): a robot standing at the goal must not stand in a forklift lane. Without that rule (``lanes=
"anywhere"``, the episodes measured before 2026-12-24 17:00 UTC) 7 of the 100 development episodes 6000-6099 put
the goal in or beside the lane, and 4 of the 7 dynamic failures there were those: the forklift shuttling past the
goal keeps re-marking the cells beside it, and the robot cannot settle within 0.25 m of it.

**Robot** (:func:`navigator_config`): the ``crawler`` through the realism layer; the robot's own map
(``map="sensed"``: no prior map; the obstacles are new clutter), localisation ``scan_matching`` on the planar scan;
improved bidirectional A* keeping the robot centre :func:`plan_radius` off obstacles, DWA (0.8 m/s).
``sensor="3d"``: the VLP-16 sweep (450 columns) and the D435i-like depth
camera (106 × 60) into the voxel layer and the controller's scan, ground removed by the line fit
(:mod:`lidarnav.navigation.obstacles3d`); ``sensor="2d"``: the planar scan at 0.35 m only.

**Outcome**: ``success`` (the Navigator stopped within 0.25 m of the goal, judged on the true pose), ``collision``
(the true footprint touched a true solid; the record names it), ``timeout`` (anything else: time limit, no
progress after the recoveries, no path).
"""

from __future__ import annotations

import math
import time

import numpy as np

from lidarnav.errors import ConfigError

SENSORS = ("3d", "2d")
LIDAR_HEIGHT = 0.35  # m: the 2D LiDAR's mounting height
# m between a forklift's swept lane and the goal: the crawler's bounding radius (0.43) + the goal tolerance (0.25)
# + 5 cm, so the robot anywhere within tolerance of the goal is out of the lane
FORKLIFT_GOAL_CLEARANCE = 0.73
LANES = ("clear_of_goal", "anywhere")


def _true_planner_costmap(scene, robot, margin: float = 0.05):
    from lidarnav.planning.costmap import Costmap

    band = (scene.ground_z + 0.02, scene.ground_z + robot.height)
    return Costmap.from_scene(
        scene, 0.1, band, robot.inscribed_radius + margin, inflation_radius=0.6, cost_scaling_factor=3.0
    )


def _route(scene, robot, start, goal):
    from lidarnav.planning.astar import GridPlanner

    res = GridPlanner(
        "astar", cost_aware=True, smooth=False, spacing=0.1, goal_tolerance=0.3, start_tolerance=0.5
    ).plan(_true_planner_costmap(scene, robot), start, goal)
    return res.path if res.success else None


def _overlaps(scene, solid, pad: float = 0.05) -> bool:
    a = solid.aabb()
    for s in scene.solids:
        b = s.aabb()
        if a[0] - pad < b[2] and b[0] < a[2] + pad and a[1] - pad < b[3] and b[1] < a[3] + pad:
            return True
    return False


def _low_obstacle(rng, x: float, y: float, yaw: float, k: int):
    from lidarnav.world.scene import Solid

    kind = ("pallet", "forks", "box")[int(rng.integers(3))]
    if kind == "pallet":
        lx, ly = (1.2, 0.8) if rng.random() < 0.6 else (0.8, 0.6)
        return kind, [Solid.box(x, y, lx, ly, yaw, 0.0, float(rng.uniform(0.12, 0.15)), "pallet", f"low{k}_pallet")]
    if kind == "forks":
        c, s = math.cos(yaw), math.sin(yaw)
        out = []
        for j, off in enumerate((-0.275, 0.275)):
            out.append(Solid.box(x - s * off, y + c * off, 1.1, 0.15, yaw, 0.0, 0.1, "metal", f"low{k}_fork{j}"))
        return kind, out
    side = float(rng.uniform(0.3, 0.5))
    return kind, [Solid.box(x, y, side, side, yaw, 0.0, float(rng.uniform(0.1, 0.3)), "obstacle", f"low{k}_box")]


def make_episode(
    world_seed: int,
    dynamic: bool = False,
    n_low: int = 3,
    lateral: float = 0.3,
    n_people: int = 3,
    n_forklifts: int = 1,
    scene_name: str = "small",
    lanes: str = "clear_of_goal",
):
    """(true scene, start pose, goal xy, movers (list of :class:`~lidarnav.sim.movers.Mover`), info).
    ``lanes``: ``"clear_of_goal"`` (forklift lanes keep :data:`FORKLIFT_GOAL_CLEARANCE` from the goal) or
    ``"anywhere"`` (the episodes before that rule; people are placed the same way under both)."""
    from lidarnav.eval.mapbuild import SCENES
    from lidarnav.robot import preset
    from lidarnav.world.generators import generate

    if lanes not in LANES:
        raise ConfigError(f"obstacles episode: lanes must be one of {LANES}, got {lanes!r}")
    robot = preset("crawler")
    scene = generate("warehouse", int(world_seed), **SCENES[scene_name])
    start_xy, goal = scene.start.center, scene.goal.center
    route = _route(scene, robot, start_xy, goal)
    if route is None:
        raise ConfigError(f"obstacles episode {world_seed}: the warehouse has no route from start to goal")
    yaw0 = math.atan2(route[min(8, len(route) - 1), 1] - start_xy[1], route[min(8, len(route) - 1), 0] - start_xy[0])
    rng = np.random.default_rng([int(world_seed), 1204])
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(route, axis=0).T))])
    L = float(cum[-1])
    placed: list[tuple[str, float]] = []
    for k in range(n_low):
        for _ in range(20):
            s = float(rng.uniform(1.5, L - 1.5))
            if any(abs(s - s2) < 2.0 for _, s2 in placed):
                continue
            i = int(np.searchsorted(cum, s))
            i = min(max(i, 1), len(route) - 1)
            d = route[i] - route[i - 1]
            h = math.atan2(d[1], d[0])
            off = float(rng.uniform(-lateral, lateral))
            x, y = route[i, 0] - math.sin(h) * off, route[i, 1] + math.cos(h) * off
            kind, solids = _low_obstacle(rng, float(x), float(y), h + float(rng.uniform(-0.4, 0.4)), k)
            if any(_overlaps(scene, so) for so in solids):
                continue
            n0 = len(scene.solids)
            scene.extend(solids)
            if _route(scene, robot, start_xy, goal) is None:
                del scene.solids[n0:]
                scene._version += 1
                continue
            placed.append((kind, s))
            break
    movers: list = []
    if dynamic:
        keep_off = goal if lanes == "clear_of_goal" else None
        for j in range(n_people + n_forklifts):
            m = _place_mover(scene, robot, rng, route, cum, start_xy, j, j < n_people, keep_off)
            if m is not None:
                scene.add(m.solid_at(m.s))
                movers.append(m)
    info = {
        "world_seed": int(world_seed),
        "route_m": round(L, 2),
        "low": [k for k, _ in placed],
        "movers": [m.kind for m in movers],
    }
    return scene, (float(start_xy[0]), float(start_xy[1]), float(yaw0)), (float(goal[0]), float(goal[1])), movers, info


def _lane_distance(p, a, b, along: float, across: float) -> float:
    """Distance from ``p`` to the rectangle a box of half-length ``along`` and half-width ``across``, heading
    a → b, sweeps driving from ``a`` to ``b`` (0 inside)."""
    a, b, p = (np.asarray(v, float) for v in (a, b, p))
    d = b - a
    L = float(np.hypot(*d))
    u = d / L
    w = p - (a + b) / 2
    lon, lat = abs(float(w @ u)) - (L / 2 + along), abs(float(w[0] * -u[1] + w[1] * u[0])) - across
    return float(np.hypot(max(lon, 0.0), max(lat, 0.0)))


def _place_mover(scene, robot, rng, route, cum, start_xy, j: int, person: bool, keep_off=None):
    """A mover at a seeded point of the route: a person walking across it or along it, a forklift driving along
    it (offset to one side); its path is shortened until it is free of static solids (None: no place found).
    ``keep_off``: a point (the goal) a forklift's lane keeps :data:`FORKLIFT_GOAL_CLEARANCE` from."""
    from lidarnav.sim.movers import Mover
    from lidarnav.world.scene import Solid

    L = float(cum[-1])
    for _ in range(30):
        s = float(rng.uniform(2.5, L - 1.5))
        i = min(max(int(np.searchsorted(cum, s)), 1), len(route) - 1)
        d = route[i] - route[i - 1]
        h = math.atan2(d[1], d[0])
        across = person and rng.random() < 0.5
        u = (-math.sin(h), math.cos(h)) if across else (math.cos(h), math.sin(h))
        side = 0.0 if person else float(rng.choice([-0.8, -0.4, 0.0, 0.4, 0.8]))
        cx, cy = route[i, 0] - math.sin(h) * side, route[i, 1] + math.cos(h) * side
        if person:
            speed, rad = float(rng.uniform(0.8, 1.4)), 0.25
        else:
            speed, rad = float(rng.uniform(0.6, 1.2)), 1.03
        for half in np.arange(3.0 if not across else 2.0, 0.74, -0.25):
            a = (cx - u[0] * half, cy - u[1] * half)
            b = (cx + u[0] * half, cy + u[1] * half)
            if person:
                tmpl = Solid.circle(a[0], a[1], 0.25, 0.0, 1.75, "furniture", f"person{j}")
            else:
                tmpl = Solid.box(a[0], a[1], 1.8, 1.0, h, 0.0, 2.0, "metal", f"forklift{j}")
            m = Mover(
                len(scene.solids),
                tmpl,
                np.array([a, b]),
                speed,
                kind="person" if person else "forklift",
                radius=rad,
                s=float(rng.uniform(0, 2 * half)),
            )
            if any(_overlaps(scene, m.solid_at(v), 0.02) for v in np.linspace(0, 2 * half, 9)):
                continue
            if not person and keep_off is not None and _lane_distance(keep_off, a, b, 0.9, 0.5) < (
                FORKLIFT_GOAL_CLEARANCE
            ):
                continue
            x0, y0 = m.position(m.s)
            if math.hypot(x0 - start_xy[0], y0 - start_xy[1]) < rad + robot.bounding_radius + 1.0:
                break
            return m
    return None


def plan_radius() -> float:
    """How far the global path keeps the crawler's centre from obstacles: the circle the DWA checks (bounding
    radius + its footprint padding, 0.48 m), not the inscribed 0.25 m — with the inscribed radius the planner
    sends the robot into gaps between a floor obstacle and a shelf or pallet that the DWA's circle cannot pass,
    and it turns in front of them until its recoveries run out (29 of the 30 failures of seeds 4000-4199)."""
    from lidarnav.planning.dwa import DWAConfig
    from lidarnav.robot import preset

    return float(preset("crawler").bounding_radius + DWAConfig().footprint_padding)


def navigator_config(sensor: str, safety: bool = False):
    from lidarnav.navigation.navigator import NavigatorConfig

    if sensor not in SENSORS:
        raise ConfigError(f"eval obstacles: sensor must be one of {SENSORS}, got {sensor!r}")
    three = sensor == "3d"
    return NavigatorConfig(
        plan_radius=plan_radius(),
        planner="improved_astar",
        map="sensed",
        localization="scan_matching",
        realism=True,
        lidar3d=three,
        ground_segmentation=three,
        depth_camera=three,
        lidar3d_params={"n_azimuth": 450},
        depth_params={"width": 106, "height": 60},
        depth_stride=1,
        lidar_height=LIDAR_HEIGHT,
        time_limit=None,
        controller_params={"max_vel_x": 0.8, "max_vel_theta": 1.5},
        safety=safety,
    )


def run_episode(spec: dict) -> dict:
    """One episode (a runner task): ``spec`` = {"sensor", "world_seed", "dynamic"}."""
    from lidarnav.navigation.navigator import Navigator
    from lidarnav.planning.base import Goal
    from lidarnav.robot import preset
    from lidarnav.sim.movers import Movers

    t0 = time.perf_counter()
    lanes = spec.get("lanes", "clear_of_goal")
    scene, start, goal, movers, info = make_episode(int(spec["world_seed"]), bool(spec.get("dynamic", False)),
                                                    lanes=lanes)  # fmt: skip
    cfg = navigator_config(spec["sensor"], bool(spec.get("safety", False)))
    nav = Navigator(scene, preset("crawler"), cfg, seed=int(spec["world_seed"]))
    if movers:
        Movers(scene, movers).attach(nav.sim)
    res = nav.run(start, Goal(*goal))
    hit = ""
    for e in nav.sim.events:
        if e.kind == "collision":
            s = scene.solids[int(e.info["solid"])]
            hit = s.name or s.material
    outcome = "success" if res.success else ("collision" if res.collided else "timeout")
    return {
        "outcome": outcome,
        "reason": res.reason,
        "hit": hit,
        "time_s": round(res.time_s, 2),
        "path_length_m": round(res.path_length_m, 2),
        "min_clearance_m": round(res.min_clearance_m, 3),
        "goal_error_m": round(res.goal_error_m, 3),
        "recoveries": res.recoveries,
        **info,
        "sensor": spec["sensor"],
        "dynamic": bool(spec.get("dynamic", False)),
        "safety": bool(cfg.safety),
        "wall_s": round(time.perf_counter() - t0, 2),
    }


def evaluate(
    sensor: str,
    episodes: int,
    seed: int,
    dynamic: bool = False,
    workers: int = 1,
    record_file=None,
    progress: bool = True,
    safety: bool = False,
    backend: str = "local",
    ray_address: str | None = None,
    lanes: str = "clear_of_goal",
) -> tuple[dict, list[dict]]:
    """Episodes ``seed .. seed + episodes - 1`` (world seeds); (summary, records). ``safety``: the collision
    monitor (:mod:`lidarnav.navigation.safety`) between every command, recoveries included, and the motors.
    ``backend`` / ``ray_address``: as :func:`lidarnav.eval.runner.run_tasks` (same records either way).
    ``lanes``: as :func:`make_episode` (part of every task's spec, so a record file of the other rule is not
    resumed into this one)."""
    from lidarnav.eval.runner import run_tasks

    if sensor not in SENSORS:
        raise ConfigError(f"eval obstacles: sensor must be one of {SENSORS}, got {sensor!r}")
    if lanes not in LANES:
        raise ConfigError(f"eval obstacles: lanes must be one of {LANES}, got {lanes!r}")
    if not (isinstance(episodes, int) and episodes >= 1):
        raise ConfigError(f"eval obstacles: episodes must be >= 1, got {episodes!r}")
    tasks = [
        {
            "key": f"{sensor}/{'dynamic' if dynamic else 'static'}/{seed + i}{'/safety' if safety else ''}"
            f"{'/lanes-anywhere' if lanes == 'anywhere' else ''}",
            "sensor": sensor,
            "world_seed": seed + i,
            "dynamic": bool(dynamic),
            "lanes": lanes,
            **({"safety": True} if safety else {}),
        }
        for i in range(episodes)
    ]
    header = {"eval": "obstacles", "version": 1}
    recs = run_tasks(
        tasks,
        run_episode,
        backend=backend,
        workers=workers,
        ray_address=ray_address,
        record_file=record_file,
        header=header,
        progress=progress,
        desc=f"obstacles {sensor}{' dynamic' if dynamic else ''}",
    )
    n = len(recs)
    counts = {k: sum(r["outcome"] == k for r in recs) for k in ("success", "collision", "timeout")}
    summary = {
        "episodes": n,
        **{k: round(v / n, 4) for k, v in counts.items()},
        **{f"n_{k}": v for k, v in counts.items()},
        "sensor": sensor,
        "dynamic": bool(dynamic),
        "safety": bool(safety),
        "lanes": lanes,
        "seeds": [seed, seed + episodes - 1],
    }
    return summary, recs
