"""Paper 001's Table 1 and Table 2 from one command (issue 20): closed-loop missions in unseen worlds, the frontier
baseline on the same worlds, and every decision model on the same held-out decisions.

    python benchmarks/bench_3dmrm_tables.py --dqn out/dqfd --sup out/dnn --sup out/rnn --sup out/lstm \\
        --val out/dec_val.jsonl --episodes 100 --seed 2 --localization lidar_odometry --workers 2 --out out/tables

1. ``eval 3dmrm`` with the DQN as decider and with the frontier-exploration baseline on the same ``--episodes``
   unseen worlds (evaluation seeds ≥ 10⁹ of ``--seed``); each supervised model (``--sup``) on the first
   ``--baseline-episodes`` of them (Table 2's localisation error is a property of a drive). Record files in
   ``--out`` (``DECIDER.jsonl``), so a run cut short resumes.
2. ``eval decisions`` for every model on the held-out traced decisions ``--val`` (accuracy against the oracle,
   RMSE, loss: :mod:`lidarnav.learning.decision_eval`).
3. Table 1 (per decider: frontier F1, obstacle F1 — of the final map, and around the robot in its own frame —,
   decision accuracy, success, collision, coverage at 60 / 120 s,
   path length, next to the paper's 97.26 / 97.96 / 98.32 %), Table 2 (per model: offline accuracy, RMSE, loss,
   closed-loop decision accuracy and localisation error), the coverage PNG (``benchmarks/mrm_report.py``); the
   last line is one JSON object.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

PAPER_TABLE1 = {"frontier_f1": 0.9726, "obstacle_f1": 0.9796, "decision_accuracy": 0.9832}


def table1(summaries: dict) -> str:
    """Markdown Table 1 from ``{decider: summarise_mrm summary}``."""
    lines = ["| decider | episodes | frontier F1 whole map / planar layer / around the robot | obstacle F1 whole "
             "map / planar layer / around the robot | decision accuracy | success | collision | "
             "coverage 60 s / 120 s | path m (successes) |",
             "|---|---:|---|---|---:|---:|---:|---|---:|",
             f"| paper 001 (Toronto-3D) | – | {PAPER_TABLE1['frontier_f1']} | {PAPER_TABLE1['obstacle_f1']} | "
             f"{PAPER_TABLE1['decision_accuracy']} | – | – | – | – |"]  # fmt: skip
    for d, s in summaries.items():
        cov = s.get("coverage_at", {})
        lines.append(f"| {d} | {s['episodes']} | {s.get('frontier_f1')} / {s.get('planar_frontier_f1')} / "
                     f"{s.get('local_frontier_f1')} | "
                     f"{s.get('obstacle_f1')} / {s.get('planar_obstacle_f1')} / {s.get('local_obstacle_f1')} | "
                     f"{s.get('decision_accuracy')} | {s['success']} | {s['collision']} | "
                     f"{cov.get('60')} / {cov.get('120')} | {s.get('mean_path_m')} |")  # fmt: skip
    return "\n".join(lines)


def table2(decisions: dict, summaries: dict, names: dict) -> str:
    """Markdown Table 2: ``decisions`` = :func:`score_decisions` result, ``summaries`` per closed-loop decider,
    ``names`` model path -> decider name."""
    lines = [f"held-out decisions: {decisions['decisions']} in {decisions['missions']} missions "
             f"(labels {decisions['labels']}; always '{decisions['majority']['label']}': "
             f"{decisions['majority']['accuracy']})", "",
             "| model | accuracy (held-out decisions) | RMSE | loss | closed-loop decision accuracy | "
             "localisation error m | closed-loop episodes |",
             "|---|---:|---:|---:|---:|---:|---:|"]  # fmt: skip
    for path, r in decisions["models"].items():
        d = names.get(path, r["kind"])
        s = summaries.get(d, {})
        lines.append(f"| {d} ({r['kind']}) | {r['accuracy']} | {r['rmse']} | {r['loss']} | "
                     f"{s.get('decision_accuracy')} | {s.get('estimate_error_m')} | {s.get('episodes', 0)} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dqn", type=Path, required=True, help="the DQN run (decision.pt)")
    ap.add_argument("--sup", type=Path, action="append", default=[], help="a supervised decider's directory")
    ap.add_argument("--val", type=Path, action="append", required=True, help="held-out traced decisions")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--baseline-episodes", type=int, default=20, help="closed-loop episodes per --sup model")
    ap.add_argument("--seed", type=int, default=2)
    ap.add_argument("--kinds", default="street")
    ap.add_argument("--localization", default="lidar_odometry")
    ap.add_argument("--pantilt-map", action="store_true", help="the pan-tilt camera's frames into the 3D map")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args(argv)
    from lidarnav.eval.mrm import evaluate_mrm
    from lidarnav.learning.decision_eval import score_decisions
    from lidarnav.learning.decision_sup import SupervisedDecider

    a.out.mkdir(parents=True, exist_ok=True)
    kinds = tuple(k for k in a.kinds.split(",") if k)
    runs = [("dqn", a.dqn, a.episodes), ("frontier", None, a.episodes)]
    names = {str(a.dqn): "dqn"}
    for p in a.sup:
        arch = SupervisedDecider(p).meta["arch"]
        runs.append((arch, p, min(a.baseline_episodes, a.episodes)))
        names[str(p)] = arch
    summaries, files = {}, []
    for decider, model, n in runs:
        f = a.out / f"{decider}.jsonl"
        s, _ = evaluate_mrm(decider, kinds, n, a.seed, a.workers, localization=a.localization, record_file=f,
                            model=model, progress=True, pantilt=a.pantilt_map)  # fmt: skip
        summaries[decider] = s
        files.append(f)
    decisions = score_decisions([a.dqn, *a.sup], a.val)
    t1, t2 = table1(summaries), table2(decisions, summaries, names)
    print(f"kinds {list(kinds)}, evaluation seed {a.seed} (unseen worlds), localisation {a.localization}, "
          f"realism on, the robot's own map\n\nTable 1\n\n{t1}\n\nTable 2\n\n{t2}\n")  # fmt: skip
    spec = importlib.util.spec_from_file_location("mrm_report", Path(__file__).resolve().parent / "mrm_report.py")
    rep = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(rep)
    rep.main([str(f) for f in files[:2]] + ["--png", str(a.out / "coverage.png")])
    out = {"table1": summaries, "decisions": decisions}
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
