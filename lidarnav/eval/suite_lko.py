"""A suite that *is* a leave-kind-out run: ``evaluation: il-lko`` runs ``lidarnav eval il-lko --config FILE``.

    name: lko_dagger
    evaluation: il-lko
    config: ../lko/dagger.yaml        # the recipe (relative to the suite file); its out folder holds every stage
    stages: [collect, train, eval]    # default: all three (each resumable)

The protocol is :mod:`lidarnav.learning.lko`'s (collection, training, DAgger rounds, the cells, the matrix.json in
the recipe's out folder); the suite adds one Parquet row per judged episode — ``controller`` the fold (``no_office``,
…), a reference model (``ref_NAME``) or ``classic``; ``fault`` whether the test kind was ``seen`` or ``unseen`` in
that fold's training (``none`` for the classic navigator); ``kind`` the test kind — the summary and the report.
"""

from __future__ import annotations

import time
from pathlib import Path

from lidarnav.errors import ConfigError

LKO_KEYS = ("name", "evaluation", "config", "stages", "learning_curves")
STAGES = ("collect", "train", "eval")


def parse_lko_suite(data: dict, source: str = "", base_dir: Path | None = None):
    """Validate an ``evaluation: il-lko`` suite mapping; returns a :class:`~lidarnav.eval.suite.Suite`."""
    from lidarnav.eval.suite import Suite, SuiteController, _names, _where, learning_curve_paths
    from lidarnav.learning.lko import load_lko_config

    w = _where(source)
    bad = sorted(set(map(str, data)) - set(LKO_KEYS))
    if bad:
        raise ConfigError(f"{w}unknown key(s) {', '.join(bad)} for evaluation: il-lko; known: {', '.join(LKO_KEYS)}")
    raw = data.get("config")
    if not isinstance(raw, str) or not raw:
        raise ConfigError(f"{w}config: the leave-kind-out recipe file is required, got {raw!r}")
    p = Path(raw).expanduser()
    if not p.is_absolute() and base_dir is not None and not p.exists():
        p = base_dir / p
    if not p.is_file():
        raise ConfigError(f"{w}config: no such recipe file {raw!r}")
    try:
        cfg = load_lko_config(p)
    except ConfigError as e:
        raise ConfigError(f"{w}config: {e}") from None
    stages = _names(data.get("stages", list(STAGES)), "stages", source)
    unknown = [s for s in stages if s not in STAGES]
    if unknown:
        raise ConfigError(f"{w}stages: {', '.join(unknown)}; known: {', '.join(STAGES)}")
    names = [f for f, _ in cfg.fold_list()] + [f"ref_{Path(r).stem}" for r in cfg.eval.reference]
    names += ["classic"] if cfg.eval.classic else []
    name = data.get("name") or (Path(source).stem if source else f"lko_{cfg.name}")
    if not isinstance(name, str):
        raise ConfigError(f"{w}name: expected a string, got {name!r}")
    return Suite(
        name=name, kinds=tuple(cfg.kinds), seeds=(),
        controllers=tuple(SuiteController(n, "classic" if n == "classic" else "il-cnn") for n in names),
        faults=("unseen", "seen", "none"), episodes_per_cell=cfg.eval.episodes, episode_seed=0, safety=False,
        config={"lko": str(p), "recipe": cfg.name, "out": str(cfg.out), "stages": stages},
        learning_curves=tuple(learning_curve_paths(data.get("learning_curves"), source, base_dir)), source=source,
        evaluation="il-lko", seed=cfg.eval.seed,
    )


def cell_records(cells: dict, cfg) -> list[dict]:
    """The judged episodes of every cell, tagged with the suite's controller / fault / cell fields."""
    folds = dict(cfg.fold_list())
    refs = {f"ref_{Path(r).stem}": list(k) for r, k in cfg.eval.reference.items()}
    out = []
    for (name, kind), s in cells.items():
        trained = folds.get(name, refs.get(name))
        split = "none" if trained is None else ("seen" if kind in trained else "unseen")
        for r in s.get("records") or []:
            out.append({**r, "cell": f"{kind}/{name}/{split}", "controller": name, "fault": split})
    return out


def _cell_files(cfg) -> dict:
    """``{(fold | ref tag | classic, kind): the cell's JSON}`` where ``lko.eval_stage`` keeps it."""
    from lidarnav.learning.lko import fold_model, shared_dir

    out = {}
    for fold, kinds in cfg.fold_list():
        for k in cfg.kinds:
            if cfg.eval.cells == "unseen" and k in kinds:
                continue
            out[(fold, k)] = Path(cfg.out) / "eval" / f"{fold_model(cfg, fold).parent.name}__{k}.json"
    names = [f"ref_{Path(r).stem}" for r in cfg.eval.reference] + (["classic"] if cfg.eval.classic else [])
    for n in names:
        for k in cfg.kinds:
            out[(n, k)] = shared_dir(cfg) / f"{n}__{k}.json"
    return out


def run_lko_suite(suite, out, backend: str = "local", workers: int | None = None, ray_address: str | None = None,
                  fresh: bool = False, progress: bool = True, command: str = "") -> dict:
    """The recipe's stages (resumable, in its own out folder), then the suite's rows, summary and report in
    ``out``."""
    from lidarnav.eval.suite import _rates, finish_suite
    from lidarnav.learning.lko import eval_stage, load_lko_config, run

    if backend != "local" or ray_address:
        raise ConfigError("evaluation: il-lko runs on local processes (--workers), not on Ray")
    if fresh:
        raise ConfigError("evaluation: il-lko: --fresh is not supported (remove the recipe's out folder instead)")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    workers = int(workers or 1)
    wall0 = time.perf_counter()
    cfg = load_lko_config(suite.config["lko"])
    done_before = {key for key, f in _cell_files(cfg).items() if f.exists()}
    run(cfg, workers, tuple(suite.config["stages"]), log=(lambda *_: None) if not progress else print)
    cells = eval_stage(cfg, workers, log=lambda *_: None)  # every cell is on disk now: read back, nothing drives
    missing = [f"{n}/{k}" for (n, k), s in cells.items() if not s.get("records")]
    if missing:
        raise ConfigError(f"evaluation: il-lko: cells {', '.join(missing[:4])} were judged before cells kept their "
                          f"episodes; remove them from {Path(cfg.out) / 'eval'} (or the shared classic folder) to "
                          f"judge them again")
    records = cell_records(cells, cfg)
    groups = [(c.name, f) for c in suite.controllers for f in suite.faults]
    per_group = [{"controller": c, "fault": f, **_rates(rr)} for c, f in groups
                 if (rr := [r for r in records if r["controller"] == c and r["fault"] == f])]
    per_cell = [{"cell": f"{k}/{c}/{f}", "kind": k, "world_seed": None, "controller": c, "fault": f, **_rates(rr)}
                for k in suite.kinds for c, f in groups
                if (rr := [r for r in records if r["kind"] == k and r["controller"] == c and r["fault"] == f])]
    resumed = sum(len(cells[key].get("records") or []) for key in cells if key in done_before)
    return finish_suite(suite, out, records, {"per_cell": per_cell, "per_group": per_group}, skipped=[],
                        resumed=resumed, ran=len(records) - resumed, wall0=wall0, backend=backend, workers=workers,
                        ray_address=ray_address, command=command, records_path=Path(cfg.out) / "eval")
