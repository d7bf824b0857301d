"""Ship a TD3 run's best actor as ``td3-nav``: copy ``RUN/best.pt`` to ``lidarnav/learning/weights/td3-nav.pt`` and
write ``td3-nav.provenance.json`` (config, seeds, commands, the run's log, the unseen-world evaluation).

    .venv/bin/python benchmarks/ship_td3_nav.py out/td3/goal300_s0 --eval out/td3/eval_rl.json --machine "..."
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
from pathlib import Path

import yaml

from lidarnav.fileio import atomic_write_text
from lidarnav.learning.dataset import file_sha256
from lidarnav.learning.rl.weights import WEIGHTS_DIR, load_actor


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("run", type=Path)
    ap.add_argument("--eval", type=Path, required=True, help="JSON: {command, summary} of `lidarnav eval rl`")
    ap.add_argument("--config-file", default=None, help="the config file the run was started from")
    ap.add_argument("--machine", default="")
    a = ap.parse_args()
    net, meta = load_actor(a.run / "best.pt")
    cfg = yaml.safe_load((a.run / "config.yaml").read_text())
    with (a.run / "log.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    dst = WEIGHTS_DIR / "td3-nav.pt"
    shutil.copyfile(a.run / "best.pt", dst)
    ev = json.loads(a.eval.read_text())
    cf = a.config_file or f"configs/td3/{a.run.name.rsplit('_s', 1)[0]}.yaml"
    n_par = sum(p.numel() for p in net.parameters())
    prov = {
        "model": "td3-nav",
        "weights": dst.name,
        "weights_sha256": file_sha256(dst),
        "what": f"paper-003 TD3 actor ({meta['hidden'][0]}-{meta['hidden'][1]}, {n_par:,} "
        "parameters), Stable-Baselines3 TD3 with the paper's twin critics, trained on VecSim",
        "reproduce": [f"lidarnav train td3 --config {cf}", f"cp {a.run}/best.pt lidarnav/learning/weights/td3-nav.pt"],
        "config": cfg,
        "selected": {
            "by": "validation success (then lower collision) on the validation pool, tuned on",
            "env_steps": meta["train"].get("env_steps"),
            "val_success": meta["train"].get("val_success"),
            "val_collision": meta["train"].get("val_collision"),
        },  # fmt: skip
        "seeds": {
            "training": cfg["seed"],
            "train_world_seeds": f"{cfg['task']['world_seed']} + i, i < {cfg['task']['pool_size']}",
            "validation_world_seeds": f"{cfg['val_world_seed']} + i, i < {cfg['val_pool_size']}",
            "evaluation_world_seeds": "10^9 + S*10^6 + i (never trained on)",
        },  # fmt: skip
        "log_last_row": rows[-1] if rows else None,
        "conditions": "realism layer on (p3dx preset: latency, scan delay, motor lag, slip), range noise "
        f"{cfg['task'].get('range_noise')} m; training and validation see the true relative goal; no map",
        "evaluation": ev,
        "machine": a.machine,
        "determinism": "SB3 TD3 on CPU with a fixed seed; the run was not repeated bit for bit (wall-clock order "
        "of nothing matters, but torch's CPU kernels may differ across builds)",
    }
    atomic_write_text(WEIGHTS_DIR / "td3-nav.provenance.json", json.dumps(prov, indent=1) + "\n")
    print(dst, prov["weights_sha256"])


if __name__ == "__main__":
    main()
