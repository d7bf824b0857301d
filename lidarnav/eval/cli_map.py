"""``lidarnav map``: paper 004's offline mapping (issue 22).

Examples::

    lidarnav map build --world warehouse --seed 0 --scene medium --out out/map_medium --json
    lidarnav map build --world warehouse --seed 0 --scene large --out out/map_large --no-downsample --json

Writes ``map.ply`` (3D voxel map), ``map.yaml`` + ``map.pgm`` (ROS map_server), ``map.png``, ``trajectory.csv``
and ``summary.json`` into ``--out``; the last line printed is one JSON object with ``seconds`` (offline mapping
time), ``map_iou``, ``ate_m`` and more (see :mod:`lidarnav.eval.mapbuild`).
"""

from __future__ import annotations

import json
from pathlib import Path

import typer

from lidarnav.errors import LidarnavError

map_app = typer.Typer(no_args_is_help=True, help="Mapping runs (paper 004): 3D voxel map + ROS 2D map.")

SUMMARY_KEYS = ("seconds", "map_iou", "ate_m", "rot_err_deg", "map_iou_filled", "precision_1cell", "recall_1cell",
                "map_iou_lidar_only", "loops", "keyframes", "downsample", "scene", "seed")


@map_app.callback()
def _map_group() -> None:
    """Mapping runs (paper 004): 3D voxel map + ROS 2D map."""


@map_app.command("build")
def build(
    world: str = typer.Option("warehouse", "--world", help="world kind (warehouse)"),
    seed: int = typer.Option(0, "--seed", help="world seed (and sensor / slip seeds)"),
    scene: str = typer.Option("medium", "--scene", help="small | medium | large | default (the generator's own)"),
    out: Path = typer.Option(..., "--out", "-o", help="output folder"),
    no_downsample: bool = typer.Option(False, "--no-downsample", help="turn the voxel downsampling filter off"),
    fast: bool = typer.Option(False, "--fast", help="the test-sized configuration (coarse sensors)"),
    json_only: bool = typer.Option(False, "--json", help="print only the JSON summary"),
) -> None:
    """Drive the mapping route, map offline (LiDAR odometry + depth points + loop closures in GTSAM), write
    the maps; the last line is a JSON object {"seconds", "map_iou", "ate_m", ...}."""
    from lidarnav.eval.mapbuild import config_for, run_mapbuild

    try:
        cfg = config_for(world, seed, None if scene == "default" else scene, not no_downsample, fast)
        res = run_mapbuild(cfg, out)
    except LidarnavError as e:
        typer.secho(f"error: {e}", fg="red", err=True)
        raise typer.Exit(2) from None
    s = res.summary()
    if not json_only:
        for k in SUMMARY_KEYS:
            typer.echo(f"{k:>20}: {s[k]}")
        typer.echo(f"{'files':>20}: {out}/map.ply, map.yaml, map.pgm, map.png, trajectory.csv, summary.json")
    typer.echo(json.dumps(s))
