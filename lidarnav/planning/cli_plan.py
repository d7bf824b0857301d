"""``lidarnav plan ...``: global-planner commands (a typer sub-app, registered by :mod:`lidarnav.cli`).

Example::

    lidarnav plan movingai ../shared/data/movingai/dao/arena.map --planner improved-astar --json
"""

from __future__ import annotations

import json
from pathlib import Path

import typer

from lidarnav.errors import LidarnavError

plan_app = typer.Typer(no_args_is_help=True, help="Global planning: grid A* / improved A* benchmarks.")


@plan_app.callback()
def _plan() -> None:
    """Global planning: grid A* / improved A* benchmarks."""


@plan_app.command("movingai")
def plan_movingai(
    map_path: Path = typer.Argument(..., help="MovingAI .map file"),
    scen: Path | None = typer.Argument(None, help="its .scen file (default: MAP.scen)"),
    planner: str = typer.Option("astar", "--planner", help="astar | improved-astar | dijkstra"),
    limit: int | None = typer.Option(None, "--limit", help="at most this many scenarios, spread over the file"),
    step: int = typer.Option(1, "--step", help="every STEP-th scenario"),
    json_only: bool = typer.Option(False, "--json", help="print only the JSON record"),
) -> None:
    """Run a MovingAI map's scenarios and compare the path lengths with the optimal ones (JSON last)."""
    from lidarnav.eval.movingai import run_movingai

    try:
        rec = run_movingai(map_path, scen, planner, limit, step=step)
    except (LidarnavError, OSError) as e:
        typer.secho(f"error: {e}", fg="red", err=True)
        raise typer.Exit(2) from None
    if not json_only:
        typer.echo(
            f"{rec['map']} {rec['planner']}: {rec['optimal_matches']} / {rec['problems']} optimal "
            f"({rec['solved']} solved), mean length ratio {rec['mean_length_ratio']:.5f}, "
            f"median {rec['median_ms']:.3f} ms, median {rec['median_expansions']:.0f} expansions"
        )
    typer.echo(json.dumps(rec))
