"""``lidarnav eval obstacles``: paper 004 Fig. 12 — floor-level obstacles, 3D pipeline against a 2D LiDAR (issue 22).

Examples::

    lidarnav eval obstacles --sensor 3d --episodes 200 --seed 1000 --workers 2 --json
    lidarnav eval obstacles --sensor 2d --episodes 200 --seed 1000 --dynamic --workers 2 --json

Episodes ``seed .. seed + episodes - 1`` (world seeds, the same for both sensors; see :mod:`lidarnav.eval.obstacles`).
``--records FILE`` makes the run resumable (a JSON-lines sidecar). The last line printed is one JSON object
``{"episodes", "success", "collision", "timeout", ...}`` (rates; ``n_success`` ... are the counts).
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import typer

from lidarnav.errors import LidarnavError
from lidarnav.eval.cli_eval import eval_app


@eval_app.command("obstacles")
def obstacles(
    sensor: str = typer.Option("3d", "--sensor", help="3d (VLP-16 + depth camera) | 2d (planar LiDAR at 0.35 m)"),
    episodes: int = typer.Option(20, "--episodes", help="number of episodes"),
    seed: int = typer.Option(1000, "--seed", help="first world seed"),
    dynamic: bool = typer.Option(False, "--dynamic", help="add walking people and moving forklifts"),
    workers: int = typer.Option(1, "--workers", help="worker processes"),
    records: Path = typer.Option(None, "--records", help="resumable JSON-lines record file"),
    safety: bool = typer.Option(False, "--safety", help="the collision monitor before the motors (recoveries too)"),
    ray: bool = typer.Option(False, "--ray", help="run the episodes as Ray tasks on a local Ray of --workers CPUs"),
    ray_address: str | None = typer.Option(None, "--ray-address", help="run them on this Ray cluster"),
    lanes_anywhere: bool = typer.Option(
        False, "--forklift-lanes-anywhere",
        help="episodes before the lane rule: a forklift lane may cross the goal (for comparison with old figures)",
    ),
    json_only: bool = typer.Option(False, "--json", help="print only the JSON summary"),
) -> None:
    """Floor-level obstacles (pallets, forks, boxes 0.1-0.3 m) in generated warehouses; the last line is a JSON
    object {"episodes", "success", "collision", "timeout"}."""
    from lidarnav.eval.obstacles import evaluate

    try:
        summary, recs = evaluate(
            sensor, episodes, seed, dynamic, workers, records, progress=not json_only, safety=safety,
            backend="ray" if (ray or ray_address) else "local", ray_address=ray_address,
            lanes="anywhere" if lanes_anywhere else "clear_of_goal",
        )  # fmt: skip
    except LidarnavError as e:
        typer.secho(f"error: {e}", fg="red", err=True)
        raise typer.Exit(2) from None
    if not json_only:
        hits = Counter(r["hit"].split("_")[0].rstrip("0123456789") or r["hit"] for r in recs if r["hit"])
        typer.echo(
            f"sensor {sensor}, {'dynamic' if dynamic else 'static'}, world seeds {seed}..{seed + episodes - 1}"
            f" (small warehouse + 3 floor-level obstacles); map sensed, localisation scan_matching, realism on"
        )
        typer.echo(
            f"success {summary['n_success']}, collision {summary['n_collision']}, timeout "
            f"{summary['n_timeout']} of {summary['episodes']}; collided with: {dict(hits)}"
        )
        for r in recs:
            if r["outcome"] != "success":
                typer.echo(
                    f"  seed {r['world_seed']}: {r['outcome']} ({r['reason']}{', ' + r['hit'] if r['hit'] else ''})"
                )
    typer.echo(json.dumps(summary))
