"""The robot's own map: costmap layers built from its sensors, as Nav2's layered costmap.

- **obstacle layer** (:class:`SensedMap`): every scan, taken at the estimated pose, is ray traced into a
  log-odds grid (:class:`~lidarnav.slam.occupancy.LogOddsGrid`): the cell of a return closer than
  ``obstacle_range`` is marked, every cell a beam crosses is cleared (Nav2's marking and ray-traced clearing),
  beams with no return (or longer than ``obstacle_range``) clear up to ``raytrace_range`` (Nav2's
  ``inf_is_valid``). Cells no beam ever reached stay unknown (``track_unknown_space``). The grid grows as the
  robot sees more; the start and goal are always inside it. The cells under the robot's inscribed circle
  are cleared (``footprint_clearing_enabled``).
- **voxel layer** (:meth:`SensedMap.update_cloud`): a planar scanner passes over what is lower than its plane
  (a 0.15 m pallet under a 0.2 m scan); a 3D LiDAR sees it. The robot's height band (``band``: above the floor,
  below the robot's top) is cut into ``voxel_slices`` slices, each a log-odds grid on the same lattice; each 3D ray
  marks the voxel of its return (and the one below) when the return lies in the band and clears the voxels it
  crosses — only at the height it crosses them, so a ray passing 0.2 m above a pallet never clears the pallet's
  voxel (Nav2's voxel layer). A cell is an obstacle when any of its voxels is.
- **static layer**: only where the task gives a map (a ROS map built beforehand, a floor plan): its obstacles
  and unknown cells are kept, sensed obstacles are added on top and never clear static ones.
- **inflation layer**: :class:`~lidarnav.planning.costmap.Costmap` (Nav2's inscribed band and exponential
  decay) over the union; unknown space follows ``unknown_policy`` — ``"free"`` by default, as Nav2's planner
  with ``allow_unknown`` (a robot with no map must plan through space it has not seen).

The true Scene never enters here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.planning.costmap import Costmap
from lidarnav.slam.occupancy import LogOddsGrid, OccupancyConfig
from lidarnav.world.grid import OccupancyGrid


@dataclass(frozen=True)
class SensedMapConfig:
    resolution: float = 0.05  # m
    obstacle_range: float = 10.0  # m: returns closer than this mark obstacles (Nav2 obstacle_max_range)
    raytrace_range: float = 10.0  # m: beams clear free space up to their return or this far
    l_occ: float = 0.85  # log-odds added at a return (one return marks: p = 0.70 > occupied_thresh)
    l_free: float = -0.4  # log-odds added to every crossed cell
    l_min: float = -2.0
    l_max: float = 3.5
    occupied_thresh: float = 0.65
    unknown_policy: str = "free"  # free | cost | lethal (Costmap's unknown policy)
    unknown_cost: int = 0
    margin: float = 3.0  # m kept around the start, the goal and everything seen
    voxel_slices: int = 9  # height slices of the voxel layer (3D points): 0.05 m for the P3-DX's 0.05-0.5 m band
    voxel_l_free: float = -0.2  # log-odds a 3D ray takes off each voxel it crosses (half the planar layer's)

    def __post_init__(self) -> None:
        if not (isinstance(self.voxel_slices, int) and self.voxel_slices >= 1):
            raise ConfigError(f"SensedMapConfig.voxel_slices must be an integer >= 1, got {self.voxel_slices!r}")
        if not (self.resolution > 0 and self.obstacle_range > 0 and self.raytrace_range > 0 and self.margin >= 0):
            raise ConfigError("SensedMapConfig: resolution, obstacle_range and raytrace_range must be > 0")
        if self.unknown_policy not in ("free", "cost", "lethal"):
            raise ConfigError(
                f"SensedMapConfig.unknown_policy must be free, cost or lethal, got {self.unknown_policy!r}"
            )


class SensedMap:
    """Obstacle layer (+ optional static layer) → an inflated :class:`Costmap` for the global planner.

    ``inscribed_radius``, ``inflation_radius``, ``cost_scaling_factor``: the inflation layer's parameters.
    ``static``: an :class:`OccupancyGrid` the task provides (True = occupied), ``static_unknown`` its unknown
    cells. ``bounds``: (xmin, ymin, xmax, ymax) the grid must cover from the start (e.g. start and goal).
    """

    def __init__(
        self,
        config: SensedMapConfig | None = None,
        *,
        inscribed_radius: float = 0.0,
        inflation_radius: float = 0.55,
        cost_scaling_factor: float = 3.0,
        static: OccupancyGrid | None = None,
        static_unknown: np.ndarray | None = None,
        bounds=None,
    ) -> None:
        self.config = c = config or SensedMapConfig()
        self.inscribed_radius = float(inscribed_radius)
        self.inflation_radius = float(inflation_radius)
        self.cost_scaling_factor = float(cost_scaling_factor)
        occ = OccupancyConfig(
            resolution=c.resolution,
            l_occ=c.l_occ,
            l_free=c.l_free,
            l_min=c.l_min,
            l_max=c.l_max,
            max_range=c.obstacle_range,
            free_range=c.raytrace_range,
            grow_margin=max(c.margin, c.resolution),
            occupied_thresh=c.occupied_thresh,
        )
        self.grid = LogOddsGrid(occ)
        self._l_thresh = math.log(c.occupied_thresh / (1.0 - c.occupied_thresh))
        self._static = None
        self._static_unknown = None
        if static is not None:
            if not math.isclose(static.resolution, c.resolution, rel_tol=1e-9):
                raise ConfigError(f"static map resolution {static.resolution} != costmap resolution {c.resolution}")
            data = np.asarray(static.data, dtype=bool)
            self.grid.origin = np.array([float(static.origin[0]), float(static.origin[1])])
            self.grid.data = np.zeros(data.shape, dtype=np.float32)
            self._static = data.copy()
            su = np.zeros(data.shape, bool) if static_unknown is None else np.asarray(static_unknown, bool)
            if su.shape != data.shape:
                raise ConfigError(f"static unknown mask shape {su.shape} != static map shape {data.shape}")
            self._static_unknown = su.copy()
        # the voxel layer's log-odds, (slices, H, W)
        self._low = np.zeros((c.voxel_slices, *self.grid.data.shape), dtype=np.float32)
        if bounds is not None:
            self.ensure(*bounds)
        self._costmap: Costmap | None = None
        self._dirty = True
        self.scans = 0

    # -- growing -----------------------------------------------------------------------------------
    def ensure(self, xmin: float, ymin: float, xmax: float, ymax: float) -> None:
        m = self.config.margin
        before_origin = self.grid.origin.copy()
        before_shape = self.grid.data.shape
        self.grid.ensure(xmin - m, ymin - m, xmax + m, ymax + m)
        if self.grid.data.shape != before_shape:
            # pad the other layers the way the log-odds grid grew (whole cells, same lattice)
            r = self.config.resolution
            add_l = int(round((before_origin[0] - self.grid.origin[0]) / r))
            add_b = int(round((before_origin[1] - self.grid.origin[1]) / r))
            h, w = before_shape
            layers = [("_low", 0.0, np.float32)]
            if self._static is not None:
                layers += [("_static", False, bool), ("_static_unknown", True, bool)]
            for name, fill, dtype in layers:
                old = getattr(self, name)
                new = np.full((*old.shape[:-2], *self.grid.data.shape), fill, dtype=dtype)
                if old.size:
                    new[..., add_b : add_b + h, add_l : add_l + w] = old
                setattr(self, name, new)
            self._dirty = True

    # -- sensing -----------------------------------------------------------------------------------
    def update(self, sensor_pose, ranges, angles, range_min: float = 0.0, range_max: float = math.inf) -> None:
        """Integrate one planar scan taken by a sensor at ``sensor_pose`` (x, y, yaw in the map frame, i.e. the
        estimated pose composed with the mount)."""
        x, y, th = (float(v) for v in sensor_pose)
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
            raise ConfigError(f"SensedMap.update: sensor pose must be finite, got {sensor_pose!r}")
        r = np.asarray(ranges, dtype=np.float64).reshape(-1)
        a = np.asarray(angles, dtype=np.float64).reshape(-1)
        if r.shape != a.shape:
            raise ConfigError(f"SensedMap.update: {r.shape[0]} ranges but {a.shape[0]} angles")
        r = np.where(np.isnan(r), np.inf, r)  # a NaN reading is no information about a return: treat as none
        # a reading at or beyond the sensor's own maximum is "no return"
        r = np.where(r >= range_max, np.inf, r)
        # grow first (with the static layer) to everything this scan can touch
        c = self.config
        reach = np.where(np.isfinite(r), np.minimum(r, c.obstacle_range), c.raytrace_range)
        if reach.size:
            ex, ey = x + reach * np.cos(th + a), y + reach * np.sin(th + a)
            self.ensure(min(float(ex.min()), x), min(float(ey.min()), y), max(float(ex.max()), x),
                        max(float(ey.max()), y))
        self.grid.integrate((x, y, th), r, a, range_max=math.inf, range_min=range_min)
        self.scans += 1
        self._dirty = True

    def update_cloud(self, sensor_pose, sensor_z: float, range_image, elevations, azimuths, band,
                     max_range: float = 10.0, column_step: int = 2, no_mark=None) -> None:
        """Integrate one organised 3D sweep (``range_image`` (rings, azimuths), slant ranges, inf = no return) of
        a LiDAR at ``sensor_pose`` (x, y, yaw in the map frame), ``sensor_z`` above the floor, into the
        low-obstacle layer; ``band`` = (low, high) heights above the floor that block the robot. ``no_mark``: an
        optional (rings, azimuths) bool mask of returns that clear but never mark (ground points of a ground
        segmentation, :mod:`lidarnav.navigation.obstacles3d`)."""
        x, y, th = (float(v) for v in sensor_pose)
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th) and math.isfinite(sensor_z)):
            raise ConfigError(f"SensedMap.update_cloud: sensor pose must be finite, got {sensor_pose!r}")
        rim = np.asarray(range_image, dtype=np.float32)
        el = np.asarray(elevations, dtype=np.float64).reshape(-1)
        az = np.asarray(azimuths, dtype=np.float64).reshape(-1)
        if rim.shape != (el.size, az.size):
            raise ConfigError(f"SensedMap.update_cloud: range image {rim.shape} != ({el.size}, {az.size})")
        lo, hi = (float(v) for v in band)
        if not hi > lo:
            raise ConfigError(f"SensedMap.update_cloud: band must be (low, high) with high > low, got {band!r}")
        if no_mark is None:
            nm = np.zeros(rim.shape, np.bool_)
        else:
            nm = np.asarray(no_mark, dtype=np.bool_)
            if nm.shape != rim.shape:
                raise ConfigError(f"SensedMap.update_cloud: no_mark mask {nm.shape} != range image {rim.shape}")
        self.ensure(x - max_range, y - max_range, x + max_range, y + max_range)
        c = self.config
        g = self.grid
        _low_trace(self._low, float(g.origin[0]), float(g.origin[1]), c.resolution, x, y, th, float(sensor_z),
                   np.ascontiguousarray(rim[:, ::column_step]), el, np.ascontiguousarray(az[::column_step]), lo, hi,
                   float(max_range), np.float32(c.voxel_l_free), np.float32(c.l_occ), np.float32(c.l_min),
                   np.float32(c.l_max), np.ascontiguousarray(nm[:, ::column_step]))
        self._dirty = True

    def clear_rays(self, origin, ends, band) -> None:
        """Clear the voxels crossed by straight rays from ``origin`` (x, y, z above the floor, map frame) to each of
        ``ends`` (N, 3) — a depth camera's returns — where the ray is inside ``band``; the end voxel is not
        touched (the camera's marks are :meth:`mark_points`'). Moving people leave no trail this way."""
        e = np.asarray(ends, dtype=np.float64).reshape(-1, 3)
        o = np.asarray(origin, dtype=np.float64).reshape(3)
        if not len(e) or not np.isfinite(o).all():
            return
        e = e[np.isfinite(e).all(axis=1)]
        lo, hi = (float(v) for v in band)
        c = self.config
        g = self.grid
        _ray_clear(self._low, float(g.origin[0]), float(g.origin[1]), c.resolution, o, e, lo, hi,
                   np.float32(c.voxel_l_free), np.float32(c.l_min))
        self._dirty = True

    def mark_points(self, xyz_world, band) -> int:
        """Mark 3D obstacle points (N, 3): x, y in the map frame, z above the floor (a depth camera's non-ground
        points) into the voxel layer, one log-odds ``l_occ`` per point's voxel; points outside ``band`` are
        ignored. No clearing (the LiDAR's rays clear). Returns the points marked."""
        p = np.asarray(xyz_world, dtype=np.float64).reshape(-1, 3)
        lo, hi = (float(v) for v in band)
        p = p[np.isfinite(p).all(axis=1) & (p[:, 2] >= lo) & (p[:, 2] <= hi)]
        if not len(p):
            return 0
        self.ensure(float(p[:, 0].min()), float(p[:, 1].min()), float(p[:, 0].max()), float(p[:, 1].max()))
        c = self.config
        g = self.grid
        K, H, W = self._low.shape
        ix = np.floor((p[:, 0] - g.origin[0]) / c.resolution).astype(np.int64)
        iy = np.floor((p[:, 1] - g.origin[1]) / c.resolution).astype(np.int64)
        k = np.clip(((p[:, 2] - lo) / ((hi - lo) / K)).astype(np.int64), 0, K - 1)
        ok = (ix >= 0) & (ix < W) & (iy >= 0) & (iy < H)
        k, iy, ix = k[ok], iy[ok], ix[ok]
        # one increment per voxel per call, however many points fall in it
        flat = np.unique(np.ravel_multi_index((k, iy, ix), self._low.shape))
        v = self._low.reshape(-1)
        v[flat] = np.minimum(v[flat] + np.float32(c.l_occ), np.float32(c.l_max))
        self._dirty = True
        return int(len(flat))

    def voxel_obstacles_near(self, x: float, y: float, radius: float) -> np.ndarray:
        """(N, 2) map-frame centres of the voxel layer's obstacle cells within ``radius`` of (x, y): what the 3D
        sensors saw below the planar scan, remembered for the local planner (Nav2's rolling local costmap)."""
        g = self.grid
        res = self.config.resolution
        K, h, w = self._low.shape
        i0 = max(0, int(math.floor((x - radius - g.origin[0]) / res)))
        i1 = min(w, int(math.ceil((x + radius - g.origin[0]) / res)) + 1)
        j0 = max(0, int(math.floor((y - radius - g.origin[1]) / res)))
        j1 = min(h, int(math.ceil((y + radius - g.origin[1]) / res)) + 1)
        if i0 >= i1 or j0 >= j1:
            return np.zeros((0, 2))
        occ = (self._low[:, j0:j1, i0:i1] > self._l_thresh).any(axis=0)
        jj, ii = np.nonzero(occ)
        cx = g.origin[0] + (ii + i0 + 0.5) * res
        cy = g.origin[1] + (jj + j0 + 0.5) * res
        near = (cx - x) ** 2 + (cy - y) ** 2 <= radius * radius
        return np.stack([cx[near], cy[near]], 1)

    def clear_footprint(self, x: float, y: float, radius: float | None = None) -> None:
        """Clear the cells whose centres lie under the robot's inscribed circle at (x, y)."""
        rad = self.inscribed_radius if radius is None else float(radius)
        if rad <= 0:
            return
        self.ensure(x, y, x, y)
        self._clear_disc(x, y, rad, value=self.config.l_min)
        self._clear_disc(x, y, rad, value=self.config.l_min, data=self._low)

    def clear_around(self, x: float, y: float, r: float, keep_voxels: bool = False) -> int:
        """Forget what was sensed within ``r`` m of (x, y) (back to unknown); a recovery. Returns cells reset.
        ``keep_voxels``: leave the voxel layer alone (3D obstacles next to the robot lie in the VLP-16's blind zone
        and may be out of the camera's view: once forgotten they are not seen again before the robot touches them)."""
        n = self._clear_disc(x, y, r, value=0.0)
        if not keep_voxels:
            self._clear_disc(x, y, r, value=0.0, data=self._low)
        return n

    def _clear_disc(self, x: float, y: float, r: float, value: float, data: np.ndarray | None = None) -> int:
        g = self.grid
        res = self.config.resolution
        h, w = g.data.shape
        i0 = max(0, int(math.floor((x - r - g.origin[0]) / res)))
        i1 = min(w, int(math.ceil((x + r - g.origin[0]) / res)) + 1)
        j0 = max(0, int(math.floor((y - r - g.origin[1]) / res)))
        j1 = min(h, int(math.ceil((y + r - g.origin[1]) / res)) + 1)
        if i0 >= i1 or j0 >= j1:
            return 0
        cx = g.origin[0] + (np.arange(i0, i1) + 0.5) * res
        cy = g.origin[1] + (np.arange(j0, j1) + 0.5) * res
        inside = (cx[None, :] - x) ** 2 + (cy[:, None] - y) ** 2 <= r * r
        win = (g.data if data is None else data)[..., j0:j1, i0:i1]
        changed = inside & (win != value)
        if value < 0:
            changed &= win > value
        win[changed] = value
        n = int(changed.sum())
        if n:
            self._dirty = True
        return n

    # -- the costmap -------------------------------------------------------------------------------
    @property
    def obstacles(self) -> np.ndarray:
        occ = self.planar_obstacles | (self._low > self._l_thresh).any(axis=0)
        return occ if self._static is None else occ | self._static

    @property
    def planar_obstacles(self) -> np.ndarray:
        """The planar scans' occupied cells alone (no voxel layer, no static map)."""
        return self.grid.data > self._l_thresh

    @property
    def planar_unknown(self) -> np.ndarray:
        """Cells no planar beam has reached (a float sum of increments is never exactly 0 again)."""
        return self.grid.data == 0.0

    @property
    def unknown(self) -> np.ndarray:
        unk = self.planar_unknown & (self._low == 0.0).all(axis=0)
        if self._static is not None:
            unk &= self._static_unknown  # the given map knows its free and occupied cells
        return unk

    def costmap(self) -> Costmap:
        """The inflated costmap of what is known now (rebuilt only after new information)."""
        if self._costmap is None or self._dirty:
            c = self.config
            g = self.grid
            grid = OccupancyGrid(self.obstacles, c.resolution, (float(g.origin[0]), float(g.origin[1])))
            self._costmap = Costmap(
                grid,
                inscribed_radius=self.inscribed_radius,
                inflation_radius=self.inflation_radius,
                cost_scaling_factor=self.cost_scaling_factor,
                unknown=self.unknown,
                unknown_policy=c.unknown_policy,
                unknown_cost=c.unknown_cost,
            )
            self._dirty = False
        return self._costmap


@nb.njit(cache=True)
def _low_trace(low, ox, oy, res, x, y, th, z0, rim, el, az, zlo, zhi, max_range, l_free, l_occ, l_min, l_max,
               no_mark):
    """The voxel layer's ray pass: for each ray (ring i, column j), clear the voxels (slice, cell) it crosses while
    its height is in [zlo, zhi] (sampled every res/2 of horizontal distance), mark the voxel of its return when
    the return's height is in the band and ``no_mark[i, j]`` is False."""
    K, H, W = low.shape
    dz = (zhi - zlo) / K
    step = 0.5 * res
    for i in range(rim.shape[0]):
        t = math.tan(el[i])
        ce = math.cos(el[i])
        for j in range(rim.shape[1]):
            r = rim[i, j]
            hit = math.isfinite(r)
            h = r * ce if hit else max_range
            if h > max_range:
                h = max_range
                hit = False
            # the part of the ray inside the band: z0 + s t in [zlo, zhi]
            if abs(t) < 1e-12:
                if z0 < zlo or z0 > zhi:
                    continue
                sa, sb = 0.0, h
            else:
                s1 = (zlo - z0) / t
                s2 = (zhi - z0) / t
                sa, sb = (s1, s2) if s1 < s2 else (s2, s1)
                sa = max(sa, 0.0)
                sb = min(sb, h)
            ca = math.cos(th + az[j])
            sn = math.sin(th + az[j])
            end_ix = int(math.floor((x + h * ca - ox) / res))
            end_iy = int(math.floor((y + h * sn - oy) / res))
            zh = z0 + h * t
            mark = hit and zh >= zlo and zh <= zhi and not no_mark[i, j]
            s = sa
            last_ix = -1
            last_iy = -1
            last_k = -1
            while s < sb:
                ix = int(math.floor((x + s * ca - ox) / res))
                iy = int(math.floor((y + s * sn - oy) / res))
                k = min(max(int((z0 + s * t - zlo) / dz), 0), K - 1)
                if (ix != last_ix or iy != last_iy or k != last_k) and 0 <= ix < W and 0 <= iy < H:
                    if not (mark and ix == end_ix and iy == end_iy):
                        v = low[k, iy, ix] + l_free
                        low[k, iy, ix] = l_min if v < l_min else v
                last_ix = ix
                last_iy = iy
                last_k = k
                s += step
            if mark and 0 <= end_ix < W and 0 <= end_iy < H:
                # the voxel of the return and the one below it: a return from the top face of an obstacle lies on
                # the boundary of its voxel, and rays grazing just above the top would clear that voxel alone
                k = min(max(int((zh - zlo) / dz), 0), K - 1)
                for kk in range(max(k - 1, 0), k + 1):
                    v = low[kk, end_iy, end_ix] + l_occ
                    low[kk, end_iy, end_ix] = l_max if v > l_max else v


@nb.njit(cache=True)
def _ray_clear(low, ox, oy, res, o, ends, zlo, zhi, l_free, l_min):
    """Clear voxels along straight 3D rays o → ends[k] (sampled every res/2), inside [zlo, zhi], not the end cell."""
    K, H, W = low.shape
    dz = (zhi - zlo) / K
    step = 0.5 * res
    for k in range(ends.shape[0]):
        ex, ey, ez = ends[k, 0], ends[k, 1], ends[k, 2]
        dx, dy, dzr = ex - o[0], ey - o[1], ez - o[2]
        L = math.sqrt(dx * dx + dy * dy + dzr * dzr)
        if L < 1e-9:
            continue
        end_ix = int(math.floor((ex - ox) / res))
        end_iy = int(math.floor((ey - oy) / res))
        n = int(L / step)
        last_ix = -1
        last_iy = -1
        last_k = -1
        for i in range(n):
            f = i * step / L
            z = o[2] + f * dzr
            if z < zlo or z > zhi:
                continue
            ix = int(math.floor((o[0] + f * dx - ox) / res))
            iy = int(math.floor((o[1] + f * dy - oy) / res))
            if ix == end_ix and iy == end_iy:
                continue
            kk = min(max(int((z - zlo) / dz), 0), K - 1)
            if (ix != last_ix or iy != last_iy or kk != last_k) and 0 <= ix < W and 0 <= iy < H:
                v = low[kk, iy, ix] + l_free
                low[kk, iy, ix] = l_min if v < l_min else v
            last_ix = ix
            last_iy = iy
            last_k = kk


def given_map(scene, resolution: float, z_band: tuple[float, float]) -> tuple[OccupancyGrid, np.ndarray]:
    """(occupancy grid, unknown mask) of a map file the task gives the robot (a ROS map built beforehand, a floor
    plan): the static layer. Solids of material "unknown" (the ROS map importer's unknown cells) become unknown
    space. Only for tasks that really hand the robot this map; never the true world of an evaluation."""
    from lidarnav.world.grid import rasterize
    from lidarnav.world.scene import Scene

    known = Scene(solids=[s for s in scene.solids if s.material != "unknown"], bounds=scene.bounds)
    unknown = Scene(solids=[s for s in scene.solids if s.material == "unknown"], bounds=scene.bounds)
    grid = rasterize(known, resolution, z_band, mode="touch")
    unk = rasterize(unknown, resolution, z_band, mode="touch").data if len(unknown.solids) else None
    return grid, (np.zeros(grid.data.shape, bool) if unk is None else np.asarray(unk, bool))
