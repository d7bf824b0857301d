"""``evaluation: fusion-laps`` suites (issue 24): paper 002's closed-loop laps as a suite — eval fusion-laps's laps
(the same records as evaluate_laps), read back on a rerun, one Parquet row per lap, the wall-distance spread."""

from __future__ import annotations

import json

import pytest

from lidarnav.errors import ConfigError
from lidarnav.eval.suite import parse_suite, run_suite

BASE = {"evaluation": "fusion-laps", "controllers": ["expert"], "faults": ["clean"], "laps": 1, "seed": 1}
SAME = ("world_seed", "direction", "completed", "collided", "time_s", "wall_std_left_m", "wall_std_right_m")


@pytest.mark.parametrize("patch, match", [
    ({"controllers": ["fusion-nothing"]}, r"controllers: fusion-nothing: "),
    ({"faults": ["camera_fog"]}, r"faults: unknown corruption condition 'camera_fog'"),
    ({"laps": 0}, r"laps: expected an integer >= 1"),
    ({"episodes": 3}, r"unknown key\(s\) episodes for evaluation: fusion-laps"),
])
def test_fusion_suite_errors_name_the_key(patch, match):
    with pytest.raises(ConfigError, match=match):
        parse_suite({**BASE, **patch}, "f.yaml")


def test_shipped_models_are_controllers():
    s = parse_suite({**BASE, "controllers": ["expert", "fusion-gated-dropout"], "faults": ["clean", "camera_off"]})
    assert [c.name for c in s.controllers] == ["expert", "fusion-gated-dropout"] and s.faults == ("clean", "camera_off")


def test_the_fusion_suite_runs_eval_fusion_laps_and_reads_it_back(tmp_path):
    from lidarnav.eval.fusion_eval import evaluate_laps

    suite = parse_suite(BASE, "f.yaml")
    first = run_suite(suite, tmp_path, progress=False)
    assert first["rows"] == 1 and first["ran"] == 1
    ref = evaluate_laps("expert", "clean", 1, 1)["records"]
    laps = [json.loads(x) for x in (tmp_path / "laps_expert_clean.jsonl").read_text().splitlines() if '"task"' in x]
    assert [{k: r.get(k) for k in SAME} for r in laps] == [{k: r.get(k) for k in SAME} for r in ref]
    again = run_suite(suite, tmp_path, progress=False)
    assert again["ran"] == 0 and again["resumed"] == 1
    summary = json.loads((tmp_path / "summary.json").read_text())
    g = summary["per_group"][0]
    assert g["success"] == float(ref[0]["completed"]) and g["wall_std_left_m"] == pytest.approx(
        ref[0]["wall_std_left_m"], abs=1e-4)
    assert "lidarnav eval fusion-laps" in (tmp_path / "report.html").read_text()
