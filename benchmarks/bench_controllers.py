"""Controller step-time benchmark (one command): ``python benchmarks/bench_controllers.py [--quick]``.

Times ``DWA.act`` (20 x 20 samples, 1.7 s horizon, 360-beam 2D LiDAR, p3dx) over 200 closed-loop control
steps in an open room and in generated "cluttered" worlds, and pure pursuit on an L-shaped path. Only the
controller call is timed (not the simulator or the LiDAR). The first steps, which compile the numba
kernels, are run before timing starts. Prints a table, then one JSON object as the last line.
"""

from __future__ import annotations

import json
import platform
import sys
import time

import numpy as np

from lidarnav.planning.base import Goal, Observation, make_controller
from lidarnav.sensors.base import Mount
from lidarnav.sensors.lidar import Lidar2D
from lidarnav.sim.simulator import Simulator
from lidarnav.world import generators
from lidarnav.world.scene import Scene, Solid

STEPS = 200


def open_room() -> Scene:
    sc = Scene(bounds=(0.0, 0.0, 8.0, 6.0), name="room")
    for r in ((0, 0, 8, 0.1), (0, 5.9, 8, 6), (0, 0, 0.1, 6), (7.9, 0, 8, 6)):
        sc.add(Solid.rect(*r))
    return sc


def time_controller(ctrl, scene: Scene, start, goal: Goal, path=None, steps: int = STEPS) -> dict:
    """Drive ``steps`` control steps (restarting the episode when it ends) and time each ``act``."""
    lidar = Lidar2D(n_beams=360, max_range=8.0, mount=Mount(0.0, 0.0, 0.2, 0.0))
    sim = Simulator(scene, "p3dx", {"lidar": lidar}, dt=0.1)

    def restart():
        ctrl.reset()
        return sim.reset(start, (goal.x, goal.y))

    ob = restart()
    times, n_points, n_adm = [], [], []
    warm = 5
    while len(times) < steps:
        st = sim.state
        obs = Observation(st.t, (st.x, st.y, st.theta), (st.v, st.omega), ob["lidar"], 0.0, (0.0, 0.0, 0.0), path)
        t0 = time.perf_counter()
        cmd = ctrl.act(obs, goal)
        dt = time.perf_counter() - t0
        if warm > 0:
            warm -= 1
        else:
            times.append(dt)
            info = ctrl.last_info
            if "n_points" in info:
                n_points.append(info["n_points"])
                n_adm.append(info["n_admissible"])
        res = sim.step(cmd)
        ob = res.observation
        if res.done or "goal_reached" in ctrl.last_info:
            ob = restart()
    ms = 1e3 * np.asarray(times)
    return {
        "median_ms": float(np.median(ms)),
        "p90_ms": float(np.percentile(ms, 90)),
        "max_ms": float(ms.max()),
        "steps": len(times),
        "mean_points": float(np.mean(n_points)) if n_points else 0.0,
        "mean_admissible": float(np.mean(n_adm)) if n_adm else 0.0,
    }


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def main(quick: bool = False) -> dict:
    steps = 50 if quick else STEPS
    rows = {}
    dwa = make_controller("dwa", robot="p3dx", vx_samples=20, vth_samples=20, sim_time=1.7)
    rows["dwa/open_room"] = time_controller(dwa, open_room(), (1.0, 3.0, 0.0), Goal(7.0, 3.0), steps=steps)
    for seed in (0, 1) if quick else (0, 1, 2):
        sc = generators.generate("cluttered", seed, low_fraction=0.0)
        start = (*sc.start.center, sc.start_yaw or 0.0)
        rows[f"dwa/cluttered_{seed}"] = time_controller(dwa, sc, start, Goal(*sc.goal.center), steps=steps)
    pp = make_controller("pure-pursuit", robot="p3dx")
    path = np.array([[1.0, 1.0], [6.0, 1.0], [6.0, 5.0]])
    path = np.vstack([np.linspace(path[i], path[i + 1], 60, endpoint=False) for i in range(2)] + [path[-1:]])
    rows["pure-pursuit/L_path"] = time_controller(
        pp, open_room(), (1.0, 1.0, 0.0), Goal(6.0, 5.0), path=path, steps=steps
    )
    print(f"{'controller/scene':<24} {'median ms':>10} {'p90 ms':>8} {'max ms':>8} {'points':>7} {'admissible':>10}")
    for name, r in rows.items():
        pts, adm = (f"{r['mean_points']:.0f}", f"{r['mean_admissible']:.0f}") if r["mean_points"] else ("-", "-")
        print(f"{name:<24} {r['median_ms']:>10.3f} {r['p90_ms']:>8.3f} {r['max_ms']:>8.3f} {pts:>7} {adm:>10}")
    dwa_med = [r["median_ms"] for k, r in rows.items() if k.startswith("dwa/")]
    out = {
        "benchmark": "controllers",
        "samples": "20x20",
        "sim_time_s": 1.7,
        "beams": 360,
        "steps": steps,
        "dwa_median_ms_worst_scene": max(dwa_med),
        "dwa_budget_ms": 5.0,
        "within_budget": max(dwa_med) <= 5.0,
        "cpu": cpu_name(),
        "python": platform.python_version(),
        "rows": rows,
    }
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main(quick="--quick" in sys.argv)
