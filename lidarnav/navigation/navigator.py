"""The Navigator: localisation source + global planner + local controller, run in the simulator.

Each control step (``control_period`` = the simulator's dt) the controller gets an :class:`Observation`
(pose estimate, measured twist, the latest 2D scan, the current global path) and returns a Command.
The global path is re-planned every ``replan_period`` seconds from the pose estimate on the robot's own
costmap (``map``): ``"sensed"`` (default) — built from its scans only (obstacle layer with ray-traced clearing,
unknown space plannable, :mod:`lidarnav.navigation.costmap_layers`); ``"given"`` — a map the task provides
(``static_map``) as the static layer with the sensed obstacles on top; ``"true"`` — the privileged map of the
true world (experts and oracles only, ``--privileged-map``: no real robot has it).
A goal is reached within ``xy_goal_tolerance`` (and
``yaw_goal_tolerance`` when the goal has a yaw) and, with ``stopped_goal_check`` (Nav2's stopped goal
checker), only once the robot is at rest (``trans_stopped_velocity``, ``rot_stopped_velocity``).
Progress is checked along the global path: without ``progress_distance`` less still to drive in
``progress_timeout`` seconds the recoveries run in order — rotate in place, back up, clear the costmap
around the robot and re-plan — at most ``max_recoveries`` times. A re-plan that adopts a longer way round
(a detour) restarts the measure on the new path, so a robot driving a detour is not taken for a stuck one.
A start inside the inflation zone is handled by planning from the nearest free cell (``start_tolerance``) and
letting the controller drive out of it, not by failing.

Localisation (:mod:`lidarnav.navigation.localization`): "scan_matching" (default: the wheel odometry corrected
by PL-ICP matches of each scan against the last keyframe scan), "odometry" (wheel odometry, drifting),
"map_matching" (scan-to-map matching on the given map's likelihood field, :mod:`lidarnav.navigation.map_localization`;
needs ``map="given"``; a lost localisation — ``lost_scans`` scans in a row below ``lost_score`` — stops the robot
and ends the run with reason "localisation lost ...") or "ground_truth" (an oracle).
3D obstacles: ``lidar3d`` adds a VLP-16 sweep to the voxel layer and the controller's scan; ``ground_segmentation``
removes the ground from it (and from the ``depth_camera``'s points) by the line fit
(:mod:`lidarnav.navigation.obstacles3d`) instead of a height threshold alone.
The navigator decides on its estimate; the result is judged on the true pose:
``success`` needs the true position within ``xy_goal_tolerance`` of the goal when the navigator stops, and a
collision is the true footprint touching the true world. ``end_on_true_goal`` ends the run when the true pose
enters the goal circle (the BARN rule, judged from outside the robot). ``realism`` runs the simulator with the
realism layer (:mod:`lidarnav.sim.realism`: latency, scan delay, motor lag, slip, odometry noise).

``time_limit`` None: the limit follows the route — 30 s + 3 × (first planned route length) / ``max_vel_x`` of
the controller (or the robot's top speed), at least 60 s.
"""

from __future__ import annotations

import math
import time

import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.navigation.costmap_layers import SensedMap, SensedMapConfig
from lidarnav.navigation.localization import Localizer
from lidarnav.navigation.map_localization import MapLocalizer
from lidarnav.navigation.nav_config import (  # noqa: E402,F401  (re-exported: the public names)
    MAP_SOURCES,
    NAV_LOCALIZATION_MODES,
    NavigatorConfig,
    NavResult,
)
from lidarnav.perception.scan_filter import filter_scan
from lidarnav.planning.astar import GridPlanner
from lidarnav.planning.base import Goal, Observation, make_controller
from lidarnav.planning.costmap import Costmap
from lidarnav.robot import Command, RobotConfig, RobotState, preset
from lidarnav.sensors import Lidar2D, Mount, WheelOdometry
from lidarnav.sensors.proprio import WheelOdometryConfig
from lidarnav.sensors.raycast import clearance
from lidarnav.sim.faults import fault as get_fault
from lidarnav.sim.realism import RealismConfig, realism_config
from lidarnav.sim.simulator import Simulator
from lidarnav.world.grid import OccupancyGrid


class Navigator:
    """``Navigator(scene, robot, config, seed, static_map=None)``; ``run(start, goal)`` drives one mission.

    ``scene`` is the true world: the simulator moves the robot and judges collisions in it; the robot's map
    comes from ``config.map`` (the true scene only with ``map="true"``). ``static_map``: the
    :class:`OccupancyGrid` a task gives (``map="given"``), resolution ``costmap_resolution``."""

    def __init__(
        self,
        scene,
        robot: RobotConfig | str = "p3dx",
        config: NavigatorConfig | None = None,
        seed: int = 0,
        static_map: OccupancyGrid | None = None,
        static_unknown: np.ndarray | None = None,
    ) -> None:
        self.config = c = config or NavigatorConfig()
        self.fault = f = get_fault(c.fault)
        self.scene = scene = f.world(scene, seed)
        self.robot = preset(robot) if isinstance(robot, str) else robot
        r = self.robot
        if c.map == "given" and static_map is None:
            raise ConfigError('map="given" needs the static_map the task provides')
        self.realism: RealismConfig | None = None
        if c.realism:
            self.realism = realism_config(r.name, f.realism_params(c.realism_params), seed + 2)
        self.lidar = Lidar2D(
            fov=c.lidar_fov,
            n_beams=c.lidar_beams,
            max_range=c.lidar_range,
            min_range=c.lidar_min_range,
            noise_std=c.lidar_noise,
            mount=Mount(r.lidar_mount[0], r.lidar_mount[1], c.lidar_height, 0.0),
            seed=seed,
        )
        self.lidar.set_faults(f.lidar)
        slip = self.realism.odometry_noise if self.realism is not None else c.odometry_slip
        self.odom = WheelOdometry(
            WheelOdometryConfig(slip_std=slip, robot=r, seed=seed + 1, wheel_radius_error=f.odometry_scale),
            faults=f.odometry,
        )
        sensors = {"scan": self.lidar, "odom": self.odom}
        self.lidar3d = None
        if c.lidar3d:
            from lidarnav.sensors.lidar import Lidar3D, Lidar3DConfig

            l3 = {"noise_std": 0.01, **c.lidar3d_params}
            self.lidar3d = Lidar3D(
                Lidar3DConfig(mount=Mount(r.lidar_mount[0], r.lidar_mount[1], r.lidar_mount[2], 0.0), seed=seed + 3,
                              **l3),
                faults=f.lidar,
            )
            sensors["cloud"] = self.lidar3d
        elif c.safety and c.safety_cloud:  # the same VLP-16, read for the monitor only
            from lidarnav.sensors.lidar import Lidar3D, Lidar3DConfig

            self.lidar3d = Lidar3D(
                Lidar3DConfig(mount=Mount(r.lidar_mount[0], r.lidar_mount[1], r.lidar_mount[2], 0.0), seed=seed + 3,
                              **{"noise_std": 0.01, **c.lidar3d_params}),
                faults=f.lidar,
            )
            sensors["safety_cloud"] = self.lidar3d
        self.camera = None
        if c.depth_camera:
            from lidarnav.sensors.depth import DepthCamera, DepthCameraConfig

            dc = dict(r.extra.get("depth_camera", {})) if isinstance(r.extra, dict) else {}
            dp = {"pitch_deg": float(dc.get("pitch_deg", 20.0)), **c.depth_params}
            self.camera = DepthCamera(DepthCameraConfig.d435i(
                mount=Mount(float(dc.get("x", 0.3)), float(dc.get("y", 0.0)), float(dc.get("z", 0.35)), 0.0),
                seed=seed + 4, **dp))
            sensors["depth"] = self.camera
        self.obstacles3d = None
        if c.lidar3d and (c.ground_segmentation or c.depth_camera):
            from lidarnav.navigation.obstacles3d import Obstacles3D

            self.obstacles3d = Obstacles3D(self.lidar3d.mount, (c.obstacle_band_low, r.height), camera=self.camera,
                                           ground_tolerance=c.ground_tolerance, depth_stride=c.depth_stride,
                                           depth_max_range=c.depth_max_range)
        self._obstacle_points = None
        self.pantilt = None
        if c.pantilt:
            from lidarnav.navigation.landmark_aim import scene_landmarks
            from lidarnav.navigation.pantilt_mapping import PanTiltMapper
            from lidarnav.sensors import PanTiltCamera

            # the landmark list is the robot's surveyed map of the poles (given, as a real robot's would be)
            self.pantilt = PanTiltMapper(PanTiltCamera(), scene_landmarks(scene), config=c.pantilt_params,
                                         seed=seed + 5)  # fmt: skip
        self._goal_xy: tuple[float, float] | None = None
        self.sim = Simulator(scene, r, sensors, dt=c.dt, goal_tolerance=0.0, realism=self.realism, actuator=f.actuator)
        self.monitor = None
        if c.safety:
            from lidarnav.navigation.safety import CollisionMonitor

            # the navigator has recoveries of its own (they pass the monitor too): no monitor back-up unless asked
            self.monitor = CollisionMonitor(r, {"recovery_after": 0.0, **c.safety_params})
        band = (scene.ground_z + 0.02, scene.ground_z + r.height)
        # the inscribed band of the global costmap: the robot's inscribed radius, or plan_radius when set (a
        # rectangular robot driven by a circular-footprint controller plans with its bounding radius)
        self._plan_robot = r if c.plan_radius is None else float(c.plan_radius)
        self._plan_inscribed = r.inscribed_radius if c.plan_radius is None else float(c.plan_radius)
        self._static_map = static_map
        self._static_unknown = static_unknown
        self._true_costmap: Costmap | None = None
        if c.map == "true":
            # privileged: every obstacle of the true world, seen or not (experts and oracles only)
            self._true_costmap = Costmap.from_scene(
                scene,
                c.costmap_resolution,
                band,
                self._plan_robot,
                inflation_radius=c.inflation_radius,
                cost_scaling_factor=c.cost_scaling_factor,
            )
        self.sensed: SensedMap | None = None
        self.costmap: Costmap | None = self._true_costmap
        self.planner = GridPlanner(c.planner, start_tolerance=c.start_tolerance, goal_tolerance=c.goal_tolerance_plan)
        self.controller = make_controller(c.controller, robot=r, **c.controller_params)
        self._band = band
        if c.localization == "map_matching":
            self.localizer = MapLocalizer(static_map, c.map_match)
        else:
            m3 = self.lidar3d.mount if self.lidar3d is not None else None
            self.localizer = Localizer(c.localization, c.keyframe_distance, c.keyframe_angle,
                                       lidar_mount=None if m3 is None else (m3.x, m3.y, m3.z, m3.yaw))
        self.match_stats: dict = {}
        self._last_scan = None
        self._limit = float(c.time_limit or 0.0)  # the run's time limit (route-based when time_limit is None)
        self._motion_start: float | None = None
        self._collision_speed = 0.0
        self._scan_t = -math.inf
        self._sweep_t = -math.inf
        self._target: tuple[float, float] | None = None  # a frontier the navigator heads for instead of the goal
        # the judge's hooks, called as observer(nav, reset) after every sensing step (coverage, detection scores,
        # the pan-tilt aimer): they read the navigator; nothing they return flows back into the drive
        self.observers: list = []

    # -- pieces ---------------------------------------------------------------------------------
    @property
    def plan_inscribed_radius(self) -> float:
        """The inscribed band of the global costmap (m)."""
        return self._plan_inscribed

    def pose_estimate(self) -> tuple[float, float, float]:
        return self.localizer.pose

    def _scan_base_points(self, scan) -> np.ndarray:
        from lidarnav.planning.dwa import scan_points_base

        m = self.lidar.mount
        return scan_points_base(scan, (m.x, m.y, m.yaw))

    @property
    def current_frontier(self) -> tuple[float, float] | None:
        """The frontier the navigator heads for now instead of the goal (None: the goal itself)."""
        return self._target

    def sense(self, scan, reset: bool = False, cloud=None, depth=None) -> None:
        """Localise with this step's odometry and scan, then put the scan (and the 3D sweep ``cloud``, the depth
        frame ``depth``) into the robot's map at the pose estimated for the scan's time stamp; then the
        ``observers``."""
        self._sense(scan, reset, cloud, depth)
        if self.pantilt is not None:
            self.pantilt.step(self, self.current_frontier or self._goal_xy)
        for observer in self.observers:
            observer(self, reset)

    def _sense(self, scan, reset: bool, cloud, depth) -> None:
        st = self.sim.state
        if self.config.scan_median > 1:
            scan = filter_scan(scan, self.config.scan_median)
        odom_pose = self.odom.pose if self.odom.pose is not None else st.pose()
        ts = float(getattr(scan, "t", st.t))
        # a scan whose stamp has not advanced (a frozen driver repeats its last message) is not new information
        fresh = reset or ts > self._scan_t
        self._scan_t = ts if fresh else self._scan_t
        matching = self.config.localization in ("scan_matching", "map_matching")
        pts = self._scan_base_points(scan) if matching and fresh else None
        # only the ground-truth oracle is handed the true pose; every other mode estimates it
        oracle = (st.x, st.y, st.theta) if self.config.localization == "ground_truth" else None
        sweep, sweep_t = None, None
        if self.config.localization == "lidar_odometry" and cloud is not None:
            sweep_t = float(getattr(cloud, "t", ts))
            if reset or sweep_t > self._sweep_t:  # a frozen LiDAR repeats its sweep: not new information
                self._sweep_t, sweep = sweep_t, cloud.cloud  # with per-point times: deskewed
        if reset:
            self.localizer.reset(st.t, odom_pose, oracle, pts, ts)
            if sweep is not None:
                self.localizer.update(st.t, odom_pose, None, ts, sweep=sweep, sweep_t=sweep_t)
        elif sweep is not None:  # lidar_odometry (the Localizer); MapLocalizer takes no sweeps
            self.localizer.update(st.t, odom_pose, pts, ts, oracle_pose=oracle, sweep=sweep, sweep_t=sweep_t)
        else:
            self.localizer.update(st.t, odom_pose, pts, ts, oracle_pose=oracle)
        self.match_stats = dict(self.localizer.stats)
        self._obstacle_points = None
        no_mark = None
        if self.obstacles3d is not None and (cloud is not None or depth is not None):
            no_mark, self._obstacle_points = self.obstacles3d.process(cloud, depth)
        self._last_scan = scan if cloud is None else self._merge_cloud(scan, cloud)
        if self.sensed is None or not fresh:
            return
        # the pose the scan was taken from (estimated; the oracle's is the simulator's past true pose)
        sp = self.sim.state_at(ts) if self.config.localization == "ground_truth" else RobotState(
            *self.localizer.pose_at(ts))
        x, y, _, yaw = self.lidar.mount.world_origin(sp)
        self.sensed.update((x, y, yaw), scan.ranges, scan.angles, scan.range_min, scan.range_max)
        if cloud is not None:
            m3 = self.lidar3d.mount
            x, y, _, yaw = m3.world_origin(sp)
            self.sensed.update_cloud((x, y, yaw), m3.z, cloud.range_image, cloud.elevations, cloud.azimuths,
                                     (self.config.obstacle_band_low, self.robot.height),
                                     max_range=self.sensed.config.obstacle_range, no_mark=no_mark)
        if depth is not None and self.camera is not None and self._obstacle_points is not None:
            # the camera's rays clear what they pass through, then its obstacles are marked (the 3D sweep's own are
            # marked by its rays above)
            c, s = math.cos(sp.theta), math.sin(sp.theta)
            band = (self.config.obstacle_band_low, self.robot.height)
            r = self.obstacles3d.camera_returns[:: self.config.depth_clear_every]
            if len(r):
                cm = self.camera.mount
                origin = (sp.x + c * cm.x - s * cm.y, sp.y + s * cm.x + c * cm.y, cm.z)
                ends = np.stack([sp.x + c * r[:, 0] - s * r[:, 1], sp.y + s * r[:, 0] + c * r[:, 1], r[:, 2]], 1)
                self.sensed.clear_rays(origin, ends, band)
            p = self.obstacles3d.camera_points
            wxyz = np.stack([sp.x + c * p[:, 0] - s * p[:, 1], sp.y + s * p[:, 0] + c * p[:, 1], p[:, 2]], 1)
            self.sensed.mark_points(wxyz, (self.config.obstacle_band_low, self.robot.height))
        pe = self.localizer.pose
        self.sensed.clear_footprint(pe[0], pe[1])

    def _merge_cloud(self, scan, cloud):
        """The controller's scan: each planar beam's range, or the nearest 3D return in the robot's height band
        within half a beam spacing of its bearing when that is closer (pointcloud_to_laserscan, merged)."""
        import dataclasses

        m3 = self.lidar3d.mount
        m2 = self.lidar.mount
        if self._obstacle_points is not None:
            # ground removed by the line fit (obstacles3d): base-frame non-ground points in the band, and the voxel
            # layer's obstacles around the robot (what the 3D sensors saw there before: a pallet now in the VLP-16's
            # blind zone and out of the camera's view stays in the local planner's picture)
            ob = self._obstacle_points[:, :2]
            mem = self.config.voxel_memory
            if mem > 0 and self.sensed is not None:
                x, y, th = self.localizer.pose
                wv = self.sensed.voxel_obstacles_near(x, y, mem)
                if len(wv):
                    c, s = math.cos(th), math.sin(th)
                    dx, dy = wv[:, 0] - x, wv[:, 1] - y
                    ob = np.concatenate([ob, np.stack([c * dx + s * dy, -s * dx + c * dy], 1)])
            if not len(ob):
                return scan
            px, py = ob[:, 0] - m2.x, ob[:, 1] - m2.y
        else:
            xyz = cloud.cloud.xyz
            z = xyz[:, 2] + m3.z
            band = (z >= self.config.obstacle_band_low) & (z <= self.robot.height)
            if not band.any():
                return scan
            px = xyz[band, 0] * math.cos(m3.yaw) - xyz[band, 1] * math.sin(m3.yaw) + m3.x - m2.x
            py = xyz[band, 0] * math.sin(m3.yaw) + xyz[band, 1] * math.cos(m3.yaw) + m3.y - m2.y
        ang = np.asarray(scan.angles, dtype=np.float64)
        da = float(np.median(np.diff(ang))) if len(ang) > 1 else 2 * math.pi
        bear = (np.arctan2(py, px) - m2.yaw - ang[0] + 0.5 * da) % (2 * math.pi)
        idx = np.floor(bear / da).astype(np.int64)
        ok = (idx >= 0) & (idx < len(ang))
        if not ok.any():
            return scan
        rng = np.hypot(px, py)[ok]
        out = np.asarray(scan.ranges, dtype=np.float32).copy()
        out = np.where(np.isnan(out), np.float32(np.inf), out)
        np.minimum.at(out, idx[ok], rng.astype(np.float32))
        return dataclasses.replace(scan, ranges=out)

    def _new_map(self, start, goal: Goal) -> None:
        c = self.config
        if c.map == "true":
            self.costmap = self._true_costmap
            self.sensed = None
            return
        xs = (start[0], goal.x)
        ys = (start[1], goal.y)
        self.sensed = SensedMap(
            SensedMapConfig(**{"resolution": c.costmap_resolution, **c.sensed_map}),
            inscribed_radius=self._plan_inscribed,
            inflation_radius=c.inflation_radius,
            cost_scaling_factor=c.cost_scaling_factor,
            static=self._static_map if c.map == "given" else None,
            static_unknown=self._static_unknown if c.map == "given" else None,
            bounds=(min(xs), min(ys), max(xs), max(ys)),
        )

    def _current_costmap(self) -> Costmap:
        if self.sensed is not None:
            self.costmap = self.sensed.costmap()
        return self.costmap

    def clearance_now(self) -> float:
        """The true clearance (a metric for the judge, not the robot's knowledge)."""
        st = self.sim.state
        d = clearance(self.sim.packed.arrays, 0, st.x, st.y, self._band[0], self._band[1], 5.0)
        return float(d - self.robot.bounding_radius)

    def plan(self, start_xy, goal: Goal):
        return self.planner.plan(self._current_costmap(), start_xy, (goal.x, goal.y))

    def _max_speed(self) -> float:
        v = self.config.controller_params.get("max_vel_x", self.robot.max_v)
        return max(float(v), 0.05)

    # -- the mission ----------------------------------------------------------------------------
    def run(self, start, goal: Goal, frames: list | None = None, frame_every: int = 5) -> NavResult:
        c = self.config
        wall0 = time.perf_counter()
        obs = self.sim.reset(start, (goal.x, goal.y))
        self._goal_xy = (goal.x, goal.y)
        if self.pantilt is not None:
            self.pantilt.reset()
        start_xy = (self.sim.state.x, self.sim.state.y)
        self._new_map(start_xy, goal)
        self.sense(obs["scan"], reset=True, cloud=obs.get("cloud"), depth=obs.get("depth"))
        self.controller.reset()
        self._collision_speed = 0.0
        if self.monitor is not None:
            self.monitor.reset()
        res = self.plan(self.pose_estimate()[:2], goal)
        plan_ms = [res.time_ms]
        replans = 1
        if c.time_limit is not None:
            limit = float(c.time_limit)
        else:
            route = float(np.sum(np.hypot(*np.diff(res.path, axis=0).T))) if res.success else 0.0
            limit = max(60.0, 30.0 + 3.0 * route / self._max_speed())
        self._limit = limit
        self._motion_start = None
        if not res.success:
            return self._result(False, f"no path: {res.reason}", goal, 0, replans, plan_ms, [], wall0, None)
        path = res.path
        last_plan_t = 0.0
        best_dist = math.inf
        best_t = 0.0
        recoveries = 0
        ctrl_ms: list[float] = []
        min_clear = self.clearance_now()
        recovery: list[Command] = []
        reason = "time limit"
        success = False
        k = 0
        # the controller sees the Navigator's tolerances (one source of truth), a little tighter so that it
        # does not stop just outside them
        ctrl_goal = Goal(
            goal.x,
            goal.y,
            goal.yaw,
            xy_tolerance=0.8 * c.xy_goal_tolerance,
            yaw_tolerance=0.8 * c.yaw_goal_tolerance if goal.yaw is not None else math.pi,
        )
        while self.sim.state.t < limit - 1e-9:
            pose = self.pose_estimate()
            if getattr(self.localizer, "lost", False):
                reason = self._stop_lost()
                break
            st = self.sim.state
            t = st.t
            if self._motion_start is None and math.hypot(st.x - start_xy[0], st.y - start_xy[1]) >= (
                c.motion_start_distance
            ):
                self._motion_start = t
            if c.end_on_true_goal and math.hypot(goal.x - st.x, goal.y - st.y) <= c.xy_goal_tolerance:
                success, reason = True, "goal reached"
                break
            d_goal = math.hypot(goal.x - pose[0], goal.y - pose[1])
            yaw_err = None if goal.yaw is None else abs((pose[2] - goal.yaw + math.pi) % (2 * math.pi) - math.pi)
            if not c.end_on_true_goal and d_goal <= c.xy_goal_tolerance and (
                yaw_err is None or yaw_err <= c.yaw_goal_tolerance
            ):
                # the robot believes it has arrived (its wheels report rest); the judge checks the true pose
                ov, ow = self._measured_twist(obs)
                if not c.stopped_goal_check or (
                    abs(ov) <= c.trans_stopped_velocity and abs(ow) <= c.rot_stopped_velocity
                ):
                    success, reason = self._judge_arrival(goal)
                    break
            # progress is measured along the global path (distance still to drive), not in a straight line:
            # in a U-shaped corridor the straight-line distance grows while the robot does the right thing
            to_go = _remaining(path, pose) if path is not None else d_goal
            if to_go < best_dist - c.progress_distance:
                best_dist, best_t = to_go, t
            if not recovery and t - best_t > c.progress_timeout and d_goal > c.xy_goal_tolerance:
                if recoveries >= c.max_recoveries:
                    reason = "no progress after all recoveries"
                    break
                recovery = self._recovery_sequence(recoveries)
                recoveries += 1
                best_t = t
                if recoveries % 3 == 0:  # third stage: clear the costmap around the robot and re-plan
                    self._clear_costmap(pose)
                    last_plan_t = -math.inf
            if t - last_plan_t >= c.replan_period - 1e-9:
                r2 = self.plan(pose[:2], goal)
                plan_ms.append(r2.time_ms)
                replans += 1
                last_plan_t = t
                if r2.success:
                    path = r2.path
                    # a detour (the new path is longer than the best distance still to drive) restarts the
                    # progress measure on it: driving a longer way round an obstacle that appeared is progress
                    detour = _remaining(path, pose)
                    if math.isfinite(detour) and detour > best_dist:
                        best_dist = detour
            if recovery:
                cmd = recovery.pop(0)
            else:
                scan = self._last_scan
                o = Observation(
                    t=t,
                    pose=pose,
                    twist=self._measured_twist(obs),
                    scan=scan,
                    scan_age=max(0.0, t - float(getattr(scan, "t", t))),
                    lidar_mount=(self.lidar.mount.x, self.lidar.mount.y, self.lidar.mount.yaw),
                    path=path,
                )
                t0 = time.perf_counter()
                cmd = self.controller.act(o, ctrl_goal)
                ctrl_ms.append((time.perf_counter() - t0) * 1e3)
            if self.monitor is not None:
                cmd = self._guard(t, cmd, obs)
            v_before = self.sim.state.v
            step = self.sim.step(cmd)
            obs = step.observation
            self.sense(obs["scan"], cloud=obs.get("cloud"), depth=obs.get("depth"))
            min_clear = min(min_clear, self.clearance_now())
            if frames is not None and k % frame_every == 0:
                from lidarnav.sim.render import render_episode_frame

                frames.append(render_episode_frame(self.sim, obs["scan"]))
            k += 1
            if step.collided:
                reason = "collision"
                self._collision_speed = abs(v_before)
                break
        return self._result(success, reason, goal, recoveries, replans, plan_ms, ctrl_ms, wall0, path, min_clear)

    def _stop_lost(self) -> str:
        """The localisation is lost: brake to rest (zero commands, at most 3 s) and say why."""
        loc = self.localizer
        for _ in range(int(math.ceil(3.0 / self.config.dt))):
            if abs(self.sim.state.v) < 1e-3 and abs(self.sim.state.omega) < 1e-3:
                break
            if self.sim.step(Command(0.0, 0.0)).collided:
                break
        return (f"localisation lost: match score {loc.score:.2f} < {loc.cfg.lost_score:.2f} for "
                f"{loc.cfg.lost_scans} scans; robot stopped")

    def _guard(self, t: float, cmd: Command, obs) -> Command:
        """The collision monitor's verdict on ``cmd`` from the raw scan (and 3D sweep) of this step."""
        m = self.lidar.mount
        m3 = self.lidar3d.mount if self.lidar3d is not None else None
        cloud = obs.get("cloud") if self.config.lidar3d else obs.get("safety_cloud")
        src = self.monitor.sources(obs.get("scan"), (m.x, m.y, m.yaw), cloud, m3)
        # the point memory's frame: the robot's LiDAR odometry where it has one (wheel slip does not move it),
        # else the wheel odometry's
        frame = self.odom.pose
        if self.config.localization == "scan_matching":
            frame = tuple(float(v) for v in self.localizer.pose)
        return self.monitor.filter(t, cmd, src, self._measured_twist(obs), frame, self.odom.pose)

    def _measured_twist(self, obs) -> tuple[float, float]:
        """The twist the robot measures (wheel odometry's; the true one under ground-truth localisation)."""
        od = obs.get("odom") if isinstance(obs, dict) else None
        if self.config.localization == "ground_truth" or od is None:
            return (self.sim.state.v, self.sim.state.omega)
        return (float(od.twist[0]), float(od.twist[1]))

    def _judge_arrival(self, goal: Goal) -> tuple[bool, str]:
        st = self.sim.state
        c = self.config
        err = math.hypot(goal.x - st.x, goal.y - st.y)
        yaw_ok = goal.yaw is None or abs((st.theta - goal.yaw + math.pi) % (2 * math.pi) - math.pi) <= (
            c.yaw_goal_tolerance
        )
        if err <= c.xy_goal_tolerance and yaw_ok:
            return True, "goal reached"
        return False, f"stopped off the goal (true error {err:.2f} m)"

    def _clear_costmap(self, pose) -> None:
        if self.sensed is not None:
            # with the 3D obstacle pipeline the voxel layer is kept: what lies in the blind zone would be forgotten
            self.sensed.clear_around(pose[0], pose[1], 1.5, keep_voxels=self.obstacles3d is not None)
        else:
            c = self.config
            self.costmap = Costmap.from_scene(
                self.scene,
                c.costmap_resolution,
                self._band,
                self._plan_robot,
                inflation_radius=max(0.05, c.inflation_radius * 0.5),
                cost_scaling_factor=c.cost_scaling_factor,
            )

    def _recovery_sequence(self, n: int) -> list[Command]:
        """Stage n % 3: 0 rotate in place (about half a turn), 1 back up 0.3 m when the scan shows the space
        behind is free (else rotate the other way), 2 rotate the other way (and the caller clears the
        costmap and re-plans)."""
        r = self.robot
        dt = self.config.dt
        w = min(1.0, r.max_omega)
        if n % 3 == 1 and r.min_v < 0 and self._rear_clear(0.3 + 0.15):
            v = max(-0.2, r.min_v)
            return [Command(v, 0.0)] * int(math.ceil(0.3 / abs(v) / dt))
        sign = 1.0 if n % 3 == 0 else -1.0
        return [Command(0.0, sign * w)] * int(math.ceil(math.pi / w / dt))

    def _rear_clear(self, distance: float) -> bool:
        """Nothing in the strip behind the robot (its width, ``distance`` beyond its back): no return of the
        last scan there, and, where the scanner does not cover the rear (a 270° scanner), no obstacle cell of
        the robot's own map there (it saw that space when it drove through it; unknown cells count as blocked)."""
        scan = self._last_scan
        if scan is None:
            return False
        pts = scan.points()
        m = self.lidar.mount
        half = self.robot.bounding_radius + 0.05
        if len(pts):
            bx = m.x + math.cos(m.yaw) * pts[:, 0] - math.sin(m.yaw) * pts[:, 1]
            by = m.y + math.sin(m.yaw) * pts[:, 0] + math.cos(m.yaw) * pts[:, 1]
            behind = (bx < 0) & (bx > -(half + distance)) & (np.abs(by) < half)
            if behind.any():
                return False
        if float(self.lidar.config.fov) >= 2 * math.pi - 1e-6:
            return True
        cm = self._current_costmap()
        if cm is None:
            return False
        x, y, th = self.pose_estimate()
        u = np.linspace(-(half + distance), 0.0, 12)
        v = np.linspace(-half, half, 9)
        U, V = np.meshgrid(u, v)
        wx = x + math.cos(th) * U - math.sin(th) * V
        wy = y + math.sin(th) * U + math.cos(th) * V
        ix, iy = cm.world_to_cell(wx.ravel(), wy.ravel())
        ok = cm.in_bounds(ix, iy)
        if not ok.all():
            return False
        blocked = cm.obstacles[iy, ix] | cm.unknown[iy, ix]
        return not bool(blocked.any())

    def _result(self, success, reason, goal, recoveries, replans, plan_ms, ctrl_ms, wall0, path, min_clear=math.nan):
        st = self.sim.state
        tr = self.sim.trajectory
        length = float(np.sum(np.hypot(*np.diff(tr[:, 1:3], axis=0).T))) if len(tr) > 1 else 0.0
        yaw_err = None if goal.yaw is None else abs((st.theta - goal.yaw + math.pi) % (2 * math.pi) - math.pi)
        est = self.pose_estimate()
        c = self.config
        return NavResult(
            success,
            reason,
            float(st.t),
            length,
            math.hypot(goal.x - st.x, goal.y - st.y),
            yaw_err,
            float(min_clear),
            self.sim.collided,
            recoveries,
            replans,
            float(np.mean(plan_ms)) if plan_ms else 0.0,
            float(np.mean(ctrl_ms)) if ctrl_ms else 0.0,
            time.perf_counter() - wall0,
            motion_start_s=float(self._motion_start if self._motion_start is not None else st.t),
            time_limit_s=self._limit,
            estimate_error_m=math.hypot(est[0] - st.x, est[1] - st.y),
            map=c.map,
            localization=c.localization,
            realism=self.realism is not None,
            fault=self.fault.name,
            safety=self.monitor is not None,
            collision_speed_mps=float(self._collision_speed),
            safety_stats=dict(self.monitor.stats) if self.monitor is not None else {},
            trajectory=tr,
            global_path=path,
        )


def _remaining(path: np.ndarray, pose) -> float:
    """Length of ``path`` from its point nearest to ``pose`` to its end, plus the gap to that point."""
    if path is None or len(path) == 0:
        return math.inf
    d = np.hypot(path[:, 0] - pose[0], path[:, 1] - pose[1])
    i = int(np.argmin(d))
    seg = np.hypot(*np.diff(path[i:], axis=0).T).sum() if i < len(path) - 1 else 0.0
    return float(d[i] + seg)


def mission_png(nav: Navigator, result: NavResult, goal: Goal, path_png, title: str = "") -> None:
    """Map (costmap), global path, driven trajectory and the final scan."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from lidarnav.fileio import atomic_write_bytes

    cm = nav.costmap if nav.costmap is not None else nav._current_costmap()
    fig, ax = plt.subplots(figsize=(8, 8 * cm.height / max(cm.width, 1) + 0.6))
    img = np.asarray(cm.cost, float)
    img[np.asarray(cm.unknown, bool)] = np.nan  # unknown space (never sensed) in its own colour
    cmap = matplotlib.colormaps["Greys"].with_extremes(bad="#c9d6e8")
    ax.imshow(img, origin="lower", extent=cm.extent, cmap=cmap, vmin=0, vmax=255)
    if result.global_path is not None and len(result.global_path):
        gp = result.global_path
        ax.plot(gp[:, 0], gp[:, 1], "--", color="tab:orange", lw=1.5, label="global path (last)")
    tr = result.trajectory
    if len(tr):
        ax.plot(tr[:, 1], tr[:, 2], color="tab:blue", lw=2, label="driven")
        ax.plot(tr[0, 1], tr[0, 2], "o", color="tab:blue")
    st = nav.sim.state
    scan = nav.lidar.read(nav.sim.packed, 0, st)
    pts = scan.points()
    if len(pts):
        c, s = math.cos(st.theta), math.sin(st.theta)
        m = nav.lidar.mount
        wx = st.x + c * (pts[:, 0] + m.x) - s * (pts[:, 1] + m.y)
        wy = st.y + s * (pts[:, 0] + m.x) + c * (pts[:, 1] + m.y)
        ax.scatter(wx, wy, s=2, c="red", label="final scan")
    ax.add_patch(plt.Circle((goal.x, goal.y), nav.config.xy_goal_tolerance, fc="none", ec="tab:green", lw=2))
    ax.set_aspect("equal")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(
        title
        or f"{'success' if result.success else result.reason}: {result.time_s:.1f} s, "
        f"{result.path_length_m:.1f} m, goal error {result.goal_error_m:.2f} m\nmap {result.map}, localization "
        f"{result.localization}, realism {'on' if result.realism else 'off'} (blue: never sensed)"
    )
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    atomic_write_bytes(path_png, buf.getvalue())
