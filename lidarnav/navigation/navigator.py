"""The Navigator: localisation source + global planner + local controller, run in the simulator.

Each control step (``control_period`` = the simulator's dt) the controller gets an :class:`Observation`
(pose estimate, measured twist, the latest 2D scan, the current global path) and returns a Command.
The global path is re-planned every ``replan_period`` seconds on the static costmap of the known map
(as Nav2 with a map), from the pose estimate. A goal is reached within ``xy_goal_tolerance`` (and
``yaw_goal_tolerance`` when the goal has a yaw) and, with ``stopped_goal_check`` (Nav2's stopped goal
checker), only once the robot is at rest (``trans_stopped_velocity``, ``rot_stopped_velocity``).
Progress is checked: without ``progress_distance`` of progress in ``progress_timeout`` seconds the
recoveries run in order — rotate in place, back up, clear the costmap around the robot and re-plan — at
most ``max_recoveries`` times. A start inside the
inflation zone is handled by planning from the nearest free cell (``start_tolerance``) and letting the
controller drive out of it, not by failing.

Localisation: "ground_truth", "odometry" (wheel odometry, drifting) or "scan_matching" (the odometry
corrected by PL-ICP matches of each scan against the last keyframe scan, :mod:`lidarnav.slam.icp2d`).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.planning.astar import GridPlanner
from lidarnav.planning.base import Goal, Observation, make_controller
from lidarnav.planning.costmap import Costmap
from lidarnav.robot import Command, RobotConfig, preset
from lidarnav.sensors import Lidar2D, Mount, WheelOdometry
from lidarnav.sensors.proprio import WheelOdometryConfig
from lidarnav.sensors.raycast import clearance
from lidarnav.sim.simulator import Simulator


@dataclass
class NavigatorConfig:
    planner: str = "astar"  # astar | improved_astar | dijkstra
    controller: str = "dwa"
    controller_params: dict = field(default_factory=dict)
    localization: str = "ground_truth"  # ground_truth | odometry | scan_matching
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
    time_limit: float = 120.0  # s of simulated time
    lidar_beams: int = 360
    lidar_fov: float = 2 * math.pi
    lidar_range: float = 10.0
    lidar_noise: float = 0.01
    lidar_height: float = 0.2  # m: a planar scanner low enough to see furniture (the p3dx preset's 0.6 m is its VLP-16)

    def __post_init__(self) -> None:
        if self.localization not in ("ground_truth", "odometry", "scan_matching"):
            raise ConfigError(
                f"localization must be ground_truth, odometry or scan_matching, got {self.localization!r}"
            )
        if not (self.keyframe_distance > 0 and self.keyframe_angle > 0):
            raise ConfigError("keyframe_distance and keyframe_angle must be > 0")
        if not (self.dt > 0 and self.replan_period >= self.dt and self.time_limit > 0):
            raise ConfigError("need dt > 0, replan_period >= dt and time_limit > 0")
        if not (self.trans_stopped_velocity >= 0 and self.rot_stopped_velocity >= 0):
            raise ConfigError("trans_stopped_velocity and rot_stopped_velocity must be >= 0")
        if self.plan_radius is not None and not (math.isfinite(self.plan_radius) and self.plan_radius >= 0):
            raise ConfigError(f"plan_radius must be a finite number >= 0 or None, got {self.plan_radius!r}")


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
    trajectory: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 6)))
    global_path: np.ndarray | None = field(repr=False, default=None)

    def to_dict(self) -> dict:
        d = {k: v for k, v in asdict(self).items() if k not in ("trajectory", "global_path")}
        return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in d.items()}


class Navigator:
    def __init__(
        self, scene, robot: RobotConfig | str = "p3dx", config: NavigatorConfig | None = None, seed: int = 0
    ) -> None:
        self.scene = scene
        self.robot = preset(robot) if isinstance(robot, str) else robot
        self.config = c = config or NavigatorConfig()
        r = self.robot
        self.lidar = Lidar2D(
            fov=c.lidar_fov,
            n_beams=c.lidar_beams,
            max_range=c.lidar_range,
            noise_std=c.lidar_noise,
            mount=Mount(r.lidar_mount[0], r.lidar_mount[1], c.lidar_height, 0.0),
            seed=seed,
        )
        self.odom = WheelOdometry(WheelOdometryConfig(slip_std=c.odometry_slip, robot=r, seed=seed + 1))
        self.sim = Simulator(scene, r, {"scan": self.lidar, "odom": self.odom}, dt=c.dt, goal_tolerance=0.0)
        band = (scene.ground_z + 0.02, scene.ground_z + r.height)
        # the inscribed band of the global costmap: the robot's inscribed radius, or plan_radius when set (a
        # rectangular robot driven by a circular-footprint controller plans with its bounding radius)
        self._plan_robot = r if c.plan_radius is None else float(c.plan_radius)
        self.costmap = Costmap.from_scene(
            scene,
            c.costmap_resolution,
            band,
            self._plan_robot,
            inflation_radius=c.inflation_radius,
            cost_scaling_factor=c.cost_scaling_factor,
        )
        self._static = self.costmap
        self.planner = GridPlanner(c.planner, start_tolerance=c.start_tolerance, goal_tolerance=c.goal_tolerance_plan)
        self.controller = make_controller(c.controller, robot=r, **c.controller_params)
        self._band = band
        self._keyframe = None
        self.match_stats: dict = {}

    # -- pieces ---------------------------------------------------------------------------------
    def pose_estimate(self) -> tuple[float, float, float]:
        st = self.sim.state
        if self.config.localization == "ground_truth" or self.odom.pose is None:
            return (st.x, st.y, st.theta)
        x, y, th = self.odom.pose
        return (float(x), float(y), float(th))

    def _localize(self, scan, reset: bool = False) -> None:
        """Scan-matching localisation: register ``scan`` on the keyframe scan, the odometry's pose (the last
        estimate plus this step's wheel increment) as the initial guess, and write the result back into the
        odometry, so that the next increment starts from the corrected pose. A failed match keeps the
        odometry's guess. New keyframe after ``keyframe_distance`` / ``keyframe_angle`` of motion."""
        from lidarnav.planning.dwa import scan_points_base
        from lidarnav.slam.icp2d import ReferenceScan, match_scans

        c = self.config
        if c.localization != "scan_matching" or self.odom.pose is None:
            return
        m = self.lidar.mount
        pts = scan_points_base(scan, (m.x, m.y, m.yaw))
        guess = np.asarray(self.odom.pose, dtype=float)
        if reset or self._keyframe is None:
            self._keyframe = (ReferenceScan(pts), guess.copy())
            self.match_stats = {"matches": 0, "failed": 0}
            return
        ref, kf = self._keyframe
        ck, sk = math.cos(kf[2]), math.sin(kf[2])
        dx, dy = guess[0] - kf[0], guess[1] - kf[1]
        init = (ck * dx + sk * dy, -sk * dx + ck * dy, (guess[2] - kf[2] + math.pi) % (2 * math.pi) - math.pi)
        res = match_scans(ref, pts, init)
        self.match_stats["matches"] += 1
        if not res.valid:
            self.match_stats["failed"] += 1
            est = guess
        else:
            rx, ry, rth = (float(v) for v in res.pose)
            est = np.array([kf[0] + ck * rx - sk * ry, kf[1] + sk * rx + ck * ry, kf[2] + rth])
            est[2] = (est[2] + math.pi) % (2 * math.pi) - math.pi
            self.odom.pose = est
        moved = math.hypot(est[0] - kf[0], est[1] - kf[1])
        turned = abs((est[2] - kf[2] + math.pi) % (2 * math.pi) - math.pi)
        if moved >= c.keyframe_distance or turned >= c.keyframe_angle:
            self._keyframe = (ReferenceScan(pts), est.copy())

    def clearance_now(self) -> float:
        st = self.sim.state
        d = clearance(self.sim.packed.arrays, 0, st.x, st.y, self._band[0], self._band[1], 5.0)
        return float(d - self.robot.bounding_radius)

    def plan(self, start_xy, goal: Goal):
        return self.planner.plan(self.costmap, start_xy, (goal.x, goal.y))

    # -- the mission ----------------------------------------------------------------------------
    def run(self, start, goal: Goal, frames: list | None = None, frame_every: int = 5) -> NavResult:
        c = self.config
        wall0 = time.perf_counter()
        obs = self.sim.reset(start, (goal.x, goal.y))
        self._keyframe = None
        self._localize(obs["scan"], reset=True)
        self.controller.reset()
        self.costmap = self._static
        res = self.plan(self.pose_estimate()[:2], goal)
        plan_ms = [res.time_ms]
        replans = 1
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
        while self.sim.state.t < c.time_limit:
            pose = self.pose_estimate()
            t = self.sim.state.t
            d_goal = math.hypot(goal.x - pose[0], goal.y - pose[1])
            yaw_err = None if goal.yaw is None else abs((pose[2] - goal.yaw + math.pi) % (2 * math.pi) - math.pi)
            if d_goal <= c.xy_goal_tolerance and (yaw_err is None or yaw_err <= c.yaw_goal_tolerance):
                st = self.sim.state
                if not c.stopped_goal_check or (
                    abs(st.v) <= c.trans_stopped_velocity and abs(st.omega) <= c.rot_stopped_velocity
                ):
                    success, reason = True, "goal reached"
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
                    self.costmap = Costmap.from_scene(
                        self.scene,
                        c.costmap_resolution,
                        self._band,
                        self._plan_robot,
                        inflation_radius=max(0.05, c.inflation_radius * 0.5),
                        cost_scaling_factor=c.cost_scaling_factor,
                    )
                    last_plan_t = -math.inf
            if t - last_plan_t >= c.replan_period - 1e-9:
                r2 = self.plan(pose[:2], goal)
                plan_ms.append(r2.time_ms)
                replans += 1
                last_plan_t = t
                if r2.success:
                    path = r2.path
            if recovery:
                cmd = recovery.pop(0)
            else:
                o = Observation(
                    t=t,
                    pose=pose,
                    twist=(self.sim.state.v, self.sim.state.omega),
                    scan=obs["scan"],
                    scan_age=0.0,
                    lidar_mount=(self.lidar.mount.x, self.lidar.mount.y, self.lidar.mount.yaw),
                    path=path,
                )
                t0 = time.perf_counter()
                cmd = self.controller.act(o, ctrl_goal)
                ctrl_ms.append((time.perf_counter() - t0) * 1e3)
            step = self.sim.step(cmd)
            obs = step.observation
            self._localize(obs["scan"])
            min_clear = min(min_clear, self.clearance_now())
            if frames is not None and k % frame_every == 0:
                from lidarnav.sim.render import render_episode_frame

                frames.append(render_episode_frame(self.sim, obs["scan"]))
            k += 1
            if step.collided:
                reason = "collision"
                break
        return self._result(success, reason, goal, recoveries, replans, plan_ms, ctrl_ms, wall0, path, min_clear)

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
        """No scan return in the strip behind the robot (its width, ``distance`` beyond its back)."""
        scan = self.sim.sensors["scan"].read(self.sim.packed, 0, self.sim.state)
        pts = scan.points()
        if not len(pts):
            return True
        m = self.lidar.mount
        bx = m.x + math.cos(m.yaw) * pts[:, 0] - math.sin(m.yaw) * pts[:, 1]
        by = m.y + math.sin(m.yaw) * pts[:, 0] + math.cos(m.yaw) * pts[:, 1]
        half = self.robot.bounding_radius + 0.05
        behind = (bx < 0) & (bx > -(half + distance)) & (np.abs(by) < half)
        return not bool(behind.any())

    def _result(self, success, reason, goal, recoveries, replans, plan_ms, ctrl_ms, wall0, path, min_clear=math.nan):
        st = self.sim.state
        tr = self.sim.trajectory
        length = float(np.sum(np.hypot(*np.diff(tr[:, 1:3], axis=0).T))) if len(tr) > 1 else 0.0
        yaw_err = None if goal.yaw is None else abs((st.theta - goal.yaw + math.pi) % (2 * math.pi) - math.pi)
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
            tr,
            path,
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

    cm = nav.costmap
    fig, ax = plt.subplots(figsize=(8, 8 * cm.height / max(cm.width, 1) + 0.6))
    ax.imshow(np.asarray(cm.cost, float), origin="lower", extent=cm.extent, cmap="Greys", vmin=0, vmax=255)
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
        f"{result.path_length_m:.1f} m, goal error {result.goal_error_m:.2f} m"
    )
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    atomic_write_bytes(path_png, buf.getvalue())
