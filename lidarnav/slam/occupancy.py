"""Log-odds occupancy-grid mapping from poses and planar scans, with PNG and ROS map_server export.

Each beam is ray traced from the laser's position to its end point with an integer Bresenham walk (numba): the
cells it crosses get ``l_free`` (a negative log-odds increment), the end cell gets ``l_occ`` when the beam hit
something. Beams without a return (NaN, ``inf``, ``>= range_max``) mark free space up to ``free_range`` when that
is positive, and nothing otherwise; beams longer than ``max_range`` are cut there and count as no return. Cell values
are clamped to ``[l_min, l_max]``. The grid grows (by whole ``grow_margin`` blocks) whenever a scan reaches beyond
it, so no map extent has to be known in advance. ``data[iy, ix]`` with row 0 at the smallest y, as in ROS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit

from lidarnav.errors import ConfigError
from lidarnav.fileio import atomic_write_bytes, atomic_write_text


@dataclass(frozen=True)
class OccupancyConfig:
    resolution: float = 0.05  # m per cell
    l_occ: float = 0.85  # log-odds added to the end cell of a hit
    l_free: float = -0.4  # log-odds added to every crossed cell
    l_min: float = -2.0  # clamping
    l_max: float = 3.5
    max_range: float = 30.0  # m; longer beams are cut here and treated as no return
    free_range: float = 0.0  # m; no-return beams clear this far (0: they clear nothing)
    grow_margin: float = 10.0  # m added on every side when the grid has to grow
    occupied_thresh: float = 0.65  # probability above which a cell is occupied in exports
    free_thresh: float = 0.196  # probability below which a cell is free in exports

    def __post_init__(self) -> None:
        if not self.resolution > 0:
            raise ConfigError(f"OccupancyConfig.resolution must be > 0, got {self.resolution}")
        if not (self.l_occ > 0 > self.l_free):
            raise ConfigError(f"OccupancyConfig needs l_occ > 0 > l_free, got {self.l_occ}, {self.l_free}")
        if not self.l_min < 0 < self.l_max:
            raise ConfigError(f"OccupancyConfig needs l_min < 0 < l_max, got {self.l_min}, {self.l_max}")
        if not self.max_range > 0 or self.free_range < 0 or not self.grow_margin > 0:
            raise ConfigError("OccupancyConfig: max_range and grow_margin must be > 0, free_range >= 0")
        if not 0 <= self.free_thresh <= self.occupied_thresh <= 1:
            raise ConfigError("OccupancyConfig needs 0 <= free_thresh <= occupied_thresh <= 1")


@njit(cache=True)
def _trace(grid, x0, y0, ex, ey, hit, l_free, l_occ, l_min, l_max):
    """Bresenham from cell (x0, y0) to each end cell (ex[k], ey[k]); all cells inside the grid (caller ensures)."""
    for k in range(ex.shape[0]):
        x1 = ex[k]
        y1 = ey[k]
        dx = abs(x1 - x0)
        dy = -abs(y1 - y0)
        sx = 1 if x0 < x1 else -1
        sy = 1 if y0 < y1 else -1
        err = dx + dy
        x = x0
        y = y0
        while x != x1 or y != y1:
            v = grid[y, x] + l_free
            grid[y, x] = l_min if v < l_min else v
            e2 = 2 * err
            if e2 >= dy:
                err += dy
                x += sx
            if e2 <= dx:
                err += dx
                y += sy
        if hit[k]:
            v = grid[y1, x1] + l_occ
            grid[y1, x1] = l_max if v > l_max else v
        else:
            v = grid[y1, x1] + l_free
            grid[y1, x1] = l_min if v < l_min else v


class LogOddsGrid:
    """A growing log-odds occupancy grid (0 = unknown)."""

    def __init__(self, config: OccupancyConfig | None = None, bounds=None) -> None:
        self.config = config or OccupancyConfig()
        self.origin = np.zeros(2)  # world position of the lower-left corner of cell (0, 0)
        self.data = np.zeros((0, 0), dtype=np.float32)
        if bounds is not None:
            self.ensure(*bounds)

    @property
    def resolution(self) -> float:
        return self.config.resolution

    @property
    def shape(self) -> tuple[int, int]:
        return self.data.shape

    @property
    def extent(self) -> tuple[float, float, float, float]:
        h, w = self.data.shape
        r = self.resolution
        return (self.origin[0], self.origin[0] + w * r, self.origin[1], self.origin[1] + h * r)

    def ensure(self, xmin: float, ymin: float, xmax: float, ymax: float) -> None:
        """Grow the grid (keeping its contents and cell lattice) so that the box lies inside it."""
        r = self.resolution
        m = self.config.grow_margin
        h, w = self.data.shape
        if not (h and w):
            ox, oy = math.floor((xmin - m) / r) * r, math.floor((ymin - m) / r) * r
            nw = int(math.ceil((xmax + m - ox) / r)) + 1
            nh = int(math.ceil((ymax + m - oy) / r)) + 1
            self.origin = np.array([ox, oy])
            self.data = np.zeros((nh, nw), dtype=np.float32)
            return
        x0, x1, y0, y1 = self.extent
        if xmin >= x0 and ymin >= y0 and xmax < x1 and ymax < y1:
            return
        add_l = int(math.ceil((x0 - xmin + m) / r)) if xmin < x0 else 0
        add_b = int(math.ceil((y0 - ymin + m) / r)) if ymin < y0 else 0
        add_r = int(math.ceil((xmax + m - x1) / r)) if xmax >= x1 else 0
        add_t = int(math.ceil((ymax + m - y1) / r)) if ymax >= y1 else 0
        new = np.zeros((h + add_b + add_t, w + add_l + add_r), dtype=np.float32)
        new[add_b : add_b + h, add_l : add_l + w] = self.data
        self.origin = self.origin - np.array([add_l, add_b]) * r
        self.data = new

    def world_to_cell(self, xy: np.ndarray) -> np.ndarray:
        return np.floor((np.asarray(xy, dtype=np.float64) - self.origin) / self.resolution).astype(np.int64)

    def integrate(self, sensor_pose, ranges: np.ndarray, angles: np.ndarray, range_max: float = math.inf,
                  range_min: float = 0.0) -> None:
        """Add one scan taken by a sensor at ``sensor_pose`` (x, y, theta in the map frame)."""
        cfg = self.config
        x, y, th = (float(v) for v in sensor_pose)
        r = np.asarray(ranges, dtype=np.float64)
        a = np.asarray(angles, dtype=np.float64)
        with np.errstate(invalid="ignore"):
            hit = np.isfinite(r) & (r < range_max) & (r > range_min) & (r <= cfg.max_range)
            noret = ~hit & ~(np.isfinite(r) & (r <= range_min))
        rr = np.where(hit, r, cfg.free_range)
        use = hit | (noret & (cfg.free_range > 0))
        if not use.any():
            return
        rr, aa, hh = rr[use], a[use], hit[use]
        ex = x + rr * np.cos(th + aa)
        ey = y + rr * np.sin(th + aa)
        self.ensure(min(ex.min(), x), min(ey.min(), y), max(ex.max(), x), max(ey.max(), y))
        c0 = self.world_to_cell(np.array([x, y]))
        ce = self.world_to_cell(np.stack([ex, ey], axis=1))
        _trace(self.data, int(c0[0]), int(c0[1]), np.ascontiguousarray(ce[:, 0]), np.ascontiguousarray(ce[:, 1]),
               hh, np.float32(cfg.l_free), np.float32(cfg.l_occ), np.float32(cfg.l_min), np.float32(cfg.l_max))

    def probability(self) -> np.ndarray:
        return 1.0 - 1.0 / (1.0 + np.exp(self.data.astype(np.float64)))

    def trinary(self) -> np.ndarray:
        """int8 grid: 1 occupied, 0 free, -1 unknown (thresholds of the config)."""
        p = self.probability()
        out = np.full(p.shape, -1, dtype=np.int8)
        out[p > self.config.occupied_thresh] = 1
        out[p < self.config.free_thresh] = 0
        return out

    def cropped(self, pad_cells: int = 10) -> LogOddsGrid:
        """A copy cut down to the known cells plus a pad."""
        known = self.data != 0
        g = LogOddsGrid(self.config)
        if not known.any():
            return g
        ys, xs = np.nonzero(known)
        y0, y1 = max(ys.min() - pad_cells, 0), min(ys.max() + pad_cells + 1, self.data.shape[0])
        x0, x1 = max(xs.min() - pad_cells, 0), min(xs.max() + pad_cells + 1, self.data.shape[1])
        g.data = self.data[y0:y1, x0:x1].copy()
        g.origin = self.origin + np.array([x0, y0]) * self.resolution
        return g

    def image(self) -> np.ndarray:
        """uint8 image, top row = largest y: occupied 0, free 254, unknown 205 (map_server trinary values)."""
        t = self.trinary()
        img = np.full(t.shape, 205, dtype=np.uint8)
        img[t == 0] = 254
        img[t == 1] = 0
        return np.flipud(img)

    def save_png(self, path, trajectory: np.ndarray | None = None, scale: int = 1) -> Path:
        """The map as a PNG (grey = unknown), with an optional (K, 2+) trajectory drawn in red."""
        import io

        from PIL import Image, ImageDraw

        img = Image.fromarray(self.image(), mode="L").convert("RGB")
        if scale > 1:
            img = img.resize((img.width * scale, img.height * scale), Image.NEAREST)
        if trajectory is not None and len(trajectory) > 1:
            h = self.data.shape[0]
            c = (np.asarray(trajectory, dtype=float)[:, :2] - self.origin) / self.resolution
            pts = [(float(u * scale), float((h - v) * scale)) for u, v in c]
            ImageDraw.Draw(img).line(pts, fill=(220, 30, 30), width=max(1, scale))
        buf = io.BytesIO()
        img.save(buf, format="PNG")
        return atomic_write_bytes(path, buf.getvalue())

    def save_ros_map(self, yaml_path) -> tuple[Path, Path]:
        """map_server map: a P5 PGM beside ``yaml_path`` plus the YAML (trinary; ``load_ros_map`` reads it back)."""
        import yaml

        yaml_path = Path(yaml_path)
        pgm_path = yaml_path.with_suffix(".pgm")
        img = self.image()
        h, w = img.shape
        atomic_write_bytes(pgm_path, f"P5\n# lidarnav occupancy\n{w} {h}\n255\n".encode("ascii") + img.tobytes())
        meta = {
            "image": pgm_path.name,
            "resolution": float(self.resolution),
            "origin": [float(self.origin[0]), float(self.origin[1]), 0.0],
            "negate": 0,
            "occupied_thresh": float(self.config.occupied_thresh),
            "free_thresh": float(self.config.free_thresh),
            "mode": "trinary",
        }
        atomic_write_text(yaml_path, yaml.safe_dump(meta, sort_keys=False, default_flow_style=None))
        return yaml_path, pgm_path


def build_map(log, poses: np.ndarray, config: OccupancyConfig | None = None, every: int = 1) -> LogOddsGrid:
    """Occupancy grid of a :class:`~lidarnav.io.laserlog.LaserLog` from (N, 3) base poses (every ``every``-th scan)."""
    poses = np.asarray(poses, dtype=np.float64)
    if poses.shape != (len(log.scans), 3):
        raise ConfigError(f"build_map: poses must be ({len(log.scans)}, 3), got {poses.shape}")
    g = LogOddsGrid(config)
    for k in range(0, len(log.scans), max(int(every), 1)):
        s = log.scans[k]
        if not np.isfinite(poses[k]).all():
            continue
        p = poses[k]
        ox, oy, oth = s.laser_offset
        c, sn = math.cos(p[2]), math.sin(p[2])
        sensor = (p[0] + c * ox - sn * oy, p[1] + sn * ox + c * oy, p[2] + oth)
        g.integrate(sensor, s.ranges, s.angles, s.range_max, s.range_min)
    return g
