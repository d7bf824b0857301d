"""Export benchmark (issue 24): ``python benchmarks/bench_export.py [--steps 30] [--repeats 20] [--models a,b]``.

For every shipped learned controller: record ``steps`` control steps of held-out episode 0 (office, seed 0) with
the torch controller (``lidarnav.learning.export.record_episode``), export ONNX and TorchScript, and report

- ``max_abs_diff`` of each export against eager PyTorch on those recorded inputs (batch 1);
- the network step at batch 1 on the recorded inputs: eager PyTorch, the frozen TorchScript copy the torch
  controller runs (``jit=True``), and onnxruntime — ``torch.set_num_threads(1)``, ``intra_op_num_threads=1``,
  interleaved call by call in the same run, median over ``repeats`` passes (wall time and thread CPU time);
- the controller step (``ILController.act``: preprocessing, memory, scan points, network, limits) on the recorded
  observations, torch backend vs onnx backend, interleaved episode by episode, median per step.

Prints a table, writes ``out/bench_export.json`` and prints one JSON object as the last line.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import onnxruntime
import torch

from lidarnav.fileio import atomic_write_text
from lidarnav.learning.export import export_model, record_episode
from lidarnav.learning.il_controller import SHIPPED_MODELS, WEIGHTS_DIR, ILController, resolve_weights
from lidarnav.learning.onnx_net import OnnxNet
from lidarnav.learning.train_il import load_weights, script_model


def _timed(fn) -> tuple[float, float]:
    w0, c0 = time.perf_counter(), time.thread_time()
    fn()
    return (time.perf_counter() - w0) * 1e3, (time.thread_time() - c0) * 1e3


def network_ms(name: str, onnx_file: Path, inputs: np.ndarray, targets: np.ndarray, repeats: int) -> dict:
    net, _ = load_weights(resolve_weights(name))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        frozen = torch.jit.freeze(script_model(net))
    onet = OnnxNet(onnx_file, threads=1)
    xs = [torch.from_numpy(inputs[i : i + 1]) for i in range(len(inputs))]
    ts = [torch.from_numpy(targets[i : i + 1]) for i in range(len(targets))]
    runs = {
        "eager": lambda i: net(xs[i], ts[i]),
        "torchscript": lambda i: frozen(xs[i], ts[i]),
        "onnx": lambda i: onet(inputs[i : i + 1], targets[i : i + 1]),
    }
    times: dict[str, list] = {k: [] for k in runs}
    with torch.inference_mode():
        for i in range(min(5, len(inputs))):  # warm-up (the frozen graph optimises on its first calls)
            for f in runs.values():
                f(i)
        for _ in range(repeats):
            for i in range(len(inputs)):
                for k, f in runs.items():
                    times[k].append(_timed(lambda f=f, i=i: f(i)))
    out = {}
    for k, v in times.items():
        a = np.asarray(v)
        out[f"{k}_ms"] = round(float(np.median(a[:, 0])), 4)
        out[f"{k}_cpu_ms"] = round(float(np.median(a[:, 1])), 4)
    return out


def controller_ms(name: str, onnx_file: Path, rec, repeats: int) -> dict:
    ctls = {"torch": ILController(model=name, kind=None, stop_at_goal=False),
            "onnx": ILController(model=str(onnx_file), kind=None, stop_at_goal=False)}
    goal = rec.goal_object()
    times: dict[str, list] = {k: [] for k in ctls}
    raw: dict[str, list] = {k: [] for k in ctls}
    for r in range(repeats + 1):  # the first pass is a warm-up
        for k, c in ctls.items():
            c.reset()
            for o in rec.observations:
                t = _timed(lambda c=c, o=o: c.act(o, goal))
                if r:
                    times[k].append(t)
                elif "raw" in c.last_info:
                    raw[k].append(c.last_info["raw"])
    out = {}
    for k, v in times.items():
        a = np.asarray(v)
        out[f"ctl_{k}_ms"] = round(float(np.median(a[:, 0])), 4)
        out[f"ctl_{k}_cpu_ms"] = round(float(np.median(a[:, 1])), 4)
    out["ctl_max_abs_diff"] = float(np.abs(np.asarray(raw["torch"]) - np.asarray(raw["onnx"])).max())
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--models", default=",".join(n for n, f in SHIPPED_MODELS.items() if (WEIGHTS_DIR / f).is_file()))
    ap.add_argument("--out", default="out/bench_export.json")
    a = ap.parse_args()
    torch.set_num_threads(1)
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for name in a.models.split(","):
            rec = record_episode(name, steps=a.steps)
            onnx_file = Path(d) / f"{name}.onnx"
            r_onnx = export_model(name, "onnx", onnx_file, recording=rec)
            r_ts = export_model(name, "torchscript", Path(d) / f"{name}.ts", recording=rec)
            row = {
                "model": name,
                "samples": rec.samples,
                "input": list(rec.inputs.shape[1:]),
                "onnx_max_abs_diff": r_onnx["max_abs_diff"],
                "torchscript_max_abs_diff": r_ts["max_abs_diff"],
                "onnx_bytes": r_onnx["bytes"],
                "onnx_export_s": r_onnx["export_s"],
                **network_ms(name, onnx_file, rec.inputs, rec.targets, a.repeats),
                **controller_ms(name, onnx_file, rec, max(1, a.repeats // 4)),
            }
            rows.append(row)
    hdr = (f"{'model':<20} {'onnx diff':>9} {'ts diff':>8} {'eager ms':>8} {'ts ms':>7} {'onnx ms':>7} "
           f"{'ctl torch ms':>12} {'ctl onnx ms':>11} {'ctl diff':>8}")
    print(hdr)
    for r in rows:
        print(f"{r['model']:<20} {r['onnx_max_abs_diff']:>9.2g} {r['torchscript_max_abs_diff']:>8.2g} "
              f"{r['eager_ms']:>8.3f} {r['torchscript_ms']:>7.3f} {r['onnx_ms']:>7.3f} {r['ctl_torch_ms']:>12.3f} "
              f"{r['ctl_onnx_ms']:>11.3f} {r['ctl_max_abs_diff']:>8.2g}")
    res = {
        "rows": rows,
        "steps": a.steps,
        "repeats": a.repeats,
        "torch": torch.__version__,
        "onnxruntime": onnxruntime.__version__,
        "threads": 1,
        "python": platform.python_version(),
        "loadavg": [round(v, 2) for v in os.getloadavg()],
    }
    atomic_write_text(a.out, json.dumps(res, indent=1) + "\n")
    print(json.dumps(res))


if __name__ == "__main__":
    main()
