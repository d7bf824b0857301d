"""``lidarnav slam``: 2D SLAM front end on recorded logs (CARMEN ``.clf``/``.clf.bz2``, ROS1 and ROS 2 bags).

Examples::

    lidarnav slam eval ../shared/data/radish/intel.clf.bz2 ../shared/data/radish/intel.relations --mode scan-matching
    lidarnav slam eval ../shared/data/radish/fr079.clf.bz2 ../shared/data/radish/fr079.relations --mode odometry --json
    lidarnav slam run ../shared/data/radish/intel.clf.bz2 -o intel.png --poses intel_poses.txt --ros-map intel.yaml
    lidarnav slam run ../shared/data/rosbags/mit-csail.sort.bag -o mit.png --poses mit.txt

Modes: ``odometry`` (wheel odometry alone), ``scan-matching`` (PL-ICP LiDAR odometry against keyframes) and
``slam`` (pose graph with loop closure, :func:`lidarnav.slam.slam2d.run_slam`). ``eval`` prints a table and, as its
last line, one JSON object with ``relations``, ``trans_mean_m``, ``trans_std_m``, ``rot_mean_deg``, ``rot_std_deg``,
``realtime_factor`` (log duration / pose-estimation time; reading the file is not counted), the short/long-gap
split and counts; in ``slam`` mode also ``loops_accepted``, ``loops_refused``, ``diagnosis`` (closure counts by
outcome, front-end / loop edge chi² after optimisation, warnings) and ``closures`` (the accepted ones and those
refused after passing the match scores, with their scores). ``--diagnose DIR`` writes every candidate to
``DIR/closures.json`` and the map with the closures drawn to ``DIR/map.png``.
"""

from __future__ import annotations

import json
import math
import time
from enum import StrEnum
from pathlib import Path

import numpy as np
import typer

from lidarnav.errors import LidarnavError

slam_app = typer.Typer(no_args_is_help=True, help="2D SLAM on laser logs: run (map + poses) and eval (relations).")


@slam_app.callback()
def _slam_group() -> None:
    """2D SLAM on laser logs: run (map + poses) and eval (Kuemmerle relations)."""


class Mode(StrEnum):
    odometry = "odometry"
    scan_matching = "scan-matching"
    slam = "slam"


SUMMARY_KEYS = ("relations", "trans_mean_m", "trans_std_m", "rot_mean_deg", "rot_std_deg", "realtime_factor")


def _fail(e: Exception) -> None:
    typer.secho(f"error: {e}", fg="red", err=True)
    raise typer.Exit(2)


def _read(log_path: Path, scan_topic: str | None, odom_topic: str | None, max_scans: int | None):
    from lidarnav.io.laserlog import read_laser_log

    kw: dict = {"max_scans": max_scans}
    if log_path.name.lower().endswith((".bag", ".mcap", ".db3")) or log_path.is_dir():
        kw.update(scan_topic=scan_topic, odom_topic=odom_topic)
    return read_laser_log(log_path, **kw)


def estimate_poses(log, mode: Mode, on_pose=None, diagnose: Path | None = None) -> tuple[np.ndarray, float, dict]:
    """(N, 3) base poses for ``mode``, the processing time (s) and extra info for the summary; in ``slam`` mode the
    info holds the loop closures accepted and refused and the run's diagnosis, and ``diagnose`` (a directory) gets
    ``closures.json`` and ``map.png`` (:func:`lidarnav.slam.diagnose.write_diagnosis`, not timed)."""
    t0 = time.perf_counter()
    info: dict = {}
    if mode == Mode.odometry:
        poses = log.odometry.copy()
        if on_pose:
            for k, p in enumerate(poses):
                on_pose(k, p)
    elif mode == Mode.scan_matching:
        from lidarnav.slam.odometry import run_odometry

        res = run_odometry(log, progress=on_pose)
        poses = res.poses
        info = {"match_valid_ratio": float(res.valid.mean()), "keyframes": int(res.keyframe.sum())}
    else:
        try:
            from lidarnav.slam.slam2d import run_slam
        except ModuleNotFoundError as e:
            raise LidarnavError(
                f"--mode slam needs lidarnav.slam.slam2d.run_slam, which is not available in this checkout ({e})"
            ) from e
        result = run_slam(log)
        poses = np.asarray(result.poses, dtype=float)
        if poses.shape != (len(log.scans), 3):
            raise LidarnavError(f"run_slam returned poses of shape {poses.shape}, expected ({len(log.scans)}, 3)")
        if on_pose:
            for k, p in enumerate(poses):
                on_pose(k, p)
        from lidarnav.slam.diagnose import closures_summary

        info = {"keyframes": int(len(result.keyframes)), "loops_accepted": len(result.loops),
                "loops_refused": sum(c.status == "refused" for c in result.closures), **closures_summary(result)}
        for w in result.diagnosis.get("warnings", []):
            typer.secho(f"warning: {w}", fg="yellow", err=True)
    dt = time.perf_counter() - t0
    if diagnose is not None:
        if mode != Mode.slam:
            raise LidarnavError("--diagnose needs --mode slam")
        from lidarnav.slam.diagnose import write_diagnosis

        info["diagnosis_files"] = write_diagnosis(diagnose, log, result)
    return poses, dt, info


def _fmt(v) -> str:
    return f"{v:.4f}" if isinstance(v, float) else str(v)


def _table(summary: dict, title: str) -> None:
    from rich.console import Console
    from rich.table import Table

    t = Table(title=title)
    t.add_column("relations")
    for c in ("count", "trans mean (m)", "trans std (m)", "rot mean (deg)", "rot std (deg)"):
        t.add_column(c, justify="right")
    for name, s in (("all", summary), ("short gap (< 2 s)", summary["short_gap"]), ("long gap", summary["long_gap"])):
        t.add_row(name, str(s["relations"]), _fmt(s["trans_mean_m"]), _fmt(s["trans_std_m"]), _fmt(s["rot_mean_deg"]),
                  _fmt(s["rot_std_deg"]))
    Console(width=110).print(t)


@slam_app.command("eval")
def eval_cmd(
    log_path: Path = typer.Argument(..., help="CARMEN .clf/.clf.bz2 log, ROS1 .bag or ROS 2 bag"),
    relations: Path = typer.Argument(..., help="Kuemmerle .relations file of the log"),
    mode: Mode = typer.Option(Mode.scan_matching, "--mode", help="odometry | scan-matching | slam"),
    json_out: bool = typer.Option(False, "--json", help="print only the JSON line"),
    max_scans: int | None = typer.Option(None, "--max-scans", help="use only the first N scans"),
    scan_topic: str | None = typer.Option(None, help="ROS bag LaserScan topic (auto)"),
    odom_topic: str | None = typer.Option(None, help="ROS bag Odometry topic (auto)"),
    diagnose: Path | None = typer.Option(None, "--diagnose", help="slam mode: write closures.json and map.png "
                                         "(closures drawn) into this directory"),
) -> None:
    """Relation error (Kuemmerle et al. 2009) of wheel odometry, scan matching or full SLAM on a log."""
    from lidarnav.slam.relations import evaluate_relations, read_relations

    try:
        t_read = time.perf_counter()
        log = _read(log_path, scan_topic, odom_topic, max_scans)
        read_s = time.perf_counter() - t_read
        rels = read_relations(relations, log.times)
        if len(rels) == 0:
            raise LidarnavError(f"{relations}: no relation matches a scan time of {log_path}")
        poses, dt, info = estimate_poses(log, mode, diagnose=diagnose)
        summary = evaluate_relations(poses, rels)
    except LidarnavError as e:
        _fail(e)
        return
    out = {
        "log": str(log_path),
        "mode": mode.value,
        "scans": len(log.scans),
        **{k: summary[k] for k in SUMMARY_KEYS[:-1]},
        "realtime_factor": (log.duration / dt) if dt > 0 else math.inf,
        "process_s": dt,
        "per_scan_ms": 1e3 * dt / max(len(log.scans), 1),
        "read_s": read_s,
        "log_duration_s": log.duration,
        "trans_sq_mean_m2": summary["trans_sq_mean_m2"],
        "rot_sq_mean_deg2": summary["rot_sq_mean_deg2"],
        "short_gap": summary["short_gap"],
        "long_gap": summary["long_gap"],
        "unmatched_relations": summary["unmatched_relations"],
        **info,
    }
    if not json_out:
        _table(summary, f"{log_path.name} - {mode.value}: {len(log.scans)} scans, "
               f"{1e3 * dt / max(len(log.scans), 1):.2f} ms/scan, real-time x{out['realtime_factor']:.1f}")
    typer.echo(json.dumps(out, allow_nan=True))


def _poses_text(times: np.ndarray, poses: np.ndarray) -> str:
    return "".join(f"{t:.6f} {p[0]:.6f} {p[1]:.6f} {p[2]:.6f}\n" for t, p in zip(times, poses, strict=True))


@slam_app.command("run")
def run_cmd(
    log_path: Path = typer.Argument(..., help="CARMEN .clf/.clf.bz2, ROS1 .bag or ROS 2 bag (.mcap, .db3, dir)"),
    out: Path = typer.Option(..., "-o", "--out", help="map PNG"),
    poses_path: Path = typer.Option(..., "--poses", help="poses file: 't x y theta' per scan"),
    mode: Mode = typer.Option(Mode.scan_matching, "--mode", help="odometry | scan-matching | slam"),
    ros_map: Path | None = typer.Option(None, "--ros-map", help="also write a ROS map (YAML + PGM)"),
    resolution: float = typer.Option(0.05, help="map cell size (m)"),
    max_scans: int | None = typer.Option(None, "--max-scans", help="use only the first N scans"),
    scan_topic: str | None = typer.Option(None, help="ROS bag LaserScan topic (auto)"),
    odom_topic: str | None = typer.Option(None, help="ROS bag Odometry topic (auto)"),
    diagnose: Path | None = typer.Option(None, "--diagnose", help="slam mode: write closures.json and map.png "
                                         "(closures drawn) into this directory"),
) -> None:
    """Estimate poses over a log, write them (incrementally, then atomically) and draw the occupancy map.

    While running, poses go line by line to ``POSES.partial`` beside ``--poses`` (flushed every 50 scans), so a
    crash keeps what was computed; at the end ``--poses`` is written atomically and the partial file removed.
    """
    from lidarnav.fileio import atomic_write_text
    from lidarnav.slam.occupancy import OccupancyConfig, build_map

    try:
        log = _read(log_path, scan_topic, odom_topic, max_scans)
        times = log.times
        partial = poses_path.with_name(poses_path.name + ".partial")
        partial.parent.mkdir(parents=True, exist_ok=True)
        with open(partial, "w", encoding="ascii") as fp:

            def on_pose(k: int, p: np.ndarray) -> None:
                fp.write(f"{times[k]:.6f} {p[0]:.6f} {p[1]:.6f} {p[2]:.6f}\n")
                if k % 50 == 0:
                    fp.flush()

            poses, dt, info = estimate_poses(log, mode, on_pose, diagnose=diagnose)
        atomic_write_text(poses_path, _poses_text(times, poses))
        partial.unlink(missing_ok=True)
        t_map = time.perf_counter()
        grid = build_map(log, poses, OccupancyConfig(resolution=resolution)).cropped()
        grid.save_png(out, trajectory=poses)
        if ros_map is not None:
            grid.save_ros_map(ros_map)
        map_s = time.perf_counter() - t_map
    except LidarnavError as e:
        _fail(e)
        return
    summary = {
        "log": str(log_path),
        "mode": mode.value,
        "scans": len(log.scans),
        "poses": str(poses_path),
        "map": str(out),
        "ros_map": str(ros_map) if ros_map else None,
        "map_cells": list(grid.shape),
        "process_s": dt,
        "per_scan_ms": 1e3 * dt / max(len(log.scans), 1),
        "realtime_factor": (log.duration / dt) if dt > 0 else math.inf,
        "map_s": map_s,
        **info,
    }
    typer.echo(f"{len(log.scans)} scans, {summary['per_scan_ms']:.2f} ms/scan; map {grid.shape[1]}x{grid.shape[0]} "
               f"cells -> {out}; poses -> {poses_path}")
    typer.echo(json.dumps(summary))


try:
    from lidarnav.slam.cli_graph import register as _reg_graph

    _reg_graph(slam_app)
except ModuleNotFoundError:
    pass
