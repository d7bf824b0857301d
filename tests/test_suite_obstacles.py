"""``evaluation: obstacles`` suites (issue 24): paper 004's obstacle episodes as a suite — eval obstacles's
records (the same as its evaluate), read back on a rerun, one Parquet row per episode, the report."""

from __future__ import annotations

import pytest

from lidarnav.errors import ConfigError
from lidarnav.eval.suite import parse_suite, run_suite

BASE = {"evaluation": "obstacles", "controllers": ["2d"], "scenes": ["static"], "episodes": 1, "seed": 7000}
SAME = ("world_seed", "outcome", "reason", "time_s", "path_length_m", "goal_error_m", "hit", "route_m")


@pytest.mark.parametrize("patch, match", [
    ({"controllers": ["lidar"]}, r"controllers: lidar: eval obstacles's sensors are 3d, 2d"),
    ({"scenes": ["windy"]}, r"scenes: windy; known: static, dynamic"),
    ({"lanes": "everywhere"}, r"lanes: expected one of clear_of_goal, anywhere"),
    ({"episodes": 0}, r"episodes: expected an integer >= 1"),
    ({"worlds": {}}, r"unknown key\(s\) worlds for evaluation: obstacles"),
])
def test_obstacles_suite_errors_name_the_key(patch, match):
    with pytest.raises(ConfigError, match=match):
        parse_suite({**BASE, **patch}, "o.yaml")


def test_the_obstacles_suite_runs_eval_obstacles_and_reads_it_back(tmp_path):
    from lidarnav.eval.obstacles import evaluate

    suite = parse_suite(BASE, "o.yaml")
    first = run_suite(suite, tmp_path, progress=False)
    assert first["rows"] == 1 and first["ran"] == 1 and first["resumed"] == 0
    _, ref = evaluate("2d", 1, 7000, progress=False)
    import json

    line = [json.loads(x) for x in (tmp_path / "obstacles_2d_static.jsonl").read_text().splitlines() if '"task"' in x]
    assert [{k: r.get(k) for k in SAME} for r in line] == [{k: r.get(k) for k in SAME} for r in ref]
    again = run_suite(suite, tmp_path, progress=False)
    assert again["ran"] == 0 and again["resumed"] == 1 and again["per_group"] == first["per_group"]
    import polars as pl

    df = pl.read_parquet(tmp_path / "results.parquet")
    assert df.height == 1 and df["controller"].to_list() == ["2d"] and df["fault"].to_list() == ["static"]
    assert df["world_seed"].to_list() == [7000] and df["outcome"].to_list() == [ref[0]["outcome"]]
    assert "lidarnav eval obstacles" in (tmp_path / "report.html").read_text()
