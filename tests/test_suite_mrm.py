"""``evaluation: 3dmrm`` suites (issue 24): paper 001's mission as a suite — eval 3dmrm's missions per decider (the
same records as evaluate_mrm), read back on a rerun, Table 1's columns per decider."""

from __future__ import annotations

import json

import pytest

from lidarnav.errors import ConfigError
from lidarnav.eval.suite import parse_suite, run_suite

BASE = {"evaluation": "3dmrm", "controllers": ["normal"], "kinds": ["office"], "episodes": 1, "seed": 2,
        "planar": True}
SAME = ("world_seed", "outcome", "time_s", "path_length_m", "obstacle_f1", "frontier_f1", "coverage", "decisions")


@pytest.mark.parametrize("patch, match", [
    ({"controllers": ["greedy"]}, r"controllers: unknown decider 'greedy'"),
    ({"controllers": ["dqn"]}, r"dqn needs its weights, dqn=PATH"),
    ({"controllers": ["normal=w.pt"]}, r"normal takes no weights"),
    ({"localization": "gps"}, r"localization: expected scan_matching"),
    ({"pantilt_map": True}, r"pantilt_map: the pan-tilt frames go into the 3D map"),
    ({"faults": ["none"]}, r"unknown key\(s\) faults for evaluation: 3dmrm"),
])
def test_mrm_suite_errors_name_the_key(patch, match):
    with pytest.raises(ConfigError, match=match):
        parse_suite({**BASE, **patch}, "m.yaml")


def test_the_mrm_suite_runs_eval_3dmrm_and_reads_it_back(tmp_path):
    from lidarnav.eval.mrm import evaluate_mrm

    suite = parse_suite(BASE, "m.yaml")
    first = run_suite(suite, tmp_path, progress=False)
    assert first["rows"] == 1 and first["ran"] == 1
    _, ref = evaluate_mrm("normal", ("office",), 1, seed=2, lidar3d=False, progress=False)
    got = [json.loads(x) for x in (tmp_path / "mrm_normal.jsonl").read_text().splitlines() if '"task"' in x]
    assert [{k: r.get(k) for k in SAME} for r in got] == [{k: r.get(k) for k in SAME} for r in ref]
    again = run_suite(suite, tmp_path, progress=False)
    assert again["ran"] == 0 and again["resumed"] == 1
    g = json.loads((tmp_path / "summary.json").read_text())["per_group"][0]
    assert g["obstacle_f1"] == pytest.approx(ref[0]["obstacle_f1"], abs=1e-4) and g["controller"] == "normal"
    assert "lidarnav eval 3dmrm" in (tmp_path / "report.html").read_text()
