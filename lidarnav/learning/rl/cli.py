"""Commands of the TD3 stage (registered through ``lidarnav.cli.COMMAND_MODULES``; heavy imports inside):

lidarnav train td3 --config configs/td3/fast.yaml [--resume]
lidarnav eval rl --model td3-nav --episodes 1000 --seed 7 --workers 2 --json
lidarnav eval explore --controller td3-idle --kinds maze,office,hall --episodes 200 --seed 7 --json
"""

from __future__ import annotations

import json
from pathlib import Path

import typer

from lidarnav.cli import app
from lidarnav.errors import LidarnavError
from lidarnav.eval.cli_eval import eval_app
from lidarnav.learning.cli_learning import train_app


def _fail(e: Exception) -> None:
    typer.secho(f"error: {e}", fg="red", err=True)
    raise typer.Exit(2)


@train_app.command("td3")
def train_td3(
    config: Path = typer.Option(..., "--config", help="YAML of TD3TrainConfig fields (configs/td3/*.yaml)"),
    resume: bool = typer.Option(False, "--resume", help="continue the run in the config's run_dir"),
    no_progress: bool = typer.Option(False, "--no-progress", help="no progress bar (a line per log row)"),
    total_steps: int | None = typer.Option(None, "--total-steps", min=1, help="override total_steps"),
) -> None:
    """Train TD3 (paper 003) on VecSim; log.csv, best.pt / last.pt, checkpoint.zip in run_dir; last line JSON."""
    from lidarnav.learning.rl.config import TD3TrainConfig, load_config

    try:
        over = {"total_steps": total_steps} if total_steps else {}
        if resume:
            cfg = load_config(config, **over)
            saved = Path(cfg.run_dir) / "config.yaml"
            if saved.is_file():  # what the run was started with (a later total_steps may extend it)
                base = load_config(saved, **over)
                cfg = TD3TrainConfig(**{**base.__dict__, "total_steps": cfg.total_steps})
        else:
            cfg = load_config(config, **over)
        from lidarnav.learning.rl.train import train

        row = train(cfg, resume=resume, progress=not no_progress, echo=typer.echo)
    except LidarnavError as e:
        _fail(e)
    typer.echo(json.dumps({"run_dir": cfg.run_dir, **row}))


@eval_app.command("rl")
def eval_rl(
    model: str = typer.Option("td3-nav", "--model", help="shipped name (td3-nav) or a TD3 weights file / run dir"),
    episodes: int = typer.Option(1000, "--episodes", min=1),
    seed: int = typer.Option(0, "--seed", min=0, max=999, help="evaluation seed S: worlds 10^9 + S*10^6 + i"),
    workers: int = typer.Option(1, "--workers", min=1, help="local processes"),
    kinds: str | None = typer.Option(None, "--kinds", help="world kinds (default: the model's training kinds)"),
    pool: int = typer.Option(100, "--pool", min=1, help="worlds in the evaluation pool"),
    chunk: int = typer.Option(100, "--chunk", min=1, help="episodes per task (robots stepped together)"),
    localization: str = typer.Option("odometry", "--localization", help="odometry (estimated pose) | ground_truth"),
    ideal: bool = typer.Option(False, "--ideal", help="no realism layer"),
    records: Path | None = typer.Option(None, "--records", help="resumable JSON-lines record file"),
    ray: bool = typer.Option(False, "--ray", help="run the episodes as Ray tasks on a local Ray of --workers CPUs"),
    ray_address: str | None = typer.Option(None, "--ray-address", help="run them on this Ray cluster"),
    json_only: bool = typer.Option(False, "--json", help="print only the JSON summary"),
) -> None:
    """A TD3 model on random start/goal episodes in unseen worlds; the last line is
    {"episodes", "success", "collision", "timeout", "mean_time_s"}."""
    from lidarnav.learning.rl.evaluate import evaluate_rl

    try:
        ks = tuple(k.strip() for k in kinds.split(",") if k.strip()) if kinds else None
        summary, _ = evaluate_rl(model, episodes, seed, workers, ks, pool, chunk, localization, not ideal, records,
                                 progress=not json_only, backend="ray" if (ray or ray_address) else "local",
                                 ray_address=ray_address)  # fmt: skip
    except LidarnavError as e:
        _fail(e)
    if not json_only:
        typer.echo(f"{model}: {summary['episodes']} episodes, unseen worlds of seed {seed} ({pool} worlds), "
                   f"localization {localization}, realism {'off' if ideal else 'on'}")  # fmt: skip
    typer.echo(json.dumps(summary))


@eval_app.command("explore")
def eval_explore(
    controller: str = typer.Option("td3-idle", "--controller", help="td3-idle | td3 | dwa-idle | classic | frontier"),
    kinds: str = typer.Option("maze,office,hall", "--kinds", help="comma-separated world kinds"),
    episodes: int = typer.Option(200, "--episodes", min=1),
    seed: int = typer.Option(0, "--seed", min=0, max=999, help="evaluation seed S: worlds 10^9 + S*10^6 + i"),
    workers: int = typer.Option(1, "--workers", min=1, help="local processes"),
    model: str = typer.Option("td3-nav", "--model", help="TD3 weights for td3 / td3-idle"),
    robot: str = typer.Option("p3dx", "--robot"),
    localization: str = typer.Option("scan_matching", "--localization", help="scan_matching | odometry | ground_truth"),
    ideal: bool = typer.Option(False, "--ideal", help="no realism layer"),
    lidar3d: bool = typer.Option(False, "--lidar3d", help="the VLP-16 into the map, ground removed (street worlds)"),
    records: Path | None = typer.Option(None, "--records", help="resumable JSON-lines record file"),
    ray: bool = typer.Option(False, "--ray", help="run the episodes as Ray tasks on a local Ray of --workers CPUs"),
    ray_address: str | None = typer.Option(None, "--ray-address", help="run them on this Ray cluster"),
    json_only: bool = typer.Option(False, "--json", help="print only the JSON summary"),
) -> None:
    """Far goals in unknown worlds (sensed map, estimated pose); the last line is
    {"episodes", "success", "collision", "timeout", "mean_path_m", "mean_time_s", "mean_coverage"}."""
    from lidarnav.learning.rl.explore import evaluate_explore, summarise_explore

    try:
        ks = tuple(k.strip() for k in kinds.split(",") if k.strip())
        summary, recs = evaluate_explore(controller, ks, episodes, seed, workers, model, robot, not ideal,
                                         localization, records, lidar3d=lidar3d, progress=not json_only,
                                         backend="ray" if (ray or ray_address) else "local",
                                         ray_address=ray_address)  # fmt: skip
    except LidarnavError as e:
        _fail(e)
    if not json_only:
        for k in ks:
            rk = [r for r in recs if r["kind"] == k]
            if rk:
                s = summarise_explore(rk)
                why = sorted({r["reason"] for r in rk if not r["success"]})
                fails = ", ".join(why) or "-"
                typer.echo(f"{controller} {k}: {s['episodes']} episodes, success {s['success']}, collision "
                           f"{s['collision']}, mean path {s['mean_path_m']} m, coverage {s['mean_coverage']}; "
                           f"failures: {fails}")  # fmt: skip
    typer.echo(json.dumps(summary))


@app.command("export-rl")
def export_rl(
    model: str = typer.Option("td3-nav", "--model", help="shipped name (td3-nav) or a TD3 weights file"),
    out: Path = typer.Option(..., "-o", "--out", help="TorchScript file (.ts)"),
    inputs: int = typer.Option(200, "--inputs", min=1, help="recorded observations compared"),
    seed: int = typer.Option(0, "--seed", min=0, max=999, help="held-out world seed S of the recording"),
    tolerance: float = typer.Option(1e-5, "--tolerance"),
    json_only: bool = typer.Option(False, "--json", help="print only the JSON record"),
) -> None:
    """Export a TD3 actor to TorchScript, compared with eager PyTorch; batch-1 step ms; last line JSON."""
    from lidarnav.learning.rl.export import export_torchscript

    try:
        rec = export_torchscript(model, out, inputs, seed, tolerance)
    except LidarnavError as e:
        _fail(e)
    if not json_only:
        typer.echo(f"{model} -> {out}: max |ts - eager| {rec['max_abs_diff']:.2e} over {rec['inputs']} inputs, "
                   f"controller step {rec['controller_step_ms_median']:.3f} ms (median, batch 1)")  # fmt: skip
    typer.echo(json.dumps(rec))
    if not rec["ok"]:
        raise typer.Exit(1)
