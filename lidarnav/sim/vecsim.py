"""VecSim: many independent goal-reaching environments stepped at once.

All worlds of the pool are packed into one set of arrays, so a single numba call moves every robot
(limits, exact arc, footprint collision swept along the arc with the robot resting at contact) and a
single parallel ray-casting call scans for all of them. Environments that end (goal, collision, step
limit) are reset in the same step (their final observation is returned in ``infos["final_obs"]``),
each with a new world from the pool and a new start/goal. ``NavVecEnv`` exposes it as a
``gymnasium.vector.VectorEnv``.
"""

from __future__ import annotations

import math
from dataclasses import replace

import gymnasium as gym
import numba as nb
import numpy as np

from lidarnav.errors import InvalidCommandError
from lidarnav.sensors.lidar import beam_angles
from lidarnav.sensors.raycast import PackedScenes, RayFan, cast_fan
from lidarnav.sim.collision import SWEEP_TOL, arc_pose, swept_contact
from lidarnav.sim.envs import ACTION_SPACE, observation_space
from lidarnav.sim.task import (
    NavTaskConfig,
    StartGoalSampler,
    action_to_twist,
    bin_edges,
    reward,
    world_pool,
)


@nb.njit(cache=True)
def _step_all(A, scene_ids, state, cmd, lim, dt, fp_kind, rad, hl, hw, zlo, zhi, active, collided):
    """state (N, 5) [x, y, θ, v, ω] updated in place; lim = [min_v, max_v, max_ω, max_acc, max_α].

    The footprint is checked along the whole arc of the step (:func:`swept_contact`, to SWEEP_TOL):
    a robot whose arc touches a solid rests at the last free pose before the contact, with zero
    velocities and ``collided[i]`` set."""
    for i in range(state.shape[0]):
        collided[i] = False
        if not active[i]:
            continue
        x, y, th, v, w = state[i, 0], state[i, 1], state[i, 2], state[i, 3], state[i, 4]
        vt = min(max(cmd[i, 0], lim[0]), lim[1])
        wt = min(max(cmd[i, 1], -lim[2]), lim[2])
        dv = lim[3] * dt
        dw = lim[4] * dt
        vn = v + min(max(vt - v, -dv), dv)
        wn = w + min(max(wt - w, -dw), dw)
        frac, prim = swept_contact(A, scene_ids[i], x, y, th, vn, wn, dt, fp_kind, rad, hl, hw, zlo, zhi, SWEEP_TOL)
        if prim >= 0:
            nx, ny, nth = arc_pose(x, y, th, vn, wn, frac * dt)
            vn = 0.0
            wn = 0.0
            collided[i] = True
        else:
            nx, ny, nth = arc_pose(x, y, th, vn, wn, dt)
        state[i, 0] = nx
        state[i, 1] = ny
        state[i, 2] = (nth + math.pi) % (2 * math.pi) - math.pi
        state[i, 3] = vn
        state[i, 4] = wn


@nb.njit(cache=True)
def _fill_obs(s, edges, n_beams, max_range, state, goal, goal_norm, out):
    """out[:, :n_bins] = per-bin minimum range / max_range (no return = max_range); out[:, -2:] = polar goal."""
    nbins = edges.shape[0]
    for i in range(s.shape[0]):
        for b in range(nbins):
            e1 = edges[b + 1] if b + 1 < nbins else n_beams
            m = max_range
            for k in range(edges[b], e1):
                v = s[i, k]
                if v < m:
                    m = v
            out[i, b] = m / max_range
        dx = goal[i, 0] - state[i, 0]
        dy = goal[i, 1] - state[i, 1]
        out[i, nbins] = min(math.sqrt(dx * dx + dy * dy) / goal_norm, 1.0)
        a = math.atan2(dy, dx) - state[i, 2]
        out[i, nbins + 1] = ((a + math.pi) % (2 * math.pi) - math.pi) / math.pi


class VecSim:
    """``num_envs`` goal-reaching environments over a pool of worlds (see :class:`NavTaskConfig`)."""

    def __init__(
        self, num_envs: int = 64, config: NavTaskConfig | None = None, seed: int = 0, scenes=None, **overrides
    ) -> None:
        config = config or NavTaskConfig()
        if overrides:
            config = replace(config, **overrides)
        self.config = c = config
        self.num_envs = int(num_envs)
        self.scenes = list(scenes) if scenes is not None else world_pool(c)
        self.packed = PackedScenes(self.scenes)
        self.robot = r = c.robot_config
        self.samplers = [StartGoalSampler(s, r, c.clearance) for s in self.scenes]
        self.fan = RayFan(beam_angles(c.fov, c.n_beams), 0.0, c.max_range)
        self.edges = bin_edges(c)
        self._lim = np.array(
            [
                0.0 if r.min_v > 0 else max(r.min_v, 0.0),
                min(r.max_v, c.v_max),
                min(r.max_omega, c.omega_max),
                r.max_acc,
                r.max_alpha,
            ]
        )
        self._fp = (0, r.radius, 0.0, 0.0) if r.footprint == "circle" else (1, 0.0, 0.5 * r.length, 0.5 * r.width)
        g = min(s.ground_z for s in self.scenes)
        self._band = (g + 0.02, g + r.height)
        self._glass = self.packed.has_partial
        n = self.num_envs
        self.state = np.zeros((n, 5))
        self.goal = np.zeros((n, 2))
        self.scene_ids = np.zeros(n, np.int64)
        self.steps = np.zeros(n, np.int64)
        self._active = np.ones(n, bool)
        self._collided = np.zeros(n, bool)
        self._origins = np.zeros((n, 4))
        self.rng = np.random.default_rng(seed)
        self.last_ranges = np.zeros((n, c.n_beams))

    @property
    def obs_dim(self) -> int:
        return self.config.obs_dim

    def _reset_envs(self, idx: np.ndarray) -> None:
        c = self.config
        for i in idx:
            k = int(self.rng.integers(len(self.scenes)))
            (x, y, yaw), goal = self.samplers[k].sample(self.rng, c.min_goal_dist, c.max_goal_dist)
            self.scene_ids[i] = k
            self.state[i] = (x, y, yaw, 0.0, 0.0)
            self.goal[i] = goal
            self.steps[i] = 0

    def _observe(self, idx=None) -> np.ndarray:
        c = self.config
        st = self.state if idx is None else self.state[idx]
        sid = self.scene_ids if idx is None else self.scene_ids[idx]
        o = np.empty((st.shape[0], 4))
        o[:, 0] = st[:, 0]
        o[:, 1] = st[:, 1]
        o[:, 2] = c.lidar_height
        o[:, 3] = st[:, 2]
        u = self.rng.random((st.shape[0], c.n_beams)) if self._glass else None
        s, _, _ = cast_fan(self.packed, sid, o, self.fan, u)
        if c.range_noise > 0:
            s = s + self.rng.normal(0.0, c.range_noise, s.shape)
        if idx is None:
            self.last_ranges = s
        else:
            self.last_ranges[idx] = s
        obs = np.empty((st.shape[0], c.obs_dim), np.float32)
        g = self.goal if idx is None else self.goal[idx]
        _fill_obs(s, self.edges, c.n_beams, c.max_range, st, g, c.goal_norm, obs)
        return obs

    def reset(self, seed: int | None = None) -> np.ndarray:
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self._reset_envs(np.arange(self.num_envs))
        return self._observe()

    def step(self, actions: np.ndarray):
        """actions (N, 2) in [-1, 1]. Returns obs, rewards, terminated, truncated, infos."""
        c = self.config
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (self.num_envs, 2):
            raise InvalidCommandError(f"actions must have shape ({self.num_envs}, 2), got {a.shape}")
        if not np.all(np.isfinite(a)):
            bad = np.flatnonzero(~np.all(np.isfinite(a), axis=1))
            raise InvalidCommandError(f"actions of envs {bad[:8].tolist()} are not finite")
        v, w = action_to_twist(a, c)
        cmd = np.column_stack([v, w])
        kind, rad, hl, hw = self._fp
        _step_all(
            self.packed.arrays,
            self.scene_ids,
            self.state,
            cmd,
            self._lim,
            c.dt,
            kind,
            rad,
            hl,
            hw,
            self._band[0],
            self._band[1],
            self._active,
            self._collided,
        )
        self.steps += 1
        obs = self._observe()
        dist = np.hypot(self.goal[:, 0] - self.state[:, 0], self.goal[:, 1] - self.state[:, 1])
        reached = dist <= c.goal_radius
        collided = self._collided.copy()
        rew = reward(c, self.state[:, 3], self.state[:, 4], collided, reached).astype(np.float32)
        terminated = reached | collided
        truncated = (self.steps >= c.max_steps) & ~terminated
        done = terminated | truncated
        infos = {"goal_reached": reached, "collision": collided, "distance": dist}
        if done.any():
            idx = np.flatnonzero(done)
            infos["final_obs"] = obs[idx].copy()
            infos["final_index"] = idx
            self._reset_envs(idx)
            obs[idx] = self._observe(idx)
        return obs, rew, terminated, truncated, infos


class NavVecEnv(gym.vector.VectorEnv):
    """A ``gymnasium.vector.VectorEnv`` over :class:`VecSim` (same-step autoreset)."""

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int = 64, config: NavTaskConfig | None = None, seed: int = 0, **kw) -> None:
        self.sim = VecSim(num_envs, config, seed, **kw)
        self.num_envs = num_envs
        self.single_observation_space = observation_space(self.sim.config)
        self.single_action_space = ACTION_SPACE
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, num_envs)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        return self.sim.reset(seed), {}

    def step(self, actions):
        return self.sim.step(actions)
