"""The demonstrator of paper 000 §IV.A: waypoint tours A → B → … → F → A driven by the classic Navigator.

The paper's operator drove a P3-DX with a VLP-16 among six points and back to the first, keeping to the middle
of the free space and avoiding obstacles. Here the operator is :class:`~lidarnav.navigation.navigator.Navigator`
(cost-aware A* on the static costmap + DWA, ground-truth localisation) on a generated world:

- **Waypoints**: ``n_waypoints`` stops drawn from free space at least ``robot radius + waypoint_clearance`` from any
  obstacle (distance field of the 0.05 m occupancy grid in the robot's height band), all in the start's connected
  component, consecutive stops ``min_leg`` … ``max_leg`` apart (straight line) and joined by a route at most
  ``max_detour`` (1.5) times as long (geodesic distance on the robot's free space — a mapless policy that sees only
  the LiDAR and C_d cannot know that the way to a stop behind a wall starts in the other direction, so such legs
  would teach it contradictory labels; the paper's goals were 3–10 m away round at most a couple of corridor turns),
  every stop at least ``min_separation`` from the earlier ones. The tour is stops 0, 1, …, n-1, 0. Stop ``k``'s yaw
  θ_T (for eq. 2's θ_d) is the bearing of the straight line from stop ``k-1`` to stop ``k`` (stop 0: the bearing
  from the last stop).
- **Middle of free space**: the expert's costmap inflates obstacles by ``inflation_radius`` = 1.5 m with a gentle
  ``cost_scaling_factor`` = 2.0, so the inflation cost still falls across a whole corridor and the cost-aware
  A* path runs down its middle (the Navigator's default 0.55 m leaves a zero-cost band of ~1 m in a 2 m corridor
  where the path hugs whichever side is shorter). ``centring_error`` measures it on recorded samples.
- **Recording**: every 0.1 s control step becomes a sample, taken at the state the command was computed from:
  a VLP-16 sweep (motion-distorted, ``lidar_noise``) → preset ``paper000`` (crop box, 1080 points) → ``cloud``;
  the whole sweep → the 720-bin ``scan``; C_d from the ground truth and from a drifting :class:`WheelOdometry`
  that runs over the whole tour (odom frame = world at the tour start); the continuous command (v, ω).
  Legs are driven one after another without stopping: the robot's twist carries over into the next leg.
- A leg that fails (collision, no progress, time limit) ends the tour; the samples of that leg are dropped
  (``keep_failed_leg``) and the shard says what happened.

Everything is seeded: the same world, seed and config give the same arrays bit for bit.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from lidarnav.errors import ConfigError, SpawnError
from lidarnav.learning.dataset import (
    BEHAVIOUR_OMEGA,
    BEHAVIOUR_V,
    SCAN_BINS,
    SCAN_RANGE_MAX,
    SCAN_Z_BAND,
    planar_scan,
    quantise_behaviour,
    relative_targets,
)


@dataclass(frozen=True)
class ExpertConfig:
    """The demonstrator. Defaults: the paper's six stops, a P3-DX at up to 0.5 m/s, VLP-16, 10 Hz."""

    robot: str = "p3dx"
    n_waypoints: int = 6  # A..F; the tour returns to A
    waypoint_clearance: float = 0.3  # m of free space around a stop beyond the robot's bounding radius
    min_leg: float = 3.0  # m between consecutive stops (straight line)
    max_leg: float = 12.0
    min_separation: float = 1.5  # m from every earlier stop
    max_detour: float | None = 1.5  # route (geodesic) <= this x straight line per leg; None: any route
    dt: float = 0.1  # 10 Hz, the VLP-16 rate
    max_speed: float = 0.5  # m/s, DWA max_vel_x (a P3-DX driven by hand indoors)
    inflation_radius: float = 1.5
    cost_scaling_factor: float = 2.0
    leg_time_limit: float = 90.0  # s per leg
    xy_goal_tolerance: float = 0.3
    odometry_slip: float = 0.02
    expert_scan_height: float = 0.08  # m: the expert's own planar scanner, low enough to see 0.1 m clutter
    lidar_noise: float = 0.01  # m, VLP-16 range noise
    # m: the VLP-16's height is drawn per tour from nominal ± this (uniform; 0 = nominal), a training-diversity
    # ingredient of issue 26 (a real robot's sensor sits a few cm higher or lower than the one trained on)
    mount_height_jitter: float = 0.0
    # degrees: the VLP-16's pitch as mounted drawn per tour from ± this (uniform; 0 = level), which the robot does
    # not know (Lidar3DConfig.tilt_deg) — the other mounting ingredient of issue 26
    mount_pitch_jitter: float = 0.0
    pipeline: str = "paper000"
    scan_z_band: tuple[float, float] = SCAN_Z_BAND
    scan_range_max: float = SCAN_RANGE_MAX
    max_steps: int | None = None  # cap on samples per tour (tests)
    keep_failed_leg: bool = False
    world_params: dict = field(default_factory=dict)  # per-kind generator parameters: {"corridor": {...}}
    # issue 26's world diversity (lidarnav.learning.diversity): per training world drawn generator parameters
    # {kind: {param: [lo, hi] | {choice: [...]}}} and a share of glass / black solids {material: max fraction}
    world_param_ranges: dict = field(default_factory=dict)
    surface_mix: dict = field(default_factory=dict)
    # m/s: the expert's speed limit drawn per tour from [lo, hi] (uniform) instead of max_speed — robots with other
    # speed limits (issue 26); None: max_speed
    max_speed_range: tuple[float, float] | None = None
    # the pose recorded as pose_odom / target_odom: "wheels" (wheel odometry) or "scan_matching" (wheel odometry +
    # PL-ICP on the VLP-16 ring, the estimate eval il gives the robot; lidarnav.learning.estimate)
    pose_estimate: str = "wheels"
    controller_params: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.n_waypoints < 2:
            raise ConfigError(f"ExpertConfig.n_waypoints must be >= 2, got {self.n_waypoints}")
        if not (0 < self.min_leg < self.max_leg):
            raise ConfigError(f"ExpertConfig needs 0 < min_leg < max_leg, got {self.min_leg}, {self.max_leg}")
        if self.max_detour is not None and not self.max_detour >= 1.0:
            raise ConfigError(f"ExpertConfig.max_detour must be >= 1 or None, got {self.max_detour}")
        if not (self.dt > 0 and self.max_speed > 0 and self.leg_time_limit > 0):
            raise ConfigError("ExpertConfig needs dt, max_speed and leg_time_limit > 0")
        if self.max_steps is not None and self.max_steps < 1:
            raise ConfigError(f"ExpertConfig.max_steps must be >= 1 or None, got {self.max_steps}")
        from lidarnav.learning.diversity import check_ranges, check_surfaces

        object.__setattr__(self, "world_param_ranges", check_ranges(self.world_param_ranges))
        object.__setattr__(self, "surface_mix", check_surfaces(self.surface_mix))
        if self.max_speed_range is not None:
            r = self.max_speed_range
            if (not isinstance(r, list | tuple) or len(r) != 2 or isinstance(r[0], bool) or isinstance(r[1], bool)
                    or not all(isinstance(v, int | float) for v in r) or not 0 < r[0] <= r[1] <= 2.0):
                raise ConfigError(f"ExpertConfig.max_speed_range must be [lo, hi] with 0 < lo <= hi <= 2 m/s, "
                                  f"got {r!r}")
            object.__setattr__(self, "max_speed_range", (float(r[0]), float(r[1])))
        from lidarnav.learning.estimate import POSE_ESTIMATES

        if self.pose_estimate not in POSE_ESTIMATES:
            raise ConfigError(f"ExpertConfig.pose_estimate must be one of {', '.join(POSE_ESTIMATES)}, got "
                              f"{self.pose_estimate!r}")
        if not 0.0 <= self.mount_pitch_jitter <= 5.0:
            raise ConfigError(f"ExpertConfig.mount_pitch_jitter must be in [0, 5] degrees, got "
                              f"{self.mount_pitch_jitter}")
        if not 0.0 <= self.mount_height_jitter <= 0.2:
            raise ConfigError(f"ExpertConfig.mount_height_jitter must be in [0, 0.2] m, got {self.mount_height_jitter}")

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["scan_z_band"] = list(self.scan_z_band)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> ExpertConfig:
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ConfigError(f"ExpertConfig: unknown field(s) {', '.join(unknown)}")
        d = dict(d)
        if "scan_z_band" in d:
            d["scan_z_band"] = tuple(d["scan_z_band"])
        return cls(**d)


@dataclass
class Tour:
    """One recorded tour: per-sample ``arrays`` (the dataset schema) and shard-level ``meta``."""

    arrays: dict[str, np.ndarray]
    meta: dict

    @property
    def samples(self) -> int:
        return int(len(self.arrays["cmd"]))


# ---------------------------------------------------------------------------------------------------------
# waypoints
# ---------------------------------------------------------------------------------------------------------
RES = 0.05  # m: the occupancy grid of waypoints, episodes and geodesic distances


def free_cells(scene, robot, clearance: float, what: str = "the waypoints"):
    """Cells of the 0.05 m grid (robot's height band) with ``clearance`` beyond the bounding radius: their world
    xy (M, 2), robot-connectivity labels (M,), and (the robot's free-space mask, rows, cols) for ``within_detour``.
    Connectivity is for the robot itself (a stop in a closet behind a 0.5 m door must still be reachable)."""
    from scipy import ndimage

    grid = scene.occupancy_grid(RES, (scene.ground_z + 0.02, scene.ground_z + robot.height), mode="touch")
    dist = grid.distance_field()
    conn = dist >= robot.bounding_radius + 0.05
    labels, _ = ndimage.label(conn, structure=np.ones((3, 3), dtype=int))
    need = robot.bounding_radius + clearance
    iy, ix = np.nonzero(dist >= need)
    if ix.size == 0:
        raise SpawnError(f"{scene.name or 'scene'}: no free space with {need:.2f} m clearance for {what}")
    xs, ys = grid.cell_to_world(ix, iy)
    return np.column_stack([xs, ys]), labels[iy, ix], (conn, iy, ix)


def within_detour(cells, src: int, cand: np.ndarray, straight: np.ndarray, max_detour: float | None) -> np.ndarray:
    """Mask over the candidate cells ``cand`` (indices into ``free_cells``' lists): reachable from cell ``src`` by
    a route at most ``max_detour`` times their straight-line distance ``straight`` (all True when None)."""
    if max_detour is None or cand.size == 0:
        return np.ones(cand.shape, bool)
    from lidarnav.planning.astar import geodesic_distances

    conn, iy, ix = cells
    geo = geodesic_distances(conn, (iy[src], ix[src]), RES)
    return geo[iy[cand], ix[cand]] <= max_detour * straight + 1e-9


def sample_waypoints(scene, robot, config: ExpertConfig, rng: np.random.Generator) -> np.ndarray:
    """(n_waypoints, 2) stops in free space with clearance, one connected component (see module doc)."""
    xy, lab, cells = free_cells(scene, robot, config.waypoint_clearance)
    counts = np.bincount(lab)
    counts[0] = 0
    best = None
    for _attempt in range(30):
        # start in a large component: weight the first stop by its component's size
        w = counts[lab].astype(float)
        i0 = int(rng.choice(len(xy), p=w / w.sum()))
        same = np.flatnonzero(lab == lab[i0])
        stops = [i0]
        for _k in range(config.n_waypoints - 1):
            prev = xy[stops[-1]]
            d = np.hypot(*(xy[same] - prev).T)
            sep = np.min(np.hypot(*(xy[same][:, None, :] - xy[stops][None]).transpose(2, 0, 1)), axis=1)
            keep = (d >= config.min_leg) & (d <= config.max_leg) & (sep >= config.min_separation)
            if keep.any():
                keep &= within_detour(cells, stops[-1], same, d, config.max_detour)
            ok = same[keep]
            if ok.size == 0:
                break
            stops.append(int(ok[rng.integers(ok.size)]))
        if len(stops) == config.n_waypoints:
            best = stops
            break
        if best is None or len(stops) > len(best):
            best = stops
    if best is None or len(best) < config.n_waypoints:
        raise SpawnError(
            f"{scene.name or 'scene'}: could not place {config.n_waypoints} waypoints {config.min_leg}-"
            f"{config.max_leg} m apart with {robot.bounding_radius + config.waypoint_clearance:.2f} m clearance "
            f"(found {0 if best is None else len(best)})"
        )
    return xy[best].astype(np.float64)


def tour_stops(waypoints: np.ndarray) -> np.ndarray:
    """(n+1, 3) stops A, B, …, A with the yaw of each (bearing of the leg arriving there)."""
    p = np.vstack([waypoints, waypoints[:1]])
    prev = np.vstack([waypoints[-1:], waypoints])  # stop 0 "arrives" from the last stop, as the loop does
    yaw = np.arctan2(p[:, 1] - prev[:, 1], p[:, 0] - prev[:, 0])
    return np.column_stack([p, yaw])


# ---------------------------------------------------------------------------------------------------------
# recording
# ---------------------------------------------------------------------------------------------------------
def _recording_simulator(base_cls):
    """A Simulator subclass that calls ``recorder(sim, command)`` before every step and can carry the twist of
    the previous leg into ``reset`` (the Navigator resets the simulator at the start of every run)."""

    class RecordingSimulator(base_cls):
        recorder = None
        carry_twist: tuple[float, float] | None = None

        def reset(self, pose=None, goal=None, seed=None):
            obs = super().reset(pose, goal, seed)
            if self.carry_twist is not None:
                v, w = self.carry_twist
                self.state = dataclasses.replace(self.state, v=float(v), omega=float(w))
            return obs

        def step(self, command):
            if self.recorder is not None:
                self.recorder(self, command)
            return super().step(command)

    return RecordingSimulator


class _Recorder:
    """Collects one sample per control step (state before the step, command computed from it)."""

    def __init__(self, expert: ExpertTourer) -> None:
        self.e = expert
        self.rows: dict[str, list] = {k: [] for k in ("cloud", "scan", "cmd", "pose_gt", "pose_odom", "t", "segment")}
        self.segment = 0
        self.t0 = 0.0  # tour time at the start of the current leg
        self.full = False

    def __call__(self, sim, command) -> None:
        e = self.e
        if e.config.max_steps is not None and len(self.rows["cmd"]) >= e.config.max_steps:
            self.full = True
            raise _TourFull
        st = sim.state
        sweep = e.lidar3d.read(sim.packed, 0, st)
        pose_est = e.estimator.update(self.t0 + st.t, e.odom.pose, sweep, e.odom_twist)
        cloud = e.pipeline(sweep.cloud).xyz
        self.rows["cloud"].append(np.asarray(cloud, np.float32))
        self.rows["scan"].append(e.scan_of(sweep.cloud))
        self.rows["cmd"].append((float(command.v), float(command.omega)) if hasattr(command, "v") else command)
        self.rows["pose_gt"].append((st.x, st.y, st.theta))
        self.rows["pose_odom"].append(pose_est)
        self.rows["t"].append(self.t0 + st.t)
        self.rows["segment"].append(self.segment)


class _TourFull(Exception):
    """Raised inside a step when ``max_steps`` samples are recorded (ends the tour early, cleanly)."""


class ExpertTourer:
    """Drives and records tours in one world. ``run(seed)`` returns a :class:`Tour`."""

    def __init__(self, scene, config: ExpertConfig | None = None, seed: int = 0) -> None:
        from lidarnav.navigation.navigator import Navigator, NavigatorConfig
        from lidarnav.perception.pipeline import Pipeline
        from lidarnav.robot import preset
        from lidarnav.sensors import Mount, WheelOdometry
        from lidarnav.sensors.lidar import Lidar3D, Lidar3DConfig
        from lidarnav.sensors.proprio import WheelOdometryConfig
        from lidarnav.sim.simulator import Simulator

        self.scene = scene
        self.config = c = config or ExpertConfig()
        self.seed = int(seed)
        self.robot = preset(c.robot)
        self.max_speed = c.max_speed
        if c.max_speed_range is not None:
            self.max_speed = float(np.random.default_rng([seed, 19]).uniform(*c.max_speed_range))
        ctrl = {"max_vel_x": self.max_speed, **c.controller_params}
        # the demonstrator is an oracle: the privileged true map and pose (never the robot under evaluation)
        self.nav_config = NavigatorConfig(
            map="true",
            localization="ground_truth",
            realism=False,
            dt=c.dt,
            inflation_radius=c.inflation_radius,
            cost_scaling_factor=c.cost_scaling_factor,
            time_limit=c.leg_time_limit,
            xy_goal_tolerance=c.xy_goal_tolerance,
            controller_params=ctrl,
            lidar_height=c.expert_scan_height,
        )
        self.nav = Navigator(scene, self.robot, self.nav_config, seed)
        cls = _recording_simulator(Simulator)
        old = self.nav.sim
        self.sim = cls(scene, self.robot, dict(old.sensors), dt=c.dt, goal_tolerance=0.0)
        self.nav.sim = self.sim
        r = self.robot
        dz = 0.0
        if c.mount_height_jitter > 0:
            dz = float(np.random.default_rng([self.seed, 11]).uniform(-c.mount_height_jitter, c.mount_height_jitter))
        self.lidar_height = r.lidar_mount[2] + dz
        self.lidar_pitch = 0.0
        if c.mount_pitch_jitter > 0:
            self.lidar_pitch = float(np.random.default_rng([self.seed, 29]).uniform(-c.mount_pitch_jitter,
                                                                                    c.mount_pitch_jitter))
        self.lidar3d = Lidar3D(
            Lidar3DConfig(
                mount=Mount(r.lidar_mount[0], r.lidar_mount[1], self.lidar_height, 0.0),
                noise_std=c.lidar_noise,
                seed=seed + 2,
                tilt_deg=(self.lidar_pitch, 0.0),
            )
        )
        self.odom = WheelOdometry(WheelOdometryConfig(slip_std=c.odometry_slip, robot=r, seed=seed + 3))
        self.pipeline = Pipeline.preset(c.pipeline) if c.pipeline in ("paper000",) else Pipeline.resolve(c.pipeline)

    def scan_of(self, sweep_cloud) -> np.ndarray:
        return planar_scan(sweep_cloud, self.config.scan_z_band, self.config.scan_range_max)

    def run(self, rng_seed: int | None = None) -> Tour:
        from lidarnav.learning.estimate import PoseEstimator
        from lidarnav.planning.base import Goal
        from lidarnav.robot import RobotState

        c = self.config
        rng = np.random.default_rng(self.seed if rng_seed is None else rng_seed)
        wps = sample_waypoints(self.scene, self.robot, c, rng)
        stops = tour_stops(wps)
        rec = _Recorder(self)
        self.sim.recorder = rec
        self.sim.carry_twist = None
        start_yaw = float(math.atan2(stops[1, 1] - stops[0, 1], stops[1, 0] - stops[0, 0]) + rng.uniform(-0.5, 0.5))
        pose = (float(stops[0, 0]), float(stops[0, 1]), start_yaw)
        self.odom.reset()
        self.odom.read(self.sim.packed, 0, RobotState(*pose))
        self.odom_twist = (0.0, 0.0)
        self.estimator = PoseEstimator(c.pose_estimate, self.lidar3d)
        # odometry follows every state the simulator reaches, on the tour clock
        orig_step = self.sim.step

        def step_and_odom(command):
            out = orig_step(command)
            st = out.state
            reading = self.odom.read(self.sim.packed, 0, dataclasses.replace(st, t=rec.t0 + st.t))
            self.odom_twist = tuple(float(v) for v in reading.twist)
            return out

        self.sim.step = step_and_odom
        legs = []
        failure = None
        n_keep = 0
        try:
            for k in range(len(stops) - 1):
                rec.segment = k
                goal = Goal(float(stops[k + 1, 0]), float(stops[k + 1, 1]))
                try:
                    res = self.nav.run(pose, goal)
                except _TourFull:
                    legs.append({"segment": k, "success": False, "reason": "max_steps"})
                    n_keep = len(rec.rows["cmd"])
                    failure = "max_steps"
                    break
                legs.append(
                    {
                        "segment": k,
                        "success": bool(res.success),
                        "reason": res.reason,
                        "time_s": round(res.time_s, 2),
                        "path_m": round(res.path_length_m, 3),
                        "min_clearance_m": round(res.min_clearance_m, 3),
                    }
                )
                if not res.success:
                    failure = f"leg {k}: {res.reason}"
                    break
                n_keep = len(rec.rows["cmd"])
                st = self.sim.state
                pose = (st.x, st.y, st.theta)
                self.sim.carry_twist = (st.v, st.omega)
                rec.t0 += st.t
        finally:
            self.sim.step = orig_step
            self.sim.recorder = None
        if c.keep_failed_leg or failure == "max_steps":
            n_keep = len(rec.rows["cmd"])
        arrays = self._arrays(rec, stops, n_keep)
        from lidarnav.learning.diversity import world_diversity_meta

        meta = {
            "world_name": self.scene.name,
            "tour_seed": int(self.seed if rng_seed is None else rng_seed),
            "stops": len(stops),
            "legs": legs,
            "legs_ok": sum(1 for leg in legs if leg["success"]),
            "closed": failure is None,
            "failure": failure,
            "expert": c.to_dict(),
            "lidar_height_m": round(self.lidar_height, 4),
            "lidar_pitch_deg": round(self.lidar_pitch, 4),
            "pose_estimate": c.pose_estimate,
            "max_speed_mps": round(self.max_speed, 4),
            **world_diversity_meta(self.scene),
            "behaviour_thresholds": {"omega": BEHAVIOUR_OMEGA, "v": BEHAVIOUR_V},
        }
        return Tour(arrays, {"waypoints": stops, **meta})

    def _arrays(self, rec: _Recorder, stops: np.ndarray, n: int) -> dict[str, np.ndarray]:
        R = rec.rows
        seg = np.asarray(R["segment"][:n], np.int32)
        pose_gt = np.asarray(R["pose_gt"][:n], np.float64).reshape(-1, 3)
        pose_odom = np.asarray(R["pose_odom"][:n], np.float64).reshape(-1, 3)
        tgt = stops[seg + 1] if n else np.zeros((0, 3))
        cmd = np.asarray(R["cmd"][:n], np.float32).reshape(-1, 2)
        return {
            "cloud": np.asarray(R["cloud"][:n], np.float32).reshape(-1, 1080, 3),
            "scan": np.asarray(R["scan"][:n], np.float32).reshape(-1, SCAN_BINS),
            "target_gt": relative_targets(pose_gt, tgt).astype(np.float32),
            "target_odom": relative_targets(pose_odom, tgt).astype(np.float32),
            "cmd": cmd,
            "pose_gt": pose_gt,
            "pose_odom": pose_odom,
            "t": np.asarray(R["t"][:n], np.float32),
            "episode": np.zeros(n, np.int32),
            "segment": seg,
            "behaviour": quantise_behaviour(cmd),
        }


def record_tour(kind: str, world_seed: int, config: ExpertConfig | None = None, episode: int = 0) -> Tour:
    """Generate world ``kind``/``world_seed`` and record one tour in it (seeded by the world seed)."""
    from lidarnav.learning.diversity import training_world

    c = config or ExpertConfig()
    scene = training_world(kind, int(world_seed), c)
    tour = ExpertTourer(scene, c, seed=int(world_seed) % (2**31)).run()
    tour.arrays["episode"][:] = episode
    tour.meta.update(world_kind=kind, world_seed=int(world_seed), episode=int(episode))
    return tour


def centring_error(scan: np.ndarray, half_window_deg: float = 10.0, max_range: float = SCAN_RANGE_MAX) -> np.ndarray:
    """Per sample: |d_left − d_right| / 2 from a 720-bin scan, d = smallest range within ±``half_window_deg`` of
    ±90° (a robot in the middle of a corridor reads 0); NaN where either side reads no return."""
    s = np.asarray(scan, dtype=np.float64).reshape(-1, SCAN_BINS)
    centres = -180.0 + (np.arange(SCAN_BINS) + 0.5) * 0.5
    left = np.abs(centres - 90.0) <= half_window_deg
    right = np.abs(centres + 90.0) <= half_window_deg
    dl, dr = s[:, left].min(axis=1), s[:, right].min(axis=1)
    out = 0.5 * np.abs(dl - dr)
    out[(dl >= max_range) | (dr >= max_range)] = np.nan
    return out
