"""Supervised decision baselines of paper 001's Table 2 (DNN, RNN, LSTM) trained on the oracle's labels (issue 20).

Data: ``eval 3dmrm --split train --trace`` records (missions in training worlds; per decision the robot's own
feature vector, the oracle's label and the behaviour taken — with ``--explore-eps`` a share of random behaviours,
so that the data holds states the oracle alone would not reach). A mission is a sequence.

Models (``arch``): ``dnn`` — an MLP on one decision's features; ``rnn`` — an Elman RNN (tanh) over the mission's
decisions so far; ``lstm`` — an LSTM over the same; each ends in a linear layer over the three behaviours.
Cross-entropy, Adam; ``epochs`` passes over the training missions. Reported on held-out missions (other worlds):
decision accuracy (argmax = label), RMSE between the softmax and the one-hot label, and the cross-entropy loss
(Table 2's RMSE and loss columns; its "localisation error" is a property of a drive, reported by ``eval 3dmrm``
as ``estimate_error_m`` when the model decides in closed loop: ``--decider dnn|rnn|lstm --model DIR``).

Weights: ``decider.pt`` (our format: tensors, the architecture and the feature layout; read with
``torch.load(weights_only=True)``) and ``provenance.json`` (command, data files and their SHA-256, seed, metrics).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from lidarnav.errors import CheckpointError, ConfigError

__all__ = ["ARCHS", "SupervisedDecider", "load_missions", "train_supervised"]

ARCHS = ("dnn", "rnn", "lstm")
FORMAT = "lidarnav-decision-sup"


def traced_records(paths):
    """(path, line number, record) of every record with a ``trace`` in ``eval 3dmrm --trace`` record files;
    ``ConfigError`` naming the file (and line) for a missing file or a line that is not JSON."""
    for path in paths:
        p = Path(path)
        if not p.is_file():
            raise ConfigError(f"decision data {p}: no such file")
        for n, line in enumerate(p.read_text().splitlines(), 1):
            if not line.strip():
                continue
            try:
                rec = json.loads(line)
            except json.JSONDecodeError as e:
                raise ConfigError(f"{p}:{n}: not JSON ({e})") from None
            if rec.get("trace"):
                yield p, n, rec


def load_missions(paths) -> list[tuple[np.ndarray, np.ndarray]]:
    """(features (T, D) float32, labels (T,) int64) per mission of ``eval 3dmrm --trace`` record files."""
    from lidarnav.navigation.behaviours import BEHAVIOURS

    out = []
    for p, n, rec in traced_records(paths):
        tr = rec["trace"]
        try:
            x = np.asarray([t[0] for t in tr], dtype=np.float32)
            y = np.asarray([BEHAVIOURS.index(t[1]) for t in tr], dtype=np.int64)
        except (ValueError, TypeError, IndexError) as e:
            raise ConfigError(f"{p}:{n}: a malformed trace ({e})") from None
        if x.ndim != 2 or not np.all(np.isfinite(x)):
            raise ConfigError(f"{p}:{n}: trace features must be finite rows of equal length")
        out.append((x, y))
    if not out:
        raise ConfigError(f"no traced missions in {[str(p) for p in paths]} (run eval 3dmrm with --trace)")
    return out


def _net(arch: str, n_in: int, hidden: int, n_out: int):
    import torch.nn as nn

    class Net(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.arch = arch
            if arch == "dnn":
                self.body = nn.Sequential(nn.Linear(n_in, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU())
            elif arch == "rnn":
                self.body = nn.RNN(n_in, hidden, batch_first=True)
            else:
                self.body = nn.LSTM(n_in, hidden, batch_first=True)
            self.head = nn.Linear(hidden, n_out)

        def forward(self, x, state=None):  # x (B, T, D) -> logits (B, T, n_out), state
            if self.arch == "dnn":
                return self.head(self.body(x)), None
            h, state = self.body(x, state)
            return self.head(h), state

    return Net()


def decision_metrics(outputs: np.ndarray, labels: np.ndarray) -> dict:
    """Decisions, accuracy (argmax = label), RMSE between the softmax of ``outputs`` (N, 3) and the one-hot label,
    and the cross-entropy of that softmax — the held-out metrics of every decider (also ``eval decisions``)."""
    out = np.asarray(outputs, np.float64)
    y = np.asarray(labels, np.int64)
    z = out - out.max(axis=1, keepdims=True)
    logp = z - np.log(np.exp(z).sum(axis=1, keepdims=True))
    p = np.exp(logp)
    onehot = np.eye(out.shape[1])[y]
    return {"decisions": int(len(y)), "accuracy": round(float(np.mean(out.argmax(axis=1) == y)), 4),
            "rmse": round(float(np.sqrt(np.mean((p - onehot) ** 2))), 4),
            "loss": round(float(-np.mean(logp[np.arange(len(y)), y])), 4)}  # fmt: skip


def _metrics(net, missions) -> dict:
    import torch

    with torch.no_grad():
        outs = [net(torch.from_numpy(x)[None])[0][0].numpy() for x, _ in missions]
    return decision_metrics(np.concatenate(outs), np.concatenate([y for _, y in missions]))


def train_supervised(arch: str, train_paths, val_paths, out, epochs: int = 30, hidden: int = 64, lr: float = 1e-3,
                     seed: int = 0, command: str = "") -> dict:  # fmt: skip
    """Train one baseline; writes ``out/decider.pt`` and ``out/provenance.json``; returns the provenance."""
    import torch

    from lidarnav.fileio import atomic_write_text
    from lidarnav.learning.dataset import file_sha256
    from lidarnav.learning.tagged_weights import save_tagged

    if arch not in ARCHS:
        raise ConfigError(f"train decision-sup: arch must be one of {ARCHS}, got {arch!r}")
    if not (isinstance(epochs, int) and epochs >= 1 and hidden >= 1 and lr > 0):
        raise ConfigError("train decision-sup: epochs, hidden must be >= 1 and lr > 0")
    torch.manual_seed(seed)
    torch.set_num_threads(1)
    train, val = load_missions(train_paths), load_missions(val_paths)
    dim = train[0][0].shape[1]
    if any(x.shape[1] != dim for x, _ in train + val):
        raise ConfigError("decision data: feature vectors of different lengths")
    net = _net(arch, dim, hidden, 3)
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    rng = np.random.default_rng(seed)
    history = []
    for ep in range(epochs):
        net.train()
        for i in rng.permutation(len(train)):
            x, y = train[i]
            logits, _ = net(torch.from_numpy(x)[None])
            loss = torch.nn.functional.cross_entropy(logits[0], torch.from_numpy(y))
            opt.zero_grad()
            loss.backward()
            opt.step()
        net.eval()
        history.append({"epoch": ep + 1, **{f"val_{k}": v for k, v in _metrics(net, val).items()}})
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    meta = {"arch": arch, "obs_dim": int(dim), "hidden": int(hidden), "n_actions": 3}
    save_tagged(out / "decider.pt", FORMAT, net.state_dict(), meta)
    prov = {"command": command, "arch": arch, "seed": seed, "epochs": epochs, "hidden": hidden, "lr": lr,
            "train": [{"path": str(p), "sha256": file_sha256(p)} for p in train_paths],
            "val": [{"path": str(p), "sha256": file_sha256(p)} for p in val_paths],
            "train_missions": len(train), "val_missions": len(val), "train_metrics": _metrics(net, train),
            "val_metrics": _metrics(net, val), "history": history}  # fmt: skip
    atomic_write_text(out / "provenance.json", json.dumps(prov, indent=2))
    return prov


class SupervisedDecider:
    """``decider(features) -> behaviour`` from a ``decider.pt``; the RNN / LSTM carry their state through a
    mission (``reset`` between missions: a new decider per episode does it)."""

    def __init__(self, path) -> None:
        from lidarnav.learning.tagged_weights import load_tagged
        from lidarnav.navigation.behaviours import BEHAVIOURS, FEATURES_DIM

        p = Path(path)
        if p.is_dir():
            p = p / "decider.pt"
        sd, meta = load_tagged(p, FORMAT, "supervised decider")
        n = FEATURES_DIM
        if meta.get("arch") not in ARCHS or int(meta.get("obs_dim", -1)) != n:
            raise CheckpointError(f"{p}: arch {meta.get('arch')!r} / obs_dim {meta.get('obs_dim')!r}; this decision "
                                  f"layer needs one of {ARCHS} with {n} features")  # fmt: skip
        self.net = _net(meta["arch"], n, int(meta["hidden"]), 3)
        try:
            self.net.load_state_dict(sd)
        except RuntimeError as e:
            raise CheckpointError(f"{p}: tensors do not fit {meta}: {e}") from None
        self.net.eval()
        self.meta = meta
        self.behaviours = BEHAVIOURS
        self._state = None

    def reset(self) -> None:
        self._state = None

    def __call__(self, features) -> str:
        import torch

        x = torch.from_numpy(features.vector()[None, None])
        with torch.no_grad():
            logits, self._state = self.net(x, self._state)
        return self.behaviours[int(logits[0, -1].argmax())]
