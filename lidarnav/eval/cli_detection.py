"""``lidarnav eval detection``: frontier and obstacle detection of the robot's own map (paper 001 Table 1, issue 20).

Example::

    lidarnav eval detection --kinds street --episodes 20 --seed 700 --workers 2 --json

Each episode: the classic navigator drives from a generated world's start to its goal on the map it builds (scan
matching, realism on); that map's obstacle and frontier cells are scored against a noise-free map of the same drive
at the true poses (precision / recall / F1, ``--tolerance`` m). See :mod:`lidarnav.eval.map_detection`. The last line
printed is one JSON object.
"""

from __future__ import annotations

import json
from pathlib import Path

import typer

from lidarnav.errors import LidarnavError
from lidarnav.eval.cli_eval import eval_app


@eval_app.command("detection")
def detection(
    kinds: str = typer.Option("street", "--kinds", help="comma-separated world kinds"),
    episodes: int = typer.Option(10, "--episodes", help="episodes per kind"),
    seed: int = typer.Option(700, "--seed", help="evaluation seed (world seeds >= 10^9)"),
    tolerance: float = typer.Option(0.10, "--tolerance", help="m: a detected and a true cell this close match"),
    workers: int = typer.Option(1, "--workers", help="worker processes"),
    records: Path = typer.Option(None, "--records", help="resumable JSON-lines record file"),
    ray: bool = typer.Option(False, "--ray", help="run the episodes as Ray tasks on a local Ray of --workers CPUs"),
    ray_address: str | None = typer.Option(None, "--ray-address", help="run them on this Ray cluster"),
    json_only: bool = typer.Option(False, "--json", help="print only the JSON summary"),
) -> None:
    """Obstacle and frontier precision / recall / F1 of the robot's own map against the true world."""
    from lidarnav.eval.map_detection import evaluate

    try:
        summary, recs = evaluate(
            [k.strip() for k in kinds.split(",") if k.strip()], episodes, seed, workers, records,
            progress=not json_only, tolerance=tolerance, backend="ray" if (ray or ray_address) else "local",
            ray_address=ray_address,
        )  # fmt: skip
    except LidarnavError as e:
        typer.secho(f"error: {e}", fg="red", err=True)
        raise typer.Exit(2) from None
    if not json_only:
        typer.echo(f"map detection, kinds {summary['kinds']}, {summary['episodes']} episodes (seed {seed}), "
                   f"tolerance {tolerance} m; map sensed, scan_matching, realism on")  # fmt: skip
        for d in ("obstacle", "frontier"):
            vals = [summary[f"{d}_{m}"] for m in ("precision", "recall", "f1")]
            typer.echo(f"  {d}: precision {vals[0]}, recall {vals[1]}, F1 {vals[2]}")
    typer.echo(json.dumps(summary))
