"""A collision monitor between any controller and the motors (Nav2's collision_monitor, issue 23).

It sees only raw sensor data — the 2D scan and the 3D sweep's points above the floor (a height pass-through:
``min_height`` .. ``max_height`` above the ground, in the base frame) — never the map, the plan or the pose
estimate, and it is the last thing each command passes on its way to the motors: the classic navigator
(``NavigatorConfig.safety``, recoveries included) and the learned controllers' episodes (``ILEvalConfig.safety``)
call :meth:`CollisionMonitor.filter` right before the simulator step.

Parameter names follow Nav2's collision monitor. Each :class:`PolygonConfig` has an ``action_type``:

- ``stop``: ``min_points`` or more points inside the polygon → zero velocity;
- ``slowdown``: → the command scaled by ``slowdown_ratio``;
- ``limit``: → |v| <= ``linear_limit``, |ω| <= ``angular_limit``;
- ``approach``: the footprint (padded by ``footprint_padding``) is moved along the commanded arc for
  ``time_before_collision`` seconds in steps of ``simulation_time_step``; when it would hold ``min_points``
  points after T seconds, the command is scaled by T / ``time_before_collision`` (Nav2's approach rule), so the
  robot slows as the contact nears and stops short of it.

Polygons are in the base frame (``points``) or the footprint padded by ``footprint_padding``; ``direction``
(``forward`` / ``backward`` / ``any``) makes one active only while the command moves that way (what Nav2's
VelocityPolygon does by velocity ranges), so a stop zone ahead does not hold a robot that backs away.

Fail-safe: a source whose newest reading is older than ``source_timeout`` (a frozen or dead driver), missing,
or with fewer than ``min_valid_returns`` finite returns (a black-out) stops the robot until fresh data comes.
``base_shift_correction`` moves each source's points from its stamp to now with the measured twist — each 3D
point from its own capture time (a VLP-16 sweep takes ``sweep_period``; the sweep's ``t`` field): a robot turning
at 2.5 rad/s sees a wall 1.5 m away 0.37 m off over one uncorrected sweep, and the point memory kept such ghosts
for up to ``blind_memory`` (seed 806's hall episode 50 was held 7 s by one with nothing within 0.3 m of it).
``point_memory`` (s): points seen in the last seconds are kept in the odometry frame (5 cm cells, within
``memory_range`` of the robot) and checked with the fresh ones — a VLP-16 on a 0.6 m mast stops seeing a
0.2 m box 1.5 m ahead (below its lowest ring), so without memory it would drive into what it saw a moment
before. A remembered point the 3D LiDAR cannot see from where the robot is now (below its lowest ring at that
distance: each point keeps its cell's tallest sighting) is not forgotten by time while it stays out of sight
(``blind_memory`` caps it): a robot held beside a low box for longer than ``point_memory`` must not forget it.
Points inside the footprint cannot be obstacles (the robot would be touching them) and are dropped.
The approach check moves the footprint along the commanded arc and along the measured one (the twist the
wheels report), taking the earlier contact: a command that is delayed, saturated or under-delivered by a weak
wheel does not move the robot the way it says.
``allow_rotation``: when the command is stopped, the robot is at rest (measured |v| < 0.02 m/s: a rotation
command while it still rolls lets latency and motor lag carry it on) and turning in place is free over the whole
horizon, the rotation passes (a robot held at a wall can still turn away; Nav2 has no such rule). NaN readings
are no returns.

Near field: a VLP-16 on a 0.6 m mast sees nothing lower than ~0.3 m within ~1.1 m of itself, and a robot that
starts there (nothing remembered yet) drives into a low ottoman it never saw — three of seed 808's first 96
il-cnn-compact episodes did. :func:`depth_source` turns a depth camera's frame (a bumper camera looking down at the
floor ahead) into one more source; the learned robots' episodes carry one (``ILEvalConfig.safety_depth``).

Back-up recovery (Nav2's BackUp behaviour, which in Nav2 lives in the behaviour tree, not in the monitor): a
learned controller has no recovery of its own, and one held by a stop zone keeps pushing the same way until its
episode ends at rest. After its linear motion has been held ``recovery_after`` s (stopped or scaled below 0.02 m/s)
with the robot at rest, the monitor backs up ``backup_dist`` (the measured speed integrated) at ``backup_speed``,
turning its nose away from the nearest point it was held by at ``backup_turn`` (straight if that turn is held),
for at most ``time_allowance``; the back-up is judged by the polygons like any command (a rear stop box ends it),
then the controller drives again. On seed 806's 100 paired il-cnn-scan episodes without faults five ended held at
rest in offices; with the back-up 4 of those 5 (replayed) reached their goal. The classic navigator has its own
recoveries (rotate, back up, clear, re-plan) and runs its monitor with ``recovery_after = 0``.

Range errors: a LiDAR that reads long (a calibration bias, a scale error, a dirty window) puts every obstacle
farther than it is, and remembered points seen from far away carry the most of it; the stop boxes and the
approach padding would be used up by the error. ``sensor_margin`` (m) is added to both (the datasheet accuracy
of the ranges); while nothing measures the error (a robot with only a planar scanner cannot see its floor) the
margin is ``unchecked_margin`` (default 0: 0.12 m covers the fault matrix's 10 cm ``lidar_bias`` but cost the
classic navigator 15 points of success without faults, 0.84 against 0.99, in 100 paired episodes). With
``wall_check`` a planar scan measures its own bias on straight walls (:func:`wall_range_bias`: a bias bends
them), and with ``floor_check`` the 3D LiDAR's own floor returns measure the error online
(:func:`floor_range_error`: a flat floor at the mount's height below reads ``h / sin(-elevation)`` in each
downward ring), and the margin grows by what they show reads long (median over ``floor_check_sweeps`` sweeps, up
to ``max_margin``). Reading short is safe and is not corrected; a robot on a slope may read its floor "long"
and drive more carefully for it.

Degraded mode: when a source returns fewer than ``degraded_fraction`` of its rays (heavy dropout, a LiDAR behind
dirt or glass, but not a black-out, which stops), obstacles are sparse: |v| is limited to
``degraded_linear_limit`` and the approach counts ``degraded_min_points`` points as a contact. A 2D scanner in a
hall wider than its range can read this sparse too (0.53 of 360 beams in our widest halls at 10 m): set
``degraded_fraction`` lower (0 = off) for open spaces.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.robot import Command, RobotConfig, integrate_arc

ACTIONS = ("stop", "slowdown", "limit", "approach")
DIRECTIONS = ("forward", "backward", "any")


@dataclass(frozen=True)
class PolygonConfig:
    name: str
    action_type: str
    points: tuple[tuple[float, float], ...] | None = None  # base-frame polygon (convex); None: padded footprint
    footprint_padding: float = 0.0
    min_points: int = 3
    slowdown_ratio: float = 0.5
    linear_limit: float = 0.5
    angular_limit: float = 1.0
    time_before_collision: float = 1.2
    simulation_time_step: float = 0.05
    direction: str = "any"

    def __post_init__(self) -> None:
        if self.action_type not in ACTIONS:
            raise ConfigError(f"polygon {self.name!r}: action_type must be one of {ACTIONS}, got {self.action_type!r}")
        if self.direction not in DIRECTIONS:
            raise ConfigError(f"polygon {self.name!r}: direction must be one of {DIRECTIONS}, got {self.direction!r}")
        if self.points is not None and len(self.points) < 3:
            raise ConfigError(f"polygon {self.name!r}: points needs at least 3 vertices")
        if not (self.min_points >= 1 and 0 <= self.slowdown_ratio <= 1 and self.footprint_padding >= 0):
            raise ConfigError(f"polygon {self.name!r}: need min_points >= 1, slowdown_ratio in [0, 1], padding >= 0")
        if self.action_type == "approach" and not (
            self.time_before_collision > 0 and 0 < self.simulation_time_step <= self.time_before_collision
        ):
            raise ConfigError(f"polygon {self.name!r}: need 0 < simulation_time_step <= time_before_collision")


def default_polygons(robot: RobotConfig, sensor_margin: float = 0.0) -> tuple[PolygonConfig, ...]:
    """A stop box just ahead of (and behind) the footprint, a slow-down box ahead, and the approach footprint.
    Sized for <= 0.5 m/s with up to 0.3 s of command latency: 0.5 m/s x 0.3 s + braking at max_acc.
    ``sensor_margin`` (m) lengthens the stop boxes and pads the approach footprint by the range error the
    points may carry (see :class:`CollisionMonitorConfig`)."""
    if robot.footprint == "circle":
        front, rear, hw = robot.radius, -robot.radius, robot.radius
    else:
        front, rear, hw = 0.5 * robot.length, -0.5 * robot.length, 0.5 * robot.width
    m = float(sensor_margin)
    stop = 0.10 + m
    return (
        PolygonConfig("PolygonStop", "stop", ((0.0, -hw), (front + stop, -hw), (front + stop, hw), (0.0, hw)),
                      direction="forward"),
        PolygonConfig("PolygonStopRear", "stop", ((rear - stop, -hw), (0.0, -hw), (0.0, hw), (rear - stop, hw)),
                      direction="backward"),
        PolygonConfig("PolygonSlow", "slowdown", ((0.0, -hw), (front + 0.40, -hw), (front + 0.40, hw), (0.0, hw)),
                      slowdown_ratio=0.6, direction="forward"),
        PolygonConfig("FootprintApproach", "approach", None, footprint_padding=0.06 + m, time_before_collision=1.2),
    )


@dataclass
class CollisionMonitorConfig:
    polygons: tuple[PolygonConfig, ...] | None = None  # None: default_polygons(robot)
    source_timeout: float = 0.3  # s
    base_shift_correction: bool = True
    min_height: float = 0.05  # m above the floor: 3D points below are ground
    max_height: float | None = None  # m above the floor; None: the robot's height
    max_range: float = 4.0  # m: farther points cannot matter within the horizon
    min_valid_returns: int = 10
    sweep_period: float = 0.1  # s: the 3D LiDAR's sweep time (its points' capture times; 0 = one instant)
    allow_rotation: bool = True
    # m: a point already within the approach padding stops the robot when the motion brings it closer within this
    # much travel (footprint corners included): the first 0.05 s step at 0.3 m/s; a slower robot looks further ahead
    approach_check_travel: float = 0.015
    # m: a point within this of the footprint that the motion brings closer stops the robot alone (min_points
    # does not apply: a corner is one return); 0 = off
    approach_touch_gap: float = 0.03
    degraded_fraction: float = 0.3
    degraded_linear_limit: float = 0.15  # m/s
    degraded_min_points: int = 1
    point_memory: float = 10.0  # s (0 = off): a point the LiDAR could see but did not, kept this long
    blind_memory: float = 60.0  # s: a point out of the 3D LiDAR's sight (below its lowest ring), kept this long
    memory_range: float = 3.0  # m
    memory_cell: float = 0.05  # m
    # "one": remembered points live in the frame filter() is given (the estimate); "both": a second memory in a
    # second frame (filter's odom_pose2, the wheel odometry) and a point counts where either puts it — a frame that
    # drifts (scan matching on a few returns; wheels that slip) cannot move a remembered obstacle away alone;
    # "degraded": both kept, the second counted only while the sources are degraded (few returns: the estimate
    # matches on little and drifts; with many returns it is the better frame, and the wheels' slips only on floors)
    # (default "degraded" since session 23: on dev seed 800 it drives every fault-free episode as "one" does, where
    # "both" cost 1.7 points; the seed-810 collision it removes: docs/BENCHMARKS.md, fault matrix)
    memory_frames: str = "degraded"
    sensor_margin: float = 0.0  # m: range error tolerated (default polygons only)
    unchecked_margin: float = 0.0  # m: the margin while no floor fit measures the error (a 2D-only robot)
    floor_check: bool = True  # raise the margin by the long-reading error the 3D LiDAR shows on the floor
    floor_check_sweeps: int = 10  # median over this many sweeps' floor fits
    wall_check: bool = True  # a planar scan's straight walls measure its range bias (wall_range_bias)
    max_margin: float = 0.3  # m: the margin (static + floor check) never exceeds this
    # the back-up recovery (Nav2's BackUp behaviour), for a controller with no recovery of its own: after the
    # monitor has held its motion recovery_after s with the robot at rest, back up backup_dist at backup_speed
    recovery_after: float = 1.0  # s (0 = off; the classic navigator has its own recoveries and turns it off)
    backup_dist: float = 0.25  # m
    backup_speed: float = 0.1  # m/s
    backup_turn: float = 1.0  # rad/s while backing, the nose turning away from the point that held it
    time_allowance: float = 5.0  # s: a back-up that has not covered backup_dist by then ends
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (self.source_timeout > 0 and self.max_range > 0 and self.min_valid_returns >= 0):
            raise ConfigError("CollisionMonitorConfig needs source_timeout > 0, max_range > 0, min_valid_returns >= 0")
        if not (math.isfinite(self.sensor_margin) and 0.0 <= self.sensor_margin <= 0.5):
            raise ConfigError(f"CollisionMonitorConfig.sensor_margin must be in [0, 0.5] m, got {self.sensor_margin!r}")
        if not (math.isfinite(self.unchecked_margin) and 0.0 <= self.unchecked_margin <= 0.5):
            raise ConfigError(
                f"CollisionMonitorConfig.unchecked_margin must be in [0, 0.5] m, got {self.unchecked_margin!r}")
        if not (self.recovery_after >= 0 and self.backup_dist > 0 and self.backup_speed > 0
                and self.time_allowance > 0):
            raise ConfigError("CollisionMonitorConfig needs recovery_after >= 0 and backup_dist, backup_speed, "
                              "time_allowance > 0")
        if not (math.isfinite(self.approach_touch_gap) and 0.0 <= self.approach_touch_gap <= 0.5):
            raise ConfigError("CollisionMonitorConfig.approach_touch_gap must be in [0, 0.5] m, got "
                              f"{self.approach_touch_gap!r}")
        if not (math.isfinite(self.approach_check_travel) and 0.0 <= self.approach_check_travel <= 1.0):
            raise ConfigError("CollisionMonitorConfig.approach_check_travel must be in [0, 1] m, got "
                              f"{self.approach_check_travel!r}")
        if not (math.isfinite(self.sweep_period) and 0.0 <= self.sweep_period <= 1.0):
            raise ConfigError(f"CollisionMonitorConfig.sweep_period must be in [0, 1] s, got {self.sweep_period!r}")
        if self.memory_frames not in ("one", "both", "degraded"):
            raise ConfigError("CollisionMonitorConfig.memory_frames must be one, both or degraded, got "
                              f"{self.memory_frames!r}")
        if not (self.max_margin >= max(self.sensor_margin, self.unchecked_margin) and self.floor_check_sweeps >= 1):
            raise ConfigError("CollisionMonitorConfig needs max_margin >= sensor_margin, unchecked_margin and "
                              "floor_check_sweeps >= 1")

    @classmethod
    def from_dict(cls, d: dict | None) -> CollisionMonitorConfig:
        d = dict(d or {})
        polys = d.pop("polygons", None)
        try:
            cfg = cls(**d)
        except TypeError as e:
            raise ConfigError(f"unknown collision monitor setting in {sorted(d)}: {e}") from None
        if polys is not None:
            cfg.polygons = tuple(p if isinstance(p, PolygonConfig) else PolygonConfig(**p) for p in polys)
        return cfg


@dataclass(frozen=True)
class Source:
    """One sensor's newest reading as base-frame points: ``points`` (N, 2) obstacle points, ``stamp`` (s),
    ``valid_returns`` the reading's finite returns (ground included: they prove the sensor sees)."""

    name: str
    points: np.ndarray
    stamp: float
    valid_returns: int
    rays: int = 0  # rays of the reading (0: unknown); valid_returns / rays below degraded_fraction = degraded
    range_error: tuple[float, float] | None = None  # (k, b) the floor or walls show: measured = (1 + k)·true + b
    heights: np.ndarray | None = None  # (N,) each point's height above the floor (None: a planar scan's points)
    view: tuple[float, float, float, float] | None = None  # the 3D LiDAR's x, y, height, tan(-lowest elevation)
    lead: np.ndarray | None = None  # (N,) s each point was captured before ``stamp`` (None: all at the stamp)


def _cell_keys(xy: np.ndarray, cell: float) -> np.ndarray:
    """One int64 per point (N, 2): the ``cell``-sized square it lies in."""
    c = np.floor(xy / cell).astype(np.int64)
    return (c[:, 0] << 32) ^ (c[:, 1] & 0xFFFFFFFF)


def _same_cell(p: np.ndarray, q: np.ndarray, cell: float) -> np.ndarray:
    """For each point of ``p`` (N, 2), whether a point of ``q`` lies in the same ``cell``-sized square."""
    if not len(p) or not len(q):
        return np.zeros(len(p), dtype=bool)
    return np.isin(_cell_keys(p, cell), _cell_keys(q, cell))


def shift_to_now(p: np.ndarray, age, v: float, w: float) -> np.ndarray:
    """Base-frame points (N, 2) seen ``age`` s ago (scalar or (N,)) in the base frame now, the base having moved
    along the constant twist (v, ω) since (the exact arc, as :func:`lidarnav.robot.integrate_arc`)."""
    a = np.broadcast_to(np.asarray(age, dtype=np.float64), (len(p),))
    dth = w * a
    if abs(w) < 1e-9:
        dx, dy = v * a, np.zeros_like(a)
    else:
        dx, dy = (v / w) * np.sin(dth), (v / w) * (1.0 - np.cos(dth))
    cs, sn = np.cos(dth), np.sin(dth)
    ex, ey = p[:, 0] - dx, p[:, 1] - dy
    return np.column_stack([cs * ex + sn * ey, -sn * ex + cs * ey])


def scan_source(scan, mount, name: str = "scan", wall_check: bool = False) -> Source | None:
    """A Source from a LaserScan and the LiDAR's (x, y, yaw) on the base; None when there is no scan. With
    ``wall_check`` the bias its straight walls show (:func:`wall_range_bias`) rides along as ``range_error``."""
    if scan is None:
        return None
    from lidarnav.planning.dwa import scan_points_base

    r = np.asarray(scan.ranges)
    valid = int(np.count_nonzero(np.isfinite(r)))
    err = None
    if wall_check:
        b = wall_range_bias(scan.ranges, scan.angles)
        err = (0.0, b) if b is not None else None
    return Source(name, scan_points_base(scan, mount), float(scan.t), valid, int(r.size), range_error=err)


def _split_straight(x: np.ndarray, y: np.ndarray, lo: int, hi: int, tol: float, out: list) -> None:
    """Split points lo..hi-1 (in beam order) at the farthest from their chord until each piece is within tol."""
    if hi - lo < 3:
        return
    dx, dy = x[hi - 1] - x[lo], y[hi - 1] - y[lo]
    n = math.hypot(dx, dy)
    if n < 1e-9:
        return
    d = np.abs(dx * (y[lo:hi] - y[lo]) - dy * (x[lo:hi] - x[lo])) / n
    k = int(np.argmax(d))
    if d[k] <= tol:
        out.append((lo, hi))
        return
    _split_straight(x, y, lo, lo + k + 1, tol, out)
    _split_straight(x, y, lo + k, hi, tol, out)


def wall_range_bias(ranges, angles, min_points: int = 25, min_span_deg: float = 25.0, max_range: float = 8.0,
                    tol: float = 0.10, jump: float = 0.15, max_sigma: float = 0.02) -> float | None:
    """The range bias a planar scan shows on its straight walls: ``b`` with measured = true + b (m).

    A flat wall at distance p along its normal n reads p / cos(φ) + b on the beam φ from the normal, so with a bias
    its points bend away from the sensor by b·cos(φ) (a wall seen over ±30° bows 1.3 cm per 10 cm of bias); a
    scale error keeps it straight and is not seen. The scan is cut into runs of neighbouring returns, each run split
    until it is straight within ``tol`` (corners, clutter); on every piece of ``min_points`` returns spanning
    ``min_span_deg`` the line and the bias are fitted together: for each candidate normal n (a search around the
    raw points' one) r_i·(n·u_i) = c + b·(n·u_i) is a straight-line fit in (c, b); the least residual wins;
    pieces whose bias is determined to better than ``max_sigma`` (from the fit's Jacobian and residual) give the
    median, weighted by 1/σ². None without
    such a piece (a robot in the open, a cluttered room). Only the robot's own scan: no map, no pose."""
    r = np.asarray(ranges, dtype=np.float64).reshape(-1)
    a = np.asarray(angles, dtype=np.float64).reshape(-1)
    if r.shape != a.shape or r.size < min_points:
        return None
    ok = np.isfinite(r) & np.isfinite(a) & (r < max_range) & (r > 0.05)
    idx = np.flatnonzero(ok)
    if idx.size < min_points:
        return None
    rr, aa = r[idx], a[idx]
    ux, uy = np.cos(aa), np.sin(aa)
    x, y = rr * ux, rr * uy
    cut = np.flatnonzero((np.diff(idx) > 2) | (np.abs(np.diff(rr)) > jump + 0.05 * rr[1:])) + 1
    bounds = np.concatenate([[0], cut, [idx.size]])
    pieces: list[tuple[int, int]] = []
    for lo, hi in zip(bounds[:-1], bounds[1:], strict=True):
        _split_straight(x, y, int(lo), int(hi), tol, pieces)
    bs, ws = [], []
    for lo, hi in pieces:
        if hi - lo < min_points or math.degrees(abs(aa[hi - 1] - aa[lo])) < min_span_deg:
            continue
        pr, pa = rr[lo:hi], aa[lo:hi]
        cx, cy = x[lo:hi] - x[lo:hi].mean(), y[lo:hi] - y[lo:hi].mean()
        _, v = np.linalg.eigh(np.array([[cx @ cx, cx @ cy], [cx @ cy, cy @ cy]]))
        psi0 = math.atan2(v[1, 0], v[0, 0])  # the raw points' normal (least spread): the search starts there
        best = None
        for psis in (psi0 + np.radians(np.linspace(-15.0, 15.0, 61)), None):
            if psis is None:
                psis = best[0] + np.radians(np.linspace(-0.5, 0.5, 21))
            xv = np.cos(pa[None, :] - psis[:, None])  # (G, N): n·u for each candidate normal
            yv = pr[None, :] * xv
            mx, my = xv.mean(axis=1, keepdims=True), yv.mean(axis=1, keepdims=True)
            vx = ((xv - mx) ** 2).mean(axis=1)
            slope = ((xv - mx) * (yv - my)).mean(axis=1) / np.maximum(vx, 1e-12)
            res = (((yv - my) - slope[:, None] * (xv - mx)) ** 2).mean(axis=1)
            g = int(np.argmin(res))
            best = (float(psis[g]), float(slope[g]), float(res[g]))
        psi, b, res_g = best
        # its precision: the Jacobian of the residual (r_i - b)·cos(φ_i - ψ) - c in (ψ, c, b) — on a wall seen
        # from one side the tilt of the line absorbs most of the bow, and the bias is poorly determined
        cph, sph = np.cos(pa - psi), np.sin(pa - psi)
        jac = np.column_stack([(pr - b) * sph, -np.ones_like(pr), -cph])
        jtj = jac.T @ jac
        if np.linalg.cond(jtj) > 1e12:
            continue
        var = max(res_g * pr.size / max(pr.size - 3, 1), 0.005 ** 2)
        sb = math.sqrt(max(var * float(np.linalg.inv(jtj)[2, 2]), 0.0))
        if sb > max_sigma:
            continue
        bs.append(b)
        ws.append(1.0 / max(sb, 1e-4) ** 2)
    if not bs:
        return None
    order = np.argsort(bs)
    cw = np.cumsum(np.asarray(ws)[order])
    return float(np.asarray(bs)[order][int(np.searchsorted(cw, 0.5 * cw[-1]))])


def floor_range_error(range_image, elevations, mount_z: float, min_points: int = 40,
                      max_floor_range: float = 5.0, window: float = 0.15, tol: float = 0.04
                      ) -> tuple[float, float] | None:
    """The range calibration error a LiDAR shows on the floor: ``(k, b)`` with measured = (1 + k)·true + b.

    A downward ring's returns from a flat floor ``mount_z`` below the sensor all read ``mount_z / sin(-el)``
    (+ the error); walls and obstacles in that ring read shorter by varying amounts. Per ring (floor range up to
    ``max_floor_range``), the returns within ``window`` (relative) of that range are histogrammed by their
    difference to it (1 cm bins), the densest bin found, and the median of the returns within ``tol`` of it
    taken — the floor's reading, whatever else the ring sees. A line through the rings gives (k, b); one ring
    (or rings close in range) a bias only. None when no ring has ``min_points`` floor returns (a robot boxed in,
    a LiDAR without downward rings). Only the robot's own knowledge: its mount height, ring angles and ranges."""
    r = np.asarray(range_image, dtype=np.float64)
    el = np.asarray(elevations, dtype=np.float64).reshape(-1)
    if r.ndim != 2 or r.shape[0] != el.size or not (mount_z > 0):
        return None
    xs, ys, ws = [], [], []
    for i in np.flatnonzero(el < -math.radians(2.0)):
        rg = mount_z / math.sin(-el[i])
        if rg > max_floor_range:
            continue
        d = r[i][np.isfinite(r[i])] - rg
        d = d[np.abs(d) <= window * rg]
        if d.size < min_points:
            continue
        edges = np.arange(-window * rg, window * rg + 0.01, 0.01)
        hist, _ = np.histogram(d, bins=edges)
        hist = np.convolve(hist, np.ones(3), mode="same")
        peak = 0.5 * (edges[int(np.argmax(hist))] + edges[int(np.argmax(hist)) + 1])
        near = d[np.abs(d - peak) <= tol]
        if near.size >= min_points:
            xs.append(rg)
            ys.append(float(np.median(near)))
            ws.append(float(near.size))
    if not xs:
        return None
    x, y, w = np.array(xs), np.array(ys), np.array(ws)
    while len(x) >= 2 and float(np.ptp(x)) >= 0.3:
        k, b = np.polyfit(x, y, 1, w=np.sqrt(w))
        res = np.abs(y - (k * x + b))
        if float(res.max()) <= 0.02 and abs(k) <= 0.2:
            return float(k), float(b)
        if len(x) == 2:  # two rings that disagree: trust the nearer (more floor, steeper beam)
            x, y, w = x[:1], y[:1], w[:1]
            break
        keep = np.arange(len(x)) != int(np.argmax(res))  # a ring whose densest cluster was a wall
        x, y, w = x[keep], y[keep], w[keep]
    return 0.0, float(np.average(y, weights=w))


def cloud_source(sweep, mount, min_z: float, max_z: float, name: str = "cloud", floor_check: bool = True,
                 sweep_period: float = 0.1) -> Source | None:
    """A Source from a Lidar3D sweep: its points between ``min_z`` and ``max_z`` above the floor (the mount's
    ``z`` is its height), in the base frame. ``mount`` is a :class:`~lidarnav.sensors.base.Mount`. With
    ``floor_check`` the sweep's :func:`floor_range_error` rides along. A cloud with a per-point ``t`` field (s
    from the sweep's start; the sweep ends at its stamp, as :func:`lidarnav.perception.deskew.deskew` takes it)
    gives each point's ``lead`` = ``sweep_period`` − t, so the monitor can move it from its capture time."""
    if sweep is None:
        return None
    xyz = np.asarray(sweep.cloud.xyz)
    z = xyz[:, 2] + np.float32(mount.z)
    keep = (z >= min_z) & (z <= max_z)  # NaN heights compare False: dropped
    keep &= np.isfinite(xyz[:, 0]) & np.isfinite(xyz[:, 1])
    band = xyz[keep].astype(np.float64)
    tt = sweep.cloud.fields.get("t") if sweep_period > 0 else None
    lead = None if tt is None else np.clip(sweep_period - np.asarray(tt, dtype=np.float64)[keep], 0.0, sweep_period)
    c, s = math.cos(mount.yaw), math.sin(mount.yaw)
    px = c * band[:, 0] - s * band[:, 1] + mount.x
    py = s * band[:, 0] + c * band[:, 1] + mount.y
    err = floor_range_error(sweep.range_image, sweep.elevations, float(mount.z)) if floor_check else None
    low = float(np.min(sweep.elevations)) if np.size(sweep.elevations) else 0.0
    view = (float(mount.x), float(mount.y), float(mount.z), math.tan(-low)) if low < 0 else None
    hz = band[:, 2] + float(mount.z)
    return Source(name, np.column_stack([px, py]), float(sweep.t), int(len(xyz)), int(np.size(sweep.range_image)),
                  err, hz, view, lead)


def depth_source(frame, camera, min_z: float, max_z: float, name: str = "depth", stride: int = 1) -> Source | None:
    """A Source from a depth camera's frame (:class:`~lidarnav.sensors.depth.DepthCamera`, base-frame points with
    z above the floor): its points between ``min_z`` and ``max_z``. A near-field sensor for what a mast-mounted
    LiDAR cannot see (below its lowest ring); ``rays`` 0, so a view that is mostly beyond range is not "degraded";
    a frame with fewer than ``min_valid_returns`` depths (a dead camera) trips the fail-safe like any source."""
    if frame is None:
        return None
    d = np.asarray(frame.depth)
    valid = int(np.count_nonzero(np.isfinite(d) & (d > 0)))
    pts = camera.points(d, stride) if valid else np.empty((0, 3))
    pts = pts[(pts[:, 2] >= min_z) & (pts[:, 2] <= max_z)]
    return Source(name, pts[:, :2].copy(), float(frame.stamp), valid, 0, None, pts[:, 2].copy(), None)


class CollisionMonitor:
    """``filter(t, command, sources, twist)`` → the command the motors get. ``stats`` counts the actions."""

    def __init__(self, robot: RobotConfig, config: CollisionMonitorConfig | dict | None = None) -> None:
        self.robot = robot
        self.config = c = config if isinstance(config, CollisionMonitorConfig) else CollisionMonitorConfig.from_dict(
            config)
        self.polygons = c.polygons  # None: default_polygons, built for the margin in force by _set_margin
        self.margin: float | None = None  # the margin in force (static + floor check)
        self.max_z = c.max_height if c.max_height is not None else robot.height
        self._last_stamp: dict[str, float] = {}
        self.stats: dict[str, int] = {}
        self.reset()

    def reset(self) -> None:
        self._memory = np.empty((0, 5))  # odometry frame x, y; time seen; height; time vouched for
        self._memory2 = np.empty((0, 5))  # the same in the second frame (memory_frames "both" / "degraded")
        self._floor_fits: list[tuple[float, float]] = []
        self._set_margin(max(self.config.sensor_margin, self.config.unchecked_margin))  # nothing measured yet
        self.stats = {"steps": 0, "stop": 0, "slowdown": 0, "limit": 0, "approach": 0, "failsafe": 0, "rotation": 0,
                      "degraded": 0, "calibration": 0, "recovery": 0}
        self._held_since: float | None = None  # since when the monitor holds the command's motion at rest
        self._backup: dict | None = None  # the back-up in progress: direction, distance covered, start, last t

    def sources(self, scan=None, scan_mount=(0.0, 0.0, 0.0), sweep=None, sweep_mount=None) -> list[Source | None]:
        out: list[Source | None] = []
        if scan is not None or sweep is None:
            out.append(scan_source(scan, scan_mount, wall_check=self.config.wall_check))
        if sweep is not None:
            out.append(cloud_source(sweep, sweep_mount, self.config.min_height, self.max_z,
                                    floor_check=self.config.floor_check, sweep_period=self.config.sweep_period))
        return out

    # -- geometry ---------------------------------------------------------------------------------
    def _inside(self, poly: PolygonConfig, q: np.ndarray) -> np.ndarray:
        """Points q (..., N, 2) in the robot frame inside the polygon (bool (..., N))."""
        r = self.robot
        pad = poly.footprint_padding
        if poly.points is None:
            if r.footprint == "circle":
                return q[..., 0] ** 2 + q[..., 1] ** 2 <= (r.radius + pad) ** 2
            return (np.abs(q[..., 0]) <= 0.5 * r.length + pad) & (np.abs(q[..., 1]) <= 0.5 * r.width + pad)
        v = np.asarray(poly.points, dtype=np.float64)
        area2 = float(np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1]))
        if area2 < 0:
            v = v[::-1]
        e = np.roll(v, -1, axis=0) - v
        inside = np.ones(q.shape[:-1], dtype=bool)
        for k in range(len(v)):
            cross = e[k, 0] * (q[..., 1] - v[k, 1]) - e[k, 1] * (q[..., 0] - v[k, 0])
            inside &= cross >= 0
        return inside

    def _gap(self, q: np.ndarray) -> np.ndarray:
        """Signed gap (m) between the footprint and robot-frame points q (..., N, 2): < 0 inside."""
        r = self.robot
        if r.footprint == "circle":
            return np.hypot(q[..., 0], q[..., 1]) - r.radius
        return np.maximum(np.abs(q[..., 0]) - 0.5 * r.length, np.abs(q[..., 1]) - 0.5 * r.width)

    def _reach(self, poly: PolygonConfig) -> float:
        """The farthest a point can be from the base and still be touched by the polygon (padded footprint)."""
        r = self.robot
        if poly.points is not None:
            return float(np.max(np.hypot(*np.asarray(poly.points, dtype=np.float64).T)))
        pad = poly.footprint_padding
        if r.footprint == "circle":
            return r.radius + pad
        return math.hypot(0.5 * r.length + pad, 0.5 * r.width + pad)

    def _contact_time(self, poly: PolygonConfig, pts: np.ndarray, v: float, w: float) -> float:
        """Seconds until the footprint moved along (v, ω) comes within ``footprint_padding`` of min_points points
        (of a custom polygon: holds them); inf if not within the horizon. A point already within the padding
        counts only while the motion brings it closer (the robot may always move away), and then from T = 0."""
        if len(pts) == 0:
            return math.inf
        n = int(math.ceil(poly.time_before_collision / poly.simulation_time_step))
        ts = np.arange(0, n + 1) * poly.simulation_time_step
        # a point farther than the footprint's padded reach plus the distance travelled cannot be touched within
        # the horizon: leave it out (the same verdict, less work)
        poly_reach = self._reach(poly)
        reach = abs(v) * float(ts[-1]) + poly_reach + 1e-6
        pts = pts[np.einsum("ij,ij->i", pts, pts) <= reach * reach]
        if len(pts) == 0:
            return math.inf
        poses = np.array([integrate_arc(0.0, 0.0, 0.0, v, w, t) for t in ts])
        d = pts[None, :, :] - poses[:, None, :2]
        c, s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
        q = np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)
        if poly.points is None:
            g = self._gap(q)
            hit = (g <= poly.footprint_padding) & (g < g[:1] - 1e-3)
            # already within the padding and brought closer by the first `approach_check_travel` of motion (the
            # first step, or as many as that travel takes a slow robot): in contact now (T = 0), or the approach
            # rule would creep on at a fraction of the speed until it touched (seed 800: 1.6 cm/s into a desk
            # corner the sparse returns put 2 cm away)
            moved = (abs(v) + abs(w) * poly_reach) * ts
            k = min(max(1, int(np.searchsorted(moved, self.config.approach_check_travel - 1e-9))), n)
            hit[0] = (g[0] <= poly.footprint_padding) & hit[1:k + 1].any(axis=0)
            hits = np.count_nonzero(hit, axis=1) >= poly.min_points
            # one point this close is enough (a corner the sparse returns hit once: seed 800's desk and wall)
            hits[0] |= bool(np.any(hit[0] & (g[0] <= self.config.approach_touch_gap)))
        else:
            hits = np.count_nonzero(self._inside(poly, q), axis=1) >= poly.min_points
        if not hits.any():
            return math.inf
        return float(ts[int(np.argmax(hits))])

    # -- the filter -------------------------------------------------------------------------------
    def filter(self, t: float, command: Command, sources, twist=(0.0, 0.0), odom_pose=None,
               odom_pose2=None) -> Command:
        """The command the motors get. ``sources``: this step's :class:`Source` list (None = missing);
        ``twist``: the measured (v, ω); ``odom_pose``: the (x, y, θ) of the point memory's frame; ``odom_pose2``:
        a second frame's (``memory_frames`` "both" / "degraded": the wheel odometry beside an estimate)."""
        c = self.config
        self.stats["steps"] += 1
        live = []
        degraded = False
        for src in sources:
            if src is None or t - src.stamp > c.source_timeout + 1e-9 or src.valid_returns < c.min_valid_returns:
                self.stats["failsafe"] += 1
                return Command(0.0, 0.0)
            degraded |= src.rays > 0 and src.valid_returns < c.degraded_fraction * src.rays
            live.append(src)
        self._floor_check(live)
        pts, hz = self._points_now(t, live, twist)
        if len(pts):
            keep = self._gap(pts) >= -0.01
            pts, hz = pts[keep], hz[keep]
        if c.point_memory > 0 and odom_pose is not None:
            view = next((s.view for s in live if s.view is not None), None)
            fresh, fresh_h = pts, hz
            pts, self._memory = self._remember(t, fresh, fresh_h, odom_pose, view, self._memory)
            if c.memory_frames != "one" and odom_pose2 is not None:
                pts2, self._memory2 = self._remember(t, fresh, fresh_h, odom_pose2, view, self._memory2)
                # the second frame adds only what the first has not (where they agree: nothing); "degraded": only
                # while few returns come back (scan matching on them drifts; with many, its frame is the better)
                if len(pts2) and (c.memory_frames == "both" or degraded):
                    pts = np.concatenate([pts, pts2[~_same_cell(pts2, pts, c.memory_cell)]])
        mv, mw = (float(x) for x in twist)
        if c.recovery_after > 0:
            out = self._recover(t, command, pts, mv, mw, degraded)
            if out is not None:
                return out
        out, held = self._judge(command, pts, mv, mw, degraded)
        if c.recovery_after > 0:
            self._held_since = (self._held_since if self._held_since is not None else t) if held else None
        return out

    def _recover(self, t: float, command: Command, pts: np.ndarray, mv: float, mw: float, degraded: bool):
        """The back-up recovery's command (judged by the polygons like any other), or None while none runs.
        It starts once the motion has been held ``recovery_after`` s, backs away from the held direction and
        ends after ``backup_dist`` (measured speed integrated), ``time_allowance``, or when it is stopped itself."""
        c = self.config
        b = self._backup
        if b is None:
            if self._held_since is None or t - self._held_since < c.recovery_after - 1e-9:
                return None
            self.stats["recovery"] += 1
            d = -1.0 if command.v >= 0 else 1.0
            turn = 0.0
            ahead = pts[pts[:, 0] * -d > 0] if len(pts) else pts
            if len(ahead) and c.backup_turn > 0:  # turn the nose away from the nearest point it was held by
                near = ahead[int(np.argmin(self._gap(ahead)))]
                turn = c.backup_turn * (1.0 if near[1] < 0 else -1.0) * (-d)
            b = self._backup = {"dir": d, "turn": turn, "done": 0.0, "t0": t, "t": t}
        b["done"] += abs(mv) * max(0.0, t - b["t"])
        b["t"] = t
        if b["done"] < c.backup_dist and t - b["t0"] < c.time_allowance:
            for w in ((b["turn"], 0.0) if b["turn"] else (0.0,)):
                out, held = self._judge(Command(b["dir"] * c.backup_speed, w), pts, mv, mw, degraded)
                if not held:
                    return out
        self._backup = None
        self._held_since = None
        return None

    def _judge(self, command: Command, pts: np.ndarray, mv: float, mw: float, degraded: bool):
        """The polygons' verdict on ``command``: (the command out, whether its linear motion is held — stopped
        or scaled below 0.02 m/s — while the robot is at rest)."""
        c = self.config
        v, w = float(command.v), float(command.omega)
        if v == 0.0 and w == 0.0:
            return command, False
        held = v != 0.0 and abs(mv) < 0.02  # and (below) the linear speed out < 0.02 m/s
        scale = 1.0
        lin_lim, ang_lim = math.inf, math.inf
        if degraded:
            self.stats["degraded"] += 1
            lin_lim = c.degraded_linear_limit
        stopped = False
        for poly in self.polygons:
            if poly.direction == "forward" and v <= 0 or poly.direction == "backward" and v >= 0:
                continue
            if poly.action_type == "approach":
                if degraded:
                    poly = dataclasses.replace(poly, min_points=min(poly.min_points, c.degraded_min_points))
                tc = self._contact_time(poly, pts, v, w)
                if abs(mv) > 0.05 and mv * v > 0:  # moving the way it is told: also along the measured arc
                    tc = min(tc, self._contact_time(poly, pts, mv, mw))
                if tc < poly.time_before_collision:
                    self.stats["approach"] += 1
                    scale = min(scale, tc / poly.time_before_collision)
                    stopped |= tc <= 0.0
                continue
            n_in = int(np.count_nonzero(self._inside(poly, pts))) if len(pts) else 0
            if n_in < poly.min_points:
                continue
            self.stats[poly.action_type] += 1
            if poly.action_type == "stop":
                stopped = True
            elif poly.action_type == "slowdown":
                scale = min(scale, poly.slowdown_ratio)
            else:
                lin_lim, ang_lim = min(lin_lim, poly.linear_limit), min(ang_lim, poly.angular_limit)
        if stopped or scale <= 0.0:
            if c.allow_rotation and w != 0.0 and abs(mv) < 0.02 and self._rotation_free(pts, w):
                self.stats["rotation"] += 1
                return Command(0.0, w), held
            return Command(0.0, 0.0), held
        v, w = v * scale, w * scale
        v = min(max(v, -lin_lim), lin_lim)
        w = min(max(w, -ang_lim), ang_lim)
        return Command(v, w), held and abs(v) < 0.02

    def _floor_check(self, live: list[Source]) -> None:
        """Margin = sensor_margin + the most a remembered or fresh point may read long, by the median of the
        last ``floor_check_sweeps`` floor fits: max(0, b, k·R + b), R the memory's range (points are seen from
        up to there). Reading short is safe and is not corrected. Without any fit (a 2D-only robot, floor_check
        off, a floor never seen) the margin is max(sensor_margin, unchecked_margin)."""
        c = self.config
        fits = [s.range_error for s in live if s.range_error is not None]  # floor (3D) and wall (2D) checks
        if not fits:  # nothing new: the margin in force stays (reset's unchecked margin until a first fit)
            return
        self._floor_fits = (self._floor_fits + fits)[-max(1, int(c.floor_check_sweeps)):]
        k, b = (float(v) for v in np.median(np.asarray(self._floor_fits), axis=0))
        reach = max(c.memory_range if c.point_memory > 0 else 0.0, 1.0)
        excess = max(0.0, b, k * reach + b)
        excess = excess if excess >= 0.01 else 0.0  # within the floor fit's noise
        if excess > 0.0:
            self.stats["calibration"] += 1
        self._set_margin(c.sensor_margin + excess)

    def _set_margin(self, m: float) -> None:
        m = min(float(m), self.config.max_margin)
        if self.config.polygons is None and (self.margin is None or abs(m - self.margin) > 0.005):
            self.polygons = default_polygons(self.robot, m)
        self.margin = m

    def _rotation_free(self, pts: np.ndarray, w: float) -> bool:
        for poly in self.polygons:
            if poly.action_type == "approach" and self._contact_time(poly, pts, 0.0, w) < math.inf:
                return False
        return True

    def _remember(self, t: float, pts: np.ndarray, hz: np.ndarray, odom_pose, view, memory: np.ndarray):
        """Add this step's points to the memory (odometry frame) and return them with the remembered ones, in
        the base frame now. A remembered point the 3D LiDAR cannot see from here (``view``: its lowest ring
        passes over the point's height at the point's distance — a low box beside the robot) is not forgotten
        by time, only after ``blind_memory`` s; one it could see but did not see again goes after
        ``point_memory`` s. (A robot held beside an ottoman for longer than the memory forgot it and drove on.)
        ``memory``: the memory to update (rows x, y, seen, height, vouched in that frame); returns (points, memory)."""
        c = self.config
        ox, oy, oth = (float(x) for x in odom_pose)
        cs, sn = math.cos(oth), math.sin(oth)
        n = len(pts)
        new = (np.column_stack([ox + cs * pts[:, 0] - sn * pts[:, 1], oy + sn * pts[:, 0] + cs * pts[:, 1],
                                np.full(n, t), hz, np.full(n, t)]) if n else np.empty((0, 5)))
        mem = np.concatenate([new, memory]) if len(memory) else new
        dx, dy = mem[:, 0] - ox, mem[:, 1] - oy
        q = np.column_stack([cs * dx + sn * dy, -sn * dx + cs * dy])
        if view is not None and len(mem):  # out of the LiDAR's sight: vouched for while it stays so
            mx, my, h, tan_low = view
            d = np.hypot(q[:, 0] - mx, q[:, 1] - my)
            hidden = h - d * tan_low > mem[:, 3]
            mem[hidden, 4] = t
        keep = (t - mem[:, 4] <= c.point_memory) & (t - mem[:, 2] <= c.blind_memory) & (
            dx * dx + dy * dy <= c.memory_range**2)
        mem, q = mem[keep], q[keep]
        if len(mem):
            _, first, inv = np.unique(_cell_keys(mem[:, :2], c.memory_cell), return_index=True, return_inverse=True)
            top = np.full(len(first), -np.inf)
            np.maximum.at(top, inv, mem[:, 3])  # a cell is as tall as its tallest sighting
            vouched = np.full(len(first), -np.inf)
            np.maximum.at(vouched, inv, mem[:, 4])
            order = np.argsort(first)
            idx = first[order]  # newest first: the freshest sighting per cell, in memory order
            mem = mem[idx]
            mem[:, 3], mem[:, 4] = top[order], vouched[order]
            q = q[idx]
        return (q[self._gap(q) >= -0.01] if len(q) else q), mem

    def _points_now(self, t: float, sources, twist) -> tuple[np.ndarray, np.ndarray]:
        """This step's points (N, 2) in the base frame now, and their heights above the floor (+inf: a planar
        scan's points, seen at the scan's height wherever they are)."""
        c = self.config
        v, w = (float(x) for x in twist)
        out, hs = [], []
        for src in sources:
            p = np.asarray(src.points, dtype=np.float64).reshape(-1, 2)
            h = (np.full(len(p), np.inf) if src.heights is None
                 else np.asarray(src.heights, dtype=np.float64).reshape(-1))
            ok = np.einsum("ij,ij->i", p, p) <= c.max_range**2  # NaN / inf points compare False: dropped too
            p, h = p[ok], h[ok]
            age = t - src.stamp
            if src.lead is not None and len(p):
                age = age + np.asarray(src.lead, dtype=np.float64).reshape(-1)[ok]
            if c.base_shift_correction and np.any(age > 0) and (v != 0.0 or w != 0.0):
                p = shift_to_now(p, np.maximum(age, 0.0), v, w)
            out.append(p)
            hs.append(h)
        if not out:
            return np.empty((0, 2)), np.empty(0)
        return np.concatenate(out), np.concatenate(hs)
