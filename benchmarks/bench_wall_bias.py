"""How well a planar scan measures its own range bias on straight walls (issue 23, ``wall_range_bias``).

For each generated world kind and seed, one 360-beam scan (1 cm noise, 10 m range) from a random free pose, read
with each range bias; prints how often an estimate comes out and its spread, then one JSON line. Example::

    python benchmarks/bench_wall_bias.py --seeds 6 --biases 0,0.1,-0.05
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def _f(v) -> str:
    return f"{v:7.3f}" if v is not None else "      –"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--kinds", default="corridor,office,hall,warehouse,cluttered")
    ap.add_argument("--seeds", type=int, default=6)
    ap.add_argument("--first-seed", type=int, default=900)
    ap.add_argument("--biases", default="0,0.1,-0.05")
    a = ap.parse_args()
    from lidarnav.navigation.safety import wall_range_bias
    from lidarnav.robot import preset
    from lidarnav.sensors.base import Faults, Mount
    from lidarnav.sensors.lidar import Lidar2D
    from lidarnav.sim.simulator import Simulator
    from lidarnav.world.generators import generate

    robot = preset("p3dx")
    biases = [float(b) for b in a.biases.split(",")]
    rng = np.random.default_rng(0)
    out: dict = {"settings": vars(a), "kinds": {}}
    ms = []
    for kind in a.kinds.split(","):
        est: dict[float, list] = {b: [] for b in biases}
        for seed in range(a.first_seed, a.first_seed + a.seeds):
            scene = generate(kind, seed)
            sim = Simulator(scene, robot, {})
            x0, y0, x1, y1 = scene.bounds
            for _ in range(200):
                pose = (rng.uniform(x0, x1), rng.uniform(y0, y1), rng.uniform(-np.pi, np.pi))
                if sim.collides(*pose, 0.3) < 0:
                    break
            for b in biases:
                lid = Lidar2D(n_beams=360, max_range=10.0, noise_std=0.01, mount=Mount(0.0, 0.0, 0.2, 0.0), seed=seed,
                              faults=Faults(bias=b) if b else None)
                obs = Simulator(scene, robot, {"scan": lid}).reset(pose)
                t = time.perf_counter()
                e = wall_range_bias(obs["scan"].ranges, obs["scan"].angles)
                ms.append(1e3 * (time.perf_counter() - t))
                est[b].append(e)
        out["kinds"][kind] = {str(b): v for b, v in est.items()}
    print(f"{'bias':>6} {'estimates':>10} {'min':>7} {'median':>7} {'max':>7}")
    summary = {}
    for b in biases:
        vals = [v for k in out["kinds"].values() for v in k[str(b)] if v is not None]
        n = sum(len(k[str(b)]) for k in out["kinds"].values())
        row = {"scans": n, "estimates": len(vals), "min": min(vals, default=None), "median":
               float(np.median(vals)) if vals else None, "max": max(vals, default=None)}
        summary[str(b)] = row
        print(f"{b:6.2f} {len(vals):>4} / {n:<3} {_f(row['min'])} {_f(row['median'])} {_f(row['max'])}")
    out["summary"] = summary
    out["ms_per_scan_median"] = float(np.median(ms))
    print(json.dumps(out))


if __name__ == "__main__":
    main()
