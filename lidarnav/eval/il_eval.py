"""Closed-loop evaluation of the learned controllers of paper 000 (§V) and of the classic navigator on the same
episodes: ``lidarnav eval il``.

An **episode** is one world (``generate(kind, world_seed)``), a start pose and a goal. World seeds come from
:func:`lidarnav.learning.collect.eval_world_seed` — ``10⁹ + S·10⁶ + i`` for evaluation seed ``S`` and episode
``i`` — so no episode world is ever a training world (training seeds are below 10⁹). Episode ``i`` of a run over
kinds ``k_0 … k_{K-1}`` is of kind ``k_{i mod K}`` (``--episodes N`` is the total, split evenly over the kinds).

Start and goal are drawn like the expert's legs: cells of the 0.05 m occupancy grid (the robot's height band) at
least ``bounding radius + clearance`` from every obstacle, start weighted by the size of its connected component
(connectivity for the robot, as in :func:`lidarnav.learning.expert.sample_waypoints`), goal in the same component
``min_leg`` … ``max_leg`` (3–12 m) from the start in a straight line and reachable by a route at most ``max_detour``
(1.5) times as long (geodesic distance on the robot's free space; the paper's goals, 3–10 m away round at most a
couple of corridor turns, are of this kind, and so are the expert's legs). The start yaw is the bearing to the goal
plus a uniform jitter of ``±start_yaw_jitter`` (the expert's tours start the same way); the goal's yaw θ_T for eq. 2
is the bearing of the straight line start → goal, as the expert's stops carry the bearing of the leg reaching them.

**Learned controllers** (``il-cnn``, ``il-pfeiffer``, any registered controller that reads
``observation.extra["cloud"]``) drive mapless, as in the paper: a :class:`Simulator` with the P3-DX preset, a VLP-16
:class:`Lidar3D` at 10 Hz (motion distortion, ``lidar_noise``), and the pose estimate the relative target comes
from (``localization``, :class:`~lidarnav.navigation.localization.Localizer`): ``scan_matching`` (default: wheel
odometry corrected by PL-ICP on the VLP-16's most horizontal ring, as the paper's laser_scan_matcher), ``odometry``
(wheels only, drifting) or ``ground_truth`` (an oracle, for comparison). The realism layer is on by default
(``realism``; ``--ideal`` turns it off): commands act after their latency through the motor lag, the body slips
against the wheels, and the sweep the controller gets is ``scan_delay`` old. Each 0.1 s step the controller gets an
``Observation`` with the raw LiDAR-frame sweep in ``extra["cloud"]`` and its command is applied; "at rest" is what
the wheels measure. The episode ends

- at a collision (failure, ``collision``);
- when the controller has stopped at the goal (estimated distance ≤ ``goal_radius`` and the robot at rest) or the
  robot has been at rest for ``stall_time`` seconds anywhere — then it is a **success when the true final position
  error is ≤ ``success_radius`` = 0.4 m** (the paper's criterion), else ``stopped``;
- at the time limit ``time_base + time_per_m · straight-line distance`` (``timeout``).

**Classic**: the :class:`Navigator` (A* + DWA, the demonstrator's settings from :class:`ExpertConfig`) on the same
episode, same localisation, realism and time limit, on the map it builds from its scans (``classic_map="sensed"``;
``"true"``, ``--privileged-map``, plans on the true world as the earlier figures did); success again means a final
error ≤ 0.4 m without a collision.

Results: per-episode records and :func:`summarise` — rates with Wilson 95 % intervals, mean goal error (all
episodes, and successes only), mean path length of the successes, a per-kind breakdown, the world seeds used.
``--paper-protocol`` (:func:`paper_protocol`): UE1/UE2 corridors, UE3 an open hall, UE4 a hall with large box
pillars, a glass façade, glass panes and heavy clutter, five goals from one start each; tables in
:mod:`lidarnav.eval.il_tables`.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from lidarnav.errors import ConfigError, SpawnError
from lidarnav.eval.stats import wilson_interval

__all__ = [
    "OUTCOMES",
    "PAPER_ENVIRONMENTS",
    "Episode",
    "ILEvalConfig",
    "evaluate",
    "make_episodes",
    "paper_protocol",
    "run_episode",
    "sample_start_goal",
    "summarise",
    "wilson_interval",
]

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


@dataclass(frozen=True)
class Episode:
    """One evaluation episode: world ``kind``/``world_seed`` (+ generator ``params``), start pose, goal."""

    index: int
    kind: str
    world_seed: int
    start: tuple[float, float, float]
    goal: tuple[float, float, float]  # x, y, θ_T (bearing start -> goal)
    params: dict = field(default_factory=dict)
    name: str = ""  # paper protocol: UE1..UE4
    world_file: str = ""  # a given world (scene YAML/JSON, ROS map YAML, BARN .world, MovingAI .map) instead of kind

    @property
    def distance(self) -> float:
        return math.hypot(self.goal[0] - self.start[0], self.goal[1] - self.start[1])

    def scene(self):
        if self.world_file:
            return _world_from_file(self.world_file)
        from lidarnav.world.generators import generate

        return generate(self.kind, int(self.world_seed), **dict(self.params))


_FILE_WORLDS: dict[str, object] = {}


def _world_from_file(path: str):
    """The scene of a world file (cached per process: a worker loads each file once)."""
    from lidarnav.world.importers import import_world

    if path not in _FILE_WORLDS:
        _FILE_WORLDS[path] = import_world(path)
    return _FILE_WORLDS[path]


WORLD_SUFFIXES = (".yaml", ".yml", ".json", ".world", ".world.gz", ".map")


def world_files(paths) -> list[str]:
    """World files from paths and comma-separated lists; a folder stands for its world files (sorted, not
    recursive). A missing path or an empty list is a ConfigError."""
    from pathlib import Path

    out: list[str] = []
    for item in paths:
        for part in str(item).split(","):
            if not part.strip():
                continue
            p = Path(part.strip())
            if p.is_dir():
                found = sorted(q for q in p.iterdir() if q.is_file() and q.name.lower().endswith(WORLD_SUFFIXES))
                if not found:
                    raise ConfigError(f"--worlds: folder {p} holds no world files ({', '.join(WORLD_SUFFIXES)})")
                out.extend(str(q) for q in found)
            elif p.is_file():
                out.append(str(p))
            else:
                raise ConfigError(f"--worlds: {p} does not exist")
    if not out:
        raise ConfigError("--worlds needs at least one world file")
    return out


# ---------------------------------------------------------------------------------------------------------
# episodes
# ---------------------------------------------------------------------------------------------------------
def sample_start_goal(scene, robot, config: ILEvalConfig, rng: np.random.Generator, n_goals: int = 1):
    """A start pose and ``n_goals`` goals (x, y, θ_T) for it, as described in the module docstring."""
    from lidarnav.learning.expert import free_cells, within_detour

    xy, lab, cells = free_cells(scene, robot, config.clearance, "start and goal")
    counts = np.bincount(lab).astype(float)
    counts[0] = 0.0
    w = counts[lab]
    if w.sum() <= 0:
        raise SpawnError(f"{scene.name or 'scene'}: no connected free space for start and goal")
    for _attempt in range(50):
        i0 = int(rng.choice(len(xy), p=w / w.sum()))
        same = np.flatnonzero(lab == lab[i0])
        d = np.hypot(*(xy[same] - xy[i0]).T)
        keep = (d >= config.min_leg) & (d <= config.max_leg)
        if keep.any():
            keep &= within_detour(cells, i0, same, d, config.max_detour)
        ok = same[keep]
        goals_i: list[int] = []
        for j in rng.permutation(ok):  # goals at least min_separation from each other
            if all(math.hypot(*(xy[j] - xy[g])) >= config.min_separation for g in goals_i):
                goals_i.append(int(j))
                if len(goals_i) == n_goals:
                    break
        if len(goals_i) == n_goals:
            sx, sy = (float(v) for v in xy[i0])
            goals = []
            for gi in goals_i:
                gx, gy = (float(v) for v in xy[gi])
                goals.append((gx, gy, math.atan2(gy - sy, gx - sx)))
            yaw = goals[0][2] + float(rng.uniform(-config.start_yaw_jitter, config.start_yaw_jitter))
            yaw = (yaw + math.pi) % (2 * math.pi) - math.pi
            return (sx, sy, yaw), goals
    raise SpawnError(
        f"{scene.name or 'scene'}: no start with {n_goals} goal(s) {config.min_leg}-{config.max_leg} m away "
        f"in its connected free space"
    )


def make_episodes(kinds, n: int, seed: int, config: ILEvalConfig | None = None) -> list[Episode]:
    """``n`` episodes over ``kinds`` (interleaved); episode ``i`` in world ``eval_world_seed(seed, i)``."""
    from lidarnav.learning.collect import eval_world_seed, is_training_seed
    from lidarnav.robot import preset
    from lidarnav.world.generators import GENERATORS, generate

    cfg = config or ILEvalConfig()
    kinds = [k.strip() for k in kinds if k.strip()]
    if not kinds:
        raise ConfigError("kinds must name at least one world generator")
    unknown = [k for k in kinds if k not in GENERATORS]
    if unknown:
        raise ConfigError(f"unknown world kind(s) {', '.join(unknown)}; known: {', '.join(sorted(GENERATORS))}")
    if n < 1:
        raise ConfigError(f"episodes must be >= 1, got {n}")
    robot = preset(cfg.robot)
    out = []
    for i in range(int(n)):
        kind = kinds[i % len(kinds)]
        ws = eval_world_seed(seed, i)
        assert not is_training_seed(ws)
        params = dict(cfg.world_params.get(kind, {}))
        scene = generate(kind, ws, **params)
        start, goals = sample_start_goal(scene, robot, cfg, np.random.default_rng([ws, 7]))
        out.append(Episode(i, kind, ws, start, goals[0], params))
    return out


def make_world_episodes(paths, n: int, seed: int, config: ILEvalConfig | None = None) -> list[Episode]:
    """``n`` episodes over given world files (round robin): episode ``i`` draws its start and goal in world
    ``paths[i % len(paths)]`` from ``default_rng([seed, i, 11])`` with the same rules as the generated episodes
    (free space with ``clearance``, one connected component, ``min_leg``..``max_leg`` apart, route at most
    ``max_detour`` x the straight line); its sensor seeds come from ``eval_world_seed(seed, i)``. A world with no
    such pair is a SpawnError naming it."""
    from pathlib import Path

    from lidarnav.learning.collect import eval_world_seed
    from lidarnav.robot import preset

    cfg = config or ILEvalConfig()
    files = world_files(paths)
    if n < 1:
        raise ConfigError(f"episodes must be >= 1, got {n}")
    robot = preset(cfg.robot)
    out = []
    for i in range(int(n)):
        f = files[i % len(files)]
        scene = _world_from_file(f)
        try:
            start, goals = sample_start_goal(scene, robot, cfg, np.random.default_rng([int(seed), i, 11]))
        except SpawnError as e:
            raise SpawnError(f"{f}: {e}") from None
        out.append(Episode(i, Path(f).name, eval_world_seed(seed, i), start, goals[0], {}, world_file=f))
    return out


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


def run_episode(ep: Episode, controller, config: ILEvalConfig | None = None, scene=None,
                trajectory_every: int = 0) -> dict:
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
    if cfg.safety:
        from lidarnav.navigation.safety import CollisionMonitor

        monitor = CollisionMonitor(r, cfg.safety_params)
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
        if monitor is not None:
            cmd = monitor.filter(st.t, cmd, monitor.sources(sweep=sweep, sweep_mount=lidar.mount), (mv, mw), odom.pose)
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
        dts = (np.asarray(lidar.col_time, dtype=np.float64)[::step][ok] - 1.0 / lidar.config.rate_hz)  # <= 0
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


# ---------------------------------------------------------------------------------------------------------
# many episodes
# ---------------------------------------------------------------------------------------------------------
_WORKER: dict = {}


def _worker_init(controller: str, model: str | None, robot: str, params: dict) -> None:
    from lidarnav._procs import exit_with_parent

    exit_with_parent()  # a killed evaluation leaves no worker behind
    try:
        import torch

        torch.set_num_threads(1)
    except ModuleNotFoundError:  # an install without the learning extra (classic or ONNX controllers)
        pass
    _WORKER["ctl"] = build_controller(controller, model, robot, **params)


def _worker_run(ep: Episode, cfg: ILEvalConfig) -> dict:
    return run_episode(ep, _WORKER["ctl"], cfg)


def evaluate(
    episodes: list[Episode],
    controller: str = "il-cnn",
    model: str | None = None,
    config: ILEvalConfig | None = None,
    workers: int = 1,
    controller_params: dict | None = None,
    progress=None,
    record_file=None,
) -> list[dict]:
    """Run ``episodes`` with one controller (``"classic"`` for the navigator); records in episode order.
    ``progress(record, done, total)`` is called after each episode. The controller is built once per process
    (in the parent first, so a bad model fails before any episode runs). ``record_file`` (a JSON-lines sidecar,
    :mod:`lidarnav.eval.records`): each finished record is appended to it, and a rerun with the same arguments
    takes the records found there and runs only the other episodes (a sidecar of other arguments is refused with
    ``CheckpointError``); the caller removes it once the results are saved."""
    cfg = config or ILEvalConfig()
    params = dict(controller_params or {})
    ctl = build_controller(controller, model, cfg.robot, **params)
    store = None
    if record_file is not None:
        from lidarnav.eval.records import RecordStore

        store = RecordStore(record_file, _record_header(episodes, controller, model, cfg, params, ctl), "episode")
    try:
        return _evaluate(episodes, ctl, controller, model, cfg, workers, params, progress, store)
    finally:
        if store is not None:
            store.close()


def _record_header(episodes, controller: str, model, cfg: ILEvalConfig, params: dict, ctl=None) -> dict:
    """What the records of an evaluation depend on (a resumed run must match it)."""
    import hashlib
    import json
    from pathlib import Path

    from lidarnav.eval.records import normalise

    if len({ep.index for ep in episodes}) != len(episodes):
        raise ConfigError("episodes must have distinct indices to be recorded")
    weights = None
    used = getattr(getattr(ctl, "config", None), "model", None)  # the weights the controller loaded
    if isinstance(used, str | Path):
        from lidarnav.learning.dataset import file_sha256
        from lidarnav.learning.il_controller import resolve_weights

        weights = file_sha256(resolve_weights(used))
    eps = json.dumps(normalise([asdict(ep) for ep in episodes]), sort_keys=True).encode()
    return {
        "evaluation": "il",
        "controller": controller,
        "model": None if model is None else str(model),
        "weights_sha256": weights,
        "controller_params": params,
        "config": asdict(cfg),
        "episodes": len(episodes),
        "episodes_sha256": hashlib.sha256(eps).hexdigest(),
    }


def _evaluate(episodes, ctl, controller, model, cfg, workers, params, progress, store) -> list[dict]:
    by_index: dict[int, dict] = {}
    if store is not None:
        by_index = {ep.index: store.get(ep.index) for ep in episodes if ep.index in store}
    todo = [ep for ep in episodes if ep.index not in by_index]

    def finish(rec: dict) -> None:
        by_index[rec["episode"]] = store.append(rec) if store is not None else rec
        if progress:
            progress(rec, len(by_index), len(episodes))

    if workers <= 1 or len(todo) <= 1:
        for ep in todo:
            finish(run_episode(ep, ctl, cfg))
        return [by_index[ep.index] for ep in episodes]
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    del ctl
    with ProcessPoolExecutor(
        max_workers=int(workers),
        mp_context=mp.get_context("spawn"),
        initializer=_worker_init,
        initargs=(controller, model, cfg.robot, params),
    ) as pool:
        futs = {pool.submit(_worker_run, ep, cfg): ep.index for ep in todo}
        for f in as_completed(futs):
            finish(f.result())
    return sorted(by_index.values(), key=lambda r: r["episode"])


def _aggregate(recs: list[dict]) -> dict:
    n = len(recs)
    out: dict = {"episodes": n}
    for o in OUTCOMES:
        k = sum(1 for r in recs if r["outcome"] == o)
        out[o] = round(k / n, 4) if n else 0.0
        out[f"{o}_ci95"] = [round(v, 4) for v in wilson_interval(k, n)]
    errs = [r["goal_error_m"] for r in recs]
    succ = [r for r in recs if r["success"]]
    out["mean_goal_error_m"] = round(float(np.mean(errs)), 4) if errs else None
    out["mean_goal_error_success_m"] = round(float(np.mean([r["goal_error_m"] for r in succ])), 4) if succ else None
    out["path_length_m"] = round(float(np.mean([r["path_length_m"] for r in succ])), 4) if succ else None
    out["path_ratio"] = (
        round(float(np.mean([r["path_length_m"] / max(r["distance_m"], 1e-9) for r in succ])), 4) if succ else None
    )
    out["mean_time_success_s"] = round(float(np.mean([r["time_s"] for r in succ])), 3) if succ else None
    return out


def summarise(records: list[dict], **meta) -> dict:
    """The JSON summary: overall aggregates, ``per_kind``, ``world_seeds``, plus ``meta`` fields."""
    out = _aggregate(records)
    kinds = list(dict.fromkeys(r["kind"] for r in records))
    out["per_kind"] = {k: _aggregate([r for r in records if r["kind"] == k]) for k in kinds}
    out["world_seeds"] = sorted({int(r["world_seed"]) for r in records})
    out.update(meta)
    return out


# ---------------------------------------------------------------------------------------------------------
# the paper's protocol (§V): four unseen environments, five goals each
# ---------------------------------------------------------------------------------------------------------
# UE1/UE2 indoor corridors, UE3/UE4 indoor halls; UE4 is "a wide open space with a lot of glass and clutter"
# with a large pillar: box pillars far apart, a glass curtain wall, free-standing panes and heavy clutter.
PAPER_ENVIRONMENTS: dict[str, tuple[str, dict]] = {
    "UE1": ("corridor", {"layout": "L", "n_clutter": 2}),
    "UE2": ("corridor", {"layout": "T", "n_clutter": 4}),
    "UE3": ("hall", {"glass_facade": False, "n_glass": 0, "n_clutter": 8}),
    "UE4": ("hall", {"pillar_shape": "box", "pillar_spacing": 7.0, "glass_facade": True, "n_glass": 5,
                     "n_clutter": 30}),
}


def paper_episodes(seed: int, config: ILEvalConfig | None = None, goals: int = 5) -> list[Episode]:
    """UE1..UE4 (world seeds ``eval_world_seed(seed, 900 + k)``), one start pose and ``goals`` goals each (at least
    ``min_separation`` apart); the start faces the first goal (± the yaw jitter), the others lie where they lie."""
    from lidarnav.learning.collect import eval_world_seed
    from lidarnav.robot import preset
    from lidarnav.world.generators import generate

    cfg = config or ILEvalConfig()
    robot = preset(cfg.robot)
    eps: list[Episode] = []
    for k, (name, (kind, params)) in enumerate(PAPER_ENVIRONMENTS.items()):
        ws = eval_world_seed(seed, 900 + k)
        scene = generate(kind, ws, **params)
        start, gl = sample_start_goal(scene, robot, cfg, np.random.default_rng([ws, 11]), n_goals=goals)
        for g in gl:  # one start pose for all goals, as the paper's robot placed at its starting point
            eps.append(Episode(len(eps), kind, ws, start, g, dict(params), name))
    return eps


def paper_protocol(
    controller: str = "il-cnn",
    model: str | None = None,
    seed: int = 0,
    config: ILEvalConfig | None = None,
    workers: int = 1,
    progress=None,
    record_file=None,
) -> dict:
    """Run the paper's 4 x 5 experiments; returns {"records", "summary", "tables"} (tables as text).
    ``record_file``: as :func:`evaluate`'s (resumable)."""
    from lidarnav.eval.il_tables import paper_tables

    cfg = config or ILEvalConfig()
    eps = paper_episodes(seed, cfg)
    recs = evaluate(eps, controller, model, cfg, workers, progress=progress, record_file=record_file)
    summary = summarise(recs, controller=controller, model=model, seed=seed, protocol="paper")
    summary["per_environment"] = {
        name: _aggregate([r for r in recs if r["name"] == name]) for name in PAPER_ENVIRONMENTS
    }
    return {"records": recs, "summary": summary, "tables": paper_tables(recs, controller)}


def config_dict(cfg: ILEvalConfig) -> dict:
    return asdict(cfg)


# ---------------------------------------------------------------------------------------------------------
# command line (``lidarnav eval il`` in lidarnav/eval/cli_eval.py is a thin wrapper around this)
# ---------------------------------------------------------------------------------------------------------
def resolve_controller(controller: str, model: str | None) -> str:
    """``auto``: ``il-cnn`` / ``il-pfeiffer`` from the architecture the model file holds (``il-cnn`` without one)."""
    if controller != "auto":
        return controller
    if model is None:
        return "il-cnn"
    if str(model).lower().endswith(".onnx"):  # an exported controller: its kind is in the file's metadata
        from lidarnav.learning.onnx_net import OnnxNet

        return "il-cnn" if OnnxNet(model, threads=1).config.kind == "navcnn" else "il-pfeiffer"
    from lidarnav.learning.il_controller import resolve_weights
    from lidarnav.learning.train_il import load_weights

    net, _ = load_weights(resolve_weights(model))
    return "il-cnn" if net.config.kind == "navcnn" else "il-pfeiffer"


def summary_text(s: dict) -> str:
    """A small terminal table of a :func:`summarise` result (overall, then one row per kind)."""

    def ci(d, k):
        lo, hi = d[f"{k}_ci95"]
        return f"{d[k]:.3f} [{lo:.2f},{hi:.2f}]"

    def num(v, fmt="{:.2f}"):
        return "-" if v is None else fmt.format(v)

    head = f"{'':<10} {'n':>4}  {'success [95% CI]':>19}  {'collision [95% CI]':>19}  {'timeout':>7}  " \
           f"{'stopped':>7}  {'goal err':>8}  {'path (succ)':>11}"
    lines = [f"lidarnav eval il: controller {s.get('controller')}, model {s.get('model')}, seed {s.get('seed')}, "
             f"localization {s.get('localization')}, realism {'on' if s.get('realism') else 'off'}",
             head, "-" * len(head)]
    for name, d in [("all", s), *s["per_kind"].items()]:
        lines.append(
            f"{name:<10} {d['episodes']:>4}  {ci(d, 'success'):>19}  {ci(d, 'collision'):>19}  {d['timeout']:>7.3f}  "
            f"{d['stopped']:>7.3f}  {num(d['mean_goal_error_m']):>8}  {num(d['path_length_m']):>11}"
        )
    return "\n".join(lines)


def run_cli(
    model: str | None,
    kinds: str,
    episodes: int,
    seed: int,
    controller: str = "auto",
    workers: int = 1,
    localization: str = "scan_matching",
    paper: bool = False,
    out=None,
    progress=None,
    overrides: dict | None = None,
    ideal: bool = False,
    privileged_map: bool = False,
    worlds=None,
) -> tuple[str, dict]:
    """Everything ``lidarnav eval il`` does; returns (human-readable text, JSON summary). ``overrides``: fields
    of :class:`ILEvalConfig` (``--set time_base=10``). With ``out``, finished records go to ``out.partial.jsonl``
    as they come (:mod:`lidarnav.eval.records`): a killed run rerun with the same arguments resumes from them and
    writes the same records; the sidecar is removed once ``out`` is written."""
    import dataclasses
    import json

    from lidarnav.fileio import atomic_write_text

    known = {f.name for f in dataclasses.fields(ILEvalConfig)}
    bad = sorted(set(overrides or {}) - known)
    if bad:
        raise ConfigError(f"--set: unknown ILEvalConfig field(s) {', '.join(bad)}; known: {', '.join(sorted(known))}")
    cond = {"localization": localization}
    if ideal:
        cond["realism"] = False
    if privileged_map:
        cond["classic_map"] = "true"
    cfg = ILEvalConfig(**{**cond, **(overrides or {})})
    name = resolve_controller(controller, model)
    wall0 = time.perf_counter()
    from lidarnav.eval.records import discard, partial_path

    sidecar = None if out is None else partial_path(out)
    if paper:
        res = paper_protocol(name, model, seed, cfg, workers, progress=progress, record_file=sidecar)
        recs, summary, text = res["records"], res["summary"], res["tables"]
    else:
        if worlds:
            eps = make_world_episodes(worlds, episodes, seed, cfg)
        else:
            eps = make_episodes(kinds.split(","), episodes, seed, cfg)
        recs = evaluate(eps, name, model, cfg, workers, progress=progress, record_file=sidecar)
        summary = summarise(recs, controller=name, model=model, seed=seed)
        text = ""
    summary.update(localization=cfg.localization, realism=cfg.realism, classic_map=cfg.classic_map, workers=workers,
                   wall_s=round(time.perf_counter() - wall0, 2))
    text = "\n\n".join(t for t in (text, summary_text(summary)) if t)
    if out is not None:
        atomic_write_text(out, json.dumps({"summary": summary, "config": config_dict(cfg), "records": recs},
                                          indent=1) + "\n")
        discard(sidecar)  # the results are in place: a later run evaluates afresh
    return text, summary
