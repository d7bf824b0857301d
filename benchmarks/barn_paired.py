"""Two BARN runs on the same trials, paired: what a change to the navigator did, trial by trial.

    python benchmarks/barn_paired.py A.json B.json

``A.json`` / ``B.json``: ``lidarnav eval barn ... --out FILE.json`` of the same worlds, trials and seed (each trial is
seeded from (seed, world, trial) only, so trial (w, t) is the same episode in both; checked: the two runs must hold
the same (world, trial) set). Prints both rates with Wilson intervals, the mean scores, the discordant pairs and
McNemar's exact p, and the trials that changed outcome; the last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from lidarnav.eval.il_compare import mcnemar_p  # noqa: E402
from lidarnav.eval.stats import wilson_interval  # noqa: E402


def outcome(r: dict) -> str:
    return "success" if r["success"] else ("collision" if r["collision"] else "timeout")


def load(path: Path) -> dict:
    d = json.loads(path.read_text())
    recs = d["records"] if isinstance(d, dict) else d
    return {(int(r["world"]), int(r["trial"])): r for r in recs}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("a", type=Path)
    ap.add_argument("b", type=Path)
    args = ap.parse_args()
    a, b = load(args.a), load(args.b)
    if set(a) != set(b):
        sys.exit(f"the two runs hold different trials: {len(set(a) ^ set(b))} (world, trial) pairs differ")
    keys = sorted(a)
    n = len(keys)
    pairs = Counter((outcome(a[k]), outcome(b[k])) for k in keys)
    only_a = sum(a[k]["success"] and not b[k]["success"] for k in keys)
    only_b = sum(b[k]["success"] and not a[k]["success"] for k in keys)
    res = {"trials": n}
    for name, run in (("a", a), ("b", b)):
        k = sum(bool(run[t]["success"]) for t in keys)
        res[name] = {
            "file": str(args.a if name == "a" else args.b),
            "success": round(k / n, 4),
            "success_ci95": [round(v, 3) for v in wilson_interval(k, n)],
            "collision": round(sum(bool(run[t]["collision"]) for t in keys) / n, 4),
            "mean_score": round(sum(float(run[t]["score"]) for t in keys) / n, 4),
        }
    res["success_only_a"], res["success_only_b"] = only_a, only_b
    res["mcnemar_p"] = mcnemar_p(only_a, only_b)
    res["pairs"] = {f"{x}/{y}": c for (x, y), c in sorted(pairs.items())}
    res["changed"] = [f"world {w} trial {t}: {outcome(a[(w, t)])} -> {outcome(b[(w, t)])}" for w, t in keys
                      if outcome(a[(w, t)]) != outcome(b[(w, t)])]  # fmt: skip
    print(f"{n} paired trials")
    for name in ("a", "b"):
        r = res[name]
        print(f"  {name}: success {r['success']:.4f} {r['success_ci95']}  collision {r['collision']:.4f}  "
              f"mean score {r['mean_score']:.4f}  ({r['file']})")  # fmt: skip
    print(f"  success only in a: {only_a}, only in b: {only_b}, McNemar exact p {res['mcnemar_p']:.3g}")
    for line in res["changed"]:
        print("   ", line)
    print(json.dumps(res))


if __name__ == "__main__":
    main()
