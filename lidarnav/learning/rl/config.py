"""The ``lidarnav train td3`` configuration (YAML): task, conditions, TD3 settings, schedule.

Every field has a default (``configs/td3/*.yaml`` set the runs of docs/BENCHMARKS.md). Unknown keys, wrong
types and out-of-range values are a :class:`~lidarnav.errors.ConfigError` naming the file and the field.

World seeds: the training pool is ``task.world_seed + i`` (i < ``task.pool_size``), the validation pool (for
the CSV log and ``best.pt``; tuned on, so not unseen) ``val_world_seed + i``; both must lie in the training
range (< 10⁹) and must not overlap. ``lidarnav eval rl`` draws its worlds at 10⁹ and above.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

from lidarnav.errors import ConfigError

__all__ = ["TD3TrainConfig", "load_config"]

EVAL_SEED_BASE = 1_000_000_000


@dataclass(frozen=True)
class TD3TrainConfig:
    run_dir: str = "out/td3/run"
    seed: int = 0
    # NavTaskConfig fields (lidarnav.sim.task): the paper's 21 bins over 180°, polar goal, eq. 4, 500 steps
    task: dict = field(
        default_factory=lambda: {
            "world_kinds": ["cluttered"],
            "world_seed": 190_000_000,
            "pool_size": 200,
            "range_noise": 0.03,  # Gaussian sensor noise (m, per beam)
            "max_steps": 500,
        }
    )
    realism: bool = True  # the realism layer of the robot's preset (latency, scan delay, motor lag, slip)
    realism_params: dict = field(default_factory=dict)
    n_envs: int = 16
    net_arch: tuple[int, int] = (800, 600)
    learning_rate: float = 1e-3
    batch_size: int = 256
    buffer_size: int = 300_000
    gamma: float = 0.99
    tau: float = 0.005
    policy_delay: int = 2
    target_policy_noise: float = 0.2
    target_noise_clip: float = 0.5
    train_freq: int = 1  # vector steps (each n_envs env steps) between updates
    gradient_steps: int = 1  # gradient steps per update
    learning_starts: int = 5_000  # env steps of random actions first
    # Gaussian exploration noise on the actions (std in action units), decaying linearly over decay_steps
    noise_start: float = 0.5
    noise_end: float = 0.1
    noise_decay_steps: int = 200_000
    delayed_reward_window: int = 0  # paper 003 §4.3 uses 10 (lidarnav.learning.rl.buffer)
    total_steps: int = 300_000  # env steps
    log_every: int = 10_000  # env steps between CSV rows
    val_every: int = 20_000  # env steps between validation runs (0: none)
    val_episodes: int = 100
    val_world_seed: int = 191_000_000
    val_pool_size: int = 50
    checkpoint_every: int = 50_000
    tensorboard: bool = False
    threads: int = 1

    def __post_init__(self) -> None:
        for f in (
            "n_envs",
            "batch_size",
            "buffer_size",
            "policy_delay",
            "train_freq",
            "total_steps",
            "log_every",
            "val_episodes",
            "val_pool_size",
            "checkpoint_every",
            "threads",
        ):
            v = getattr(self, f)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                raise ConfigError(f"td3 config: {f} must be an integer >= 1, got {v!r}")
        for f in ("gradient_steps", "learning_starts", "noise_decay_steps", "delayed_reward_window", "val_every"):
            v = getattr(self, f)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 0):
                raise ConfigError(f"td3 config: {f} must be an integer >= 0, got {v!r}")
        for f in (
            "learning_rate",
            "gamma",
            "tau",
            "target_policy_noise",
            "target_noise_clip",
            "noise_start",
            "noise_end",
        ):
            v = getattr(self, f)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"td3 config: {f} must be a finite number >= 0, got {v!r}")
        if not (0 < self.gamma <= 1 and 0 < self.tau <= 1 and self.learning_rate > 0):
            raise ConfigError("td3 config: need 0 < gamma <= 1, 0 < tau <= 1, learning_rate > 0")
        if len(self.net_arch) != 2 or not all(isinstance(h, int) and h >= 1 for h in self.net_arch):
            raise ConfigError(f"td3 config: net_arch must be two hidden sizes, got {self.net_arch!r}")
        if not isinstance(self.task, dict):
            raise ConfigError(f"td3 config: task must be a mapping of NavTaskConfig fields, got {self.task!r}")
        tr = self.task_config()
        for name, base, n in (
            ("task.world_seed", tr.world_seed, tr.pool_size),
            ("val_world_seed", self.val_world_seed, self.val_pool_size),
        ):
            if not (0 <= base and base + n <= EVAL_SEED_BASE):
                raise ConfigError(f"td3 config: {name} pool [{base}, {base + n}) must lie in the training range < 10^9")
        a0, a1 = tr.world_seed, tr.world_seed + tr.pool_size
        if a0 < self.val_world_seed + self.val_pool_size and self.val_world_seed < a1:
            raise ConfigError("td3 config: the training and validation world pools overlap")

    def task_config(self, **over):
        from lidarnav.sim.task import NavTaskConfig

        d = dict(self.task)
        if "world_kinds" in d:
            d["world_kinds"] = tuple(d["world_kinds"])
        try:
            return NavTaskConfig(**{**d, **over})
        except TypeError as e:
            raise ConfigError(f"td3 config: task: {e}") from None

    def realism_config(self, seed: int | None = None):
        if not self.realism:
            return None
        from lidarnav.sim.realism import realism_config

        tc = self.task_config()
        robot = tc.robot if isinstance(tc.robot, str) else tc.robot.name
        return realism_config(robot, self.realism_params, seed)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["net_arch"] = list(self.net_arch)
        return d


def load_config(path: Path | str, **over) -> TD3TrainConfig:
    from lidarnav.fileio import read_yaml_mapping

    p = Path(path)
    d = read_yaml_mapping(p, "td3 config", "td3 config")
    d.update(over)
    known = {f.name for f in fields(TD3TrainConfig)}
    bad = sorted(set(d) - known)
    if bad:
        raise ConfigError(f"{p}: unknown td3 config fields {bad}; known: {sorted(known)}")
    if "net_arch" in d:
        d["net_arch"] = tuple(d["net_arch"])
    if "task" in d:
        d["task"] = {**TD3TrainConfig().task, **(d["task"] or {})}
    try:
        return TD3TrainConfig(**d)
    except ConfigError as e:
        raise ConfigError(f"{p}: {e}") from None
