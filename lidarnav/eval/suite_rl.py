"""A suite that *is* the TD3 evaluation: ``evaluation: rl`` runs ``lidarnav eval rl`` per model and localisation.

    name: td3_unseen
    evaluation: rl
    controllers: [out/td3/final/td3_wide_s0_1575k.pt]   # TD3 actors (weights files)
    faults: [odometry, ground_truth]                     # where the actor's goal comes from (eval rl --localization)
    episodes: 1000
    seed: 7
    pool: 100                                            # unseen worlds of the model's kinds (or kinds: [...])
    chunk: 100

Each model × localisation is ``eval rl``'s episodes (VecSim chunks, records kept in ``OUT/rl_MODEL_LOC.jsonl``; a
rerun reads the finished chunks); the suite adds one Parquet row per episode (outcome success = goal reached,
``world_seed`` the pool world's), the summary and the report.
"""

from __future__ import annotations

import math
import re
import time
from pathlib import Path

from lidarnav.errors import ConfigError

RL_KEYS = ("name", "evaluation", "controllers", "faults", "episodes", "seed", "kinds", "pool", "chunk", "realism",
           "learning_curves")


def parse_rl_suite(data: dict, source: str = "", base_dir: Path | None = None):
    """Validate an ``evaluation: rl`` suite mapping; returns a :class:`~lidarnav.eval.suite.Suite`."""
    from lidarnav.eval.suite import Suite, SuiteController, _int, _names, _where, learning_curve_paths
    from lidarnav.learning.rl.evaluate import LOCALIZATION
    from lidarnav.world.generators import GENERATORS

    w = _where(source)
    bad = sorted(set(map(str, data)) - set(RL_KEYS))
    if bad:
        raise ConfigError(f"{w}unknown key(s) {', '.join(bad)} for evaluation: rl; known: {', '.join(RL_KEYS)}")
    models = []
    for m in _names(data.get("controllers"), "controllers", source):
        p = Path(m).expanduser()
        if not p.is_absolute() and base_dir is not None and not p.exists() and (base_dir / p).exists():
            p = base_dir / p
        if not p.exists():
            raise ConfigError(f"{w}controllers: no TD3 model at {m!r} (a weights file or a training run's folder)")
        models.append(SuiteController(m, "td3", str(p), None))
    locs = _names(data.get("faults", ["odometry"]), "faults", source)
    unknown = [x for x in locs if x not in LOCALIZATION]
    if unknown:
        raise ConfigError(f"{w}faults: {', '.join(unknown)}: the actor's goal comes from {', '.join(LOCALIZATION)}")
    kinds = data.get("kinds")
    if kinds is not None:
        kinds = _names(kinds, "kinds", source)
        if [k for k in kinds if k not in GENERATORS]:
            raise ConfigError(f"{w}kinds: unknown world kind(s) {[k for k in kinds if k not in GENERATORS]}")
    realism = data.get("realism", True)
    if not isinstance(realism, bool):
        raise ConfigError(f"{w}realism: expected true or false, got {realism!r}")
    name = data.get("name") or (Path(source).stem if source else "rl")
    if not isinstance(name, str):
        raise ConfigError(f"{w}name: expected a string, got {name!r}")
    return Suite(
        name=name, kinds=tuple(kinds or ()), seeds=(), controllers=tuple(models), faults=tuple(locs),
        episodes_per_cell=_int(data.get("episodes", 100), "episodes", source, 1), episode_seed=0, safety=False,
        config={"pool": _int(data.get("pool", 100), "pool", source, 1),
                "chunk": _int(data.get("chunk", 100), "chunk", source, 1), "realism": realism},
        learning_curves=tuple(learning_curve_paths(data.get("learning_curves"), source, base_dir)), source=source,
        evaluation="rl", seed=_int(data.get("seed", 0), "seed", source, 0),
    )


def episode_records(chunks: list[dict], model: str, loc: str, seed: int) -> list[dict]:
    """``eval rl``'s chunk records, one record per episode."""
    from lidarnav.learning.collect import eval_world_seed

    names = {"goal": "success", "collision": "collision", "timeout": "timeout"}
    out = []
    for c in chunks:
        key = str(c.get("task", ""))
        for j, o in enumerate(c["outcome"]):
            s, g = c["start"][j], c["goal"][j]
            out.append({
                "task": f"{key}/{j}", "cell": f"rl/{model}/{loc}", "kind": "rl", "episode": len(out),
                "world_seed": eval_world_seed(seed, int(c["world"][j])), "controller": model, "fault": loc,
                "outcome": names.get(o, o), "reason": o, "time_s": float(c["time_s"][j]),
                "path_length_m": float(c["path_m"][j]), "distance_m": math.hypot(g[0] - s[0], g[1] - s[1]),
                "goal_error_m": math.nan, "estimate_error_m": float(c["pose_error_max_m"][j]),
                "wall_s": float(c.get("wall_s", math.nan)) / max(len(c["outcome"]), 1),
                "start": [float(s[0]), float(s[1]), float(s[2]) if len(s) > 2 else 0.0],
                "goal": [float(g[0]), float(g[1]), 0.0],
            })
    return out


def run_rl_suite(suite, out, backend: str = "local", workers: int | None = None, ray_address: str | None = None,
                 fresh: bool = False, progress: bool = True, command: str = "") -> dict:
    """Every model × localisation through ``eval rl`` (records kept in ``out``), then the rows, summary, report."""
    import os

    from lidarnav.eval.records import discard
    from lidarnav.eval.suite import _rates, finish_suite, finished_tasks
    from lidarnav.learning.rl.evaluate import evaluate_rl

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if workers is None:
        workers = (os.cpu_count() or 1) if backend == "ray" else 1
    wall0 = time.perf_counter()
    cfg = suite.config
    records, resumed, ran, per_group = [], 0, 0, []
    for c in suite.controllers:
        for loc in suite.faults:
            path = out / f"rl_{re.sub(r'[^A-Za-z0-9_.-]+', '_', Path(c.name).stem)}_{loc}.jsonl"
            if fresh:
                discard(path)
            before = finished_tasks(path)
            _, chunks = evaluate_rl(c.model, suite.episodes_per_cell, suite.seed, workers, suite.kinds or None,
                                    cfg["pool"], cfg["chunk"], loc, cfg["realism"], path, progress, backend,
                                    ray_address)
            mine = episode_records(chunks, c.name, loc, suite.seed)
            k = sum(len(ch["outcome"]) for ch in chunks if ch.get("task") in before)
            resumed, ran = resumed + k, ran + len(mine) - k
            records += mine
            per_group.append({"controller": c.name, "fault": loc, **_rates(mine)})
    per_cell = [{"cell": f"rl/{g['controller']}/{g['fault']}", "kind": "rl", "world_seed": None, **g}
                for g in per_group]
    return finish_suite(suite, out, records, {"per_cell": per_cell, "per_group": per_group}, skipped=[],
                        resumed=resumed, ran=ran, wall0=wall0, backend=backend, workers=workers,
                        ray_address=ray_address, command=command, records_path=out)
