"""A suite that *is* paper 001's mission: ``evaluation: 3dmrm`` runs ``lidarnav eval 3dmrm`` per decider.

    name: p001_table1
    evaluation: 3dmrm
    controllers: [frontier, normal, dqn=out/p001/dqn_w1.0]   # deciders; DECIDER=PATH for one with trained weights
    kinds: [street]
    episodes: 100                 # per kind: unseen worlds of the evaluation seed
    seed: 2
    localization: lidar_odometry
    pantilt_map: true             # the pan-tilt frames into the 3D map
    planar: false                 # true: no VLP-16 in the map

Each decider's missions are ``eval 3dmrm``'s (its records kept in ``OUT/mrm_NAME.jsonl``; a rerun reads the
finished ones); the suite adds one Parquet row per mission, per decider the means of Table 1's columns (obstacle /
frontier F1 of the detection map, decision accuracy, coverage), the summary and the report.
"""

from __future__ import annotations

import re
import time
from pathlib import Path

from lidarnav.errors import ConfigError

MRM_KEYS = ("name", "evaluation", "controllers", "kinds", "episodes", "seed", "localization", "pantilt_map",
            "planar", "learning_curves")
TABLE1 = ("obstacle_f1", "frontier_f1", "planar_obstacle_f1", "planar_frontier_f1", "local_obstacle_f1",
          "local_frontier_f1", "decision_accuracy", "coverage", "estimate_error_m")


def _decider(spec: str, source: str) -> tuple[str, str | None]:
    from lidarnav.eval.mrm import DECIDERS
    from lidarnav.eval.suite import _where

    name, _, model = spec.partition("=")
    if name not in DECIDERS:
        raise ConfigError(f"{_where(source)}controllers: unknown decider {name!r}; known: {', '.join(DECIDERS)}")
    needs = name in ("dqn", "dnn", "rnn", "lstm")
    if needs != bool(model):
        raise ConfigError(f"{_where(source)}controllers: {spec!r}: "
                          + (f"{name} needs its weights, {name}=PATH" if needs else f"{name} takes no weights"))
    return name, model or None


def parse_mrm_suite(data: dict, source: str = "", base_dir: Path | None = None):
    """Validate an ``evaluation: 3dmrm`` suite mapping; returns a :class:`~lidarnav.eval.suite.Suite`."""
    from lidarnav.eval.suite import Suite, SuiteController, _int, _names, _where, learning_curve_paths
    from lidarnav.world.generators import GENERATORS

    w = _where(source)
    bad = sorted(set(map(str, data)) - set(MRM_KEYS))
    if bad:
        raise ConfigError(f"{w}unknown key(s) {', '.join(bad)} for evaluation: 3dmrm; known: {', '.join(MRM_KEYS)}")
    controllers = []
    for spec in _names(data.get("controllers", ["frontier"]), "controllers", source):
        name, model = _decider(spec, source)
        if model is not None:
            p = Path(model).expanduser()
            if not p.is_absolute() and base_dir is not None and not p.exists() and (base_dir / p).exists():
                p = base_dir / p
            model = str(p)
        controllers.append(SuiteController(spec, name, model, None))
    kinds = _names(data.get("kinds", ["street"]), "kinds", source)
    unknown = [k for k in kinds if k not in GENERATORS]
    if unknown:
        raise ConfigError(f"{w}kinds: unknown world kind(s) {', '.join(unknown)}")
    loc = data.get("localization", "scan_matching")
    if loc not in ("scan_matching", "lidar_odometry", "odometry", "ground_truth"):
        raise ConfigError(f"{w}localization: expected scan_matching, lidar_odometry, odometry or ground_truth, "
                          f"got {loc!r}")
    flags = {}
    for k in ("pantilt_map", "planar"):
        flags[k] = data.get(k, False)
        if not isinstance(flags[k], bool):
            raise ConfigError(f"{w}{k}: expected true or false, got {flags[k]!r}")
    if flags["pantilt_map"] and flags["planar"]:
        raise ConfigError(f"{w}pantilt_map: the pan-tilt frames go into the 3D map; planar: true has none")
    name = data.get("name") or (Path(source).stem if source else "3dmrm")
    if not isinstance(name, str):
        raise ConfigError(f"{w}name: expected a string, got {name!r}")
    return Suite(
        name=name, kinds=tuple(kinds), seeds=(), controllers=tuple(controllers), faults=("none",),
        episodes_per_cell=_int(data.get("episodes", 10), "episodes", source, 1), episode_seed=0, safety=False,
        config={"localization": loc, **flags},
        learning_curves=tuple(learning_curve_paths(data.get("learning_curves"), source, base_dir)), source=source,
        evaluation="3dmrm", seed=_int(data.get("seed", 0), "seed", source, 0),
    )


def _file_name(spec: str) -> str:
    return "mrm_" + re.sub(r"[^A-Za-z0-9_.-]+", "_", spec) + ".jsonl"


def mission_records(recs: list[dict], spec: str) -> list[dict]:
    """``eval 3dmrm`` records as the suite's episode records."""
    out = []
    for i, r in enumerate(sorted(recs, key=lambda r: (r["kind"], int(r["world_seed"])))):
        out.append({**r, "cell": f"{r['kind']}/{spec}/none", "episode": i, "controller": spec, "fault": "none",
                    "distance_m": float("nan")})
    return out


def run_mrm_suite(suite, out, backend: str = "local", workers: int | None = None, ray_address: str | None = None,
                  fresh: bool = False, progress: bool = True, command: str = "") -> dict:
    """Every decider's missions through ``eval 3dmrm`` (records kept in ``out``), then the rows, summary, report."""
    import os

    from lidarnav.eval.mrm import evaluate_mrm
    from lidarnav.eval.records import discard
    from lidarnav.eval.suite import _mean_of, _rates, finish_suite, finished_tasks

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if workers is None:
        workers = (os.cpu_count() or 1) if backend == "ray" else 1
    wall0 = time.perf_counter()
    cfg = suite.config
    records, resumed, ran, per_group = [], 0, 0, []
    for c in suite.controllers:
        path = out / _file_name(c.name)
        if fresh:
            discard(path)
        before = finished_tasks(path)
        _, recs = evaluate_mrm(c.il_controller, tuple(suite.kinds), suite.episodes_per_cell, suite.seed, workers,
                               localization=cfg["localization"], lidar3d=not cfg["planar"], record_file=path,
                               progress=progress, backend=backend, ray_address=ray_address, model=c.model,
                               pantilt=cfg["pantilt_map"])
        k = sum(1 for r in recs if r.get("task") in before)
        resumed, ran = resumed + k, ran + len(recs) - k
        mine = mission_records(recs, c.name)
        records += mine
        per_group.append({"controller": c.name, "fault": "none", **_rates(mine),
                          **{m: _mean_of(mine, m) for m in TABLE1}})
    per_cell = [{"cell": f"{k}/{g['controller']}/none", "kind": k, "world_seed": None, "controller": g["controller"],
                 "fault": "none", **_rates([r for r in records if r["controller"] == g["controller"]
                                            and r["kind"] == k])}
                for g in per_group for k in suite.kinds]
    return finish_suite(suite, out, records, {"per_cell": per_cell, "per_group": per_group}, skipped=[],
                        resumed=resumed, ran=ran, wall0=wall0, backend=backend, workers=workers,
                        ray_address=ray_address, command=command, records_path=out)
