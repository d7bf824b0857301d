"""TD3 actor export to TorchScript, checked against eager PyTorch, and its batch-1 step time.

``lidarnav export-rl --model td3-nav -o td3-nav.ts --json``: ``torch.jit.script`` of the actor (eval mode; the
file holds the weights' meta as ``extra_files["meta.json"]``), loaded back with ``torch.jit.load`` and compared
with the eager actor on ``n`` observations recorded in a held-out world (VecSim, world seed >= 10⁹, realism on,
the actor driving); ``max_abs_diff`` over all outputs must stay within ``tolerance`` (exit 1 above). The record
also gives the median ms of one ``td3`` controller step at batch 1 (a 360-beam LaserScan → bins → TorchScript
forward → command), measured on this machine with one torch thread (a figure, not a test).
"""

from __future__ import annotations

import json
import math
import time
import warnings
from pathlib import Path

import numpy as np

__all__ = ["export_torchscript", "step_ms"]


def _recorded_obs(path, n: int, seed: int) -> np.ndarray:
    import torch

    from lidarnav.learning.collect import eval_world_seed
    from lidarnav.learning.rl.weights import load_actor
    from lidarnav.sim.realism import realism_for
    from lidarnav.sim.task import NavTaskConfig
    from lidarnav.sim.vecsim import VecSim

    net, meta = load_actor(path)
    sim = VecSim(8, NavTaskConfig(world_seed=eval_world_seed(seed, 0), pool_size=2), seed=seed,
                 realism=realism_for("p3dx"))  # fmt: skip
    obs = sim.reset(seed)
    out = []
    while sum(len(o) for o in out) < n:
        out.append(obs.copy())
        with torch.inference_mode():
            obs = sim.step(net(torch.from_numpy(obs)).numpy().astype(np.float64))[0]
    return np.concatenate(out)[:n]


def export_torchscript(model: str, out, n: int = 200, seed: int = 0, tolerance: float = 1e-5) -> dict:
    import torch

    from lidarnav.fileio import atomic_write_bytes
    from lidarnav.learning.dataset import file_sha256
    from lidarnav.learning.rl.weights import load_actor, resolve_rl_weights

    torch.set_num_threads(1)
    path = resolve_rl_weights(model)
    net, meta = load_actor(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sm = torch.jit.script(net.eval())
    import io

    buf = io.BytesIO()
    extra = {"meta.json": json.dumps({k: v for k, v in meta.items() if k != "train"})}
    torch.jit.save(sm, buf, _extra_files=extra)
    atomic_write_bytes(Path(out), buf.getvalue())
    loaded = torch.jit.load(str(out))
    x = torch.from_numpy(_recorded_obs(path, n, seed))
    diff = 0.0
    with torch.inference_mode():
        for i in range(x.shape[0]):
            d = (loaded(x[i : i + 1]) - net(x[i : i + 1])).abs().max()
            diff = max(diff, float(d))
    return {
        "model": str(model),
        "weights_sha256": file_sha256(path),
        "format": "torchscript",
        "out": str(out),
        "inputs": int(x.shape[0]),
        "max_abs_diff": diff,
        "tolerance": tolerance,
        "ok": bool(diff <= tolerance and math.isfinite(diff)),
        "controller_step_ms_median": round(step_ms(str(path)), 4),
    }


def step_ms(model: str, repeats: int = 300) -> float:
    """Median ms of one ``td3`` controller step at batch 1 (LaserScan of 360 beams, TorchScript)."""
    from lidarnav.learning.rl.controller import TD3Controller
    from lidarnav.planning.base import Goal, Observation
    from lidarnav.sensors.lidar import LaserScan, beam_angles

    ctl = TD3Controller(model=model, jit=True, threads=1)
    rng = np.random.default_rng(0)
    a = beam_angles(2 * math.pi, 360).astype(np.float32)
    goal = Goal(8.0, 3.0)
    ts = []
    for k in range(repeats + 20):
        scan = LaserScan(rng.uniform(0.3, 12.0, 360).astype(np.float32), a, 0.05, 10.0)
        o = Observation(t=0.0, pose=(0.1 * k % 5, 0.0, 0.0), scan=scan)
        t0 = time.perf_counter()
        ctl.act(o, goal)
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts[20:]) * 1e3)
