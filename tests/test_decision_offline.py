"""The decision DQN trained offline from logged missions (lidarnav.learning.rl.decision_offline, issue 20)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from lidarnav.errors import CheckpointError, ConfigError
from lidarnav.learning.rl.decision_env import OBS_BOUND, DecisionRewardConfig
from lidarnav.learning.rl.decision_offline import mission_transitions, train_decision_offline
from lidarnav.navigation.behaviours import BEHAVIOURS, FEATURES_DIM


def _write(path, missions):
    with open(path, "w") as fh:
        fh.write(json.dumps({"format": "lidarnav-records/1", "header": {}}) + "\n")
        for m in missions:
            fh.write(json.dumps(m) + "\n")
    return path


def _f(v):
    x = np.zeros(FEATURES_DIM)
    x[0] = v
    return x.round(4).tolist()


def test_transitions_carry_the_environments_reward_and_ends(tmp_path):
    # mission 1: two decisions then success; judge rows (t, goal distance, coverage, clearance)
    m1 = {"outcome": "success", "trace": [[_f(0.1), "normal", "search", 0.0, 10.0, 0.10, 1.0],
                                          [_f(0.2), "search", "search", 2.0, 8.0, 0.15, 0.2]],
          "trace_end": [4.0, 0.1, 0.30, 0.5]}
    # mission 2: one decision then a time-out; a value beyond the observation bound is clipped
    m2 = {"outcome": "timeout", "trace": [[_f(99.0), "avoid", "normal", 0.0, 5.0, 0.0, 1.0]],
          "trace_end": [60.0, 5.5, 0.05, 1.0]}
    tr = mission_transitions([_write(tmp_path / "d.jsonl", [m1, m2])])
    rc = DecisionRewardConfig()
    assert tr["missions"] == 2 and len(tr["action"]) == 3
    assert tr["action"].tolist() == [BEHAVIOURS.index(b) for b in ("search", "search", "normal")]
    assert tr["label"].tolist() == [BEHAVIOURS.index(b) for b in ("normal", "search", "avoid")]
    want = [rc.w_progress * 2.0 + rc.w_coverage * 0.05 - rc.w_time - rc.w_near,  # ends 0.2 m from a wall (< near)
            rc.w_progress * 7.9 + rc.w_coverage * 0.15 - rc.w_time + rc.goal_bonus,
            rc.w_progress * -0.5 + rc.w_coverage * 0.05 - rc.w_time]
    assert np.allclose(tr["reward"], want, atol=1e-5)
    assert tr["terminated"].tolist() == [False, True, False] and tr["truncated"].tolist() == [False, False, True]
    assert tr["next_obs"][0, 0] == pytest.approx(0.2) and tr["next_obs"][1, 0] == pytest.approx(0.2)
    assert tr["obs"][2, 0] == OBS_BOUND


def test_a_collection_without_the_judges_values_is_refused_by_name(tmp_path):
    old = _write(tmp_path / "old.jsonl", [{"outcome": "success", "trace": [[_f(0.1), "normal", "normal"]]}])
    with pytest.raises(ConfigError, match=r"old.jsonl:2: .*supervised training only"):
        mission_transitions([old])
    with pytest.raises(ConfigError, match="no traced missions"):
        mission_transitions([_write(tmp_path / "empty.jsonl", [{"outcome": "success"}])])


def _bandit(path, n=400, seed=0):
    """One-decision missions with random behaviours: the reward (as progress) is 1 for avoid when feature 0 > 0,
    for normal otherwise, 0 else; the 'oracle' labels are all 'search' (wrong everywhere)."""
    rng = np.random.default_rng(seed)
    ms = []
    for _ in range(n):
        v = float(rng.normal())
        a = BEHAVIOURS[int(rng.integers(0, 3))]
        good = "avoid" if v > 0 else "normal"
        r = 1.0 if a == good else 0.0
        ms.append({"outcome": "success", "trace": [[_f(v), "search", a, 0.0, 1.0, 0.0, 1.0]],
                   "trace_end": [2.0, 1.0 - r, 0.0, 1.0]})
    return _write(path, ms)


def test_offline_q_learning_follows_the_reward_and_the_demonstrations_pull_it(tmp_path):
    data = _bandit(tmp_path / "bandit.jsonl")
    zero = {"goal_bonus": 0.0, "w_time": 0.0}
    x = np.zeros((200, FEATURES_DIM), np.float32)
    x[:, 0] = np.linspace(-2, 2, 200)
    rule = np.where(x[:, 0] > 0, BEHAVIOURS.index("avoid"), BEHAVIOURS.index("normal"))

    def greedy(run):
        import torch

        from lidarnav.learning.rl.decision_dqn import load_qnet

        net, meta = load_qnet(run)
        assert meta["offline"] is True and meta["config"]["transitions"] == 400
        with torch.no_grad():
            return net(torch.from_numpy(x)).argmax(dim=1).numpy()

    rl = train_decision_offline(tmp_path / "rl", [data], gradient_steps=600, demo_weight=0.0, pretrain_epochs=0,
                                reward=zero, echo=lambda *_: None)
    assert np.mean(greedy(tmp_path / "rl") == rule) > 0.9  # from the rewards alone
    assert rl["final"]["agreement_with_oracle"] < 0.2  # and not what the (wrong) labels say
    train_decision_offline(tmp_path / "demo", [data], gradient_steps=150, demo_weight=5.0, pretrain_epochs=30,
                           reward=zero, echo=lambda *_: None)
    assert np.mean(greedy(tmp_path / "demo") == BEHAVIOURS.index("search")) > 0.9  # a heavy margin loss wins
    with pytest.raises(CheckpointError, match="already holds"):
        train_decision_offline(tmp_path / "rl", [data], gradient_steps=10, echo=lambda *_: None)
    with pytest.raises(ConfigError, match="gamma"):
        train_decision_offline(tmp_path / "bad", [data], gamma=1.0, echo=lambda *_: None)


def test_cli_writes_a_model_the_decision_evaluation_scores(tmp_path):
    from lidarnav.cli import app

    data = _bandit(tmp_path / "b.jsonl", n=60)
    res = CliRunner().invoke(app, ["train", "decision-offline", "--data", str(data), "--out", str(tmp_path / "m"),
                                   "--gradient-steps", "100", "--pretrain-epochs", "5", "--json"])
    assert res.exit_code == 0, res.output
    prov = json.loads(res.output.strip().splitlines()[-1])
    assert prov["offline"] and prov["config"]["missions"] == 60 and prov["command"].startswith("lidarnav")
    res = CliRunner().invoke(app, ["eval", "decisions", "--data", str(data), "--model", str(tmp_path / "m"), "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.output.strip().splitlines()[-1])["decisions"] == 60
