"""Simulated VLP-16 sequences with ground truth for benchmarking 3D LiDAR odometry.

A P3-DX with a VLP-16 (mount 0.6 m up) drives through a generated world in the
:class:`~lidarnav.sim.simulator.Simulator`, one sweep per simulator step (``dt = 0.1`` s: the sensor's 10 Hz):
through a warehouse along :func:`lidarnav.eval.mapbuild.mapping_route` (both ends of every aisle), elsewhere
from the start region to the goal region by cost-aware A*, and back the same way, twice. The route is followed
by pure pursuit (turns in place where it bends sharply), so a sequence mixes straight runs with fast rotations.
The ground truth is the sensor pose ``T_world_lidar`` of every sweep, expressed in the first sweep's frame (as
odometry estimates are).
Motion is planar (the simulator's robots are); sweeps are taken without motion distortion unless asked, so no
method needs deskewing.

``simulate_sequence(SimSequenceConfig(kind="warehouse", seed=1, n_sweeps=500))`` → :class:`SimSequence`;
``load_or_simulate`` keeps a copy in a ``.npz`` cache (atomic write) so a benchmark simulates each sequence once.
"""

from __future__ import annotations

import io
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.fileio import atomic_write_bytes


@dataclass(frozen=True)
class SimSequenceConfig:
    """kind / seed: the generated world; n_sweeps: sweeps to record (the route is cut there, or ends first);
    speed (m/s), dt (s, one sweep per step); n_azimuth, noise_std (m), motion_distortion: the VLP-16."""

    kind: str = "warehouse"
    seed: int = 1
    n_sweeps: int = 500
    speed: float = 1.0
    dt: float = 0.1
    n_azimuth: int = 1800
    noise_std: float = 0.01
    motion_distortion: bool = False

    def __post_init__(self) -> None:
        if isinstance(self.n_sweeps, bool) or not isinstance(self.n_sweeps, int) or self.n_sweeps < 2:
            raise ConfigError(f"SimSequenceConfig.n_sweeps must be an integer >= 2, got {self.n_sweeps!r}")
        for name in ("speed", "dt"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"SimSequenceConfig.{name} must be a finite number > 0, got {v!r}")
        if not (math.isfinite(self.noise_std) and self.noise_std >= 0):
            raise ConfigError(f"SimSequenceConfig.noise_std must be >= 0, got {self.noise_std!r}")

    @property
    def name(self) -> str:
        return f"{self.kind}-{self.seed}"


@dataclass
class SimSequence:
    """Sweeps (sensor frame, float32 (N_i, 3)) and ground truth ``T_world_lidar`` (n, 4, 4), first = identity."""

    config: SimSequenceConfig
    clouds: list[np.ndarray]
    gt: np.ndarray

    @property
    def length_m(self) -> float:
        return float(np.sum(np.linalg.norm(np.diff(self.gt[:, :3, 3], axis=0), axis=1)))


def _route(scene, robot) -> np.ndarray:
    from lidarnav.eval.mapbuild import mapping_route
    from lidarnav.planning.astar import GridPlanner
    from lidarnav.planning.costmap import Costmap

    if any(s.material == "shelf" for s in scene.solids):
        return mapping_route(scene, robot)
    if scene.start is None or scene.goal is None:
        raise ConfigError("simulate_sequence: the world has neither shelves nor start and goal regions")
    costmap = Costmap.from_scene(
        scene,
        0.1,
        (scene.ground_z + 0.02, scene.ground_z + robot.height + 0.1),
        inscribed_radius=robot.bounding_radius + 0.05,
        inflation_radius=1.2,
        cost_scaling_factor=2.0,
    )
    planner = GridPlanner("astar", cost_aware=True, smooth=False, spacing=0.1, goal_tolerance=1.5, start_tolerance=1.0)
    a, b = np.asarray(scene.start.center, float), np.asarray(scene.goal.center, float)
    there = planner.plan(costmap, a, b)
    if not there.success:
        raise ConfigError(f"simulate_sequence: no path from start to goal: {there.reason}")
    path = there.path
    return np.concatenate([path, path[-2::-1], path[1:], path[-2::-1]])  # there and back, twice


def simulate_sequence(cfg: SimSequenceConfig) -> SimSequence:
    """Drive the route and record ``cfg.n_sweeps`` sweeps (fewer if the route ends first) with ground truth."""
    from lidarnav.eval.mapbuild import _Follower
    from lidarnav.robot import preset
    from lidarnav.sensors.lidar import Lidar3D, Lidar3DConfig
    from lidarnav.sim.simulator import Simulator
    from lidarnav.slam.posegraph3d import se2_to_T
    from lidarnav.world.generators import generate

    robot = preset("p3dx")
    scene = generate(cfg.kind, cfg.seed)
    route = _route(scene, robot)
    lidar = Lidar3D(
        Lidar3DConfig(
            n_azimuth=cfg.n_azimuth, noise_std=cfg.noise_std, motion_distortion=cfg.motion_distortion, seed=cfg.seed
        )
    )
    sim = Simulator(scene, robot, {}, dt=cfg.dt)
    k = min(5, len(route) - 1)
    sim.reset(
        (float(route[0, 0]), float(route[0, 1]), math.atan2(route[k, 1] - route[0, 1], route[k, 0] - route[0, 0]))
    )
    follow = _Follower(route, 0.7, min(cfg.speed, robot.max_v), robot.max_omega)
    clouds, poses = [], []
    for _ in range(cfg.n_sweeps):
        st = sim.state
        clouds.append(lidar.read(sim.packed, 0, st).cloud.xyz.astype(np.float32))
        o = lidar.mount.world_origin(st)
        poses.append(se2_to_T(o[0], o[1], o[3], o[2]))
        if follow.done(st.x, st.y):
            break
        r = sim.step(follow.command(st.x, st.y, st.theta))
        if r.collided:
            raise ConfigError(
                f"simulate_sequence: the robot touched solid {r.contact_solid} at "
                f"({st.x:.2f}, {st.y:.2f}) in {cfg.name}"
            )
    gt = np.stack(poses)
    return SimSequence(cfg, clouds, np.linalg.inv(gt[0]) @ gt)


def load_or_simulate(cfg: SimSequenceConfig, cache_dir=None) -> SimSequence:
    """:func:`simulate_sequence`, cached as ``<cache_dir>/<kind>-<seed>-<hash>.npz`` when ``cache_dir`` is given."""
    if cache_dir is None:
        return simulate_sequence(cfg)
    import hashlib
    import json

    tag = hashlib.sha1(json.dumps(asdict(cfg), sort_keys=True).encode()).hexdigest()[:10]
    path = Path(cache_dir) / f"{cfg.name}-{tag}.npz"
    if path.is_file():
        with np.load(path) as z:
            n = int(z["n"])
            return SimSequence(cfg, [z[f"c{i}"] for i in range(n)], z["gt"])
    seq = simulate_sequence(cfg)
    buf = io.BytesIO()
    np.savez(buf, n=len(seq.clouds), gt=seq.gt, **{f"c{i}": c for i, c in enumerate(seq.clouds)})
    atomic_write_bytes(path, buf.getvalue())
    return seq
