"""Repeatability of the Navigator's arrival pose (paper 004 §5, Table 3).

Two-point test: ``n`` runs from (0, 0, 0) to each target — (3, 3, π), (6, 6, π), (9, 9, π) by default —
in an empty 12 m x 12 m walled room; the paper's frame (its start at the origin) is placed at
``ROOM_OFFSET`` = (1.5, 1.5) in the room, so the farthest target is 1.5 m from the walls. Multi-point test:
``n`` runs along each of four paths of six waypoints, each waypoint a goal pose, legs driven one after the
other with the localisation carried over (paper 004: "four paths, six target points on each path").

Localisation is the Navigator's ``"odometry"`` (noisy wheel odometry: each wheel speed multiplied by
1 + N(0, ``odometry_slip``) every control step) unless ``localization="ground_truth"`` or ``"scan_matching"``.
The realism layer is on (``realism=True``, ``--ideal`` turns it off): latency, motor lag, slip, scan delay.
At arrival the robot is first brought to rest (zero commands until |v| and |ω| are below 1e-3, at most 2 s), then two
errors are recorded:

* **true** — ground truth minus goal (x, y, wrapped yaw): what a tape measure shows, so it includes the
  odometry drift; this is the repeatability figure;
* **estimated** — the odometry estimate minus goal: what the controller achieved in its own frame.

Each run has its own noise seeds (``seed`` + the run index), so runs differ only by sensor noise.

Controller set-up (:func:`precision_config`): goal tolerances xy 0.05 m, yaw 0.05 rad for the mission;
the DWA's own goal checker (``Goal.xy_tolerance`` / ``yaw_tolerance``) is set 20 % tighter, so the pose
the DWA settles at is inside the Navigator's tolerance even after the pose estimate wanders a little during
the final in-place turn (the DWA latches "xy reached" and never re-approaches; a Navigator tolerance equal
to the DWA's can leave the estimate just outside it, and the mission then ends in recoveries). The speeds
are the paper's (1 m/s, 1.5 rad/s). The DWA scores progress in straight lines here
(``use_navigation_function=False``): its navigation function lives on a 0.1 m grid whose minimum near the
goal is off by up to a cell, which stalls the final approach 5-8 cm short; the room is empty, so the NF's
obstacle routing is not needed. ``progress_distance`` is 0.02 m: with the default 0.3 m the progress
check cannot be met inside the last 0.3 m and fires recoveries during a slow final approach.

The Navigator ends a mission at the first step its pose estimate is inside both tolerances, so the
controller-side error sits just inside them (about 2-3 cm per axis and 0.045 rad, the same every run with
ground-truth localisation); what varies from run to run is the odometry drift.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from lidarnav.navigation.navigator import Navigator, NavigatorConfig
from lidarnav.planning.base import Goal
from lidarnav.robot import Command
from lidarnav.world import Scene, Solid

__all__ = [
    "DEFAULT_PATHS",
    "DEFAULT_TARGETS",
    "ROOM_OFFSET",
    "ROOM_SIZE",
    "Arrival",
    "format_table",
    "multi_point_runs",
    "open_room",
    "precision_config",
    "summarize",
    "two_point_runs",
]

ROOM_SIZE = 12.0  # m
ROOM_OFFSET = (1.5, 1.5)  # the paper frame's origin in the room
DEFAULT_TARGETS: tuple[tuple[float, float, float], ...] = (
    (3.0, 3.0, math.pi),
    (6.0, 6.0, math.pi),
    (9.0, 9.0, math.pi),
)
_H = math.pi / 2
# four paths of six goal poses each, in the paper frame (start (0, 0, 0)), all >= 0.9 m from the walls
DEFAULT_PATHS: tuple[tuple[tuple[float, float, float], ...], ...] = (
    ((3.0, 0.0, 0.0), (3.0, 3.0, _H), (6.0, 3.0, 0.0), (6.0, 6.0, _H), (9.0, 6.0, 0.0), (9.0, 9.0, _H)),
    ((9.0, 0.0, 0.0), (9.0, 9.0, _H), (0.0, 9.0, math.pi), (0.0, 0.0, -_H), (4.5, 4.5, math.pi / 4), (0.0, 0.0, 0.0)),
    ((2.0, 6.0, _H), (5.0, 8.0, 0.0), (8.0, 6.0, -_H), (8.0, 2.0, -_H), (5.0, 0.0, math.pi), (2.0, 2.0, _H)),
    ((4.5, 4.5, 0.0), (9.0, 4.5, 0.0), (4.5, 9.0, _H), (0.0, 4.5, math.pi), (4.5, 0.0, -_H), (4.5, 4.5, _H)),
)
START = (0.0, 0.0, 0.0)

PRECISION_CONTROLLER = {
    "max_vel_x": 1.0,
    "max_vel_theta": 1.5,
    "use_navigation_function": False,
}
CONTROLLER_TOLERANCE_FACTOR = 0.8  # the DWA's goal checker relative to the Navigator's tolerances


def open_room(size: float = ROOM_SIZE, wall: float = 0.1, height: float = 2.5) -> Scene:
    """An empty ``size`` x ``size`` room with walls of ``wall`` thickness inside [0, size]²."""
    s = Scene(bounds=(0.0, 0.0, size, size), ceiling_z=height + 0.5, name=f"open room {size:g} m")
    for x0, y0, x1, y1 in (
        (0, 0, size, wall),
        (0, size - wall, size, size),
        (0, 0, wall, size),
        (size - wall, 0, size, size),
    ):
        s.add(Solid.rect(x0, y0, x1, y1, z_max=height, name="wall"))
    return s


def precision_config(
    localization: str = "odometry",
    xy_tolerance: float = 0.05,
    yaw_tolerance: float = 0.05,
    odometry_slip: float = 0.01,
    time_limit: float = 60.0,
    controller_params: dict | None = None,
    realism: bool = True,
) -> NavigatorConfig:
    """The NavigatorConfig of the repeatability tests (see the module docstring)."""
    params = dict(PRECISION_CONTROLLER)
    params.update(controller_params or {})
    return NavigatorConfig(
        localization=localization,
        realism=realism,
        odometry_slip=odometry_slip,
        xy_goal_tolerance=xy_tolerance,
        yaw_goal_tolerance=yaw_tolerance,
        progress_distance=0.02,
        time_limit=time_limit,
        controller_params=params,
    )


@dataclass
class Arrival:
    """One arrival: the target (paper frame), the true and estimated pose errors (signed, yaw wrapped)."""

    group: str  # the target "(3, 3, 3.14)" or the path "path 1"
    run: int
    leg: int
    target: tuple[float, float, float]
    success: bool
    reason: str
    true_error: tuple[float, float, float]  # ground truth - goal: x, y (m), yaw (rad)
    est_error: tuple[float, float, float]  # estimate - goal
    time_s: float
    wall_s: float

    @property
    def drift(self) -> tuple[float, float, float]:
        """Estimate minus ground truth at arrival."""
        return tuple(e - t for e, t in zip(self.est_error, self.true_error, strict=True))  # type: ignore[return-value]


def _arrived(res) -> bool:
    """The robot stopped where it believed the goal was (the navigator judges success on the true pose; the
    repeatability test measures exactly that true error, so an arrival counts here and its error is reported)."""
    return bool(res.success or res.reason.startswith("stopped off the goal"))


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _label(t: Sequence[float]) -> str:
    return "(" + ", ".join(f"{v:g}" if i < 2 else f"{v:.2f}" for i, v in enumerate(t)) + ")"


class _Session:
    """One Navigator in the room, driving legs with per-leg seeds and optionally carried odometry."""

    def __init__(self, config: NavigatorConfig, robot: str, offset: tuple[float, float], room: Scene) -> None:
        self.nav = Navigator(room, robot, config, seed=0)
        self.offset = offset
        self.config = config
        self._leg_seed = 0
        self._carry: np.ndarray | None = None
        reset = self.nav.sim.reset

        def seeded_reset(pose=None, goal=None, seed=None):
            obs = reset(pose, goal, seed=self._leg_seed)
            if self._carry is not None and self.nav.odom.pose is not None:
                self.nav.odom.pose = self._carry.copy()  # the localisation survives the leg boundary
            return obs

        self.nav.sim.reset = seeded_reset  # Navigator.run resets the simulator (and its sensors) each leg

    def world(self, p: Sequence[float]) -> tuple[float, float, float]:
        return (p[0] + self.offset[0], p[1] + self.offset[1], p[2])

    def settle(self, max_time: float = 2.0) -> None:
        sim = self.nav.sim
        steps = int(math.ceil(max_time / self.config.dt))
        for _ in range(steps):
            if abs(sim.state.v) < 1e-3 and abs(sim.state.omega) < 1e-3:
                break
            step = sim.step(Command(0.0, 0.0))
            self.nav.sense(step.observation["scan"])  # the estimate follows the robot while it comes to rest

    def leg(self, start, target, seed: int, carry: np.ndarray | None) -> tuple:
        c = self.config
        f = CONTROLLER_TOLERANCE_FACTOR
        gx, gy, gyaw = self.world(target)
        goal = Goal(gx, gy, gyaw, xy_tolerance=f * c.xy_goal_tolerance, yaw_tolerance=f * c.yaw_goal_tolerance)
        self._leg_seed, self._carry = seed, carry
        res = self.nav.run(start, goal)
        self.settle()
        st = self.nav.sim.state
        est = self.nav.pose_estimate()
        true_err = (st.x - gx, st.y - gy, _wrap(st.theta - gyaw))
        est_err = (est[0] - gx, est[1] - gy, _wrap(est[2] - gyaw))
        # what carries over to the next leg is the robot's estimate (odometry + its corrections)
        odom = np.array(est, dtype=float)
        return res, true_err, est_err, (st.x, st.y, st.theta), odom


def two_point_runs(
    n: int = 50,
    targets: Sequence[Sequence[float]] = DEFAULT_TARGETS,
    localization: str = "odometry",
    seed: int = 0,
    config: NavigatorConfig | None = None,
    robot: str = "p3dx",
    start: Sequence[float] = START,
    offset: tuple[float, float] = ROOM_OFFSET,
    realism: bool = True,
) -> list[Arrival]:
    """``n`` runs from ``start`` to each target (paper frame); one :class:`Arrival` per run."""
    cfg = config or precision_config(localization, realism=realism)
    ses = _Session(cfg, robot, offset, open_room())
    out: list[Arrival] = []
    for ti, tgt in enumerate(targets):
        tgt = tuple(float(v) for v in tgt)
        for k in range(n):
            s = seed + 1_000_003 * ti + 7919 * k
            res, te, ee, _, _ = ses.leg(ses.world(start), tgt, s, None)
            out.append(Arrival(_label(tgt), k, 0, tgt, _arrived(res), res.reason, te, ee, res.time_s, res.wall_s))
    return out


def multi_point_runs(
    n: int = 5,
    paths: Sequence[Sequence[Sequence[float]]] = DEFAULT_PATHS,
    localization: str = "odometry",
    seed: int = 0,
    config: NavigatorConfig | None = None,
    robot: str = "p3dx",
    start: Sequence[float] = START,
    offset: tuple[float, float] = ROOM_OFFSET,
    realism: bool = True,
) -> list[Arrival]:
    """``n`` runs along each path: from ``start`` through its goal poses in turn, each leg starting where
    the last one stopped, with the odometry estimate carried over (its drift accumulates along the path)."""
    cfg = config or precision_config(localization, realism=realism)
    ses = _Session(cfg, robot, offset, open_room())
    out: list[Arrival] = []
    for pi, path in enumerate(paths):
        for k in range(n):
            pose = ses.world(start)
            carry = None
            for li, tgt in enumerate(path):
                tgt = tuple(float(v) for v in tgt)
                s = seed + 1_000_003 * pi + 7919 * k + 101 * li
                res, te, ee, pose, carry = ses.leg(pose, tgt, s, carry)
                out.append(
                    Arrival(f"path {pi + 1}", k, li, tgt, _arrived(res), res.reason, te, ee, res.time_s, res.wall_s)
                )
                if not res.success and res.collided:
                    break  # a collided robot stays in contact: the rest of the path is not driven
    return out


@dataclass
class GroupStats:
    group: str
    n: int
    success: int
    true_mean: tuple[float, float, float]  # mean |x|, |y|, |yaw| error
    true_std: tuple[float, float, float]
    true_max: tuple[float, float, float]
    est_mean: tuple[float, float, float]
    drift_mean: float  # mean |estimate - truth| in xy (m)
    time_mean: float
    extra: dict = field(default_factory=dict)


def summarize(arrivals: Sequence[Arrival]) -> list[GroupStats]:
    """Per group (target or path), then "all": mean / std / max of |x|, |y|, |yaw| errors."""
    groups: dict[str, list[Arrival]] = {}
    for a in arrivals:
        groups.setdefault(a.group, []).append(a)
    if len(groups) > 1:
        groups["all"] = list(arrivals)
    out = []
    for g, arr in groups.items():
        te = np.abs(np.array([a.true_error for a in arr], dtype=float))
        ee = np.abs(np.array([a.est_error for a in arr], dtype=float))
        dr = np.array([math.hypot(*a.drift[:2]) for a in arr])

        def r(v):
            return tuple(round(float(x), 4) for x in v)

        out.append(
            GroupStats(
                g,
                len(arr),
                sum(a.success for a in arr),
                r(te.mean(0)),
                r(te.std(0)),
                r(te.max(0)),
                r(ee.mean(0)),
                round(float(dr.mean()), 4),
                round(float(np.mean([a.time_s for a in arr])), 2),
            )
        )
    return out


def format_table(stats: Sequence[GroupStats], title: str = "") -> str:
    head = (
        f"{'group':<18} {'ok':>7}  {'|x| mean/std/max (m)':>22}  {'|y| mean/std/max (m)':>22}  "
        f"{'|yaw| mean/std/max (rad)':>25}  {'est |x|,|y|,|yaw|':>20}  {'drift':>6}  {'t (s)':>6}"
    )
    lines = [title] if title else []
    lines += [head, "-" * len(head)]
    for s in stats:
        cols = [f"{s.true_mean[i]:.3f}/{s.true_std[i]:.3f}/{s.true_max[i]:.3f}" for i in range(3)]
        est = f"{s.est_mean[0]:.3f},{s.est_mean[1]:.3f},{s.est_mean[2]:.3f}"
        lines.append(
            f"{s.group:<18} {s.success:>3}/{s.n:<3}  {cols[0]:>22}  {cols[1]:>22}  {cols[2]:>25}  {est:>20}  "
            f"{s.drift_mean:>6.3f}  {s.time_mean:>6.1f}"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Two-point and multi-point repeatability (paper 004 §5)")
    ap.add_argument("--n", type=int, default=50, help="runs per target (two-point test)")
    ap.add_argument("--multi-n", type=int, default=5, help="runs per path (multi-point test); 0 skips it")
    ap.add_argument("--localization", default="odometry", choices=("odometry", "ground_truth", "scan_matching"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--ideal", action="store_true", help="no realism layer (latency, scan delay, motor lag, slip)")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    real = not args.ideal
    two = summarize(two_point_runs(args.n, localization=args.localization, seed=args.seed, realism=real))
    print(format_table(two, f"two-point repeatability, {args.n} runs per target, localization={args.localization}, "
                            f"realism {'on' if real else 'off'}"))
    rec: dict = {"two_point": [asdict(s) for s in two], "localization": args.localization, "realism": real}
    if args.multi_n > 0:
        multi = summarize(multi_point_runs(args.multi_n, localization=args.localization, seed=args.seed, realism=real))
        print()
        print(format_table(multi, f"multi-point repeatability, {args.multi_n} runs per path"))
        rec["multi_point"] = [asdict(s) for s in multi]
    rec["wall_s"] = round(time.perf_counter() - t0, 1)
    print(json.dumps(rec))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
