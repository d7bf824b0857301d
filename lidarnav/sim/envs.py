"""Gymnasium environments (registered on ``import lidarnav``).

``lidarnav/Nav-v0``: goal reaching in generated worlds. Observation: ``n_bins`` minimum ranges over the
front ``fov`` of a 2D LiDAR (normalised by max_range) + the polar goal (distance / goal_norm, bearing / π),
as in paper 003. Action: Box([-1, 1]²) → v = (a0 + 1)/2 · v_max, ω = a1 · omega_max. Reward: paper 003
eq. 4. Episodes end at the goal or a collision (terminated) or after ``max_steps`` (truncated). Each
reset draws a world from the pool (seeds ``world_seed ...``) and a start/goal pair from the reset seed.
"""

from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from lidarnav.errors import InvalidCommandError
from lidarnav.robot import Command
from lidarnav.sensors.base import Mount
from lidarnav.sensors.lidar import Lidar2D, Lidar2DConfig
from lidarnav.sim.simulator import Simulator
from lidarnav.sim.task import (
    NavTaskConfig,
    StartGoalSampler,
    action_to_twist,
    bin_edges,
    polar_goal,
    reward,
    scan_bins,
    world_pool,
)


def observation_space(config: NavTaskConfig) -> spaces.Box:
    low = np.concatenate([np.zeros(config.n_bins), [0.0, -1.0]]).astype(np.float32)
    high = np.ones(config.obs_dim, dtype=np.float32)
    return spaces.Box(low, high, dtype=np.float32)


ACTION_SPACE = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)


class NavEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self, config: NavTaskConfig | None = None, render_mode: str | None = None, scenes=None, **overrides
    ) -> None:
        config = config or NavTaskConfig()
        if overrides:
            config = replace(config, **overrides)
        self.config = config
        self.render_mode = render_mode
        self.observation_space = observation_space(config)
        self.action_space = ACTION_SPACE
        self._scenes = list(scenes) if scenes is not None else None
        self._sims: dict[int, Simulator] = {}
        self._samplers: dict[int, StartGoalSampler] = {}
        self._edges = bin_edges(config)
        self.sim: Simulator | None = None
        self.world_index = -1
        self.steps = 0

    @property
    def scenes(self) -> list:
        if self._scenes is None:
            self._scenes = world_pool(self.config)
        return self._scenes

    def _sim_for(self, i: int) -> Simulator:
        if i not in self._sims:
            c = self.config
            lidar = Lidar2D(
                Lidar2DConfig(
                    fov=c.fov,
                    n_beams=c.n_beams,
                    max_range=c.max_range,
                    noise_std=c.range_noise,
                    mount=Mount(0, 0, c.lidar_height, 0),
                    seed=None,
                )
            )
            self._sims[i] = Simulator(
                self.scenes[i], c.robot_config, {"scan": lidar}, c.dt, c.goal_radius, record=False
            )
            self._samplers[i] = StartGoalSampler(self.scenes[i], self._sims[i].robot, c.clearance)
        return self._sims[i]

    def _obs(self, scan) -> np.ndarray:
        st = self.sim.state
        d, a = polar_goal(st.x, st.y, st.theta, *self.sim.goal, self.config.goal_norm)
        out = np.empty(self.config.obs_dim, dtype=np.float32)
        out[:-2] = scan_bins(scan.ranges, self._edges, self.config.max_range)
        out[-2] = d
        out[-1] = a
        return out

    def _info(self, collided=False, reached=False) -> dict:
        st = self.sim.state
        return {
            "pose": np.array([st.x, st.y, st.theta]),
            "goal": np.array(self.sim.goal),
            "distance": self.sim.goal_distance(),
            "collision": collided,
            "goal_reached": reached,
            "world": self.world_index,
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = options or {}
        rng = self.np_random
        self.world_index = int(options.get("world", rng.integers(len(self.scenes))))
        self.sim = self._sim_for(self.world_index)
        if "start" in options and "goal" in options:
            start, goal = tuple(options["start"]), tuple(options["goal"])
        else:
            c = self.config
            start, goal = self._samplers[self.world_index].sample(rng, c.min_goal_dist, c.max_goal_dist)
        obs = self.sim.reset(start, goal, seed=int(rng.integers(2**31)))
        self.steps = 0
        return self._obs(obs["scan"]), self._info()

    def step(self, action):
        if self.sim is None:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(action, dtype=float).reshape(-1)
        if a.shape != (2,) or not np.all(np.isfinite(a)):
            raise InvalidCommandError(f"action must be 2 finite numbers, got {action!r}")
        v, w = action_to_twist(a, self.config)
        res = self.sim.step(Command(float(v), float(w)))
        self.steps += 1
        r = float(reward(self.config, res.state.v, res.state.omega, res.collided, res.reached_goal))
        truncated = self.steps >= self.config.max_steps and not res.done
        return self._obs(res.observation["scan"]), r, res.done, truncated, self._info(res.collided, res.reached_goal)

    def render(self):
        if self.render_mode != "rgb_array" or self.sim is None:
            return None
        from lidarnav.sim.render import render_episode_frame

        return render_episode_frame(self.sim)


def register_envs() -> None:
    ids = gym.envs.registry
    if "lidarnav/Nav-v0" not in ids:
        gym.register(id="lidarnav/Nav-v0", entry_point="lidarnav.sim.envs:NavEnv", max_episode_steps=None)
    if "lidarnav/NavOffice-v0" not in ids:
        gym.register(
            id="lidarnav/NavOffice-v0",
            entry_point="lidarnav.sim.envs:NavEnv",
            kwargs={"world_kinds": ("office", "corridor")},
        )
    if "lidarnav/NavMixed-v0" not in ids:
        gym.register(
            id="lidarnav/NavMixed-v0",
            entry_point="lidarnav.sim.envs:NavEnv",
            kwargs={"world_kinds": ("cluttered", "corridor", "office", "hall", "warehouse", "maze")},
        )
