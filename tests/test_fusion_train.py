"""Paper 002 training: a tiny dataset, Huber + Adagrad, the per-epoch save and §5.2's second stage."""

from __future__ import annotations

import hashlib
import io
import json

import numpy as np
import pytest

from lidarnav.errors import CheckpointError, ConfigError
from lidarnav.learning.fusion.data import FIELDS, FORMAT, MANIFEST, load_fusion_data
from lidarnav.learning.fusion.models import load_fusion
from lidarnav.learning.fusion.train import FusionTrainConfig, train_fusion


def _dataset(d, n=12):
    rng = np.random.default_rng(0)
    bright = rng.uniform(0, 1, n)
    arrays = {
        "camera": (bright[:, None, None, None] * 255 * np.ones((n, 3, 120, 160))).astype(np.uint8),
        "lidar": rng.uniform(0, 5, (n, 1, 900, 16)).astype(np.float16),
        "pwm": (40 * bright - 20).astype(np.float32),
        "pose": np.zeros((n, 3)),
        "t": np.zeros(n, np.float32),
        "direction": np.ones(n, np.int8),
        "wall_left": np.ones(n, np.float32),
        "wall_right": np.ones(n, np.float32),
    }
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    d.mkdir()
    (d / "s.npz").write_bytes(buf.getvalue())
    sha = hashlib.sha256(buf.getvalue()).hexdigest()
    man = {"format": FORMAT, "shards": [{"file": "s.npz", "world_seed": 0, "samples": n, "sha256": sha}]}
    (d / MANIFEST).write_text(json.dumps(man))
    return d


@pytest.mark.slow
def test_train_two_stages_and_refusals(tmp_path):
    d = _dataset(tmp_path / "data")
    assert set(load_fusion_data(d)) == {*FIELDS, "manifest_sha256"}
    cfg = FusionTrainConfig(str(d), "gated", "compact", epochs=4, batch=4, seed=0)
    rep = train_fusion(cfg, tmp_path / "s1", log=lambda s: None)
    net, stats, meta = load_fusion(tmp_path / "s1" / "model.pt", "gated")
    assert meta["finished"] and meta["epochs_total"] == 4 and len(meta["history"]) == 4
    assert meta["history"][-1]["loss"] < meta["history"][0]["loss"]
    assert rep["dataset_samples"] == 12 and abs(stats.camera_mean[0] - 255 * 0.5) < 60
    cfg2 = FusionTrainConfig(str(d), "gated", "compact", epochs=1, batch=4, init=rep["out"], corrupt_fraction=0.6)
    train_fusion(cfg2, tmp_path / "s2", log=lambda s: None)
    _, stats2, meta2 = load_fusion(tmp_path / "s2" / "model.pt")
    assert stats2 == stats and meta2["epochs_total"] == 5 and meta2["init"] == rep["out"]
    assert meta2["optimizer_state"].endswith("optim.pt")  # Adagrad continues with its accumulators
    with pytest.raises(ConfigError, match="holds gated/compact"):
        train_fusion(FusionTrainConfig(str(d), "gated_dropout", "compact", init=rep["out"]), tmp_path / "x")
    (d / "s.npz").write_bytes(b"broken")
    with pytest.raises(CheckpointError, match="sha256 differs"):
        load_fusion_data(d)


@pytest.mark.slow
def test_a_resumed_run_equals_an_uninterrupted_one(tmp_path):
    """--resume continues weights, Adagrad state and both random streams (order, corruption, gate dropout)."""
    import torch

    d = _dataset(tmp_path / "data", n=10)
    full = FusionTrainConfig(str(d), "gated_dropout", "compact", epochs=3, batch=4, seed=1, corrupt_fraction=0.6)
    train_fusion(full, tmp_path / "a", log=lambda s: None)
    half = FusionTrainConfig(str(d), "gated_dropout", "compact", epochs=1, batch=4, seed=1, corrupt_fraction=0.6)
    train_fusion(half, tmp_path / "b", log=lambda s: None)
    rep = train_fusion(full, tmp_path / "b", log=lambda s: None, resume=True)  # epochs 2 and 3
    assert rep["resumed_after"] == 1 and rep["epochs_total"] == 3
    a, _, ma = load_fusion(tmp_path / "a" / "model.pt")
    b, _, mb = load_fusion(tmp_path / "b" / "model.pt")
    for (k, x), (_, y) in zip(a.state_dict().items(), b.state_dict().items(), strict=True):
        assert torch.equal(x, y), k
    assert [h["loss"] for h in ma["history"]] == [h["loss"] for h in mb["history"]] and mb["finished"]
    done = train_fusion(full, tmp_path / "b", log=lambda s: None, resume=True)  # every epoch done: nothing runs
    assert done["resumed_after"] == 3 and done["final_loss"] == mb["history"][-1]["loss"]
    with pytest.raises(CheckpointError, match=r"other settings \(batch"):
        train_fusion(FusionTrainConfig(str(d), "gated_dropout", "compact", epochs=4, batch=2, seed=1,
                                       corrupt_fraction=0.6), tmp_path / "b", log=lambda s: None, resume=True)
    (tmp_path / "b" / "optim.pt").unlink()
    with pytest.raises(CheckpointError, match="nothing to resume"):
        train_fusion(full, tmp_path / "b", log=lambda s: None, resume=True)
