"""``lidarnav eval``: benchmark suites from the shell.

Examples::

    lidarnav eval barn ../shared/data/barn                       # all worlds, DWA, 10 trials each
    lidarnav eval barn ../shared/data/barn --worlds 0-49 --trials 1 --workers 2 --out barn.json
    lidarnav eval barn --every 10 --param controller.max_vel_x=1.0 --json

The last line printed is one JSON object with ``worlds``, ``trials``, ``success``, ``collision``,
``timeout`` (fractions of the trials) and ``mean_score``.
"""

from __future__ import annotations

import json
from pathlib import Path

import typer

from lidarnav.errors import LidarnavError

eval_app = typer.Typer(no_args_is_help=True, help="Benchmark suites (BARN); a table, then one JSON line.")


@eval_app.callback()
def _eval_group() -> None:
    """Benchmark suites (BARN); a table, then one JSON line."""


SUMMARY_KEYS = ("worlds", "trials", "success", "collision", "timeout", "mean_score", "mean_time_success_s",
                "success_ci", "mean_score_ci", "map", "localization", "realism")


def _fail(e: Exception) -> None:
    typer.secho(f"error: {e}", fg="red", err=True)
    raise typer.Exit(2)


def parse_sets(items: list[str]) -> dict:
    """``--set field=value`` items as a dict (values read as YAML)."""
    import yaml

    sets = {}
    for it in items:
        if "=" not in it:
            raise typer.BadParameter(f"--set expects field=value, got {it!r}")
        k, v = (s.strip() for s in it.split("=", 1))
        sets[k] = yaml.safe_load(v)
    return sets


def split_params(items: list[str]) -> dict:
    """``key=value`` items (values read as YAML) as run_barn overrides: NavigatorConfig fields stay top
    level, ``controller.KEY`` and any other key go to ``controller_params``."""
    import dataclasses

    import yaml

    from lidarnav.navigation.navigator import NavigatorConfig

    nav_fields = {f.name for f in dataclasses.fields(NavigatorConfig)}
    out: dict = {}
    ctrl: dict = {}
    for it in items:
        if "=" not in it:
            raise typer.BadParameter(f"--param expects key=value, got {it!r}")
        k, v = (s.strip() for s in it.split("=", 1))
        val = yaml.safe_load(v)
        if k.startswith("controller."):
            ctrl[k.split(".", 1)[1]] = val
        elif k in nav_fields and k not in ("controller", "controller_params"):
            out[k] = val
        else:
            ctrl[k] = val
    if ctrl:
        out["controller_params"] = ctrl
    return out


def summary_table(res: dict) -> str:
    """The aggregates and the failed trials as a small text table."""
    rows = [
        ("worlds", f"{res['worlds']}"),
        ("trials", f"{res['trials']}"),
        ("success", f"{res['success']:.3f}"),
        ("  95 % interval", "[{:.3f}, {:.3f}]".format(*res.get("success_ci", (0, 0)))),
        ("collision", f"{res['collision']:.3f}"),
        ("timeout", f"{res['timeout']:.3f}"),
        ("mean score", f"{res['mean_score']:.4f}"),
        ("  95 % interval (worlds)", "[{:.3f}, {:.3f}]".format(*res.get("mean_score_ci", (0, 0)))),
        ("mean time (successes)", "-" if res["mean_time_success_s"] is None else f"{res['mean_time_success_s']:.2f} s"),
        ("wall time", f"{res['wall_s']:.1f} s"),
    ]
    w = max(len(k) for k, _ in rows)
    lines = [
        f"BARN, controller {res['controller']}, seed {res['seed']}; map {res.get('map')}, localization "
        f"{res.get('localization')}, realism {'on' if res.get('realism') else 'off'}",
        "(kinematic 2.5D simulator, not Gazebo: not directly comparable to the published Gazebo results)",
        "-" * (w + 14),
    ]
    lines += [f"{k:<{w}}  {v:>10}" for k, v in rows]
    fails = [r for r in res["records"] if not r["success"]]
    if fails:
        lines.append("failed trials (world/trial: reason at time):")
        lines += [f"  {r['world']}/{r['trial']}: {r['reason']} at {r['time_s']:.1f} s" for r in fails]
    return "\n".join(lines)


def _bar(bar: bool | None, progress: bool) -> bool:
    """The runner's progress bar: as asked, else on when stderr is a terminal and no --progress lines are printed."""
    import sys

    if bar is not None:
        return bar
    return (not progress) and sys.stderr.isatty()


@eval_app.command("barn")
def barn_cmd(
    barn_dir: Path | None = typer.Argument(None, help="BARN folder with worlds/ and path_files/ (default <data>/barn)"),
    controller: str = typer.Option("dwa", "--controller", help="dwa | pure-pursuit | any registered controller"),
    trials: int = typer.Option(10, "--trials", min=1, help="trials per world (the official test runs 10)"),
    worlds: str | None = typer.Option(None, "--worlds", help="world numbers, e.g. 0-49 or 1,5,10-20 (default: all)"),
    every: int = typer.Option(1, "--every", min=1, help="only every N-th of the selected worlds (quick runs)"),
    workers: int = typer.Option(1, "--workers", min=1, help="parallel processes"),
    seed: int = typer.Option(0, "--seed"),
    param: list[str] = typer.Option(
        [], "--param", help="navigator field or controller.KEY = value (repeatable), e.g. controller.max_vel_x=1.0"
    ),
    out: Path | None = typer.Option(None, "--out", "-o", help="write all records here (.json, or .csv)"),
    json_only: bool = typer.Option(False, "--json", help="print only the JSON summary"),
    progress: bool = typer.Option(False, "--progress", help="one line per finished trial on stderr"),
    privileged_map: bool = typer.Option(
        False, "--privileged-map", help="plan on the true world's map (not a real robot's knowledge; comparison)"
    ),
    ideal: bool = typer.Option(
        False, "--ideal", help="no realism layer, ground-truth pose, ideal scanner (the old conditions; comparison)"
    ),
    ray: bool = typer.Option(False, "--ray", help="run the episodes as Ray tasks on a local Ray of --workers CPUs"),
    ray_address: str | None = typer.Option(
        None, "--ray-address", help="run them on this Ray cluster (auto, ray://host:10001); same records as local"
    ),
    bar: bool | None = typer.Option(None, "--bar/--no-bar", help="progress bar with ETA on stderr (default: a tty)"),
) -> None:
    """Run the BARN benchmark under the official rules; prints a table, then one JSON summary line.

    By default the robot maps from its own scans, localises by odometry + scan matching, and the simulator's
    realism layer (latency, scan delay, motor lag, slip) is on; the official test runs 10 trials per world:
    lidarnav eval barn --trials 10 --workers 2 --json"""
    from lidarnav.data import data_path
    from lidarnav.eval.barn import find_barn_worlds, run_barn

    root = barn_dir if barn_dir is not None else data_path("barn")

    def report(rec: dict, done: int, total: int) -> None:
        status = "ok" if rec["success"] else rec["reason"]
        typer.echo(
            f"[{done}/{total}] world {rec['world']} trial {rec['trial']}: {status}, {rec['time_s']:.1f} s, "
            f"score {rec['score']:.3f}",
            err=True,
        )

    try:
        overrides = split_params(param)
        chosen = [n for n, _, _ in find_barn_worlds(root, worlds)][::every]
        res = run_barn(
            root,
            controller=controller,
            trials=trials,
            worlds=chosen,
            seed=seed,
            workers=workers,
            out=out,
            progress=report if progress else None,
            privileged_map=privileged_map,
            ideal=ideal,
            backend="ray" if (ray or ray_address) else "local",
            ray_address=ray_address,
            bar=_bar(bar, progress),
            **overrides,
        )
    except LidarnavError as e:
        _fail(e)
    if not json_only:
        typer.echo(summary_table(res))
        if out is not None:
            typer.echo(f"records -> {out}")
    summary = {k: res[k] for k in SUMMARY_KEYS}
    summary.update(controller=controller, seed=seed, workers=workers, backend=res["backend"], wall_s=res["wall_s"])
    typer.echo(json.dumps(summary))


@eval_app.command("il")
def il_cmd(
    model: str | None = typer.Option(None, "--model", help="weights path (best.pt / run folder) or shipped name"),
    kinds: str = typer.Option("corridor,hall", "--kinds", help="world kinds, comma-separated (episodes interleave)"),
    episodes: int = typer.Option(20, "--episodes", min=1, help="episodes in total, split evenly over the kinds"),
    seed: int = typer.Option(0, "--seed", min=0, help="evaluation seed S: world seeds eval_world_seed(S, i)"),
    controller: str = typer.Option("auto", "--controller", help="auto | il-cnn | il-pfeiffer | classic"),
    workers: int = typer.Option(1, "--workers", min=1, help="parallel processes"),
    localization: str = typer.Option(
        "scan_matching", "--localization", help="scan_matching (odometry + PL-ICP) | odometry | ground_truth (oracle)"
    ),
    ideal: bool = typer.Option(False, "--ideal", help="no realism layer (latency, scan delay, motor lag, slip)"),
    privileged_map: bool = typer.Option(
        False, "--privileged-map", help="the classic navigator plans on the true map (comparison)"
    ),
    paper_protocol: bool = typer.Option(False, "--paper-protocol", help="UE1-UE4 x 5 goals, Tables 2-6"),
    out: Path | None = typer.Option(None, "--out", "-o", help="write summary + per-episode records (.json)"),
    json_only: bool = typer.Option(False, "--json", help="print only the JSON summary"),
    progress: bool = typer.Option(False, "--progress", help="one line per finished episode on stderr"),
    set_: list[str] = typer.Option([], "--set", help="ILEvalConfig field=value (repeatable), e.g. time_base=10"),
    worlds: list[str] = typer.Option(
        [], "--worlds", help="given world files instead of --kinds (scene YAML/JSON, ROS map YAML, BARN .world, "
        "MovingAI .map; a folder = its world files); more paths may follow the first"),
    more_worlds: list[str] = typer.Argument(None, hidden=True),
    ray: bool = typer.Option(False, "--ray", help="run the episodes as Ray tasks on a local Ray of --workers CPUs"),
    ray_address: str | None = typer.Option(
        None, "--ray-address", help="run them on this Ray cluster (auto, ray://host:10001); same records as local"
    ),
    bar: bool | None = typer.Option(None, "--bar/--no-bar", help="progress bar with ETA on stderr (default: a tty)"),
) -> None:
    """Learned controllers (paper 000) and the classic navigator in closed loop on unseen worlds.

    Example: lidarnav eval il --model il-cnn-compact --kinds corridor,office,hall --episodes 60 --seed 0 --json
    On your own maps: lidarnav eval il --model il-cnn-scan --worlds office.yaml lab.yaml --episodes 20 --seed 1
    """
    from lidarnav.eval.il_eval import run_cli

    def report(rec: dict, done: int, total: int) -> None:
        typer.echo(f"[{done}/{total}] {rec['kind']} {rec['world_seed']}: {rec['outcome']} "
                   f"({rec['reason']}), error {rec['goal_error_m']:.2f} m, {rec['time_s']:.1f} s", err=True)

    try:
        sets = parse_sets(set_)
        if more_worlds and not worlds:
            raise typer.BadParameter(f"unexpected arguments {more_worlds} (world files go after --worlds)")
        all_worlds = [*worlds, *(more_worlds or [])]
        text, summary = run_cli(model, kinds, episodes, seed, controller, workers, localization, paper_protocol,
                                out, report if progress else None, sets, ideal=ideal, privileged_map=privileged_map,
                                worlds=all_worlds or None, ray=ray, ray_address=ray_address,
                                bar=_bar(bar, progress))
    except LidarnavError as e:
        _fail(e)
    if not json_only:
        typer.echo(text)
    typer.echo(json.dumps(summary))


@eval_app.command("compare")
def compare_cmd(
    a: Path = typer.Argument(..., help="`lidarnav eval il --out` file of controller A"),
    b: Path = typer.Argument(..., help="the same episodes, controller B"),
    json_only: bool = typer.Option(False, "--json", help="print only the JSON summary"),
) -> None:
    """Paired comparison of two evaluations of the same episodes: the episodes one succeeds in and the other does
    not, and McNemar's exact test, overall and per kind.

    Example: lidarnav eval compare scan2_s0.json scan6s_s0.json
    """
    from lidarnav.eval.il_compare import compare, compare_text, load_eval

    try:
        res = compare(load_eval(a), load_eval(b), str(a), str(b))
    except LidarnavError as e:
        _fail(e)
    if not json_only:
        typer.echo(compare_text(res))
    typer.echo(json.dumps(res))


@eval_app.command("faults")
def faults_cmd(
    controller: str = typer.Option("all", "--controller", help="all | names, comma-separated (see --list)"),
    faults: str = typer.Option("all", "--faults", help="all | fault names, comma-separated (see --list)"),
    episodes: int = typer.Option(20, "--episodes", min=1, help="episodes per cell (the same in every cell)"),
    seed: int = typer.Option(0, "--seed", min=0, help="evaluation seed: worlds and start/goal pairs"),
    kinds: str = typer.Option("corridor,office,hall", "--kinds", help="world kinds, comma-separated"),
    safety: bool = typer.Option(False, "--safety", help="the collision monitor between controller and motors"),
    workers: int = typer.Option(1, "--workers", min=1, help="parallel processes"),
    out: Path | None = typer.Option(None, "--out", "-o", help="folder: faults.json/.csv/.png + cells/ (resumable)"),
    list_: bool = typer.Option(False, "--list", help="list the registered controllers and faults, then exit"),
    json_only: bool = typer.Option(False, "--json", help="print only the JSON summary"),
    progress: bool = typer.Option(False, "--progress", help="one line per finished cell on stderr"),
    set_: list[str] = typer.Option([], "--set", help="ILEvalConfig field=value (repeatable), e.g. max_leg=8"),
    ray: bool = typer.Option(False, "--ray", help="run the episodes as Ray tasks on a local Ray of --workers CPUs"),
    ray_address: str | None = typer.Option(
        None, "--ray-address", help="run them on this Ray cluster (auto, ray://host:10001); same records as local"
    ),
    bar: bool | None = typer.Option(None, "--bar/--no-bar", help="progress bar with ETA on stderr (default: a tty)"),
) -> None:
    """Every registered controller under every registered fault, on the same episodes (realism on).

    Example: lidarnav eval faults --controller all --faults all --episodes 20 --seed 0 --safety --workers 2 --json
    """
    from lidarnav.eval.faults import fault_controllers, matrix_table, run_matrix
    from lidarnav.sim.faults import FAULTS

    if list_:
        typer.echo("controllers: " + ", ".join(fault_controllers()))
        for f in FAULTS.values():
            typer.echo(f"{f.name:22s} {f.description}")
        typer.echo(json.dumps({"controllers": list(fault_controllers()), "faults": list(FAULTS)}))
        return

    def report(cell: dict, wall: float) -> None:
        typer.echo(f"[{wall:.0f} s] {cell['controller']} / {cell['fault']}: success {cell['success']:.2f}, "
                   f"collision {cell['collision']:.2f} ({cell['episodes']} episodes)", err=True)

    try:
        sets = parse_sets(set_)
        res = run_matrix(controller, faults, episodes, seed, kinds, safety, workers, out, sets,
                         progress=report if progress else None, backend="ray" if (ray or ray_address) else "local",
                         ray_address=ray_address, bar=_bar(bar, progress))
    except LidarnavError as e:
        _fail(e)
    if not json_only:
        typer.echo(matrix_table(res))
    keys = ("controller", "fault", "applies", "episodes", "success", "collision", "timeout", "stopped",
            "mean_collision_speed_mps", "safety")
    typer.echo(json.dumps({"cells": [{k: c.get(k) for k in keys} for c in res["cells"]],
                           "settings": {k: v for k, v in res["settings"].items() if k != "config"}}))
