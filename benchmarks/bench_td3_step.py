"""Batch-1 step time of the ``td3`` controller (360-beam LaserScan -> 21 bins -> actor -> command), for actors of
the trained size (256, 256) and the paper / reference size (800, 600), TorchScript, one torch thread.

    nice -n 15 .venv/bin/python benchmarks/bench_td3_step.py

Random weights (the time does not depend on the values). Prints one JSON line.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import torch

from lidarnav.learning.rl.actor import ActorNet
from lidarnav.learning.rl.controller import TD3Controller
from lidarnav.learning.rl.export import step_ms
from lidarnav.learning.rl.weights import save_actor
from lidarnav.sim.task import NavTaskConfig


def main() -> None:
    torch.set_num_threads(1)
    out = {}
    with tempfile.TemporaryDirectory() as d:
        for h in ((256, 256), (800, 600)):
            p = Path(d) / f"a{h[0]}.pt"
            save_actor(p, ActorNet(23, h), NavTaskConfig())
            out[f"{h[0]}x{h[1]}_torchscript_ms"] = round(step_ms(str(p)), 4)
            ctl = TD3Controller(model=str(p), jit=False)
            out[f"{h[0]}x{h[1]}_params"] = sum(v.numel() for v in ctl.model.parameters())
    print(json.dumps(out))


if __name__ == "__main__":
    main()
