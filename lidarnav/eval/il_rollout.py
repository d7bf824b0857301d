"""One closed-loop episode of :mod:`lidarnav.eval.il_eval`: the learned controllers (mapless, on the VLP-16 sweep,
the estimated pose and the realism layer) and the classic navigator on the same episode."""

from __future__ import annotations

import math
import time

import numpy as np

from lidarnav.eval.il_config import CLASSIC, ILEvalConfig
from lidarnav.eval.il_episodes import Episode


# ---------------------------------------------------------------------------------------------------------
# one episode
# ---------------------------------------------------------------------------------------------------------
def build_controller(name: str, model: str | None = None, robot: str = "p3dx", **params):
    """A registered controller by name; ``model`` (path or shipped name) for the learned ones."""
    if name == CLASSIC:
        return None
    from lidarnav.planning.base import make_controller

    if name.startswith("il-"):
        import lidarnav.learning.il_controller  # noqa: F401  (registers il-cnn, il-pfeiffer)

        if model is not None:
            params["model"] = str(model)
        params.setdefault("threads", 1)
    return make_controller(name, robot=robot, **params)


def _record(ep: Episode, outcome: str, reason: str, err: float, length: float, t: float, wall: float, **kw) -> dict:
    return {
        "episode": ep.index,
        "name": ep.name,
        "kind": ep.kind,
        "world_seed": int(ep.world_seed),
        "start": [round(v, 4) for v in ep.start],
        "goal": [round(v, 4) for v in ep.goal],
        "distance_m": round(ep.distance, 4),
        "outcome": outcome,
        "success": outcome == "success",
        "reason": reason,
        "goal_error_m": round(float(err), 4),
        "path_length_m": round(float(length), 4),
        "time_s": round(float(t), 2),
        "wall_s": round(float(wall), 2),
        **kw,
    }


def run_episode(
    ep: Episode, controller, config: ILEvalConfig | None = None, scene=None, trajectory_every: int = 0
) -> dict:
    """Drive one episode; ``controller`` None runs the classic navigator. Returns the episode record; with
    ``trajectory_every`` > 0 it carries ``trajectory``: the true [x, y] every that many control steps and the last."""
    cfg = config or ILEvalConfig()
    scene = scene if scene is not None else ep.scene()
    if controller is None:
        rec, tr = _run_classic(ep, scene, cfg)
    else:
        rec, tr = _run_learned(ep, scene, controller, cfg)
    if trajectory_every > 0:
        rec["trajectory"] = _subsample(tr, int(trajectory_every))
    return rec


def _subsample(tr: np.ndarray, every: int) -> list[list[float]]:
    if not len(tr):
        return []
    idx = list(range(0, len(tr), every))
    if idx[-1] != len(tr) - 1:
        idx.append(len(tr) - 1)
    return [[round(float(tr[i, 1]), 3), round(float(tr[i, 2]), 3)] for i in idx]


def _run_learned(ep: Episode, scene, controller, cfg: ILEvalConfig) -> dict:
    from lidarnav.navigation.localization import Localizer
    from lidarnav.planning.base import Goal, Observation
    from lidarnav.robot import preset
    from lidarnav.sensors import Mount, WheelOdometry
    from lidarnav.sensors.lidar import Lidar3D, Lidar3DConfig
    from lidarnav.sensors.proprio import WheelOdometryConfig
    from lidarnav.sim.faults import fault as get_fault
    from lidarnav.sim.simulator import Simulator

    wall0 = time.perf_counter()
    r = preset(cfg.robot)
    base = int(ep.world_seed) % (2**31)
    real = _realism(cfg, base)
    flt = get_fault(cfg.fault)
    scene = flt.world(scene, base)
    lidar = Lidar3D(
        Lidar3DConfig(
            mount=Mount(r.lidar_mount[0], r.lidar_mount[1], r.lidar_mount[2], 0.0),
            noise_std=cfg.lidar_noise,
            seed=base + 2,
        ),
        faults=flt.lidar,
    )
    slip = real.odometry_noise if real is not None else cfg.odometry_slip
    odom = WheelOdometry(
        WheelOdometryConfig(slip_std=slip, robot=r, seed=base + 3, wheel_radius_error=flt.odometry_scale),
        faults=flt.odometry,
    )
    sim = Simulator(scene, r, {}, dt=cfg.dt, goal_tolerance=0.0, realism=real, actuator=flt.actuator)
    monitor = None
    depth = None
    if cfg.safety:
        from lidarnav.navigation.safety import CollisionMonitor

        monitor = CollisionMonitor(r, cfg.safety_params)
        if cfg.safety_depth:
            from lidarnav.navigation.safety import depth_source
            from lidarnav.sensors.depth import DepthCamera

            depth = DepthCamera(safety_depth_config(r, base + 5), faults=flt.camera)
    sim.reset(ep.start)
    odom.reset()
    reading = odom.read(sim.packed, 0, sim.state)
    loc = Localizer(cfg.localization)
    delay = real.scan_delay if real is not None else 0.0
    ring = int(np.argmin(np.abs(lidar.elevations)))  # the most horizontal ring: the scan matcher's planar scan

    def sweep_now():
        st = sim.state
        sw = lidar.read(sim.packed, 0, sim.state_at(st.t - delay) if delay > 0 else st)
        if sw.t < st.t - delay - 1e-9:  # a frozen LiDAR repeats its old sweep (and stamp): nothing to match
            return sw, None, float(sw.t)
        twist = (st.v, st.omega) if cfg.localization == "ground_truth" else tuple(float(v) for v in reading.twist)
        pts = _planar_points(sw, lidar, ring, twist=twist) if cfg.localization == "scan_matching" else None
        return sw, pts, st.t - delay

    sweep, pts, ts = sweep_now()
    oracle = cfg.localization == "ground_truth"  # only the oracle mode is handed the true pose

    def true_pose():
        return (sim.state.x, sim.state.y, sim.state.theta) if oracle else None

    loc.reset(sim.state.t, odom.pose, true_pose(), pts, ts)
    controller.reset()
    goal = Goal(ep.goal[0], ep.goal[1], ep.goal[2], xy_tolerance=cfg.goal_radius)
    limit = cfg.time_limit(ep.distance)
    mount = (r.lidar_mount[0], r.lidar_mount[1], 0.0)
    rest_since: float | None = None
    outcome, reason = "timeout", "time limit"
    collision_speed = 0.0
    ms: list[float] = []
    while True:
        st = sim.state
        pose = loc.pose
        mv, mw = (st.v, st.omega) if cfg.localization == "ground_truth" else tuple(float(v) for v in reading.twist)
        at_rest = abs(mv) <= cfg.stop_speed and abs(mw) <= cfg.stop_omega  # as the wheels measure it
        if at_rest and st.t > 0:
            rest_since = st.t if rest_since is None else rest_since
            est = math.hypot(goal.x - pose[0], goal.y - pose[1])
            if est <= cfg.goal_radius or st.t - rest_since >= cfg.stall_time - 1e-9:
                err = math.hypot(goal.x - st.x, goal.y - st.y)
                outcome = "success" if err <= cfg.success_radius else "stopped"
                reason = "stopped at the goal" if est <= cfg.goal_radius else f"at rest for {cfg.stall_time:g} s"
                break
        else:
            rest_since = None
        if st.t >= limit - 1e-9:
            break
        obs = Observation(
            t=st.t, pose=pose, twist=(mv, mw), lidar_mount=mount, scan_age=delay, extra={"cloud": sweep.cloud}
        )
        t0 = time.perf_counter()
        cmd = controller.act(obs, goal)
        ms.append((time.perf_counter() - t0) * 1e3)
        if monitor is not None:  # point memory in the LiDAR odometry's frame (wheel slip does not move it)
            frame = pose if cfg.localization == "scan_matching" else odom.pose
            srcs = monitor.sources(sweep=sweep, sweep_mount=lidar.mount)
            if depth is not None:
                srcs.append(depth_source(depth.read(sim.packed, 0, st), depth, monitor.config.min_height,
                                         monitor.max_z))
            cmd = monitor.filter(st.t, cmd, srcs, (mv, mw), frame, odom.pose)
        v_before = st.v
        step = sim.step(cmd)
        reading = odom.read(sim.packed, 0, step.state)
        sweep, pts, ts = sweep_now()
        loc.update(step.state.t, odom.pose, pts, ts, oracle_pose=true_pose())
        if step.collided:
            outcome, reason = "collision", "collision"
            collision_speed = abs(v_before)
            break
    st = sim.state
    tr = sim.trajectory
    length = float(np.sum(np.hypot(*np.diff(tr[:, 1:3], axis=0).T))) if len(tr) > 1 else 0.0
    err = math.hypot(goal.x - st.x, goal.y - st.y)
    return _record(
        ep,
        outcome,
        reason,
        err,
        length,
        st.t,
        time.perf_counter() - wall0,
        final=[round(st.x, 4), round(st.y, 4), round(st.theta, 4)],
        control_ms_mean=round(float(np.mean(ms)), 3) if ms else 0.0,
        estimate_error_m=round(math.hypot(loc.pose[0] - st.x, loc.pose[1] - st.y), 4),
        collision_speed_mps=round(collision_speed, 4),
        **({"safety": dict(monitor.stats)} if monitor is not None else {}),
    ), tr


def safety_depth_config(robot, seed: int):
    """The near-field depth camera the learned robots' collision monitor reads (``ILEvalConfig.safety_depth``): a
    small D435i-like view (64 × 40 rays, 87° × 58°, 0.2–4 m) at the front of the footprint, 0.3 m up, pitched 30°
    down, so it sees the floor from ~0.2 m ahead — where a VLP-16 on a 0.6 m mast sees nothing lower than ~0.3 m
    within ~1.1 m (three cold starts beside low furniture collided without it, seed 808)."""
    from lidarnav.sensors.base import Mount
    from lidarnav.sensors.depth import DepthCameraConfig

    front = robot.radius if robot.footprint == "circle" else 0.5 * robot.length
    return DepthCameraConfig(width=64, height=40, min_range=0.2, max_range=4.0, pitch_deg=30.0,
                             mount=Mount(front - 0.02, 0.0, 0.3, 0.0), seed=seed)  # fmt: skip


def _realism(cfg: ILEvalConfig, base: int):
    """The RealismConfig of an episode (the robot's preset, ``realism_params`` on top), or None when off."""
    from lidarnav.sim.faults import fault as get_fault
    from lidarnav.sim.realism import realism_config

    params = get_fault(cfg.fault).realism_params(cfg.realism_params)
    return realism_config(cfg.robot, params, base + 5) if cfg.realism else None


def _planar_points(sweep, lidar, ring: int, step: int = 4, twist: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """(M, 2) base-frame points of one ring of a VLP-16 sweep (every ``step``-th azimuth, in azimuth order): the
    planar scan a scan matcher registers. Each column was captured during the sweep that ends at the sweep's
    stamp; it is deskewed into the base frame at the stamp with the measured twist (constant over the 0.1 s
    sweep: a robot turning at 1 rad/s otherwise smears the ring by 0.1 rad, which the matcher reads as rotation)."""
    r = np.asarray(sweep.range_image[ring, ::step], dtype=np.float64)
    gnd = np.asarray(sweep.ground[ring, ::step], dtype=bool)
    az = np.asarray(lidar.azimuths[::step], dtype=np.float64)
    ok = np.isfinite(r) & ~gnd
    h = r[ok] * math.cos(float(lidar.elevations[ring]))
    m = lidar.mount
    bx = h * np.cos(az[ok] + m.yaw) + m.x
    by = h * np.sin(az[ok] + m.yaw) + m.y
    v, w = (float(t) for t in twist)
    if (v != 0.0 or w != 0.0) and getattr(lidar.config, "motion_distortion", False):
        dts = np.asarray(lidar.col_time, dtype=np.float64)[::step][ok] - 1.0 / lidar.config.rate_hz  # <= 0
        th = w * dts  # the base at capture time, in the base frame at the stamp
        if abs(w) < 1e-9:
            px, py = v * dts, np.zeros_like(dts)
        else:
            px, py = (v / w) * np.sin(th), (v / w) * (1.0 - np.cos(th))
        c, s_ = np.cos(th), np.sin(th)
        bx, by = px + c * bx - s_ * by, py + s_ * bx + c * by
    return np.column_stack([bx, by])


def _run_classic(ep: Episode, scene, cfg: ILEvalConfig) -> dict:
    from lidarnav.learning.expert import ExpertConfig
    from lidarnav.navigation.navigator import Navigator, NavigatorConfig
    from lidarnav.planning.base import Goal

    wall0 = time.perf_counter()
    e = ExpertConfig()
    nc = NavigatorConfig(
        controller=cfg.classic_controller,
        dt=cfg.dt,
        localization=cfg.localization,
        map=cfg.classic_map,
        realism=cfg.realism,
        realism_params=dict(cfg.realism_params),
        odometry_slip=cfg.odometry_slip,
        inflation_radius=e.inflation_radius,
        cost_scaling_factor=e.cost_scaling_factor,
        time_limit=cfg.time_limit(ep.distance),
        xy_goal_tolerance=cfg.goal_radius,
        controller_params={"max_vel_x": e.max_speed} if cfg.classic_controller == "dwa" else {},
        lidar_height=e.expert_scan_height,
        lidar_noise=cfg.lidar_noise,
        fault=cfg.fault,
        safety=cfg.safety,
        safety_params=dict(cfg.safety_params),
        safety_cloud=cfg.safety,  # the robot's VLP-16 (the learned controllers drive from it) feeds the monitor too
    )
    nav = Navigator(scene, cfg.robot, nc, seed=int(ep.world_seed) % (2**31))
    res = nav.run(ep.start, Goal(ep.goal[0], ep.goal[1]))
    st = nav.sim.state
    if res.collided:
        outcome = "collision"
    elif res.goal_error_m <= cfg.success_radius and (res.success or res.reason != "time limit"):
        outcome = "success"
    elif res.reason == "time limit":
        outcome = "timeout"
    else:
        outcome = "stopped"
    return _record(
        ep,
        outcome,
        res.reason,
        res.goal_error_m,
        res.path_length_m,
        res.time_s,
        time.perf_counter() - wall0,
        final=[round(st.x, 4), round(st.y, 4), round(st.theta, 4)],
        control_ms_mean=round(res.control_ms_mean, 3),
        estimate_error_m=round(res.estimate_error_m, 4),
        collision_speed_mps=round(res.collision_speed_mps, 4),
        **({"safety": res.safety_stats} if cfg.safety else {}),
    ), res.trajectory
