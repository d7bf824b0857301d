"""benchmarks/mrm_report.py: eval 3dmrm record files -> a table on shared worlds and coverage over time."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _rec(decider: str, ws: int, outcome: str, series, cov_at) -> dict:
    return {"task": f"3dmrm/{decider}/street/{ws}", "decider": decider, "world_seed": ws, "outcome": outcome,
            "time_s": series[-1][0], "coverage": series[-1][1], "coverage_series": series,
            "coverage_at": cov_at, "obstacle_f1": 0.9, "frontier_f1": 0.8, "decision_accuracy": 0.5,
            "path_length_m": 10.0}


def test_report_pairs_deciders_on_shared_worlds_and_draws_coverage(tmp_path):
    a = tmp_path / "a.jsonl"
    b = tmp_path / "b.jsonl"
    a.write_text("".join(json.dumps(r) + "\n" for r in (
        _rec("normal", 1, "success", [[0.0, 0.1], [50.0, 0.9]], {"60": 0.9, "120": 0.9}),
        _rec("normal", 2, "timeout", [[0.0, 0.1], [80.0, 0.5]], {"60": 0.4, "120": 0.5}),
    )))
    b.write_text(json.dumps(_rec("frontier", 1, "success", [[0.0, 0.1], [100.0, 1.0]], {"60": 0.6, "120": 1.0}))
                 + "\n" + '{"format": "lidarnav-records/1"}\n')
    png = tmp_path / "cov.png"
    out = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "mrm_report.py"), str(a), str(b), "--png",
                          str(png)], capture_output=True, text=True, check=True).stdout
    res = json.loads(out.strip().splitlines()[-1])
    assert out.startswith("1 worlds shared by 2 deciders")
    assert res["normal"]["episodes"] == 1 and res["normal"]["success"] == 1.0  # world 2 is not shared
    assert res["frontier"]["coverage_120"] == 1.0 and res["normal"]["coverage_60"] == 0.9
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
