"""BARN benchmark (Perille et al. 2020, as run by the BARN Challenge): every world of a BARN folder driven by
the navigation stack under the official rules.

Rules (``<data>/barn/README.txt``): Clearpath Jackal (``PRESETS["jackal"]``: 0.508 x 0.430 m rectangle,
up to 2 m/s), a 270° planar LiDAR (720 beams, 10 m; the Hokuyo UST-10LX's mount offset (-0.065, 0) on the
base, at :data:`LIDAR_HEIGHT` so it sees the 1 m cylinders), start (-2.25, 3.0, yaw 1.57), goal
(-2.25, 13.0). A trial succeeds when the robot gets within 1 m of the goal; any contact of the footprint
with a cylinder ends it as a collision; 100 s of simulated time end it as a timeout (so does any other way
of not arriving: no plan, recoveries exhausted). The score of a trial is::

    score = 1[success] * optimal_time / clip(time, 2 * optimal_time, 8 * optimal_time)
    optimal_time = reference_length / 2.0

with ``reference_length`` the organisers' path (``path_files/path_N.npy``) from start to goal
(:func:`~lidarnav.world.importers.barn_reference_length`), so a trial scores at most 0.5.

The world's side and bottom cylinder walls close the field (x in [-4.5, 0], y >= 0) except towards the
goal, so planning runs on the scene bounds as they are.

Settings (:data:`BARN_NAV`, :data:`BARN_DWA`; measured over all 250 worlds): DWA checks the Jackal's
bounding circle (0.333 m) with no extra padding, and the global costmap keeps the robot centre that far
from obstacles (``plan_radius``), so every global path is one the controller can drive (with the
inscribed 0.215 m the planner picks gaps the circle cannot pass and the robot spins in front of them; a
padding of 0.01-0.02 m leaves it stuck in the narrowest worlds). The local goal lies 3 m ahead with a
1.2 s rollout (a lookahead shorter than ``max_vel_x * sim_time`` caps the speed, since arcs overshooting
the local goal lose progress). When no arc is admissible the robot brakes straight (``recovery_behavior
"stop"``) instead of turning while it slows, which swung the rectangle's corners into cylinders. 1.2 m/s
is enough: nearly every run is then within 2x the optimal time, the score's cap; faster costs more
near-misses than it gains.

Conditions (the JSON says which were used: ``"map"``, ``"localization"``, ``"realism"``). By default the
robot is judged as a real one lives: its global costmap is built from its own scans only (``map="sensed"``),
its pose is wheel odometry + scan matching (``localization="scan_matching"``), the simulator's realism
layer is on (command latency and jitter, scan delay, motor lag, skid-steer slip, odometry noise;
:mod:`lidarnav.sim.realism`) and the LiDAR is the UST-10LX of the datasheet (720 beams over 270°,
0.1–30 m, σ = 0.02 m). Success and collision are judged on the true pose and the swept footprint. As the
official ``run.py``, a trial ends when the true pose enters the goal circle, and its time counts from
the moment the robot has moved 0.1 m from the start. ``privileged_map=True`` plans on the true world's
costmap, ``ideal=True`` removes the realism layer and uses the ground-truth pose and the old 10 m,
σ = 0.01 m scanner (the conditions of the first BARN figures, for comparison).

This is a kinematic 2.5D simulator, not Gazebo: the figures are not directly comparable to the published
Gazebo results (no wheel–ground contact dynamics, no physics of the cylinders).

``run_barn(barn_dir)`` returns ``{"worlds", "trials", "success", "collision", "timeout", "mean_score", ...,
"records": [...]}``; trials run in ``workers`` processes, each trial seeded from (seed, world, trial) only,
so the figures do not depend on the number of workers. From the shell: ``lidarnav eval barn BARN_DIR``.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re
import time
from collections.abc import Iterable
from dataclasses import fields
from pathlib import Path

import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.eval.stats import wilson_interval, world_bootstrap
from lidarnav.fileio import atomic_write_text
from lidarnav.robot import PRESETS
from lidarnav.sim.realism import LIDAR_DATASHEETS
from lidarnav.world.importers import (
    BARN_GOAL,
    BARN_GOAL_TOLERANCE,
    BARN_START,
    BARN_START_YAW,
    barn_reference_length,
    load_barn_path,
    load_barn_world,
)

__all__ = [
    "BARN_DWA",
    "BARN_NAV",
    "barn_config",
    "barn_score",
    "find_barn_worlds",
    "parse_world_spec",
    "run_barn",
    "run_barn_trial",
    "summarize",
    "trial_seed",
    "write_results",
]

ROBOT = "jackal"
TIME_LIMIT = 100.0  # s
REFERENCE_SPEED = 2.0  # m/s: optimal_time = reference length / this
LIDAR_FOV = math.radians(270.0)
LIDAR_RANGE = 10.0
LIDAR_BEAMS = 720
LIDAR_HEIGHT = 0.2  # m: the UST-10LX sits on the Jackal's top plate; any planar height below 1 m sees the cylinders

# Navigator settings for BARN (NavigatorConfig fields); ``run_barn(..., **overrides)`` replaces any of them.
BARN_NAV: dict = {
    "planner": "astar",
    "xy_goal_tolerance": BARN_GOAL_TOLERANCE,
    "stopped_goal_check": False,  # BARN counts a trial as done on entering the 1 m circle, moving or not
    "time_limit": TIME_LIMIT,
    "lidar_beams": LIDAR_BEAMS,
    "lidar_fov": LIDAR_FOV,
    "lidar_range": LIDAR_RANGE,
    "lidar_height": LIDAR_HEIGHT,
    # DWA checks a circle: plan only through gaps that circle (the Jackal's bounding circle) passes
    "plan_radius": PRESETS[ROBOT].bounding_radius,
    "end_on_true_goal": True,  # run.py watches the true pose: entering the circle ends the trial
    "motion_start_distance": 0.1,  # run.py starts the clock after 0.1 m of motion
}

# The real conditions (default) and the old ideal ones (``ideal=True``); the scanner is Jackal's UST-10LX.
_UST = LIDAR_DATASHEETS["ust-10lx"]
BARN_REAL: dict = {
    "map": "sensed",
    "localization": "scan_matching",
    "realism": True,
    "lidar_beams": _UST["n_beams"],
    "lidar_fov": _UST["fov"],
    "lidar_range": _UST["max_range"],
    "lidar_min_range": _UST["min_range"],
    "lidar_noise": _UST["noise_std"],
    # a running median over 5 beams (1.9°) before mapping, localisation and DWA: with σ = 0.02 m the raw scan
    # closed the narrowest gaps (chosen on every 10th shipped world, seed 0: success 0.88 -> 0.98 over 50
    # trials; a 0.15 m cylinder spans fewer than 3 beams, and so vanishes, only beyond ~9 m)
    "scan_median": 5,
}
BARN_IDEAL: dict = {"localization": "ground_truth", "realism": False}

# DWA parameters for BARN, merged under ``controller_params`` when the controller is "dwa".
BARN_DWA: dict = {
    "max_vel_x": 1.2,
    "lookahead_distance": 3.0,
    "sim_time": 1.2,
    "footprint_padding": 0.0,
    "recovery_behavior": "stop",
}

RECORD_FIELDS = (
    "world",
    "trial",
    "seed",
    "success",
    "collision",
    "timeout",
    "reason",
    "time_s",
    "score",
    "optimal_time_s",
    "reference_length_m",
    "path_length_m",
    "goal_error_m",
    "recoveries",
    "estimate_error_m",
    "wall_s",
)


# ---------------------------------------------------------------------------------------------------------
# rules
# ---------------------------------------------------------------------------------------------------------
def barn_score(success: bool, time_s: float, reference_length: float, speed: float = REFERENCE_SPEED) -> float:
    """The BARN Challenge score of one trial: ``1[success] * ot / clip(time, 2 ot, 8 ot)``, ot the
    optimal time ``reference_length / speed``; 0 for a failure, at most 0.5."""
    if not success:
        return 0.0
    if not (math.isfinite(reference_length) and reference_length > 0 and speed > 0):
        raise ConfigError(f"reference length and speed must be > 0, got {reference_length!r}, {speed!r}")
    if not (math.isfinite(time_s) and time_s >= 0):
        raise ConfigError(f"trial time must be finite and >= 0, got {time_s!r}")
    ot = reference_length / speed
    return float(ot / min(max(time_s, 2.0 * ot), 8.0 * ot))


def parse_world_spec(spec: str | Iterable[int] | None) -> set[int] | None:
    """World numbers from "0-49", "1,5,10-20" or an iterable of ints; None (or "" / "all") means all."""
    if spec is None:
        return None
    if not isinstance(spec, str):
        try:
            return {int(v) for v in spec}
        except (TypeError, ValueError) as e:
            raise ConfigError(f"worlds must be integers, got {spec!r}") from e
    s = spec.strip().lower()
    if s in ("", "all"):
        return None
    out: set[int] = set()
    for part in s.split(","):
        part = part.strip()
        m = re.fullmatch(r"(\d+)(?:\s*-\s*(\d+))?", part)
        if not m:
            raise ConfigError(f"bad world spec {part!r} in {spec!r} (expected N or A-B, comma separated)")
        a = int(m.group(1))
        b = int(m.group(2)) if m.group(2) is not None else a
        if b < a:
            raise ConfigError(f"bad world range {part!r}: end before start")
        out.update(range(a, b + 1))
    return out


def find_barn_worlds(barn_dir, worlds: str | Iterable[int] | None = None) -> list[tuple[int, Path, Path]]:
    """(number, world file, path file) of every ``worlds/world_N.world(.gz)`` under ``barn_dir`` that has a
    ``path_files/path_N.npy``, sorted by N, restricted to ``worlds`` (see :func:`parse_world_spec`)."""
    root = Path(barn_dir)
    wdir, pdir = root / "worlds", root / "path_files"
    if not wdir.is_dir():
        raise ConfigError(f"no BARN worlds folder: {wdir}")
    wanted = parse_world_spec(worlds)
    found: dict[int, Path] = {}
    for f in wdir.iterdir():
        m = re.fullmatch(r"world_(\d+)\.world(\.gz)?", f.name)
        if m and (int(m.group(1)) not in found or f.name.endswith(".gz")):
            found[int(m.group(1))] = f
    out = []
    for n in sorted(found):
        if wanted is not None and n not in wanted:
            continue
        p = pdir / f"path_{n}.npy"
        if not p.is_file():
            raise ConfigError(f"world {n}: no reference path {p}")
        out.append((n, found[n], p))
    if not out:
        raise ConfigError(f"no BARN worlds{'' if wanted is None else ' matching ' + repr(worlds)} in {wdir}")
    return out


def barn_config(controller: str = "dwa", privileged_map: bool = False, ideal: bool = False, **overrides):
    """The NavigatorConfig of a BARN trial: :data:`BARN_NAV` + the real conditions :data:`BARN_REAL` (or the
    ideal ones, ``ideal``; the true map, ``privileged_map``), :data:`BARN_DWA` for DWA, and ``overrides``
    (NavigatorConfig fields) on top; ``controller_params`` are merged, not replaced."""
    from lidarnav.navigation.navigator import NavigatorConfig

    names = {f.name for f in fields(NavigatorConfig)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise ConfigError(f"unknown navigator setting(s) {unknown}; known: {sorted(names)}")
    params = dict(BARN_DWA) if controller == "dwa" else {}
    params.update(overrides.pop("controller_params", None) or {})
    cond = {**BARN_NAV, **BARN_REAL}
    if ideal:
        cond = {**BARN_NAV, **BARN_IDEAL}
    if privileged_map:
        cond["map"] = "true"
    kw = {**cond, **overrides, "controller": controller, "controller_params": params}
    return NavigatorConfig(**kw)


def trial_seed(seed: int, world: int, trial: int) -> int:
    """The seed of one trial: a function of (seed, world, trial) only."""
    return int(np.random.SeedSequence([int(seed), int(world), int(trial)]).generate_state(1)[0] & 0x7FFFFFFF)


# ---------------------------------------------------------------------------------------------------------
# running
# ---------------------------------------------------------------------------------------------------------
def run_barn_trial(
    world: int,
    world_file,
    path_file,
    controller: str = "dwa",
    trial: int = 0,
    seed: int = 0,
    privileged_map: bool = False,
    ideal: bool = False,
    **overrides,
) -> dict:
    """One BARN trial; a record with the fields of :data:`RECORD_FIELDS`."""
    from lidarnav.navigation.navigator import Navigator
    from lidarnav.planning.base import Goal

    t0 = time.perf_counter()
    cfg = barn_config(controller, privileged_map, ideal, **overrides)
    ref = barn_reference_length(load_barn_path(path_file))
    scene = load_barn_world(world_file)
    s = trial_seed(seed, world, trial)
    nav = Navigator(scene, ROBOT, cfg, seed=s)
    goal = Goal(BARN_GOAL[0], BARN_GOAL[1], None, xy_tolerance=BARN_GOAL_TOLERANCE)
    res = nav.run((BARN_START[0], BARN_START[1], BARN_START_YAW), goal)
    # the rules: the true pose within 1 m of the goal, no contact, within the time limit; the clock starts
    # once the robot has moved 0.1 m
    success = bool(res.success and not res.collided and res.time_s <= TIME_LIMIT + 1e-9)
    success = success and res.goal_error_m <= BARN_GOAL_TOLERANCE + 1e-9  # the true final position
    collision = bool(res.collided)
    t_trial = max(0.0, float(res.time_s) - float(res.motion_start_s))
    return {
        "world": int(world),
        "trial": int(trial),
        "seed": s,
        "success": success,
        "collision": collision,
        "timeout": not success and not collision,
        "reason": res.reason,
        "time_s": round(t_trial, 3),
        "sim_time_s": round(float(res.time_s), 3),
        "score": round(barn_score(success, t_trial, ref), 6),
        "optimal_time_s": round(ref / REFERENCE_SPEED, 4),
        "reference_length_m": round(ref, 4),
        "path_length_m": round(float(res.path_length_m), 4),
        "goal_error_m": round(float(res.goal_error_m), 4),
        "recoveries": int(res.recoveries),
        "estimate_error_m": round(float(res.estimate_error_m), 4),
        "wall_s": round(time.perf_counter() - t0, 3),
    }


def run_barn_task(spec: dict) -> dict:
    """One trial as a task of :mod:`lidarnav.eval.runner` (local processes or Ray): the spec names the world and
    path files, the controller, the trial, the seed, the conditions and the navigator overrides."""
    return run_barn_trial(int(spec["world"]), spec["world_file"], spec["path_file"], spec["controller"],
                          int(spec["trial"]), int(spec["seed"]), bool(spec["privileged_map"]), bool(spec["ideal"]),
                          **dict(spec["overrides"]))


def summarize(records: list[dict]) -> dict:
    """Aggregates of trial records: counts, the success / collision / timeout fractions, the mean score."""
    n = len(records)

    def frac(key: str) -> float:
        return round(sum(bool(r[key]) for r in records) / n, 4) if n else 0.0

    ok = [r["time_s"] for r in records if r["success"]]
    ks = sum(bool(r["success"]) for r in records)
    kc = sum(bool(r["collision"]) for r in records)
    return {
        "worlds": len({r["world"] for r in records}),
        "trials": n,
        "success": frac("success"),
        "collision": frac("collision"),
        "timeout": frac("timeout"),
        "mean_score": round(float(np.mean([r["score"] for r in records])), 4) if n else 0.0,
        "mean_time_success_s": round(float(np.mean(ok)), 3) if ok else None,
        # 95 % intervals: Wilson over trials for the rates; mean score and success by resampling worlds
        "success_ci": [round(v, 4) for v in wilson_interval(ks, n)],
        "collision_ci": [round(v, 4) for v in wilson_interval(kc, n)],
        "success_ci_worlds": [round(v, 4) for v in world_bootstrap(records, "success")] if n else [0.0, 0.0],
        "mean_score_ci": [round(v, 4) for v in world_bootstrap(records, "score")] if n else [0.0, 0.0],
    }


def run_barn(
    barn_dir,
    controller: str = "dwa",
    trials: int = 1,
    worlds: str | Iterable[int] | None = None,
    seed: int = 0,
    workers: int = 1,
    out=None,
    progress=None,
    privileged_map: bool = False,
    ideal: bool = False,
    backend: str = "local",
    ray_address: str | None = None,
    bar: bool = False,
    **nav_overrides,
) -> dict:
    """Run ``trials`` trials of every BARN world in ``barn_dir/worlds`` (restricted to ``worlds``, e.g.
    "0-49") with ``controller``; ``nav_overrides`` are NavigatorConfig settings over :func:`barn_config`'s.

    Returns the :func:`summarize` aggregates plus ``controller``, ``seed``, ``wall_s``, ``settings`` and the
    per-trial ``records`` (sorted by world, then trial). ``out`` (.json or .csv) gets the results written
    atomically; while the trials run, each finished record goes to ``out.partial.jsonl``
    (:mod:`lidarnav.eval.records`), so a killed run rerun with the same arguments does only the trials not
    recorded there (a sidecar of other arguments is refused); it is removed once ``out`` is written.
    ``progress(record, done, total)`` is called after each trial. Each trial is one task of
    :func:`lidarnav.eval.runner.run_tasks`: ``backend`` "local" (``workers`` spawned processes) or "ray"
    (``ray_address`` a cluster, else a local Ray of ``workers`` CPUs), the same records either way; ``bar``: the
    runner's progress bar with ETA on stderr."""
    if not (isinstance(trials, int) and trials >= 1):
        raise ConfigError(f"trials must be an integer >= 1, got {trials!r}")
    if not (isinstance(workers, int) and workers >= 1):
        raise ConfigError(f"workers must be an integer >= 1, got {workers!r}")
    from lidarnav.planning.base import make_controller

    cfg = barn_config(controller, privileged_map, ideal, **dict(nav_overrides))  # refuse bad settings first
    make_controller(controller, robot=ROBOT, **cfg.controller_params)
    found = find_barn_worlds(barn_dir, worlds)
    from lidarnav.eval.runner import run_tasks

    tasks = [
        {"key": f"{n}/{k}", "world": n, "world_file": str(wf), "path_file": str(pf), "controller": controller,
         "trial": k, "seed": seed, "privileged_map": privileged_map, "ideal": ideal,
         "overrides": dict(nav_overrides)}
        for n, wf, pf in found
        for k in range(trials)
    ]
    t0 = time.perf_counter()
    record_file = header = None
    if out is not None:
        from lidarnav.eval.records import partial_path

        header = {
            "evaluation": "barn",
            "controller": controller,
            "trials": trials,
            "worlds": [n for n, _, _ in found],
            "seed": seed,
            "privileged_map": privileged_map,
            "ideal": ideal,
            "navigator": dict(cfg.__dict__),
        }
        record_file = partial_path(out)
    workers = min(workers, os.cpu_count() or 1) if backend == "local" else workers
    recs = run_tasks(tasks, run_barn_task, backend=backend, workers=workers, ray_address=ray_address,
                     record_file=record_file, header=header, progress=bar, desc="BARN trials",
                     on_record=progress)
    records = list(recs)  # each with the runner's ``task`` (its key) and ``task_sha256``
    records.sort(key=lambda r: (r["world"], r["trial"]))
    result = {
        **summarize(records),
        "controller": controller,
        "seed": seed,
        "map": cfg.map,
        "localization": cfg.localization,
        "realism": bool(cfg.realism),
        "backend": backend if backend == "local" else f"ray ({ray_address or 'local'})",
        "simulator": "lidarnav kinematic 2.5D simulator (not Gazebo: not directly comparable to Gazebo results)",
        "wall_s": round(time.perf_counter() - t0, 2),
        "settings": {
            "robot": ROBOT,
            "navigator": {k: v for k, v in cfg.__dict__.items()},
        },
        "records": records,
    }
    if out is not None:
        from lidarnav.eval.records import discard, partial_path

        write_results(out, result)
        discard(partial_path(out))  # the results are in place: a later run evaluates afresh
    return result


def write_results(path, result: dict) -> Path:
    """Write ``result`` atomically: the per-trial records as CSV for a .csv path, else everything as JSON."""
    path = Path(path)
    if path.suffix.lower() == ".csv":
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=list(RECORD_FIELDS), extrasaction="ignore", lineterminator="\n")
        w.writeheader()
        for r in result["records"]:
            w.writerow(r)
        return atomic_write_text(path, buf.getvalue())
    return atomic_write_text(path, json.dumps(result, indent=1, default=_json_default) + "\n")


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, tuple | set):
        return list(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
