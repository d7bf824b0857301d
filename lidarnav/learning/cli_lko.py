"""``lidarnav eval il-lko``: the leave-kind-out protocol of the imitation-learned navigator (issue 26).

Examples::

    lidarnav eval il-lko --config configs/lko/baseline.yaml --workers 2
    lidarnav eval il-lko --config configs/lko/baseline.yaml --stages eval --json

Stages ``collect`` (expert tours per kind), ``train`` (one model per fold), ``eval`` (every fold on every kind,
paired episodes, classic navigator beside them); each resumes what a killed run left. The last line printed is
the matrix as one JSON object (also in ``<out>/matrix.json``). See :mod:`lidarnav.learning.lko`.
"""

from __future__ import annotations

import json
from pathlib import Path

import typer

from lidarnav.errors import LidarnavError
from lidarnav.eval.cli_eval import eval_app


@eval_app.command("il-lko")
def il_lko(
    config: Path = typer.Option(..., "--config", help="leave-kind-out YAML (configs/lko/*.yaml)"),
    stages: str = typer.Option("collect,train,eval", "--stages", help="comma-separated: collect, train, eval"),
    workers: int = typer.Option(1, "--workers", help="processes for collection and evaluation"),
    json_only: bool = typer.Option(False, "--json", help="print only the JSON matrix"),
) -> None:
    """Train on some world kinds, evaluate on all: the matrix fold x test kind, unseen cells pooled."""
    from lidarnav.learning.lko import load_lko_config, matrix_table, run

    try:
        cfg = load_lko_config(config)
        rep = run(
            cfg,
            workers,
            tuple(s.strip() for s in stages.split(",") if s.strip()),
            log=(lambda m: None) if json_only else (lambda m: typer.echo(m, err=True)),
        )
    except LidarnavError as e:
        typer.secho(f"error: {e}", fg="red", err=True)
        raise typer.Exit(2) from None
    if "matrix" not in rep:
        typer.echo(json.dumps({k: v for k, v in rep.items() if k != "config"}))
        return
    m = rep["matrix"]
    if not json_only:
        typer.echo(
            f"leave-kind-out {m['name']}: {m['episodes_per_cell']} episodes per cell (eval seed {m['eval_seed']}), "
            f"localization {m['localization']}, realism {'on' if m['realism'] else 'off'}; bold = kind not trained on"
        )
        typer.echo(matrix_table(m))
    typer.echo(json.dumps({k: v for k, v in m.items() if k != "config"}))
