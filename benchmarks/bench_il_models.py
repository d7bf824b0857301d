"""Paper-000 model benchmark: ``python benchmarks/bench_il_models.py [--threads 2] [--steps 20] [--quick]``.

For NavCNN at the ``paper``, ``compact``, ``compact-memory`` and ``compact-memory-scan`` sizes and PfeifferNet
at ``paper`` and ``compact``: parameter count, training throughput
(samples/s of forward + MAE + backward + Adam step at batch 64, random inputs, ``torch.set_num_threads(threads)``,
after warm-up steps) and the ``il-cnn`` / ``il-pfeiffer`` controller step at batch 1 with one thread, on a real
VLP-16 sweep (28,800 points) of a generated office: paper000 preprocessing (or the 720-bin scan) + inference.
Wall-clock step times are reported with the thread CPU time of the step (less sensitive to a loaded machine) and
the load average. Prints a table, writes ``out/bench_il_models.json``, and prints one JSON object as the last line.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np
import torch

from lidarnav.fileio import atomic_write_text
from lidarnav.learning.il_controller import ILController
from lidarnav.learning.models import build_model, count_parameters
from lidarnav.planning.base import Goal, Observation


def train_throughput(kind: str, size: str, batch: int, steps: int, threads: int) -> float:
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    m = build_model(kind, size)
    c = m.config
    x = torch.randn(batch, c.input_points, 3) * 3 if kind == "navcnn" else torch.rand(batch, c.n_beams) * 10
    t, y = torch.randn(batch, 3), torch.randn(batch, 2)
    opt = torch.optim.Adam(m.parameters(), lr=1e-3)

    def step():
        loss = (m(x, t) - y).abs().mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    for _ in range(3):
        step()
    t0 = time.perf_counter()
    for _ in range(steps):
        step()
    return batch * steps / (time.perf_counter() - t0)


def controller_step_ms(kind: str, size: str, sweep, pose, steps: int) -> dict:
    torch.manual_seed(0)
    ctl = ILController(model_object=build_model(kind, size), kind=kind, threads=1)
    goal = Goal(pose[0] + 4.0, pose[1] + 1.0)
    # time advances 0.1 s a step: a memory model's ring buffer fills (30 inputs) and its kernel runs every step
    obs = [Observation(t=0.1 * i, pose=pose, extra={"cloud": sweep}) for i in range(35 + steps)]
    for o in obs[:35]:
        ctl.act(o, goal)
    ts, cpu = [], []
    for o in obs[35:]:
        t0, c0 = time.perf_counter(), time.thread_time()
        ctl.act(o, goal)
        ts.append((time.perf_counter() - t0) * 1e3)
        cpu.append((time.thread_time() - c0) * 1e3)
    return {"median_ms": float(np.median(ts)), "p95_ms": float(np.percentile(ts, 95)), "cpu_ms": float(np.median(cpu))}


def office_sweep():
    from lidarnav.robot import RobotState
    from lidarnav.sensors.lidar import Lidar3D
    from lidarnav.sensors.raycast import packed_for
    from lidarnav.world.generators import generate

    scene = generate("office", 0)
    r = scene.start
    st = RobotState(x=0.5 * (r.x_min + r.x_max), y=0.5 * (r.y_min + r.y_max))
    return Lidar3D().read(packed_for(scene), 0, st).cloud, (st.x, st.y, 0.0)


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--batch", type=int, default=64)
    p.add_argument("--steps", type=int, default=20, help="timed training steps per model")
    p.add_argument("--ctl-steps", type=int, default=100, help="timed controller steps per model")
    p.add_argument("--quick", action="store_true", help="5 training steps, 20 controller steps")
    p.add_argument("--out", default="out/bench_il_models.json")
    a = p.parse_args(argv)
    if a.quick:
        a.steps, a.ctl_steps = 5, 20
    sweep, pose = office_sweep()
    rows = []
    models = [("navcnn", s) for s in ("paper", "compact", "compact-memory", "compact-memory-scan")]
    for kind, size in models + [("pfeiffer", "paper"), ("pfeiffer", "compact")]:
        sps = train_throughput(kind, size, a.batch, a.steps, a.threads)
        lat = controller_step_ms(kind, size, sweep, pose, a.ctl_steps)
        rows.append(
            {
                "model": kind,
                "size": size,
                "parameters": count_parameters(build_model(kind, size)),
                "train_samples_per_s": round(sps, 1),
                "step_median_ms": round(lat["median_ms"], 3),
                "step_p95_ms": round(lat["p95_ms"], 3),
                "step_cpu_ms": round(lat["cpu_ms"], 3),
            }
        )
        r = rows[-1]
        print(
            f"{kind:9s} {size:19s} {r['parameters']:>10,d} params  train {r['train_samples_per_s']:8.1f} samples/s "
            f"(batch {a.batch}, {a.threads} threads)  step {r['step_median_ms']:.2f} ms median, "
            f"{r['step_p95_ms']:.2f} ms p95, {r['step_cpu_ms']:.2f} ms CPU (batch 1, 1 thread)"
        )
    result = {
        "rows": rows,
        "load_average": list(os.getloadavg()),
        "cpus": os.cpu_count(),
        "batch": a.batch,
        "threads": a.threads,
        "sweep_points": len(sweep),
        "torch": torch.__version__,
        "machine": platform.processor() or platform.machine(),
    }
    atomic_write_text(Path(a.out), json.dumps(result, indent=2) + "\n")
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
