"""``lidarnav bench optimizers`` (paper 001 Fig. 6, issue 20); registered through ``COMMAND_MODULES``."""

from __future__ import annotations

from pathlib import Path

import typer

from lidarnav.cli import bench_app
from lidarnav.errors import LidarnavError


@bench_app.command("optimizers")
def bench_optimizers(
    seeds: int = typer.Option(10, "--seeds", min=1, help="optimiser seeds per algorithm"),
    population: int = typer.Option(15, "--population", min=2),
    iterations: int = typer.Option(40, "--iterations", min=1),
    kind: str = typer.Option("street", "--kind", help="world kind the sequence is recorded in"),
    scenario: int = typer.Option(0, "--scenario", help="world / sensor-error seed of the recorded sequence"),
    sweeps: int = typer.Option(4, "--sweeps", min=2, help="consecutive VLP-16 sweeps in the fitness"),
    out: Path | None = typer.Option(None, "--out", help="folder for fig6_fitness_vs_iteration.png and the JSON"),
    json_only: bool = typer.Option(False, "--json", help="print only the JSON object"),
) -> None:
    """BD-GOA vs GOA, PSO, BOA, ACO on the deskew distortion fitness (§3.4); the last line is JSON."""
    from lidarnav.eval.bench_optim import main

    try:
        main(seeds, population, iterations, kind, scenario, sweeps, out, json_only)
    except LidarnavError as e:
        typer.secho(f"error: {e}", fg="red", err=True)
        raise typer.Exit(2) from None
