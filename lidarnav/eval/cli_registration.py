"""``lidarnav bench registration`` (issue 21, 3D odometry); registered through ``COMMAND_MODULES``."""

from __future__ import annotations

import os
from pathlib import Path

import typer

from lidarnav.cli import bench_app
from lidarnav.errors import LidarnavError


@bench_app.command("registration")
def bench_registration(
    json_only: bool = typer.Option(False, "--json", help="print only the JSON object"),
    out: Path | None = typer.Option(None, "--out", help="also write the JSON (indented) here"),
    tuning: bool = typer.Option(False, "--tuning", help="the six simulated sequences the defaults were chosen on"),
    sims: str | None = typer.Option(None, "--sims", help="simulated sequences KIND-SEED,... (default: held-out)"),
    sweeps: int = typer.Option(500, "--sweeps", min=2, help="sweeps per simulated sequence"),
    frames: int = typer.Option(10, "--frames", min=0, help="KITTI frames (0 = none)"),
    repeats: int = typer.Option(3, "--repeats", min=1, help="timing rounds (median reported)"),
    methods: str | None = typer.Option(None, "--methods", help="comma-separated subset of the methods"),
    no_scan_pair: bool = typer.Option(False, "--no-scan-pair", help="skip the small_gicp scan pair"),
) -> None:
    """Ours vs KISS-ICP and small_gicp, KITTI frames + simulated VLP-16 runs, one thread each; last line JSON."""
    for v in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS"):
        os.environ.setdefault(v, "1")
    from lidarnav.eval.bench_registration import main

    argv = ["--sweeps", str(sweeps), "--frames", str(frames), "--repeats", str(repeats)]
    if json_only:
        argv.append("--json")
    if out is not None:
        argv += ["--out", str(out)]
    if tuning:
        argv.append("--tuning")
    if sims is not None:
        argv += ["--sims", sims]
    if methods is not None:
        argv += ["--methods", methods]
    if no_scan_pair:
        argv.append("--no-scan-pair")
    try:
        main(argv)
    except LidarnavError as e:
        typer.secho(f"error: {e}", fg="red", err=True)
        raise typer.Exit(2) from None
