"""Simulator benchmark: single-env and VecSim stepping rates, VLP-16 scan and camera frame times,
and how scan/frame cost grows with the number of solids. IR-SIM is measured in the same run on the
same scenario (``lidarnav.eval.irsim_peer``), and the ratio is printed.

Run: ``lidarnav bench sim [--json]`` or ``python benchmarks/bench_sim.py``.
"""

from __future__ import annotations

import json
import os
import platform
import time
from datetime import UTC, datetime

import numpy as np

from lidarnav.eval import irsim_peer as peer
from lidarnav.robot import Command, RobotConfig
from lidarnav.sensors import Camera, Lidar2D, Lidar2DConfig, Lidar3D, Mount, packed_for
from lidarnav.sim.simulator import Simulator
from lidarnav.world import Scene, Solid


def scenario_scene() -> Scene:
    """The IR-SIM peer scenario as a lidarnav Scene (10 x 10 m, no walls, 10 obstacles)."""
    s = Scene(bounds=(0.0, 0.0, peer.WORLD_SIZE, peer.WORLD_SIZE), name="irsim_scenario")
    for shape, x, y, prm in peer.OBSTACLES:
        if shape == "circle":
            s.add(Solid.circle(x, y, prm, 0.0, 1.0, "obstacle"))
        else:
            length, width, th = prm
            s.add(Solid.box(x, y, length, width, th, 0.0, 1.0, "obstacle"))
    return s


SCENARIO_ROBOT = RobotConfig(
    "irsim_disk",
    wheel_radius=0.05,
    wheel_base=0.3,
    max_v=peer.V_MAX,
    min_v=-peer.V_MAX,
    max_omega=peer.W_MAX,
    max_acc=1e6,
    max_alpha=1e6,
    footprint="circle",
    radius=peer.ROBOT_RADIUS,
    height=0.5,
)


def _median_rate(fn, n: int, repeats: int) -> float:
    rates = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn(n)
        rates.append(n / (time.perf_counter() - t))
    return float(np.median(rates))


def single_env_steps_per_s(n_steps: int = 20000, repeats: int = 5, seed: int = 0) -> float:
    """Our Simulator on the peer scenario: same commands, same reset rule (collision, goal,
    out of bounds, 200 steps), 180-beam scan every step."""
    scene = scenario_scene()
    lidar = Lidar2D(
        Lidar2DConfig(
            fov=peer.FOV,
            n_beams=peer.BEAMS,
            max_range=peer.RANGE_MAX,
            min_range=0.0,
            mount=Mount(0, 0, 0.3, 0),
            seed=seed,
        )
    )
    sim = Simulator(
        scene, SCENARIO_ROBOT, {"scan": lidar}, dt=peer.STEP_TIME, goal_tolerance=peer.GOAL_THRESHOLD, record=False
    )
    rng = np.random.default_rng(seed)
    cmds = [
        Command(float(v), float(w))
        for v, w in zip(rng.uniform(0, 1, max(n_steps, 200)), rng.uniform(-1, 1, max(n_steps, 200)), strict=True)
    ]
    start = peer.ROBOT_START

    def run(n):
        sim.reset(start, peer.ROBOT_GOAL)
        k = 0
        for i in range(n):
            r = sim.step(cmds[i])
            k += 1
            st = r.state
            if (
                r.collided
                or r.reached_goal
                or k >= peer.EPISODE_STEPS
                or not (0 <= st.x <= peer.WORLD_SIZE and 0 <= st.y <= peer.WORLD_SIZE)
            ):
                sim.reset(start, peer.ROBOT_GOAL)
                k = 0

    run(200)
    return _median_rate(run, n_steps, repeats)


def gym_env_steps_per_s(n_steps: int = 10000, repeats: int = 3, seed: int = 0) -> float:
    """``lidarnav/Nav-v0`` (unwrapped) on the peer scenario world with the same 180-beam scan."""
    from lidarnav.sim.envs import NavEnv

    env = NavEnv(
        scenes=[scenario_scene()],
        robot=SCENARIO_ROBOT,
        n_beams=peer.BEAMS,
        fov=peer.FOV,
        max_range=peer.RANGE_MAX,
        v_max=peer.V_MAX,
        omega_max=peer.W_MAX,
        max_steps=peer.EPISODE_STEPS,
    )
    acts = np.random.default_rng(seed).uniform(-1, 1, (max(n_steps, 200), 2)).astype(np.float32)

    def run(n):
        env.reset(seed=seed)
        for i in range(n):
            _, _, term, trunc, _ = env.step(acts[i])
            if term or trunc:
                env.reset()

    run(200)
    return _median_rate(run, n_steps, repeats)


def vec_env_steps_per_s(num_envs: int = 64, n_steps: int = 400, repeats: int = 5, seed: int = 0, scenes=None) -> float:
    """VecSim with ``num_envs`` environments (default: all in the peer scenario world), same sensor."""
    from lidarnav.sim.vecsim import VecSim

    vs = VecSim(
        num_envs,
        scenes=scenes or [scenario_scene()],
        seed=seed,
        robot=SCENARIO_ROBOT,
        n_beams=peer.BEAMS,
        fov=peer.FOV,
        max_range=peer.RANGE_MAX,
        v_max=peer.V_MAX,
        omega_max=peer.W_MAX,
        max_steps=peer.EPISODE_STEPS,
    )
    acts = np.random.default_rng(seed).uniform(-1, 1, (max(n_steps, 20), num_envs, 2))
    vs.reset(seed)

    def run(n):
        for i in range(n):
            vs.step(acts[i])

    run(20)
    return _median_rate(run, n_steps, repeats) * num_envs


def _scene_with(kind: str, n: int, seed: int = 0) -> Scene:
    from lidarnav.world.generators import generate

    if kind == "office":
        return generate("office", seed, min_solids=n)
    return generate("cluttered", seed, n_obstacles=n, size=(20.0, 20.0))


def sensor_times_ms(scene: Scene, repeats: int = 15) -> tuple[float, float]:
    """Median ms of one full VLP-16 sweep (28,800 rays) and one 160x120 camera frame, robot at the start."""
    from lidarnav.robot import RobotState

    packed = packed_for(scene)
    x, y = (
        scene.start.center if scene.start is not None else (0.5 * sum(scene.bounds[::2]), 0.5 * sum(scene.bounds[1::2]))
    )
    st = RobotState(x, y, scene.start_yaw or 0.0)
    lidar, cam = Lidar3D(), Camera()
    lidar.read(packed, 0, st)
    cam.read(packed, 0, st)
    tl, tc = [], []
    for _ in range(repeats):
        t = time.perf_counter()
        lidar.read(packed, 0, st)
        tl.append(time.perf_counter() - t)
        t = time.perf_counter()
        cam.read(packed, 0, st)
        tc.append(time.perf_counter() - t)
    return float(np.median(tl) * 1e3), float(np.median(tc) * 1e3)


def run_all(quick: bool = False, with_irsim: bool = True, scale: float | None = None, scaling: bool = True) -> dict:
    """All figures as one dict. ``scale`` multiplies every step count (quick = 0.25)."""
    import numba

    k = scale if scale is not None else (0.25 if quick else 1.0)
    res: dict = {
        "command": "lidarnav bench sim" + (" --quick" if quick else ""),
        "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "machine": f"{platform.machine()} {os.cpu_count()} cpus, {platform.python_version()}",
        "numba_threads": numba.get_num_threads(),
    }
    res["single_env_steps_per_s"] = round(single_env_steps_per_s(int(20000 * k)), 1)
    res["gym_env_steps_per_s"] = round(gym_env_steps_per_s(int(10000 * k)), 1)
    res["vec_env_steps_per_s"] = round(vec_env_steps_per_s(64, int(400 * k)), 1)
    from lidarnav.world.generators import generate

    pool = [generate("cluttered", 100 + i) for i in range(4)]
    res["vec_env_steps_per_s_cluttered_pool"] = round(vec_env_steps_per_s(64, int(400 * k), scenes=pool), 1)
    office = _scene_with("office", 300)
    res["office_solids"] = len(office)
    res["vlp16_scan_ms"], res["camera_frame_ms"] = (round(v, 3) for v in sensor_times_ms(office))
    rows = []
    for kind in ("cluttered", "office") if scaling else ():
        for n in (50, 300, 2000):
            sc = _scene_with(kind, n)
            vl, cm = sensor_times_ms(sc, repeats=7 if quick else 15)
            rows.append(
                {"world": kind, "solids": len(sc), "vlp16_scan_ms": round(vl, 3), "camera_frame_ms": round(cm, 3)}
            )
    res["scaling"] = rows
    irs = peer.irsim_steps_per_s(n_steps=max(50, int(2000 * k)), repeats=3) if with_irsim else None
    res["irsim_steps_per_s"] = None if irs is None else round(irs, 1)
    res["irsim_version"] = peer.irsim_version() if irs is not None else None
    res["single_env_vs_irsim"] = None if irs is None else round(res["single_env_steps_per_s"] / irs, 1)
    return res


def table(res: dict) -> str:
    rows = [
        ("single env steps/s (Simulator, peer scenario)", res["single_env_steps_per_s"], ">= 10,000"),
        ("gym env steps/s (Nav-v0 unwrapped, peer scenario)", res["gym_env_steps_per_s"], ""),
        ("VecSim 64 envs, env-steps/s (peer scenario)", res["vec_env_steps_per_s"], ">= 100,000"),
        ("VecSim 64 envs, env-steps/s (4 cluttered worlds)", res["vec_env_steps_per_s_cluttered_pool"], ""),
        (f"VLP-16 sweep ms (office, {res['office_solids']} solids)", res["vlp16_scan_ms"], "<= 5"),
        ("camera 160x120 frame ms (same office)", res["camera_frame_ms"], "<= 5"),
        ("IR-SIM steps/s (same scenario)", res["irsim_steps_per_s"], ""),
        ("ratio single env / IR-SIM", res["single_env_vs_irsim"], ""),
    ]
    w = max(len(r[0]) for r in rows)
    out = [f"{'metric'.ljust(w)}  {'value':>12}  target"]
    out += [f"{a.ljust(w)}  {('-' if b is None else f'{b:,}'):>12}  {c}" for a, b, c in rows]
    out.append("")
    out.append(f"{'world':<10} {'solids':>7} {'VLP-16 ms':>10} {'camera ms':>10}")
    out += [
        f"{r['world']:<10} {r['solids']:>7} {r['vlp16_scan_ms']:>10} {r['camera_frame_ms']:>10}" for r in res["scaling"]
    ]
    return "\n".join(out)


def main(
    json_only: bool = False,
    quick: bool = False,
    with_irsim: bool = True,
    scale: float | None = None,
    scaling: bool = True,
) -> dict:
    res = run_all(quick, with_irsim, scale, scaling)
    if not json_only:
        print(table(res))
    print(json.dumps(res))
    return res
