"""A suite that *is* the BARN benchmark: ``evaluation: barn`` in a suite file runs ``lidarnav eval barn``.

    name: barn_real
    evaluation: barn
    data: data:barn            # the BARN folder (worlds/, path_files/); data:... is inside LIDARNAV_DATA (default)
    controllers: [dwa]         # the navigator's local controllers (dwa, pure-pursuit, ...; also classic-NAME)
    worlds: all                # or "0-49", or a list of world numbers
    trials: 10                 # per world, each with its own noise seed (the official rules)
    seed: 0
    privileged_map: false      # true: plan on the true map (a comparison, not the benchmark)
    ideal: false               # true: no realism layer
    navigator: {}              # NavigatorConfig overrides (as eval barn --param), controller_params: {...}

Each controller's trials are ``eval barn``'s (its trial seeds, goal circle, clock and limit), run with its runner
and saved as ``eval barn --out`` saves them (``OUT/barn_CONTROLLER.json``); a rerun whose saved trials match the
suite's settings reads them instead of driving again. The suite adds one Parquet row per trial (``kind`` barn,
``world_seed`` the world number, ``episode`` the trial), ``summary.json`` (per controller with the BARN mean score,
per world) and the report.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from lidarnav.errors import ConfigError

BARN_KEYS = ("name", "evaluation", "data", "controllers", "worlds", "trials", "seed", "privileged_map", "ideal",
             "navigator", "learning_curves")


def _barn_dir(value, source: str, base_dir: Path | None) -> Path:
    from lidarnav.data import data_path
    from lidarnav.eval.suite import _where

    if value is None or value == "data:barn":
        return data_path("barn")
    if not isinstance(value, str):
        raise ConfigError(f"{_where(source)}data: expected the BARN folder, got {value!r}")
    if value.startswith("data:"):
        return data_path(*value[len("data:"):].strip("/").split("/"))
    p = Path(value).expanduser()
    if not p.is_absolute() and base_dir is not None and not p.exists():
        p = base_dir / p
    return p


def parse_barn_suite(data: dict, source: str = "", base_dir: Path | None = None):
    """Validate an ``evaluation: barn`` suite mapping; returns a :class:`~lidarnav.eval.suite.Suite`."""
    from lidarnav.eval.barn import BARN_GOAL_TOLERANCE, barn_config, find_barn_worlds, parse_world_spec
    from lidarnav.eval.suite import Suite, _int, _names, _where, learning_curve_paths, resolve_suite_controller

    w = _where(source)
    bad = sorted(set(map(str, data)) - set(BARN_KEYS))
    if bad:
        raise ConfigError(f"{w}unknown key(s) {', '.join(bad)} for evaluation: barn; known: {', '.join(BARN_KEYS)}")
    controllers = [resolve_suite_controller(n, source) for n in _names(data.get("controllers", ["dwa"]),
                                                                          "controllers", source)]
    learned = [c.name for c in controllers if c.classic_controller is None]
    if learned:
        raise ConfigError(f"{w}controllers: {', '.join(learned)}: BARN runs the navigator's local controllers "
                          f"(dwa, pure-pursuit, ...)")
    flags = {}
    for k in ("privileged_map", "ideal"):
        flags[k] = data.get(k, False)
        if not isinstance(flags[k], bool):
            raise ConfigError(f"{w}{k}: expected true or false, got {flags[k]!r}")
    nav = data.get("navigator") or {}
    if not isinstance(nav, dict):
        raise ConfigError(f"{w}navigator: expected a mapping of NavigatorConfig fields, got {nav!r}")
    for c in controllers:
        try:
            barn_config(c.classic_controller, flags["privileged_map"], flags["ideal"], **nav)
        except (ConfigError, TypeError) as e:
            raise ConfigError(f"{w}navigator: {e}") from None
    spec = data.get("worlds", "all")
    listed = spec if isinstance(spec, list) else None
    if isinstance(spec, list):
        if not spec or any(isinstance(v, bool) or not isinstance(v, int) for v in spec):
            raise ConfigError(f"{w}worlds: expected all, a range such as 0-49 or a list of world numbers, got {spec!r}")
        spec = ",".join(str(v) for v in spec)
    if not isinstance(spec, str | int) or isinstance(spec, bool):
        raise ConfigError(f"{w}worlds: expected all, a range such as 0-49 or a list of world numbers, got {spec!r}")
    spec = str(spec)
    try:
        parse_world_spec(None if spec == "all" else spec)
    except ConfigError as e:
        raise ConfigError(f"{w}worlds: {e}") from None
    root = _barn_dir(data.get("data"), source, base_dir)
    try:
        found = find_barn_worlds(root, None if spec == "all" else spec)
    except ConfigError as e:
        raise ConfigError(f"{w}data: {e}") from None
    missing = sorted(set(listed or []) - {n for n, _, _ in found})
    if missing:  # a range may span worlds BARN does not ship; a list names worlds that must be there
        raise ConfigError(f"{w}worlds: {', '.join(map(str, missing))} not in {root / 'worlds'}")
    name = data.get("name") or (Path(source).stem if source else "barn")
    if not isinstance(name, str):
        raise ConfigError(f"{w}name: expected a string, got {name!r}")
    trials = _int(data.get("trials", 1), "trials", source, 1)
    config = {"barn": str(root), "worlds": spec, **flags, "navigator": nav, "success_radius": BARN_GOAL_TOLERANCE}
    return Suite(
        name=name, kinds=("barn",), seeds=tuple(int(n) for n, _, _ in found), controllers=tuple(controllers),
        faults=("none",), episodes_per_cell=trials, episode_seed=0, safety=False, config=config,
        learning_curves=tuple(learning_curve_paths(data.get("learning_curves"), source, base_dir)), source=source,
        evaluation="barn", seed=_int(data.get("seed", 0), "seed", source, 0),
    )


def barn_scene(suite, world: int):
    """The scene of BARN world ``world`` of the suite (for the report's pictures)."""
    from lidarnav.eval.barn import find_barn_worlds
    from lidarnav.world.importers import load_barn_world

    (_, wf, _), = find_barn_worlds(suite.config["barn"], str(int(world)))
    return load_barn_world(wf)


def episode_records(trials: list[dict], controller: str) -> list[dict]:
    """BARN trial records as the suite's episode records (start, goal and straight distance of the course)."""
    from lidarnav.world.importers import BARN_GOAL, BARN_START, BARN_START_YAW

    out = []
    for r in trials:
        outcome = "success" if r["success"] else ("collision" if r["collision"] else "timeout")
        out.append({**r, "task": f"{controller}/{r['world']}/{r['trial']}",
                    "cell": f"barn/{r['world']}/{controller}/none",
                    "kind": "barn", "world_seed": int(r["world"]), "episode": int(r["trial"]),
                    "controller": controller, "fault": "none", "safety": False, "outcome": outcome,
                    "distance_m": float(r["reference_length_m"]),
                    "start": [float(BARN_START[0]), float(BARN_START[1]), float(BARN_START_YAW)],
                    "goal": [float(BARN_GOAL[0]), float(BARN_GOAL[1]), 0.0]})
    return out


def _saved(path: Path, controller: str, expect: dict) -> list[dict] | None:
    """The trials of ``eval barn --out PATH`` when they are this suite's (controller, seed, navigator, worlds ×
    trials), else None."""
    if not path.exists():
        return None
    try:
        d = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    recs = d.get("records") or []
    if d.get("controller") != controller or d.get("seed") != expect["seed"]:
        return None
    if d.get("settings", {}).get("navigator") != expect["navigator"]:
        return None
    if sorted((r["world"], r["trial"]) for r in recs) != expect["trials"]:
        return None
    return recs


def run_barn_suite(suite, out, backend: str = "local", workers: int | None = None, ray_address: str | None = None,
                   fresh: bool = False, progress: bool = True, command: str = "") -> dict:
    """Every controller's BARN trials (run, or read back from ``OUT/barn_CONTROLLER.json``), then the suite's
    Parquet rows, summary and report."""
    import os

    from lidarnav.eval.barn import _json_default, barn_config, run_barn, summarize
    from lidarnav.eval.suite import _rates, finish_suite

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if workers is None:
        workers = (os.cpu_count() or 1) if backend == "ray" else 1
    wall0 = time.perf_counter()
    cfg = suite.config
    spec = None if cfg["worlds"] == "all" else cfg["worlds"]
    records, resumed, ran, scores = [], 0, 0, {}
    for c in suite.controllers:
        path = out / f"barn_{c.name}.json"
        nav = barn_config(c.classic_controller, cfg["privileged_map"], cfg["ideal"], **cfg["navigator"])
        expect = {"seed": suite.seed, "navigator": json.loads(json.dumps(dict(nav.__dict__), default=_json_default)),
                  "trials": sorted((w, k) for w in suite.seeds for k in range(suite.episodes_per_cell))}
        trials = None if fresh else _saved(path, c.classic_controller, expect)
        if trials is None:
            res = run_barn(cfg["barn"], c.classic_controller, suite.episodes_per_cell, spec, suite.seed, workers,
                           path, privileged_map=cfg["privileged_map"], ideal=cfg["ideal"], backend=backend,
                           ray_address=ray_address, bar=progress, **cfg["navigator"])
            trials = res["records"]
            ran += len(trials)
        else:
            resumed += len(trials)
        s = summarize(trials)
        scores[c.name] = {"mean_score": s["mean_score"], "mean_score_ci": s["mean_score_ci"]}
        records += episode_records(trials, c.name)
    per_group = [{"controller": c.name, "fault": "none", **_rates([r for r in records if r["controller"] == c.name]),
                  **scores[c.name]} for c in suite.controllers]
    per_cell = [{"cell": f"barn/{w}/{c.name}/none", "kind": "barn", "world_seed": w, "controller": c.name,
                 "fault": "none", **_rates([r for r in records if r["controller"] == c.name and r["world_seed"] == w])}
                for c in suite.controllers for w in suite.seeds]
    return finish_suite(suite, out, records, {"per_cell": per_cell, "per_group": per_group}, skipped=[],
                        resumed=resumed, ran=ran, wall0=wall0, backend=backend, workers=workers,
                        ray_address=ray_address, command=command, records_path=out,
                        extra={"mean_score": {k: v["mean_score"] for k, v in scores.items()}})
