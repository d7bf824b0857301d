"""A suite that *is* the fault matrix: ``evaluation: faults`` in a suite file runs ``lidarnav eval faults``.

    name: fault_matrix_810
    evaluation: faults             # lidarnav.eval.faults.run_matrix, its episodes and its records
    controllers: all               # or names of `lidarnav eval faults --list` (dwa = classic-dwa)
    faults: all                    # or names of the fault registry
    episodes_per_cell: 100
    seed: 810                      # the evaluation seed: il_eval.make_episodes(kinds, episodes_per_cell, seed)
    kinds: [corridor, office, hall]
    safety: true
    config: {}                     # ILEvalConfig fields, as `eval faults --set`

The output folder is ``eval faults``'s own (``cells/``, ``faults.json/.csv/.png``; a rerun resumes it, so a suite
pointed at a judgement's folder continues that judgement and reads its finished cells), plus the suite's
``results.parquet`` (one row per episode), ``summary.json`` and ``report.html``. Every controller and fault drives
the same episodes (one world each); ``per_cell`` is world kind × controller × fault. The records are exactly
``eval faults``'s (no trajectories: the report draws start → final).
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

from lidarnav.errors import ConfigError

FAULTS_KEYS = ("name", "evaluation", "controllers", "faults", "episodes_per_cell", "seed", "kinds", "safety",
               "config", "learning_curves")
DEFAULT_KINDS = ("corridor", "office", "hall")


def parse_faults_suite(data: dict, source: str = "", base_dir: Path | None = None):
    """Validate an ``evaluation: faults`` suite mapping; returns a :class:`~lidarnav.eval.suite.Suite`."""
    from lidarnav.eval.faults import fault_controllers
    from lidarnav.eval.il_eval import ILEvalConfig
    from lidarnav.eval.suite import Suite, _int, _names, _where, learning_curve_paths, resolve_suite_controller
    from lidarnav.sim.faults import FAULTS
    from lidarnav.world.generators import GENERATORS

    w = _where(source)
    bad = sorted(set(map(str, data)) - set(FAULTS_KEYS))
    if bad:
        raise ConfigError(f"{w}unknown key(s) {', '.join(bad)} for evaluation: faults; known: {', '.join(FAULTS_KEYS)}")
    table = fault_controllers()
    raw = data.get("controllers", "all")
    names = list(table) if raw == "all" else _names(raw, "controllers", source)
    controllers = []
    for n in names:
        c = resolve_suite_controller(n, source)
        if _matrix_name(c) not in table:
            raise ConfigError(f"{w}controllers: {n!r} is not a controller of lidarnav eval faults; known: "
                              f"{', '.join(table)}")
        controllers.append(c)
    raw = data.get("faults", "all")
    faults = list(FAULTS) if raw == "all" else _names(raw, "faults", source)
    unknown = [f for f in faults if f not in FAULTS]
    if unknown:
        raise ConfigError(f"{w}faults: unknown fault(s) {', '.join(unknown)}; known: {', '.join(FAULTS)}")
    kinds = _names(data.get("kinds", list(DEFAULT_KINDS)), "kinds", source)
    unknown = [k for k in kinds if k not in GENERATORS]
    if unknown:
        raise ConfigError(f"{w}kinds: unknown world kind(s) {', '.join(unknown)}; known: "
                          f"{', '.join(sorted(GENERATORS))}")
    safety = data.get("safety", False)
    if not isinstance(safety, bool):
        raise ConfigError(f"{w}safety: expected true or false, got {safety!r}")
    config = data.get("config") or {}
    if not isinstance(config, dict):
        raise ConfigError(f"{w}config: expected a mapping of ILEvalConfig fields, got {config!r}")
    reserved = sorted(set(config) & {"fault", "safety", "classic_controller"})
    if reserved or config.get("realism") is False:
        raise ConfigError(f"{w}config: {reserved or ['realism: false']} not allowed (the suite's own keys set the "
                          f"fault and the monitor; eval faults runs with the realism layer on)")
    config = {**config, "realism": True}
    try:
        ILEvalConfig(**config)
    except (ConfigError, TypeError) as e:
        raise ConfigError(f"{w}config: {e}") from None
    name = data.get("name") or (Path(source).stem if source else "faults")
    if not isinstance(name, str):
        raise ConfigError(f"{w}name: expected a string, got {name!r}")
    return Suite(
        name=name, kinds=tuple(kinds), seeds=(), controllers=tuple(controllers), faults=tuple(faults),
        episodes_per_cell=_int(data.get("episodes_per_cell", 20), "episodes_per_cell", source, 1), episode_seed=0,
        safety=safety, config=config, params=dict(config.get("world_params") or {}),
        learning_curves=tuple(learning_curve_paths(data.get("learning_curves"), source, base_dir)),
        source=source, evaluation="faults", seed=_int(data.get("seed", 0), "seed", source, 0),
    )


def _matrix_name(c) -> str:
    """The ``eval faults`` name of a suite controller (``dwa`` → ``classic-dwa``)."""
    return f"classic-{c.classic_controller}" if c.classic_controller is not None else str(c.model)


def matrix_records(out: Path, suite, cells: list[dict]) -> list[dict]:
    """Every finished cell's episode records (``out/cells/C__F.json``), with the suite's cell fields added."""
    by_name = {_matrix_name(c): c.name for c in suite.controllers}
    recs = []
    for cell in cells:
        if not cell.get("applies", True) or not cell.get("episodes"):
            continue
        saved = json.loads((out / "cells" / f"{cell['controller']}__{cell['fault']}.json").read_text())
        name = by_name.get(cell["controller"], cell["controller"])
        for r in saved["records"]:
            recs.append({**r, "cell": f"{name}/{cell['fault']}", "controller": name, "fault": cell["fault"],
                         "safety": bool(suite.safety)})
    return recs


def summarise_matrix(records: list[dict], suite) -> dict:
    """``per_group`` (controller × fault) and ``per_cell`` (world kind × controller × fault), suite order."""
    from lidarnav.eval.suite import _rates

    per_group, per_cell = [], []
    for c in suite.controllers:
        for f in suite.faults:
            recs = [r for r in records if r["controller"] == c.name and r["fault"] == f]
            if recs:
                per_group.append({"controller": c.name, "fault": f, **_rates(recs)})
    for k in suite.kinds:
        for c in suite.controllers:
            for f in suite.faults:
                recs = [r for r in records if r["controller"] == c.name and r["fault"] == f and r["kind"] == k]
                if recs:
                    per_cell.append({"cell": f"{k}/{c.name}/{f}", "kind": k, "world_seed": None,
                                     "controller": c.name, "fault": f, **_rates(recs)})
    return {"per_cell": per_cell, "per_group": per_group}


def _finished(out: Path) -> int:
    """Episodes already on disk in a faults folder (finished cells + the partial cell's records)."""
    n = 0
    cells = out / "cells"
    for f in cells.glob("*__*.json"):
        try:
            n += len(json.loads(f.read_text()).get("records", []))
        except (OSError, ValueError):
            pass
    side = cells / "matrix.partial.jsonl"
    if side.exists():
        n += sum(1 for line in side.read_text().splitlines() if '"task"' in line)
    return n


def run_faults_suite(suite, out, backend: str = "local", workers: int | None = None, ray_address: str | None = None,
                     fresh: bool = False, progress: bool = True, command: str = "") -> dict:
    """Run (or resume) the matrix in ``out``; then results.parquet, summary.json and report.html beside it."""
    import os

    from lidarnav.eval.faults import run_matrix
    from lidarnav.eval.suite import finish_suite

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if workers is None:
        workers = (os.cpu_count() or 1) if backend == "ray" else 1
    if fresh and (out / "cells").exists():
        shutil.rmtree(out / "cells")
    before = _finished(out)
    wall0 = time.perf_counter()
    res = run_matrix(",".join(_matrix_name(c) for c in suite.controllers), ",".join(suite.faults),
                     suite.episodes_per_cell, suite.seed, ",".join(suite.kinds), suite.safety, workers, out,
                     {k: v for k, v in suite.config.items() if k != "realism"}, backend=backend,
                     ray_address=ray_address, bar=progress)
    records = matrix_records(out, suite, res["cells"])
    by_name = {_matrix_name(c): c.name for c in suite.controllers}
    skipped = [{"controller": by_name.get(c["controller"], c["controller"]), "fault": c["fault"]}
               for c in res["cells"] if not c.get("applies", True)]
    resumed = min(before, len(records))
    return finish_suite(suite, out, records, summarise_matrix(records, suite), skipped=skipped, resumed=resumed,
                        ran=len(records) - resumed, wall0=wall0, backend=backend, workers=workers,
                        ray_address=ray_address, command=command, records_path=out / "cells")
