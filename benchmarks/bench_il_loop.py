"""The learned controller's step inside closed-loop episodes, per numba threading layer:
``python benchmarks/bench_il_loop.py [--model il-cnn-scan] [--episodes 6] [--seed 0] [--layers omp,workqueue]``.

``bench_il_models.py`` times the controller step alone; in an episode the step follows the simulator's VLP-16
raycast (a numba parallel kernel) every 0.1 s of simulated time, and with numba's ``omp`` layer the spinning
OpenMP workers made it 3-8x slower (lidarnav/_threads.py). Each layer runs in its own process (the layer is fixed
at the first parallel kernel), one after the other, on the same episodes (``lidarnav eval il``'s, corridor /
office / hall, seed ``--seed``), one process, torch 1 thread, numba's default thread count. Reported per layer:
the per-episode mean control step (median and max over episodes), wall seconds per simulated second, a
microbenchmark run first in the fresh process (network forward before any raycast has run, then right after a
raycast, median of 50 each) and the outcomes — which must be
identical across layers (the raycast is the same computation). Prints a table, writes ``out/bench_il_loop.json``
and prints one JSON object as the last line.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path


def child(model: str, episodes: int, seed: int) -> dict:
    import numba
    import torch

    torch.set_num_threads(1)
    from lidarnav.eval.il_eval import ILEvalConfig, build_controller, make_episodes, run_episode
    from lidarnav.robot import preset
    from lidarnav.sensors import Mount
    from lidarnav.sensors.lidar import Lidar3D, Lidar3DConfig
    from lidarnav.sim.simulator import Simulator

    eps = make_episodes(["corridor", "office", "hall"], episodes, seed)
    ctl = build_controller("il-cnn", model)
    # microbenchmark first, in the fresh process: the frozen network before any raycast, then right after one
    r = preset("p3dx")
    lidar = Lidar3D(Lidar3DConfig(mount=Mount(r.lidar_mount[0], r.lidar_mount[1], r.lidar_mount[2], 0.0)))
    sim = Simulator(eps[0].scene(), r, {}, dt=0.1, goal_tolerance=0.0)
    sim.reset(eps[0].start)
    c = ctl.model.config
    x, tgt = torch.randn(1, c.input_points, 3), torch.randn(1, 3)

    def fwd() -> float:
        with torch.inference_mode():
            a = time.perf_counter()
            ctl._net(x, tgt)
            return (time.perf_counter() - a) * 1e3

    for _ in range(5):
        fwd()
    alone = [fwd() for _ in range(50)]
    after = []
    for _ in range(50):
        lidar.read(sim.packed, 0, sim.state)
        after.append(fwd())
    recs = []
    t0 = time.perf_counter()
    for ep in eps:
        recs.append(run_episode(ep, ctl, ILEvalConfig()))
    wall = time.perf_counter() - t0
    ms = [rec["control_ms_mean"] for rec in recs]
    return {
        "layer": numba.threading_layer(),
        "numba_threads": numba.get_num_threads(),
        "episodes": len(recs),
        "control_ms_median": round(statistics.median(ms), 2),
        "control_ms_max": round(max(ms), 2),
        "wall_per_sim_s": round(wall / sum(rec["time_s"] for rec in recs), 4),
        "forward_before_any_raycast_ms": round(statistics.median(alone), 3),
        "forward_after_raycast_ms": round(statistics.median(after), 3),
        "outcomes": [[rec["outcome"], rec["final"]] for rec in recs],
    }


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="il-cnn-scan")
    ap.add_argument("--episodes", type=int, default=6)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--layers", default="omp,workqueue")
    ap.add_argument("--out", default="out/bench_il_loop.json")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        print(json.dumps(child(a.model, a.episodes, a.seed)))
        return {}
    rows = []
    for layer in a.layers.split(","):
        env = dict(os.environ, NUMBA_THREADING_LAYER=layer)
        cmd = [sys.executable, __file__, "--child", "--model", a.model, "--episodes", str(a.episodes)]
        res = subprocess.run([*cmd, "--seed", str(a.seed)], env=env, capture_output=True, text=True)
        if res.returncode != 0:
            raise SystemExit(f"layer {layer!r}: child failed:\n{res.stderr[-2000:]}")
        rows.append(json.loads(res.stdout.strip().splitlines()[-1]))
    same = all(r["outcomes"] == rows[0]["outcomes"] for r in rows)
    base = rows[0]
    head = ("layer", "step median ms", "step max ms", "wall/sim-s", "fwd, no ray", "fwd after ray")
    print(f"{head[0]:<10} {head[1]:>14} {head[2]:>11} {head[3]:>10} {head[4]:>11} {head[5]:>13}")
    for r in rows:
        print(
            f"{r['layer']:<10} {r['control_ms_median']:>14.2f} {r['control_ms_max']:>11.2f}"
            f" {r['wall_per_sim_s']:>10.3f} {r['forward_before_any_raycast_ms']:>11.3f}"
            f" {r['forward_after_raycast_ms']:>13.3f}"
        )
    result = {
        "benchmark": "il_loop",
        "model": a.model,
        "seed": a.seed,
        "episodes": a.episodes,
        "identical_outcomes": same,
        "layers": [{k: v for k, v in r.items() if k != "outcomes"} for r in rows],
        "step_ratio_first_to_others": [round(base["control_ms_median"] / r["control_ms_median"], 2) for r in rows],
        "wall_ratio_first_to_others": [round(base["wall_per_sim_s"] / r["wall_per_sim_s"], 2) for r in rows],
        "machine": platform.node(),
        "cpus": os.cpu_count(),
        "load_average": [round(v, 2) for v in os.getloadavg()],
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
    }
    from lidarnav.fileio import atomic_write_text

    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(Path(a.out), json.dumps(result, indent=2) + "\n")
    print(json.dumps(result))
    if not same:
        raise SystemExit("outcomes differ between threading layers")
    return result


if __name__ == "__main__":
    main()
