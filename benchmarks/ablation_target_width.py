"""Paper 000 Fig. 8: validation MAE against the width of the target-lifting FC layer (3 ... 300).

``python benchmarks/ablation_target_width.py`` runs a small default (compact NavCNN, the synthetic dataset,
widths 3 30 105 210 300, 4 epochs, one seed) in a few minutes on 2 CPU cores. For the real ablation::

    python benchmarks/ablation_target_width.py --dataset out/datasets/il --size paper --epochs 20 --seeds 0 1 2

Every run is ``lidarnav.learning.train_il.train`` with ``model.overrides.target_width = W`` (same split by
episode, same seed per column); the best validation MAE of each run is reported. Prints a table, writes
``out/ablation_target_width.json`` and ``.png`` (mean ± spread over seeds), and one JSON object as the last line.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

from lidarnav.fileio import atomic_write_bytes, atomic_write_text
from lidarnav.learning.train_il import config_from_dict, train


def run(args) -> dict:
    results: dict[int, list[float]] = {}
    with tempfile.TemporaryDirectory(prefix="ablation_tw_") as tmp:
        for w in args.widths:
            for seed in args.seeds:
                cfg = config_from_dict(
                    {
                        "dataset": args.dataset,
                        "synthetic": {"episodes": args.synthetic_episodes, "steps": 32, "seed": 0},
                        "model": {"kind": "navcnn", "size": args.size, "overrides": {"target_width": w}},
                        "target_source": args.target_source,
                        "epochs": args.epochs,
                        "batch_size": args.batch,
                        "lr": args.lr,
                        "seed": seed,
                        "patience": 0,
                        "checkpoint_dir": str(Path(tmp) / f"w{w}_s{seed}"),
                        "threads": args.threads,
                        "max_train_batches": args.max_batches,
                        "progress": False,
                        "torchscript": False,
                    },
                    "ablation",
                )
                s = train(cfg, log=lambda *a: None)
                results.setdefault(w, []).append(float(s["best_val_mae"]))
                print(f"target width {w:4d}  seed {seed}: best validation MAE {s['best_val_mae']:.4f}", flush=True)
    rows = [
        {"target_width": w, "val_mae_mean": float(np.mean(v)), "val_mae_min": float(np.min(v)),
         "val_mae_max": float(np.max(v)), "runs": v}
        for w, v in results.items()
    ]
    return {"rows": rows, "config": {k: v for k, v in vars(args).items() if k != "out"}}


def plot(result: dict, path: Path) -> None:
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = result["rows"]
    w = [r["target_width"] for r in rows]
    m = np.array([r["val_mae_mean"] for r in rows])
    lo = m - np.array([r["val_mae_min"] for r in rows])
    hi = np.array([r["val_mae_max"] for r in rows]) - m
    fig, ax = plt.subplots(figsize=(5, 3.2), dpi=120)
    ax.errorbar(w, m, yerr=[lo, hi], marker="o", capsize=3)
    ax.set_xlabel("width of the target FC layer")
    ax.set_ylabel("validation MAE")
    ax.set_title(f"Fig. 8 ablation ({result['config']['size']}, {result['config']['dataset']})", fontsize=9)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--dataset", default="synthetic", help="dataset folder, or 'synthetic'")
    p.add_argument("--synthetic-episodes", type=int, default=24)
    p.add_argument("--size", default="compact", choices=["compact", "paper"])
    p.add_argument("--widths", type=int, nargs="+", default=[3, 30, 105, 210, 300])
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--epochs", type=int, default=4)
    p.add_argument("--batch", type=int, default=64)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--max-batches", type=int, default=None, help="cap on batches per epoch")
    p.add_argument("--target-source", default="gt", choices=["gt", "odom"])
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--out", default="out/ablation_target_width.json")
    a = p.parse_args(argv)
    result = run(a)
    out = Path(a.out)
    atomic_write_text(out, json.dumps(result, indent=2) + "\n")
    plot(result, out.with_suffix(".png"))
    print(f"{'width':>6s} {'MAE mean':>9s} {'min':>7s} {'max':>7s}")
    for r in result["rows"]:
        print(f"{r['target_width']:6d} {r['val_mae_mean']:9.4f} {r['val_mae_min']:7.4f} {r['val_mae_max']:7.4f}")
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
