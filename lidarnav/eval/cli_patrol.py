"""``lidarnav patrol``: inspection patrol on the robot's own map (paper 004 Table 3, issue 22).

Examples::

    lidarnav patrol --world warehouse --seed 3 --route auto --laps 2 --json
    lidarnav patrol --world warehouse --seed 3 --route route.yaml --laps 1 --map out/maps/warehouse_medium_s3

The map is the one ``lidarnav map build`` writes (``--map DIR``; without it the map is built first into
``out/maps/warehouse_<scene>_s<seed>``, or read from there when it exists). The last line printed is one JSON
object ``{"targets", "reached", "collisions", "mean_err_x_m", "mean_err_y_m", "mean_err_yaw_rad"}`` (see
:mod:`lidarnav.eval.patrol`).
"""

from __future__ import annotations

import json
from pathlib import Path

import typer

from lidarnav.cli import app
from lidarnav.errors import LidarnavError


def ensure_map(world: str, seed: int, scene: str, map_dir: Path | None, quiet: bool) -> Path:
    """The map folder: ``map_dir`` as given, or ``out/maps/warehouse_<scene>_s<seed>`` (built when missing)."""
    if map_dir is not None:
        return map_dir
    d = Path("out") / "maps" / f"{world}_{scene}_s{seed}"
    if not (d / "map.yaml").is_file():
        from lidarnav.eval.mapbuild import config_for, run_mapbuild

        if not quiet:
            typer.echo(f"building the map first: {d}", err=True)
        run_mapbuild(config_for(world, seed, scene), d)
    return d


@app.command("patrol")
def patrol(
    world: str = typer.Option("warehouse", "--world", help="world kind (warehouse)"),
    seed: int = typer.Option(0, "--seed", help="world seed (the map must be built for the same seed)"),
    route: str = typer.Option("auto", "--route", help="route YAML file of inspection points, or auto"),
    laps: int = typer.Option(1, "--laps", help="laps over the route"),
    scene: str = typer.Option("medium", "--scene", help="warehouse scene: small | medium | large"),
    map_dir: Path = typer.Option(None, "--map", help="a map build output folder (default: built / cached)"),
    points: int = typer.Option(6, "--points", help="inspection points of --route auto"),
    planner: str = typer.Option("improved_astar", "--planner", help="improved_astar | astar"),
    planar_only: bool = typer.Option(False, "--planar-only", help="no VLP-16 / depth obstacles (planar scan only)"),
    ideal: bool = typer.Option(False, "--ideal", help="realism layer off (no latency, no slip)"),
    out: Path = typer.Option(None, "--out", "-o", help="write patrol.json (every arrival) here"),
    json_only: bool = typer.Option(False, "--json", help="print only the JSON summary"),
) -> None:
    """Patrol inspection points on the map built by `map build` (map-based localisation, true-pose errors); the
    last line is a JSON object {"targets", "reached", "collisions", "mean_err_x_m", "mean_err_y_m",
    "mean_err_yaw_rad"}."""
    from lidarnav.eval.patrol import PatrolConfig, run_patrol
    from lidarnav.fileio import atomic_write_text

    def show(a) -> None:
        if not json_only:
            typer.echo(
                f"lap {a.lap + 1} {a.point:>6} {a.reason:<32} err x {a.err_x:.3f} y {a.err_y:.3f} m, "
                f"yaw {a.err_yaw:.3f} rad  ({a.time_s:.1f} s)"
            )

    try:
        pc = PatrolConfig(
            world=world, scene=scene, seed=seed, laps=laps, planner=planner, lidar3d=not planar_only, realism=not ideal
        )
        d = ensure_map(world, seed, scene, map_dir, json_only)
        res = run_patrol(pc, d, route, n_auto=points, progress=show)
    except LidarnavError as e:
        typer.secho(f"error: {e}", fg="red", err=True)
        raise typer.Exit(2) from None
    if out is not None:
        atomic_write_text(Path(out) / "patrol.json", json.dumps(res.details(), indent=2, default=str) + "\n")
    if not json_only:
        det = res.details()
        typer.echo(
            f"map {d} (scene {det['map']['scene']}, IoU {det['map']['map_iou']}, ATE {det['map']['ate_m']} m); "
            f"conditions {det['conditions']}"
        )
        if res.stopped:
            typer.echo(f"patrol stopped: {res.stopped}")
    typer.echo(json.dumps(res.summary()))
