"""benchmarks/bench_3dmrm_tables.py: Table 1 / Table 2 assembled from mission summaries and held-out decisions."""

from __future__ import annotations

import importlib.util
from pathlib import Path

_SPEC = importlib.util.spec_from_file_location(
    "bench_3dmrm_tables", Path(__file__).resolve().parent.parent / "benchmarks" / "bench_3dmrm_tables.py")
bt = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(bt)


def _summary(n, succ, fr, ob, acc, est):
    return {"episodes": n, "success": succ, "collision": 0.0, "frontier_f1": fr, "obstacle_f1": ob,
            "decision_accuracy": acc, "coverage_at": {"60": 0.7, "120": 0.99}, "mean_path_m": 80.1,
            "estimate_error_m": est, "local_frontier_f1": round(fr + 0.1, 4), "local_obstacle_f1": round(ob + 0.05, 4),
            "planar_frontier_f1": round(fr - 0.05, 4), "planar_obstacle_f1": round(ob - 0.06, 4)}


def test_tables_put_each_figure_in_its_row():
    s = {"dqn": _summary(100, 0.97, 0.81, 0.93, 0.987, 0.16), "frontier": _summary(100, 0.9, 0.7, 0.9, 0.79, 0.2),
         "lstm": _summary(20, 0.95, 0.8, 0.92, 0.97, 0.17)}
    t1 = bt.table1(s).splitlines()
    assert t1[2].startswith("| paper 001 (Toronto-3D) | – | 0.9726 | 0.9796 | 0.9832 |")
    assert "| dqn | 100 | 0.81 / 0.76 / 0.91 | 0.93 / 0.87 / 0.98 | 0.987 | 0.97 | 0.0 | 0.7 / 0.99 | 80.1 |" in t1
    dec = {"decisions": 700, "missions": 14, "labels": {"normal": 100, "search": 550, "avoid": 50},
           "majority": {"label": "search", "accuracy": 0.7857},
           "models": {"out/dqfd": {"kind": "dqn", "accuracy": 0.99, "rmse": 0.2, "loss": 0.4},
                      "out/lstm": {"kind": "lstm", "accuracy": 0.98, "rmse": 0.1, "loss": 0.08}}}
    t2 = bt.table2(dec, s, {"out/dqfd": "dqn", "out/lstm": "lstm"}).splitlines()
    assert t2[0].startswith("held-out decisions: 700 in 14 missions")
    assert "| dqn (dqn) | 0.99 | 0.2 | 0.4 | 0.987 | 0.16 | 100 |" in t2
    assert "| lstm (lstm) | 0.98 | 0.1 | 0.08 | 0.97 | 0.17 | 20 |" in t2
