"""A suite that *is* paper 002's closed-loop laps: ``evaluation: fusion-laps`` runs ``lidarnav eval fusion-laps``.

    name: fusion_laps
    evaluation: fusion-laps
    controllers: [expert, fusion-gated-dropout]   # "expert" (the demonstrator), a shipped fusion model or a model.pt
    faults: [clean, camera_off, lidar_off]        # corruption conditions (lidarnav.learning.fusion.corrupt)
    laps: 20                                      # unseen test floors of seed, alternating directions
    seed: 1

Each model × condition is ``eval fusion-laps``'s laps and records, kept in ``OUT/laps_MODEL_CONDITION.jsonl`` (a
rerun reads its finished laps); the suite adds one Parquet row per lap (``kind`` corridor_loop; outcome success =
lap completed, collision, stopped = no progress for 30 s, timeout), per model × condition the mean wall-distance
spread (``wall_std_left_m`` / ``_right_m``, Tables 5-6), the summary and the report.
"""

from __future__ import annotations

import math
import re
import time
from pathlib import Path

from lidarnav.errors import CheckpointError, ConfigError

FUSION_KEYS = ("name", "evaluation", "controllers", "faults", "laps", "seed", "learning_curves")


def parse_fusion_suite(data: dict, source: str = "", base_dir: Path | None = None):
    """Validate an ``evaluation: fusion-laps`` suite mapping; returns a :class:`~lidarnav.eval.suite.Suite`."""
    from lidarnav.eval.suite import Suite, SuiteController, _int, _names, _where, learning_curve_paths
    from lidarnav.learning.fusion import corrupt
    from lidarnav.learning.fusion.controller import resolve_fusion_weights

    w = _where(source)
    bad = sorted(set(map(str, data)) - set(FUSION_KEYS))
    if bad:
        raise ConfigError(f"{w}unknown key(s) {', '.join(bad)} for evaluation: fusion-laps; known: "
                          f"{', '.join(FUSION_KEYS)}")
    models = _names(data.get("controllers", ["fusion-gated-dropout"]), "controllers", source)
    controllers = []
    for m in models:
        if m != "expert":
            try:
                resolve_fusion_weights(m)
            except (CheckpointError, ConfigError) as e:
                raise ConfigError(f"{w}controllers: {m}: {e}") from None
        controllers.append(SuiteController(m, "fusion", None if m == "expert" else m, None))
    conditions = _names(data.get("faults", ["clean"]), "faults", source)
    for c in conditions:
        try:
            corrupt.condition(c)
        except ConfigError as e:
            raise ConfigError(f"{w}faults: {e}") from None
    name = data.get("name") or (Path(source).stem if source else "fusion_laps")
    if not isinstance(name, str):
        raise ConfigError(f"{w}name: expected a string, got {name!r}")
    return Suite(
        name=name, kinds=("corridor_loop",), seeds=(), controllers=tuple(controllers), faults=tuple(conditions),
        episodes_per_cell=_int(data.get("laps", 10), "laps", source, 1), episode_seed=0, safety=False,
        config={"success_radius": 0.0},
        learning_curves=tuple(learning_curve_paths(data.get("learning_curves"), source, base_dir)), source=source,
        evaluation="fusion-laps", seed=_int(data.get("seed", 0), "seed", source, 0),
    )


def fusion_scene(world_seed: int):
    """The unseen test floor of a lap (for the report's pictures)."""
    from lidarnav.learning.fusion.data import world_params
    from lidarnav.world.generators import generate

    return generate("corridor_loop", int(world_seed), **world_params("test"))


def _outcome(r: dict) -> str:
    if r.get("completed"):
        return "success"
    if r.get("collided"):
        return "collision"
    return "stopped" if r.get("stalled") else "timeout"


def lap_records(recs: list[dict], model: str, condition: str) -> list[dict]:
    """``eval fusion-laps`` records as the suite's episode records (start = goal = the lap's start on the loop)."""
    out = []
    starts: dict[int, list] = {}
    for r in recs:
        ws = int(r["world_seed"])
        if ws not in starts:
            p = fusion_scene(ws).meta["loop"][0]
            starts[ws] = [float(p[0]), float(p[1]), 0.0]
        lap = int(str(r.get("task", "0")).rsplit("/", 1)[-1]) if r.get("task") else 0
        out.append({**r, "cell": f"corridor_loop/{model}/{condition}", "kind": "corridor_loop", "episode": lap,
                    "controller": model, "fault": condition, "outcome": _outcome(r), "reason": _outcome(r),
                    "path_length_m": math.nan, "distance_m": math.nan, "goal_error_m": math.nan,
                    "start": starts[ws], "goal": starts[ws]})
    return out


def _file_name(model: str, condition: str) -> str:
    return f"laps_{re.sub(r'[^A-Za-z0-9_.-]+', '_', Path(model).stem if model.endswith('.pt') else model)}_" \
           f"{condition}.jsonl"


def run_fusion_suite(suite, out, backend: str = "local", workers: int | None = None, ray_address: str | None = None,
                     fresh: bool = False, progress: bool = True, command: str = "") -> dict:
    """Every model × condition through ``eval fusion-laps`` (records kept in ``out``), then the suite's Parquet
    rows, summary and report."""
    import os

    import numpy as np

    from lidarnav.eval.fusion_eval import evaluate_laps
    from lidarnav.eval.records import discard
    from lidarnav.eval.suite import _rates, finish_suite, finished_tasks

    if ray_address:
        raise ConfigError("evaluation: fusion-laps runs on local processes or a local Ray (--ray), not a cluster")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if workers is None:
        workers = (os.cpu_count() or 1) if backend == "ray" else 1
    wall0 = time.perf_counter()
    records, resumed, ran, per_group = [], 0, 0, []
    for c in suite.controllers:
        for cond in suite.faults:
            path = out / _file_name(c.name, cond)
            if fresh:
                discard(path)
            before = finished_tasks(path)
            res = evaluate_laps(c.name, cond, suite.episodes_per_cell, suite.seed, workers, backend, path, progress)
            recs = res["records"]
            k = sum(1 for r in recs if r.get("task") in before)
            resumed, ran = resumed + k, ran + len(recs) - k
            mine = lap_records(recs, c.name, cond)
            records += mine

            def mean(key, rr=recs):
                v = [float(r[key]) for r in rr if r.get(key) is not None and math.isfinite(float(r[key]))]
                return round(float(np.mean(v)), 4) if v else None

            per_group.append({"controller": c.name, "fault": cond, **_rates(mine),
                              "wall_std_left_m": mean("wall_std_left_m"), "wall_std_right_m": mean("wall_std_right_m"),
                              "progress_mean": mean("progress")})
    per_cell = [{"cell": f"corridor_loop/{g['controller']}/{g['fault']}", "kind": "corridor_loop",
                 "world_seed": None, **g} for g in per_group]
    return finish_suite(suite, out, records, {"per_cell": per_cell, "per_group": per_group}, skipped=[],
                        resumed=resumed, ran=ran, wall0=wall0, backend=backend, workers=workers,
                        ray_address=ray_address, command=command, records_path=out)
