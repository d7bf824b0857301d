"""VecSim: many independent goal-reaching environments stepped at once.

All worlds of the pool are packed into one set of arrays, so a single numba call moves every robot
(limits, exact arc, footprint collision swept along the arc with the robot resting at contact) and a
single parallel ray-casting call scans for all of them. Environments that end (goal, collision, step
limit) are reset in the same step (their final observation is returned in ``infos["final_obs"]``, their
final true state [x, y, θ, v, ω] in ``infos["final_state"]``), each with a new world from the pool and a new
start/goal. ``NavVecEnv`` exposes it as a ``gymnasium.vector.VectorEnv``.

Real conditions. ``VecSim(..., realism=RealismConfig(...))`` (e.g. ``realism_for(robot)``; default None: the
ideal arc above, unchanged) applies the realism layer of :mod:`lidarnav.sim.realism` exactly as the
single-robot :class:`~lidarnav.sim.simulator.Simulator` does (``Simulator._step_real``, ``state_at``,
``observe``), for all environments in one numba call (:func:`_step_all_real`):

- each env keeps a small fixed-size queue of commands in flight (arrival time, v, ω): the command of a step
  issued at the env's time t acts from ``t + latency + N(0, jitter)`` (clipped at 0, never before the previous
  command's arrival; the draw is also capped at latency + 8·jitter so the queue cannot overflow);
- the step is integrated in substeps of ``dt / round(dt / substep)``: the wheel twist follows the active
  command through the first-order lag ``alpha = 1 - exp(-h / motor_tau)`` within the velocity, acceleration
  and wheel-speed limits (:meth:`~lidarnav.robot.DiffDrive.limit`); the body twist is the wheel twist times
  the episode's (k_v, k_w) (:func:`~lidarnav.sim.realism.episode_slip`, drawn at every env reset) times
  ``1 + N(0, slip_noise)`` per substep; every substep arc is swept for collision (a contact rests the robot
  there with zero wheel and body twist and sets the collided flag);
- the LiDAR of the observation is cast from the pose the robot had ``scan_delay`` before the step's end
  (linear between the recorded substep poses of a short per-env history ring, which reaches back over
  earlier steps when scan_delay exceeds dt; the start pose before the episode began). The goal part of the
  observation is computed from the current *true* pose: VecSim trains with the true relative goal; an
  estimated pose (odometry, scan matching) is the evaluators' business.

All random draws of the realism layer (jitter, slip per episode, the (N, n_sub, 2) slip noise per step) come
from one numpy Generator per VecSim seeded by ``realism.seed`` or else ``seed + 7919`` (as the Simulator),
separate from the start/goal stream, so the same seed gives the same trajectories and the starts and goals
are the same with and without realism; the kernel itself draws nothing. ``wheel_v`` / ``wheel_omega`` are the
per-env wheel twist (what wheel odometry measures) beside the true body twist ``state[:, 3:5]``.
"""

from __future__ import annotations

import math
from dataclasses import replace

import gymnasium as gym
import numba as nb
import numpy as np

from lidarnav.errors import ConfigError, InvalidCommandError
from lidarnav.sensors.lidar import beam_angles
from lidarnav.sensors.raycast import PackedScenes, RayFan, cast_fan
from lidarnav.sim.collision import SWEEP_TOL, arc_pose, swept_contact
from lidarnav.sim.envs import ACTION_SPACE, observation_space
from lidarnav.sim.realism import RealismConfig, episode_slip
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
def _push_hist(hist, h_start, h_len, i, t, x, y, th):
    """Append (t, x, y, θ) to env i's history ring (the oldest entry is dropped when it is full)."""
    H = hist.shape[1]
    if h_len[i] < H:
        k = (h_start[i] + h_len[i]) % H
        h_len[i] += 1
    else:
        k = h_start[i]
        h_start[i] = (k + 1) % H
    hist[i, k, 0] = t
    hist[i, k, 1] = x
    hist[i, k, 2] = y
    hist[i, k, 3] = th


@nb.njit(cache=True)
def _step_all_real(
    A, scene_ids, state, wheel, cmd, lat, noise, slip, clock, last_arrival, current, queue, q_start, q_len,
    hist, h_start, h_len, scan_pose, lim, wheel_lim, dt, n_sub, alpha, scan_delay,
    fp_kind, rad, hl, hw, zlo, zhi, active, collided,
):  # fmt: skip
    """One control step of every env through the realism layer — the numba twin of ``Simulator._step_real``.

    Per env i (all arrays indexed by i first, updated in place): ``state`` [x, y, θ, v, ω] (true body twist),
    ``wheel`` [v, ω] (wheel twist), ``cmd`` the command issued now at ``clock[i]``, ``lat`` its latency
    (jitter included), ``noise`` (n_sub, 2) per-substep slip noise, ``slip`` the episode's (k_v, k_w),
    ``last_arrival`` / ``current`` (v, ω) / ``queue`` (Q, 3) [arrival, v, ω] ring from ``q_start`` holding
    ``q_len`` commands in flight; ``hist`` (H, 4) [t, x, y, θ] ring of recorded substep poses; ``scan_pose``
    gets the pose at ``clock + dt - scan_delay``. ``lim`` = [min_v, max_v, max_ω, max_acc, max_α],
    ``wheel_lim`` = [wheel radius, wheel base, max wheel speed (inf: none)]. A substep arc that touches a
    solid rests the robot at the last free pose of that substep, zeroes wheel and body twist and sets
    ``collided[i]``."""
    h = dt / n_sub
    Q = queue.shape[1]
    H = hist.shape[1]
    r_w, base, max_ws = wheel_lim[0], wheel_lim[1], wheel_lim[2]
    for i in range(state.shape[0]):
        collided[i] = False
        if not active[i]:
            continue
        t0 = clock[i]
        # send: arrival = max(t + max(latency, 0), previous arrival)
        arr = t0 + max(lat[i], 0.0)
        if arr < last_arrival[i]:
            arr = last_arrival[i]
        last_arrival[i] = arr
        if q_len[i] == Q:  # full (the queue is sized so that this cannot happen): the oldest acts now
            k = q_start[i]
            current[i, 0] = queue[i, k, 1]
            current[i, 1] = queue[i, k, 2]
            q_start[i] = (k + 1) % Q
            q_len[i] -= 1
        k = (q_start[i] + q_len[i]) % Q
        queue[i, k, 0] = arr
        queue[i, k, 1] = cmd[i, 0]
        queue[i, k, 2] = cmd[i, 1]
        q_len[i] += 1
        x, y, th = state[i, 0], state[i, 1], state[i, 2]
        vw, ww = wheel[i, 0], wheel[i, 1]
        vb, wb = state[i, 3], state[i, 4]
        k_v, k_w = slip[i, 0], slip[i, 1]
        t = t0
        hit = False
        for s in range(n_sub):
            while q_len[i] > 0 and queue[i, q_start[i], 0] <= t + 1e-12:  # arrived commands become active
                k = q_start[i]
                current[i, 0] = queue[i, k, 1]
                current[i, 1] = queue[i, k, 2]
                q_start[i] = (k + 1) % Q
                q_len[i] -= 1
            vc = min(max(current[i, 0], lim[0]), lim[1])
            wc = min(max(current[i, 1], -lim[2]), lim[2])
            # DiffDrive.limit of the lagged target: velocity, acceleration and wheel-speed limits
            vt = min(max(vw + alpha * (vc - vw), lim[0]), lim[1])
            wt = min(max(ww + alpha * (wc - ww), -lim[2]), lim[2])
            dv = lim[3] * h
            dw = lim[4] * h
            vn = vw + min(max(vt - vw, -dv), dv)
            wn = ww + min(max(wt - ww, -dw), dw)
            m = max(abs((vn - 0.5 * base * wn) / r_w), abs((vn + 0.5 * base * wn) / r_w))
            if m > max_ws:
                f = max_ws / m
                vn, wn = vn * f, wn * f
            vb = vn * k_v * (1.0 + noise[i, s, 0])
            wb = wn * k_w * (1.0 + noise[i, s, 1])
            frac, prim = swept_contact(A, scene_ids[i], x, y, th, vb, wb, h, fp_kind, rad, hl, hw, zlo, zhi, SWEEP_TOL)
            if prim >= 0:
                x, y, th = arc_pose(x, y, th, vb, wb, frac * h)
                _push_hist(hist, h_start, h_len, i, t + frac * h, x, y, th)
                vw = ww = vb = wb = 0.0
                hit = True
                break
            x, y, th = arc_pose(x, y, th, vb, wb, h)
            vw, ww = vn, wn
            t += h
            _push_hist(hist, h_start, h_len, i, t, x, y, th)
        t_end = t0 + dt
        clock[i] = t_end
        state[i, 0] = x
        state[i, 1] = y
        state[i, 2] = th
        state[i, 3] = vb
        state[i, 4] = wb
        wheel[i, 0] = vw
        wheel[i, 1] = ww
        collided[i] = hit
        # the pose at t_end - scan_delay (Simulator.state_at): linear between recorded substeps
        scan_pose[i, 0], scan_pose[i, 1], scan_pose[i, 2] = x, y, th
        tq = t_end - scan_delay
        n = h_len[i]
        if scan_delay <= 0.0 or n == 0 or tq >= hist[i, (h_start[i] + n - 1) % H, 0]:
            continue
        j0 = h_start[i]
        if tq <= hist[i, j0, 0]:
            scan_pose[i, 0], scan_pose[i, 1], scan_pose[i, 2] = hist[i, j0, 1], hist[i, j0, 2], hist[i, j0, 3]
            continue
        j = n - 1
        while hist[i, (j0 + j - 1) % H, 0] > tq:
            j -= 1
        a = (j0 + j - 1) % H
        b = (j0 + j) % H
        f = (tq - hist[i, a, 0]) / max(hist[i, b, 0] - hist[i, a, 0], 1e-12)
        dth = (hist[i, b, 3] - hist[i, a, 3] + math.pi) % (2 * math.pi) - math.pi
        scan_pose[i, 0] = hist[i, a, 1] + f * (hist[i, b, 1] - hist[i, a, 1])
        scan_pose[i, 1] = hist[i, a, 2] + f * (hist[i, b, 2] - hist[i, a, 2])
        scan_pose[i, 2] = (hist[i, a, 3] + f * dth + math.pi) % (2 * math.pi) - math.pi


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
    """``num_envs`` goal-reaching environments over a pool of worlds (see :class:`NavTaskConfig`).

    ``realism``: a :class:`~lidarnav.sim.realism.RealismConfig` for real conditions (command latency, motor
    lag, slip, substep collision, delayed scan; see the module docstring), None (default) for the ideal arc.
    Other keyword arguments override fields of ``config``."""

    def __init__(
        self,
        num_envs: int = 64,
        config: NavTaskConfig | None = None,
        seed: int = 0,
        scenes=None,
        realism: RealismConfig | None = None,
        **overrides,
    ) -> None:
        if realism is not None and not isinstance(realism, RealismConfig):
            raise ConfigError(f"realism must be a RealismConfig or None, got {type(realism).__name__}")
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
        self.realism = realism
        if realism is not None:
            self._init_realism(realism, seed)

    def _init_realism(self, rc: RealismConfig, seed: int) -> None:
        c, r, n = self.config, self.robot, self.num_envs
        self._n_sub = max(1, int(round(c.dt / rc.substep)))
        self._alpha = 1.0 - math.exp(-(c.dt / self._n_sub) / rc.motor_tau) if rc.motor_tau > 0 else 1.0
        self._wheel_lim = np.array(
            [r.wheel_radius, r.wheel_base, math.inf if r.max_wheel_speed is None else r.max_wheel_speed]
        )
        # latency draws are capped at latency + 8 jitter, so at most floor(cap / dt) + 1 commands are in flight
        self._lat_cap = rc.command_latency + 8.0 * rc.command_jitter
        q = int(math.floor(self._lat_cap / c.dt)) + 3
        # the history reaches back over scan_delay plus one more step
        hcap = self._n_sub * (int(math.ceil(rc.scan_delay / c.dt)) + 2) + 2 if rc.scan_delay > 0 else 1
        self._rrng = np.random.default_rng(self._realism_seed(seed))
        self.wheel = np.zeros((n, 2))  # wheel twist [v, ω] (the body twist before slip)
        self.slip = np.ones((n, 2))  # the episode's (k_v, k_w)
        self.clock = np.zeros(n)  # episode time of each env (s)
        self._last_arrival = np.full(n, -math.inf)
        self._current = np.zeros((n, 2))  # the command acting now
        self._queue = np.zeros((n, q, 3))  # commands in flight [arrival, v, ω]
        self._q_start = np.zeros(n, np.int64)
        self._q_len = np.zeros(n, np.int64)
        self._hist = np.zeros((n, hcap, 4))  # recorded substep poses [t, x, y, θ]
        self._h_start = np.zeros(n, np.int64)
        self._h_len = np.zeros(n, np.int64)
        self.scan_pose = np.zeros((n, 3))  # the pose the last scan was cast from
        self._no_noise = np.zeros((n, self._n_sub, 2))

    def _realism_seed(self, seed: int | None) -> int:
        rc = self.realism
        return rc.seed if rc.seed is not None else (0 if seed is None else int(seed)) + 7919

    @property
    def wheel_v(self) -> np.ndarray:
        """(N,) wheel forward speed (what wheel odometry measures); the true ``state[:, 3]`` without realism."""
        return (self.state[:, 3] if self.realism is None else self.wheel[:, 0]).copy()

    @property
    def wheel_omega(self) -> np.ndarray:
        """(N,) wheel yaw rate; the true ``state[:, 4]`` without realism."""
        return (self.state[:, 4] if self.realism is None else self.wheel[:, 1]).copy()

    @property
    def commands_in_flight(self) -> np.ndarray:
        """(N,) number of commands sent but not yet acting (0 without realism)."""
        return np.zeros(self.num_envs, np.int64) if self.realism is None else self._q_len.copy()

    def _restart_realism(self, i: int) -> None:
        """A new episode of env i: at rest, nothing in flight, empty history (the start pose), new slip."""
        self.slip[i] = episode_slip(self.realism, self._rrng)
        self.wheel[i] = 0.0
        self.clock[i] = 0.0
        self._last_arrival[i] = -math.inf
        self._current[i] = 0.0
        self._q_start[i] = 0
        self._q_len[i] = 0
        self._h_start[i] = 0
        self._h_len[i] = 1
        self._hist[i, 0] = (0.0, *self.state[i, :3])
        self.scan_pose[i] = self.state[i, :3]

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
            if self.realism is not None:
                self._restart_realism(i)

    def place(self, i: int, pose, goal, scene: int = 0) -> np.ndarray:
        """Start a new episode of env i at ``pose`` (x, y, θ) with ``goal`` (x, y) in pool scene ``scene``
        (at rest; with realism: nothing in flight, new slip). Returns that env's observation."""
        if not 0 <= int(scene) < len(self.scenes):
            raise ConfigError(f"scene must be in [0, {len(self.scenes)}), got {scene}")
        self.scene_ids[i] = int(scene)
        self.state[i] = (*(float(p) for p in pose), 0.0, 0.0)
        self.goal[i] = goal
        self.steps[i] = 0
        if self.realism is not None:
            self._restart_realism(i)
        return self._observe(np.array([i]))[0]

    def _observe(self, idx=None) -> np.ndarray:
        """Scan (cast from ``scan_pose`` under realism, else from the true pose) and goal (from the true pose)."""
        c = self.config
        st = self.state if idx is None else self.state[idx]
        sid = self.scene_ids if idx is None else self.scene_ids[idx]
        src = st
        if self.realism is not None:
            src = self.scan_pose if idx is None else self.scan_pose[idx]
        o = np.empty((st.shape[0], 4))
        o[:, 0] = src[:, 0]
        o[:, 1] = src[:, 1]
        o[:, 2] = c.lidar_height
        o[:, 3] = src[:, 2]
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
            if self.realism is not None:
                self._rrng = np.random.default_rng(self._realism_seed(seed))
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
        if self.realism is None:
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
        else:
            self._step_real(cmd)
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
            infos["final_state"] = self.state[idx].copy()
            infos["final_index"] = idx
            self._reset_envs(idx)
            obs[idx] = self._observe(idx)
        return obs, rew, terminated, truncated, infos

    def _step_real(self, cmd: np.ndarray) -> None:
        """The realism step of all envs: latency and slip-noise draws here, the motion in :func:`_step_all_real`."""
        rc, c, n = self.realism, self.config, self.num_envs
        rng = self._rrng
        if rc.command_jitter > 0:
            lat = np.minimum(rc.command_latency + rng.normal(0.0, rc.command_jitter, n), self._lat_cap)
        else:
            lat = np.full(n, rc.command_latency)
        noise = rng.normal(0.0, rc.slip_noise, (n, self._n_sub, 2)) if rc.slip_noise > 0 else self._no_noise
        kind, rad, hl, hw = self._fp
        _step_all_real(
            self.packed.arrays,
            self.scene_ids,
            self.state,
            self.wheel,
            cmd,
            lat,
            noise,
            self.slip,
            self.clock,
            self._last_arrival,
            self._current,
            self._queue,
            self._q_start,
            self._q_len,
            self._hist,
            self._h_start,
            self._h_len,
            self.scan_pose,
            self._lim,
            self._wheel_lim,
            c.dt,
            self._n_sub,
            self._alpha,
            rc.scan_delay,
            kind,
            rad,
            hl,
            hw,
            self._band[0],
            self._band[1],
            self._active,
            self._collided,
        )


class NavVecEnv(gym.vector.VectorEnv):
    """A ``gymnasium.vector.VectorEnv`` over :class:`VecSim` (same-step autoreset)."""

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP}

    def __init__(
        self,
        num_envs: int = 64,
        config: NavTaskConfig | None = None,
        seed: int = 0,
        realism: RealismConfig | None = None,
        **kw,
    ) -> None:
        self.sim = VecSim(num_envs, config, seed, realism=realism, **kw)
        self.num_envs = num_envs
        self.single_observation_space = observation_space(self.sim.config)
        self.single_action_space = ACTION_SPACE
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, num_envs)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        return self.sim.reset(seed), {}

    def step(self, actions):
        return self.sim.step(actions)
