"""A Nav2-style 2D costmap built from an :class:`~lidarnav.world.grid.OccupancyGrid`.

Costs are ``uint8`` with the Nav2 meanings::

    0          free space
    1 .. 252   inflated: 252 * exp(-cost_scaling_factor * (d - inscribed_radius)) for
               inscribed_radius < d <= inflation_radius (d = distance from the cell centre to the
               nearest obstacle cell centre, metres), truncated to an integer as Nav2 does
    253        inscribed: d <= inscribed_radius, the robot centre there means a collision
    254        lethal: an obstacle cell
    255        unknown (no information)

The parameter names follow the Nav2 inflation layer (``inflation_radius``, ``cost_scaling_factor``,
``inscribed_radius``). Unknown space is handled by ``unknown_policy``: ``"lethal"`` (a planner may not
enter it), ``"free"`` (it is free space, inflation included) or ``"cost"`` (free, but costs at least
``unknown_cost``). :attr:`Costmap.cost` keeps 255 in unknown cells; :attr:`Costmap.traversal` is the
array planners read, with the policy applied (a cell is traversable when its traversal cost is < 253).

Layout as in the occupancy grid: ``cost[iy, ix]``, row 0 at the smallest y, ``origin`` the world position
of the outer corner of cell (0, 0).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.world.edt import distance_to
from lidarnav.world.grid import OccupancyGrid, rasterize

FREE_SPACE = 0
MAX_NON_OBSTACLE = 252
INSCRIBED_INFLATED_OBSTACLE = 253
LETHAL_OBSTACLE = 254
NO_INFORMATION = 255

UnknownPolicy = Literal["lethal", "free", "cost"]
_POLICIES = ("lethal", "free", "cost")


def inflation_cost(
    distance, inscribed_radius: float, inflation_radius: float, cost_scaling_factor: float
) -> np.ndarray:
    """Nav2 inflation cost of cells at ``distance`` metres from the nearest obstacle cell (0 = the obstacle)."""
    d = np.asarray(distance, dtype=float)
    out = np.zeros(d.shape, dtype=np.uint8)
    decay = (d > inscribed_radius) & (d <= inflation_radius)
    if np.any(decay):
        val = MAX_NON_OBSTACLE * np.exp(-cost_scaling_factor * (d[decay] - inscribed_radius))
        out[decay] = np.floor(val).astype(np.uint8)
    out[d <= inscribed_radius] = INSCRIBED_INFLATED_OBSTACLE
    out[d <= 0.0] = LETHAL_OBSTACLE
    return out


class Costmap:
    """Inflated costmap of an occupancy grid (see the module docstring for the cost values).

    ``grid``: the obstacles (True = occupied). ``unknown``: optional (H, W) bool mask of cells with no
    information (an occupied cell stays lethal even when also marked unknown). ``inflate_unknown``: with the
    "lethal" policy, let unknown cells also inflate like obstacles (Nav2's ``inflate_unknown``).
    """

    def __init__(
        self,
        grid: OccupancyGrid,
        *,
        inscribed_radius: float = 0.0,
        inflation_radius: float = 0.55,
        cost_scaling_factor: float = 3.0,
        unknown: np.ndarray | None = None,
        unknown_policy: UnknownPolicy = "lethal",
        unknown_cost: int = 128,
        inflate_unknown: bool = False,
    ) -> None:
        if not isinstance(grid, OccupancyGrid):
            raise ConfigError(f"Costmap needs an OccupancyGrid, got {type(grid).__name__}")
        for name, v in (("inscribed_radius", inscribed_radius), ("inflation_radius", inflation_radius)):
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"{name} must be a finite number >= 0, got {v!r}")
        if not (math.isfinite(cost_scaling_factor) and cost_scaling_factor >= 0):
            raise ConfigError(f"cost_scaling_factor must be a finite number >= 0, got {cost_scaling_factor!r}")
        if unknown_policy not in _POLICIES:
            raise ConfigError(f"unknown_policy must be one of {_POLICIES}, got {unknown_policy!r}")
        is_int = isinstance(unknown_cost, int | np.integer) and not isinstance(unknown_cost, bool)
        if not (is_int and 0 <= unknown_cost <= MAX_NON_OBSTACLE):
            raise ConfigError(f"unknown_cost must be an integer in 0..252, got {unknown_cost!r}")
        obstacles = np.asarray(grid.data, dtype=bool)
        if obstacles.ndim != 2:
            raise ConfigError(f"occupancy grid must be 2-D, got shape {obstacles.shape}")
        if unknown is None:
            unknown_mask = np.zeros(obstacles.shape, dtype=bool)
        else:
            unknown_mask = np.asarray(unknown, dtype=bool)
            if unknown_mask.shape != obstacles.shape:
                raise ConfigError(f"unknown mask shape {unknown_mask.shape} != grid shape {obstacles.shape}")
        self.resolution = float(grid.resolution)
        self.origin = (float(grid.origin[0]), float(grid.origin[1]))
        self.inscribed_radius = float(inscribed_radius)
        self.inflation_radius = float(inflation_radius)
        self.cost_scaling_factor = float(cost_scaling_factor)
        self.unknown_policy: UnknownPolicy = unknown_policy
        self.unknown_cost = int(unknown_cost)
        self.inflate_unknown = bool(inflate_unknown)
        self._obstacles = obstacles.copy()
        self._unknown = unknown_mask & ~obstacles
        self._update()

    # -- construction -----------------------------------------------------------------------------
    @classmethod
    def from_scene(
        cls,
        scene,
        resolution: float = 0.05,
        z_band: tuple[float, float] = (0.02, 2.0),
        robot=None,
        *,
        mode: Literal["center", "touch"] = "touch",
        **kw,
    ) -> Costmap:
        """Rasterise ``scene`` (solids in ``z_band``; "touch" mode by default, conservative) and inflate it.

        ``robot``: a :class:`~lidarnav.robot.RobotConfig` (its inscribed radius), a radius in metres, or None
        (no inscribed band). Solids of material "unknown" (as the ROS map importer writes them) become
        unknown space instead of obstacles. ``kw`` goes to :class:`Costmap`.
        """
        if robot is not None and "inscribed_radius" not in kw:
            r = float(robot) if isinstance(robot, int | float) else float(robot.inscribed_radius)
            kw["inscribed_radius"] = r
        unknown_solids = [s for s in scene.solids if s.material == "unknown"]
        if unknown_solids:
            from lidarnav.world.scene import Scene

            known = Scene(solids=[s for s in scene.solids if s.material != "unknown"], bounds=scene.bounds)
            unknown = Scene(solids=unknown_solids, bounds=scene.bounds)
            grid = rasterize(known, resolution, z_band, mode=mode)
            kw.setdefault("unknown", rasterize(unknown, resolution, z_band, mode=mode).data)
        else:
            grid = rasterize(scene, resolution, z_band, mode=mode)
        return cls(grid, **kw)

    def _update(self) -> None:
        """Recompute inflation and the traversal view from the obstacle and unknown masks."""
        sources = self._obstacles
        if self.inflate_unknown and self.unknown_policy == "lethal":
            sources = sources | self._unknown
        if sources.any():
            dist = distance_to(sources, self.resolution)
            inflated = inflation_cost(dist, self.inscribed_radius, self.inflation_radius, self.cost_scaling_factor)
        else:
            inflated = np.zeros(sources.shape, dtype=np.uint8)
        inflated[self._obstacles] = LETHAL_OBSTACLE
        cost = inflated.copy()
        cost[self._unknown] = NO_INFORMATION
        trav = inflated.copy()
        if self.unknown_policy == "lethal":
            trav[self._unknown] = LETHAL_OBSTACLE
        elif self.unknown_policy == "cost":
            trav[self._unknown] = np.maximum(inflated[self._unknown], self.unknown_cost)
        self._cost = cost
        self._traversal = trav
        self._revision = getattr(self, "_revision", -1) + 1

    @property
    def revision(self) -> int:
        """Bumped whenever the costs change (``clear_around``), so planners may cache what they derive."""
        return self._revision

    # -- arrays -------------------------------------------------------------------------------------
    @property
    def cost(self) -> np.ndarray:
        """(H, W) uint8 Nav2 costs, 255 in unknown cells (read-only view)."""
        v = self._cost.view()
        v.flags.writeable = False
        return v

    @property
    def traversal(self) -> np.ndarray:
        """(H, W) uint8 costs with the unknown policy applied; traversable where < 253 (read-only view)."""
        v = self._traversal.view()
        v.flags.writeable = False
        return v

    @property
    def obstacles(self) -> np.ndarray:
        v = self._obstacles.view()
        v.flags.writeable = False
        return v

    @property
    def unknown(self) -> np.ndarray:
        v = self._unknown.view()
        v.flags.writeable = False
        return v

    @property
    def passable(self) -> np.ndarray:
        """(H, W) bool: cells a robot centre may occupy (traversal cost below inscribed)."""
        return self._traversal < INSCRIBED_INFLATED_OBSTACLE

    @property
    def shape(self) -> tuple[int, int]:
        return self._cost.shape

    @property
    def width(self) -> int:
        return self._cost.shape[1]

    @property
    def height(self) -> int:
        return self._cost.shape[0]

    @property
    def extent(self) -> tuple[float, float, float, float]:
        x0, y0 = self.origin
        return (x0, x0 + self.width * self.resolution, y0, y0 + self.height * self.resolution)

    def occupancy(self) -> OccupancyGrid:
        """The non-traversable cells (lethal, inscribed, and unknown under the "lethal" policy) as a grid."""
        return OccupancyGrid(~self.passable, self.resolution, self.origin)

    # -- coordinates -------------------------------------------------------------------------------
    def world_to_cell(self, x, y):
        ix = np.floor((np.asarray(x, dtype=float) - self.origin[0]) / self.resolution).astype(int)
        iy = np.floor((np.asarray(y, dtype=float) - self.origin[1]) / self.resolution).astype(int)
        return ix, iy

    def cell_to_world(self, ix, iy):
        return (
            self.origin[0] + (np.asarray(ix) + 0.5) * self.resolution,
            self.origin[1] + (np.asarray(iy) + 0.5) * self.resolution,
        )

    def in_bounds(self, ix, iy):
        ix, iy = np.asarray(ix), np.asarray(iy)
        return (ix >= 0) & (iy >= 0) & (ix < self.width) & (iy < self.height)

    def cost_at(self, cell) -> np.ndarray | int:
        """Traversal cost of cell(s) ``(ix, iy)``; outside the map counts as lethal."""
        ix, iy = np.asarray(cell[0]), np.asarray(cell[1])
        ok = self.in_bounds(ix, iy)
        out = np.full(np.shape(ix), LETHAL_OBSTACLE, dtype=np.uint8)
        out[ok] = self._traversal[iy[ok], ix[ok]]
        return int(out) if out.ndim == 0 else out

    def is_free(self, cell) -> bool | np.ndarray:
        """True where cell(s) ``(ix, iy)`` are inside the map and traversable (cost < 253)."""
        return self.cost_at(cell) < INSCRIBED_INFLATED_OBSTACLE

    def is_free_xy(self, x: float, y: float) -> bool:
        return bool(self.is_free(self.world_to_cell(x, y)))

    # -- recovery ----------------------------------------------------------------------------------
    def clear_around(self, x: float, y: float, r: float) -> int:
        """Clear obstacles and unknown space in the cells whose centres lie within ``r`` m of (x, y), then
        re-inflate (a "clear costmap around robot" recovery). Returns how many cells were cleared."""
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(r) and r >= 0):
            raise ConfigError(f"clear_around needs finite x, y and r >= 0, got ({x}, {y}, {r})")
        res = self.resolution
        i0 = max(0, int(math.floor((x - r - self.origin[0]) / res)))
        i1 = min(self.width, int(math.ceil((x + r - self.origin[0]) / res)) + 1)
        j0 = max(0, int(math.floor((y - r - self.origin[1]) / res)))
        j1 = min(self.height, int(math.ceil((y + r - self.origin[1]) / res)) + 1)
        if i0 >= i1 or j0 >= j1:
            return 0
        cx, cy = self.cell_to_world(np.arange(i0, i1), np.arange(j0, j1))
        inside = (cx[None, :] - x) ** 2 + (cy[:, None] - y) ** 2 <= r * r
        win = (slice(j0, j1), slice(i0, i1))
        hit = inside & (self._obstacles[win] | self._unknown[win])
        n = int(hit.sum())
        if n:
            self._obstacles[win][hit] = False
            self._unknown[win][hit] = False
            self._update()
        return n

    def __repr__(self) -> str:
        return (
            f"Costmap({self.width}x{self.height} @ {self.resolution} m, origin={self.origin}, "
            f"inscribed={self.inscribed_radius}, inflation={self.inflation_radius}, "
            f"scaling={self.cost_scaling_factor}, unknown={self.unknown_policy})"
        )
