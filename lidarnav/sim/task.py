"""The goal-reaching task shared by the Gymnasium env and VecSim: world pools, start/goal sampling,
the paper-003 observation (N-bin minimum ranges over the front field of view + polar goal) and the
paper-003 reward (eq. 4: r_goal at the goal, r_collision on contact, v − |ω| otherwise).

Train and test worlds are different seeds: a pool is ``world_seed, world_seed + 1, ...``; keep the
training and evaluation ``world_seed`` ranges disjoint (see :data:`TRAIN_WORLD_SEED` and
:data:`TEST_WORLD_SEED`). The project-wide rule (``lidarnav.learning.collect``): training worlds lie below
10⁹, evaluation worlds at 10⁹ and above; the test pool starts inside the evaluation range, so no training
collection of any method can produce one of its worlds.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from lidarnav.errors import ConfigError, SpawnError
from lidarnav.robot import RobotConfig, preset

TRAIN_WORLD_SEED = 0
TEST_WORLD_SEED = 1_500_000_000  # >= 10⁹: the evaluation range (it was 1_000_000, a paper-000 training world)


@dataclass(frozen=True)
class NavTaskConfig:
    robot: str | RobotConfig = "p3dx"
    v_max: float = 0.5  # action a0 in [-1, 1] maps to v in [0, v_max] (paper 003 scales tanh outputs)
    omega_max: float = 1.0  # action a1 in [-1, 1] maps to ω in [-omega_max, omega_max]
    dt: float = 0.1
    n_beams: int = 180
    fov: float = math.pi  # front field of view of the scan the bins are taken from
    n_bins: int = 21  # paper 003: 21 values over 180°
    max_range: float = 10.0
    range_noise: float = 0.0
    lidar_height: float = 0.3
    goal_radius: float = 0.3  # η_D
    goal_norm: float = 10.0  # goal distance is divided by this and clipped to 1
    r_goal: float = 100.0
    r_collision: float = -100.0
    max_steps: int = 500
    world_kinds: tuple[str, ...] = ("cluttered",)
    world_seed: int = TRAIN_WORLD_SEED
    pool_size: int = 8
    world_params: dict = field(default_factory=dict)
    min_goal_dist: float = 1.0
    max_goal_dist: float = 8.0
    clearance: float = 0.1  # extra free margin around sampled starts and goals

    def __post_init__(self) -> None:
        if self.n_bins < 1 or self.n_beams < self.n_bins:
            raise ConfigError(f"need 1 <= n_bins <= n_beams, got n_bins={self.n_bins}, n_beams={self.n_beams}")
        if self.pool_size < 1:
            raise ConfigError("pool_size must be >= 1")
        if not self.world_kinds:
            raise ConfigError("world_kinds must name at least one generator")
        if not (0 < self.min_goal_dist < self.max_goal_dist):
            raise ConfigError("need 0 < min_goal_dist < max_goal_dist")

    @property
    def robot_config(self) -> RobotConfig:
        return self.robot if isinstance(self.robot, RobotConfig) else preset(self.robot)

    @property
    def obs_dim(self) -> int:
        return self.n_bins + 2

    def to_dict(self) -> dict:
        d = asdict(self)
        d["world_kinds"] = list(self.world_kinds)
        if isinstance(self.robot, RobotConfig):
            d["robot"] = self.robot.to_dict()
        return d


def world_pool(config: NavTaskConfig) -> list:
    """The pool's scenes: kind i % len(kinds) with seed world_seed + i."""
    from lidarnav.world.generators import generate

    kinds = config.world_kinds
    return [
        generate(kinds[i % len(kinds)], config.world_seed + i, **config.world_params) for i in range(config.pool_size)
    ]


class StartGoalSampler:
    """Samples collision-free start poses and reachable goals in one scene.

    Free space is the scene rasterised at 0.1 m over the robot's height band and inflated by the
    robot's bounding radius + ``clearance``; start and goal are drawn from one connected component.
    """

    def __init__(self, scene, robot: RobotConfig, clearance: float = 0.1, resolution: float = 0.1) -> None:
        grid = scene.occupancy_grid(resolution, (scene.ground_z + 0.02, scene.ground_z + robot.height), mode="touch")
        free = ~grid.inflate(robot.bounding_radius + clearance).data
        labels = grid.__class__(~free, resolution, grid.origin).components()
        self.grid = grid
        iy, ix = np.nonzero(free)
        if ix.size == 0:
            raise SpawnError(f"scene {scene.name!r} has no free space for robot {robot.name!r}")
        self.labels = labels[iy, ix]
        xs, ys = grid.cell_to_world(ix, iy)
        self.xy = np.column_stack([xs, ys])

    def sample(self, rng: np.random.Generator, min_dist: float, max_dist: float, tries: int = 64):
        """(x, y, yaw) start and (x, y) goal, min_dist <= |goal - start| <= max_dist when possible."""
        n = self.xy.shape[0]
        best = None
        for _ in range(tries):
            i = int(rng.integers(n))
            same = np.flatnonzero(self.labels == self.labels[i])
            cand = same[rng.integers(same.size, size=min(32, same.size))]
            d = np.hypot(*(self.xy[cand] - self.xy[i]).T)
            ok = cand[(d >= min_dist) & (d <= max_dist)]
            if ok.size:
                j = int(ok[0])
                best = (i, j)
                break
            if best is None and same.size > 1:
                best = (i, int(cand[np.argmax(d)]))
        if best is None:
            raise SpawnError("could not sample a start and a distinct reachable goal")
        i, j = best
        yaw = float(rng.uniform(-math.pi, math.pi))
        return (float(self.xy[i, 0]), float(self.xy[i, 1]), yaw), (float(self.xy[j, 0]), float(self.xy[j, 1]))


def bin_edges(config: NavTaskConfig) -> np.ndarray:
    """Start index of each of the n_bins groups of beams (for np.minimum.reduceat)."""
    return np.linspace(0, config.n_beams, config.n_bins + 1).astype(np.int64)[:-1]


def scan_bins(ranges: np.ndarray, edges: np.ndarray, max_range: float) -> np.ndarray:
    """Minimum range in each bin, no-return (inf / NaN) read as max_range, normalised to [0, 1]."""
    r = np.where(np.isfinite(ranges), ranges, max_range)
    return np.minimum(np.minimum.reduceat(r, edges, axis=-1), max_range) / max_range


def polar_goal(x, y, theta, gx, gy, norm: float):
    """(distance / norm clipped to 1, bearing / π) of the goal in the robot frame."""
    dx = gx - x
    dy = gy - y
    d = np.minimum(np.hypot(dx, dy) / norm, 1.0)
    a = (np.arctan2(dy, dx) - theta + np.pi) % (2 * np.pi) - np.pi
    return d, a / np.pi


def action_to_twist(action, config: NavTaskConfig):
    a = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
    return 0.5 * (a[..., 0] + 1.0) * config.v_max, a[..., 1] * config.omega_max


def reward(config: NavTaskConfig, v, omega, collided, reached):
    """Paper 003, eq. 4."""
    base = v - np.abs(omega)
    return np.where(reached, config.r_goal, np.where(collided, config.r_collision, base))
