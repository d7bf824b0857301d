"""IDLE waypoint selection: Information-based Distance Limited Exploration (paper 003 §3.1, eq. 2).

Points of interest (POIs) ``c_i`` are extracted from the current 2D scan and, when one is given, the map:

* **gaps** — two consecutive beams with valid returns whose ranges differ by more than ``gap_threshold``:
  the POI is the midpoint of their two end points (an opening behind an occluding edge). A jump that
  continues the surface seen beside it — one end point within ``surface_tolerance`` of the line through
  the other end point and its outer neighbour — is one surface sampled sparsely at a grazing angle, not
  a gap (a face hit by only the two beams of the pair cannot be told from a gap and stays one);
* **edges** — a valid return next to a run of at least ``min_free_beams`` beams that returned nothing
  (``inf`` or >= ``range_max``): the non-return counts as a reading at ``range_max``, and the POI is the
  midpoint of the two end points (the edge of free space whose end the scanner cannot see); every such
  run also gets free-space POIs at ``free_depth`` x ``range_max`` along its beams, ``free_spacing`` rad
  apart and centred on the run (a corridor going on beyond the range gets one on its axis);
* **frontiers** — with a :class:`~lidarnav.planning.costmap.Costmap` that holds unknown space, the known,
  traversable cells with an unknown 4-neighbour; every 8-connected frontier segment of at least
  ``frontier_min_cells`` cells gives POIs at least ``frontier_spacing`` apart, each one a frontier cell
  (the first the cell nearest the segment's centroid, then greedily the farthest from those kept).

NaN, negative and below-``range_min`` readings carry no information: a pair with one is skipped, and a
scanner with no finite ``range_max`` gives no edge POIs. POIs closer than ``min_clearance`` to a scan
return, closer than ``min_distance`` to the robot, outside the costmap's traversable cells (when a costmap
is given) or within ``merge_distance`` of an earlier POI are dropped.

Each POI is scored with eq. 2 of paper 003 — the **lowest** score is the next waypoint::

    h(c_i) = w_d · tanh( e^{(d(p_t, c_i) / (l2 - l1))²} - e^{(l2 / (l2 - l1))²} ) · l2     (distance term)
           + w_g · d(c_i, g)                                                              (goal term)
           + w_I · e^{I_{i,t}}                                                            (information term)

``d(p_t, c_i)`` is the Euclidean distance from the robot to the POI, ``d(c_i, g)`` from the POI to the goal;
the weights ``w_d = w_g = w_I = 1`` give eq. 2 exactly. Paper 003 does not give l1 and l2; the defaults
5 m and 10 m are those of the authors' reference script (l2 there is about the distance the learned local
policy handles; with our 10 m scanner every scan POI lies within l2, so only remembered and frontier POIs
beyond 10 m feel the step). The distance term is a soft step of height 2·l2:
about -l2 for POIs within ``l2`` of the robot and +l2 beyond it (the switch gets sharper as l1 -> l2), so
POIs farther than the distance the local planner handles well are penalised by ~2·l2 and, within that
distance, the goal and information terms decide. ``distance_form="ratio"`` uses instead
``tanh(e^{(d / (l2 - l1))²} / e^{(l2 / (l2 - l1))²}) · l2``, the quotient form of the authors' (Cimurs et al.)
reference script, which rises smoothly from 0 to ~l2 as d approaches and passes l2 (the script divides by
l1 rather than l2 - l1; at its l1 = 5, l2 = 10 the two are the same).

``I_{i,t}`` — "the map information score calculated with a kernel k over candidate POIs" — is the mean cell
value over a square kernel of side ``kernel_size`` metres centred on the POI (cells outside the map are left
out of the mean), cells valued ``value_unknown`` = 0, ``value_free`` = 1, ``value_obstacle`` = 5, and
``e^I`` is capped at ``info_cap`` = 50. These constants are not given in paper 003; they are the values of
the authors' reference script (their 15-pixel kernel at 0.1 m is our 1.5 m). With them a POI surrounded by
unknown space scores e^0 = 1, one in fully known free space e^1 ≈ 2.7, one next to obstacles up to 50: the
term steers towards unexplored space and away from walls. The map is the costmap when one is given
(255 unknown, 254 lethal obstacle, anything else known free), else a local grid ray-cast from the scan
(cells along a beam up to its return are free, the return cell is an obstacle, the rest unknown).

The goal itself is the waypoint (:func:`select_waypoint`) when it is within ``goal_reach_distance`` of the
robot, or visible: within the scan's ``range_max``, no scan return within ``visibility_clearance`` of the
straight segment robot -> goal, the beam towards the goal not shorter than the goal, and — with a costmap —
every cell on that segment traversable. With no POI left, the goal is returned as well.

:class:`IdleWaypointSelector` keeps the POIs of earlier scans (so the robot can fall back on them when a
way closes), forgets the ones within ``reached_distance`` of a waypoint it reached, and changes its current
waypoint only for one that scores ``switch_margin`` better.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from scipy import ndimage

from lidarnav.errors import ConfigError
from lidarnav.planning.base import Goal

__all__ = [
    "EDGE",
    "FRONTIER",
    "GAP",
    "KIND_NAMES",
    "MEMORY",
    "Candidates",
    "IdleConfig",
    "IdleWaypointSelector",
    "ValueGrid",
    "Waypoint",
    "costmap_value_grid",
    "frontier_cells",
    "goal_visible",
    "idle_candidates",
    "idle_score",
    "idle_terms",
    "information_score",
    "scan_value_grid",
    "select_waypoint",
]

GAP = 0
EDGE = 1
FRONTIER = 2
MEMORY = 3  # a POI remembered from an earlier scan (IdleWaypointSelector)
KIND_NAMES = {GAP: "gap", EDGE: "edge", FRONTIER: "frontier", MEMORY: "memory"}


@dataclass(frozen=True)
class IdleConfig:
    """Constants of IDLE. ``l1``, ``l2`` and the weights are eq. 2's; the rest are documented above."""

    # eq. 2
    l1: float = 5.0  # m, inner distance limit
    l2: float = 10.0  # m, outer distance limit
    distance_weight: float = 1.0
    goal_weight: float = 1.0
    info_weight: float = 1.0
    distance_form: Literal["difference", "ratio"] = "difference"
    # information term
    kernel_size: float = 1.5  # m, side of the square kernel k
    value_unknown: float = 0.0
    value_free: float = 1.0
    value_obstacle: float = 5.0
    info_cap: float = 50.0  # e^I is capped here
    scan_grid_resolution: float = 0.1  # m, cells of the scan-made grid used when no costmap is given
    # POI extraction
    gap_threshold: float = 1.0  # m, range jump between consecutive beams that makes a gap
    surface_tolerance: float = 0.05  # m: a jump continuing the surface seen beside it is one grazing surface
    min_free_beams: int = 2  # a run of non-returns shorter than this is a dropout, not free space
    free_depth: float = 0.75  # fraction of range_max at which free-space POIs are put along a non-return run
    free_spacing: float = math.pi / 4  # rad between free-space POIs of one run
    min_clearance: float = 0.45  # m from any scan return
    min_distance: float = 0.5  # m from the robot
    merge_distance: float = 0.3  # m, POIs closer than this to an earlier one are dropped
    frontier_min_cells: int = 3
    frontier_spacing: float = 1.0  # m between POIs on one frontier segment
    # goal
    goal_reach_distance: float = 0.5  # m: a goal this close is always the waypoint
    visibility_clearance: float = 0.3  # m, free half-width of the line of sight to the goal
    # IdleWaypointSelector
    reached_distance: float = 0.5  # m: a waypoint this close counts as reached
    switch_margin: float = 0.5  # score units a new POI must beat the current waypoint by
    max_memory: int = 200  # POIs remembered

    def __post_init__(self) -> None:
        positive = ("l1", "l2", "kernel_size", "scan_grid_resolution", "gap_threshold", "frontier_spacing")
        for name in (*positive, "surface_tolerance", "free_spacing"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and (v > 0 or (name == "l1" and v == 0))):
                raise ConfigError(f"IdleConfig.{name} must be a finite number > 0, got {v!r}")
        if not self.l1 < self.l2:
            raise ConfigError(f"IdleConfig needs 0 <= l1 < l2, got l1={self.l1}, l2={self.l2}")
        for name in (
            "distance_weight",
            "goal_weight",
            "info_weight",
            "info_cap",
            "min_clearance",
            "min_distance",
            "merge_distance",
            "goal_reach_distance",
            "visibility_clearance",
            "reached_distance",
            "switch_margin",
        ):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"IdleConfig.{name} must be a finite number >= 0, got {v!r}")
        for name in ("value_unknown", "value_free", "value_obstacle"):
            if not math.isfinite(getattr(self, name)):
                raise ConfigError(f"IdleConfig.{name} must be finite")
        if self.distance_form not in ("difference", "ratio"):
            raise ConfigError(f"IdleConfig.distance_form must be 'difference' or 'ratio', got {self.distance_form!r}")
        if not 0 < self.free_depth < 1:
            raise ConfigError(f"IdleConfig.free_depth must be in (0, 1), got {self.free_depth!r}")
        for name in ("frontier_min_cells", "max_memory", "min_free_beams"):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                raise ConfigError(f"IdleConfig.{name} must be an integer >= 1, got {v!r}")


@dataclass
class Candidates:
    """POIs in the world frame: ``points`` (K, 2) and ``kinds`` (K,) int8 (GAP, EDGE, FRONTIER, MEMORY)."""

    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    kinds: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int8))

    def __post_init__(self) -> None:
        self.points = np.asarray(self.points, dtype=np.float64).reshape(-1, 2)
        self.kinds = np.asarray(self.kinds, dtype=np.int8).reshape(-1)
        if self.kinds.shape[0] != self.points.shape[0]:
            raise ConfigError(f"Candidates: {self.points.shape[0]} points but {self.kinds.shape[0]} kinds")

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def of_kind(self, kind: int) -> np.ndarray:
        return self.points[self.kinds == kind]


@dataclass(frozen=True)
class Waypoint:
    """The selected waypoint: world (x, y), what it is ("goal", "gap", "edge", "frontier", "memory"), and
    its eq. 2 score (None for the goal)."""

    x: float
    y: float
    kind: str
    score: float | None = None
    terms: dict | None = None

    @property
    def xy(self) -> tuple[float, float]:
        return (self.x, self.y)


@dataclass(frozen=True)
class ValueGrid:
    """Cell values for the information term: ``values[iy, ix]`` (row 0 at the smallest y), ``origin`` the
    outer corner of cell (0, 0), square cells of ``resolution`` metres."""

    values: np.ndarray
    origin: tuple[float, float]
    resolution: float


# ---------------------------------------------------------------------------------------------------------
# eq. 2
# ---------------------------------------------------------------------------------------------------------
def _xy(p) -> tuple[float, float]:
    if isinstance(p, Goal):
        return (float(p.x), float(p.y))
    return (float(p[0]), float(p[1]))


def idle_terms(points, robot_xy, goal_xy, information=None, config: IdleConfig | None = None) -> dict:
    """The three terms of eq. 2 and their weighted sum for POIs ``points`` (K, 2).

    ``information``: I_{i,t} per POI (K,) (None: 0 for all, i.e. an information term of e^0 = 1).
    Returns {"distance", "goal", "information", "score"} arrays of shape (K,); the terms are unweighted,
    "score" is ``w_d·distance + w_g·goal + w_I·information`` (lower is better)."""
    c = config or IdleConfig()
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    rx, ry = _xy(robot_xy)
    gx, gy = _xy(goal_xy)
    d_robot = np.hypot(pts[:, 0] - rx, pts[:, 1] - ry)
    d_goal = np.hypot(pts[:, 0] - gx, pts[:, 1] - gy)
    span = c.l2 - c.l1
    u2 = (d_robot / span) ** 2
    U2 = (c.l2 / span) ** 2
    with np.errstate(over="ignore", invalid="ignore"):
        if c.distance_form == "difference":
            if U2 <= 700.0:
                arg = np.exp(u2) - math.exp(U2)
            else:  # e^{U²} overflows: only the sign of the difference is left, and tanh saturates
                arg = np.sign(u2 - U2) * 1e300
        else:  # ratio, computed as one exponent so it cannot overflow into inf / inf
            arg = np.exp(np.minimum(u2 - U2, 700.0))
        dist_term = np.tanh(arg) * c.l2
    if information is None:
        info = np.zeros(pts.shape[0])
    else:
        info = np.asarray(information, dtype=np.float64).reshape(-1)
        if info.shape[0] != pts.shape[0]:
            raise ConfigError(f"idle_terms: {pts.shape[0]} points but {info.shape[0]} information values")
    info_term = np.minimum(np.exp(np.minimum(info, 700.0)), c.info_cap)
    score = c.distance_weight * dist_term + c.goal_weight * d_goal + c.info_weight * info_term
    return {"distance": dist_term, "goal": d_goal, "information": info_term, "score": score}


def idle_score(points, robot_xy, goal_xy, information=None, config: IdleConfig | None = None) -> np.ndarray:
    """h(c_i) of eq. 2 for each POI (K,); see :func:`idle_terms`."""
    return idle_terms(points, robot_xy, goal_xy, information, config)["score"]


# ---------------------------------------------------------------------------------------------------------
# the map behind the information term
# ---------------------------------------------------------------------------------------------------------
def costmap_value_grid(costmap, config: IdleConfig | None = None) -> ValueGrid:
    """Cell values of a costmap: 255 (no information) -> unknown, 254 (lethal) -> obstacle, else free."""
    c = config or IdleConfig()
    cost = np.asarray(costmap.cost)
    vals = np.full(cost.shape, c.value_free, dtype=np.float64)
    vals[cost == 255] = c.value_unknown
    vals[cost == 254] = c.value_obstacle
    return ValueGrid(vals, (float(costmap.origin[0]), float(costmap.origin[1])), float(costmap.resolution))


def _scan_arrays(scan) -> tuple[np.ndarray, np.ndarray, float, float]:
    r = np.asarray(scan.ranges, dtype=np.float64).reshape(-1)
    a = np.asarray(scan.angles, dtype=np.float64).reshape(-1)
    if r.shape != a.shape:
        raise ConfigError(f"scan has {r.shape[0]} ranges but {a.shape[0]} angles")
    lo = float(getattr(scan, "range_min", 0.0) or 0.0)
    hi = getattr(scan, "range_max", math.inf)
    hi = math.inf if hi is None else float(hi)
    return r, a, lo, hi


def _classify(r: np.ndarray, a: np.ndarray, lo: float, hi: float) -> tuple[np.ndarray, np.ndarray]:
    """(valid, no_return) masks: a valid return in [lo, hi); a beam that saw nothing (+inf or >= hi)."""
    finite_a = np.isfinite(a)
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(r) & (r >= lo) & (r < hi) & finite_a
        no_return = ((r == np.inf) | (np.isfinite(r) & (r >= hi))) & finite_a
    return valid, no_return


def _sensor_pose(pose, mount) -> tuple[float, float, float]:
    x, y, th = (float(v) for v in pose[:3])
    mx, my, myaw = (float(v) for v in mount[:3])
    c, s = math.cos(th), math.sin(th)
    return (x + c * mx - s * my, y + s * mx + c * my, th + myaw)


def _beam_points(r: np.ndarray, a: np.ndarray, sensor: tuple[float, float, float]) -> np.ndarray:
    sx, sy, sth = sensor
    return np.column_stack([sx + r * np.cos(a + sth), sy + r * np.sin(a + sth)])


def scan_value_grid(scan, pose, config: IdleConfig | None = None, mount=(0.0, 0.0, 0.0)) -> ValueGrid:
    """A local grid ray-cast from ``scan`` taken at robot ``pose`` (sensor at ``mount`` on the base): cells
    along each beam up to its return (or ``range_max`` for a non-return) free, return cells obstacles, the
    rest unknown. It spans the scan's reach (``range_max``, or the farthest return when that is infinite)."""
    c = config or IdleConfig()
    r, a, lo, hi = _scan_arrays(scan)
    valid, no_ret = _classify(r, a, lo, hi)
    reach_max = hi if math.isfinite(hi) else (float(r[valid].max()) if valid.any() else 0.0)
    res = c.scan_grid_resolution
    sensor = _sensor_pose(pose, mount)
    half = reach_max + res
    n = max(1, int(math.ceil(2.0 * half / res)))
    origin = (sensor[0] - 0.5 * n * res, sensor[1] - 0.5 * n * res)
    vals = np.full((n, n), c.value_unknown, dtype=np.float64)
    reach = np.where(valid, r, np.where(no_ret, reach_max, 0.0))
    use = valid | no_ret
    if use.any() and reach_max > 0:
        steps = np.arange(0.0, reach_max, 0.5 * res)
        rr, aa = reach[use], a[use] + sensor[2]
        s = np.minimum(steps[None, :], rr[:, None])  # (B, S): samples along each beam, clamped to its end
        keep = steps[None, :] < rr[:, None]
        px = (sensor[0] + s * np.cos(aa)[:, None])[keep]
        py = (sensor[1] + s * np.sin(aa)[:, None])[keep]
        ix = np.floor((px - origin[0]) / res).astype(np.int64)
        iy = np.floor((py - origin[1]) / res).astype(np.int64)
        ok = (ix >= 0) & (iy >= 0) & (ix < n) & (iy < n)
        vals[iy[ok], ix[ok]] = c.value_free
    if valid.any():
        hit = _beam_points(r[valid], a[valid], sensor)
        ix = np.floor((hit[:, 0] - origin[0]) / res).astype(np.int64)
        iy = np.floor((hit[:, 1] - origin[1]) / res).astype(np.int64)
        ok = (ix >= 0) & (iy >= 0) & (ix < n) & (iy < n)
        vals[iy[ok], ix[ok]] = c.value_obstacle
    return ValueGrid(vals, origin, res)


def information_score(points, grid: ValueGrid | None, config: IdleConfig | None = None) -> np.ndarray:
    """I_{i,t} per POI (K,): the mean cell value of ``grid`` over the square kernel (side ``kernel_size``)
    centred on each POI's cell; cells outside the grid are left out, a kernel wholly outside gives the
    unknown value. ``grid`` None gives 0 for every POI."""
    c = config or IdleConfig()
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if grid is None or pts.shape[0] == 0:
        return np.zeros(pts.shape[0])
    V = np.asarray(grid.values, dtype=np.float64)
    H, W = V.shape
    res = grid.resolution
    k = max(0, int(round(0.5 * c.kernel_size / res)))  # half-width in cells: a (2k+1)² kernel
    S = np.zeros((H + 1, W + 1))
    S[1:, 1:] = V.cumsum(0).cumsum(1)  # integral image
    ix = np.floor((pts[:, 0] - grid.origin[0]) / res).astype(np.int64)
    iy = np.floor((pts[:, 1] - grid.origin[1]) / res).astype(np.int64)
    x0, x1 = np.clip(ix - k, 0, W), np.clip(ix + k + 1, 0, W)
    y0, y1 = np.clip(iy - k, 0, H), np.clip(iy + k + 1, 0, H)
    total = S[y1, x1] - S[y0, x1] - S[y1, x0] + S[y0, x0]
    count = np.maximum(x1 - x0, 0) * np.maximum(y1 - y0, 0)
    return np.where(count > 0, total / np.maximum(count, 1), c.value_unknown)


# ---------------------------------------------------------------------------------------------------------
# POIs
# ---------------------------------------------------------------------------------------------------------
def unknown_rim(free: np.ndarray, unknown: np.ndarray) -> np.ndarray:
    """(H, W) bool: cells of ``free`` with a cell of ``unknown`` among their 4 neighbours (the frontier)."""
    unknown = np.asarray(unknown, dtype=bool)
    near = np.zeros_like(unknown)
    near[1:, :] |= unknown[:-1, :]
    near[:-1, :] |= unknown[1:, :]
    near[:, 1:] |= unknown[:, :-1]
    near[:, :-1] |= unknown[:, 1:]
    return np.asarray(free, dtype=bool) & near


def keep_segments(mask: np.ndarray, min_cells: int) -> np.ndarray:
    """``mask`` with its 8-connected segments of fewer than ``min_cells`` cells removed."""
    mask = np.asarray(mask, dtype=bool)
    if min_cells <= 1 or not mask.any():
        return mask
    labels, n = ndimage.label(mask, structure=np.ones((3, 3), dtype=bool))
    ok = np.bincount(labels.ravel(), minlength=n + 1) >= min_cells
    ok[0] = False
    return ok[labels]


def frontier_cells(costmap) -> np.ndarray:
    """(H, W) bool: known cells a robot may occupy (cost < 253) with an unknown (255) 4-neighbour."""
    cost = np.asarray(costmap.cost)
    unknown = cost == 255
    if not unknown.any():
        return np.zeros(cost.shape, dtype=bool)
    return unknown_rim(cost < 253, unknown)


def _frontier_points(costmap, c: IdleConfig) -> np.ndarray:
    fr = frontier_cells(costmap)
    if not fr.any():
        return np.zeros((0, 2))
    labels, _ = ndimage.label(fr, structure=np.ones((3, 3), dtype=bool))
    res = float(costmap.resolution)
    iy_all, ix_all = np.nonzero(labels)
    lab_all = labels[iy_all, ix_all]
    order_all = np.argsort(lab_all, kind="stable")
    bounds = np.flatnonzero(np.diff(lab_all[order_all])) + 1
    out: list[np.ndarray] = []
    for idx in np.split(order_all, bounds):
        if idx.size < c.frontier_min_cells:
            continue
        wx, wy = costmap.cell_to_world(ix_all[idx], iy_all[idx])
        seg = np.column_stack([wx, wy]).astype(np.float64)
        # start from the cell nearest the segment's centroid, then greedily add cells >= spacing from all kept
        order = np.argsort(np.hypot(seg[:, 0] - seg[:, 0].mean(), seg[:, 1] - seg[:, 1].mean()), kind="stable")
        kept = [seg[order[0]]]
        spacing = max(c.frontier_spacing, res)
        d_min = np.hypot(seg[:, 0] - kept[0][0], seg[:, 1] - kept[0][1])
        while True:
            j = int(np.argmax(d_min))
            if d_min[j] < spacing:
                break
            kept.append(seg[j])
            d_min = np.minimum(d_min, np.hypot(seg[:, 0] - seg[j, 0], seg[:, 1] - seg[j, 1]))
        out.append(np.array(kept))
    return np.concatenate(out) if out else np.zeros((0, 2))


def _runs(mask: np.ndarray, circular: bool) -> list[tuple[int, int]]:
    """(start, length) of the maximal True runs of ``mask``; with ``circular`` a run may wrap around."""
    n = mask.shape[0]
    if not mask.any():
        return []
    if mask.all():
        return [(0, n)]
    shift = int(np.argmin(mask)) if circular else 0  # start the search on a False entry
    m = np.roll(mask, -shift).astype(np.int8)
    d = np.diff(np.concatenate([[0], m, [0]]))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    return [(int((s0 + shift) % n), int(e0 - s0)) for s0, e0 in zip(starts, ends, strict=True)]


def _scan_pois(scan, pose, c: IdleConfig, mount) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(POIs (K, 2), kinds (K,), valid return points (M, 2)) of one scan, in the world frame."""
    r, a, lo, hi = _scan_arrays(scan)
    valid, no_ret = _classify(r, a, lo, hi)
    sensor = _sensor_pose(pose, mount)
    returns = _beam_points(r[valid], a[valid], sensor)
    B = r.shape[0]
    if B < 2:
        return np.zeros((0, 2)), np.zeros(0, np.int8), returns
    order = np.argsort(np.where(np.isfinite(a), a, np.inf), kind="stable")
    r, a, valid, no_ret = r[order], a[order], valid[order], no_ret[order]
    fa = a[np.isfinite(a)]
    step = float(np.median(np.diff(fa))) if fa.shape[0] > 1 else 0.0
    # a scan covering the full circle wraps: its last beam neighbours its first
    full = bool(np.isfinite(a).all()) and step > 0 and (a[-1] - a[0] + step) >= 2 * math.pi - 0.5 * step
    far = hi if math.isfinite(hi) else math.nan  # a non-return reads range_max
    eff = np.where(valid, r, np.where(no_ret, far, np.nan))
    P = _beam_points(np.nan_to_num(eff), a, sensor)  # (B, 2) end points (range_max for non-returns)
    out_pts: list[np.ndarray] = []
    out_kinds: list[np.ndarray] = []

    # gaps: a range jump between two valid returns that is not one surface seen at a grazing angle
    i = np.arange(B - 1)
    if full:
        i = np.append(i, B - 1)
    j = (i + 1) % B
    with np.errstate(invalid="ignore"):
        gap = valid[i] & valid[j] & (np.abs(r[i] - r[j]) > c.gap_threshold)
    if gap.any():
        gi, gj = i[gap], j[gap]
        surface = np.zeros(gi.shape[0], dtype=bool)
        # one grazing surface, sampled sparsely: the end point of one side lies on the line of the surface
        # seen on the other side (through that side's end point and its outer neighbour)
        for end, other, outer in ((gi, gj, gi - 1), (gj, gi, gj + 1)):
            ok = np.ones(outer.shape[0], dtype=bool) if full else (outer >= 0) & (outer < B)
            outer = outer % B
            ok &= valid[outer]
            u = P[end] - P[outer]
            L = np.hypot(u[:, 0], u[:, 1])
            ok &= L > 1e-9
            q = P[other] - P[end]
            off = np.abs(u[:, 0] * q[:, 1] - u[:, 1] * q[:, 0]) / np.maximum(L, 1e-9)
            surface |= ok & (off <= c.surface_tolerance)
        real = ~surface
        out_pts.append(0.5 * (P[gi[real]] + P[gj[real]]))
        out_kinds.append(np.full(int(real.sum()), GAP, np.int8))

    # edges and free space: runs of beams that returned nothing (only with a finite range_max)
    if math.isfinite(hi):
        for s0, n in _runs(no_ret, full):
            if n < c.min_free_beams:
                continue
            e0 = s0 + n - 1
            for inner, outer in ((s0, s0 - 1), (e0 % B, e0 + 1)):
                if not full and not 0 <= outer < B:
                    continue
                outer %= B
                if valid[outer]:
                    out_pts.append(0.5 * (P[inner] + P[outer])[None])
                    out_kinds.append(np.array([EDGE], np.int8))
            # free-space POIs along the run, ``free_spacing`` rad apart and centred on it
            span = n * step if step > 0 else 0.0
            m = max(1, int(span // c.free_spacing)) if n < B else max(1, int(round(2 * math.pi / c.free_spacing)))
            idx = (s0 + ((np.arange(m) + 0.5) * n / m).astype(np.int64)) % B
            rr = np.full(m, c.free_depth * hi)
            out_pts.append(_beam_points(rr, a[idx], sensor))
            out_kinds.append(np.full(m, EDGE, np.int8))
    if not out_pts:
        return np.zeros((0, 2)), np.zeros(0, np.int8), returns
    return np.concatenate(out_pts), np.concatenate(out_kinds), returns


def _filter(points, kinds, robot_xy, returns, costmap, c: IdleConfig) -> tuple[np.ndarray, np.ndarray]:
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    kinds = np.asarray(kinds, dtype=np.int8)
    if pts.shape[0] == 0:
        return pts, kinds
    keep = np.isfinite(pts).all(axis=1)
    keep &= np.hypot(pts[:, 0] - robot_xy[0], pts[:, 1] - robot_xy[1]) >= c.min_distance
    if returns is not None and len(returns) and c.min_clearance > 0:
        ret = np.asarray(returns, dtype=np.float64).reshape(-1, 2)
        for s in range(0, pts.shape[0], 256):  # (chunk, M) distances
            blk = pts[s : s + 256]
            d2 = ((blk[:, None, :] - ret[None, :, :]) ** 2).sum(-1).min(axis=1)
            keep[s : s + 256] &= d2 >= c.min_clearance**2
    if costmap is not None:
        ix, iy = costmap.world_to_cell(pts[:, 0], pts[:, 1])
        keep &= np.asarray(costmap.is_free((ix, iy)), dtype=bool)
    pts, kinds = pts[keep], kinds[keep]
    if c.merge_distance > 0 and pts.shape[0] > 1:
        taken = np.ones(pts.shape[0], dtype=bool)
        for k in range(1, pts.shape[0]):
            prev = pts[:k][taken[:k]]
            if prev.shape[0] and np.hypot(prev[:, 0] - pts[k, 0], prev[:, 1] - pts[k, 1]).min() < c.merge_distance:
                taken[k] = False
        pts, kinds = pts[taken], kinds[taken]
    return pts, kinds


def idle_candidates(scan, pose, costmap=None, config: IdleConfig | None = None, mount=(0.0, 0.0, 0.0)) -> Candidates:
    """POIs from ``scan`` (a LaserScan in the sensor frame, sensor at ``mount`` = (x, y, yaw) on the base)
    taken at robot ``pose`` = (x, y, θ), plus the frontiers of ``costmap`` when it holds unknown space.
    ``scan`` may be None (frontiers only). See the module docstring for the rules."""
    c = config or IdleConfig()
    pose = tuple(float(v) for v in pose[:3])
    if not all(math.isfinite(v) for v in pose):
        raise ConfigError(f"idle_candidates needs a finite pose, got {pose!r}")
    parts, kinds = [], []
    returns = np.zeros((0, 2))
    if scan is not None:
        p, k, returns = _scan_pois(scan, pose, c, mount)
        parts.append(p)
        kinds.append(k)
    if costmap is not None:
        f = _frontier_points(costmap, c)
        parts.append(f)
        kinds.append(np.full(f.shape[0], FRONTIER, np.int8))
    if not parts:
        return Candidates()
    pts, kd = _filter(np.concatenate(parts), np.concatenate(kinds), pose[:2], returns, costmap, c)
    return Candidates(pts, kd)


# ---------------------------------------------------------------------------------------------------------
# the goal and the selection
# ---------------------------------------------------------------------------------------------------------
def _segment_distance(pts: np.ndarray, a: tuple[float, float], b: tuple[float, float]) -> np.ndarray:
    ax, ay = a
    dx, dy = b[0] - ax, b[1] - ay
    L2 = dx * dx + dy * dy
    if L2 <= 0:
        return np.hypot(pts[:, 0] - ax, pts[:, 1] - ay)
    t = np.clip(((pts[:, 0] - ax) * dx + (pts[:, 1] - ay) * dy) / L2, 0.0, 1.0)
    return np.hypot(pts[:, 0] - (ax + t * dx), pts[:, 1] - (ay + t * dy))


def goal_visible(scan, pose, goal, costmap=None, config: IdleConfig | None = None, mount=(0.0, 0.0, 0.0)) -> bool:
    """True when the straight way from the robot to ``goal`` is seen to be free (module docstring)."""
    c = config or IdleConfig()
    gx, gy = _xy(goal)
    x, y = float(pose[0]), float(pose[1])
    d = math.hypot(gx - x, gy - y)
    if costmap is not None:
        n = max(2, int(math.ceil(d / (0.5 * costmap.resolution))) + 1)
        lx, ly = np.linspace(x, gx, n), np.linspace(y, gy, n)
        if not bool(np.all(costmap.is_free(costmap.world_to_cell(lx, ly)))):
            return False
    if scan is None:
        return costmap is not None
    r, a, lo, hi = _scan_arrays(scan)
    valid, no_ret = _classify(r, a, lo, hi)
    sensor = _sensor_pose(pose, mount)
    ds = math.hypot(gx - sensor[0], gy - sensor[1])
    if not ds < hi:  # beyond what the scanner can vouch for
        return False
    pts = _beam_points(r[valid], a[valid], sensor)
    if pts.shape[0] and _segment_distance(pts, (x, y), (gx, gy)).min() < c.visibility_clearance:
        return False
    # the beam pointing at the goal must reach it (an invalid beam there is no evidence of free space)
    use = valid | no_ret
    if not use.any():
        return False
    bearing = math.atan2(gy - sensor[1], gx - sensor[0]) - sensor[2]
    da = np.abs((a[use] - bearing + math.pi) % (2 * math.pi) - math.pi)
    k = int(np.argmin(da))
    fa = np.sort(a[np.isfinite(a)])
    step = float(np.median(np.diff(fa))) if fa.shape[0] > 1 else math.pi
    if da[k] > 1.5 * step + 1e-9:
        return False  # the goal lies outside the field of view or behind a run of invalid beams
    reach = np.where(valid, r, np.inf)[use][k]
    return bool(reach >= ds)


def select_waypoint(
    candidates,
    pose,
    goal,
    scan=None,
    costmap=None,
    config: IdleConfig | None = None,
    mount=(0.0, 0.0, 0.0),
    grid: ValueGrid | None = None,
) -> Waypoint:
    """The next waypoint: the goal when it is within ``goal_reach_distance`` or visible (needs ``scan`` or
    ``costmap``), else the POI of ``candidates`` (a :class:`Candidates` or a (K, 2) array) with the lowest
    eq. 2 score; the goal again when there is no POI. The information term reads ``grid`` when given, else
    the costmap, else a grid ray-cast from ``scan``, else is e^0 for every POI."""
    c = config or IdleConfig()
    gx, gy = _xy(goal)
    x, y = float(pose[0]), float(pose[1])
    if math.hypot(gx - x, gy - y) <= c.goal_reach_distance:
        return Waypoint(gx, gy, "goal")
    if (scan is not None or costmap is not None) and goal_visible(scan, pose, (gx, gy), costmap, c, mount):
        return Waypoint(gx, gy, "goal")
    if not isinstance(candidates, Candidates):
        pts = np.asarray(candidates, dtype=np.float64).reshape(-1, 2)
        candidates = Candidates(pts, np.full(pts.shape[0], GAP, np.int8))
    if len(candidates) == 0:
        return Waypoint(gx, gy, "goal")
    if grid is None:
        if costmap is not None:
            grid = costmap_value_grid(costmap, c)
        elif scan is not None:
            grid = scan_value_grid(scan, pose, c, mount)
    info = information_score(candidates.points, grid, c) if grid is not None else None
    terms = idle_terms(candidates.points, (x, y), (gx, gy), info, c)
    k = int(np.argmin(terms["score"]))
    px, py = candidates.points[k]
    return Waypoint(
        float(px),
        float(py),
        KIND_NAMES.get(int(candidates.kinds[k]), "poi"),
        float(terms["score"][k]),
        {name: float(v[k]) for name, v in terms.items()},
    )


class IdleWaypointSelector:
    """IDLE as a stateful global navigation layer: call :meth:`next_waypoint` every planning step.

    POIs of every scan are remembered (up to ``max_memory``, the oldest forgotten first); a waypoint the
    robot came within ``reached_distance`` of is closed, and remembered POIs within ``reached_distance``
    of a closed waypoint are dropped and not extracted again. The current waypoint is kept until reached
    unless another POI scores ``switch_margin`` lower (or the goal becomes visible)."""

    def __init__(self, config: IdleConfig | None = None, mount=(0.0, 0.0, 0.0)) -> None:
        self.config = config or IdleConfig()
        self.mount = tuple(float(v) for v in mount[:3])
        self.reset()

    def reset(self) -> None:
        self.memory = np.zeros((0, 2))
        self.closed = np.zeros((0, 2))
        self.current: Waypoint | None = None
        self.last_candidates = Candidates()

    def _near_closed(self, pts: np.ndarray) -> np.ndarray:
        if self.closed.shape[0] == 0 or pts.shape[0] == 0:
            return np.zeros(pts.shape[0], dtype=bool)
        d2 = ((pts[:, None, :] - self.closed[None, :, :]) ** 2).sum(-1).min(axis=1)
        return d2 < self.config.reached_distance**2

    def next_waypoint(self, scan, pose, goal, costmap=None) -> Waypoint:
        c = self.config
        x, y = float(pose[0]), float(pose[1])
        if self.current is not None and self.current.kind != "goal":
            if math.hypot(self.current.x - x, self.current.y - y) <= c.reached_distance:
                self.closed = np.vstack([self.closed, [[self.current.x, self.current.y]]])
                self.current = None
        fresh = idle_candidates(scan, pose, costmap, c, self.mount)
        open_ = ~self._near_closed(fresh.points)
        fresh_pts, fresh_kinds = fresh.points[open_], fresh.kinds[open_]
        # the remembered POIs not re-found now, then the new ones (merged by distance)
        mem = self.memory[~self._near_closed(self.memory)]
        if mem.shape[0] and fresh_pts.shape[0]:
            d2 = ((mem[:, None, :] - fresh_pts[None, :, :]) ** 2).sum(-1).min(axis=1)
            mem = mem[d2 >= c.merge_distance**2]
        if mem.shape[0]:
            ok = np.hypot(mem[:, 0] - x, mem[:, 1] - y) >= c.min_distance
            if costmap is not None:
                ok &= np.asarray(costmap.is_free(costmap.world_to_cell(mem[:, 0], mem[:, 1])), dtype=bool)
            mem = mem[ok]
        pts = np.vstack([mem, fresh_pts])
        kinds = np.concatenate([np.full(mem.shape[0], MEMORY, np.int8), fresh_kinds])
        self.memory = pts[-c.max_memory :]
        cands = Candidates(pts, kinds)
        self.last_candidates = cands
        best = select_waypoint(cands, pose, goal, scan, costmap, c, self.mount)
        cur = self.current
        if best.kind != "goal" and cur is not None and cur.kind != "goal" and best.score is not None:
            grid = costmap_value_grid(costmap, c) if costmap is not None else None
            if grid is None and scan is not None:
                grid = scan_value_grid(scan, pose, c, self.mount)
            cur_pt = np.array([[cur.x, cur.y]])
            info = information_score(cur_pt, grid, c) if grid is not None else None
            cur_score = float(idle_score(cur_pt, (x, y), _xy(goal), info, c)[0])
            if best.score > cur_score - c.switch_margin:
                best = Waypoint(cur.x, cur.y, cur.kind, cur_score)
        self.current = best
        return best
