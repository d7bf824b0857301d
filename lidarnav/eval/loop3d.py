"""A simulated 3D mapping run with loop closure (paper 003 §2.1, issue 5 "3D").

A P3-DX-like robot with a VLP-16 drives a closed loop around a shelf block of a generated warehouse in the
:class:`~lidarnav.sim.simulator.Simulator`. Drifting wheel odometry (:class:`~lidarnav.sensors.proprio.WheelOdometry`,
slip noise and calibration errors) gives the initial guess of every keyframe sweep; the sweep is registered
(:func:`lidarnav.slam.icp3d.register`, point-to-plane) against a local map of the previous ``submap_size``
keyframes (paper 003: "each new scan aligned with the preceding ten"). Loop candidates are earlier keyframes
within ``loop_radius`` of the current estimate (and at least ``loop_min_separation`` keyframes back); each is
verified by ICP against a local map around the candidate (fitness and RMSE thresholds). Odometry and loop
edges go into a GTSAM ``Pose3`` graph (:class:`~lidarnav.slam.posegraph3d.PoseGraph3D`, robust loop kernel,
Levenberg–Marquardt), and the sweeps are fused into a voxel map (:class:`~lidarnav.slam.map3d.VoxelMap`)
with the optimised poses and written as PLY.

Reported: keyframe trajectory errors (RMSE of position, m; of yaw, deg; final-pose error) against ground
truth for wheel odometry, for the scan-matching front end before loop closure and after optimisation.

``run_loop3d(Loop3DConfig.fast())`` is the few-sweep version the tests run; ``Loop3DConfig()`` the fuller one
(``python -m lidarnav.eval.loop3d --out out/loop3d``).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
from scipy import ndimage

from lidarnav.errors import ConfigError, MatchError
from lidarnav.pointcloud import PointCloud
from lidarnav.robot import RobotState
from lidarnav.sensors.lidar import Lidar3D, Lidar3DConfig
from lidarnav.sensors.proprio import WheelOdometry, WheelOdometryConfig
from lidarnav.slam.map3d import VoxelMap, VoxelMapConfig, transform_points
from lidarnav.slam.posegraph3d import PoseGraph3D, PoseGraph3DConfig, relative, se2_to_T
from lidarnav.world.grid import rasterize


# ---------------------------------------------------------------------------------------------------------
# surveys: clouds of a known world from known poses
# ---------------------------------------------------------------------------------------------------------
def sweep_to_world(lidar: Lidar3D, xyz: np.ndarray, state: RobotState) -> np.ndarray:
    """Points of a static sweep (sensor frame) in the world frame."""
    o = lidar.mount.world_origin(state)
    return transform_points(se2_to_T(o[0], o[1], o[3], o[2]), xyz)


def survey_cloud(scene, poses, lidar_config: Lidar3DConfig | None = None) -> PointCloud:
    """Merge static sweeps taken at ground-truth ``poses`` ((N, 3) x, y, theta) into one world-frame cloud."""
    from lidarnav.sensors.raycast import packed_for

    cfg = lidar_config or Lidar3DConfig(n_azimuth=900, motion_distortion=False)
    lidar = Lidar3D(cfg)
    packed = packed_for(scene)
    parts = []
    for x, y, th in np.asarray(poses, float).reshape(-1, 3):
        st = RobotState(float(x), float(y), float(th))
        parts.append(sweep_to_world(lidar, lidar.read(packed, 0, st).cloud.xyz, st))
    if not parts:
        raise ConfigError("survey_cloud needs at least one pose")
    return PointCloud(np.concatenate(parts).astype(np.float32), frame="world")


def survey_poses(scene, spacing: float = 1.5, clearance: float = 0.4, resolution: float = 0.1) -> np.ndarray:
    """A grid of poses ``spacing`` m apart over the free space that has ``clearance`` to every solid."""
    free = rasterize(scene, resolution, (scene.ground_z, scene.ground_z + 2.0)).inflate(clearance)
    step = max(1, int(round(spacing / resolution)))
    iy, ix = np.nonzero(~free.data)
    keep = (iy % step == step // 2) & (ix % step == step // 2)
    if not keep.any():
        raise ConfigError("survey_poses: the scene has no free space with that clearance")
    x, y = free.cell_to_world(ix[keep], iy[keep])
    return np.column_stack([x, y, np.zeros(keep.sum())])


def occupancy_overlap(scene, rebuilt, resolution: float = 0.05, z_band=(0.1, 2.0)) -> dict[str, float]:
    """Compare two scenes rasterised on ``scene``'s bounds: IoU, exact coverage both ways (``recall``: of the
    original's occupied cells, ``precision``: of the rebuilt's) and both-way coverage with one cell of
    tolerance (``recall_1cell``, ``precision_1cell``)."""
    a = rasterize(scene, resolution, z_band).data
    b = rasterize(rebuilt, resolution, z_band, bounds=scene.bounds).data
    k = np.ones((3, 3), bool)
    ad, bd = ndimage.binary_dilation(a, k), ndimage.binary_dilation(b, k)
    inter = float((a & b).sum())
    return {
        "iou": inter / max(float((a | b).sum()), 1.0),
        "recall": inter / max(float(a.sum()), 1.0),
        "precision": inter / max(float(b.sum()), 1.0),
        "recall_1cell": float((a & bd).sum()) / max(float(a.sum()), 1.0),
        "precision_1cell": float((b & ad).sum()) / max(float(b.sum()), 1.0),
    }


def round_trip(kind: str = "warehouse", seed: int = 3, spacing: float = 1.0, **params) -> dict:
    """Generate a world, survey it with static VLP-16 sweeps from ground-truth poses, convert the merged cloud
    back with :func:`lidarnav.world.from_cloud.scene_from_cloud` and measure the occupancy overlap."""
    from lidarnav.world.from_cloud import scene_from_cloud
    from lidarnav.world.generators import generate

    scene = generate(kind, seed, **params)
    cloud = survey_cloud(scene, survey_poses(scene, spacing))
    cw = scene_from_cloud(cloud)
    return {"world": f"{kind} seed {seed}", "points": len(cloud), "solids": len(cw.scene),
            **{k: round(v, 4) for k, v in occupancy_overlap(scene, cw.scene).items()}}


# ---------------------------------------------------------------------------------------------------------
# configuration and result
# ---------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Loop3DConfig:
    """A loop run. Lengths in metres, angles in radians, speeds in m/s.

    World: ``warehouse`` generated from ``world_seed`` at ``world_size`` with one shelf block.
    Robot: ``speed`` along the loop, ``dt`` simulator step, ``laps`` times around.
    Sensors: VLP-16 with ``n_azimuth`` columns and ``lidar_noise`` range noise; wheel odometry with
    ``odom_slip_std`` slip and ``odom_wheel_base_error`` / ``odom_wheel_radius_error`` calibration errors.
    Front end: a keyframe every ``keyframe_distance`` m or ``keyframe_angle`` rad; sweeps voxel-downsampled at
    ``reg_voxel``; registered against the previous ``submap_size`` keyframes (``frontend="icp"``) or not at
    all (``frontend="odometry"``); ICP ``reg_max_distance``, ``reg_max_iterations`` and the step tolerances
    ``reg_rotation_tolerance`` / ``reg_translation_tolerance``; a registration that runs out of iterations is not
    used (the odometry guess stands) unless ``reg_accept_unconverged`` and its fitness is >= 0.9 with an RMSE
    <= ``loop_max_rmse`` (point-to-plane ICP can cycle between correspondence sets near the optimum).
    Loops: candidates within ``loop_radius`` and ``loop_min_separation`` keyframes back, at most one per
    keyframe, accepted with fitness >= ``loop_min_fitness`` and RMSE <= ``loop_max_rmse``.
    Graph: ``odom_sigmas`` / ``loop_sigmas`` (rx, ry, rz, tx, ty, tz) and the robust ``loop_kernel``.
    Map: voxel map at ``map_voxel``, points within ``map_max_range`` of the sensor.
    """

    world_seed: int = 7
    world_size: tuple[float, float] = (18.0, 13.0)
    speed: float = 0.6
    dt: float = 0.1
    laps: int = 1
    n_azimuth: int = 900
    lidar_noise: float = 0.01
    motion_distortion: bool = False
    odom_slip_std: float = 0.02
    odom_wheel_base_error: float = 0.03
    odom_wheel_radius_error: float = 0.01
    keyframe_distance: float = 0.8
    keyframe_angle: float = 0.35
    reg_voxel: float = 0.25
    reg_max_distance: float = 0.8
    reg_max_iterations: int = 30
    reg_rotation_tolerance: float = 1e-5  # rad: an ICP step smaller than this (and the translation one) converged
    reg_translation_tolerance: float = 1e-4  # m
    reg_accept_unconverged: bool = False  # use an ICP that ran out of iterations if it fits well (see below)
    submap_size: int = 10
    frontend: str = "icp"
    loop_radius: float = 3.0
    loop_min_separation: int = 12
    loop_min_fitness: float = 0.6
    loop_max_rmse: float = 0.12
    odom_sigmas: tuple[float, ...] = (0.002, 0.002, 0.01, 0.03, 0.03, 0.01)
    loop_sigmas: tuple[float, ...] = (0.005, 0.005, 0.005, 0.03, 0.03, 0.03)
    loop_kernel: str = "dcs"
    map_voxel: float = 0.1
    map_max_range: float = 15.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("speed", "dt", "keyframe_distance", "keyframe_angle", "reg_voxel", "reg_max_distance",
                     "loop_radius", "loop_max_rmse", "map_voxel", "map_max_range", "reg_rotation_tolerance",
                     "reg_translation_tolerance"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"Loop3DConfig.{name} must be a finite value > 0, got {v!r}")
        if self.frontend not in ("icp", "odometry"):
            raise ConfigError(f"Loop3DConfig.frontend must be 'icp' or 'odometry', got {self.frontend!r}")
        if self.laps < 1 or self.submap_size < 1 or self.loop_min_separation < 1 or self.reg_max_iterations < 1:
            raise ConfigError("Loop3DConfig needs laps, submap_size, loop_min_separation and reg_max_iterations >= 1")
        if not 0 <= self.loop_min_fitness <= 1:
            raise ConfigError(f"Loop3DConfig.loop_min_fitness must be in [0, 1], got {self.loop_min_fitness}")

    @classmethod
    def fast(cls, **kw) -> Loop3DConfig:
        """Few sweeps, subsampled: the test-sized run (well under 30 s on a loaded 2-core machine)."""
        base = dict(world_size=(15.0, 12.0), speed=1.0, dt=0.2, n_azimuth=450, keyframe_distance=1.5,
                    keyframe_angle=0.6, reg_voxel=0.35, reg_max_distance=1.0, submap_size=4,
                    loop_min_separation=6, map_voxel=0.2, loop_max_rmse=0.15)
        base.update(kw)
        return cls(**base)


@dataclass
class TrajectoryError:
    rmse_xy: float  # m, keyframe positions
    rmse_yaw_deg: float
    final_xy: float  # m, last keyframe
    max_xy: float

    @classmethod
    def of(cls, est: np.ndarray, gt: np.ndarray) -> TrajectoryError:
        """``est`` and ``gt``: (K, 3) x, y, yaw."""
        d = np.linalg.norm(est[:, :2] - gt[:, :2], axis=1)
        dyaw = np.degrees(np.angle(np.exp(1j * (est[:, 2] - gt[:, 2]))))
        return cls(float(np.sqrt(np.mean(d * d))), float(np.sqrt(np.mean(dyaw * dyaw))), float(d[-1]), float(d.max()))


@dataclass
class Loop3DResult:
    config: Loop3DConfig
    gt: np.ndarray  # (K, 3) ground-truth keyframe poses x, y, yaw
    odometry: np.ndarray  # (K, 3) wheel odometry
    frontend: np.ndarray  # (K, 3) scan-matching front end (before loop closure)
    optimized: np.ndarray  # (K, 3) after loop closure
    loops: list[tuple[int, int, float, float]]  # (i, j, fitness, rmse) accepted
    rejected: int
    errors: dict[str, TrajectoryError]
    voxel_map: VoxelMap
    timings: dict[str, float]
    registration_failures: int = 0
    info: dict = field(default_factory=dict)

    def summary(self) -> dict:
        return {
            "keyframes": int(self.gt.shape[0]),
            "loops": len(self.loops),
            "rejected_loop_candidates": self.rejected,
            "registration_failures": self.registration_failures,
            "errors": {k: {n: round(v, 4) for n, v in asdict(e).items()} for k, e in self.errors.items()},
            "map_voxels": len(self.voxel_map),
            "timings_s": {k: round(v, 3) for k, v in self.timings.items()},
            **self.info,
        }


# ---------------------------------------------------------------------------------------------------------
# the route: a rectangle around the first shelf, each side at the offset with the most clearance
# ---------------------------------------------------------------------------------------------------------
def loop_route(scene, robot_radius: float = 0.3, resolution: float = 0.05) -> np.ndarray:
    """Closed polyline (5, 2) around the largest shelf of a warehouse, corners first == last."""
    shelves = [s for s in scene.solids if s.material == "shelf"]
    if not shelves:
        raise ConfigError("loop_route needs a scene with shelves (a generated warehouse)")
    s = max(shelves, key=lambda s: (s.aabb()[2] - s.aabb()[0]) * (s.aabb()[3] - s.aabb()[1]))
    x0, y0, x1, y1 = s.aabb()
    grid = rasterize(scene, resolution, (scene.ground_z + 0.02, scene.ground_z + 2.0))
    dist = ndimage.distance_transform_edt(~grid.data) * resolution
    offsets = np.arange(robot_radius + 0.2, 3.0, 0.05)

    def clearance(points: np.ndarray) -> float:
        ix, iy = grid.world_to_cell(points[:, 0], points[:, 1])
        ok = grid.in_bounds(ix, iy)
        if not ok.all():
            return 0.0
        return float(dist[iy, ix].min())

    def best(side: str, span: tuple[float, float]) -> float:
        scores = []
        for d in offsets:
            along = np.linspace(span[0], span[1], 200)
            if side in ("S", "N"):
                y = y0 - d if side == "S" else y1 + d
                pts = np.column_stack([along, np.full_like(along, y)])
            else:
                x = x0 - d if side == "W" else x1 + d
                pts = np.column_stack([np.full_like(along, x), along])
            scores.append(clearance(pts))
        scores = np.asarray(scores)
        good = np.flatnonzero(scores >= min(robot_radius + 0.25, scores.max()))
        k = int(good[0]) if good.size else int(np.argmax(scores))  # the tightest lane with a fair clearance
        if scores[k] < robot_radius + 0.1:
            raise ConfigError(
                f"loop_route: no clear lane on the {side} side of the shelf (clearance {scores[k]:.2f} m)"
            )
        return float(offsets[k])

    dS = dN = dW = dE = robot_radius + 0.5
    for _ in range(3):  # each side's span depends on the offsets of the two sides beside it
        dS, dN = best("S", (x0 - dW, x1 + dE)), best("N", (x0 - dW, x1 + dE))
        dW, dE = best("W", (y0 - dS, y1 + dN)), best("E", (y0 - dS, y1 + dN))
    c = np.array([[x0 - dW, y0 - dS], [x1 + dE, y0 - dS], [x1 + dE, y1 + dN], [x0 - dW, y1 + dN]])
    route = np.vstack([c, c[:1]])
    dense = np.concatenate([np.linspace(a, b, 50) for a, b in zip(route[:-1], route[1:], strict=True)])
    if clearance(dense) < robot_radius + 0.05:
        raise ConfigError("loop_route: the rectangle around the shelf is not clear")
    return route


def _follow(pose: np.ndarray, route: np.ndarray, seg: int, lookahead: float, speed: float) -> tuple[float, float, int]:
    """Carrot following on a polyline: (v, omega, segment index)."""
    x, y, th = pose
    a, b = route[seg], route[seg + 1]
    ab = b - a
    L = float(np.linalg.norm(ab))
    u = float(np.clip(np.dot([x - a[0], y - a[1]], ab) / (L * L), 0.0, 1.0))
    if u > 0.999 or np.hypot(b[0] - x, b[1] - y) < 0.35:
        if seg + 2 < len(route):
            return _follow(pose, route, seg + 1, lookahead, speed)
    s = min(L, u * L + lookahead)
    target = a + ab / L * s
    err = math.atan2(target[1] - y, target[0] - x) - th
    err = math.atan2(math.sin(err), math.cos(err))
    v = speed * max(0.0, math.cos(err)) ** 2
    return v, float(np.clip(2.0 * err, -1.2, 1.2)), seg


def _pose_xyyaw(T: np.ndarray) -> np.ndarray:
    return np.array([T[0, 3], T[1, 3], math.atan2(T[1, 0], T[0, 0])])


# ---------------------------------------------------------------------------------------------------------
# the run
# ---------------------------------------------------------------------------------------------------------
def simulate_keyframes(cfg: Loop3DConfig):
    """Drive the loop; returns (scene, lidar, gt poses (K, 3), odometry poses (K, 3), sweeps in base frame)."""
    from lidarnav.sim.simulator import Simulator
    from lidarnav.world.generators import generate

    scene = generate("warehouse", cfg.world_seed, size=list(cfg.world_size), n_blocks=1)
    route = loop_route(scene)
    route = np.vstack([route[:-1]] * cfg.laps + [route[:1]])
    start = route[0]
    yaw0 = math.atan2(route[1, 1] - start[1], route[1, 0] - start[0])
    lidar = Lidar3D(Lidar3DConfig(n_azimuth=cfg.n_azimuth, noise_std=cfg.lidar_noise,
                                  motion_distortion=cfg.motion_distortion, seed=cfg.seed))
    odom = WheelOdometry(WheelOdometryConfig(slip_std=cfg.odom_slip_std, wheel_base_error=cfg.odom_wheel_base_error,
                                             wheel_radius_error=cfg.odom_wheel_radius_error, seed=cfg.seed + 1))
    sim = Simulator(scene, "p3dx", {}, dt=cfg.dt)
    sim.reset((float(start[0]), float(start[1]), yaw0))
    m = lidar.mount
    T_base_lidar = se2_to_T(m.x, m.y, m.yaw, m.z)
    gt, od, sweeps = [], [], []
    seg = 0
    last = None
    total = float(np.sum(np.linalg.norm(np.diff(route, axis=0), axis=1)))
    max_steps = int(3.0 * total / (cfg.speed * cfg.dt)) + 100
    travelled = 0.0
    for _ in range(max_steps):
        st = sim.state
        o = odom.read(sim.packed, 0, st).pose
        p = np.array([st.x, st.y, st.theta])
        key = last is None or (
            np.hypot(*(p[:2] - last[:2])) >= cfg.keyframe_distance
            or abs(math.atan2(math.sin(p[2] - last[2]), math.cos(p[2] - last[2]))) >= cfg.keyframe_angle
        )
        if key:
            xyz = lidar.read(sim.packed, 0, st).cloud.xyz
            sweeps.append(transform_points(T_base_lidar, xyz))
            gt.append(p)
            od.append(o.copy())
            last = p
        at_end = np.hypot(st.x - route[-1, 0], st.y - route[-1, 1]) < 0.3
        if seg == len(route) - 2 and at_end and travelled > 0.5 * total:
            break
        v, w, seg = _follow(p, route, seg, 0.8, cfg.speed)
        r = sim.step((v, w))
        travelled += abs(r.state.v) * cfg.dt
        if r.collided:
            raise MatchError(f"loop run: the robot collided at ({st.x:.2f}, {st.y:.2f}); route not clear")
    # a last keyframe where the loop closes
    st = sim.state
    sweeps.append(transform_points(T_base_lidar, lidar.read(sim.packed, 0, st).cloud.xyz))
    gt.append(np.array([st.x, st.y, st.theta]))
    od.append(odom.read(sim.packed, 0, st).pose.copy())
    return scene, lidar, np.array(gt), np.array(od), sweeps


def _downsample(xyz: np.ndarray, voxel: float) -> np.ndarray:
    from lidarnav.slam.icp3d import voxel_downsample

    return voxel_downsample(np.asarray(xyz, np.float64), voxel)


@dataclass
class BackendResult:
    """What :func:`slam_backend` returns: front-end poses ``frontend`` and optimised poses ``optimized`` as
    4 × 4 matrices (K of each), the graph, accepted loops (i, j, fitness, rmse), rejected candidates, front-end
    registration failures, the optimiser's report (None without loops) and timings (s)."""

    frontend: list
    optimized: list
    graph: PoseGraph3D
    loops: list[tuple[int, int, float, float]]
    rejected: int
    failures: int
    opt: object
    timings: dict[str, float]


def slam_backend(small: list[np.ndarray], odometry: np.ndarray, first_pose: np.ndarray, cfg: Loop3DConfig,
                 T_first: np.ndarray | None = None) -> BackendResult:
    """The mapping back end shared by this loop run and :mod:`lidarnav.eval.mapbuild`: LiDAR odometry (the
    odometry guess refined by scan-to-submap point-to-plane ICP against the previous ``submap_size`` keyframes),
    loop candidates by distance verified by ICP, a GTSAM Pose3 graph optimised when a loop was accepted.

    ``small``: the keyframe clouds used for registration (base frame); ``odometry``: (K, 3) x, y, yaw of the
    odometry guess; the first keyframe is anchored at ``first_pose`` (x, y, yaw) or the 4 × 4 ``T_first``.
    """
    from lidarnav.slam.icp3d import RegistrationConfig, register

    K = len(small)
    reg_cfg = RegistrationConfig(method="point_to_plane", max_correspondence_distance=cfg.reg_max_distance,
                                 max_iterations=cfg.reg_max_iterations, kernel="huber", kernel_scale=0.1,
                                 voxel_size=0.0, k_neighbors=10, min_fitness=0.3,
                                 translation_tolerance=cfg.reg_translation_tolerance,
                                 rotation_tolerance=cfg.reg_rotation_tolerance, compute_information=False)

    # front end: odometry guess + scan-to-submap ICP
    t1 = time.perf_counter()
    T = [se2_to_T(*first_pose) if T_first is None else np.asarray(T_first, float)]
    odT = [se2_to_T(*p) for p in odometry]
    failures = 0
    for i in range(1, K):
        guess = T[-1] @ relative(odT[i - 1], odT[i])
        if cfg.frontend == "icp":
            lo = max(0, i - cfg.submap_size)
            target = np.concatenate([transform_points(T[k], small[k]) for k in range(lo, i)])
            try:
                res = register(small[i], target, guess, reg_cfg)
                ok = res.converged and res.fitness >= 0.5
                if not ok and cfg.reg_accept_unconverged and res.iterations >= cfg.reg_max_iterations:
                    ok = res.fitness >= 0.9 and res.rmse <= cfg.loop_max_rmse
            except MatchError:
                ok = False
            if ok:
                guess = res.T
            else:
                failures += 1
        T.append(guess)
    t_front = time.perf_counter() - t1
    frontend = np.array([_pose_xyyaw(x) for x in T])

    # pose graph with odometry edges
    graph = PoseGraph3D(PoseGraph3DConfig(loop_kernel=cfg.loop_kernel))
    for k in range(K):
        graph.add_node(k, T[k])
    for k in range(1, K):
        graph.add_odometry(k - 1, k, relative(T[k - 1], T[k]), sigmas=cfg.odom_sigmas)

    # loop closure: distance candidates, ICP verification against a local map around the candidate
    t2 = time.perf_counter()
    loops: list[tuple[int, int, float, float]] = []
    rejected = 0
    loop_cfg = replace(reg_cfg, max_correspondence_distance=max(cfg.reg_max_distance, 1.0),
                       max_iterations=max(40, cfg.reg_max_iterations))
    pos = frontend[:, :2]
    for i in range(cfg.loop_min_separation, K):
        old = np.arange(0, i - cfg.loop_min_separation + 1)
        d = np.linalg.norm(pos[old] - pos[i], axis=1)
        if not (d <= cfg.loop_radius).any():
            continue
        j = int(old[np.argmin(d)])
        lo, hi = max(0, j - 2), min(i - cfg.loop_min_separation + 1, j + 3)
        target = np.concatenate([transform_points(T[k], small[k]) for k in range(lo, hi)])
        try:
            res = register(small[i], target, T[i], loop_cfg)
        except MatchError:
            rejected += 1
            continue
        if not (res.converged and res.fitness >= cfg.loop_min_fitness and res.rmse <= cfg.loop_max_rmse):
            rejected += 1
            continue
        graph.add_loop(j, i, relative(T[j], res.T), sigmas=cfg.loop_sigmas)
        loops.append((j, i, float(res.fitness), float(res.rmse)))
    t_loop = time.perf_counter() - t2

    t3 = time.perf_counter()
    opt = graph.optimize() if loops else None
    Topt = [graph.nodes[k] for k in range(K)]
    t_opt = time.perf_counter() - t3
    return BackendResult(T, Topt, graph, loops, rejected, failures, opt,
                         {"frontend": t_front, "loop_detection": t_loop, "optimize": t_opt})


def run_loop3d(config: Loop3DConfig | None = None, out_dir=None) -> Loop3DResult:
    """Run the whole loop (simulate, front end, loop closure, GTSAM, voxel map); optionally write
    ``map.ply``, ``trajectory.csv`` and ``summary.json`` into ``out_dir``."""
    cfg = config or Loop3DConfig()
    t0 = time.perf_counter()
    scene, _, gt, od, sweeps = simulate_keyframes(cfg)
    t_sim = time.perf_counter() - t0
    K = gt.shape[0]
    small = [_downsample(s, cfg.reg_voxel) for s in sweeps]
    be = slam_backend(small, od, gt[0], cfg)
    frontend = np.array([_pose_xyyaw(x) for x in be.frontend])
    optimized = np.array([_pose_xyyaw(x) for x in be.optimized])
    opt, loops, Topt = be.opt, be.loops, be.optimized

    t4 = time.perf_counter()
    vmap = VoxelMap(VoxelMapConfig(voxel_size=cfg.map_voxel, max_range=cfg.map_max_range))
    for k in range(K):
        vmap.integrate(sweeps[k], Topt[k])
    t_map = time.perf_counter() - t4

    errors = {
        "odometry": TrajectoryError.of(od, gt),
        "before_loop_closure": TrajectoryError.of(frontend, gt),
        "after_loop_closure": TrajectoryError.of(optimized, gt),
    }
    result = Loop3DResult(
        cfg, gt, od, frontend, optimized, loops, be.rejected, errors, vmap,
        {"simulate": t_sim, **be.timings, "map": t_map, "total": time.perf_counter() - t0},
        be.failures,
        {"world": f"warehouse seed {cfg.world_seed} size {list(cfg.world_size)}", "solids": len(scene),
         "graph_error": None if opt is None else [round(opt.initial_error, 3), round(opt.final_error, 3)],
         "loop_weights_min": None if opt is None or not opt.loop_weights else round(min(opt.loop_weights.values()), 3)},
    )
    if out_dir is not None:
        write_outputs(result, out_dir)
    return result


def write_outputs(result: Loop3DResult, out_dir) -> dict[str, Path]:
    """``map.ply`` (voxel centroids + counts), ``trajectory.csv`` (gt / odometry / front end / optimised),
    ``summary.json`` (errors, loops, timings, config)."""
    from lidarnav.fileio import atomic_write_text

    out = Path(out_dir)
    paths = {"map": result.voxel_map.save_ply(out / "map.ply")}
    rows = ["k,gt_x,gt_y,gt_yaw,odom_x,odom_y,odom_yaw,front_x,front_y,front_yaw,opt_x,opt_y,opt_yaw"]
    for k in range(result.gt.shape[0]):
        vals = np.concatenate([result.gt[k], result.odometry[k], result.frontend[k], result.optimized[k]])
        rows.append(f"{k}," + ",".join(f"{v:.5f}" for v in vals))
    paths["trajectory"] = atomic_write_text(out / "trajectory.csv", "\n".join(rows) + "\n")
    summary = {**result.summary(), "config": asdict(result.config)}
    paths["summary"] = atomic_write_text(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    return paths


def main(argv: list[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(description="Simulated 3D loop with GTSAM loop closure and a voxel/PLY map.")
    ap.add_argument("--out", default="out/loop3d", help="output folder (map.ply, trajectory.csv, summary.json)")
    ap.add_argument("--fast", action="store_true", help="the few-sweep test configuration")
    ap.add_argument("--frontend", choices=["icp", "odometry"], default="icp")
    ap.add_argument("--seed", type=int, default=7, help="world seed")
    ap.add_argument("--round-trip", action="store_true",
                    help="instead: survey warehouses 3 and 5 (16 x 12 m), rebuild them from the cloud, print overlap")
    a = ap.parse_args(argv)
    if a.round_trip:
        for seed in (3, 5):
            print(json.dumps(round_trip("warehouse", seed, size=[16.0, 12.0])))
        return 0
    cfg = (Loop3DConfig.fast if a.fast else Loop3DConfig)(frontend=a.frontend, world_seed=a.seed)
    res = run_loop3d(cfg, a.out)
    print(json.dumps(res.summary(), indent=2))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
