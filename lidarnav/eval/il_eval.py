"""Closed-loop evaluation of the learned controllers of paper 000 (§V) and of the classic navigator on the same
episodes: ``lidarnav eval il``.

An **episode** is one world (``generate(kind, world_seed)``), a start pose and a goal. World seeds come from
:func:`lidarnav.learning.collect.eval_world_seed` — ``10⁹ + S·10⁶ + i`` for evaluation seed ``S`` and episode
``i`` — so no episode world is ever a training world (training seeds are below 10⁹). Episode ``i`` of a run over
kinds ``k_0 … k_{K-1}`` is of kind ``k_{i mod K}`` (``--episodes N`` is the total, split evenly over the kinds).

Start and goal are drawn like the expert's legs: cells of the 0.05 m occupancy grid (the robot's height band) at
least ``bounding radius + clearance`` from every obstacle, start weighted by the size of its connected component
(connectivity for the robot, as in :func:`lidarnav.learning.expert.sample_waypoints`), goal in the same component
``min_leg`` … ``max_leg`` (3–12 m) from the start in a straight line and reachable by a route at most ``max_detour``
(1.5) times as long (geodesic distance on the robot's free space; the paper's goals, 3–10 m away round at most a
couple of corridor turns, are of this kind, and so are the expert's legs). The start yaw is the bearing to the goal
plus a uniform jitter of ``±start_yaw_jitter`` (the expert's tours start the same way); the goal's yaw θ_T for eq. 2
is the bearing of the straight line start → goal, as the expert's stops carry the bearing of the leg reaching them.

**Learned controllers** (``il-cnn``, ``il-pfeiffer``, any registered controller that reads
``observation.extra["cloud"]``) drive mapless, as in the paper: a :class:`Simulator` with the P3-DX preset, a VLP-16
:class:`Lidar3D` at 10 Hz (motion distortion, ``lidar_noise``), and the pose estimate the relative target comes
from (``localization``, :class:`~lidarnav.navigation.localization.Localizer`): ``scan_matching`` (default: wheel
odometry corrected by PL-ICP on the VLP-16's most horizontal ring, as the paper's laser_scan_matcher), ``odometry``
(wheels only, drifting) or ``ground_truth`` (an oracle, for comparison). The realism layer is on by default
(``realism``; ``--ideal`` turns it off): commands act after their latency through the motor lag, the body slips
against the wheels, and the sweep the controller gets is ``scan_delay`` old. Each 0.1 s step the controller gets an
``Observation`` with the raw LiDAR-frame sweep in ``extra["cloud"]`` and its command is applied; "at rest" is what
the wheels measure. The episode ends

- at a collision (failure, ``collision``);
- when the controller has stopped at the goal (estimated distance ≤ ``goal_radius`` and the robot at rest) or the
  robot has been at rest for ``stall_time`` seconds anywhere — then it is a **success when the true final position
  error is ≤ ``success_radius`` = 0.4 m** (the paper's criterion), else ``stopped``;
- at the time limit ``time_base + time_per_m · straight-line distance`` (``timeout``).

**Classic**: the :class:`Navigator` (A* + DWA, the demonstrator's settings from :class:`ExpertConfig`) on the same
episode, same localisation, realism and time limit, on the map it builds from its scans (``classic_map="sensed"``;
``"true"``, ``--privileged-map``, plans on the true world as the earlier figures did); success again means a final
error ≤ 0.4 m without a collision. With ``safety`` its collision monitor reads the robot's VLP-16 as well as the
planar scan (``NavigatorConfig.safety_cloud``: the sweep feeds the monitor only), so its floor check measures a
range error as the learned controllers' monitor does. The learned robots' monitor also reads a near-field depth
camera at the bumper (``safety_depth``, on by default with ``safety``; :func:`~lidarnav.eval.il_rollout.
safety_depth_config`): the VLP-16 on its mast is blind to low furniture within ~1.1 m.

Results: per-episode records and :func:`summarise` — rates with Wilson 95 % intervals, mean goal error (all
episodes, and successes only), mean path length of the successes, a per-kind breakdown, the world seeds used.
``--paper-protocol`` (:func:`paper_protocol`): UE1/UE2 corridors, UE3 an open hall, UE4 a hall with large box
pillars, a glass façade, glass panes and heavy clutter, five goals from one start each; tables in
:mod:`lidarnav.eval.il_tables`.
"""

from __future__ import annotations

import time
from dataclasses import asdict

import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.eval.il_config import (
    CLASSIC,  # noqa: F401  (re-exported)
    OUTCOMES,
    ILEvalConfig,
)
from lidarnav.eval.il_episodes import (  # noqa: F401  (re-exported)
    PAPER_ENVIRONMENTS,
    WORLD_SUFFIXES,
    Episode,
    make_episodes,
    make_world_episodes,
    paper_episodes,
    sample_start_goal,
    world_files,
)
from lidarnav.eval.il_rollout import (
    _planar_points,  # noqa: F401  (benchmarks use it)
    build_controller,
    run_episode,
)
from lidarnav.eval.stats import wilson_interval

__all__ = [
    "OUTCOMES",
    "PAPER_ENVIRONMENTS",
    "Episode",
    "ILEvalConfig",
    "evaluate",
    "make_episodes",
    "paper_protocol",
    "run_episode",
    "sample_start_goal",
    "summarise",
    "wilson_interval",
]


# ---------------------------------------------------------------------------------------------------------
# many episodes
# ---------------------------------------------------------------------------------------------------------
_CONTROLLERS: dict[str, object] = {}  # per process: one controller per (name, model, robot, params)


def _controller_key(controller: str, model, robot: str, params: dict) -> str:
    import json

    from lidarnav.eval.records import normalise

    return json.dumps(normalise([controller, None if model is None else str(model), robot, params]), sort_keys=True)


def run_il_task(spec: dict) -> dict:
    """One episode as a task of :mod:`lidarnav.eval.runner` (local processes or Ray): the spec carries the episode,
    the controller (name, model, params) and the configuration; the controller is built once per process."""
    cfg = ILEvalConfig(**spec["config"])
    e = dict(spec["episode"])
    ep = Episode(**{**e, "start": tuple(e["start"]), "goal": tuple(e["goal"])})
    key = _controller_key(spec["controller"], spec["model"], cfg.robot, spec["params"])
    if key not in _CONTROLLERS:
        try:
            import torch

            torch.set_num_threads(1)
        except ModuleNotFoundError:  # an install without the learning extra (classic or ONNX controllers)
            pass
        _CONTROLLERS[key] = build_controller(spec["controller"], spec["model"], cfg.robot, **dict(spec["params"]))
    return run_episode(ep, _CONTROLLERS[key], cfg)


def evaluate(
    episodes: list[Episode],
    controller: str = "il-cnn",
    model: str | None = None,
    config: ILEvalConfig | None = None,
    workers: int = 1,
    controller_params: dict | None = None,
    progress=None,
    record_file=None,
    backend: str = "local",
    ray_address: str | None = None,
    bar: bool = False,
) -> list[dict]:
    """Run ``episodes`` with one controller (``"classic"`` for the navigator); records in episode order.

    Each episode is one task of :func:`lidarnav.eval.runner.run_tasks`: ``backend`` ``"local"`` (this process for
    ``workers <= 1``, else ``workers`` spawned processes) or ``"ray"`` (``ray_address`` a cluster, or a local Ray
    of ``workers`` CPUs); the records do not depend on the backend nor on ``workers``. ``progress(record, done,
    total)`` is called after each episode; ``bar`` shows the runner's progress bar (ETA) on stderr. The controller
    is built once per process (in the parent first, so a bad model fails before any episode runs).
    ``record_file`` (a JSON-lines sidecar, :mod:`lidarnav.eval.records`): each finished record is appended to it,
    and a rerun with the same arguments takes the records found there and runs only the other episodes (a sidecar
    of other arguments is refused with ``CheckpointError``); the caller removes it once the results are saved."""
    from lidarnav.eval.runner import run_tasks

    cfg = config or ILEvalConfig()
    params = dict(controller_params or {})
    ctl = build_controller(controller, model, cfg.robot, **params)
    header = _record_header(episodes, controller, model, cfg, params, ctl) if record_file is not None else None
    if len({ep.index for ep in episodes}) != len(episodes):
        raise ConfigError("episodes must have distinct indices")
    _CONTROLLERS[_controller_key(controller, model, cfg.robot, params)] = ctl  # this process needs no second one
    c = asdict(cfg)
    tasks = [
        {
            "key": str(ep.index),
            "episode": asdict(ep),
            "controller": controller,
            "model": None if model is None else str(model),
            "params": params,
            "config": c,
        }
        for ep in episodes
    ]

    def each(rec: dict, done: int, total: int) -> None:
        if progress:
            progress(rec, done, total)

    recs = run_tasks(
        tasks,
        run_il_task,
        backend=backend,
        workers=int(workers),
        ray_address=ray_address,
        record_file=record_file,
        header=header,
        progress=bar,
        desc="episodes",
        on_record=each,
    )
    return recs  # each with the runner's ``task`` (its key) and ``task_sha256``


def _record_header(episodes, controller: str, model, cfg: ILEvalConfig, params: dict, ctl=None) -> dict:
    """What the records of an evaluation depend on (a resumed run must match it)."""
    import hashlib
    import json
    from pathlib import Path

    from lidarnav.eval.records import normalise

    if len({ep.index for ep in episodes}) != len(episodes):
        raise ConfigError("episodes must have distinct indices to be recorded")
    weights = None
    used = getattr(getattr(ctl, "config", None), "model", None)  # the weights the controller loaded
    if isinstance(used, str | Path):
        from lidarnav.learning.dataset import file_sha256
        from lidarnav.learning.il_controller import resolve_weights

        weights = file_sha256(resolve_weights(used))
    eps = json.dumps(normalise([asdict(ep) for ep in episodes]), sort_keys=True).encode()
    return {
        "evaluation": "il",
        "controller": controller,
        "model": None if model is None else str(model),
        "weights_sha256": weights,
        "controller_params": params,
        "config": asdict(cfg),
        "episodes": len(episodes),
        "episodes_sha256": hashlib.sha256(eps).hexdigest(),
    }


def _aggregate(recs: list[dict]) -> dict:
    n = len(recs)
    out: dict = {"episodes": n}
    for o in OUTCOMES:
        k = sum(1 for r in recs if r["outcome"] == o)
        out[o] = round(k / n, 4) if n else 0.0
        out[f"{o}_ci95"] = [round(v, 4) for v in wilson_interval(k, n)]
    errs = [r["goal_error_m"] for r in recs]
    succ = [r for r in recs if r["success"]]
    out["mean_goal_error_m"] = round(float(np.mean(errs)), 4) if errs else None
    out["mean_goal_error_success_m"] = round(float(np.mean([r["goal_error_m"] for r in succ])), 4) if succ else None
    out["path_length_m"] = round(float(np.mean([r["path_length_m"] for r in succ])), 4) if succ else None
    out["path_ratio"] = (
        round(float(np.mean([r["path_length_m"] / max(r["distance_m"], 1e-9) for r in succ])), 4) if succ else None
    )
    out["mean_time_success_s"] = round(float(np.mean([r["time_s"] for r in succ])), 3) if succ else None
    return out


def summarise(records: list[dict], **meta) -> dict:
    """The JSON summary: overall aggregates, ``per_kind``, ``world_seeds``, plus ``meta`` fields."""
    out = _aggregate(records)
    kinds = list(dict.fromkeys(r["kind"] for r in records))
    out["per_kind"] = {k: _aggregate([r for r in records if r["kind"] == k]) for k in kinds}
    out["world_seeds"] = sorted({int(r["world_seed"]) for r in records})
    out.update(meta)
    return out


def paper_protocol(
    controller: str = "il-cnn",
    model: str | None = None,
    seed: int = 0,
    config: ILEvalConfig | None = None,
    workers: int = 1,
    progress=None,
    record_file=None,
    **runner,
) -> dict:
    """Run the paper's 4 x 5 experiments; returns {"records", "summary", "tables"} (tables as text).
    ``record_file`` and ``runner`` (``backend``, ``ray_address``, ``bar``): as :func:`evaluate`'s."""
    from lidarnav.eval.il_tables import paper_tables

    cfg = config or ILEvalConfig()
    eps = paper_episodes(seed, cfg)
    recs = evaluate(eps, controller, model, cfg, workers, progress=progress, record_file=record_file, **runner)
    summary = summarise(recs, controller=controller, model=model, seed=seed, protocol="paper")
    summary["per_environment"] = {
        name: _aggregate([r for r in recs if r["name"] == name]) for name in PAPER_ENVIRONMENTS
    }
    return {"records": recs, "summary": summary, "tables": paper_tables(recs, controller)}


def config_dict(cfg: ILEvalConfig) -> dict:
    return asdict(cfg)


# ---------------------------------------------------------------------------------------------------------
# command line (``lidarnav eval il`` in lidarnav/eval/cli_eval.py is a thin wrapper around this)
# ---------------------------------------------------------------------------------------------------------
def resolve_controller(controller: str, model: str | None) -> str:
    """``auto``: ``il-cnn`` / ``il-pfeiffer`` from the architecture the model file holds (``il-cnn`` without one)."""
    if controller != "auto":
        return controller
    if model is None:
        return "il-cnn"
    if str(model).lower().endswith(".onnx"):  # an exported controller: its kind is in the file's metadata
        from lidarnav.learning.onnx_net import OnnxNet

        return "il-cnn" if OnnxNet(model, threads=1).config.kind == "navcnn" else "il-pfeiffer"
    from lidarnav.learning.il_controller import resolve_weights
    from lidarnav.learning.train_il import load_weights

    net, _ = load_weights(resolve_weights(model))
    return "il-cnn" if net.config.kind == "navcnn" else "il-pfeiffer"


def summary_text(s: dict) -> str:
    """A small terminal table of a :func:`summarise` result (overall, then one row per kind)."""

    def ci(d, k):
        lo, hi = d[f"{k}_ci95"]
        return f"{d[k]:.3f} [{lo:.2f},{hi:.2f}]"

    def num(v, fmt="{:.2f}"):
        return "-" if v is None else fmt.format(v)

    head = (
        f"{'':<10} {'n':>4}  {'success [95% CI]':>19}  {'collision [95% CI]':>19}  {'timeout':>7}  "
        f"{'stopped':>7}  {'goal err':>8}  {'path (succ)':>11}"
    )
    lines = [
        f"lidarnav eval il: controller {s.get('controller')}, model {s.get('model')}, seed {s.get('seed')}, "
        f"localization {s.get('localization')}, realism {'on' if s.get('realism') else 'off'}",
        head,
        "-" * len(head),
    ]
    for name, d in [("all", s), *s["per_kind"].items()]:
        lines.append(
            f"{name:<10} {d['episodes']:>4}  {ci(d, 'success'):>19}  {ci(d, 'collision'):>19}  {d['timeout']:>7.3f}  "
            f"{d['stopped']:>7.3f}  {num(d['mean_goal_error_m']):>8}  {num(d['path_length_m']):>11}"
        )
    return "\n".join(lines)


def run_cli(
    model: str | None,
    kinds: str,
    episodes: int,
    seed: int,
    controller: str = "auto",
    workers: int = 1,
    localization: str = "scan_matching",
    paper: bool = False,
    out=None,
    progress=None,
    overrides: dict | None = None,
    ideal: bool = False,
    privileged_map: bool = False,
    worlds=None,
    ray: bool = False,
    ray_address: str | None = None,
    bar: bool = False,
) -> tuple[str, dict]:
    """Everything ``lidarnav eval il`` does; returns (human-readable text, JSON summary). ``overrides``: fields
    of :class:`ILEvalConfig` (``--set time_base=10``). ``ray`` / ``ray_address``: the episodes as Ray tasks (a
    local Ray of ``workers`` CPUs, or the cluster at the address), the same records as local processes give.
    With ``out``, finished records go to ``out.partial.jsonl`` as they come (:mod:`lidarnav.eval.records`): a
    killed run rerun with the same arguments resumes from them and writes the same records; the sidecar is
    removed once ``out`` is written."""
    import dataclasses
    import json

    from lidarnav.fileio import atomic_write_text

    known = {f.name for f in dataclasses.fields(ILEvalConfig)}
    bad = sorted(set(overrides or {}) - known)
    if bad:
        raise ConfigError(f"--set: unknown ILEvalConfig field(s) {', '.join(bad)}; known: {', '.join(sorted(known))}")
    cond = {"localization": localization}
    if ideal:
        cond["realism"] = False
    if privileged_map:
        cond["classic_map"] = "true"
    cfg = ILEvalConfig(**{**cond, **(overrides or {})})
    name = resolve_controller(controller, model)
    wall0 = time.perf_counter()
    from lidarnav.eval.records import discard, partial_path

    sidecar = None if out is None else partial_path(out)
    runner = {"backend": "ray" if (ray or ray_address) else "local", "ray_address": ray_address, "bar": bar}
    if paper:
        res = paper_protocol(name, model, seed, cfg, workers, progress=progress, record_file=sidecar, **runner)
        recs, summary, text = res["records"], res["summary"], res["tables"]
    else:
        if worlds:
            eps = make_world_episodes(worlds, episodes, seed, cfg)
        else:
            eps = make_episodes(kinds.split(","), episodes, seed, cfg)
        recs = evaluate(eps, name, model, cfg, workers, progress=progress, record_file=sidecar, **runner)
        summary = summarise(recs, controller=name, model=model, seed=seed)
        text = ""
    summary.update(
        localization=cfg.localization,
        realism=cfg.realism,
        classic_map=cfg.classic_map,
        workers=workers,
        backend=runner["backend"] if not ray_address else f"ray ({ray_address})",
        wall_s=round(time.perf_counter() - wall0, 2),
    )
    text = "\n\n".join(t for t in (text, summary_text(summary)) if t)
    if out is not None:
        atomic_write_text(
            out, json.dumps({"summary": summary, "config": config_dict(cfg), "records": recs}, indent=1) + "\n"
        )
        discard(sidecar)  # the results are in place: a later run evaluates afresh
    return text, summary
