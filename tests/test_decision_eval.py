"""Deciders scored on the same held-out decisions (lidarnav.learning.decision_eval, issue 20)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from lidarnav.errors import CheckpointError
from lidarnav.eval.il_compare import mcnemar_p
from lidarnav.learning.decision_eval import score_decisions
from lidarnav.navigation.behaviours import FEATURES_DIM


def _rule_qnet(path):
    """A DQN weights file whose Q-network implements the labelling rule exactly on feature 0."""
    import torch

    from lidarnav.learning.rl.decision_dqn import FORMAT, _qnet
    from lidarnav.learning.tagged_weights import save_tagged

    net = _qnet(FEATURES_DIM, (2,), 3)
    with torch.no_grad():
        for p in net.parameters():
            p.zero_()
        net[0].weight[0, 0], net[0].weight[1, 0], net[0].bias[1] = 1.0, 1.0, -1.0  # h = relu(x0), relu(x0 - 1)
        net[2].bias[0] = 0.001  # Q = (0.001, relu(x0), 4 relu(x0 - 1)): normal for x0 <= 0.001, avoid for x0 > 4/3
        net[2].weight[1, 0], net[2].weight[2, 1] = 1.0, 4.0
    meta = {"obs_dim": FEATURES_DIM, "n_actions": 3, "hidden": [2]}
    save_tagged(path, FORMAT, net.state_dict(), meta)
    return path


def test_models_are_paired_on_the_same_decisions(tmp_path, traces):
    from lidarnav.learning.decision_sup import train_supervised

    val = traces(tmp_path / "val.jsonl", seed=1)
    train = traces(tmp_path / "train.jsonl", n_missions=8, seed=2)
    train_supervised("dnn", [train], [train], tmp_path / "dnn", epochs=3, seed=0)
    q = _rule_qnet(tmp_path / "rule.pt")
    res = score_decisions([q, tmp_path / "dnn"], [val])
    assert res["decisions"] == 120 and sum(res["labels"].values()) == 120
    r = res["models"][str(q)]
    x0 = np.array([t[0][0] for line in open(val) for t in json.loads(line)["trace"]])
    # the net's avoid boundary is x0 = 4/3, the label's x0 = 1 (and its normal boundary 0.001, not 0)
    want = np.mean(~(((x0 > 1) & (x0 <= 4 / 3)) | ((x0 > 0) & (x0 <= 0.001))))
    assert r["kind"] == "dqn" and r["accuracy"] == pytest.approx(want, abs=1e-4)
    assert res["models"][str(tmp_path / "dnn")]["kind"] == "dnn"
    (pr,) = res["paired"]
    assert pr["p"] == pytest.approx(mcnemar_p(pr["only_a"], pr["only_b"]))
    assert 0 <= res["majority"]["accuracy"] <= 1


def test_bad_models_and_the_cli(tmp_path, traces):
    from lidarnav.cli import app

    val = traces(tmp_path / "val.jsonl")
    with pytest.raises(CheckpointError, match="no decision.pt"):
        score_decisions([tmp_path], [val])
    bad = tmp_path / "x.pt"
    bad.write_bytes(b"junk")
    with pytest.raises(CheckpointError, match="neither a DQN"):
        score_decisions([bad], [val])
    q = _rule_qnet(tmp_path / "rule.pt")
    out = CliRunner().invoke(app, ["eval", "decisions", "--data", str(val), "--model", str(q), "--json"])
    assert out.exit_code == 0, out.output
    assert json.loads(out.output.strip().splitlines()[-1])["models"][str(q)]["kind"] == "dqn"
    out = CliRunner().invoke(app, ["eval", "decisions", "--data", str(val), "--model", str(bad)])
    assert out.exit_code != 0 and "neither a DQN" in out.output
