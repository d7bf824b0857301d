"""Paper 001's mission results from ``eval 3dmrm`` record files: one table per decider and coverage over time (PNG).

Each record file is one ``lidarnav eval 3dmrm --records FILE`` run (one decider); the table pairs the deciders on
the worlds they share. Prints a Markdown table and one JSON line; ``--png`` writes the mean coverage (the share of
the true reachable area the robot's map knows) against mission time, one line per decider, a shaded band between the
lowest and highest episode (a finished mission keeps its map: its coverage stays flat after its end). Example::

    python benchmarks/mrm_report.py out/p20/mrm_street_*.jsonl --png out/p20/coverage.png
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def load(path: Path) -> list[dict]:
    out = []
    for line in path.read_text().splitlines():
        if line.strip():
            r = json.loads(line)
            if "outcome" in r and "decider" in r:
                out.append(r)
    return out


def curve(recs: list[dict], ts: np.ndarray) -> np.ndarray:
    """(episodes, len(ts)) coverage at each time (the last sample at or before it)."""
    rows = []
    for r in recs:
        s = np.asarray(r["coverage_series"] or [[0.0, 0.0]], dtype=float)
        idx = np.searchsorted(s[:, 0], ts, side="right") - 1
        rows.append(np.where(idx >= 0, s[np.maximum(idx, 0), 1], 0.0))
    return np.asarray(rows)


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("records", nargs="+", type=Path)
    ap.add_argument("--png", type=Path, default=None)
    a = ap.parse_args(argv)
    runs = {}
    for p in a.records:
        recs = load(p)
        if recs:
            runs.setdefault(recs[0]["decider"], []).extend(recs)
    common = set.intersection(*[{r["world_seed"] for r in v} for v in runs.values()]) if runs else set()
    print(f"{len(common)} worlds shared by {len(runs)} deciders")
    print("| decider | episodes | success | collision | coverage at 60 s | at 120 s | final | obstacle F1 | "
          "frontier F1 | decision accuracy | time (succ.) s |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    out = {}
    for d, recs in sorted(runs.items()):
        rs = [r for r in recs if r["world_seed"] in common]

        def m(k, rs=rs):
            v = [r[k] for r in rs if r.get(k) is not None]
            return round(float(np.mean(v)), 3) if v else None

        succ = [r for r in rs if r["outcome"] == "success"]
        row = {"episodes": len(rs), "success": round(len(succ) / len(rs), 3),
               "collision": round(sum(r["outcome"] == "collision" for r in rs) / len(rs), 3),
               "coverage_60": round(float(np.mean([r["coverage_at"]["60"] for r in rs])), 3),
               "coverage_120": round(float(np.mean([r["coverage_at"]["120"] for r in rs])), 3),
               "coverage": m("coverage"), "obstacle_f1": m("obstacle_f1"), "frontier_f1": m("frontier_f1"),
               "decision_accuracy": m("decision_accuracy"),
               "time_s": round(float(np.mean([r["time_s"] for r in succ])), 1) if succ else None}  # fmt: skip
        out[d] = row
        print(f"| {d} | {row['episodes']} | {row['success']} | {row['collision']} | {row['coverage_60']} | "
              f"{row['coverage_120']} | {row['coverage']} | {row['obstacle_f1']} | {row['frontier_f1']} | "
              f"{row['decision_accuracy']} | {row['time_s']} |")  # fmt: skip
    if a.png is not None and runs:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        t_end = max(r["coverage_series"][-1][0] for v in runs.values() for r in v if r["coverage_series"])
        ts = np.linspace(0.0, t_end, 200)
        fig, ax = plt.subplots(figsize=(7, 4))
        for d, recs in sorted(runs.items()):
            c = curve([r for r in recs if r["world_seed"] in common], ts)
            ax.plot(ts, c.mean(axis=0), label=f"{d} ({len(c)})")
            ax.fill_between(ts, c.min(axis=0), c.max(axis=0), alpha=0.15)
        ax.set_xlabel("mission time (s)")
        ax.set_ylabel("coverage of the reachable area")
        ax.set_ylim(0, 1.02)
        ax.legend()
        ax.grid(alpha=0.3)
        fig.tight_layout()
        a.png.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(a.png, dpi=110)
        print(f"wrote {a.png}")
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
