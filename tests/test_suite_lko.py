"""``evaluation: il-lko`` suites (issue 24): a leave-kind-out recipe as a suite — the protocol's own stages and cells,
one Parquet row per judged episode tagged seen / unseen, read back without redoing anything."""

from __future__ import annotations

import json

import pytest
import yaml

from lidarnav.errors import ConfigError
from lidarnav.eval.suite import load_suite, parse_suite, run_suite

TINY = {
    "name": "tiny", "kinds": ["corridor", "hall"], "include_all": False,
    "collect": {"worlds": 2, "seed": 3, "expert": {"n_waypoints": 2, "max_steps": 40}},
    "train": {"model": {"kind": "navcnn", "size": "compact", "overrides": {}}, "epochs": 1, "batch_size": 8,
              "max_train_batches": 2, "val_fraction": 0.5, "threads": 1, "torchscript": False},
    "eval": {"episodes": 2, "seed": 5, "config": {"time_base": 3.0, "time_per_m": 0.0}},
}


def test_lko_suite_errors_name_the_key(tmp_path):
    with pytest.raises(ConfigError, match=r"config: the leave-kind-out recipe file is required"):
        parse_suite({"evaluation": "il-lko"}, "l.yaml")
    with pytest.raises(ConfigError, match=r"config: no such recipe file"):
        parse_suite({"evaluation": "il-lko", "config": str(tmp_path / "none.yaml")}, "l.yaml")
    (tmp_path / "r.yaml").write_text(yaml.safe_dump({**TINY, "out": str(tmp_path / "o")}))
    with pytest.raises(ConfigError, match=r"stages: deploy; known: collect, train, eval"):
        parse_suite({"evaluation": "il-lko", "config": str(tmp_path / "r.yaml"), "stages": ["deploy"]}, "l.yaml")


def test_the_lko_suite_is_the_protocol_with_rows(tmp_path, monkeypatch):
    recipe = tmp_path / "tiny.yaml"
    recipe.write_text(yaml.safe_dump({**TINY, "out": str(tmp_path / "lko")}))
    (tmp_path / "s.yaml").write_text(yaml.safe_dump({"evaluation": "il-lko", "config": "tiny.yaml"}))
    suite = load_suite(tmp_path / "s.yaml")  # the recipe path is relative to the suite file
    assert [c.name for c in suite.controllers] == ["no_corridor", "no_hall", "classic"]
    res = run_suite(suite, tmp_path / "suite", progress=False)
    assert res["rows"] == 12 and res["ran"] == 12
    groups = {(g["controller"], g["fault"]): g["episodes"] for g in res["per_group"]}
    assert groups == {("no_corridor", "unseen"): 2, ("no_corridor", "seen"): 2, ("no_hall", "unseen"): 2,
                      ("no_hall", "seen"): 2, ("classic", "none"): 4}
    matrix = json.loads((tmp_path / "lko" / "matrix.json").read_text())
    cell = next(r for r in matrix["rows"] if r["fold"] == "no_corridor")["cells"]["corridor"]
    mine = next(g for g in res["per_group"] if g["controller"] == "no_corridor" and g["fault"] == "unseen")
    assert cell["success"] == mine["success"] and cell["split"] == "unseen"
    import polars as pl

    df = pl.read_parquet(tmp_path / "suite" / "results.parquet")
    assert df.height == 12 and set(df["kind"]) == {"corridor", "hall"} and (df["world_seed"] >= 10**9).all()

    def boom(*a, **k):
        raise AssertionError("a finished stage was redone")

    monkeypatch.setattr("lidarnav.learning.train_il.train", boom)
    monkeypatch.setattr("lidarnav.eval.il_eval.evaluate", boom)
    again = run_suite(suite, tmp_path / "suite", progress=False)
    assert again["ran"] == 0 and again["resumed"] == 12 and again["per_group"] == res["per_group"]
