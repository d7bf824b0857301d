"""Peer benchmark: IR-SIM (``irsim`` package) stepping speed on a fixed scenario.

This module times IR-SIM on one small, fully specified scenario so that the
``lidarnav`` simulator's own benchmark can run the *same* scenario and the two
numbers can be put side by side.  It needs ``ir-sim`` (tested with 2.12.0);
without it :func:`irsim_steps_per_s` returns ``None``.

Scenario (mirror this exactly)
==============================

World
    10 m x 10 m, x and y in [0, 10], no boundary walls (IR-SIM's ``width`` /
    ``height`` only size the plot; nothing stops a robot at the edge and the
    LiDAR sees nothing there).  ``collision_mode: stop``, ``control_mode: auto``.

Step
    dt = 0.1 s (``step_time``), one ``env.step(cmd)`` = one kinematic update,
    one collision/arrival check and one full LiDAR scan.

Robot
    Differential drive (``kinematics: diff``), disk of radius 0.2 m, start
    state (x, y, theta) = (1.0, 1.0, pi/4), goal (9.0, 9.0), goal threshold
    0.1 m (position only).  Velocity limits: v in [-1, 1] m/s, w in [-1, 1]
    rad/s, no acceleration limit, no motion noise.  Integration is forward
    Euler with the *old* heading::

        x += v cos(theta) dt;  y += v sin(theta) dt;  theta = wrap(theta + w dt)

LiDAR
    ``lidar2d`` mounted at the robot centre, no offset, facing the heading.
    180 beams over a 180 deg fov (``angle_range = pi``); beam angles relative
    to the heading are ``linspace(-pi/2, +pi/2, 180)`` *inclusive*, i.e. the
    increment is pi/179 (IR-SIM divides by ``number - 1``; that is why 360 deg
    is not used: the first and last beam would coincide).  range_min 0,
    range_max 10 m, no noise.  A miss reads 10.0 (``valid`` False).  The
    robot's own body is ignored.  The scan is recomputed on every step.

Obstacles (10, all static; (x, y) is the centre, theta rotates the rectangle,
``length`` is along the rectangle's own x axis)
    ====  ==========  =====  =====  ==========================
    #     shape       x      y      size
    ====  ==========  =====  =====  ==========================
    0     circle      3.0    3.0    r = 0.5
    1     circle      7.0    2.0    r = 0.6
    2     circle      5.0    6.0    r = 0.4
    3     circle      2.0    7.5    r = 0.5
    4     circle      8.0    7.0    r = 0.7
    5     rectangle   5.0    3.5    1.5 x 0.6, theta = 0
    6     rectangle   3.0    5.0    0.5 x 2.0, theta = 0
    7     rectangle   7.5    4.8    1.0 x 1.0, theta = pi/4
    8     rectangle   5.0    8.5    3.0 x 0.4, theta = 0
    9     rectangle   1.5    4.5    1.0 x 0.5, theta = 0.3
    ====  ==========  =====  =====  ==========================

    IR-SIM stores every circle (obstacles and the robot's own disk) as a
    shapely buffer of a point, a 64-gon inscribed in the circle, so its ranges
    to circles are within ~1e-3 m of the exact disk except at grazing beams,
    and collisions are tested polygon against polygon.

Commands
    ``[v, w]`` pairs from ``rng = numpy.random.default_rng(seed)``, drawn
    before timing starts, one new pair every step: ``v ~ U(0, 1)`` m/s,
    ``w ~ U(-1, 1)`` rad/s.  A block of ``n`` commands is drawn as
    ``v = rng.uniform(0, 1, n)`` then ``w = rng.uniform(-1, 1, n)``; the blocks
    are, in order, 50 (scan check), 100 (warm-up) and ``n_steps`` (timed; every
    timed run replays this same block, step k using pair k).  For seed 0 the
    timed block starts (0.8968, 0.4257), (0.5833, 0.6299), ...

Reset policy (checked after every step; any one condition triggers it)
    * the robot collided (its disk intersects an obstacle after the step), or
    * it arrived at the goal, or
    * its centre left the world square [0, 10] x [0, 10], or
    * the episode has lasted ``EPISODE_STEPS = 200`` steps;
    then ``env.reset()`` restores the start state (same pose every time,
    nothing re-sampled; IR-SIM's reset also recomputes the scan once).  Each
    timed run starts from a reset.  Resets are part of the timed loop.  With
    seed 0 and 2000 steps a timed run has 29 collision resets and 3
    out-of-bounds resets (32 in all, mean episode 62 steps, longest 194), no
    arrival, and the sum over steps of beam 90's range (at +pi/358 from the
    heading; an even count has no exact forward beam), read after each step
    and before any reset, is 7043.005 -- a cross-check for a mirror
    implementation.

Order inside one IR-SIM step
    move the robot -> rebuild the spatial index -> LiDAR scan at the new pose
    -> collision / arrival check.  So the scan of a colliding step is taken
    at the (overlapping) post-move pose, and collision is tested on the
    discrete post-move pose only (no swept test).

Timing
    One environment is built (not timed); 50 checked steps (below) and 100
    warm-up steps are run, then
    ``repeats`` runs of ``n_steps`` steps each are timed with
    ``time.perf_counter``; every step also reads the scan
    (``env.get_lidar_scan()["ranges"]``) the way a consumer would.  The median
    steps/s over the runs is reported.  Before timing, a check confirms the
    scan really changes from step to step and agrees with an independent ray
    cast of the scenario above.

IR-SIM notes
    * ``import irsim`` calls ``matplotlib.use`` on TkAgg, then Qt5Agg, then
      Agg, for the whole process, and *prints* a line to stdout for each one
      that fails; the import is done here with stdout captured.
    * ``headless=True`` makes no figure, no window and no keyboard/mouse
      handler (``render`` and the draw helpers become no-ops); ``display=False``
      alone would still build an off-screen figure.
    * The logger (loguru) writes to stdout at ``log_level``; it is set to
      ``ERROR`` here.
    * ``env.get_lidar_scan()`` returns a dict whose ``ranges`` is the sensor's
      own array, overwritten in place on every step: copy it to keep a scan.

Run ``python benchmarks/irsim_peer.py`` to print one JSON line.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import statistics
import sys
import tempfile
import time
from typing import Any

os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np

WORLD_SIZE = 10.0
STEP_TIME = 0.1
ROBOT_RADIUS = 0.2
ROBOT_START = (1.0, 1.0, math.pi / 4)
ROBOT_GOAL = (9.0, 9.0)
GOAL_THRESHOLD = 0.1
V_MAX = 1.0
W_MAX = 1.0
BEAMS = 180
FOV = math.pi
RANGE_MAX = 10.0
EPISODE_STEPS = 200
WARMUP_STEPS = 100
VERIFY_STEPS = 50

# (shape, x, y, params) -- circles: radius; rectangles: (length, width, theta)
OBSTACLES: list[tuple[str, float, float, Any]] = [
    ("circle", 3.0, 3.0, 0.5),
    ("circle", 7.0, 2.0, 0.6),
    ("circle", 5.0, 6.0, 0.4),
    ("circle", 2.0, 7.5, 0.5),
    ("circle", 8.0, 7.0, 0.7),
    ("rectangle", 5.0, 3.5, (1.5, 0.6, 0.0)),
    ("rectangle", 3.0, 5.0, (0.5, 2.0, 0.0)),
    ("rectangle", 7.5, 4.8, (1.0, 1.0, math.pi / 4)),
    ("rectangle", 5.0, 8.5, (3.0, 0.4, 0.0)),
    ("rectangle", 1.5, 4.5, (1.0, 0.5, 0.3)),
]

_irsim: Any = None
_import_failed = False


def _import_irsim() -> Any:
    """Import irsim once, quietly; return the module or None."""
    global _irsim, _import_failed
    if _irsim is not None or _import_failed:
        return _irsim
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            import irsim  # noqa: PLC0415
    except Exception:
        _import_failed = True
        return None
    _irsim = irsim
    return _irsim


def irsim_available() -> bool:
    """True when the ``irsim`` package can be imported."""
    return _import_irsim() is not None


def irsim_version() -> str | None:
    """Installed IR-SIM version, or None."""
    irsim = _import_irsim()
    return None if irsim is None else str(irsim.__version__)


def scenario_config() -> dict[str, Any]:
    """The IR-SIM world description of the scenario, as a YAML-ready dict."""
    obstacles = []
    for shape, x, y, params in OBSTACLES:
        if shape == "circle":
            obstacles.append(
                {
                    "shape": {"name": "circle", "radius": float(params)},
                    "state": [x, y, 0.0],
                    "static": True,
                }
            )
        else:
            length, width, theta = params
            obstacles.append(
                {
                    "shape": {"name": "rectangle", "length": length, "width": width},
                    "state": [x, y, theta],
                    "static": True,
                }
            )
    return {
        "world": {
            "height": WORLD_SIZE,
            "width": WORLD_SIZE,
            "offset": [0.0, 0.0],
            "step_time": STEP_TIME,
            "sample_time": STEP_TIME,
            "collision_mode": "stop",
            "control_mode": "auto",
        },
        "robot": [
            {
                "kinematics": {"name": "diff"},
                "shape": {"name": "circle", "radius": ROBOT_RADIUS},
                "state": list(ROBOT_START),
                "goal": [ROBOT_GOAL[0], ROBOT_GOAL[1], 0.0],
                "goal_threshold": GOAL_THRESHOLD,
                "vel_min": [-V_MAX, -W_MAX],
                "vel_max": [V_MAX, W_MAX],
                "sensors": [
                    {
                        "name": "lidar2d",
                        "range_min": 0.0,
                        "range_max": RANGE_MAX,
                        "angle_range": FOV,
                        "number": BEAMS,
                        "noise": False,
                    }
                ],
            }
        ],
        "obstacle": obstacles,
    }


def _make_env(tmpdir: str, seed: int) -> Any:
    import yaml  # noqa: PLC0415  (a dependency of irsim)

    irsim = _import_irsim()
    path = os.path.join(tmpdir, "irsim_peer_scenario.yaml")
    with open(path, "w") as fh:
        yaml.safe_dump(scenario_config(), fh, sort_keys=False)
    with contextlib.redirect_stdout(io.StringIO()):
        return irsim.make(path, headless=True, log_level="ERROR", seed=seed)


def _commands(rng: np.random.Generator, n: int) -> list[np.ndarray]:
    v = rng.uniform(0.0, V_MAX, n)
    w = rng.uniform(-W_MAX, W_MAX, n)
    return [np.array([[v[i]], [w[i]]]) for i in range(n)]


def _needs_reset(robot: Any, episode_steps: int) -> bool:
    if robot.collision or robot.arrive or episode_steps >= EPISODE_STEPS:
        return True
    x = robot.state[0, 0]
    y = robot.state[1, 0]
    return not (0.0 <= x <= WORLD_SIZE and 0.0 <= y <= WORLD_SIZE)


def _run(env: Any, cmds: list[np.ndarray]) -> tuple[int, float]:
    """Step through ``cmds`` with the reset policy; return (resets, checksum)."""
    robot = env.robot
    env.reset()
    episode = 0
    resets = 0
    checksum = 0.0
    for cmd in cmds:
        env.step(cmd)
        checksum += env.get_lidar_scan()["ranges"][BEAMS // 2]
        episode += 1
        if _needs_reset(robot, episode):
            env.reset()
            episode = 0
            resets += 1
    return resets, checksum


def reference_scan(x: float, y: float, theta: float) -> np.ndarray:
    """Exact ranges of the scenario's LiDAR at pose (x, y, theta).

    Independent of IR-SIM (true disks, rectangles as four segments), used to
    check IR-SIM's scan and usable as a test oracle by the mirror benchmark.
    """
    ang = theta + np.linspace(-FOV / 2, FOV / 2, BEAMS)
    d = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    o = np.array([x, y])
    best = np.full(BEAMS, np.inf)
    for shape, cx, cy, params in OBSTACLES:
        c = np.array([cx, cy])
        if shape == "circle":
            r = float(params)
            oc = o - c
            b = d @ oc
            disc = b * b - (oc @ oc - r * r)
            ok = disc >= 0
            s = np.sqrt(np.where(ok, disc, 0.0))
            t1 = -b - s
            t2 = -b + s
            t = np.where(t1 > 0, t1, t2)
            best = np.where(ok & (t > 0), np.minimum(best, t), best)
        else:
            length, width, rot = params
            cr, sr = math.cos(rot), math.sin(rot)
            local = [
                (-length / 2, -width / 2),
                (length / 2, -width / 2),
                (length / 2, width / 2),
                (-length / 2, width / 2),
            ]
            pts = [c + np.array([cr * px - sr * py, sr * px + cr * py]) for px, py in local]
            for k in range(4):
                a, bpt = pts[k], pts[(k + 1) % 4]
                e = bpt - a
                denom = d[:, 0] * (-e[1]) - d[:, 1] * (-e[0])
                ao = a - o
                with np.errstate(divide="ignore", invalid="ignore"):
                    t = (ao[0] * (-e[1]) - ao[1] * (-e[0])) / denom
                    u = (d[:, 0] * ao[1] - d[:, 1] * ao[0]) / denom
                hit = (denom != 0) & (t > 0) & (u >= 0) & (u <= 1)
                best = np.where(hit, np.minimum(best, t), best)
    return np.minimum(best, RANGE_MAX)


def _verify_scan(env: Any, cmds: list[np.ndarray]) -> None:
    """Check the scan is recomputed every step and matches the reference."""
    robot = env.robot
    env.reset()
    episode = 0
    changed = moved = 0
    close_beams = total_beams = 0
    prev = env.get_lidar_scan()["ranges"].copy()
    for cmd in cmds:
        env.step(cmd)
        scan = env.get_lidar_scan()["ranges"].copy()
        if not robot.stop_flag and float(cmd[0, 0]) > 1e-3:
            moved += 1
            changed += int(not np.array_equal(scan, prev))
        x, y, th = (float(v) for v in robot.state[:3, 0])
        ref = reference_scan(x, y, th)
        close_beams += int(np.count_nonzero(np.abs(scan - ref) < 1e-2))
        total_beams += BEAMS
        prev = scan
        episode += 1
        if _needs_reset(robot, episode):
            env.reset()
            episode = 0
            prev = env.get_lidar_scan()["ranges"].copy()
    if moved == 0 or changed < 0.9 * moved:
        raise RuntimeError(f"irsim scan not updated per step ({changed}/{moved})")
    if close_beams < 0.98 * total_beams:
        raise RuntimeError(f"irsim scan disagrees with reference ({close_beams}/{total_beams} beams)")


def irsim_steps_per_s(n_steps: int = 2000, repeats: int = 3, seed: int = 0) -> float | None:
    """Median IR-SIM steps/s on the scenario in the module docstring.

    Returns None if ``irsim`` cannot be imported.
    """
    if not irsim_available():
        return None
    rng = np.random.default_rng(seed)
    check_cmds = _commands(rng, VERIFY_STEPS)
    warm_cmds = _commands(rng, WARMUP_STEPS)
    cmds = _commands(rng, n_steps)
    rates = []
    with tempfile.TemporaryDirectory() as tmpdir:
        env = _make_env(tmpdir, seed)
        with contextlib.redirect_stdout(io.StringIO()):
            _verify_scan(env, check_cmds)
            _run(env, warm_cmds)
            for _ in range(repeats):
                t0 = time.perf_counter()
                _run(env, cmds)
                rates.append(n_steps / (time.perf_counter() - t0))
    return float(statistics.median(rates))


def main(argv: list[str] | None = None) -> int:
    import argparse  # noqa: PLC0415

    parser = argparse.ArgumentParser(description="Time IR-SIM on the peer scenario.")
    parser.add_argument("--n-steps", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    rate = irsim_steps_per_s(n_steps=args.n_steps, repeats=args.repeats, seed=args.seed)
    print(
        json.dumps(
            {
                "irsim_steps_per_s": None if rate is None else round(rate, 1),
                "n_steps": args.n_steps,
                "beams": BEAMS,
                "obstacles": len(OBSTACLES),
                "version": irsim_version(),
            }
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
