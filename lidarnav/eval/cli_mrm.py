"""``lidarnav eval 3dmrm`` and ``lidarnav train decision``: paper 001's explore-and-reach mission (issue 20).

Example::

    lidarnav eval 3dmrm --decider frontier --kinds street --episodes 20 --seed 1 --workers 2 --json

See :mod:`lidarnav.eval.mrm`. The last line printed is one JSON object with ``episodes``, ``success``,
``collision``, ``decision_accuracy``, ``frontier_f1``, ``obstacle_f1``, ``coverage`` (and more).
"""

from __future__ import annotations

import json
from pathlib import Path

import typer

from lidarnav.errors import LidarnavError
from lidarnav.eval.cli_eval import _fail, eval_app
from lidarnav.learning.cli_learning import train_app


@train_app.command("decision")
def train_decision_cmd(
    out: Path = typer.Option(..., "--out", help="run directory (model.zip, decision.pt, provenance.json, log.csv)"),
    timesteps: int = typer.Option(3000, "--timesteps", help="decisions in all (a resumed run counts its own)"),
    kinds: str = typer.Option("street", "--kinds", help="comma-separated world kinds (training seeds < 10^9)"),
    seed: int = typer.Option(0, "--seed", min=0, max=999),
    planar: bool = typer.Option(False, "--planar", help="map from the planar scan only (no VLP-16)"),
    resume: bool = typer.Option(False, "--resume", help="continue the run in --out"),
    localization: str = typer.Option("scan_matching", "--localization", help="scan_matching | lidar_odometry | ..."),
    demos: list[Path] = typer.Option(None, "--demos", help="eval 3dmrm --split train --trace files: DQfD"),
    pretrain_epochs: int = typer.Option(200, "--pretrain-epochs", help="DQfD: margin-loss epochs before training"),
    demo_weight: float = typer.Option(1.0, "--demo-weight", help="DQfD: the margin loss's weight in each update"),
    json_only: bool = typer.Option(False, "--json", help="print only the provenance JSON"),
) -> None:
    """Paper 001's deep-Q decision maker (SB3 DQN on the decision environment; with --demos DQfD); the last line
    is the provenance."""
    import sys

    from lidarnav.learning.rl.decision_dqn import train_decision

    try:
        prov = train_decision(out, timesteps, tuple(k.strip() for k in kinds.split(",") if k.strip()), seed,
                              lidar3d=not planar, resume=resume, command=" ".join(["lidarnav", *sys.argv[1:]]),
                              echo=(lambda *_: None) if json_only else typer.echo, localization=localization,
                              demos=demos or None, pretrain_epochs=pretrain_epochs,
                              demo_weight=demo_weight)  # fmt: skip
    except LidarnavError as e:
        _fail(e)
    typer.echo(json.dumps(prov))


@train_app.command("decision-offline")
def train_decision_offline_cmd(
    data: list[Path] = typer.Option(..., "--data", help="eval 3dmrm --trace record files (with the judge's values)"),
    out: Path = typer.Option(..., "--out", help="directory for decision.pt, log.csv and provenance.json"),
    gradient_steps: int = typer.Option(20000, "--gradient-steps", help="TD updates in all"),
    seed: int = typer.Option(0, "--seed", min=0),
    gamma: float = typer.Option(0.97, "--gamma"),
    target_update: int = typer.Option(250, "--target-update", help="updates between target-network copies"),
    pretrain_epochs: int = typer.Option(200, "--pretrain-epochs", help="DQfD: margin-loss epochs before training"),
    demo_weight: float = typer.Option(1.0, "--demo-weight", help="DQfD: the margin loss's weight in each update"),
    json_only: bool = typer.Option(False, "--json", help="print only the provenance JSON"),
) -> None:
    """Paper 001's deep-Q decision maker from logged missions (SB3's DQN updates with DQfD's margin loss on a
    replay buffer of the missions' transitions; no simulation); the last line is the provenance."""
    import sys

    from lidarnav.learning.rl.decision_offline import train_decision_offline

    try:
        prov = train_decision_offline(out, data, gradient_steps, seed, gamma=gamma,
                                      target_update_interval=target_update, demo_weight=demo_weight,
                                      pretrain_epochs=pretrain_epochs, command=" ".join(["lidarnav", *sys.argv[1:]]),
                                      echo=(lambda *_: None) if json_only else typer.echo)  # fmt: skip
    except LidarnavError as e:
        _fail(e)
    typer.echo(json.dumps(prov))


@train_app.command("decision-sup")
def train_decision_sup_cmd(
    arch: str = typer.Option("dnn", "--arch", help="dnn | rnn | lstm"),
    data: list[Path] = typer.Option(..., "--data", help="eval 3dmrm --split train --trace record files"),
    val: list[Path] = typer.Option(..., "--val", help="held-out record files (other worlds)"),
    out: Path = typer.Option(..., "--out", help="directory for decider.pt and provenance.json"),
    epochs: int = typer.Option(30, "--epochs"),
    seed: int = typer.Option(0, "--seed"),
) -> None:
    """Paper 001 Table 2's supervised baselines on the oracle's labels; the last line is the held-out metrics."""
    import sys

    from lidarnav.learning.decision_sup import train_supervised

    try:
        prov = train_supervised(arch, data, val, out, epochs=epochs, seed=seed,
                                command=" ".join(["lidarnav", *sys.argv[1:]]))  # fmt: skip
    except LidarnavError as e:
        _fail(e)
    typer.echo(json.dumps({"arch": arch, **prov["val_metrics"], "train_missions": prov["train_missions"],
                           "val_missions": prov["val_missions"]}))  # fmt: skip


@eval_app.command("3dmrm")
def mrm(
    decider: str = typer.Option("frontier", "--decider",
                                help="normal | search | avoid | oracle | frontier | dqn | dnn | rnn | lstm"),
    model: Path = typer.Option(None, "--model", help="dqn / dnn / rnn / lstm: the trained weights file (or its dir)"),
    split: str = typer.Option("test", "--split", help="test: unseen worlds; train: training worlds (collection)"),
    trace: bool = typer.Option(False, "--trace", help="keep each decision's features, oracle label and choice"),
    explore_eps: float = typer.Option(0.0, "--explore-eps", help="share of decisions replaced by a random one"),
    kinds: str = typer.Option("street", "--kinds", help="comma-separated world kinds"),
    episodes: int = typer.Option(10, "--episodes", help="episodes per kind"),
    seed: int = typer.Option(0, "--seed", min=0, max=999, help="evaluation seed S: worlds 10^9 + S*10^6 + i"),
    workers: int = typer.Option(1, "--workers", help="worker processes"),
    planar: bool = typer.Option(False, "--planar", help="map from the planar scan only (no VLP-16)"),
    pantilt_map: bool = typer.Option(False, "--pantilt-map", help="the pan-tilt camera's frames into the 3D map"),
    ideal: bool = typer.Option(False, "--ideal", help="no realism layer"),
    localization: str = typer.Option("scan_matching", "--localization",
                                     help="scan_matching | lidar_odometry | odometry | ground_truth"),
    records: Path = typer.Option(None, "--records", help="resumable JSON-lines record file"),
    ray: bool = typer.Option(False, "--ray", help="run the episodes as Ray tasks on a local Ray of --workers CPUs"),
    ray_address: str | None = typer.Option(None, "--ray-address", help="run them on this Ray cluster"),
    json_only: bool = typer.Option(False, "--json", help="print only the JSON summary"),
) -> None:
    """Explore an unknown world and reach its goal; success, collision, coverage, map F1, decision accuracy."""
    from lidarnav.eval.mrm import evaluate_mrm

    try:
        summary, recs = evaluate_mrm(
            decider, tuple(k.strip() for k in kinds.split(",") if k.strip()), episodes, seed, workers,
            realism=not ideal, localization=localization, lidar3d=not planar, record_file=records,
            progress=not json_only, backend="ray" if (ray or ray_address) else "local", ray_address=ray_address,
            model=model, split=split, trace=trace, explore_eps=explore_eps, pantilt=pantilt_map,
        )  # fmt: skip
    except LidarnavError as e:
        _fail(e)
    if not json_only:
        typer.echo(f"3dmrm {decider}{' (privileged: the oracle sees the true world)' if summary['privileged'] else ''}"
                   f", kinds {summary['kinds']}, {summary['episodes']} episodes (seed {seed}); map "
                   f"{summary['map']}, {localization}, realism {'off' if ideal else 'on'}")  # fmt: skip
        for r in recs:
            typer.echo(f"  {r['kind']} {r['world_seed']}: {r['outcome']} ({r['reason']}), {r['time_s']} s, coverage "
                       f"{r['coverage']}, decisions {r['decisions']} accuracy {r['decision_accuracy']}")  # fmt: skip
    typer.echo(json.dumps(summary))


@eval_app.command("decisions")
def decisions_cmd(
    data: list[Path] = typer.Option(..., "--data", help="held-out eval 3dmrm --split train --trace record files"),
    model: list[Path] = typer.Option(..., "--model", help="a DQN run's or supervised decider's directory / file"),
    json_only: bool = typer.Option(False, "--json", help="print only the JSON result"),
) -> None:
    """Trained deciders on the same held-out decisions: accuracy against the oracle, RMSE, loss, paired McNemar."""
    from lidarnav.learning.decision_eval import score_decisions

    try:
        res = score_decisions(model, data)
    except LidarnavError as e:
        _fail(e)
    if not json_only:
        typer.echo(f"{res['decisions']} held-out decisions in {res['missions']} missions, labels {res['labels']}; "
                   f"majority '{res['majority']['label']}' {res['majority']['accuracy']:.4f}")  # fmt: skip
        for m, r in res["models"].items():
            typer.echo(f"  {r['kind']:5s} {m}: accuracy {r['accuracy']:.4f}  rmse {r['rmse']:.4f}  loss {r['loss']:.4f}"
                       f"  per label {r['per_label_accuracy']}")  # fmt: skip
        for pr in res["paired"]:
            typer.echo(f"  {pr['a']} vs {pr['b']}: only {pr['only_a']} / {pr['only_b']}, McNemar p = {pr['p']}")
    typer.echo(json.dumps(res))
