"""``evaluation: rl`` suites (issue 24): the TD3 evaluation as a suite — eval rl's episodes per model and
localisation (the same records as evaluate_rl), read back on a rerun, one Parquet row per episode."""

from __future__ import annotations

import pytest
import torch

from lidarnav.errors import ConfigError
from lidarnav.eval.suite import parse_suite, run_suite


@pytest.fixture(scope="module")
def actor(tmp_path_factory):
    from lidarnav.learning.rl.actor import ActorNet
    from lidarnav.learning.rl.weights import save_actor
    from lidarnav.sim.task import NavTaskConfig

    torch.manual_seed(0)
    p = tmp_path_factory.mktemp("td3") / "a.pt"
    save_actor(p, ActorNet(23, (16, 8)), NavTaskConfig(), {"config": {"task": {"world_kinds": ["cluttered"]}}})
    return p


def _base(actor):
    return {"evaluation": "rl", "controllers": [str(actor)], "faults": ["odometry", "ground_truth"], "episodes": 4,
            "seed": 7, "pool": 2, "chunk": 2}


@pytest.mark.parametrize("patch, match", [
    ({"controllers": ["/nowhere/a.pt"]}, r"controllers: no TD3 model at '/nowhere/a.pt'"),
    ({"faults": ["gps"]}, r"faults: gps: the actor's goal comes from odometry, ground_truth"),
    ({"kinds": ["moon"]}, r"kinds: unknown world kind"),
    ({"worlds": {}}, r"unknown key\(s\) worlds for evaluation: rl"),
])
def test_rl_suite_errors_name_the_key(actor, patch, match):
    with pytest.raises(ConfigError, match=match):
        parse_suite({**_base(actor), **patch}, "r.yaml")


def test_the_rl_suite_runs_eval_rl_and_reads_it_back(actor, tmp_path):
    from lidarnav.learning.rl.evaluate import evaluate_rl

    torch.set_num_threads(1)
    suite = parse_suite(_base(actor), "r.yaml")
    first = run_suite(suite, tmp_path, progress=False)
    assert first["rows"] == 8 and first["ran"] == 8
    s_ref, ref = evaluate_rl(str(actor), 4, 7, pool=2, chunk=2, localization="ground_truth", progress=False)
    g = next(g for g in first["per_group"] if g["fault"] == "ground_truth")
    assert g["episodes"] == 4 and g["success"] == s_ref["success"] and g["collision"] == s_ref["collision"]
    again = run_suite(suite, tmp_path, progress=False)
    assert again["ran"] == 0 and again["resumed"] == 8 and again["per_group"] == first["per_group"]
    import polars as pl

    df = pl.read_parquet(tmp_path / "results.parquet")
    assert df.height == 8 and set(df["fault"]) == {"odometry", "ground_truth"} and (df["world_seed"] >= 10**9).all()
    want = [o for c in ref for o in c["outcome"]]
    got = df.filter(pl.col("fault") == "ground_truth")["reason"].to_list()
    assert got == want
