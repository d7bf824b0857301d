"""A suite that *is* paper 004's obstacle benchmark: ``evaluation: obstacles`` runs ``lidarnav eval obstacles``.

    name: fig12_s7000
    evaluation: obstacles
    controllers: [3d, 2d]          # the sensor the navigator perceives obstacles with (3D pipeline, or a 2D LiDAR)
    scenes: [static, dynamic]      # floor-level obstacles only, or also walking people and forklifts
    episodes: 200                  # world seeds seed .. seed + episodes - 1
    seed: 7000
    safety: false                  # the collision monitor
    lanes: clear_of_goal           # forklift lanes (eval obstacles --forklift-lanes-anywhere: anywhere)

Each sensor × scene is ``eval obstacles``'s episodes and records, kept in ``OUT/obstacles_SENSOR_SCENE.jsonl`` (the
command's ``--records`` file; a rerun reads its finished episodes); the suite adds one Parquet row per episode
(``kind`` obstacles, ``controller`` the sensor, ``fault`` the scene), the summary and the report.
"""

from __future__ import annotations

import time
from pathlib import Path

from lidarnav.errors import ConfigError

OBSTACLES_KEYS = ("name", "evaluation", "controllers", "scenes", "episodes", "seed", "safety", "lanes",
                  "learning_curves")
SCENES = ("static", "dynamic")


def parse_obstacles_suite(data: dict, source: str = "", base_dir: Path | None = None):
    """Validate an ``evaluation: obstacles`` suite mapping; returns a :class:`~lidarnav.eval.suite.Suite`."""
    from lidarnav.eval.obstacles import LANES, SENSORS
    from lidarnav.eval.suite import Suite, SuiteController, _int, _names, _where, learning_curve_paths

    w = _where(source)
    bad = sorted(set(map(str, data)) - set(OBSTACLES_KEYS))
    if bad:
        raise ConfigError(f"{w}unknown key(s) {', '.join(bad)} for evaluation: obstacles; known: "
                          f"{', '.join(OBSTACLES_KEYS)}")
    sensors = _names(data.get("controllers", list(SENSORS)), "controllers", source)
    unknown = [s for s in sensors if s not in SENSORS]
    if unknown:
        raise ConfigError(f"{w}controllers: {', '.join(unknown)}: eval obstacles's sensors are {', '.join(SENSORS)}")
    scenes = _names(data.get("scenes", ["static"]), "scenes", source)
    unknown = [s for s in scenes if s not in SCENES]
    if unknown:
        raise ConfigError(f"{w}scenes: {', '.join(unknown)}; known: {', '.join(SCENES)}")
    safety = data.get("safety", False)
    if not isinstance(safety, bool):
        raise ConfigError(f"{w}safety: expected true or false, got {safety!r}")
    lanes = data.get("lanes", "clear_of_goal")
    if lanes not in LANES:
        raise ConfigError(f"{w}lanes: expected one of {', '.join(LANES)}, got {lanes!r}")
    name = data.get("name") or (Path(source).stem if source else "obstacles")
    if not isinstance(name, str):
        raise ConfigError(f"{w}name: expected a string, got {name!r}")
    return Suite(
        name=name, kinds=("obstacles",), seeds=(), controllers=tuple(SuiteController(s, "classic", None, "dwa")
                                                                     for s in sensors),
        faults=tuple(scenes), episodes_per_cell=_int(data.get("episodes", 20), "episodes", source, 1),
        episode_seed=0, safety=safety, config={"lanes": lanes, "safety": safety},
        learning_curves=tuple(learning_curve_paths(data.get("learning_curves"), source, base_dir)), source=source,
        evaluation="obstacles", seed=_int(data.get("seed", 0), "seed", source, 0),
    )


def obstacles_scene(suite, world_seed: int, dynamic: bool = False):
    """The world of one episode (for the report's pictures)."""
    from lidarnav.eval.obstacles import make_episode

    return make_episode(int(world_seed), dynamic, lanes=suite.config.get("lanes", "clear_of_goal"))[0]


def episode_records(recs: list[dict], sensor: str, scene: str, seed: int, lanes: str = "clear_of_goal") -> list[dict]:
    """``eval obstacles`` records as the suite's episode records (start and goal from the episode's own draw)."""
    from lidarnav.eval.obstacles import make_episode

    out = []
    for r in recs:
        _, start, goal, _, _ = make_episode(int(r["world_seed"]), scene == "dynamic", lanes=lanes)
        out.append({**r, "cell": f"obstacles/{sensor}/{scene}", "kind": "obstacles",
                    "episode": int(r["world_seed"]) - seed, "controller": sensor, "fault": scene,
                    "distance_m": float(r.get("route_m", float("nan"))), "start": list(start),
                    "goal": [float(goal[0]), float(goal[1]), 0.0]})
    return out


def run_obstacles_suite(suite, out, backend: str = "local", workers: int | None = None,
                        ray_address: str | None = None, fresh: bool = False, progress: bool = True,
                        command: str = "") -> dict:
    """Every sensor × scene of the suite through ``eval obstacles`` (records kept in ``out``), then the suite's
    Parquet rows, summary and report."""
    import os

    from lidarnav.eval.obstacles import evaluate
    from lidarnav.eval.records import discard
    from lidarnav.eval.suite import _rates, finish_suite, finished_tasks

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if workers is None:
        workers = (os.cpu_count() or 1) if backend == "ray" else 1
    wall0 = time.perf_counter()
    records, resumed, ran = [], 0, 0
    for c in suite.controllers:
        for scene in suite.faults:
            path = out / f"obstacles_{c.name}_{scene}.jsonl"
            if fresh:
                discard(path)
            before = finished_tasks(path)
            _, recs = evaluate(c.name, suite.episodes_per_cell, suite.seed, scene == "dynamic", workers, path,
                               progress, suite.safety, backend, ray_address, suite.config["lanes"])
            k = sum(1 for r in recs if r.get("task") in before)
            resumed, ran = resumed + k, ran + len(recs) - k
            records += episode_records(recs, c.name, scene, suite.seed, suite.config["lanes"])
    per_group = [{"controller": c.name, "fault": f, **_rates([r for r in records if r["controller"] == c.name
                                                               and r["fault"] == f])}
                 for c in suite.controllers for f in suite.faults]
    per_cell = [{"cell": f"obstacles/{g['controller']}/{g['fault']}", "kind": "obstacles", "world_seed": None, **g}
                for g in per_group]
    return finish_suite(suite, out, records, {"per_cell": per_cell, "per_group": per_group}, skipped=[],
                        resumed=resumed, ran=ran, wall0=wall0, backend=backend, workers=workers,
                        ray_address=ray_address, command=command, records_path=out)
