"""Paper 002 commands: ``lidarnav dataset fusion``, ``train fusion``, ``eval fusion``, ``eval fusion-laps``.

Examples::

    lidarnav dataset fusion --out out/fusion/train --worlds 10 --seed 1
    lidarnav dataset fusion --out out/fusion/test --worlds 4 --seed 1 --split test
    lidarnav train fusion --data out/fusion/train --arch gated_dropout --size compact --epochs 8 --out out/fusion/gd
    lidarnav eval fusion --model fusion-gated-dropout --conditions all --seed 1 --json
    lidarnav eval fusion-laps --model fusion-gated-dropout --condition camera_off --laps 4 --seed 1 --json

Heavy imports (torch, the simulator) stay inside the commands. Importing this module registers the ``fusion-*``
controllers (:mod:`lidarnav.learning.fusion.controller`, light: torch loads when one is built).
"""

from __future__ import annotations

import json
from pathlib import Path

import typer

from lidarnav.errors import LidarnavError
from lidarnav.eval.cli_eval import eval_app
from lidarnav.learning.cli_learning import dataset_app, train_app
from lidarnav.learning.fusion import controller as _controller  # noqa: F401  (registers the fusion-* controllers)


def _fail(e: Exception) -> None:
    typer.secho(f"error: {e}", fg="red", err=True)
    raise typer.Exit(2)


@dataset_app.command("fusion")
def dataset_fusion_cmd(
    out: Path = typer.Option(..., "--out", "-o", help="dataset directory (shards + manifest.json)"),
    worlds: int = typer.Option(10, "--worlds", help="corridor_loop floors (two expert laps each: ccw + cw)"),
    seed: int = typer.Option(0, "--seed", help="train world seeds S*10^6 + i; test: 10^9 + S*1000 + i"),
    split: str = typer.Option("train", "--split", help="train | test (other generator parameters and seeds)"),
    straight_keep: float = typer.Option(0.12, "--straight-keep", help="fraction of |pwm| <= 10 % samples kept"),
    workers: int = typer.Option(1, "--workers", help="worker processes (or Ray CPUs with --ray)"),
    ray: bool = typer.Option(False, "--ray", help="run the worlds as Ray tasks"),
    json_only: bool = typer.Option(False, "--json", help="no progress bar; print only the JSON summary"),
) -> None:
    """Record paper 002's demonstrations: expert laps of corridor loops, camera + range image + PWM %."""
    from lidarnav.learning.fusion.data import ExpertLoopConfig, collect_fusion

    try:
        man = collect_fusion(
            out,
            worlds,
            seed,
            split,
            ExpertLoopConfig(straight_keep=straight_keep),
            workers,
            "ray" if ray else "local",
            progress=not json_only,
        )
    except LidarnavError as e:
        _fail(e)
    laps = man["expert_laps"]
    typer.echo(
        json.dumps(
            {
                "out": str(out),
                "samples": man["samples"],
                "classes": man["classes"],
                "expert_laps": len(laps),
                "expert_completed": sum(lap["completed"] for lap in laps),
            }
        )
    )


@train_app.command("fusion")
def train_fusion_cmd(
    data: Path = typer.Option(..., "--data", help="a `lidarnav dataset fusion` training directory"),
    out: Path = typer.Option(..., "--out", "-o", help="output directory (model.pt + model.json)"),
    arch: str = typer.Option("gated_dropout", "--arch", help="emb | conemb | gated | gated_dropout"),
    size: str = typer.Option("paper", "--size", help="paper (Tables 1-4) | compact (measured beside it)"),
    epochs: int = typer.Option(5, "--epochs"),
    batch: int = typer.Option(32, "--batch"),
    seed: int = typer.Option(0, "--seed"),
    init: Path | None = typer.Option(None, "--init", help="continue from these weights (§5.2 stage two)"),
    corrupt_fraction: float = typer.Option(0.0, "--corrupt-fraction", help="§5.2 stage two: 0.6"),
    limit: int | None = typer.Option(None, "--limit", help="only the first N samples (smoke runs)"),
    threads: int = typer.Option(1, "--threads"),
    resume: bool = typer.Option(False, "--resume", help="continue the run in --out from its last finished epoch "
                                "(same settings; --epochs may grow): the same result as an uninterrupted run"),
) -> None:
    """Train a paper-002 fusion network (Huber δ = 1, Adagrad lr 0.01)."""
    from lidarnav.learning.fusion.train import FusionTrainConfig, train_fusion

    try:
        cfg = FusionTrainConfig(
            str(data),
            arch,
            size,
            epochs,
            batch,
            0.01,
            1.0,
            seed,
            threads,
            str(init) if init else None,
            corrupt_fraction,
            limit,
        )
        rep = train_fusion(cfg, out, log=lambda s: typer.echo(s, err=True), resume=resume)
    except LidarnavError as e:
        _fail(e)
    typer.echo(json.dumps(rep))


@eval_app.command("fusion")
def eval_fusion_cmd(
    model: list[str] = typer.Option(
        ..., "--model", help="shipped name (fusion-gated-dropout, ...) or a model.pt; repeat for a table of several"
    ),
    conditions: str = typer.Option("all", "--conditions", help="all | paper (Tables 7-8's columns) | a,b,c"),
    seed: int = typer.Option(0, "--seed", help="the held-out corridor set is derived from this seed"),
    data: Path | None = typer.Option(None, "--data", help="a `dataset fusion --split test` directory instead"),
    worlds: int = typer.Option(3, "--worlds", help="floors of the held-out set when it is collected"),
    limit: int | None = typer.Option(None, "--limit", help="only the first N held-out samples"),
    json_only: bool = typer.Option(False, "--json", help="print only the JSON (last line: the first model's)"),
    out: Path | None = typer.Option(None, "--out", help="also write all results as JSON here"),
) -> None:
    """Tables 7-8: discretised accuracy and RMSE (PWM %) of each model under each corruption, held-out floors."""
    import torch

    from lidarnav.eval.fusion_eval import evaluate_offline, format_tables
    from lidarnav.fileio import atomic_write_text
    from lidarnav.learning.fusion import corrupt

    torch.set_num_threads(1)
    try:
        names = corrupt.resolve(conditions)
        res = [evaluate_offline(m, names, seed, str(data) if data else None, worlds, limit=limit) for m in model]
    except LidarnavError as e:
        _fail(e)
    if out is not None:
        atomic_write_text(out, json.dumps(res, indent=1) + "\n")
    if not json_only:
        typer.echo(format_tables(res))
    for r in res[1:]:
        typer.echo(json.dumps(r))
    typer.echo(json.dumps({k: res[0][k] for k in ("model", "samples", "conditions")}))


@eval_app.command("fusion-laps")
def eval_fusion_laps_cmd(
    model: str = typer.Option(..., "--model", help="shipped name, a model.pt, or 'expert' (the demonstrator)"),
    condition: str = typer.Option("clean", "--condition", help="a corruption condition, applied live"),
    laps: int = typer.Option(4, "--laps"),
    seed: int = typer.Option(0, "--seed", help="unseen test floors derived from this seed"),
    workers: int = typer.Option(1, "--workers"),
    ray: bool = typer.Option(False, "--ray", help="Ray tasks instead of local processes"),
    record_file: Path | None = typer.Option(None, "--records", help="resumable JSON-lines sidecar"),
    json_only: bool = typer.Option(False, "--json", help="print only the JSON summary"),
) -> None:
    """Tables 5-6: closed-loop laps of unseen corridor floors under a live corruption (realism layer on)."""
    from lidarnav.eval.fusion_eval import evaluate_laps

    try:
        rep = evaluate_laps(
            model, condition, laps, seed, workers, "ray" if ray else "local", record_file, progress=not json_only
        )
    except LidarnavError as e:
        _fail(e)
    if not json_only:
        for r in rep["records"]:
            typer.echo(
                f"  floor {r['world_seed']} dir {r['direction']:+d}: completed {r['completed']}, "
                f"collided {r['collided']}, progress {r['progress']}, std L/R {r['wall_std_left_m']:.2f} / "
                f"{r['wall_std_right_m']:.2f} m"
            )
        typer.echo(rep["conditions_used"])
    typer.echo(
        json.dumps(
            {
                k: rep[k]
                for k in (
                    "laps",
                    "completed",
                    "collisions",
                    "wall_std_left_m",
                    "wall_std_right_m",
                    "model",
                    "condition",
                    "seed",
                    "progress_mean",
                )
            }
        )
    )


@eval_app.command("fusion-saliency")
def eval_fusion_saliency_cmd(
    model: str = typer.Option("fusion-gated-dropout", "--model", help="shipped name or a model.pt"),
    data: Path = typer.Option(..., "--data", help="a `dataset fusion` directory (usually the test split)"),
    out: Path = typer.Option(Path("out/fusion/saliency"), "--out", help="directory for the PNGs"),
    count: int = typer.Option(3, "--count", help="samples: a left turn, a straight and a right turn, repeated"),
    seed: int = typer.Option(0, "--seed", help="which samples of each class"),
) -> None:
    """Figs. 9-10: guided-backprop saliency of the camera and the range image, PNG overlays."""
    import numpy as np
    import torch

    from lidarnav.eval.fusion_eval import discretise
    from lidarnav.learning.fusion.controller import resolve_fusion_weights
    from lidarnav.learning.fusion.data import load_fusion_data
    from lidarnav.learning.fusion.models import load_fusion
    from lidarnav.learning.fusion.saliency import guided_saliency, saliency_png

    torch.set_num_threads(1)
    try:
        net, stats, _ = load_fusion(resolve_fusion_weights(model))
        ds = load_fusion_data(data)
    except LidarnavError as e:
        _fail(e)
    lab = discretise(ds["pwm"])
    rng = np.random.default_rng(seed)
    written = []
    for k in range(count):
        cls = (-1, 0, 1)[k % 3]
        pool = np.flatnonzero(lab == cls)
        if pool.size == 0:
            continue
        i = int(rng.choice(pool))
        cam, lid = ds["camera"][i].astype(np.float32), ds["lidar"][i].astype(np.float32)
        cm, lm, y = guided_saliency(net, stats, cam, lid)
        name = {-1: "left", 0: "straight", 1: "right"}[cls]
        p = saliency_png(
            out / f"saliency_{k:02d}_{name}.png",
            cam,
            lid,
            cm,
            lm,
            f"{model}: sample {i} ({name}), label {ds['pwm'][i]:+.1f} %, predicted {y:+.1f} %",
        )
        written.append(str(p))
    typer.echo(json.dumps({"model": model, "png": written}))
