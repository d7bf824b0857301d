"""The imitation trainer: split by episode, files written, checkpoint round trip, resume, mismatch errors."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from lidarnav.errors import CheckpointError, ConfigError
from lidarnav.learning.models import build_model
from lidarnav.learning.synthetic_il import SyntheticILDataset
from lidarnav.learning.train_il import (
    check_state_dict,
    config_from_dict,
    load_checkpoint,
    load_config,
    load_weights,
    near_weights,
    split_by_episode,
    train,
)

REPO = Path(__file__).resolve().parents[1]
torch.set_num_threads(1)


def _cfg(tmp_path, name="run", **kw) -> dict:
    base = {
        "dataset": "synthetic",
        "synthetic": {"episodes": 6, "steps": 16, "seed": 1},
        "model": {"kind": "navcnn", "size": "compact", "overrides": {"channels": 8, "fc": [32, 32, 16]}},
        "epochs": 2,
        "batch_size": 16,
        "lr": 2e-3,
        "patience": 0,
        "checkpoint_dir": str(tmp_path / name),
        "threads": 1,
        "progress": False,
    }
    for k, v in kw.items():
        base[k] = v
    return base


def _quiet(*_a, **_k):
    pass


@settings(max_examples=40, deadline=None)
@given(
    eps=st.lists(st.integers(0, 9), min_size=2, max_size=200),
    frac=st.floats(0.05, 0.95),
    seed=st.integers(0, 1000),
)
def test_split_is_by_episode(eps, frac, seed):
    eps = np.array(eps)
    if len(np.unique(eps)) < 2:
        with pytest.raises(ConfigError, match="2 episodes"):
            split_by_episode(eps, frac, seed)
        return
    tr, va = split_by_episode(eps, frac, seed)
    assert len(tr) + len(va) == len(eps) and len(np.intersect1d(tr, va)) == 0
    assert len(va) > 0 and len(tr) > 0
    assert not set(eps[tr]) & set(eps[va])  # no episode on both sides
    tr2, va2 = split_by_episode(eps, frac, seed)
    assert np.array_equal(va, va2)


@pytest.mark.parametrize("kind", ["navcnn", "pfeiffer"])
def test_train_writes_weights_checkpoint_and_torchscript(tmp_path, kind):
    over = {"channels": 8, "fc": [32, 32, 16]}
    cfg = _cfg(tmp_path, model={"kind": kind, "size": "compact", "overrides": over})
    s = train(cfg, log=_quiet)
    out = Path(cfg["checkpoint_dir"])
    for f in ("best.pt", "best.json", "last.pt", "model.ts", "history.json", "summary.json"):
        assert (out / f).is_file(), f
    meta = json.loads((out / "best.json").read_text())
    assert meta["model_kind"] == kind and meta["seed"] == 0
    assert meta["dataset_manifest_sha256"] == s["dataset_manifest_sha256"] and len(s["dataset_manifest_sha256"]) == 64
    assert meta["train_config"]["lr"] == 2e-3
    assert s["epochs_done"] == 2 and 1 <= s["best_epoch"] <= 2
    # validation samples: whole episodes (6 episodes * 0.2 -> 2 episodes of 16)
    assert s["val_samples"] == 32 and s["train_samples"] == 64
    # best.pt is a plain state_dict readable with weights_only=True
    state = torch.load(out / "best.pt", weights_only=True)
    assert isinstance(state, dict) and all(isinstance(v, torch.Tensor) for v in state.values())
    # round trip: loaded weights and the TorchScript export give the same outputs
    model, _ = load_weights(out / "best.pt", expect_kind=kind)
    ts = torch.jit.load(str(out / "model.ts"))
    ds = SyntheticILDataset(6, 16, 1)
    a = ds.arrays([model.input_field, "target_gt"])
    x, t = torch.from_numpy(a[model.input_field][:8]), torch.from_numpy(a["target_gt"][:8])
    with torch.inference_mode():
        torch.testing.assert_close(ts(x, t), model(x, t))
    hist = json.loads((out / "history.json").read_text())
    assert [h["epoch"] for h in hist] == [1, 2]
    assert abs(min(h["val_mae"] for h in hist) - s["best_val_mae"]) < 1e-12


def test_training_lowers_validation_mae(tmp_path):
    cfg = _cfg(tmp_path, epochs=6, synthetic={"episodes": 8, "steps": 32, "seed": 2})
    train(cfg, log=_quiet)
    hist = json.loads((Path(cfg["checkpoint_dir"]) / "history.json").read_text())
    assert hist[-1]["train_mae"] < 0.8 * hist[0]["train_mae"]
    assert min(h["val_mae"] for h in hist) < hist[0]["val_mae"]


@settings(max_examples=60, deadline=None)
@given(
    scans=st.lists(st.lists(st.floats(0.0, 10.0), min_size=1, max_size=12), min_size=1, max_size=30).filter(
        lambda rows: len({len(r) for r in rows}) == 1
    ),
    rng=st.floats(0.05, 5.0),
    extra=st.floats(0.0, 10.0),
)
def test_near_weights_mark_exactly_the_samples_with_a_near_return(scans, rng, extra):
    a = np.asarray(scans, np.float32)
    w = near_weights(a, rng, extra)
    assert w.dtype == np.float32 and w.shape == (len(a),)
    for row, wi in zip(a, w, strict=True):
        assert wi == pytest.approx(1.0 + extra if row.min() < rng else 1.0)
    with pytest.raises(ConfigError, match="shape"):
        near_weights(a[0], rng, extra)


def _final_state(cfg):
    train(cfg, log=_quiet)
    return torch.load(Path(cfg["checkpoint_dir"]) / "last.pt", weights_only=True)


def test_near_weighting_changes_the_fit_and_uniform_weights_do_not(tmp_path):
    """The synthetic scans' nearest returns lie between 0.36 m and 3.7 m: a range of 1.5 m weights ~30 % of the
    samples (the fit changes); a range of 0.1 m (nobody near) or 50 m (everybody near) weighs all alike, and the
    weighted mean is then the plain loss of eq. 3 — the same run as without weighting."""
    plain = _final_state(_cfg(tmp_path, "plain", epochs=1))
    logs = []
    cfg = _cfg(tmp_path, "near", epochs=1, near_weight=4.0, near_range=1.5)
    train(cfg, log=logs.append)
    assert any(m.startswith("near weighting:") and "weigh 5" in m for m in logs)
    near = torch.load(Path(cfg["checkpoint_dir"]) / "last.pt", weights_only=True)
    diff = max(float((near["model_state"][k].float() - v.float()).abs().max()) for k, v in plain["model_state"].items())
    assert diff > 1e-4
    for name, r in (("none", 0.1), ("all", 50.0)):
        same = _final_state(_cfg(tmp_path, name, epochs=1, near_weight=4.0, near_range=r))
        for k, v in plain["model_state"].items():
            torch.testing.assert_close(same["model_state"][k], v, rtol=1e-4, atol=1e-5)
        # the logged training MAE is the unweighted one in every case
        assert same["history"][0]["train_mae"] == pytest.approx(plain["history"][0]["train_mae"], rel=1e-4)


def test_resume_continues_at_the_right_epoch_and_matches(tmp_path):
    straight = _cfg(tmp_path, "straight", epochs=3)
    train(straight, log=_quiet)
    split = _cfg(tmp_path, "split", epochs=1)
    train(split, log=_quiet)
    assert load_checkpoint(Path(split["checkpoint_dir"]) / "last.pt")["epochs_done"] == 1
    logs = []
    s = train({**split, "epochs": 3}, resume=True, log=logs.append)
    assert any("after epoch 1" in m for m in logs)
    assert sum(m.startswith("epoch ") for m in logs) == 2  # epochs 2 and 3 only
    assert s["epochs_done"] == 3
    a = torch.load(Path(straight["checkpoint_dir"]) / "last.pt", weights_only=True)
    b = torch.load(Path(split["checkpoint_dir"]) / "last.pt", weights_only=True)
    assert [h["epoch"] for h in b["history"]] == [1, 2, 3]
    for k, v in a["model_state"].items():
        torch.testing.assert_close(b["model_state"][k], v, rtol=1e-5, atol=1e-6)
    assert abs(a["best_val_mae"] - b["best_val_mae"]) < 1e-5


def test_existing_run_needs_resume_and_resume_refuses_changes(tmp_path):
    cfg = _cfg(tmp_path, epochs=1)
    train(cfg, log=_quiet)
    with pytest.raises(ConfigError, match="--resume"):
        train(cfg, log=_quiet)
    with pytest.raises(CheckpointError, match="lr"):
        train({**cfg, "epochs": 2, "lr": 1e-2}, resume=True, log=_quiet)
    with pytest.raises(CheckpointError, match="near_weight"):
        train({**cfg, "epochs": 2, "near_weight": 2.0}, resume=True, log=_quiet)
    other = {**cfg, "model": {"kind": "navcnn", "size": "compact", "overrides": {"channels": 12, "fc": [32, 32, 16]}}}
    with pytest.raises(CheckpointError, match="channels"):
        train({**other, "epochs": 2}, resume=True, log=_quiet)
    with pytest.raises(CheckpointError, match="another dataset"):
        train({**cfg, "epochs": 2, "synthetic": {"episodes": 7, "steps": 16, "seed": 1}}, resume=True, log=_quiet)


def test_early_stopping(tmp_path):
    # lr 0 never improves after epoch 1: patience 2 stops after epoch 3
    cfg = _cfg(tmp_path, epochs=10, lr=1e-12, patience=2, min_delta=0.1)
    s = train(cfg, log=_quiet)
    assert s["early_stopped"] and s["epochs_done"] == 3 and s["best_epoch"] == 1
    # resuming with the same patience does nothing; a larger patience continues
    assert train(cfg, resume=True, log=_quiet)["epochs_done"] == 3
    s = train({**cfg, "patience": 3, "epochs": 10}, resume=True, log=_quiet)
    assert s["epochs_done"] == 4 and s["early_stopped"]


@pytest.mark.parametrize(
    "a,b,key",
    [
        ({"channels": 8}, {"channels": 16}, "shape of"),
        ({"n_res_blocks": 1}, {"n_res_blocks": 2}, "missing keys"),
        ({"n_res_blocks": 2}, {"n_res_blocks": 1}, "unexpected keys"),
        ({"target_width": 30}, {"target_width": 210}, "target_fc.weight"),
    ],
)
def test_state_dict_mismatch_names_key(a, b, key):
    src = build_model("navcnn", "compact", **a)
    dst = build_model("navcnn", "compact", **b)
    with pytest.raises(CheckpointError, match=key):
        check_state_dict(dst, src.state_dict(), "weights.pt")
    check_state_dict(src, src.state_dict(), "weights.pt")  # the same architecture passes


def test_load_weights_errors(tmp_path):
    cfg = _cfg(tmp_path, epochs=1)
    train(cfg, log=_quiet)
    out = Path(cfg["checkpoint_dir"])
    with pytest.raises(CheckpointError, match="expected 'pfeiffer'"):
        load_weights(out / "best.pt", expect_kind="pfeiffer")
    # a full checkpoint loads too
    m, meta = load_weights(out / "last.pt")
    assert meta["epochs_done"] == 1
    # metadata that claims another architecture: the shapes that differ are named
    meta = json.loads((out / "best.json").read_text())
    meta["model_config"]["channels"] = 16
    (out / "best.json").write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="shape of"):
        load_weights(out / "best.pt")
    (out / "best.json").unlink()
    with pytest.raises(CheckpointError, match="best.json"):
        load_weights(out / "best.pt")
    bad = tmp_path / "trunc.pt"
    bad.write_bytes((out / "last.pt").read_bytes()[:100])
    with pytest.raises(CheckpointError, match="not a readable"):
        load_weights(bad)
    with pytest.raises(CheckpointError, match="no such"):
        load_weights(tmp_path / "absent.pt")


class _Evil:
    def __reduce__(self):
        return (print, ("code ran",))


def test_weights_only_refuses_pickled_code(tmp_path):
    p = tmp_path / "evil.pt"
    torch.save({"x": _Evil()}, p, pickle_module=pickle)
    with pytest.raises(CheckpointError, match="weights_only"):
        load_weights(p)


def test_config_validation_and_shipped_yaml():
    with pytest.raises(ConfigError, match="'lr'"):
        config_from_dict({"lr": -1})
    with pytest.raises(ConfigError, match="batch_sz"):
        config_from_dict({"batch_sz": 3})
    with pytest.raises(ConfigError, match="model"):
        config_from_dict({"model": {"kind": "navcnn", "size": "giant"}})
    expect = {"paper": ("navcnn", "paper"), "compact": ("navcnn", "compact"), "pfeiffer": ("pfeiffer", "paper"),
              "pfeiffer_compact": ("pfeiffer", "compact")}
    for name, (kind, size) in expect.items():
        c = load_config(REPO / "configs" / "il" / f"{name}.yaml")
        assert (c.model.kind, c.model.size) == (kind, size)
        assert c.optimiser == "adam" and c.val_fraction == 0.2


@pytest.mark.parametrize(
    "path", sorted(p.relative_to(REPO).as_posix() for p in (REPO / "configs" / "il").rglob("*.yaml")), ids=str
)
def test_every_committed_training_config_loads(path):
    """Every recipe a README or provenance record points to is a valid TrainILConfig (a typo fails here, not an hour
    into a run), and a DAgger-style fine-tune names weights to start from inside out/ (never a committed file)."""
    c = load_config(REPO / path)
    assert c.model.kind in ("navcnn", "pfeiffer")
    assert c.checkpoint_dir.startswith("out/")
    assert c.init_from is None or c.init_from.startswith("out/")


class _BadDataset(SyntheticILDataset):
    def __init__(self, **kw):
        super().__init__(**kw)
        self._data["cmd"][:5, 1] = np.nan
        self._data["target_gt"][5:8, 0] = np.inf


def test_nonfinite_samples_dropped_and_shape_checked(tmp_path):
    s = train(_cfg(tmp_path, epochs=1), dataset=_BadDataset(episodes=6, steps=16, seed=1), log=_quiet)
    assert s["dropped_samples"] == 8 and s["train_samples"] + s["val_samples"] == 96 - 8
    small = SyntheticILDataset(episodes=4, steps=4, seed=0, n_points=500)
    with pytest.raises(ConfigError, match="'cloud'"):
        train(_cfg(tmp_path, "b", epochs=1), dataset=small, log=_quiet)


@pytest.fixture(scope="module")
def recorded_dataset(tmp_path_factory):
    """Two tiny expert tours recorded by ``lidarnav.learning.collect`` (12 samples each)."""
    collect = pytest.importorskip("lidarnav.learning.collect", reason="lidarnav.learning.collect not available")
    out = tmp_path_factory.mktemp("ilds")
    collect.collect(out, ["corridor"], worlds=2, seed=0, expert={"max_steps": 12}, use_ray=False, progress=False)
    return out


@pytest.mark.parametrize("kind", ["navcnn", "pfeiffer"])
def test_trains_on_a_recorded_dataset(tmp_path, recorded_dataset, kind):
    from lidarnav.learning.il_controller import ILController

    cfg = _cfg(tmp_path, dataset=str(recorded_dataset), dataset_split="train", epochs=1, batch_size=8,
               model={"kind": kind, "size": "compact", "overrides": {"channels": 8, "fc": [32, 32, 16]}})
    s = train(cfg, log=_quiet)
    assert s["train_samples"] == 12 and s["val_samples"] == 12  # one whole tour each side
    manifest = (recorded_dataset / "manifest.json").read_bytes()
    import hashlib

    assert s["dataset_manifest_sha256"] == hashlib.sha256(manifest).hexdigest()
    ctl = ILController(model=s["weights"], kind=kind)
    assert ctl.model.config.channels == 8
