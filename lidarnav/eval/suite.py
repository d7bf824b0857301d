"""``lidarnav bench suite FILE.yaml --out DIR``: worlds × controllers × faults × episodes from one file.

A suite file (YAML or JSON)::

    name: faults_small                      # optional (default: the file's stem)
    worlds:
      kinds: [office, cluttered]            # world generators (lidarnav.world.generators.GENERATORS)
      seeds: [11, 12]                       # world seeds: every kind is generated with every seed
      params: {office: {n_rooms: 4}}        # optional generator parameters per kind
      files: [maps/lab.yaml, data:movingai/rooms]   # optional: given worlds (scene YAML/JSON, ROS map YAML,
                                            # BARN .world, MovingAI .map; a folder = its world files; data:... is
                                            # a path inside LIDARNAV_DATA)
    controllers: [dwa, pure-pursuit]        # see below
    faults: [none, lidar_dropout_50]        # lidarnav.sim.faults.FAULTS ("none": no fault); default [none]
    episodes_per_cell: 2                    # start/goal pairs per world (default 1)
    episode_seed: 0                         # seeds the start/goal draws (default 0)
    safety: false                           # the collision monitor between controller and motors
    config: {localization: scan_matching}   # ILEvalConfig fields (realism, lidar_noise, time_base, ...)
    learning_curves: [runs/il/history.json] # training histories (or checkpoint folders) for the report

``worlds: {kinds: [...], eval_seed: S, episodes: N}`` instead of ``seeds`` takes the episodes of ``lidarnav eval
il --kinds ... --episodes N --seed S`` (each in its own world ``eval_world_seed(S, i)``, the same drives as that
command's; no ``episodes_per_cell``): the paper-000 tables as suites. A suite may instead name the fault matrix
of ``lidarnav eval faults`` (``evaluation: faults``, with
``controllers``, ``faults``, ``episodes_per_cell``, ``seed``, ``kinds``, ``safety``, ``config``: see
:mod:`lidarnav.eval.suite_faults`): its episodes and records are ``eval faults``'s, in that command's folder, and the
suite adds the Parquet rows and the report. ``evaluation: barn`` is the BARN benchmark the same way
(:mod:`lidarnav.eval.suite_barn`: ``lidarnav eval barn``'s trials and rules, one row per trial), ``evaluation:
obstacles`` paper 004's obstacle episodes (:mod:`lidarnav.eval.suite_obstacles`, ``lidarnav eval obstacles``),
``evaluation: fusion-laps`` paper 002's closed-loop laps (:mod:`lidarnav.eval.suite_fusion`), ``evaluation:
il-lko`` a leave-kind-out recipe (:mod:`lidarnav.eval.suite_lko`), ``evaluation: 3dmrm`` paper 001's mission per
decider (:mod:`lidarnav.eval.suite_mrm`), ``evaluation: rl`` the TD3 evaluation (:mod:`lidarnav.eval.suite_rl`).

``kinds`` and ``seeds`` may be left out when ``files`` is given. A given world is one world of the suite (its
cells are named by the file name); its world seed, which seeds the sensors and the start/goal draws, is
``eval_world_seed(0, i)`` for the ``i``-th file (an evaluation seed, >= 10^9; the start/goal draws take
``episode_seed`` too, as in a generated world).

Unknown keys, kinds, faults and controllers are refused with :class:`~lidarnav.errors.ConfigError` naming the key.

**Controllers.** ``dwa``, ``pure-pursuit`` (any local controller the navigator can drive, also as
``classic-dwa``, ...) are the classic navigator — A* on the map it senses, that local controller, scan-matching
localisation, the realism layer — exactly as ``lidarnav eval il --controller classic`` and ``lidarnav eval
faults`` run it; a shipped learned model's name (``il-cnn-scan``, ``il-pfeiffer-compact``, ...: the names of
``lidarnav eval faults``) or a weights file (``.pt``) is that learned controller, mapless.

**Cells and episodes.** A *cell* is one world (kind, seed) × one controller × one fault; it holds
``episodes_per_cell`` episodes. Episode ``j`` of world (kind, seed) starts and ends at the cells drawn by
:func:`lidarnav.eval.il_eval.sample_start_goal` with the generator ``numpy.random.default_rng([seed,
episode_seed, j])`` (:func:`world_episodes`), so every controller and every fault drive the same episodes (a
paired comparison). A fault that touches nothing in the loop (camera, IMU) is not run: its cells are listed as
not applicable. Each episode is one task of :mod:`lidarnav.eval.runner` (local processes, or Ray with ``ray``):
the records, and so the tables, are the same on either backend and for any number of workers.

**Outputs** in ``DIR``: ``results.parquet`` (one row per episode, :data:`COLUMNS`; query it with polars or
DuckDB: ``SELECT controller, fault, avg(success::INT) FROM 'DIR/results.parquet' GROUP BY ALL``),
``summary.json`` (settings, per-cell and per controller × fault rates with Wilson 95 % intervals),
``report.html`` (:mod:`lidarnav.eval.suite_report`) and ``records.jsonl``, the runner's record file: a rerun
into the same ``DIR`` skips every finished episode whose task is unchanged (add a controller and only its cells
run); ``fresh=True`` (``--fresh``) starts over.

Every record also carries the driven trajectory (x, y every ``trajectory_every`` control steps and the last
pose), read from the episode's simulator, which the report draws.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from lidarnav.errors import ConfigError

__all__ = [
    "COLUMNS",
    "Suite",
    "expand_tasks",
    "load_suite",
    "parse_suite",
    "resolve_suite_controller",
    "run_suite",
    "run_suite_task",
    "summarise_cells",
    "world_episodes",
]

SUITE_FORMAT = "lidarnav-suite/1"
TRAJECTORY_EVERY = 5  # control steps between stored trajectory points (0.5 s at 10 Hz)
# ILEvalConfig fields the suite sets itself (a suite's config: may not)
_SUITE_SET = ("fault", "classic_controller", "safety", "world_params")
_TOP_KEYS = ("name", "evaluation", "worlds", "controllers", "faults", "episodes_per_cell", "episode_seed", "safety",
             "config", "learning_curves", "trajectory_every")
_WORLD_KEYS = ("kinds", "seeds", "params", "files", "eval_seed", "episodes")

# one row per episode in results.parquet: (column, polars dtype name)
COLUMNS: tuple[tuple[str, str], ...] = (
    ("suite", "str"), ("cell", "str"), ("task", "str"), ("kind", "str"), ("world_seed", "i64"),
    ("episode", "i64"), ("controller", "str"), ("fault", "str"), ("safety", "bool"), ("outcome", "str"),
    ("success", "bool"), ("collision", "bool"), ("timeout", "bool"), ("stopped", "bool"), ("reason", "str"),
    ("time_s", "f64"), ("path_length_m", "f64"), ("distance_m", "f64"), ("goal_error_m", "f64"),
    ("collision_speed_mps", "f64"), ("estimate_error_m", "f64"), ("control_ms_mean", "f64"), ("wall_s", "f64"),
    ("start_x", "f64"), ("start_y", "f64"), ("start_yaw", "f64"), ("goal_x", "f64"), ("goal_y", "f64"),
    ("final_x", "f64"), ("final_y", "f64"), ("final_yaw", "f64"),
    ("trajectory_x", "list_f64"), ("trajectory_y", "list_f64"),
)


# ---------------------------------------------------------------------------------------------------------
# the suite file
# ---------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SuiteController:
    name: str  # as the suite file says it
    il_controller: str  # il_eval's controller: "classic", "il-cnn", "il-pfeiffer", ...
    model: str | None = None  # learned: shipped name or weights path
    classic_controller: str | None = None  # classic: the navigator's local controller
    weights_sha256: str | None = None


@dataclass(frozen=True)
class Suite:
    name: str
    kinds: tuple[str, ...]
    seeds: tuple[int, ...]
    controllers: tuple[SuiteController, ...]
    faults: tuple[str, ...] = ("none",)
    episodes_per_cell: int = 1
    episode_seed: int = 0
    safety: bool = False
    config: dict = field(default_factory=dict)  # ILEvalConfig fields
    params: dict = field(default_factory=dict)  # per-kind generator parameters
    files: tuple[str, ...] = ()  # given world files (after folder expansion)
    learning_curves: tuple[str, ...] = ()
    trajectory_every: int = TRAJECTORY_EVERY
    source: str = ""  # the file it was read from
    evaluation: str = "suite"  # "suite" (worlds x controllers x faults), or faults, barn, obstacles, fusion-laps,
    # il-lko, 3dmrm, rl: a standard evaluation (lidarnav/eval/suite_*.py)
    seed: int = 0  # evaluation: faults: the evaluation seed of its episodes
    eval_seed: int | None = None  # worlds.eval_seed: the episodes of `lidarnav eval il --seed S` (one world each)
    eval_episodes: int = 0  # worlds.episodes: how many (over the kinds, interleaved)

    def settings(self) -> dict:
        d = asdict(self)
        d["controllers"] = [c.name for c in self.controllers]
        return d


def _where(source: str) -> str:
    return f"{source}: " if source else "suite: "


def _names(value, key: str, source: str, allow_int: bool = False) -> list:
    """A non-empty list of distinct names (a lone string or int is a list of one)."""
    if isinstance(value, str | int) and not isinstance(value, bool):
        value = [value]
    if not isinstance(value, list) or not value:
        raise ConfigError(f"{_where(source)}{key}: expected a non-empty list, got {value!r}")
    out = []
    for i, v in enumerate(value):
        if allow_int:
            if isinstance(v, bool) or not isinstance(v, int):
                raise ConfigError(f"{_where(source)}{key}[{i}]: expected an integer, got {v!r}")
        elif not isinstance(v, str) or not v.strip():
            raise ConfigError(f"{_where(source)}{key}[{i}]: expected a name, got {v!r}")
        out.append(v if allow_int else v.strip())
    dup = sorted({str(v) for v in out if out.count(v) > 1})
    if dup:
        raise ConfigError(f"{_where(source)}{key}: repeated {', '.join(dup)}")
    return out


def _int(value, key: str, source: str, lo: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or (lo is not None and value < lo):
        need = f"an integer >= {lo}" if lo is not None else "an integer"
        raise ConfigError(f"{_where(source)}{key}: expected {need}, got {value!r}")
    return int(value)


def _navigator_controllers() -> list[str]:
    from lidarnav.eval.faults import fault_controllers

    return [k.removeprefix("classic-") for k, (c, _) in fault_controllers().items() if c == "classic"]


def _learned_models() -> list[str]:
    from lidarnav.eval.faults import fault_controllers

    return [k for k, (c, _) in fault_controllers().items() if c != "classic"]


def resolve_suite_controller(name: str, source: str = "", key: str = "controllers") -> SuiteController:
    """A suite controller name → what il_eval runs (see the module docstring)."""
    nav = _navigator_controllers()
    base = "dwa" if name == "classic" else name.removeprefix("classic-")
    if base in nav:
        return SuiteController(name, "classic", None, base)
    learned = _learned_models()
    is_file = name.endswith(".pt") and Path(name).is_file()
    if name in learned or is_file:
        from lidarnav.eval.il_eval import resolve_controller
        from lidarnav.learning.dataset import file_sha256
        from lidarnav.learning.il_controller import resolve_weights

        ctl = resolve_controller("auto", name)
        return SuiteController(name, ctl, name, None, file_sha256(resolve_weights(name)))
    raise ConfigError(
        f"{_where(source)}{key}: unknown controller {name!r}; known: {', '.join(nav)} (classic navigator, also as "
        f"classic-NAME), {', '.join(learned)} (learned), or a weights file"
    )


def parse_suite(data, source: str = "", base_dir: Path | None = None) -> Suite:
    """Validate a suite mapping (as read from YAML); ``base_dir`` resolves relative ``learning_curves``."""
    from lidarnav.eval.il_eval import ILEvalConfig
    from lidarnav.sim.faults import FAULTS
    from lidarnav.world.generators import GENERATORS

    if not isinstance(data, dict):
        raise ConfigError(f"{_where(source)}expected a mapping of suite keys, got {type(data).__name__}")
    evaluation = data.get("evaluation", "suite")
    if evaluation == "faults":
        from lidarnav.eval.suite_faults import parse_faults_suite

        return parse_faults_suite(data, source, base_dir)
    if evaluation == "barn":
        from lidarnav.eval.suite_barn import parse_barn_suite

        return parse_barn_suite(data, source, base_dir)
    if evaluation == "obstacles":
        from lidarnav.eval.suite_obstacles import parse_obstacles_suite

        return parse_obstacles_suite(data, source, base_dir)
    if evaluation == "fusion-laps":
        from lidarnav.eval.suite_fusion import parse_fusion_suite

        return parse_fusion_suite(data, source, base_dir)
    if evaluation == "il-lko":
        from lidarnav.eval.suite_lko import parse_lko_suite

        return parse_lko_suite(data, source, base_dir)
    if evaluation == "3dmrm":
        from lidarnav.eval.suite_mrm import parse_mrm_suite

        return parse_mrm_suite(data, source, base_dir)
    if evaluation == "rl":
        from lidarnav.eval.suite_rl import parse_rl_suite

        return parse_rl_suite(data, source, base_dir)
    if evaluation != "suite":
        raise ConfigError(f"{_where(source)}evaluation: expected suite (worlds x controllers x faults), faults "
                          f"(the fault matrix of lidarnav eval faults), barn (lidarnav eval barn), obstacles "
                          f"(lidarnav eval obstacles), fusion-laps (lidarnav eval fusion-laps), il-lko (lidarnav "
                          f"eval il-lko), 3dmrm (lidarnav eval 3dmrm) or rl (lidarnav eval rl), got {evaluation!r}")
    bad = sorted(set(map(str, data)) - set(_TOP_KEYS))
    if bad:
        raise ConfigError(f"{_where(source)}unknown key(s) {', '.join(bad)}; known: {', '.join(_TOP_KEYS)}")
    for req in ("worlds", "controllers"):
        if req not in data:
            raise ConfigError(f"{_where(source)}{req}: missing (required)")
    worlds = data["worlds"]
    if not isinstance(worlds, dict):
        raise ConfigError(f"{_where(source)}worlds: expected a mapping with kinds and seeds, got {worlds!r}")
    bad = sorted(set(map(str, worlds)) - set(_WORLD_KEYS))
    if bad:
        raise ConfigError(f"{_where(source)}worlds: unknown key(s) {', '.join(bad)}; known: {', '.join(_WORLD_KEYS)}")
    files = []
    if worlds.get("files") is not None:
        from lidarnav.eval.il_episodes import world_files

        raw = worlds["files"]
        raw = [raw] if isinstance(raw, str) else raw
        if not isinstance(raw, list) or not raw or any(not isinstance(f, str) for f in raw):
            raise ConfigError(f"{_where(source)}worlds.files: expected a list of world files or folders, got {raw!r}")
        resolved_files = []
        for f in raw:
            if f.startswith("data:"):  # inside the shared datasets (LIDARNAV_DATA): data:movingai/rooms
                from lidarnav.data import data_path

                q = data_path(*f[len("data:"):].strip("/").split("/"))
                if not q.exists():
                    raise ConfigError(f"{_where(source)}worlds.files: {f} is not in the datasets ({q}); set "
                                      f"LIDARNAV_DATA")
                resolved_files.append(str(q))
                continue
            q = Path(f).expanduser()
            if not q.is_absolute() and base_dir is not None and not q.exists():
                q = base_dir / q
            resolved_files.append(str(q))
        try:
            files = world_files(resolved_files)
        except ConfigError as e:
            raise ConfigError(f"{_where(source)}worlds.files: {e}") from None
    eval_seed, eval_episodes = None, 0
    if "eval_seed" in worlds or "episodes" in worlds:  # the episode set of `lidarnav eval il` / `eval faults`
        stray = sorted({"seeds", "files"} & set(worlds)) + sorted({"episodes_per_cell", "episode_seed"} & set(data))
        if stray or "kinds" not in worlds or "eval_seed" not in worlds or "episodes" not in worlds:
            raise ConfigError(f"{_where(source)}worlds: eval_seed and episodes go with kinds (the episodes of lidarnav "
                              f"eval il --kinds K --episodes N --seed S), without {', '.join(stray) or 'seeds'}")
        eval_seed = _int(worlds["eval_seed"], "worlds.eval_seed", source, 0)
        eval_episodes = _int(worlds["episodes"], "worlds.episodes", source, 1)
        worlds = {**worlds, "seeds": [0]}  # placeholder for the checks below; the worlds come from eval_seed
    for req in ("kinds", "seeds"):
        if req not in worlds and not files:
            raise ConfigError(f"{_where(source)}worlds.{req}: missing (required unless worlds.files is given)")
    if ("kinds" in worlds) != ("seeds" in worlds):
        raise ConfigError(f"{_where(source)}worlds: kinds and seeds go together")
    kinds = _names(worlds["kinds"], "worlds.kinds", source) if "kinds" in worlds else []
    unknown = [k for k in kinds if k not in GENERATORS]
    if unknown:
        raise ConfigError(f"{_where(source)}worlds.kinds: unknown world kind(s) {', '.join(unknown)}; known: "
                          f"{', '.join(sorted(GENERATORS))}")
    seeds = _names(worlds["seeds"], "worlds.seeds", source, allow_int=True) if "seeds" in worlds else []
    if any(s < 0 for s in seeds):
        raise ConfigError(f"{_where(source)}worlds.seeds: world seeds must be >= 0, got {seeds}")
    params = worlds.get("params") or {}
    if not isinstance(params, dict) or any(not isinstance(v, dict) for v in params.values()):
        raise ConfigError(f"{_where(source)}worlds.params: expected {{kind: {{parameter: value}}}}, got {params!r}")
    stray = sorted(set(params) - set(kinds))
    if stray:
        raise ConfigError(f"{_where(source)}worlds.params: kind(s) {', '.join(stray)} not in worlds.kinds")
    faults = _names(data.get("faults", ["none"]), "faults", source)
    unknown = [f for f in faults if f not in FAULTS]
    if unknown:
        raise ConfigError(f"{_where(source)}faults: unknown fault(s) {', '.join(unknown)}; known: "
                          f"{', '.join(FAULTS)}")
    ctrl_names = _names(data["controllers"], "controllers", source)
    controllers = [resolve_suite_controller(c, source) for c in ctrl_names]
    config = data.get("config") or {}
    if not isinstance(config, dict):
        raise ConfigError(f"{_where(source)}config: expected a mapping of ILEvalConfig fields, got {config!r}")
    known = {f.name for f in dataclasses.fields(ILEvalConfig)} - set(_SUITE_SET)
    bad = sorted(set(config) - known)
    if bad:
        raise ConfigError(f"{_where(source)}config: unknown or suite-set field(s) {', '.join(bad)}; known: "
                          f"{', '.join(sorted(known))} (fault, safety, classic_controller, world_params come from "
                          f"the suite's own keys)")
    config = {"realism": True, **config}
    safety = data.get("safety", False)
    if not isinstance(safety, bool):
        raise ConfigError(f"{_where(source)}safety: expected true or false, got {safety!r}")
    for f in faults:  # the configuration must hold for every fault (a realism fault needs the realism layer)
        try:
            ILEvalConfig(**config, fault=f, safety=safety)
        except ConfigError as e:
            raise ConfigError(f"{_where(source)}config (with fault {f}): {e}") from e
        except TypeError as e:
            raise ConfigError(f"{_where(source)}config: {e}") from e
    resolved = learning_curve_paths(data.get("learning_curves"), source, base_dir)
    name = data.get("name") or (Path(source).stem if source else "suite")
    if not isinstance(name, str):
        raise ConfigError(f"{_where(source)}name: expected a string, got {name!r}")
    return Suite(
        name=name,
        kinds=tuple(kinds),
        seeds=() if eval_seed is not None else tuple(int(s) for s in seeds),
        eval_seed=eval_seed,
        eval_episodes=eval_episodes,
        controllers=tuple(controllers),
        faults=tuple(faults),
        episodes_per_cell=_int(data.get("episodes_per_cell", 1), "episodes_per_cell", source, 1),
        episode_seed=_int(data.get("episode_seed", 0), "episode_seed", source, 0),
        safety=safety,
        config=config,
        params={k: dict(v) for k, v in params.items()},
        files=tuple(files),
        learning_curves=tuple(resolved),
        trajectory_every=_int(data.get("trajectory_every", TRAJECTORY_EVERY), "trajectory_every", source, 1),
        source=source,
    )


def learning_curve_paths(curves, source: str = "", base_dir: Path | None = None) -> list[str]:
    """A suite's ``learning_curves``: history.json files (or checkpoint folders), relative to the suite file."""
    curves = curves or []
    if isinstance(curves, str):
        curves = [curves]
    if not isinstance(curves, list) or any(not isinstance(c, str) for c in curves):
        raise ConfigError(f"{_where(source)}learning_curves: expected a list of history.json paths, got {curves!r}")
    resolved = []
    for i, c in enumerate(curves):
        p = Path(c).expanduser()
        if not p.is_absolute() and base_dir is not None and not p.exists():
            p = base_dir / p
        if p.is_dir():  # a checkpoint folder of `lidarnav train il`
            p = p / "history.json"
        if not p.is_file():
            raise ConfigError(f"{_where(source)}learning_curves[{i}]: no such file {c!r}")
        resolved.append(str(p))
    return resolved


def load_suite(path) -> Suite:
    """Read and validate a suite file (YAML or JSON)."""
    import yaml

    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise ConfigError(f"{path}: cannot read the suite file ({e})") from e
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ConfigError(f"{path}: not YAML ({e})") from e
    return parse_suite(data, str(path), path.parent)


# ---------------------------------------------------------------------------------------------------------
# episodes and tasks
# ---------------------------------------------------------------------------------------------------------
def world_episodes(kind: str, world_seed: int, n: int, seed: int = 0, config=None, params: dict | None = None,
                   world_file: str = ""):  # fmt: skip
    """``n`` episodes in world ``generate(kind, world_seed, **params)`` — or in the given ``world_file`` (``kind``
    is then its name) —: episode ``j`` from ``sample_start_goal`` with ``default_rng([world_seed, seed, j])``."""
    from lidarnav.errors import SpawnError
    from lidarnav.eval.il_eval import Episode, ILEvalConfig, sample_start_goal
    from lidarnav.robot import preset

    cfg = config or ILEvalConfig()
    proto = Episode(0, kind, int(world_seed), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), dict(params or {}),
                    world_file=world_file)  # fmt: skip
    scene = proto.scene()
    robot = preset(cfg.robot)
    out = []
    for j in range(int(n)):
        try:
            start, goals = sample_start_goal(scene, robot, cfg, np.random.default_rng([int(world_seed), int(seed), j]))
        except SpawnError as e:
            if not world_file:
                raise
            raise SpawnError(f"{world_file}: {e}") from None
        out.append(dataclasses.replace(proto, index=j, start=start, goal=goals[0]))
    return out


def suite_worlds(suite: Suite) -> list[tuple[str, int, str]]:
    """``[(kind or file name, world seed, world file or "")]``: the generated worlds (kind × seed), then the given
    files (world seed ``eval_world_seed(0, i)`` for the ``i``-th: the start/goal draws also take ``episode_seed``)."""
    from lidarnav.learning.collect import eval_world_seed

    if suite.eval_seed is not None:  # one group per kind: its episodes' worlds are eval_world_seed(S, i)
        return [(k, eval_set_label(suite), "") for k in suite.kinds]
    out = [(k, int(ws), "") for k in suite.kinds for ws in suite.seeds]
    out += [(Path(f).name, eval_world_seed(0, i), f) for i, f in enumerate(suite.files)]
    return out


def suite_scene(suite: Suite, kind: str, world_seed: int):
    """The scene of one world of the suite (generated, or its given file)."""
    from lidarnav.eval.il_eval import Episode

    if suite.evaluation == "barn":
        from lidarnav.eval.suite_barn import barn_scene

        return barn_scene(suite, world_seed)
    if suite.evaluation == "obstacles":
        from lidarnav.eval.suite_obstacles import obstacles_scene

        return obstacles_scene(suite, world_seed)
    if suite.evaluation == "fusion-laps":
        from lidarnav.eval.suite_fusion import fusion_scene

        return fusion_scene(world_seed)

    files = {(k, ws): f for k, ws, f in suite_worlds(suite) if f}
    f = files.get((kind, int(world_seed)), "")
    return Episode(0, kind, int(world_seed), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), dict(suite.params.get(kind, {})),
                   world_file=f).scene()  # fmt: skip


def eval_set_label(suite: Suite) -> str:
    """The world column of a suite on the ``eval il`` episode set: ``seed S`` (each episode its own world)."""
    return f"seed {suite.eval_seed}"


def suite_episodes(suite: Suite, geometry) -> list[tuple[str, object, str, list]]:
    """``[(kind, world label, world file, episodes)]``: per world of the suite its episodes; on the ``eval il``
    episode set (``worlds.eval_seed``) per kind the episodes of ``il_eval.make_episodes`` in that kind."""
    if suite.eval_seed is not None:
        from lidarnav.eval.il_eval import make_episodes

        geometry = dataclasses.replace(geometry, world_params={k: dict(v) for k, v in suite.params.items()})
        eps = make_episodes(list(suite.kinds), suite.eval_episodes, suite.eval_seed, geometry)
        return [(k, eval_set_label(suite), "", [e for e in eps if e.kind == k]) for k in suite.kinds]
    return [(kind, ws, wfile, world_episodes(kind, ws, suite.episodes_per_cell, suite.episode_seed, geometry,
                                             suite.params.get(kind), wfile))
            for kind, ws, wfile in suite_worlds(suite)]


def cell_name(kind: str, world_seed, controller: str, fault: str) -> str:
    return f"{kind}/{world_seed}/{controller}/{fault}"


def expand_tasks(suite: Suite) -> tuple[list[dict], list[dict]]:
    """``(tasks, not_applicable)``: one runner task per episode of every applicable cell, in the order
    kind, world seed, controller, fault, episode; and the (controller, fault) pairs not run."""
    from lidarnav.eval.faults import applies
    from lidarnav.eval.il_eval import ILEvalConfig
    from lidarnav.sim.faults import FAULTS

    geometry = ILEvalConfig(**suite.config)  # start/goal sampling depends on the leg settings only
    tasks: list[dict] = []
    skipped = [{"controller": c.name, "fault": f} for c in suite.controllers for f in suite.faults
               if not applies(FAULTS[f])]
    skip = {(s["controller"], s["fault"]) for s in skipped}
    for kind, ws, wfile, eps in suite_episodes(suite, geometry):
        for c in suite.controllers:
            for f in suite.faults:
                if (c.name, f) in skip:
                    continue
                cfg = dict(suite.config, fault=f, safety=suite.safety)
                if c.classic_controller is not None:
                    cfg["classic_controller"] = c.classic_controller
                cfg = asdict(ILEvalConfig(**cfg))
                for ep in eps:
                    cell = cell_name(kind, ws, c.name, f)
                    tasks.append({
                        "key": f"{cell}/{ep.index}",
                        "format": SUITE_FORMAT,
                        "cell": cell,
                        "kind": kind,
                        "world_seed": int(ep.world_seed),
                        "episode": ep.index,
                        "start": list(ep.start),
                        "goal": list(ep.goal),
                        "params": dict(ep.params),
                        **({"world_file": wfile} if wfile else {}),
                        "controller": c.name,
                        "il_controller": c.il_controller,
                        "model": c.model,
                        "weights_sha256": c.weights_sha256,
                        "fault": f,
                        "config": cfg,
                        "trajectory_every": suite.trajectory_every,
                    })
    return tasks, skipped


_CONTROLLERS: dict = {}  # per process: (il_controller, model, robot) -> built controller


def _controller(name: str, model: str | None, robot: str):
    if name == "classic":
        return None
    k = (name, model, robot)
    if k not in _CONTROLLERS:
        from lidarnav.eval.il_eval import build_controller

        _CONTROLLERS[k] = build_controller(name, model, robot)
    return _CONTROLLERS[k]


def run_suite_task(spec: dict) -> dict:
    """One episode of a suite (a runner task): il_eval's episode record, plus the cell's fields and the
    trajectory."""
    from lidarnav.eval.il_eval import Episode, ILEvalConfig, run_episode

    cfg = ILEvalConfig(**spec["config"])
    ep = Episode(int(spec["episode"]), spec["kind"], int(spec["world_seed"]), tuple(spec["start"]),
                 tuple(spec["goal"]), dict(spec["params"]), world_file=spec.get("world_file", ""))
    ctl = _controller(spec["il_controller"], spec["model"], cfg.robot)
    rec = run_episode(ep, ctl, cfg, trajectory_every=int(spec.get("trajectory_every", TRAJECTORY_EVERY)))
    rec.update(cell=spec["cell"], controller=spec["controller"], fault=spec["fault"], safety=bool(cfg.safety))
    return rec


# ---------------------------------------------------------------------------------------------------------
# results
# ---------------------------------------------------------------------------------------------------------
def records_to_rows(records: list[dict], suite_name: str) -> list[dict]:
    """The Parquet rows (:data:`COLUMNS`) of the episode records."""
    rows = []
    for r in records:
        start, goal = r.get("start") or [math.nan] * 3, r.get("goal") or [math.nan] * 3
        final = r.get("final") or [math.nan] * 3
        traj = r.get("trajectory") or []
        out = r["outcome"]
        rows.append({
            "suite": suite_name, "cell": r["cell"], "task": r["task"], "kind": r["kind"],
            "world_seed": int(r["world_seed"]), "episode": int(r["episode"]), "controller": r["controller"],
            "fault": r["fault"], "safety": bool(r.get("safety", False)), "outcome": out,
            "success": out == "success", "collision": out == "collision", "timeout": out == "timeout",
            "stopped": out == "stopped", "reason": r.get("reason", ""),
            "time_s": float(r["time_s"]), "path_length_m": float(r["path_length_m"]),
            "distance_m": float(r["distance_m"]), "goal_error_m": float(r["goal_error_m"]),
            "collision_speed_mps": float(r.get("collision_speed_mps", 0.0)),
            "estimate_error_m": float(r.get("estimate_error_m", math.nan)),
            "control_ms_mean": float(r.get("control_ms_mean", math.nan)), "wall_s": float(r.get("wall_s", math.nan)),
            "start_x": start[0], "start_y": start[1], "start_yaw": start[2], "goal_x": goal[0], "goal_y": goal[1],
            "final_x": final[0], "final_y": final[1], "final_yaw": final[2],
            "trajectory_x": [float(p[0]) for p in traj], "trajectory_y": [float(p[1]) for p in traj],
        })
    return rows


def parquet_bytes(rows: list[dict]) -> bytes:
    import io

    import polars as pl

    types = {"str": pl.String, "i64": pl.Int64, "f64": pl.Float64, "bool": pl.Boolean,
             "list_f64": pl.List(pl.Float64)}
    schema = {name: types[t] for name, t in COLUMNS}
    df = pl.DataFrame(rows, schema=schema, orient="row") if rows else pl.DataFrame(schema=schema)
    buf = io.BytesIO()
    df.write_parquet(buf, compression="zstd", statistics=True)
    return buf.getvalue()


def _mean_of(recs: list[dict], key: str):
    """The mean of a record field over the records that have a finite value of it (None when none has)."""
    v = [float(r[key]) for r in recs if r.get(key) is not None and math.isfinite(float(r[key]))]
    return round(float(np.mean(v)), 4) if v else None


def _rates(recs: list[dict]) -> dict:
    from lidarnav.eval.stats import wilson_interval

    n = len(recs)
    out: dict = {"episodes": n}
    for o in ("success", "collision", "timeout", "stopped"):
        k = sum(1 for r in recs if r["outcome"] == o)
        out[o] = round(k / n, 4) if n else None
        out[f"{o}_ci95"] = [round(v, 4) for v in wilson_interval(k, n)]
    errs = [float(r["goal_error_m"]) for r in recs if math.isfinite(float(r["goal_error_m"]))]
    succ = [r for r in recs if r["outcome"] == "success"]
    speeds = [float(r.get("collision_speed_mps", 0.0)) for r in recs if r["outcome"] == "collision"]
    out["mean_goal_error_m"] = round(float(np.mean(errs)), 4) if errs else None
    out["mean_time_success_s"] = round(float(np.mean([r["time_s"] for r in succ])), 2) if succ else None
    out["mean_path_success_m"] = round(float(np.mean([r["path_length_m"] for r in succ])), 3) if succ else None
    out["mean_collision_speed_mps"] = round(float(np.mean(speeds)), 3) if speeds else None
    return out


def summarise_cells(records: list[dict], suite: Suite) -> dict:
    """``per_cell`` (world × controller × fault) and ``per_group`` (controller × fault over every world), each
    with rates and Wilson 95 % intervals, in the suite's order."""
    by_cell: dict[str, list[dict]] = {}
    for r in records:
        by_cell.setdefault(r["cell"], []).append(r)
    per_cell = []
    for kind, ws, _ in suite_worlds(suite):
        for c in suite.controllers:
            for f in suite.faults:
                recs = by_cell.get(cell_name(kind, ws, c.name, f))
                if recs:
                    per_cell.append({"cell": cell_name(kind, ws, c.name, f), "kind": kind, "world_seed": ws,
                                     "controller": c.name, "fault": f, **_rates(recs)})
    per_group = []
    for c in suite.controllers:
        for f in suite.faults:
            recs = [r for r in records if r["controller"] == c.name and r["fault"] == f]
            if recs:
                per_group.append({"controller": c.name, "fault": f, **_rates(recs)})
    return {"per_cell": per_cell, "per_group": per_group}


def group_table(summary: dict) -> str:
    """A Markdown table of the controller × fault groups."""

    def ci(d, k):
        lo, hi = d[f"{k}_ci95"]
        return f"{d[k]:.2f} [{lo:.2f}, {hi:.2f}]"

    def num(v, fmt="{:.2f}"):
        return "–" if v is None else fmt.format(v)

    lines = ["| controller | fault | episodes | success [95 % CI] | collision [95 % CI] | timeout | stopped | "
             "goal error m | time (succ.) s |",
             "|---|---|---:|---|---|---:|---:|---:|---:|"]
    for g in summary["per_group"]:
        lines.append(f"| {g['controller']} | {g['fault']} | {g['episodes']} | {ci(g, 'success')} | "
                     f"{ci(g, 'collision')} | {g['timeout']:.2f} | {g['stopped']:.2f} | "
                     f"{num(g['mean_goal_error_m'])} | {num(g['mean_time_success_s'], '{:.1f}')} |")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------------------
# the whole suite
# ---------------------------------------------------------------------------------------------------------
def _tasks_header(suite: Suite) -> dict:
    return {"suite": SUITE_FORMAT}


def run_suite(
    suite: Suite,
    out,
    backend: str = "local",
    workers: int | None = None,
    ray_address: str | None = None,
    fresh: bool = False,
    progress: bool = True,
    command: str = "",
) -> dict:
    """Run ``suite``; writes ``out/results.parquet``, ``out/summary.json``, ``out/report.html`` and keeps
    ``out/records.jsonl`` (the resumable records). Returns the JSON result of the command."""
    import os

    from lidarnav.eval.records import discard
    from lidarnav.eval.runner import run_tasks

    if suite.evaluation == "faults":
        from lidarnav.eval.suite_faults import run_faults_suite

        return run_faults_suite(suite, out, backend, workers, ray_address, fresh, progress, command)
    if suite.evaluation == "barn":
        from lidarnav.eval.suite_barn import run_barn_suite

        return run_barn_suite(suite, out, backend, workers, ray_address, fresh, progress, command)
    if suite.evaluation == "obstacles":
        from lidarnav.eval.suite_obstacles import run_obstacles_suite

        return run_obstacles_suite(suite, out, backend, workers, ray_address, fresh, progress, command)
    if suite.evaluation == "fusion-laps":
        from lidarnav.eval.suite_fusion import run_fusion_suite

        return run_fusion_suite(suite, out, backend, workers, ray_address, fresh, progress, command)
    if suite.evaluation == "il-lko":
        from lidarnav.eval.suite_lko import run_lko_suite

        return run_lko_suite(suite, out, backend, workers, ray_address, fresh, progress, command)
    if suite.evaluation == "3dmrm":
        from lidarnav.eval.suite_mrm import run_mrm_suite

        return run_mrm_suite(suite, out, backend, workers, ray_address, fresh, progress, command)
    if suite.evaluation == "rl":
        from lidarnav.eval.suite_rl import run_rl_suite

        return run_rl_suite(suite, out, backend, workers, ray_address, fresh, progress, command)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if workers is None:
        workers = (os.cpu_count() or 1) if backend == "ray" else 1
    wall0 = time.perf_counter()
    tasks, skipped = expand_tasks(suite)
    record_file = out / "records.jsonl"
    if fresh:
        discard(record_file)
    from lidarnav.eval.records import read_records

    before = {r.get("task"): r.get("task_sha256") for r in read_records(record_file)[1]} if record_file.exists() \
        else {}
    records = run_tasks(tasks, run_suite_task, backend=backend, workers=workers, ray_address=ray_address,
                        record_file=record_file, header=_tasks_header(suite), progress=progress,
                        desc=f"suite {suite.name}")
    from lidarnav.eval.runner import task_sha

    resumed = sum(1 for t in tasks if before.get(t["key"]) == task_sha(t))
    return finish_suite(suite, out, records, summarise_cells(records, suite), skipped=skipped, resumed=resumed,
                        ran=len(tasks) - resumed, wall0=wall0, backend=backend, workers=workers,
                        ray_address=ray_address, command=command, records_path=record_file,
                        note=_training_worlds(suite))


def finished_tasks(path) -> set:
    """The task keys already in a runner record file (empty when there is none): what a delegated suite resumes."""
    path = Path(path)
    if not path.exists():
        return set()
    from lidarnav.errors import CheckpointError
    from lidarnav.eval.records import read_records

    try:
        return {r.get("task") for r in read_records(path)[1]}
    except CheckpointError:  # not a record file: the runner refuses it, with its own error
        return set()


def finish_suite(suite: Suite, out: Path, records: list[dict], summary: dict, *, skipped: list, resumed: int, ran: int,
                 wall0: float, backend: str, workers: int, ray_address: str | None, command: str, records_path,
                 note: str | None = None, extra: dict | None = None) -> dict:
    """Every suite's outputs from its episode records: ``results.parquet``, ``summary.json`` and ``report.html``
    in ``out``; returns the command's JSON result (``extra`` keys added to it)."""
    from lidarnav.eval.suite_report import write_report
    from lidarnav.fileio import atomic_write_bytes, atomic_write_text

    rows = records_to_rows(records, suite.name)
    atomic_write_bytes(out / "results.parquet", parquet_bytes(rows))
    result = {
        "suite": suite.name,
        "source": suite.source,
        "command": command,
        **({} if suite.evaluation == "suite" else {"evaluation": suite.evaluation}),
        "rows": len(rows),
        "cells": len(summary["per_cell"]),
        "not_applicable": skipped,
        "backend": backend if backend == "local" else f"ray ({ray_address or 'local'})",
        "workers": workers,
        "resumed": resumed,
        "ran": ran,
        "wall_s": round(time.perf_counter() - wall0, 2),
        "episode_wall_s": round(float(sum(r["wall_s"] for r in rows)), 2),
        "per_cell": [{k: c[k] for k in ("cell", "episodes", "success", "collision", "success_ci95",
                                        "collision_ci95")} for c in summary["per_cell"]],
        "per_group": [{k: g[k] for k in ("controller", "fault", "episodes", "success", "collision", "success_ci95",
                                         "collision_ci95")} for g in summary["per_group"]],
        "results": str(out / "results.parquet"),
        "report": str(out / "report.html"),
        "summary_file": str(out / "summary.json"),
        "records": str(records_path),
        **(extra or {}),
    }
    if note:
        result["note"] = note
    atomic_write_text(out / "summary.json", json.dumps(
        {"settings": suite.settings(), **summary, **{k: v for k, v in result.items()
                                                      if k not in ("per_cell", "per_group")}}, indent=1) + "\n")
    write_report(out / "report.html", suite, records, summary, result)
    return result


def _training_worlds(suite: Suite) -> str | None:
    """A note when learned controllers drive worlds whose seeds are in the training range."""
    from lidarnav.learning.collect import is_training_seed

    learned = [c.name for c in suite.controllers if c.il_controller != "classic"]
    seeds = [s for s in suite.seeds if is_training_seed(s)]
    if learned and seeds:
        return (f"world seeds {seeds} lie in the training range (< 10^9): the learned controllers "
                f"{', '.join(learned)} may have been trained in these worlds")
    return None


def run_cli(
    file,
    out,
    ray: bool = False,
    ray_address: str | None = None,
    workers: int | None = None,
    fresh: bool = False,
    progress: bool = True,
) -> tuple[str, dict]:
    """Everything ``lidarnav bench suite`` does; returns (text, JSON result)."""
    import shlex

    suite = load_suite(file)
    backend = "ray" if (ray or ray_address) else "local"
    cmd = ["lidarnav", "bench", "suite", str(file), "--out", str(out)]
    if ray_address:
        cmd += ["--ray-address", ray_address]
    elif ray:
        cmd.append("--ray")
    if workers is not None:
        cmd += ["--workers", str(workers)]
    res = run_suite(suite, out, backend, workers, ray_address, fresh, progress, " ".join(map(shlex.quote, cmd)))
    summary = json.loads((Path(out) / "summary.json").read_text())
    text = "\n".join([
        f"suite {suite.name}: {res['rows']} episodes in {res['cells']} cells ({res['ran']} run, {res['resumed']} "
        f"resumed) on {res['backend']}, {res['wall_s']:.1f} s",
        "",
        group_table(summary),
        "",
        f"results {res['results']}, report {res['report']}",
    ] + ([f"note: {res['note']}"] if res.get("note") else []))
    return text, res
