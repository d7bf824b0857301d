"""Commands of the TD3 stage (registered through ``lidarnav.cli.COMMAND_MODULES``; heavy imports inside):

    lidarnav train td3 --config configs/td3/fast.yaml [--resume]
    lidarnav eval rl --model td3-nav --episodes 1000 --seed 7 --workers 2 --json
    lidarnav eval explore --controller td3-idle --kinds maze,office,hall --episodes 200 --seed 7 --json
"""

from __future__ import annotations

import json
from pathlib import Path

import typer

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
