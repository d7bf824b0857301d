"""Learning curves of ``lidarnav train td3`` runs: success rate vs env steps and vs wall time, one PNG.

    .venv/bin/python benchmarks/plot_td3_curves.py out/td3/wide_s0 out/td3/wide_s1 -o docs/figures/td3_curves.png

Each run directory's ``log.csv``: the validation success (deterministic actor, 100 episodes in the 50 validation
worlds, every 25k steps) as points + line, the training-episode success (with exploration noise) thin. The title
says the conditions (read from the run's config.yaml).
"""

from __future__ import annotations

import argparse
import csv
import io
from pathlib import Path

import yaml


def _rows(run: Path) -> list[dict]:
    with (run / "log.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("-o", "--out", type=Path, required=True)
    a = ap.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from lidarnav.fileio import atomic_write_bytes

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.6))
    cfg = None
    for run in a.runs:
        rows = _rows(run)
        cfg = cfg or yaml.safe_load((run / "config.yaml").read_text())
        c = yaml.safe_load((run / "config.yaml").read_text())
        rg = c["task"].get("r_goal", 100.0)
        label = f"{run.name} ({c['n_envs']} envs, net {c['net_arch']}, batch {c['batch_size']}, r_g {rg:g})"
        for ax, key, scale in ((axes[0], "env_steps", 1e3), (axes[1], "wall_s", 60.0)):
            tr = [(float(r[key]) / scale, float(r["train_success"])) for r in rows if r["train_success"] != ""]
            va = [(float(r[key]) / scale, float(r["val_success"])) for r in rows if r["val_success"] != ""]
            (ln,) = ax.plot(*zip(*va, strict=True), "o-", label=f"{label}: validation") if va else (None,)
            if tr:
                ax.plot(*zip(*tr, strict=True), "-", lw=0.8, alpha=0.5, color=ln.get_color() if ln else None,
                        label=f"{run.name}: training episodes (noisy actions)")  # fmt: skip
    axes[0].set_xlabel("env steps (thousands)")
    axes[1].set_xlabel("wall time (min), loaded 2-core VM, nice 15, 1 torch thread")
    for ax in axes:
        ax.set_ylabel("success rate")
        ax.set_ylim(0, 1)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, loc="upper left")
    t = cfg["task"]
    fig.suptitle(
        f"TD3 (paper 003) on VecSim: {','.join(t['world_kinds'])} worlds (pool {t['pool_size']} train / "
        f"{cfg['val_pool_size']} validation), realism {'on (p3dx preset)' if cfg['realism'] else 'off'}, range noise "
        f"{t['range_noise']} m, no map (scan bins + polar goal), true relative goal", fontsize=9)  # fmt: skip
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    atomic_write_bytes(a.out, buf.getvalue())
    print(a.out)


if __name__ == "__main__":
    main()
