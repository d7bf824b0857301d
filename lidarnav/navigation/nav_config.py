"""The navigator's configuration and result records (split out of :mod:`lidarnav.navigation.navigator`, which
re-exports them; see there for what each setting does)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.navigation.localization import MODES as LOCALIZATION_MODES
from lidarnav.sim.faults import fault as get_fault

__all__ = ["MAP_SOURCES", "NAV_LOCALIZATION_MODES", "NavResult", "NavigatorConfig"]

MAP_SOURCES = ("sensed", "given", "true")
NAV_LOCALIZATION_MODES = (*LOCALIZATION_MODES, "map_matching")


@dataclass
class NavigatorConfig:
    planner: str = "astar"  # astar | improved_astar | dijkstra
    controller: str = "dwa"
    controller_params: dict = field(default_factory=dict)
    localization: str = "scan_matching"  # scan_matching | odometry | map_matching (map="given") | ground_truth
    map_match: dict = field(default_factory=dict)  # MapMatchConfig fields (map_matching)
    map: str = "sensed"  # sensed | given (static_map + sensed) | true (privileged: experts, oracles)
    realism: bool = False  # the simulator's realism layer (evaluations turn it on)
    realism_params: dict = field(default_factory=dict)  # RealismConfig fields over the robot's preset
    end_on_true_goal: bool = False  # BARN: the run ends when the true pose enters the goal circle
    motion_start_distance: float = 0.1  # m: the result's motion_start_s is when the robot first got this far
    # scan_matching: each scan is registered (PL-ICP, lidarnav.slam.icp2d) against the last keyframe scan with
    # the odometry as the initial guess, and the match corrects the odometry pose; a new keyframe is taken
    # after this much motion from the last one
    keyframe_distance: float = 0.3  # m
    keyframe_angle: float = 0.3  # rad
    odometry_slip: float = 0.01
    dt: float = 0.1  # control period (s); the simulator steps at this rate
    replan_period: float = 1.0  # s
    costmap_resolution: float = 0.05
    inflation_radius: float = 0.55
    cost_scaling_factor: float = 5.0
    plan_radius: float | None = None  # m the global path keeps the robot centre off obstacles; None = inscribed radius
    start_tolerance: float = 1.0  # m: plan from the nearest free cell when the start is in the inflation zone
    goal_tolerance_plan: float = 0.3  # m: plan to the nearest free cell when the goal cell is not free
    xy_goal_tolerance: float = 0.25
    yaw_goal_tolerance: float = 0.2
    # Nav2's stopped_goal_checker: the goal counts only once the robot is also at rest there
    stopped_goal_check: bool = True
    trans_stopped_velocity: float = 0.05  # m/s
    rot_stopped_velocity: float = 0.1  # rad/s
    progress_distance: float = 0.3  # m
    progress_timeout: float = 8.0  # s
    max_recoveries: int = 6
    time_limit: float | None = 120.0  # s of simulated time; None: from the first route (module docstring)
    lidar_beams: int = 360
    lidar_fov: float = 2 * math.pi
    lidar_range: float = 10.0
    lidar_noise: float = 0.01
    lidar_min_range: float = 0.05
    # laser filter before mapping, localisation and the controller: running median over this many beams (1 = off)
    scan_median: int = 1
    # the robot's 3D LiDAR (a VLP-16 at the preset's lidar_mount): its returns between obstacle_band_low above the
    # floor and the robot's top feed the low-obstacle layer of the map and are merged into the controller's scan,
    # so obstacles lower than the planar scan (pallets) are seen
    lidar3d: bool = False
    obstacle_band_low: float = 0.05  # m above the floor
    lidar3d_params: dict = field(default_factory=dict)  # Lidar3DConfig fields (n_azimuth, noise_std, ...)
    # the line-fit ground segmentation on the 3D sweep (and depth points) before they mark obstacles
    ground_segmentation: bool = False
    ground_tolerance: float = 0.05  # m from the fitted ground plane that still counts as ground
    # a RealSense D435i-like depth camera (the robot preset's extra["depth_camera"] mount) into the voxel layer
    depth_camera: bool = False
    depth_params: dict = field(default_factory=dict)  # DepthCameraConfig fields (width, height, ...)
    depth_stride: int = 2
    depth_max_range: float = 3.0
    # with ground_segmentation / depth_camera: the voxel layer's obstacles within this radius (m) join the controller's
    # scan (a rolling local costmap of the 3D obstacles; 0 = only this step's points)
    voxel_memory: float = 2.5
    depth_clear_every: int = 4  # every n-th camera return clears the voxels its ray crossed (the cost is per ray)
    # paper 001's pan-tilt camera (an RGB-D unit) aimed at the frontier or goal from its landmark pose, its frames into
    # the voxel layer (lidarnav.navigation.pantilt_mapping; pantilt_params: PanTiltMapConfig fields)
    pantilt: bool = False
    pantilt_params: dict = field(default_factory=dict)
    sensed_map: dict = field(default_factory=dict)  # SensedMapConfig fields (obstacle_range, raytrace_range, ...)
    lidar_height: float = 0.2  # m: a planar scanner low enough to see furniture (the p3dx preset's 0.6 m is its VLP-16)
    # a registered fault (lidarnav.sim.faults) on the live sensors, actuators or world; faults of latency or slip
    # need realism on
    fault: str = "none"
    # the collision monitor (lidarnav.navigation.safety) between every command (recoveries too) and the motors
    safety: bool = False
    safety_params: dict = field(default_factory=dict)  # CollisionMonitorConfig fields
    # the monitor also reads the robot's 3D LiDAR (the preset's VLP-16) even when lidar3d is off: its floor check
    # measures the range error a planar scanner cannot; the sweep feeds nothing else (map, controller unchanged)
    safety_cloud: bool = False

    def __post_init__(self) -> None:
        if self.localization not in NAV_LOCALIZATION_MODES:
            raise ConfigError(f"localization must be one of {NAV_LOCALIZATION_MODES}, got {self.localization!r}")
        if self.localization == "map_matching" and self.map != "given":
            raise ConfigError('localization="map_matching" matches scans against a given map: set map="given"')
        if self.localization == "lidar_odometry" and not self.lidar3d:
            raise ConfigError("localization lidar_odometry registers the VLP-16's sweeps: set lidar3d=True too")
        if self.depth_camera and not self.lidar3d:
            raise ConfigError("depth_camera feeds the 3D obstacle pipeline: set lidar3d=True too")
        if self.pantilt and self.map != "sensed":
            raise ConfigError("pantilt maps its frames into the robot's own map: set map='sensed'")
        if self.map not in MAP_SOURCES:
            raise ConfigError(f"map must be one of {MAP_SOURCES}, got {self.map!r}")
        if not (self.keyframe_distance > 0 and self.keyframe_angle > 0):
            raise ConfigError("keyframe_distance and keyframe_angle must be > 0")
        if not (self.dt > 0 and self.replan_period >= self.dt and (self.time_limit is None or self.time_limit > 0)):
            raise ConfigError("need dt > 0, replan_period >= dt and time_limit > 0 (or None)")
        if not (self.trans_stopped_velocity >= 0 and self.rot_stopped_velocity >= 0):
            raise ConfigError("trans_stopped_velocity and rot_stopped_velocity must be >= 0")
        if self.plan_radius is not None and not (math.isfinite(self.plan_radius) and self.plan_radius >= 0):
            raise ConfigError(f"plan_radius must be a finite number >= 0 or None, got {self.plan_radius!r}")
        f = get_fault(self.fault)
        if f.needs_realism and not self.realism:
            raise ConfigError(f"fault {f.name!r} acts through the realism layer: set realism=True")


@dataclass
class NavResult:
    success: bool
    reason: str
    time_s: float
    path_length_m: float
    goal_error_m: float
    yaw_error_rad: float | None
    min_clearance_m: float
    collided: bool
    recoveries: int
    replans: int
    planning_ms_mean: float
    control_ms_mean: float
    wall_s: float
    motion_start_s: float = 0.0  # when the robot had first moved motion_start_distance from its start
    time_limit_s: float = 0.0
    estimate_error_m: float = 0.0  # |estimated - true position| at the end
    map: str = "sensed"
    localization: str = "scan_matching"
    realism: bool = False
    fault: str = "none"
    safety: bool = False
    collision_speed_mps: float = 0.0  # |v| the robot had when it touched (0 without a collision)
    safety_stats: dict = field(default_factory=dict)
    trajectory: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 6)))
    global_path: np.ndarray | None = field(repr=False, default=None)

    def to_dict(self) -> dict:
        d = {k: v for k, v in asdict(self).items() if k not in ("trajectory", "global_path")}
        return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in d.items()}
