"""Paper 004's mapping (§3–4.1, Table 2, issue 22): a tracked crawler with a VLP-16 on top and a RealSense
D435i-like depth camera looking forward and down maps a generated warehouse; offline mapping time with and
without the downsampling filter, and map quality against the true world.

The paper maps with RTAB-Map (visual odometry, loop closure, graph optimisation, map) while a person drives the
robot. Ours, stage by stage:

- **Route** (replaces the teleoperation): waypoints at both ends of every aisle, visited in a serpentine and
  back to the start (so the route closes a loop and re-enters the west lane it began in); each leg is planned by
  A* on the *true* map (cost-aware, inflated by the robot's circumscribed radius) and followed by pure pursuit.
  This is privileged, like a driver who can see the warehouse; it only steers the robot: **the map comes only
  from the sensors**.
- **Recording**: the :class:`~lidarnav.sim.simulator.Simulator` with the ``crawler`` preset and its realism
  layer (track yaw slip of eq. 6, see :mod:`lidarnav.robot`); at every keyframe (``keyframe_distance`` m or
  ``keyframe_angle`` rad) a VLP-16 sweep (``n_azimuth`` columns, static sweeps: no motion distortion), a depth
  frame and the drifting wheel odometry are recorded with the ground truth.
- **Offline mapping** (timed: this is Table 2's "mapping speed"): each LiDAR sweep goes through paper 004's
  preprocessing (pass-through → statistical → conditional → **voxel downsampling** → ground line fit, the
  ``paper004`` pipeline preset; ``downsample=False`` drops the voxel stage); the depth frame is back-projected
  (every ``depth_stride``-th pixel, depths up to ``depth_max_range``), voxel-downsampled the same way, and labelled
  by the *same* ground segmentation run on the merged LiDAR + depth cloud (the line fit's ground points within
  ``ground_tolerance`` of its fitted prior plane: a new ground line may start on a pallet's top). LiDAR odometry
  (the wheel-odometry guess refined by point-to-plane ICP against the previous keyframes), loop candidates verified
  by ICP and the GTSAM Pose3 graph are :func:`lidarnav.eval.loop3d.slam_backend`; the optimised poses fuse the
  merged clouds into a 3D voxel map (PLY) and the non-ground points in the robot's height band (``obstacle_band``
  above the floor: what the robot can hit) into a log-odds 2D grid (min range per bearing, ray-traced free space),
  written as ROS map_server files. The depth camera's points put obstacles lower than the VLP-16's lowest ring near
  the robot into that grid (``map_iou_lidar_only`` is the same grid without them).
- **Quality**: the true world rasterised at the map's resolution in the same height band (cell centres);
  ``map_iou`` is the IoU of the map's occupied cells against the true occupied cells that border free space (the
  surfaces a range sensor can see; the inside of a shelf block is never observed), ``map_iou_filled`` against
  all true occupied cells, plus one-cell-tolerant precision and recall. ``ate_m``: RMSE of the optimised keyframe
  positions against ground truth (the first keyframe is anchored at the true start pose, no alignment);
  ``rot_err_deg``: RMSE of the full 3D rotation error angle.

Scenes (:data:`SCENES`, Table 2's three very different warehouses): ``small`` 16 × 12 m, one shelf block, wide
aisles, little clutter; ``medium`` 24 × 18 m, two blocks, a cross aisle, moderate pallets and clutter; ``large``
32 × 24 m, two blocks, narrow aisles, many pallets (half loaded with crates) and much clutter. ``scene=None`` uses
the generator's seeded defaults (about 27 × 20 m).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
from scipy import ndimage

from lidarnav.errors import ConfigError
from lidarnav.eval.loop3d import Loop3DConfig, TrajectoryError, slam_backend
from lidarnav.pointcloud import PointCloud
from lidarnav.robot import RobotConfig, preset
from lidarnav.sensors.base import Mount
from lidarnav.sensors.depth import DepthCamera, DepthCameraConfig
from lidarnav.sensors.lidar import Lidar3D, Lidar3DConfig
from lidarnav.sensors.proprio import WheelOdometry, WheelOdometryConfig
from lidarnav.slam.map3d import VoxelMap, VoxelMapConfig, transform_points
from lidarnav.slam.occupancy import LogOddsGrid, OccupancyConfig
from lidarnav.slam.posegraph3d import se2_to_T
from lidarnav.world.grid import rasterize

__all__ = ["SCENES", "MapBuildConfig", "MapBuildResult", "build_map", "map_quality", "mapping_route", "record"]

SCENES: dict[str, dict] = {
    "small": {"size": [16.0, 12.0], "n_blocks": 1, "aisle_width": 2.5, "shelf_depth": 1.2, "n_pallets": 5,
              "n_clutter": 2, "loaded_fraction": 0.2},
    "medium": {"size": [24.0, 18.0], "n_blocks": 2, "aisle_width": 2.3, "shelf_depth": 1.3, "n_pallets": 12,
               "n_clutter": 5, "loaded_fraction": 0.3},
    "large": {"size": [32.0, 24.0], "n_blocks": 2, "aisle_width": 2.0, "shelf_depth": 1.5, "n_pallets": 26,
              "n_clutter": 12, "loaded_fraction": 0.5},
}


@dataclass(frozen=True)
class MapBuildConfig:
    """A mapping run. Lengths in metres, angles in radians.

    World: ``world`` (only "warehouse"), ``scene`` (a :data:`SCENES` name or None), ``seed``.
    Robot: ``robot`` preset (the crawler), ``speed`` along the route, ``dt``, ``realism`` (slip, latency).
    Sensors: VLP-16 with ``n_azimuth`` columns and ``lidar_noise``; the depth camera (``depth``: on/off,
    ``depth_width`` × ``depth_height``, ``depth_stride``, points up to ``depth_max_range``).
    Mapping: ``downsample`` (the voxel filter, leaf ``voxel_leaf``), ground segmentation ``ground_tolerance``
    (vertical distance to the ground line), ``obstacle_band`` above the floor, 2D ``map_resolution``,
    3D ``map_voxel``; ``slam``: the back end's settings (:class:`~lidarnav.eval.loop3d.Loop3DConfig`'s
    key-frame, registration, loop and graph fields).
    """

    world: str = "warehouse"
    scene: str | None = "medium"
    seed: int = 0
    robot: str = "crawler"
    speed: float = 0.8
    dt: float = 0.1
    realism: bool = True
    n_azimuth: int = 900
    lidar_noise: float = 0.01
    depth: bool = True
    depth_width: int = 212
    depth_height: int = 120
    depth_stride: int = 2
    depth_max_range: float = 3.5
    downsample: bool = True
    voxel_leaf: float = 0.1
    ground_tolerance: float = 0.05
    obstacle_band: tuple[float, float] = (0.05, 0.6)
    map_resolution: float = 0.05
    map_voxel: float = 0.1
    keyframe_distance: float = 1.0
    keyframe_angle: float = 0.4
    slam: Loop3DConfig = field(default_factory=lambda: Loop3DConfig(
        submap_size=6, reg_max_distance=0.8, reg_max_iterations=50, reg_rotation_tolerance=1e-4,
        reg_translation_tolerance=5e-4, reg_accept_unconverged=True, loop_radius=2.5, loop_min_separation=15,
        loop_min_fitness=0.6, loop_max_rmse=0.12))

    def __post_init__(self) -> None:
        if self.world != "warehouse":
            raise ConfigError(f"map build: world must be 'warehouse' (the mapping route follows its aisles), "
                              f"got {self.world!r}")
        if self.scene is not None and self.scene not in SCENES:
            raise ConfigError(f"map build: scene must be one of {sorted(SCENES)} or None, got {self.scene!r}")
        for name in ("speed", "dt", "voxel_leaf", "map_resolution", "map_voxel", "keyframe_distance",
                     "keyframe_angle", "depth_max_range", "ground_tolerance"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"MapBuildConfig.{name} must be a finite value > 0, got {v!r}")
        lo, hi = self.obstacle_band
        if not 0 <= lo < hi:
            raise ConfigError(f"MapBuildConfig.obstacle_band must be (low, high) with 0 <= low < high, got "
                              f"{self.obstacle_band!r}")
        if self.depth_stride < 1 or self.n_azimuth < 1:
            raise ConfigError("MapBuildConfig: depth_stride and n_azimuth must be >= 1")

    @classmethod
    def fast(cls, **kw) -> MapBuildConfig:
        """The test-sized run: the small scene, a coarse VLP-16, a small depth image."""
        base = dict(scene="small", speed=1.0, dt=0.2, n_azimuth=360, depth_width=106, depth_height=60,
                    depth_stride=1, keyframe_distance=1.5, keyframe_angle=0.6, map_resolution=0.1, map_voxel=0.2,
                    voxel_leaf=0.2,
                    slam=Loop3DConfig(submap_size=4, reg_max_distance=1.0, reg_max_iterations=50,
                                      reg_rotation_tolerance=1e-4, reg_translation_tolerance=5e-4,
                                      reg_accept_unconverged=True, loop_radius=3.0,
                                      loop_min_separation=6, loop_min_fitness=0.5, loop_max_rmse=0.15))
        base.update(kw)
        return cls(**base)

    def to_dict(self) -> dict:
        return asdict(self)


# ---------------------------------------------------------------------------------------------------------
# the scene and the route
# ---------------------------------------------------------------------------------------------------------
def make_scene(cfg: MapBuildConfig, robot: RobotConfig):
    from lidarnav.world.generators import generate

    params = dict(SCENES[cfg.scene]) if cfg.scene else {}
    return generate("warehouse", cfg.seed, robot_radius=max(0.3, robot.inscribed_radius + 0.2), **params)


def mapping_route(scene, robot: RobotConfig, resolution: float = 0.1, spacing: float = 0.1) -> np.ndarray:
    """A dense (K, 2) route through a generated warehouse: from the start, both ends of every aisle (and points
    about 3 m apart along it) in a serpentine, then back to the start; legs by cost-aware A* on the true map
    inflated by the circumscribed radius (the route only steers the robot; the map is made from the sensors)."""
    from lidarnav.planning.astar import GridPlanner
    from lidarnav.planning.costmap import Costmap

    shelves = [s for s in scene.solids if s.material == "shelf"]
    if not shelves:
        raise ConfigError("mapping_route needs a generated warehouse (no solids of material 'shelf')")
    boxes = np.array([s.aabb() for s in shelves])  # x0, y0, x1, y1
    rows = sorted({(round(float(b[1]), 6), round(float(b[3]), 6)) for b in boxes})
    x0b, y0b, x1b, y1b = scene.bounds
    t = float(scene.meta.get("params", {}).get("wall_thickness", 0.2))
    edges = [y0b + t] + [v for r in rows for v in r] + [y1b - t]
    aisles = [0.5 * (edges[2 * k] + edges[2 * k + 1]) for k in range(len(rows) + 1)]
    xs0, xs1 = float(boxes[:, 0].min()), float(boxes[:, 2].max())
    x_w, x_e = 0.5 * (x0b + t + xs0), 0.5 * (xs1 + x1b - t)
    start = np.asarray(scene.start.center if scene.start is not None else (x_w, aisles[0]), float)
    wps = [start]
    n_mid = max(1, int((xs1 - xs0) // 3.0))
    for k, y in enumerate(aisles):
        # both ends and points every ~3 m along the aisle: A* must go through it, not around a narrow lane
        along = [(x_w, y)] + [(float(x), y) for x in np.linspace(xs0, xs1, n_mid + 1)] + [(x_e, y)]
        wps.extend(np.array(e) for e in (along if k % 2 == 0 else along[::-1]))
    wps.append(start)
    costmap = Costmap.from_scene(scene, resolution, (scene.ground_z + 0.02, scene.ground_z + robot.height + 0.1),
                                 inscribed_radius=robot.bounding_radius + 0.05, inflation_radius=1.2,
                                 cost_scaling_factor=2.0)
    planner = GridPlanner("astar", cost_aware=True, smooth=False, spacing=spacing, goal_tolerance=1.5,
                          start_tolerance=1.0)
    parts = []
    here = wps[0]
    for wp in wps[1:]:
        res = planner.plan(costmap, here, wp)
        if not res.success:
            raise ConfigError(f"mapping_route: no path from {tuple(np.round(here, 2))} to "
                              f"{tuple(np.round(wp, 2))}: {res.reason}")
        parts.append(res.path if not parts else res.path[1:])
        here = res.path[-1]
    return np.concatenate(parts)


class _Follower:
    """Pure pursuit on a dense route: lookahead point by arc length, turn in place when it is far off."""

    def __init__(self, route: np.ndarray, lookahead: float, speed: float, max_omega: float) -> None:
        self.route = route
        seg = np.linalg.norm(np.diff(route, axis=0), axis=1)
        self.s = np.concatenate([[0.0], np.cumsum(seg)])
        self.lookahead, self.speed, self.max_omega = lookahead, speed, max_omega
        self.i = 0

    def done(self, x: float, y: float) -> bool:
        return self.i >= len(self.route) - 2 and math.hypot(*(self.route[-1] - (x, y))) < 0.3

    def command(self, x: float, y: float, th: float) -> tuple[float, float]:
        hi = min(len(self.route), self.i + 40)
        d = np.hypot(self.route[self.i:hi, 0] - x, self.route[self.i:hi, 1] - y)
        self.i += int(np.argmin(d))
        j = int(np.searchsorted(self.s, self.s[self.i] + self.lookahead))
        tx, ty = self.route[min(j, len(self.route) - 1)]
        a = math.atan2(ty - y, tx - x) - th
        a = math.atan2(math.sin(a), math.cos(a))
        if abs(a) > 0.7:
            return 0.0, math.copysign(0.8 * self.max_omega, a)
        v = self.speed * max(0.25, math.cos(a))
        w = 2.0 * v * math.sin(a) / max(self.lookahead, 1e-6)
        return v, float(np.clip(w, -self.max_omega, self.max_omega))


# ---------------------------------------------------------------------------------------------------------
# recording
# ---------------------------------------------------------------------------------------------------------
@dataclass
class Recording:
    """Keyframes of a mapping drive: ground truth and wheel odometry (K, 3), LiDAR sweeps (sensor frame) and
    depth frames; the scene, the sensors, the route and the simulated time."""

    scene: object
    robot: RobotConfig
    lidar: Lidar3D
    camera: DepthCamera | None
    gt: np.ndarray
    odometry: np.ndarray
    sweeps: list
    depth: list
    route: np.ndarray
    sim_time: float


def _sensors(cfg: MapBuildConfig, robot: RobotConfig) -> tuple[Lidar3D, DepthCamera | None]:
    lx, ly, lz = robot.lidar_mount
    lidar = Lidar3D(Lidar3DConfig(n_azimuth=cfg.n_azimuth, noise_std=cfg.lidar_noise, motion_distortion=False,
                                  mount=Mount(lx, ly, lz, 0.0), seed=cfg.seed))
    if not cfg.depth:
        return lidar, None
    dc = dict(robot.extra.get("depth_camera", {})) if isinstance(robot.extra, dict) else {}
    cam = DepthCamera(DepthCameraConfig.d435i(
        width=cfg.depth_width, height=cfg.depth_height, pitch_deg=float(dc.get("pitch_deg", 20.0)),
        mount=Mount(float(dc.get("x", 0.3)), float(dc.get("y", 0.0)), float(dc.get("z", 0.35)), 0.0),
        seed=cfg.seed + 2))
    return lidar, cam


def record(cfg: MapBuildConfig) -> Recording:
    """Drive the mapping route and record the keyframes."""
    from lidarnav.sim.realism import realism_for
    from lidarnav.sim.simulator import Simulator

    robot = preset(cfg.robot)
    scene = make_scene(cfg, robot)
    route = mapping_route(scene, robot)
    lidar, cam = _sensors(cfg, robot)
    odom = WheelOdometry(WheelOdometryConfig(slip_std=0.01, wheel_base_error=0.02, wheel_radius_error=0.01,
                                             robot=robot, seed=cfg.seed + 1))
    realism = realism_for(robot.name).with_(seed=cfg.seed) if cfg.realism else None
    sim = Simulator(scene, robot, {}, dt=cfg.dt, realism=realism)
    yaw0 = math.atan2(route[min(5, len(route) - 1), 1] - route[0, 1], route[min(5, len(route) - 1), 0] - route[0, 0])
    sim.reset((float(route[0, 0]), float(route[0, 1]), yaw0))
    follow = _Follower(route, 0.7, cfg.speed, robot.max_omega)
    total = float(follow.s[-1])
    max_steps = int(4.0 * total / (cfg.speed * cfg.dt)) + 400
    gt, od, sweeps, depth = [], [], [], []
    last = None
    for _ in range(max_steps):
        st = sim.state
        o = odom.read(sim.packed, 0, st).pose
        p = np.array([st.x, st.y, st.theta])
        done = follow.done(st.x, st.y)
        if last is None or done or (
            np.hypot(*(p[:2] - last[:2])) >= cfg.keyframe_distance
            or abs(math.atan2(math.sin(p[2] - last[2]), math.cos(p[2] - last[2]))) >= cfg.keyframe_angle
        ):
            sweeps.append(lidar.read(sim.packed, 0, st).cloud.xyz)
            depth.append(cam.read(sim.packed, 0, st).depth if cam is not None else None)
            gt.append(p)
            od.append(o.copy())
            last = p
        if done:
            break
        r = sim.step(follow.command(st.x, st.y, st.theta))
        if r.collided:
            raise ConfigError(f"map build: the robot touched solid {r.contact_solid} at ({st.x:.2f}, {st.y:.2f}) "
                              f"on the mapping route")
    else:
        raise ConfigError(f"map build: the route ({total:.0f} m) was not finished in {max_steps} steps")
    return Recording(scene, robot, lidar, cam, np.array(gt), np.array(od), sweeps, depth, route, sim.state.t)


# ---------------------------------------------------------------------------------------------------------
# offline mapping
# ---------------------------------------------------------------------------------------------------------
def _preprocess_stages(cfg: MapBuildConfig, sensor_height: float):
    from lidarnav.perception.ground import GroundLineFit
    from lidarnav.perception.pipeline import PRESETS, Pipeline

    stages = [dict(s) for s in PRESETS["paper004"] if s["stage"] != "ground_linefit"]
    for s in stages:
        if s["stage"] == "voxel_grid":
            s["leaf"] = cfg.voxel_leaf
    if not cfg.downsample:
        stages = [s for s in stages if s["stage"] != "voxel_grid"]
    lidar_pipe = Pipeline.from_config(stages, "paper004-mapping")
    depth_stages = [{"stage": "remove_nonfinite"}]
    if cfg.downsample:
        depth_stages.append({"stage": "voxel_grid", "leaf": cfg.voxel_leaf})
    depth_pipe = Pipeline.from_config(depth_stages, "depth-mapping")
    ground = GroundLineFit(sensor_height=sensor_height, max_dist_to_line=cfg.ground_tolerance, r_max=40.0)
    return lidar_pipe, depth_pipe, ground


@dataclass
class MapBuildResult:
    config: MapBuildConfig
    recording: Recording
    optimized: np.ndarray  # (K, 3) x, y, yaw
    T_optimized: list
    frontend: np.ndarray
    loops: list
    voxel_map: VoxelMap
    grid: LogOddsGrid
    grid_lidar_only: LogOddsGrid
    quality: dict
    quality_lidar_only: dict
    timings: dict
    info: dict = field(default_factory=dict)

    def summary(self) -> dict:
        rec = self.recording
        err = TrajectoryError.of(self.optimized, rec.gt)
        return {
            "seconds": round(self.timings["mapping"], 3),
            "map_iou": round(self.quality["iou"], 4),
            "ate_m": round(err.rmse_xy, 4),
            "rot_err_deg": round(self.info["rot_err_deg"], 3),
            "yaw_err_deg": round(err.rmse_yaw_deg, 3),
            "map_iou_filled": round(self.quality["iou_filled"], 4),
            "precision_1cell": round(self.quality["precision_1cell"], 4),
            "recall_1cell": round(self.quality["recall_1cell"], 4),
            "map_iou_lidar_only": round(self.quality_lidar_only["iou"], 4),
            "recall_1cell_lidar_only": round(self.quality_lidar_only["recall_1cell"], 4),
            "ate_odometry_m": round(TrajectoryError.of(rec.odometry, rec.gt).rmse_xy, 4),
            "ate_before_loops_m": round(TrajectoryError.of(self.frontend, rec.gt).rmse_xy, 4),
            "downsample": self.config.downsample,
            "scene": self.config.scene,
            "seed": self.config.seed,
            "world": self.info["world"],
            "keyframes": int(rec.gt.shape[0]),
            "route_m": round(float(np.sum(np.linalg.norm(np.diff(rec.route, axis=0), axis=1))), 1),
            "loops": len(self.loops),
            "registration_failures": self.info["registration_failures"],
            "points_per_keyframe": self.info["points_per_keyframe"],
            "map_voxels": len(self.voxel_map),
            "timings_s": {k: round(v, 3) for k, v in self.timings.items()},
        }


def _xyyaw(T: np.ndarray) -> np.ndarray:
    return np.array([T[0, 3], T[1, 3], math.atan2(T[1, 0], T[0, 0])])


def _preprocess(rec: Recording, cfg: MapBuildConfig, k: int, stages, T_base_lidar: np.ndarray):
    """Keyframe ``k``: (LiDAR points for registration, merged LiDAR + depth points, their obstacles, the LiDAR's
    obstacles), all in the base frame."""
    lidar_pipe, depth_pipe, ground = stages
    lc = lidar_pipe(PointCloud(np.asarray(rec.sweeps[k], np.float32)))
    parts = [np.asarray(lc.xyz, np.float64)]
    n_l = parts[0].shape[0]
    if rec.camera is not None and rec.depth[k] is not None:
        pb = rec.camera.points(rec.depth[k], stride=cfg.depth_stride)
        pb = pb[np.hypot(pb[:, 0] - rec.camera.mount.x, pb[:, 1] - rec.camera.mount.y) <= cfg.depth_max_range]
        pl = transform_points(np.linalg.inv(T_base_lidar), pb)  # into the LiDAR frame, where the ground fit works
        dc = depth_pipe(PointCloud(pl.astype(np.float32)))
        parts.append(np.asarray(dc.xyz, np.float64))
    xyz = np.concatenate(parts)
    if xyz.shape[0]:
        # the line fit's ground, confirmed by its prior plane (a warehouse floor is flat): a new ground line may
        # start on a pallet's top (within max_start_height), a 0.12 m pallet must stay an obstacle
        is_ground, _, (pa, pb_, pc) = ground.segment(xyz)
        is_ground &= np.abs(xyz[:, 2] - (pa * xyz[:, 0] + pb_ * xyz[:, 1] + pc)) <= cfg.ground_tolerance
    else:
        is_ground = np.zeros(0, bool)
    base = transform_points(T_base_lidar, xyz)
    lo, hi = cfg.obstacle_band
    obst = ~is_ground & (base[:, 2] >= lo) & (base[:, 2] <= hi)
    return base[:n_l], base, base[obst], base[:n_l][obst[:n_l]]


def build_map(rec: Recording, cfg: MapBuildConfig) -> MapBuildResult:
    """The offline mapping of a recording (timed as ``timings["mapping"]``)."""
    lm = rec.lidar.mount
    T_base_lidar = se2_to_T(lm.x, lm.y, lm.yaw, lm.z)
    stages = _preprocess_stages(cfg, lm.z)
    K = len(rec.sweeps)
    # compile the numba kernels first (filters, ground fit, ICP): the offline mapping time is the work, not the JIT
    warm = [_preprocess(rec, cfg, k, stages, T_base_lidar) for k in range(min(K, 2))]
    if len(warm) == 2:
        slam_backend([w[0] for w in warm], rec.odometry[:2], rec.gt[0], replace(cfg.slam, loop_min_separation=1,
                                                                               loop_radius=100.0))
    t0 = time.perf_counter()
    reg, merged, obstacles, obstacles_lidar = [], [], [], []
    n_points = 0
    for k in range(K):
        r, m, o, ol = _preprocess(rec, cfg, k, stages, T_base_lidar)
        reg.append(r)
        merged.append(m)
        obstacles.append(o)
        obstacles_lidar.append(ol)
        n_points += m.shape[0]
    t_pre = time.perf_counter() - t0

    be = slam_backend(reg, rec.odometry, rec.gt[0], cfg.slam)
    Topt = be.optimized

    t4 = time.perf_counter()
    vmap = VoxelMap(VoxelMapConfig(voxel_size=cfg.map_voxel, max_range=15.0))
    for k in range(K):
        vmap.integrate(merged[k], Topt[k])
    grid = _grid(obstacles, Topt, rec.scene.bounds, cfg)
    grid_l = _grid(obstacles_lidar, Topt, rec.scene.bounds, cfg)
    t_map = time.perf_counter() - t4
    mapping = time.perf_counter() - t0

    optimized = np.array([_xyyaw(T) for T in Topt])
    frontend = np.array([_xyyaw(T) for T in be.frontend])
    rot = []
    for T, p in zip(Topt, rec.gt, strict=True):
        R = se2_to_T(*p)[:3, :3].T @ T[:3, :3]
        rot.append(math.degrees(math.acos(float(np.clip(0.5 * (np.trace(R) - 1.0), -1.0, 1.0)))))
    q = map_quality(rec.scene, grid, cfg)
    ql = map_quality(rec.scene, grid_l, cfg)
    params = rec.scene.meta.get("params", {})
    info = {
        "rot_err_deg": float(np.sqrt(np.mean(np.square(rot)))),
        "points_per_keyframe": int(round(n_points / max(K, 1))),
        "registration_failures": be.failures,
        "world": {"kind": "warehouse", "seed": cfg.seed, "scene": cfg.scene, "size": params.get("size"),
                  "n_blocks": params.get("n_blocks"), "aisle_width": round(float(params.get("aisle_width", 0)), 2),
                  "n_pallets": params.get("n_pallets"), "n_clutter": params.get("n_clutter"),
                  "solids": len(rec.scene)},
    }
    return MapBuildResult(cfg, rec, optimized, Topt, frontend, be.loops, vmap, grid, grid_l, q, ql,
                          {"simulate_wall": float("nan"), "preprocess": t_pre, **be.timings, "maps": t_map,
                           "mapping": mapping}, info)


def _grid(obstacles: list, poses: list, bounds, cfg: MapBuildConfig) -> LogOddsGrid:
    from lidarnav.perception.projection import scan_from_cloud

    g = LogOddsGrid(OccupancyConfig(resolution=cfg.map_resolution, max_range=15.0, l_occ=1.2),
                    bounds=(bounds[0] - 1.0, bounds[1] - 1.0, bounds[2] + 1.0, bounds[3] + 1.0))
    for pts, T in zip(obstacles, poses, strict=True):
        # obstacle points in the base frame of that keyframe → a 0.25° planar scan from the base origin
        scan = scan_from_cloud(PointCloud(pts.astype(np.float32)), z_band=(-1.0, 10.0), n_bins=1440,
                               fov=2 * math.pi, max_range=15.0, min_range=0.2)
        g.integrate(_xyyaw(T), scan.ranges, scan.angles, range_max=15.0)
    return g


def map_quality(scene, grid: LogOddsGrid, cfg: MapBuildConfig) -> dict[str, float]:
    """The map's occupied cells against the true world rasterised at the same resolution in the obstacle band
    (cell centres): IoU against the true cells that border free space (``iou``) and against all true occupied
    cells (``iou_filled``); one-cell-tolerant ``precision_1cell`` (map cells within one cell of a true
    occupied cell) and ``recall_1cell`` (true border cells within one cell of a map cell)."""
    lo, hi = cfg.obstacle_band
    truth = rasterize(scene, grid.resolution, (scene.ground_z + lo, scene.ground_z + hi), mode="center")
    occ = truth.data
    surface = occ & ~ndimage.binary_erosion(occ, np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], bool),
                                            border_value=1)
    iy, ix = np.mgrid[0:occ.shape[0], 0:occ.shape[1]]
    x, y = truth.cell_to_world(ix.ravel(), iy.ravel())
    cells = grid.world_to_cell(np.column_stack([x, y]))
    tri = grid.trinary()
    inside = (cells[:, 0] >= 0) & (cells[:, 1] >= 0) & (cells[:, 0] < tri.shape[1]) & (cells[:, 1] < tri.shape[0])
    m = np.zeros(cells.shape[0], bool)
    m[inside] = tri[cells[inside, 1], cells[inside, 0]] == 1
    m = m.reshape(occ.shape)
    k = np.ones((3, 3), bool)
    md, od = ndimage.binary_dilation(m, k), ndimage.binary_dilation(occ, k)
    return {
        "iou": float((m & surface).sum()) / max(float((m | surface).sum()), 1.0),
        "iou_filled": float((m & occ).sum()) / max(float((m | occ).sum()), 1.0),
        "precision_1cell": float((m & od).sum()) / max(float(m.sum()), 1.0),
        "recall_1cell": float((surface & md).sum()) / max(float(surface.sum()), 1.0),
    }


# ---------------------------------------------------------------------------------------------------------
# the whole run and its files
# ---------------------------------------------------------------------------------------------------------
def run_mapbuild(cfg: MapBuildConfig, out_dir=None, recording: Recording | None = None) -> MapBuildResult:
    """Record (unless ``recording`` is given) and map; write the files into ``out_dir`` when given."""
    t0 = time.perf_counter()
    rec = recording if recording is not None else record(cfg)
    t_sim = time.perf_counter() - t0
    res = build_map(rec, cfg)
    res.timings["simulate_wall"] = t_sim if recording is None else 0.0
    if out_dir is not None:
        write_outputs(res, out_dir)
    return res


def write_outputs(res: MapBuildResult, out_dir) -> dict[str, Path]:
    """``map.ply`` (3D voxel map), ``map.yaml`` + ``map.pgm`` (ROS map_server), ``map.png`` (with the
    trajectory), ``trajectory.csv`` (gt / odometry / optimised keyframes), ``summary.json``."""
    from lidarnav.fileio import atomic_write_text

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rec = res.recording
    paths = {"ply": res.voxel_map.save_ply(out / "map.ply")}
    paths["yaml"], paths["pgm"] = res.grid.save_ros_map(out / "map.yaml")
    paths["png"] = res.grid.save_png(out / "map.png", trajectory=res.optimized[:, :2])
    rows = ["k,gt_x,gt_y,gt_yaw,odom_x,odom_y,odom_yaw,opt_x,opt_y,opt_yaw"]
    for k in range(rec.gt.shape[0]):
        vals = np.concatenate([rec.gt[k], rec.odometry[k], res.optimized[k]])
        rows.append(f"{k}," + ",".join(f"{v:.5f}" for v in vals))
    paths["trajectory"] = atomic_write_text(out / "trajectory.csv", "\n".join(rows) + "\n")
    summary = {**res.summary(), "config": res.config.to_dict()}
    paths["summary"] = atomic_write_text(out / "summary.json", json.dumps(summary, indent=2, default=str) + "\n")
    return paths


def config_for(world: str = "warehouse", seed: int = 0, scene: str | None = "medium", downsample: bool = True,
               fast: bool = False) -> MapBuildConfig:
    base = MapBuildConfig.fast() if fast else MapBuildConfig()
    return replace(base, world=world, seed=seed, scene=scene if scene != "default" else None,
                   downsample=downsample)
