"""``evaluation: barn`` suites (issue 24): the BARN benchmark as a suite file — eval barn's own trials (the same
records as run_barn), read back on a rerun, one Parquet row per trial, the report."""

from __future__ import annotations

import json

import pytest

from lidarnav.data import data_path
from lidarnav.errors import ConfigError
from lidarnav.eval.suite import parse_suite, run_suite

BARN = data_path("barn")
needs_barn = pytest.mark.skipif(not (BARN / "worlds").is_dir(), reason="BARN data not found (LIDARNAV_DATA)")
BASE = {"evaluation": "barn", "controllers": ["dwa"], "worlds": [1, 7], "trials": 1, "seed": 3}
SAME = ("world", "trial", "seed", "success", "collision", "time_s", "score", "path_length_m", "goal_error_m")


@needs_barn
@pytest.mark.parametrize("patch, match", [
    ({"worlds": "0-x"}, r"worlds: "),
    ({"worlds": [True]}, r"worlds: expected all"),
    ({"worlds": [1, 0]}, r"worlds: 0 not in .*worlds"),
    ({"controllers": ["il-cnn-scan"]}, r"BARN runs the navigator's local controllers"),
    ({"navigator": {"no_such_field": 1}}, r"navigator: "),
    ({"data": "/nowhere/barn"}, r"data: "),
    ({"trials": 0}, r"trials: expected an integer >= 1"),
    ({"episodes_per_cell": 2}, r"unknown key\(s\) episodes_per_cell for evaluation: barn"),
])
def test_barn_suite_errors_name_the_key(patch, match):
    with pytest.raises(ConfigError, match=match):
        parse_suite({**BASE, **patch}, "b.yaml")


@needs_barn
def test_the_barn_suite_runs_eval_barns_trials_and_reads_them_back(tmp_path):
    from lidarnav.eval.barn import run_barn

    suite = parse_suite(BASE, "b.yaml")
    assert suite.seeds == (1, 7) and suite.config["success_radius"] == 1.0
    first = run_suite(suite, tmp_path, progress=False)
    assert first["rows"] == 2 and first["ran"] == 2 and first["resumed"] == 0
    ref = run_barn(BARN, "dwa", 1, "1,7", 3)["records"]
    saved = json.loads((tmp_path / "barn_dwa.json").read_text())["records"]
    assert [{k: r[k] for k in SAME} for r in saved] == [{k: r[k] for k in SAME} for r in ref]
    again = run_suite(suite, tmp_path, progress=False)  # the saved trials are the suite's: nothing drives
    assert again["ran"] == 0 and again["resumed"] == 2 and again["per_group"] == first["per_group"]
    assert again["mean_score"]["dwa"] == pytest.approx(sum(r["score"] for r in ref) / 2, abs=1e-4)
    other = run_suite(parse_suite({**BASE, "seed": 4}, "b.yaml"), tmp_path, progress=False)  # not the same trials
    assert other["ran"] == 2
    import polars as pl

    df = pl.read_parquet(tmp_path / "results.parquet")
    assert df.height == 2 and set(df["kind"]) == {"barn"} and sorted(df["world_seed"]) == [1, 7]
    html = (tmp_path / "report.html").read_text()
    assert "2 BARN worlds" in html and "lidarnav eval barn" in html
