"""The ``lidarnav`` command line: one typer app, one sub-app per stage.

Examples::

    lidarnav world generate --kind office --seed 3 -o office.yaml
    lidarnav world show office.yaml -o office.png
    lidarnav world import ../shared/data/barn/worlds/world_1.world.gz -o barn1.yaml
    lidarnav sim --world office --seed 3 --gif run.gif -o run.png
    lidarnav bench sim --json
    lidarnav demo --out out
    lidarnav export --model il-cnn-compact --format onnx -o il-cnn-compact.onnx --json
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import typer

from lidarnav.errors import LidarnavError

app = typer.Typer(add_completion=False, no_args_is_help=True, help="lidarnav: LiDAR navigation stack and simulator.")
world_app = typer.Typer(no_args_is_help=True, help="Generate, import, export and show worlds.")
bench_app = typer.Typer(no_args_is_help=True, help="Benchmarks (JSON + table).")
app.add_typer(world_app, name="world")
app.add_typer(bench_app, name="bench")


def _register_subapps() -> None:
    """Sub-apps that live beside their stage (lightweight modules: heavy imports happen inside commands).

    Each is optional so a partial checkout still gives a working CLI for the stages it has.
    """
    import importlib

    for module, attr, name in [
        ("lidarnav.planning.cli_plan", "plan_app", "plan"),
        ("lidarnav.eval.cli_eval", "eval_app", "eval"),
        ("lidarnav.eval.cli_map", "map_app", "map"),
        ("lidarnav.slam.cli_slam", "slam_app", "slam"),
        ("lidarnav.learning.cli_learning", "dataset_app", "dataset"),
        ("lidarnav.learning.cli_learning", "train_app", "train"),
    ]:
        try:
            mod = importlib.import_module(module)
        except ModuleNotFoundError as e:  # pragma: no cover - a partial checkout
            if not (e.name or "").startswith("lidarnav."):
                raise
            continue
        app.add_typer(getattr(mod, attr), name=name)


_register_subapps()

# Modules that add commands to the apps above themselves (``@app.command``, ``@bench_app.command``, or the sub-apps'
# ``eval_app`` / ``train_app``): one line each, so a new stage does not grow this file. Imported lazily-light:
# each keeps its heavy imports inside its commands.
COMMAND_MODULES: tuple[str, ...] = (
    "lidarnav.eval.cli_patrol",
    "lidarnav.eval.cli_obstacles",
    "lidarnav.eval.cli_detection",
    "lidarnav.eval.cli_mrm",
    "lidarnav.learning.rl.cli",
    "lidarnav.eval.cli_fusion",
    "lidarnav.eval.cli_optim",
    "lidarnav.eval.cli_registration",
    "lidarnav.learning.cli_lko",
)


def _register_command_modules() -> None:
    import importlib

    if __name__ == "__main__":  # ``python -m lidarnav.cli``: the modules below must find these apps, not a 2nd copy
        sys.modules.setdefault("lidarnav.cli", sys.modules[__name__])

    for module in COMMAND_MODULES:
        try:
            importlib.import_module(module)
        except ModuleNotFoundError as e:  # pragma: no cover - a partial checkout
            if not (e.name or "").startswith("lidarnav."):
                raise


_register_command_modules()


def _fail(e: Exception) -> None:
    typer.secho(f"error: {e}", fg="red", err=True)
    raise typer.Exit(2)


def _parse_params(items: list[str]) -> dict:
    import yaml

    out = {}
    for it in items:
        if "=" not in it:
            raise typer.BadParameter(f"--param expects key=value, got {it!r}")
        k, v = it.split("=", 1)
        out[k] = yaml.safe_load(v)
    return out


def _load_world(world: str, seed: int, params: dict | None = None):
    """A world file (YAML/JSON scene, BARN .world(.gz), ROS map .yaml, MovingAI .map) or a generator kind."""
    from lidarnav.world.generators import GENERATORS, generate
    from lidarnav.world.importers import import_world

    if world in GENERATORS:
        return generate(world, seed, **(params or {}))
    return import_world(world)


@world_app.command("generate")
def world_generate(
    kind: str = typer.Option(..., "--kind", help="corridor | office | hall | warehouse | cluttered | maze"),
    seed: int = typer.Option(0, "--seed"),
    out: Path = typer.Option(..., "-o", "--out", help="output .yaml or .json"),
    param: list[str] = typer.Option([], "--param", help="generator parameter key=value (repeatable)"),
) -> None:
    """Generate a seeded world; the same seed writes the same file byte for byte."""
    from lidarnav.world.generators import generate

    try:
        scene = generate(kind, seed, **_parse_params(param))
        scene.save(out)
    except LidarnavError as e:
        _fail(e)
    typer.echo(f"{out}: {kind} seed {seed}, {len(scene)} solids, bounds {scene.bounds}")


@world_app.command("show")
def world_show(
    file: str = typer.Argument(..., help="world file or generator kind"),
    out: Path = typer.Option(..., "-o", "--out", help="output PNG"),
    seed: int = typer.Option(0, "--seed", help="seed when FILE is a generator kind"),
    robot: str = typer.Option("p3dx", "--robot"),
) -> None:
    """Picture: map, robot and a 2D scan; a VLP-16 sweep coloured by height; its range image; a camera frame."""
    from lidarnav.sim.show import render_world

    try:
        info = render_world(_load_world(file, seed), out, robot)
    except LidarnavError as e:
        _fail(e)
    typer.echo(f"{out}: {info}")


@world_app.command("import")
def world_import(
    file: Path = typer.Argument(..., help="BARN .world/.world.gz, ROS map .yaml, MovingAI .map"),
    out: Path = typer.Option(..., "-o", "--out"),
) -> None:
    """Import a BARN / ROS map_server / MovingAI world into a lidarnav scene file."""
    from lidarnav.world.importers import import_world

    try:
        scene = import_world(file)
        scene.save(out)
    except LidarnavError as e:
        _fail(e)
    typer.echo(f"{out}: {len(scene)} solids, bounds {scene.bounds}")


@world_app.command("export")
def world_export(
    file: str = typer.Argument(..., help="world file or generator kind"),
    out: Path = typer.Option(..., "-o", "--out", help="ROS map .yaml (writes .pgm beside it) or MovingAI .map"),
    resolution: float = typer.Option(0.05, "--resolution"),
    seed: int = typer.Option(0, "--seed"),
) -> None:
    """Export a world as a ROS map_server map (for Nav2) or a MovingAI grid."""
    from lidarnav.world.importers import save_movingai_map, save_ros_map

    try:
        scene = _load_world(file, seed)
        if out.suffix == ".map":
            save_movingai_map(scene, out, cell_size=resolution)
        else:
            save_ros_map(scene, out, resolution=resolution)
    except LidarnavError as e:
        _fail(e)
    typer.echo(f"{out}: written at {resolution} m")


@world_app.command("from-cloud")
def world_from_cloud(
    cloud: Path = typer.Argument(..., help="point-cloud map in the world frame: .ply, .pcd, .bin or .npy"),
    out: Path = typer.Option(..., "-o", "--out", help="output scene .yaml or .json"),
    resolution: float = typer.Option(0.05, "--resolution", help="grid cell (m)"),
    z_min: float = typer.Option(0.1, "--z-min", help="lowest obstacle height above the ground (m)"),
    z_max: float = typer.Option(2.0, "--z-max", help="highest obstacle height above the ground (m)"),
    ground_z: float = typer.Option(None, "--ground-z", help="ground height (m); estimated when omitted"),
) -> None:
    """Turn a 3D point-cloud map into a scene: height-band slicing, filled interiors, walls as solids.

    Example: lidarnav world from-cloud map.ply -o world.yaml --resolution 0.05
    """
    from lidarnav.world.from_cloud import FromCloudConfig, load_cloud_world

    try:
        cfg = FromCloudConfig(resolution=resolution, z_min=z_min, z_max=z_max, ground_z=ground_z)
        cw = load_cloud_world(cloud, cfg)
        cw.scene.save(out)
    except LidarnavError as e:
        _fail(e)
    i = cw.info
    typer.echo(
        f"{out}: {len(cw.scene)} solids, bounds {tuple(round(v, 3) for v in cw.scene.bounds)}, "
        f"ground {i['ground_z']} m, {i['occupied_cells']} occupied cells of {i['grid'][0]} x {i['grid'][1]}"
    )


@app.command("sim")
def sim_cmd(
    world: str = typer.Option("office", "--world", help="world file or generator kind"),
    seed: int = typer.Option(0, "--seed"),
    robot: str = typer.Option("p3dx", "--robot"),
    steps: int = typer.Option(1500, "--steps"),
    out: Path = typer.Option(Path("out/sim.png"), "-o", "--out", help="trajectory picture"),
    gif: Path | None = typer.Option(None, "--gif", help="write an animated GIF of the run"),
    json_out: Path | None = typer.Option(None, "--json", help="write the run record as JSON"),
) -> None:
    """Drive a keyboard-free demo route (reactive gap follower) from the world's start to its goal."""
    try:
        rec = run_demo_route(_load_world(world, seed), robot, steps, out, gif, seed)
    except LidarnavError as e:
        _fail(e)
    if json_out:
        from lidarnav.fileio import atomic_write_text

        atomic_write_text(json_out, json.dumps(rec, indent=1))
    typer.echo(json.dumps(rec))


def run_demo_route(scene, robot: str, steps: int, out_png: Path, gif: Path | None, seed: int = 0) -> dict:
    import numpy as np
    from PIL import Image

    from lidarnav.fileio import atomic_write_bytes
    from lidarnav.robot import preset
    from lidarnav.sensors import Imu, Lidar2D, Mount, WheelOdometry
    from lidarnav.sensors.proprio import WheelOdometryConfig
    from lidarnav.sim.render import render_episode_frame
    from lidarnav.sim.scripted import RouteFollower, drive, grid_route
    from lidarnav.sim.simulator import Simulator

    rc = preset(robot)
    sensors = {
        "scan": Lidar2D(
            fov=2 * np.pi, n_beams=360, max_range=12.0, noise_std=0.01, mount=Mount(0, 0, 0.3, 0), seed=seed
        ),
        "imu": Imu(seed=seed),
        "odom": WheelOdometry(WheelOdometryConfig(robot=rc, seed=seed)),
    }
    sim = Simulator(scene, rc, sensors, dt=0.1, goal_tolerance=0.4)
    sim.reset()
    frames: list = [] if gif else None
    t0 = time.perf_counter()
    st = sim.state
    route = grid_route(scene, rc, (st.x, st.y), sim.goal)
    ctrl = RouteFollower(v_max=min(0.8, rc.max_v), robot_radius=rc.bounding_radius, route=route)
    rec = drive(sim, ctrl, sim.goal, steps, frames=frames)
    rec["wall_s"] = round(time.perf_counter() - t0, 3)
    odo = sim.sensors["odom"].pose
    rec["odometry_drift_m"] = round(float(np.hypot(odo[0] - sim.state.x, odo[1] - sim.state.y)), 3)
    rec["world"] = scene.name
    rec["solids"] = len(scene)
    img = Image.fromarray(render_episode_frame(sim, sim.observe()["scan"]))
    import io

    buf = io.BytesIO()
    img.save(buf, format="PNG")
    atomic_write_bytes(out_png, buf.getvalue())
    if gif and frames:
        buf = io.BytesIO()
        ims = [Image.fromarray(f) for f in frames]
        ims[0].save(buf, format="GIF", save_all=True, append_images=ims[1:], duration=100, loop=0)
        atomic_write_bytes(gif, buf.getvalue())
    return rec


@app.command("perceive")
def perceive(
    cloud: Path = typer.Argument(..., help="point cloud: .pcd, .ply, .bin (KITTI) or .npy"),
    pipeline: str = typer.Option("paper004", "--pipeline", help="preset (paper000, paper004) or a YAML file"),
    out: Path | None = typer.Option(None, "-o", "--out", help="write the processed cloud (.pcd/.ply/.npy/.bin)"),
    png: Path | None = typer.Option(None, "--png", help="before/after picture"),
    json_only: bool = typer.Option(False, "--json", help="print one JSON object as the last line"),
    dump_config: bool = typer.Option(False, "--dump-config", help="print the pipeline's stages as YAML and exit"),
    set_: list[str] = typer.Option(
        [], "--set", help="override a stage parameter, e.g. ground_linefit.sensor_height=1.73"
    ),
) -> None:
    """Run a point-cloud pipeline on a file, with per-stage timing and point counts.

    Example (KITTI's Velodyne sits 1.73 m above the road):
    lidarnav perceive 000001.bin --pipeline paper004 --set ground_linefit.sensor_height=1.73 -o out.ply --png out.png
    """
    import yaml

    from lidarnav.io.pointcloud_io import read_cloud, write_cloud
    from lidarnav.perception.pipeline import Pipeline

    try:
        pipe = Pipeline.resolve(pipeline, _parse_params(set_))
        if dump_config:
            typer.echo(yaml.safe_dump(pipe.to_config(), sort_keys=False))
            return
        src = read_cloud(cloud)
        res, report = pipe.run(src)
        if out is not None:
            write_cloud(out, res)
        if png is not None:
            from lidarnav.perception.show import before_after_png

            before_after_png(src, res, png, title=f"{cloud.name}: {pipe.name}")
    except LidarnavError as e:
        _fail(e)
    rec = {
        "cloud": str(cloud),
        "pipeline": pipe.name,
        "points_in": len(src),
        "points_out": len(res),
        "ms_total": round(sum(r.ms for r in report), 3),
        "stages": [r.to_dict() for r in report],
    }
    if not json_only:
        typer.echo(f"{'stage':<22} {'points in':>10} {'points out':>10} {'ms':>9}")
        for r in report:
            typer.echo(f"{r.name:<22} {r.points_in:>10} {r.points_out:>10} {r.ms:>9.3f}")
    typer.echo(json.dumps(rec))


@app.command("navigate")
def navigate(
    world: str = typer.Option("office", "--world", help="generator kind or world file"),
    seed: int = typer.Option(0, "--seed"),
    goal: str | None = typer.Option(None, "--goal", help="X,Y[,YAW] in the world frame (default: the world's goal)"),
    start: str | None = typer.Option(None, "--start", help="X,Y,YAW (default: the world's start)"),
    controller: str = typer.Option("dwa", "--controller", help="dwa | pure-pursuit | any registered controller"),
    planner: str = typer.Option("astar", "--planner", help="astar | improved-astar | dijkstra"),
    robot: str = typer.Option("p3dx", "--robot"),
    localization: str = typer.Option(
        "scan_matching", "--localization", help="scan_matching (odometry + PL-ICP) | odometry | ground_truth (oracle)"
    ),
    map_source: str = typer.Option(
        "sensed", "--map", help="sensed (from the robot's scans) | given (the world file is the map the robot has, "
        "as a ROS map built beforehand; sensed obstacles on top) | true (privileged, comparison)"
    ),
    time_limit: float | None = typer.Option(
        None, "--time-limit", help="s of simulated time (default: 30 s + 3x the first route at the top speed, >= 60 s)"
    ),
    ideal: bool = typer.Option(False, "--ideal", help="no realism layer (latency, scan delay, motor lag, slip)"),
    lidar3d: bool | None = typer.Option(
        None, "--lidar3d/--no-lidar3d", help="the robot's VLP-16 feeds the voxel layer and the controller's scan "
        "(default: on when the preset's LiDAR mount is above the planar scanner, as the P3-DX's)"
    ),
    out: Path = typer.Option(Path("out/navigate.png"), "-o", "--out", help="mission picture"),
    gif: Path | None = typer.Option(None, "--gif"),
    record: Path | None = typer.Option(None, "--record", help="write the JSON record here too"),
    json_only: bool = typer.Option(False, "--json", help="print only the JSON record"),
) -> None:
    """Run one mission with the navigation stack; writes a PNG (and GIF) and prints a JSON record last."""
    from lidarnav.navigation.navigator import Navigator, NavigatorConfig, mission_png
    from lidarnav.planning.base import Goal

    try:
        scene = _load_world(world, seed)
        g = [float(v) for v in goal.split(",")] if goal else list(scene.goal.center) if scene.goal else None
        if g is None or len(g) not in (2, 3):
            raise typer.BadParameter("--goal X,Y[,YAW] is required for a world without a goal region")
        if start:
            st = tuple(float(v) for v in start.split(","))
        elif scene.start is not None:
            st = (*scene.start.center, scene.start_yaw or 0.0)
        else:
            raise typer.BadParameter("--start X,Y,YAW is required for a world without a start region")
        gl = Goal(g[0], g[1], g[2] if len(g) == 3 else None)
        from lidarnav.robot import preset as robot_preset

        if lidar3d is None:
            lidar3d = robot_preset(robot).lidar_mount[2] > NavigatorConfig.lidar_height + 0.1
        cfg = NavigatorConfig(
            planner=planner.replace("-", "_"),
            controller=controller,
            localization=localization,
            map=map_source,
            realism=not ideal,
            time_limit=time_limit,
            lidar3d=lidar3d,
        )
        static = unknown = None
        if map_source == "given":
            from lidarnav.navigation.costmap_layers import given_map

            h = robot_preset(robot).height
            static, unknown = given_map(scene, cfg.costmap_resolution, (scene.ground_z + 0.02, scene.ground_z + h))
        nav = Navigator(scene, robot, cfg, seed, static_map=static, static_unknown=unknown)
        frames: list | None = [] if gif else None
        res = nav.run(st, gl, frames=frames)
        mission_png(nav, res, gl, out)
        if gif and frames:
            import io

            from PIL import Image

            from lidarnav.fileio import atomic_write_bytes

            buf = io.BytesIO()
            ims = [Image.fromarray(f) for f in frames]
            ims[0].save(buf, format="GIF", save_all=True, append_images=ims[1:], duration=100, loop=0)
            atomic_write_bytes(gif, buf.getvalue())
    except LidarnavError as e:
        _fail(e)
    rec = {
        "world": scene.name or world,
        "seed": seed,
        "goal": g,
        "start": list(st),
        "controller": controller,
        "planner": planner,
        "realism": not ideal,
        **res.to_dict(),
    }
    if record:
        from lidarnav.fileio import atomic_write_text

        atomic_write_text(record, json.dumps(rec, indent=1))
    if not json_only:
        typer.echo(
            f"{'success' if res.success else 'FAILED: ' + res.reason} in {res.time_s:.1f} s, path "
            f"{res.path_length_m:.2f} m, goal error {res.goal_error_m:.3f} m, min clearance "
            f"{res.min_clearance_m:.3f} m -> {out}"
        )
    typer.echo(json.dumps(rec))


@app.command("record")
def record_cmd(
    world: str = typer.Option("office", "--world", help="generator kind or world file"),
    seed: int = typer.Option(0, "--seed"),
    controller: str = typer.Option("dwa", "--controller", help="dwa | pure-pursuit | il-cnn | any registered one"),
    model: str | None = typer.Option(None, "--model", help="weights of a learned controller (il-cnn-compact, ...)"),
    planner: str = typer.Option("astar", "--planner"),
    robot: str = typer.Option("p3dx", "--robot"),
    time_limit: float | None = typer.Option(None, "--time-limit", help="s of simulated time (default: navigate's)"),
    ideal: bool = typer.Option(False, "--ideal", help="no realism layer"),
    out: Path = typer.Option(Path("out/run.mcap"), "-o", "--out", help=".mcap | .db3 file, or a rosbag2 directory"),
    storage: str | None = typer.Option(None, "--storage", help="mcap | sqlite3 (default: from --out, else mcap)"),
    cloud_every: int = typer.Option(5, "--cloud-every", min=1, help="steps between recorded 3D sweeps"),
    camera: bool = typer.Option(True, "--camera/--no-camera", help="record the camera (every --cloud-every steps)"),
    replay: Path | None = typer.Option(None, "--replay", help="record this laser log (.bag, .clf, ...) instead"),
    foxglove: int | None = typer.Option(None, "--foxglove", min=0, max=65535,
                                        help="also stream live to Foxglove on 127.0.0.1:PORT (paced to real time)"),
    json_only: bool = typer.Option(False, "--json", help="print only the JSON record"),
) -> None:
    """Record a mission (as `navigate` runs it) or a log replay as a ROS 2 bag (docs/ECOSYSTEM.md); last line JSON."""
    from lidarnav.io.ros2record import RecordConfig, record_mission

    try:
        if replay is not None:
            from lidarnav.io.laserlog import read_laser_log
            from lidarnav.io.ros2bag import write_laser_log

            rec = {**write_laser_log(read_laser_log(replay), out, storage), "out": str(out), "replay": str(replay)}
        else:
            rc = RecordConfig(cloud_every=cloud_every, camera=camera, camera_every=cloud_every, seed=seed)
            rec = record_mission(out, world, seed, controller, model, planner, robot, time_limit=time_limit,
                                 ideal=ideal, storage=storage, config=rc, foxglove_port=foxglove,
                                 on_live=lambda p: typer.echo(f"Foxglove live view: ws://127.0.0.1:{p}", err=True))
    except (LidarnavError, ValueError, FileExistsError) as e:
        _fail(e)
    if not json_only:
        typer.echo(f"{rec['messages']} messages on {len(rec['topics'])} topics -> {out}")
    typer.echo(json.dumps(rec))


@bench_app.command("sim")
def bench_sim(
    json_only: bool = typer.Option(False, "--json", help="print only the JSON object"),
    quick: bool = typer.Option(False, "--quick", help="fewer steps (about 4x faster, noisier)"),
    no_irsim: bool = typer.Option(False, "--no-irsim", help="skip the IR-SIM peer"),
    scale: float | None = typer.Option(None, "--scale", help="multiply all step counts (smoke runs)"),
    no_scaling: bool = typer.Option(False, "--no-scaling", help="skip the 50/300/2000-solid scaling table"),
) -> None:
    """Simulator speed vs the targets, with IR-SIM measured in the same run; the last line is JSON."""
    from lidarnav.eval.bench_sim import main as bench_main

    bench_main(json_only=json_only, quick=quick, with_irsim=not no_irsim, scale=scale, scaling=not no_scaling)


@bench_app.command("perception")
def bench_perception(
    json_only: bool = typer.Option(False, "--json", help="print only the JSON object"),
    repeats: int = typer.Option(7, "--repeats"),
    no_scaling: bool = typer.Option(False, "--no-scaling", help="skip the 10k/100k/1M scaling rows"),
) -> None:
    """Our filters vs Open3D on a KITTI frame, ground segmentation, projections, paper pipelines; last line JSON."""
    from lidarnav.eval.bench_perception import main as bench_main

    try:
        bench_main(json_only=json_only, repeats=repeats, scaling=not no_scaling)
    except LidarnavError as e:
        _fail(e)


@bench_app.command("suite")
def bench_suite(
    file: Path = typer.Argument(..., help="suite file (YAML): worlds x controllers x faults x episodes"),
    out: Path = typer.Option(..., "--out", help="folder for results.parquet, summary.json, report.html"),
    ray: bool = typer.Option(False, "--ray", help="run the episodes on Ray (a local Ray without --ray-address)"),
    ray_address: str | None = typer.Option(None, "--ray-address", help="a running Ray cluster (implies --ray)"),
    workers: int | None = typer.Option(None, "--workers", min=1, help="processes (default 1; Ray: all CPUs)"),
    fresh: bool = typer.Option(False, "--fresh", help="ignore the records of an earlier run in --out"),
    json_only: bool = typer.Option(False, "--json", help="print only the JSON object"),
) -> None:
    """Run a suite (lidarnav/eval/suite.py): one Parquet row per episode and an HTML report; last line JSON."""
    from lidarnav.eval.suite import run_cli

    try:
        text, res = run_cli(file, out, ray, ray_address, workers, fresh)
    except LidarnavError as e:
        _fail(e)
    if not json_only:
        typer.echo(text)
    typer.echo(json.dumps(res))


@app.command("demo")
def demo(
    out: Path = typer.Option(Path("out"), "--out"),
    seed: int = typer.Option(2026, "--seed", help="world seed: 2026 is outside the training seed range"),
    controller: str = typer.Option("dwa", "--controller"),
    quick: bool = typer.Option(False, "--quick", help="two worlds and one learned episode per kind (a smoke run)"),
) -> None:
    """Generate never-seen worlds of several kinds, navigate to the goal in each, print a table, write pictures."""
    from lidarnav.navigation.navigator import Navigator, NavigatorConfig, mission_png
    from lidarnav.planning.base import Goal
    from lidarnav.sim.show import render_world
    from lidarnav.world.generators import generate

    rows = []
    kinds = ("office", "corridor") if quick else ("office", "warehouse", "hall", "corridor", "cluttered", "maze")
    for kind in kinds:
        scene = generate(kind, seed)
        render_world(scene, out / f"{kind}_world.png")
        # the robot as a real one: its own map, odometry + scan matching, the realism layer on
        cfg = NavigatorConfig(controller=controller, realism=True, time_limit=None, lidar3d=True)  # P3-DX + VLP-16
        nav = Navigator(scene, "p3dx", cfg, seed)
        goal = Goal(*scene.goal.center)
        res = nav.run((*scene.start.center, scene.start_yaw or 0.0), goal)
        mission_png(nav, res, goal, out / f"{kind}_navigate.png", title=f"{kind} (seed {seed}): {res.reason}")
        rows.append((kind, len(scene), res))
    hdr = (
        f"{'world':<10} {'solids':>6} {'success':>8} {'time s':>7} {'path m':>7} {'goal err m':>10} "
        f"{'min clear m':>11} {'recoveries':>10}"
    )
    typer.echo(hdr)
    for kind, n, r in rows:
        typer.echo(
            f"{kind:<10} {n:>6} {str(r.success):>8} {r.time_s:>7.1f} {r.path_length_m:>7.2f} "
            f"{r.goal_error_m:>10.3f} {r.min_clearance_m:>11.3f} {r.recoveries:>10}"
        )
    ok = sum(r.success for _, _, r in rows)
    typer.echo(f"{ok}/{len(rows)} reached (p3dx, {controller} + A*, seed {seed}; map sensed by the planar scan + "
               f"VLP-16, scan-matching pose, realism on); pictures in {out}/")
    _demo_learned(seed, 1 if quick else 3)


def _demo_learned(seed: int, per_kind: int = 3) -> None:
    """The shipped learned controllers (paper 000, mapless: VLP-16 cloud + relative target only; its baseline, ref.
    [17], on a 2D scan) next to the classic navigator (map + A* + DWA) on the same held-out episodes (world seeds
    >= 10^9, never trained on)."""
    import importlib.util

    if importlib.util.find_spec("torch") is None:
        typer.echo("(learned controllers: torch is not installed, skipped; pip install 'lidarnav[learning]')")
        return
    from lidarnav.eval.il_eval import evaluate, make_episodes, resolve_controller, summarise
    from lidarnav.learning.il_controller import SHIPPED_MODELS, WEIGHTS_DIR

    names = [(resolve_controller("auto", n), n) for n, f in SHIPPED_MODELS.items() if (WEIGHTS_DIR / f).is_file()]
    if not names:
        typer.echo("(learned controllers: no shipped model is installed, skipped)")
        return
    kinds = ("corridor", "office", "hall")
    eps = make_episodes(kinds, per_kind * len(kinds), seed % 1000)
    typer.echo(
        f"\nmapless imitation learning (paper 000): {len(eps)} held-out episodes, world seeds "
        f"{eps[0].world_seed}..{eps[-1].world_seed}, success = stopped within 0.4 m of the goal"
    )
    typer.echo(f"{'controller':<34} {'success':>8} {'collision':>9} {'timeout':>8} {'goal err m':>10}")
    for ctl, model in [("classic", None)] + names:
        s = summarise(evaluate(eps, ctl, model))
        label = "classic (sensed map, A*+DWA)" if ctl == "classic" else f"{ctl} ({model})"
        typer.echo(
            f"{label:<34} {s['success']:>8.2f} {s['collision']:>9.2f} {s['timeout']:>8.2f} "
            f"{s['mean_goal_error_m']:>10.2f}"
        )


@app.command("export")
def export_cmd(
    model: str = typer.Option(..., "--model", help="shipped model name (il-cnn-compact, ...) or weights path"),
    fmt: str = typer.Option("onnx", "--format", help="onnx | torchscript"),
    out: Path = typer.Option(..., "-o", "--out", help="output file (.onnx / .ts)"),
    steps: int = typer.Option(30, "--steps", min=1, help="control steps of the recorded episode"),
    seed: int = typer.Option(0, "--seed", min=0, help="evaluation seed of that episode (world eval_world_seed(S, 0))"),
    world: str = typer.Option("office", "--world", help="world kind of that episode"),
    tolerance: float = typer.Option(1e-5, "--tolerance", help="largest accepted |exported - eager| (exit 1 above)"),
    save_inputs: Path | None = typer.Option(None, "--save-inputs", help="write the recorded inputs here (.npz)"),
    json_only: bool = typer.Option(False, "--json", help="print only the JSON record"),
) -> None:
    """Export a learned controller's network (ONNX or TorchScript), compared with eager PyTorch; last line JSON."""
    from lidarnav.learning.export import run_cli

    try:
        text, rec = run_cli(model, fmt, out, steps, seed, world, tolerance, save_inputs)
    except LidarnavError as e:
        _fail(e)
    if not json_only:
        typer.echo(text)
    typer.echo(json.dumps(rec))
    if not rec["ok"]:
        raise typer.Exit(1)


def main() -> None:
    try:
        app()
    except LidarnavError as e:  # pragma: no cover - last resort
        typer.secho(f"error: {e}", fg="red", err=True)
        sys.exit(2)


if __name__ == "__main__":
    main()
