"""Point-cloud map → simulation world (paper 003 §2.1, without the Blender step).

A 3D map (a PLY from :mod:`lidarnav.slam.map3d` or any registered cloud in the ``world`` frame) becomes a
2.5D :class:`~lidarnav.world.scene.Scene` the simulator and the learners load:

1. **Ground.** By height: ``ground_z`` is given or estimated (the histogram peak of the lower half of the
   points) and points within ``ground_tolerance`` of it are ground; or from the cloud's ``ground`` field
   (what :class:`lidarnav.perception.ground.GroundRansac` / ``GroundLineFit`` add).
2. **Height band.** The remaining points with ``z_min <= z - ground_z <= z_max`` are counted per cell of a
   grid of ``resolution`` metres; a cell with at least ``min_points`` is occupied.
3. **Cleaning.** 8-connected occupied components smaller than ``min_component_cells`` are dropped, and
   holes up to ``shell_close`` in the remaining shells are closed morphologically.
4. **Interiors.** A LiDAR sees only the surfaces of walls, shelves and pallets, so occupancy from band
   hits is a shell. Unseen-floor gaps between hit cells narrower than ``2 * gap_close`` (between the rings
   on a pallet's top) are closed; then free space that a disc of ``probe_radius`` cannot reach from where
   the floor was seen (inside a shelf, behind the outer walls, slots narrower than the disc) becomes solid.
   Last, a cell that a surface crosses (its band points along a line) and that shows floor is freed when
   its centre lies on the floor's side of the surface — the "center" rule of ``rasterize``.
5. **Solids.** The occupied grid is covered exactly by axis-aligned rectangles
   (:func:`lidarnav.world.grid.grid_to_rectangles`); each becomes a ``Solid`` from ``ground_z`` to the
   height of the cloud over it (``height_percentile`` of the non-ground points above its cells, cells with
   no points taking the height of the nearest cell that has some).
6. **Scene.** Bounds are the cloud's extent plus ``margin``; start and goal regions are put in the largest
   seen-free component (start: the most clearance; goal: the free cell with clearance farthest from it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy import ndimage

from lidarnav.errors import ConfigError, WorldFileError
from lidarnav.world.grid import OccupancyGrid, grid_to_rectangles
from lidarnav.world.scene import Region, Scene, Solid


@dataclass(frozen=True)
class FromCloudConfig:
    """Defaults suit a VLP-16 map of an indoor space at 5 cm.

    resolution: grid cell (m). z_min / z_max: the height band above the ground that makes obstacles (m).
    ground: "height" (within ``ground_tolerance`` of ``ground_z`` or of the histogram peak) or "field" (the
    cloud's bool ``ground`` field, as :mod:`lidarnav.perception.ground` labels it).
    ground_tolerance: points this close to the ground are ground (m). min_points: points per occupied cell.
    min_component_cells: smaller occupied 8-connected blobs are noise. shell_close: holes in hit shells up
    to about this size (m) are closed (0 = off). fill_unseen: fill interiors (step 4). gap_close: unseen
    gaps between hit cells narrower than twice this (m) are filled first. probe_radius: free space counts
    as reached from the seen floor where a disc of this radius (m) fits (0: plain connectivity).
    height_percentile: of the point heights over a solid, for its top (0-100).
    min_height: lowest solid top above the ground (m). margin: bounds padding (m). robot_radius: the clearance
    the start and goal regions need (m). material: of every solid.
    """

    resolution: float = 0.05
    z_min: float = 0.1
    z_max: float = 2.0
    ground: Literal["height", "field"] = "height"
    ground_z: float | None = None
    ground_tolerance: float = 0.05
    min_points: int = 2
    min_component_cells: int = 4
    shell_close: float = 0.05
    fill_unseen: bool = True
    gap_close: float = 0.25
    probe_radius: float = 0.1
    height_percentile: float = 98.0
    min_height: float = 0.1
    margin: float = 0.25
    robot_radius: float = 0.3
    material: str = "wall"

    def __post_init__(self) -> None:
        def positive(name: str) -> None:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(f"FromCloudConfig.{name} must be a finite number > 0, got {v!r}")

        for name in ("resolution", "ground_tolerance", "min_height", "robot_radius"):
            positive(name)
        if not (math.isfinite(self.z_min) and math.isfinite(self.z_max) and self.z_max > self.z_min):
            raise ConfigError(f"FromCloudConfig needs finite z_min < z_max, got {self.z_min}, {self.z_max}")
        if self.ground not in ("height", "field"):
            raise ConfigError(f"FromCloudConfig.ground must be 'height' or 'field', got {self.ground!r}")
        if self.ground_z is not None and not math.isfinite(self.ground_z):
            raise ConfigError(f"FromCloudConfig.ground_z must be finite, got {self.ground_z}")
        if self.min_points < 1 or self.min_component_cells < 1:
            raise ConfigError("FromCloudConfig.min_points and min_component_cells must be >= 1")
        if not 0.0 <= self.height_percentile <= 100.0:
            raise ConfigError(f"FromCloudConfig.height_percentile must be in [0, 100], got {self.height_percentile}")
        if not (math.isfinite(self.margin) and self.margin >= 0):
            raise ConfigError(f"FromCloudConfig.margin must be >= 0, got {self.margin}")


@dataclass
class CloudWorld:
    """What :func:`scene_from_cloud` made: the scene, its occupancy grid and the intermediate layers."""

    scene: Scene
    grid: OccupancyGrid  # final occupancy (band hits + filled interiors)
    seen_free: np.ndarray  # (H, W) bool: cells where the ground was observed and nothing stands
    heights: np.ndarray  # (H, W) float: top of the points over each cell above ground (nan where none)
    ground_z: float
    info: dict


def estimate_ground_z(z: np.ndarray, bin_size: float = 0.02) -> float:
    """The ground height of a map: the histogram peak of the lower half of the point heights."""
    z = np.asarray(z, np.float64)
    low = z[z <= np.percentile(z, 50)]
    lo, hi = float(low.min()), float(low.max())
    nb = max(1, int(math.ceil((hi - lo) / bin_size)))
    h, edges = np.histogram(low, bins=nb, range=(lo, lo + nb * bin_size))
    k = int(np.argmax(h))
    sel = low[(low >= edges[k]) & (low <= edges[k + 1])]
    return float(np.median(sel))


def _ground_mask(xyz: np.ndarray, labels: np.ndarray | None, cfg: FromCloudConfig) -> tuple[np.ndarray, float]:
    if labels is not None:  # a ``ground`` field, e.g. from lidarnav.perception.ground
        mask = np.asarray(labels, bool)
        if not mask.any():
            raise ConfigError("the cloud's 'ground' field marks no point; give ground_z or use ground='height'")
        gz = float(np.median(xyz[mask, 2])) if cfg.ground_z is None else float(cfg.ground_z)
        return mask, gz
    gz = estimate_ground_z(xyz[:, 2]) if cfg.ground_z is None else float(cfg.ground_z)
    return np.abs(xyz[:, 2] - gz) <= cfg.ground_tolerance, gz


def scene_from_cloud(cloud, config: FromCloudConfig | None = None, *, source: str = "<cloud>", **kw) -> CloudWorld:
    """Turn a point-cloud map (``PointCloud`` or (N, 3) array, world frame) into a :class:`CloudWorld`."""
    cfg = config or FromCloudConfig(**kw)
    xyz = np.asarray(getattr(cloud, "xyz", cloud), np.float64)
    if xyz.ndim != 2 or xyz.shape[1] != 3:
        raise WorldFileError(source, "points", f"expected an (N, 3) cloud, got shape {xyz.shape}")
    labels = getattr(cloud, "fields", {}).get("ground") if cfg.ground == "field" else None
    if cfg.ground == "field" and labels is None:
        raise WorldFileError(source, "field ground", "ground='field' needs a per-point bool field 'ground'")
    finite = np.all(np.isfinite(xyz), axis=1)
    xyz = xyz[finite]
    labels = None if labels is None else np.asarray(labels)[finite]
    if xyz.shape[0] < 10:
        raise WorldFileError(source, "points", f"a map needs at least 10 finite points, got {xyz.shape[0]}")
    is_ground, gz = _ground_mask(xyz, labels, cfg)
    rel = xyz[:, 2] - gz
    above = ~is_ground & (rel > 0)
    band = above & (rel >= cfg.z_min) & (rel <= cfg.z_max)
    if not band.any():
        raise WorldFileError(
            source, "points", f"no point lies in the height band {cfg.z_min}..{cfg.z_max} m above ground {gz:.3f} m"
        )

    res = cfg.resolution
    lo = np.floor((xyz[:, :2].min(axis=0) - cfg.margin) / res) * res
    hi = np.ceil((xyz[:, :2].max(axis=0) + cfg.margin) / res) * res
    w = max(1, int(round((hi[0] - lo[0]) / res)))
    h = max(1, int(round((hi[1] - lo[1]) / res)))
    if w * h > 50_000_000:
        raise ConfigError(f"grid of {w} x {h} cells at {res} m is too large; use a coarser resolution")

    def cells(p: np.ndarray) -> np.ndarray:
        ix = np.clip(np.floor((p[:, 0] - lo[0]) / res).astype(np.int64), 0, w - 1)
        iy = np.clip(np.floor((p[:, 1] - lo[1]) / res).astype(np.int64), 0, h - 1)
        return iy * w + ix

    hits = np.bincount(cells(xyz[band]), minlength=w * h).reshape(h, w) >= cfg.min_points
    gcount, floor = _floor_evidence(xyz[is_ground], cells, w, h, lo, res, cfg.min_points)
    occ = hits.copy()
    lab, n = ndimage.label(occ, structure=np.ones((3, 3), int))
    removed = 0
    if n:
        sizes = np.bincount(lab.ravel(), minlength=n + 1)
        small = sizes < cfg.min_component_cells
        small[0] = False
        removed = int(small[1:].sum())
        occ &= ~small[lab]
    seen = floor
    filled = 0
    if cfg.shell_close > 0:  # one-cell holes in a wall's shell (a cell that got a single point) are closed
        k = max(1, int(round(cfg.shell_close / res)))
        closed = ndimage.binary_closing(np.pad(occ, k + 1), np.ones((2 * k + 1, 2 * k + 1), bool))
        occ = closed[k + 1 : -k - 1, k + 1 : -k - 1]
    if cfg.fill_unseen:
        # gaps narrower than 2 * gap_close between hit cells where the floor was never seen (between the
        # LiDAR rings on a pallet's top, say) are solid; then free components with no floor seen are interiors
        k = int(round(cfg.gap_close / res))
        if k > 0:
            closed = ndimage.binary_closing(np.pad(occ, k + 1), _disk(k))[k + 1 : -k - 1, k + 1 : -k - 1]
            add = closed & ~occ & ~seen
            filled += int(add.sum())
            occ = occ | add
        # free space a disc of probe_radius can reach from where the floor was seen; the rest is interior
        free = ~occ
        kr = int(round(cfg.probe_radius / res))
        disk = _disk(kr)
        core = ndimage.binary_erosion(free, disk, border_value=1) if kr > 0 else free
        flab, fn = ndimage.label(core)  # 4-connected
        if fn:
            keep = np.zeros(fn + 1, bool)
            keep[np.unique(flab[seen & core])] = True
            keep[0] = False
            reach = keep[flab]
            if kr > 0:
                reach = ndimage.binary_dilation(reach, disk) & free
            interior = free & ~reach
        else:
            interior = free
        filled += int(interior.sum())
        occ = occ | interior
    # A cell a wall crosses is occupied only when its centre is behind the wall (what rasterize's "center"
    # mode does); the floor points in it tell which side is free. This also frees the cell beside a wall
    # lying on a cell border that got the wall's points by rounding.
    beside = occ & hits & floor & _free_side(xyz[band], xyz[is_ground], cells, w, h, lo, res, cfg.min_points)
    occ &= ~beside
    seen_free = seen & ~occ

    # per-cell top of the points above ground (any height: a wall's top may be above the band)
    tops = np.full(w * h, -np.inf)
    if above.any():
        np.maximum.at(tops, cells(xyz[above]), rel[above])
    heights = tops.reshape(h, w)
    heights[~np.isfinite(heights)] = np.nan
    solids = _solids(occ, heights, xyz[above], rel[above], lo, res, gz, cfg)

    bounds = (float(lo[0]), float(lo[1]), float(lo[0] + w * res), float(lo[1] + h * res))
    scene = Scene(solids=[], bounds=bounds, ground_z=gz, name="from_cloud")
    scene.extend(solids)
    grid = OccupancyGrid(occ, res, (float(lo[0]), float(lo[1])))
    start, goal = _regions(grid, seen_free, cfg.robot_radius)
    scene.start, scene.goal = start, goal
    info = {
        "points": int(xyz.shape[0]),
        "ground_points": int(is_ground.sum()),
        "band_points": int(band.sum()),
        "ground_z": round(gz, 4),
        "grid": [w, h],
        "occupied_cells": int(occ.sum()),
        "removed_components": removed,
        "filled_cells": filled,
        "solids": len(solids),
    }
    scene.meta = {"source": str(source), "from_cloud": {**_plain_config(cfg), **info}}
    return CloudWorld(scene, grid, seen_free, heights, gz, info)


def _disk(k: int) -> np.ndarray:
    yy, xx = np.mgrid[-k : k + 1, -k : k + 1]
    return xx * xx + yy * yy <= k * k


def _cell_extent(p: np.ndarray, idx: np.ndarray, n: int, lo: np.ndarray, res: float):
    """Per cell and axis (x, y): the lowest and highest position of its points inside the cell (0..1)."""
    mn = np.full((2, n), np.inf)
    mx = np.full((2, n), -np.inf)
    for d in range(2):
        u = (p[:, d] - lo[d]) / res
        u = u - np.floor(u)
        np.minimum.at(mn[d], idx, u)
        np.maximum.at(mx[d], idx, u)
    return mn, mx


def _floor_evidence(g: np.ndarray, cells, w: int, h: int, lo: np.ndarray, res: float, min_points: int):
    """Floor points per cell, and where they show a patch of floor: at least ``min_points`` spread over at
    least a fifth of the cell along both axes. Floor points that round into the cell behind a surface lying
    on a cell border sit on that border (no spread across it) and do not count."""
    idx = cells(g)
    count = np.bincount(idx, minlength=w * h)
    mn, mx = _cell_extent(g, idx, w * h, lo, res)
    spread = np.all(mx - mn >= 0.2, axis=0)
    return count.reshape(h, w), ((count >= min_points) & spread).reshape(h, w)


def _free_side(band: np.ndarray, ground: np.ndarray, cells, w: int, h: int, lo: np.ndarray, res: float,
               min_points: int, flat: float = 0.3) -> np.ndarray:
    """Cells that a surface crosses with its centre on the free side.

    Where the band points of a cell lie along a line across it (their spread along x or y below ``flat`` of
    a cell, along the other axis at least half a cell) and the cell also holds floor points, the floor tells
    which side of that line is free; the cell is free when its centre is on that side (as
    ``rasterize(mode="center")`` decides). Callers keep only
    cells whose floor points spread over the cell (floor that rounded in across a border says nothing)."""
    n = w * h
    ib, ig = cells(band), cells(ground)
    nb = np.bincount(ib, minlength=n)
    ng = np.bincount(ig, minlength=n)
    mn, mx = _cell_extent(band, ib, n, lo, res)
    out = np.zeros(n, bool)
    decided = np.zeros(n, bool)
    for d in range(2):
        ub = (band[:, d] - lo[d]) / res
        ug = (ground[:, d] - lo[d]) / res
        fb = np.bincount(ib, weights=ub - np.floor(ub), minlength=n) / np.maximum(nb, 1)
        fg = np.bincount(ig, weights=ug - np.floor(ug), minlength=n) / np.maximum(ng, 1)
        across = mx[1 - d] - mn[1 - d] >= 0.5  # the points run across the cell, not a blob
        line = (nb > 0) & (ng >= min_points) & (mx[d] - mn[d] < flat) & across & ~decided
        floor_low = fg < fb  # the floor lies on the low side of the surface, the solid on the high side
        centre_free = np.where(floor_low, fb > 0.5, fb < 0.5)
        out |= line & centre_free
        decided |= line
    return out.reshape(h, w)


def _plain_config(cfg: FromCloudConfig) -> dict:
    return {k: getattr(cfg, k) for k in cfg.__dataclass_fields__}


def _solids(occ, heights, pts, rel, lo, res, gz, cfg: FromCloudConfig) -> list[Solid]:
    h, w = occ.shape
    known = np.isfinite(heights) & occ
    if known.any():
        _, (iy, ix) = ndimage.distance_transform_edt(~known, return_indices=True)
        filled_h = heights[iy, ix]
    else:
        filled_h = np.full(occ.shape, cfg.z_max)
    out: list[Solid] = []
    for k, (ix0, iy0, ix1, iy1) in enumerate(grid_to_rectangles(occ)):
        hv = filled_h[iy0:iy1, ix0:ix1].ravel()
        top = float(np.percentile(hv, cfg.height_percentile)) if hv.size else cfg.z_max
        top = max(top, cfg.min_height)
        out.append(
            Solid.rect(
                float(lo[0] + ix0 * res),
                float(lo[1] + iy0 * res),
                float(lo[0] + ix1 * res),
                float(lo[1] + iy1 * res),
                gz,
                gz + top,
                cfg.material,
                f"cloud_{k}",
            )
        )
    return out


def _regions(grid: OccupancyGrid, seen_free: np.ndarray, robot_radius: float) -> tuple[Region | None, Region | None]:
    free = seen_free & ~grid.data
    if not free.any():
        return None, None
    lab, n = ndimage.label(free, structure=np.ones((3, 3), int))
    sizes = np.bincount(lab.ravel(), minlength=n + 1)
    sizes[0] = 0
    big = lab == int(np.argmax(sizes))
    clear = grid.distance_field()
    ok = big & (clear > robot_radius + grid.resolution)
    if not ok.any():
        return None, None
    cand = np.where(ok, clear, -1.0)
    sy, sx = np.unravel_index(int(np.argmax(cand)), cand.shape)
    iy, ix = np.nonzero(ok)
    far = int(np.argmax((iy - sy) ** 2 + (ix - sx) ** 2))
    half = 0.5 * min(robot_radius, 0.5)
    regions = []
    for jy, jx in ((sy, sx), (iy[far], ix[far])):
        cx, cy = grid.cell_to_world(jx, jy)
        regions.append(Region(float(cx) - half, float(cy) - half, float(cx) + half, float(cy) + half))
    return regions[0], regions[1]


def load_cloud_world(path, config: FromCloudConfig | None = None, **kw) -> CloudWorld:
    """Read a point-cloud file (PLY, PCD, KITTI .bin, .npy) and convert it."""
    from lidarnav.io.pointcloud_io import read_cloud

    return scene_from_cloud(read_cloud(path), config, source=str(path), **kw)
