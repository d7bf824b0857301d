"""Frontier exploration toward a goal (Yamauchi 1997), and the coverage a run achieved (issue 20's baseline).

:class:`FrontierNavigator` is the classic navigator (A* + the local controller on the map it builds from its own
scans, its estimated pose, the realism layer) whose global planner explores: at every re-planning period

1. if the robot's map knows a route to the goal — the goal cell known and traversable and reachable from the
   robot through known traversable cells — it plans to the goal (A* on the map);
2. else it plans to the **nearest frontier** (known traversable cells with an unknown 4-neighbour, in 8-connected
   segments of at least ``min_frontier_cells``), nearest by the geodesic distance through known traversable cells
   from the robot, at least ``min_distance`` away; the target in force is kept while it is still a frontier and
   not more than ``switch_ratio`` times farther than the nearest one (no dithering between two equal frontiers);
3. with no reachable frontier left it plans to the goal through unknown space (the navigator's own plan).

The mission ends as the navigator's does: at the goal (estimated), a collision, no progress after all recoveries,
or the time limit; the true world judges. Nearest-frontier exploration ignores the goal's direction until the goal
is known, which is the point of the baseline: it covers the world greedily, and paper 001's decision layer must
cover at least as much in the same time while reaching its goals.

:class:`CoverageRecorder` is the judge's: it compares the robot's map with the true world (never fed back):
coverage = the share of the true traversable cells reachable from the start (the true costmap at ``resolution``,
the robot's inscribed radius) whose centre lies in a cell the robot's map knows (free or occupied), sampled every
``every`` s of simulated time. Any navigator with a sensed map can be recorded (``record_coverage``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.navigation.navigator import Navigator

__all__ = ["CoverageRecorder", "FrontierConfig", "FrontierNavigator", "known_distances", "nearest_frontier",
           "record_coverage"]

LETHAL_FROM = 253  # Costmap cost: inscribed (253), lethal (254) and unknown (255) cells are not traversable


@dataclass(frozen=True)
class FrontierConfig:
    min_frontier_cells: int = 5  # a frontier segment shorter than this is noise at a wall's edge
    min_distance: float = 0.6  # m: a frontier nearer than this (under the robot) is not a target
    switch_ratio: float = 1.5  # keep the target in force unless the nearest frontier is this many times nearer
    keep_radius: float = 0.3  # m: the target in force still counts as a frontier within this of a frontier cell

    def __post_init__(self) -> None:
        if not (isinstance(self.min_frontier_cells, int) and self.min_frontier_cells >= 1):
            raise ConfigError(f"FrontierConfig.min_frontier_cells must be an integer >= 1, got "
                              f"{self.min_frontier_cells!r}")
        for name in ("min_distance", "keep_radius"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"FrontierConfig.{name} must be a finite number >= 0, got {v!r}")
        if not (math.isfinite(self.switch_ratio) and self.switch_ratio >= 1.0):
            raise ConfigError(f"FrontierConfig.switch_ratio must be >= 1, got {self.switch_ratio!r}")


def _cell(costmap, x: float, y: float) -> tuple[int, int] | None:
    """(row, col) of world point (x, y) on the costmap, None outside it."""
    ix, iy = costmap.world_to_cell(x, y)
    return (int(iy), int(ix)) if costmap.in_bounds(ix, iy) else None


def _reachable_from(traversable: np.ndarray, cell, res: float, search: float = 0.5) -> np.ndarray | None:
    """Geodesic distances (m) from ``cell`` through ``traversable``; a robot standing in an inflated cell starts
    from the nearest traversable cell within ``search`` m. None when there is none."""
    from lidarnav.planning.astar import geodesic_distances

    i, j = cell
    if not traversable[i, j]:
        r = max(1, int(math.ceil(search / res)))
        i0, i1 = max(0, i - r), min(traversable.shape[0], i + r + 1)
        j0, j1 = max(0, j - r), min(traversable.shape[1], j + r + 1)
        ii, jj = np.nonzero(traversable[i0:i1, j0:j1])
        if not ii.size:
            return None
        k = int(np.argmin((ii + i0 - i) ** 2 + (jj + j0 - j) ** 2))
        i, j = int(ii[k] + i0), int(jj[k] + j0)
    return geodesic_distances(traversable, (i, j), res)


def known_distances(costmap, xy) -> np.ndarray | None:
    """Geodesic distances (m) from the robot at ``xy`` through the known traversable cells of ``costmap`` (None off
    the map or with no traversable cell near): what :func:`nearest_frontier` and the goal check share."""
    cell = _cell(costmap, *xy)
    if cell is None:
        return None
    return _reachable_from(np.asarray(costmap.cost) < LETHAL_FROM, cell, float(costmap.resolution))


def nearest_frontier(costmap, xy, config: FrontierConfig | None = None, keep=None, dist=None):
    """The frontier target for a robot at ``xy`` on ``costmap`` (a :class:`~lidarnav.planning.costmap.Costmap`
    that keeps unknown cells at 255): ``(x, y, distance_m)`` or None when no frontier is reachable. ``keep``: the
    target in force (x, y), kept while still a frontier and within ``switch_ratio`` of the nearest. ``dist``:
    :func:`known_distances` from ``xy`` when the caller has it already."""
    from lidarnav.planning.idle import frontier_cells, keep_segments

    c = config or FrontierConfig()
    dist = known_distances(costmap, xy) if dist is None else dist
    if dist is None:
        return None
    fr = keep_segments(frontier_cells(costmap) & np.isfinite(dist), c.min_frontier_cells) & (dist >= c.min_distance)
    if not fr.any():
        return None
    ii, jj = np.nonzero(fr)
    d = dist[ii, jj]
    wx, wy = costmap.cell_to_world(jj, ii)
    k = int(np.argmin(d))
    best = (float(wx[k]), float(wy[k]), float(d[k]))
    if keep is not None:
        near = np.hypot(wx - keep[0], wy - keep[1]) <= c.keep_radius
        if near.any():
            dk = float(d[near].min())
            if dk <= c.switch_ratio * best[2]:
                return (float(keep[0]), float(keep[1]), dk)
    return best


def _goal_known_reachable(costmap, xy, goal_xy, dist=None) -> bool:
    gc = _cell(costmap, *goal_xy)
    if gc is None or np.asarray(costmap.cost)[gc] >= LETHAL_FROM:
        return False
    dist = known_distances(costmap, xy) if dist is None else dist
    return dist is not None and bool(np.isfinite(dist[gc]))


class FrontierNavigator(Navigator):
    """The navigator with the frontier-exploring global planner of the module docstring. ``frontier``: a
    :class:`FrontierConfig` (or its fields as a dict). ``target_log``: (t, x, y, kind) of every target taken."""

    def __init__(self, *a, frontier: FrontierConfig | dict | None = None, **kw) -> None:
        super().__init__(*a, **kw)
        if self.config.map != "sensed":
            raise ConfigError("FrontierNavigator explores the map it builds: NavigatorConfig.map must be 'sensed'")
        self.frontier = frontier if isinstance(frontier, FrontierConfig) else FrontierConfig(**(frontier or {}))
        self.target_log: list[tuple[float, float, float, str]] = []

    def run(self, start, goal, frames=None, frame_every: int = 5):
        self._target = None
        self.target_log = []
        return super().run(start, goal, frames, frame_every)

    def plan(self, start_xy, goal):
        t0 = time.perf_counter()
        cm = self._current_costmap()
        kind, target = "goal", (goal.x, goal.y)
        dist = known_distances(cm, start_xy)  # one distance field for the goal check and the frontier
        if not _goal_known_reachable(cm, start_xy, target, dist):
            f = nearest_frontier(cm, start_xy, self.frontier, keep=self._target, dist=dist)
            if f is not None:
                kind, target = "frontier", (f[0], f[1])
        self._target = target if kind == "frontier" else None
        if not self.target_log or self.target_log[-1][1:3] != target:
            self.target_log.append((round(float(self.sim.state.t), 2), float(target[0]), float(target[1]), kind))
        res = self.planner.plan(cm, start_xy, target)
        if not res.success and kind == "frontier":  # an unplannable frontier: the optimistic way to the goal
            res = self.planner.plan(cm, start_xy, (goal.x, goal.y))
        res.time_ms = (time.perf_counter() - t0) * 1e3
        return res


class CoverageRecorder:
    """The judge's coverage of a run (module docstring): ``sample(t, sensed_map)`` every ``every`` s; ``series``
    the (t, coverage) samples, ``final`` the last. The truth: the scene's traversable cells at ``resolution``
    reachable from ``start_xy`` (the robot's inscribed radius)."""

    def __init__(self, scene, robot, start_xy, resolution: float = 0.2, every: float = 1.0) -> None:
        from lidarnav.planning.costmap import Costmap

        if not (resolution > 0 and every > 0):
            raise ConfigError("CoverageRecorder: resolution and every must be > 0")
        band = (scene.ground_z + 0.02, scene.ground_z + robot.height)
        # the true world, for the judge only: the reachable area the robot's map is scored against
        cm = Costmap.from_scene(scene, resolution, band, robot, inflation_radius=robot.inscribed_radius)
        cell = _cell(cm, *start_xy)
        if cell is None:
            raise ConfigError(f"CoverageRecorder: start {tuple(start_xy)} outside the scene")
        dist = _reachable_from(np.asarray(cm.cost) < LETHAL_FROM, cell, resolution, search=1.0)
        if dist is None:
            raise ConfigError(f"CoverageRecorder: no traversable cell near the start {tuple(start_xy)}")
        ii, jj = np.nonzero(np.isfinite(dist))
        self.points = np.column_stack(cm.cell_to_world(jj, ii))
        self.area_m2 = float(len(self.points) * resolution * resolution)
        self.every = float(every)
        self.series: list[tuple[float, float]] = []
        self._next = 0.0

    def coverage(self, sensed) -> float:
        """Share of the truth's points whose cell the robot's map ``sensed`` knows (free or occupied)."""
        ij = np.floor((self.points - np.asarray(sensed.grid.origin, dtype=float)) / float(sensed.grid.resolution))
        j, i = ij[:, 0].astype(np.int64), ij[:, 1].astype(np.int64)
        unknown = sensed.unknown
        inside = (i >= 0) & (i < unknown.shape[0]) & (j >= 0) & (j < unknown.shape[1])
        known = np.zeros(len(self.points), dtype=bool)
        known[inside] = ~unknown[i[inside], j[inside]]
        return float(known.mean()) if len(known) else 0.0

    def sample(self, t: float, sensed, force: bool = False) -> None:
        if sensed is None or not (force or t >= self._next - 1e-9):
            return
        self.series.append((round(float(t), 2), round(self.coverage(sensed), 4)))
        self._next = float(t) + self.every

    @property
    def final(self) -> float:
        return self.series[-1][1] if self.series else 0.0

    def at(self, t: float) -> float:
        """Coverage at simulated time t (the last sample at or before it; 0 before the first)."""
        out = 0.0
        for ts, v in self.series:
            if ts > t + 1e-9:
                break
            out = v
        return out


def record_coverage(nav: Navigator, recorder: CoverageRecorder) -> None:
    """Make ``nav`` sample ``recorder`` after each sensing step (the judge's hook: nothing flows back)."""
    nav.observers.append(lambda n, reset: recorder.sample(float(n.sim.state.t), n.sensed, force=reset))
