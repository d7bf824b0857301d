"""``evaluation: faults`` suites (issue 24): the fault matrix of ``lidarnav eval faults`` as a suite — the same
records, a suite pointed at an existing matrix folder reads it instead of running it again, Parquet + report."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from lidarnav.errors import ConfigError
from lidarnav.eval.faults import run_matrix
from lidarnav.eval.suite import load_suite, parse_suite, run_suite

ROOT = Path(__file__).resolve().parents[1]
BASE = {"evaluation": "faults", "controllers": ["dwa"], "faults": ["none", "camera_off"], "episodes_per_cell": 2,
        "seed": 3, "kinds": ["corridor"]}
WALL = ("wall_s", "control_ms_mean")


@pytest.mark.parametrize("patch, match", [
    ({"worlds": {"kinds": ["office"]}}, r"unknown key\(s\) worlds for evaluation: faults"),
    ({"controllers": ["teb"]}, r"controllers: unknown controller 'teb'"),
    ({"faults": ["lidar_dropout_55"]}, r"faults: unknown fault\(s\) lidar_dropout_55"),
    ({"kinds": ["moon"]}, r"kinds: unknown world kind\(s\) moon"),
    ({"config": {"safety": True}}, r"config: \['safety'\] not allowed"),
    ({"config": {"realism": False}}, r"realism: false"),
    ({"config": {"localisation": "odometry"}}, r"config: .*localisation"),
    ({"seed": -1}, r"seed: expected an integer >= 0"),
    ({"evaluation": "lko"}, r"evaluation: expected suite .* faults .* barn"),
])
def test_faults_suite_errors_name_the_key(patch, match):
    with pytest.raises(ConfigError, match=match):
        parse_suite({**BASE, **patch}, "f.yaml")


def test_all_expands_to_every_registered_controller_and_fault():
    from lidarnav.eval.faults import fault_controllers
    from lidarnav.sim.faults import FAULTS

    s = parse_suite({"evaluation": "faults", "controllers": "all", "faults": "all"}, "f.yaml")
    assert [c.name for c in s.controllers] == list(fault_controllers())
    assert list(s.faults) == list(FAULTS) and s.kinds == ("corridor", "office", "hall") and s.seed == 0
    judged = load_suite(ROOT / "configs" / "suites" / "fault_matrix_810.yaml")
    assert judged.evaluation == "faults" and judged.seed == 810 and judged.episodes_per_cell == 100
    rejudged = load_suite(ROOT / "configs" / "suites" / "fault_matrix_812.yaml")
    assert rejudged.evaluation == "faults" and rejudged.seed == 812 and rejudged.episodes_per_cell == 100
    assert judged.safety and [c.name for c in judged.controllers] == list(fault_controllers())


@pytest.fixture(scope="module")
def matrix_dirs(tmp_path_factory):
    """The same two episodes run by eval faults (folder a), then by the suite in that folder and in a new one (b)."""
    a, b = tmp_path_factory.mktemp("matrix"), tmp_path_factory.mktemp("suite")
    direct = run_matrix("classic-dwa", "none,camera_off", 2, 3, "corridor", False, 1, a)
    suite = parse_suite(BASE, "f.yaml")
    on_a = run_suite(suite, a, progress=False)
    on_b = run_suite(suite, b, progress=False)
    return direct, on_a, on_b, a, b


def _records(folder: Path) -> list[dict]:
    return json.loads((folder / "cells" / "classic-dwa__none.json").read_text())["records"]


def test_a_suite_on_a_finished_matrix_reads_it_and_runs_nothing(matrix_dirs):
    direct, on_a, _, a, _ = matrix_dirs
    assert on_a["resumed"] == 2 and on_a["ran"] == 0 and on_a["rows"] == 2
    assert on_a["not_applicable"] == [{"controller": "dwa", "fault": "camera_off"}]
    none = next(c for c in direct["cells"] if c["fault"] == "none")
    g = on_a["per_group"][0]
    assert (g["controller"], g["fault"], g["episodes"], g["success"]) == ("dwa", "none", 2, none["success"])


def test_the_suite_drives_the_same_records_as_eval_faults(matrix_dirs):
    _, _, on_b, a, b = matrix_dirs
    assert on_b["ran"] == 2 and on_b["resumed"] == 0
    ra, rb = _records(a), _records(b)
    assert len(ra) == len(rb) == 2
    for x, y in zip(ra, rb, strict=True):
        assert {k: v for k, v in x.items() if k not in WALL} == {k: v for k, v in y.items() if k not in WALL}


def test_parquet_rows_and_report(matrix_dirs):
    import polars as pl

    _, on_a, _, a, _ = matrix_dirs
    df = pl.read_parquet(a / "results.parquet")
    assert df.height == 2 and set(df["controller"]) == {"dwa"} and set(df["fault"]) == {"none"}
    assert sorted(df["task"]) == ["classic-dwa/none/0", "classic-dwa/none/1"]
    assert df["success"].to_list() == [r["outcome"] == "success" for r in _records(a)]
    html = (a / "report.html").read_text()
    assert "lidarnav eval faults" in html and "seed 3" in html and "dwa × camera_off" in html
    summary = json.loads((a / "summary.json").read_text())
    assert summary["settings"]["evaluation"] == "faults" and summary["per_cell"][0]["kind"] == "corridor"
    assert (a / "faults.json").exists() and (a / "faults.png").exists()  # eval faults's own outputs stay
