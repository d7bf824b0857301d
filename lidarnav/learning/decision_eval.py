"""Trained deciders scored on the same held-out decisions (issue 20: model selection on ≥ 600 paired decisions).

Data: ``eval 3dmrm --split train --trace`` record files of missions the models were not trained on (other world
seeds); each decision has the robot's feature vector and the oracle's label. Every model (a DQN run's
``decision.pt`` or a supervised ``decider.pt``, or their directories) decides on every one of those decisions —
the RNN / LSTM over each mission's decisions in order, their state reset between missions — so the models are
paired decision by decision, and two models are compared by McNemar's exact test on the decisions where exactly
one of them matches the label.

Per model: ``decisions``, ``accuracy`` (argmax = label), ``rmse`` between the softmax of the outputs and the one-hot
label, ``loss`` (the cross-entropy of that softmax; for a DQN the softmax is of its Q-values at temperature 1, so
its RMSE and loss measure how decisively it ranks the label first, not a probability it was trained for), and the
per-label accuracy. ``majority``: always the commonest label of the data, for scale.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lidarnav.errors import CheckpointError, ConfigError

__all__ = ["model_outputs", "score_decisions"]


def _load(path):
    """('dqn' | arch, a function (T, D) float32 features of one mission -> (T, 3) outputs). A directory holds
    ``decision.pt`` (a DQN run) or ``decider.pt`` (a supervised one); a file is read as whichever format it is."""
    import torch

    from lidarnav.learning.decision_sup import SupervisedDecider
    from lidarnav.learning.rl.decision_dqn import QDecider

    p = Path(path)
    if p.is_dir():
        f = next((c for c in (p / "decision.pt", p / "decider.pt") if c.is_file()), None)
        if f is None:
            raise CheckpointError(f"{p}: no decision.pt (DQN) or decider.pt (supervised) there")
    elif p.is_file():
        f = p
    else:
        raise CheckpointError(f"{p}: no such model file or directory")
    try:
        q = QDecider(f)
    except CheckpointError as e_q:
        try:
            d = SupervisedDecider(f)
        except CheckpointError as e_s:
            raise CheckpointError(f"{f}: neither a DQN decider ({e_q}) nor a supervised one ({e_s})") from None

        def run_sup(x):
            with torch.no_grad():
                logits, _ = d.net(torch.from_numpy(np.ascontiguousarray(x, np.float32))[None])
            return logits[0].numpy()

        return d.meta["arch"], run_sup

    def run_q(x):
        with torch.no_grad():
            return q.net(torch.from_numpy(np.clip(x, -q.bound, q.bound).astype(np.float32))).numpy()

    return "dqn", run_q


def model_outputs(path, missions) -> tuple[str, np.ndarray]:
    """(kind, outputs (N, 3)) of one model over all decisions of ``missions`` (their order)."""
    kind, run = _load(path)
    outs = [run(x) for x, _ in missions]
    return kind, np.concatenate(outs).astype(np.float64)


def _metrics(out: np.ndarray, y: np.ndarray) -> dict:
    from lidarnav.learning.decision_sup import decision_metrics
    from lidarnav.navigation.behaviours import BEHAVIOURS

    pred = out.argmax(axis=1)
    per = {b: (round(float(np.mean(pred[y == i] == i)), 4) if np.any(y == i) else None)
           for i, b in enumerate(BEHAVIOURS)}  # fmt: skip
    return {**decision_metrics(out, y), "per_label_accuracy": per}


def score_decisions(models, data) -> dict:
    """Every model on every held-out decision of ``data``; see the module docstring."""
    import torch

    from lidarnav.eval.il_compare import mcnemar_p
    from lidarnav.learning.decision_sup import load_missions
    from lidarnav.navigation.behaviours import BEHAVIOURS

    torch.set_num_threads(1)
    models = [str(m) for m in models]
    if not models:
        raise ConfigError("eval decisions: give at least one --model")
    missions = load_missions(data)
    y = np.concatenate([m[1] for m in missions])
    res: dict = {"data": [str(d) for d in data], "missions": len(missions), "decisions": int(len(y)),
                 "labels": {b: int(np.sum(y == i)) for i, b in enumerate(BEHAVIOURS)}, "models": {}}  # fmt: skip
    common = int(np.bincount(y, minlength=len(BEHAVIOURS)).argmax())
    res["majority"] = {"label": BEHAVIOURS[common], "accuracy": round(float(np.mean(y == common)), 4)}
    right = {}
    for m in models:
        kind, out = model_outputs(m, missions)
        res["models"][m] = {"kind": kind, **_metrics(out, y)}
        right[m] = out.argmax(axis=1) == y
    pairs = []
    for i, a in enumerate(models):
        for b in models[i + 1:]:
            oa = int(np.sum(right[a] & ~right[b]))
            ob = int(np.sum(right[b] & ~right[a]))
            pairs.append({"a": a, "b": b, "only_a": oa, "only_b": ob, "p": round(mcnemar_p(oa, ob), 4)})
    res["paired"] = pairs
    return res
