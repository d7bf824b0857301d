"""Leave-kind-out protocol (issue 26): config checks, the matrix's unseen / seen bookkeeping, a tiny end-to-end run
that resumes instead of redoing work."""

from __future__ import annotations

import json

import pytest

from lidarnav.errors import ConfigError
from lidarnav.learning import lko
from lidarnav.learning.lko import LKOConfig, load_lko_config, matrix, matrix_table


def test_leave_one_out_folds_hold_out_each_kind_once():
    cfg = LKOConfig(kinds=["corridor", "office", "hall"])
    folds = cfg.fold_list()
    assert [f for f, _ in folds] == ["no_corridor", "no_office", "no_hall", "all"]
    for name, kinds in folds[:-1]:
        held = name.removeprefix("no_")
        assert held not in kinds and len(kinds) == 2
    assert folds[-1][1] == ["corridor", "office", "hall"]
    assert [f for f, _ in LKOConfig(kinds=["corridor", "hall"], include_all=False).fold_list()] == [
        "no_corridor",
        "no_hall",
    ]


@pytest.mark.parametrize(
    "raw, what",
    [
        ({"kinds": ["corridor", "atlantis"]}, "atlantis"),
        ({"kinds": ["corridor"]}, "at least two"),
        ({"kinds": ["hall", "hall"]}, "repeat"),
        ({"train": {"dataset": "x"}}, "dataset"),
        ({"eval": {"localization": "gps"}}, "localization"),
        ({"surprise": 1}, "surprise"),
        ({"kinds": ["corridor", "hall"], "extra_train_kinds": ["hall"]}, "also test kinds"),
        ({"extra_train_kinds": ["lemuria"]}, "lemuria"),
        ({"dagger": {"rounds": 1, "seed": 21}}, "exclude collect.seed"),  # DAgger worlds = expert worlds
        ({"dagger": {"rounds": 2, "seed": 999}}, "below 1000"),
        ({"dagger": {"config": {"model": "il-cnn-scan"}}}, "must not set model"),
        ({"dagger": {"config": {"beta": 2.0}}}, "beta"),
        ({"dagger": {"config": {"bogus": 1}}}, "bogus"),
        ({"dagger": {"rounds": -1}}, "rounds"),
    ],
)
def test_bad_configs_are_refused_naming_the_field(tmp_path, raw, what):
    import yaml

    p = tmp_path / "lko.yaml"
    p.write_text(yaml.safe_dump(raw))
    with pytest.raises(ConfigError, match=what):
        load_lko_config(p)


def test_extra_train_kinds_join_every_fold_and_no_test(tmp_path):
    cfg = LKOConfig(out=str(tmp_path), kinds=["corridor", "hall"], extra_train_kinds=["maze"], include_all=False)
    for fold, kinds in cfg.fold_list():
        ds = lko.train_config(cfg, fold, kinds).dataset
        assert [p.rsplit("/", 1)[-1] for p in ds] == [*kinds, "maze"]
    assert "maze" not in {k for _, ks in cfg.fold_list() for k in ks}


def test_dagger_rounds_chain_models_and_add_only_the_folds_own_kinds(tmp_path):
    cfg = LKOConfig(out=str(tmp_path / "r"), kinds=["corridor", "hall", "office"], include_all=False,
                    dagger={"rounds": 2, "worlds": 3, "seed": 40, "epochs": 2})  # fmt: skip
    fold, kinds = cfg.fold_list()[0]  # no_corridor
    t0, t1, t2 = (lko.train_config(cfg, fold, kinds, r) for r in range(3))
    assert t0.init_from is None and t0.checkpoint_dir == str(lko.runs_dir(cfg) / fold)
    assert t1.init_from == str(lko.runs_dir(cfg) / fold / "best.pt") and t1.epochs == 2
    assert t2.init_from == str(tmp_path / "r" / "runs" / f"{fold}_r1" / "best.pt")
    assert len(t2.dataset) == len(t1.dataset) + 2 == len(t0.dataset) + 4
    assert "corridor" not in {d.rsplit("/", 1)[-1] for d in t2.dataset}  # the held-out kind: never in DAgger
    assert lko.fold_model(cfg, fold) == tmp_path / "r" / "runs" / f"{fold}_r2" / "best.pt"
    # the round-0 models are shared with the recipe's expert-only twin (same collect and train), not with others
    twin = LKOConfig(out=str(tmp_path / "b"), kinds=["corridor", "hall", "office"], include_all=False)
    assert lko.runs_dir(twin) == lko.runs_dir(cfg)
    assert lko.runs_dir(LKOConfig(out=str(tmp_path / "c"), train={"lr": 0.1})) != lko.runs_dir(twin)


def test_explicit_folds_must_be_subsets():
    with pytest.raises(ConfigError, match="subset"):
        LKOConfig(kinds=["corridor", "hall"], folds=[["office"]]).fold_list()


def _cell(outcomes):
    n = len(outcomes)
    return {
        "episodes": n,
        "success": outcomes.count("success") / n,
        "collision": outcomes.count("collision") / n,
        "outcomes": outcomes,
    }


def test_matrix_pools_unseen_and_seen_cells_separately():
    cfg = LKOConfig(kinds=["corridor", "hall"], include_all=False)
    S, C, T = "success", "collision", "timeout"
    cells = {
        ("no_corridor", "corridor"): _cell([C, C, S, T]),  # unseen
        ("no_corridor", "hall"): _cell([S, S, S, S]),  # seen
        ("no_hall", "corridor"): _cell([S, S, S, C]),  # seen
        ("no_hall", "hall"): _cell([S, T, T, T]),  # unseen
        ("classic", "corridor"): _cell([S, S, S, S]),
        ("classic", "hall"): _cell([S, S, S, C]),
    }
    m = matrix(cfg, cells)
    assert m["unseen"]["episodes"] == 8 and m["unseen"]["success"] == 0.25 and m["unseen"]["collision"] == 0.25
    assert m["seen"]["episodes"] == 8 and m["seen"]["success"] == 0.875 and m["seen"]["collision"] == 0.125
    lo, hi = m["unseen"]["success_ci95"]
    assert lo < 0.25 < hi
    assert m["rows"][0]["cells"]["corridor"]["split"] == "unseen"
    assert m["rows"][0]["cells"]["hall"]["split"] == "seen"
    assert m["classic_on_unseen"] == {"episodes": 8, "success": 0.875, "collision": 0.125}
    t = matrix_table(m)
    assert "**0.25 / 0.50**" in t and "| 1.00 / 0.00 |" in t and "classic navigator" in t


def test_reference_rows_are_marked_but_stay_out_of_the_pools():
    cfg = LKOConfig(kinds=["corridor", "hall"], include_all=False, eval={"reference": {"il-cnn-scan": ["corridor"]}})
    S, C = "success", "collision"
    cells = {(f, k): _cell([S, S]) for f in ("no_corridor", "no_hall", "classic") for k in ("corridor", "hall")}
    cells[("ref_il-cnn-scan", "corridor")] = _cell([S, S])
    cells[("ref_il-cnn-scan", "hall")] = _cell([C, C])
    m = matrix(cfg, cells)
    (r,) = m["reference"]
    assert r["cells"]["hall"] == {"success": 0.0, "collision": 1.0, "episodes": 2, "split": "unseen"}
    assert r["cells"]["corridor"]["split"] == "seen"
    assert m["unseen"]["collision"] == 0.0  # the reference's collisions are not the recipe's
    assert "| reference il-cnn-scan (corridor) | 1.00 / 0.00 | **0.00 / 1.00** |" in matrix_table(m)
    # the shared folder does not depend on which references a recipe lists
    other = LKOConfig(kinds=["corridor", "hall"], include_all=False)
    assert lko.shared_dir(cfg) == lko.shared_dir(other)


def test_unseen_only_evaluation_leaves_seen_cells_empty_and_pools_only_unseen():
    cfg = LKOConfig(kinds=["corridor", "hall"], include_all=False, eval={"cells": "unseen"})
    S, C = "success", "collision"
    cells = {("no_corridor", "corridor"): _cell([S, C]), ("no_hall", "hall"): _cell([S, S])}
    cells.update({("classic", k): _cell([S, S]) for k in ("corridor", "hall")})
    m = matrix(cfg, cells)
    assert m["rows"][0]["cells"]["hall"] is None and "seen" not in m
    assert m["unseen"] == {**m["unseen"], "episodes": 4, "success": 0.75, "collision": 0.25}
    assert "| no_corridor (hall) | **0.50 / 0.50** | – |" in matrix_table(m)
    assert lko.shared_dir(cfg) == lko.shared_dir(LKOConfig(kinds=["corridor", "hall"]))


TINY_TRAIN = {  # a training run of two batches: the protocol's plumbing, not a model
    "model": {"kind": "navcnn", "size": "compact", "overrides": {}},
    "epochs": 1,
    "batch_size": 8,
    "max_train_batches": 2,
    "val_fraction": 0.5,
    "threads": 1,
    "torchscript": False,
}


def test_tiny_run_end_to_end_then_resumes_without_redoing(tmp_path, monkeypatch):
    cfg = LKOConfig(
        name="tiny",
        out=str(tmp_path / "lko"),
        kinds=["corridor", "hall"],
        include_all=False,
        collect={"worlds": 2, "seed": 3, "expert": {"n_waypoints": 2, "max_steps": 40}},
        train=TINY_TRAIN,
        eval={"episodes": 2, "seed": 5, "config": {"time_base": 3.0, "time_per_m": 0.0}},
    )
    rep = lko.run(cfg, workers=1, log=lambda m: None)
    m = rep["matrix"]
    assert [r["fold"] for r in m["rows"]] == ["no_corridor", "no_hall"]
    assert m["unseen"]["episodes"] == 4 and m["seen"]["episodes"] == 4
    assert set(m["classic"]) == {"corridor", "hall"}
    saved = json.loads((tmp_path / "lko" / "matrix.json").read_text())
    assert saved["rows"] == m["rows"]
    for fold in ("no_corridor", "no_hall"):
        s = json.loads((lko.runs_dir(cfg) / fold / "lko_summary.json").read_text())
        assert s["kinds"] == (["hall"] if fold == "no_corridor" else ["corridor"])
    # the same episodes for every fold of a column (paired): equal world seeds
    a = json.loads((tmp_path / "lko" / "eval" / "no_corridor__hall.json").read_text())
    b = json.loads((lko.shared_dir(cfg) / "classic__hall.json").read_text())
    assert a["world_seeds"] == b["world_seeds"] and all(s >= 10**9 for s in a["world_seeds"])

    def boom(*a, **k):
        raise AssertionError("a finished stage was redone")

    monkeypatch.setattr("lidarnav.learning.train_il.train", boom)
    monkeypatch.setattr("lidarnav.eval.il_eval.evaluate", boom)
    again = lko.run(cfg, workers=1, stages=("train", "eval"), log=lambda m: None)
    assert again["matrix"]["rows"] == m["rows"]


def test_tiny_dagger_round_drives_the_round0_model_and_is_judged_by_its_own_cells(tmp_path):
    base = dict(
        kinds=["corridor", "hall"],
        include_all=False,
        collect={"worlds": 2, "seed": 3, "expert": {"n_waypoints": 2, "max_steps": 30}},
        train=TINY_TRAIN,
        eval={"episodes": 1, "seed": 5, "classic": False, "cells": "unseen",
              "config": {"time_base": 2.0, "time_per_m": 0.0}},
    )  # fmt: skip
    cfg = LKOConfig(name="d", out=str(tmp_path / "d"), dagger={"rounds": 1, "worlds": 1, "seed": 4, "epochs": 1},
                    **base)  # fmt: skip
    rep = lko.run(cfg, workers=1, log=lambda m: None)
    for fold, kinds in cfg.fold_list():
        r = rep["train"][fold]
        assert [x["round"] for x in r["rounds"]] == [0, 1]
        (d,) = lko.dagger_dirs(cfg, fold, kinds, 1)
        man = json.loads((d / "manifest.json").read_text())
        assert man["kind"] == "dagger" and man["config"]["dagger"]["model"] == str(lko.run_dir(cfg, fold) / "best.pt")
        assert lko.fold_model(cfg, fold).exists()
    assert rep["matrix"]["dagger_rounds"] == 1 and rep["matrix"]["unseen"]["episodes"] == 2
    assert (tmp_path / "d" / "eval" / "no_corridor_r1__corridor.json").exists()
    # the expert-only twin reuses the round-0 models: nothing is trained again
    twin = LKOConfig(name="b", out=str(tmp_path / "b"), **base)
    assert lko.train_stage(twin, log=lambda m: None) == {f: rep["train"][f]["rounds"][0] for f in rep["train"]}


def test_eval_before_training_names_the_missing_model(tmp_path):
    cfg = LKOConfig(out=str(tmp_path / "x"), kinds=["corridor", "hall"])
    with pytest.raises(ConfigError, match="no trained model"):
        lko.run(cfg, stages=("eval",), log=lambda m: None)


REPO = __import__("pathlib").Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("path", sorted(p.name for p in (REPO / "configs" / "lko").glob("*.yaml")))
def test_every_committed_recipe_loads_and_builds_each_folds_training_config(path):
    cfg = load_lko_config(REPO / "configs" / "lko" / path)
    assert cfg.out.startswith("out/")
    for fold, kinds in cfg.fold_list():
        t = lko.train_config(cfg, fold, kinds, cfg.dagger.rounds)
        n = (len(kinds) + len(cfg.extra_train_kinds)) * (1 + cfg.dagger.rounds)
        assert t.checkpoint_dir == str(lko.fold_model(cfg, fold).parent) and len(t.dataset) == n
    lko.eval_config(cfg)
