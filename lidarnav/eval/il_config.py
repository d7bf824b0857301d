"""The configuration of :mod:`lidarnav.eval.il_eval` (the closed-loop evaluation of paper 000): outcomes and
:class:`ILEvalConfig`."""

from __future__ import annotations

from dataclasses import dataclass, field

from lidarnav.errors import ConfigError

OUTCOMES = ("success", "collision", "timeout", "stopped")


CLASSIC = "classic"


@dataclass(frozen=True)
class ILEvalConfig:
    """The evaluation harness. Defaults: the paper's 0.4 m criterion, the expert's robot, sensor and legs."""

    robot: str = "p3dx"
    dt: float = 0.1  # s, the VLP-16 rate
    # the relative target comes from the robot's estimated pose: scan_matching (wheel odometry + PL-ICP on the
    # VLP-16's most horizontal ring, as the paper's laser_scan_matcher), odometry (wheel odometry alone, drifting)
    # or ground_truth (an oracle)
    localization: str = "scan_matching"
    realism: bool = True  # the simulator's realism layer (latency, scan delay, motor lag, slip): sim/realism.py
    realism_params: dict = field(default_factory=dict)  # RealismConfig fields over the robot's preset
    classic_map: str = "sensed"  # the classic navigator's map: sensed (its scans) | true (privileged, comparison)
    odometry_slip: float = 0.02  # the expert's setting (per-wheel noise; the realism layer's odometry_noise if on)
    lidar_noise: float = 0.01  # m
    success_radius: float = 0.4  # m: the paper's success criterion on the final position error
    goal_radius: float = 0.3  # m: the controller's stop tolerance (the expert's xy_goal_tolerance)
    stop_speed: float = 0.05  # m/s: |v| below this and
    stop_omega: float = 0.1  # rad/s: |ω| below this is "at rest"
    stall_time: float = 3.0  # s at rest (away from the goal) ends the episode
    time_base: float = 20.0  # s: time limit = time_base + time_per_m * straight-line distance
    time_per_m: float = 4.0  # s/m (the expert drives at <= 0.5 m/s: 2 s/m in a straight line)
    min_leg: float = 3.0  # m, start-goal straight-line distance
    max_leg: float = 12.0
    max_detour: float | None = 1.5  # route (geodesic) <= this x straight line, as the expert's legs; None: any
    clearance: float = 0.3  # m of free space around start and goal beyond the robot's bounding radius
    start_yaw_jitter: float = 0.5  # rad
    min_separation: float = 1.5  # m between the goals of one start (paper protocol)
    world_params: dict = field(default_factory=dict)  # per-kind generator parameters {"hall": {...}}
    classic_controller: str = "dwa"
    fault: str = "none"  # a registered fault (lidarnav.sim.faults) on the live sensors, actuators or world
    safety: bool = False  # the collision monitor (lidarnav.navigation.safety) between controller and motors
    safety_params: dict = field(default_factory=dict)  # CollisionMonitorConfig fields
    # with safety: a near-field depth camera on the bumper feeds the monitor (what the VLP-16 cannot see)
    safety_depth: bool = True

    def __post_init__(self) -> None:
        from lidarnav.sim.faults import fault as get_fault

        f = get_fault(self.fault)
        if f.needs_realism and not self.realism:
            raise ConfigError(f"ILEvalConfig: fault {f.name!r} acts through the realism layer: realism must be on")
        if self.localization not in ("ground_truth", "odometry", "scan_matching"):
            raise ConfigError(
                f"ILEvalConfig.localization must be scan_matching, odometry or ground_truth, got {self.localization!r}"
            )
        if self.classic_map not in ("sensed", "true"):
            raise ConfigError(f"ILEvalConfig.classic_map must be sensed or true, got {self.classic_map!r}")
        if not (0 < self.min_leg < self.max_leg):
            raise ConfigError(f"ILEvalConfig needs 0 < min_leg < max_leg, got {self.min_leg}, {self.max_leg}")
        for name in ("dt", "success_radius", "goal_radius", "stall_time"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"ILEvalConfig.{name} must be > 0, got {getattr(self, name)}")
        if not (self.time_base >= 0 and self.time_per_m >= 0 and self.time_base + self.time_per_m > 0):
            raise ConfigError(
                f"ILEvalConfig needs time_base, time_per_m >= 0, not both 0; got {self.time_base}, {self.time_per_m}"
            )

    def time_limit(self, distance: float) -> float:
        return self.time_base + self.time_per_m * float(distance)
