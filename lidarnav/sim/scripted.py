"""A keyboard-free demo driver for the simulator: a reactive gap follower toward a goal.

It is not a navigation stack (that lives in ``planning/`` and ``navigation/``): it looks at the 2D
scan, scores headings by free distance and closeness to the goal bearing, and drives there, slowing
near obstacles. Good enough to show the simulator, sensors and events on a route through a world.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lidarnav.robot import Command


@dataclass
class GapFollower:
    v_max: float = 0.6
    omega_max: float = 1.2
    safety: float = 0.45  # m of clearance wanted around the robot's radius
    robot_radius: float = 0.3
    goal_weight: float = 1.5

    def reset(self) -> None:
        pass

    def act(self, scan, pose: tuple[float, float, float], goal: tuple[float, float]) -> Command:
        x, y, th = pose
        bearing = math.atan2(goal[1] - y, goal[0] - x) - th
        bearing = (bearing + math.pi) % (2 * math.pi) - math.pi
        dist_goal = math.hypot(goal[0] - x, goal[1] - y)
        r = np.where(np.isfinite(scan.ranges), scan.ranges, scan.range_max).astype(float)
        a = scan.angles.astype(float)
        # free distance along each heading: a beam is blocked by points within the robot's half width
        half = self.robot_radius + 0.5 * self.safety
        pts_x, pts_y = r * np.cos(a), r * np.sin(a)
        cand = np.linspace(-math.pi * 0.75, math.pi * 0.75, 61)
        free = np.empty(cand.shape)
        for k, h in enumerate(cand):
            along = pts_x * math.cos(h) + pts_y * math.sin(h)
            across = -pts_x * math.sin(h) + pts_y * math.cos(h)
            block = (np.abs(across) < half) & (along > 0)
            free[k] = along[block].min() if block.any() else scan.range_max
        need = min(dist_goal, 2.5)
        score = np.minimum(free, need) / need - self.goal_weight * np.abs(cand - bearing) / math.pi
        score[free < self.robot_radius + 0.15] = -np.inf
        if not np.isfinite(score).any():
            return Command(0.0, self.omega_max)  # boxed in: turn on the spot
        h = float(cand[int(np.argmax(score))])
        front = free[np.argmin(np.abs(cand))]
        v = self.v_max * min(1.0, max(0.0, (front - self.robot_radius) / 1.5)) * max(0.0, math.cos(h))
        v = min(v, 0.8 * dist_goal + 0.05)
        return Command(float(v), float(np.clip(1.5 * h, -self.omega_max, self.omega_max)))


def drive(
    sim,
    controller: GapFollower,
    goal,
    max_steps: int = 1200,
    scan_key: str = "scan",
    frames: list | None = None,
    frame_every: int = 5,
) -> dict:
    """Run ``controller`` in ``sim`` (already reset) until goal, collision or max_steps."""
    from lidarnav.sim.render import render_episode_frame

    obs = sim.observe()
    res = None
    for k in range(max_steps):
        st = sim.state
        cmd = controller.act(obs[scan_key], (st.x, st.y, st.theta), goal)
        res = sim.step(cmd)
        obs = res.observation
        if frames is not None and k % frame_every == 0:
            frames.append(render_episode_frame(sim, obs[scan_key]))
        if res.done:
            break
    tr = sim.trajectory
    length = float(np.sum(np.hypot(*np.diff(tr[:, 1:3], axis=0).T))) if len(tr) > 1 else 0.0
    return {
        "steps": len(tr) - 1,
        "time_s": round(float(tr[-1, 0]), 2),
        "path_length_m": round(length, 3),
        "reached_goal": bool(res is not None and res.reached_goal),
        "collided": bool(sim.collided),
        "goal_error_m": round(sim.goal_distance(), 3),
    }


def grid_route(scene, robot, start, goal, resolution: float = 0.1, clearance: float = 0.05) -> np.ndarray:
    """A demo route: shortest 8-connected path (scipy's Dijkstra) through the free space inflated by the
    robot's radius, preferring cells far from obstacles. (K, 2) world points, start to goal.
    The planners of ``lidarnav.planning`` replace this for real navigation."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    band = (scene.ground_z + 0.02, scene.ground_z + robot.height)
    grid = scene.occupancy_grid(resolution, band, mode="touch")
    dist = grid.distance_field()
    free = dist > robot.bounding_radius + clearance
    h, w = free.shape
    idx = -np.ones((h, w), np.int64)
    iy, ix = np.nonzero(free)
    idx[iy, ix] = np.arange(iy.size)
    cost_cell = 1.0 + 2.0 / np.maximum(dist[iy, ix], 0.05)  # keep to the middle of free space
    rows, cols, vals = [], [], []
    for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
        jy, jx = iy + dy, ix + dx
        ok = (jy >= 0) & (jy < h) & (jx >= 0) & (jx < w)
        ok[ok] = free[jy[ok], jx[ok]]
        if dx != 0 and dy != 0:  # no corner cutting
            ok[ok] = free[iy[ok], jx[ok]] & free[jy[ok], ix[ok]]
        a, b = idx[iy[ok], ix[ok]], idx[jy[ok], jx[ok]]
        step = math.hypot(dx, dy) * 0.5 * (cost_cell[a] + cost_cell[b])
        rows += [a, b]
        cols += [b, a]
        vals += [step, step]
    n = iy.size
    g = coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)).tocsr()

    def nearest(p):
        d = np.hypot(*(np.column_stack(grid.cell_to_world(ix, iy)) - np.asarray(p[:2])).T)
        return int(np.argmin(d))

    s, t = nearest(start), nearest(goal)
    _, pred = dijkstra(g, indices=s, return_predecessors=True)
    if pred[t] < 0 and s != t:
        from lidarnav.errors import SpawnError

        raise SpawnError(f"goal {goal} is not reachable from {start} for robot {robot.name!r}")
    path = [t]
    while path[-1] != s:
        path.append(int(pred[path[-1]]))
    path = path[::-1]
    xs, ys = grid.cell_to_world(ix[path], iy[path])
    pts = np.column_stack([xs, ys])
    pts[0] = start[:2]
    pts[-1] = goal[:2]
    return pts


@dataclass
class RouteFollower(GapFollower):
    """Follows a route by aiming the gap follower at a point ``lookahead`` metres ahead on it."""

    route: np.ndarray | None = None
    lookahead: float = 1.0

    def act(self, scan, pose, goal) -> Command:
        if self.route is None or len(self.route) < 2:
            return super().act(scan, pose, goal)
        p = np.asarray(pose[:2])
        d = np.hypot(*(self.route - p).T)
        i = int(np.argmin(d))
        self.route = self.route[i:]
        ahead = np.hypot(*(self.route - p).T)
        j = int(np.argmax(ahead >= self.lookahead)) if np.any(ahead >= self.lookahead) else len(self.route) - 1
        return super().act(scan, pose, tuple(self.route[j]) if j < len(self.route) - 1 else goal)
