"""The decision DQN trained offline, from logged missions (paper 001 §3.11; issue 20).

One decision-environment mission costs minutes here, so the DQN also learns from the missions the data collection
drove anyway (``lidarnav eval 3dmrm --decider oracle --trace --explore-eps 0.2``: the oracle's behaviour with a
share of random ones, so actions other than the oracle's are in the data too). Every traced decision holds the
robot's features, the oracle's label, the behaviour that was run, its time and the judge's true goal distance,
coverage and clearance; the record's ``trace_end`` holds the same at the mission's end. From them
:func:`mission_transitions` rebuilds exactly the transitions :class:`~lidarnav.learning.rl.decision_env.DecisionEnv`
would have given (same :class:`~lidarnav.learning.rl.decision_env.DecisionRewardConfig` reward, the goal bonus or
collision penalty at the end, a time-limit end as a truncation that bootstraps).

:func:`train_decision_offline` fills Stable-Baselines3's DQN replay buffer with them and runs its TD updates —
with DQfD's margin loss on the oracle's labels (:class:`~lidarnav.learning.rl.decision_dqn.DemoDQN`'s update; the
margin pretraining first) — the target network copied every ``target_update_interval`` updates. No simulation runs;
the result is the same ``decision.pt`` as the online run's, loaded by ``QDecider`` and scored by ``lidarnav eval
decisions``. Offline Q-learning only knows the actions the data tried: the demonstrations anchor it there.
"""

from __future__ import annotations

import csv
import json
import time
from pathlib import Path

import numpy as np

from lidarnav.errors import CheckpointError, ConfigError

__all__ = ["mission_transitions", "train_decision_offline"]


def mission_transitions(paths, reward=None) -> dict:
    """The logged missions of ``paths`` as DecisionEnv transitions: ``obs``, ``next_obs`` (N, D) float32 clipped as
    the environment's observations, ``action`` (N,) the behaviour run, ``label`` (N,) the oracle's, ``reward``,
    ``terminated``, ``truncated`` (N,), and ``missions``. ``ConfigError`` naming the file and line for a trace
    without the judge's quantities (collected before they were logged: supervised training only)."""
    from lidarnav.learning.decision_sup import traced_records
    from lidarnav.learning.rl.decision_env import OBS_BOUND, DecisionRewardConfig
    from lidarnav.navigation.behaviours import BEHAVIOURS, FEATURES_DIM

    rc = reward if isinstance(reward, DecisionRewardConfig) else DecisionRewardConfig(**(reward or {}))
    cols = {k: [] for k in ("obs", "next_obs", "action", "label", "reward", "terminated", "truncated")}
    missions = 0
    for p, n, rec in traced_records(paths):
        tr, end = rec["trace"], rec.get("trace_end")
        if end is None or any(not isinstance(t, list) or len(t) < 7 for t in tr):
            raise ConfigError(f"{p}:{n}: the trace lacks the judge's time, goal distance, coverage and clearance "
                              f"per decision (or trace_end): a collection before they were logged; use it for "
                              f"supervised training only")  # fmt: skip
        try:
            x = np.asarray([t[0] for t in tr], dtype=np.float32)
            label = [BEHAVIOURS.index(t[1]) for t in tr]
            act = [BEHAVIOURS.index(t[2]) for t in tr]
            judge = np.asarray([t[3:7] for t in tr] + [end], dtype=float)
        except (ValueError, TypeError, IndexError) as e:
            raise ConfigError(f"{p}:{n}: a malformed trace ({e})") from None
        if judge.shape != (len(tr) + 1, 4) or x.shape != (len(tr), FEATURES_DIM):
            raise ConfigError(f"{p}:{n}: trace rows must hold {FEATURES_DIM} features and 4 judge values each, "
                              f"got features {x.shape} and judge {judge.shape}")  # fmt: skip
        if not (np.isfinite(x).all() and np.isfinite(judge).all()):
            raise ConfigError(f"{p}:{n}: non-finite values in the trace")
        x = np.clip(x, -OBS_BOUND, OBS_BOUND)
        d, c, clear = judge[:, 1], judge[:, 2], judge[:, 3]
        r = rc.w_progress * (d[:-1] - d[1:]) + rc.w_coverage * (c[1:] - c[:-1]) - rc.w_time
        r -= rc.w_near * (clear[1:] < rc.near)
        outcome = rec.get("outcome")
        if outcome == "success":
            r[-1] += rc.goal_bonus
        elif outcome == "collision":
            r[-1] -= rc.collision_penalty
        term = np.zeros(len(tr), bool)
        trunc = np.zeros(len(tr), bool)
        term[-1] = outcome in ("success", "collision")
        trunc[-1] = not term[-1]
        cols["obs"].append(x)
        cols["next_obs"].append(np.concatenate([x[1:], x[-1:]]))  # the last view at the end, as the environment
        cols["action"].append(np.asarray(act, np.int64))
        cols["label"].append(np.asarray(label, np.int64))
        cols["reward"].append(r.astype(np.float32))
        cols["terminated"].append(term)
        cols["truncated"].append(trunc)
        missions += 1
    if not missions:
        raise ConfigError(f"no traced missions in {[str(p) for p in paths]} (run eval 3dmrm with --trace)")
    out = {k: np.concatenate(v) for k, v in cols.items()}
    out["missions"] = missions
    return out


def _spaces_env(dim: int, n_actions: int):
    import gymnasium as gym

    from lidarnav.learning.rl.decision_env import OBS_BOUND

    class _Spaces(gym.Env):
        """The decision environment's spaces only: offline training never steps it."""

        observation_space = gym.spaces.Box(-OBS_BOUND, OBS_BOUND, (dim,), np.float32)
        action_space = gym.spaces.Discrete(n_actions)

        def reset(self, *, seed=None, options=None):
            raise ConfigError("offline decision training does not step an environment")

        def step(self, action):
            raise ConfigError("offline decision training does not step an environment")

    return _Spaces()


def train_decision_offline(out, data, gradient_steps: int = 20_000, seed: int = 0, hidden=(64, 64),
                           batch_size: int = 64, gamma: float = 0.97, learning_rate: float = 1e-3,
                           target_update_interval: int = 250, demo_weight: float = 1.0, margin: float = 0.8,
                           pretrain_epochs: int = 200, reward=None, command: str = "", echo=print) -> dict:
    """Train the decision DQN on the logged missions ``data`` (the module docstring); writes ``out/decision.pt``,
    ``out/log.csv`` (TD and margin loss per target period) and ``out/provenance.json``; returns the provenance."""
    import torch
    from stable_baselines3.common.logger import configure

    from lidarnav.fileio import atomic_write_text
    from lidarnav.learning.dataset import file_sha256
    from lidarnav.learning.rl.decision_dqn import _demo_dqn, pretrain_qnet, save_qnet
    from lidarnav.learning.rl.decision_env import DecisionRewardConfig
    from lidarnav.navigation.behaviours import BEHAVIOURS, FEATURES_DIM

    if not (isinstance(gradient_steps, int) and gradient_steps >= 1 and isinstance(target_update_interval, int)
            and target_update_interval >= 1 and 0.0 <= gamma < 1.0 and demo_weight >= 0):
        raise ConfigError(f"train decision-offline: need gradient_steps >= 1, target_update_interval >= 1, "
                          f"0 <= gamma < 1, demo_weight >= 0; got {gradient_steps!r}, {target_update_interval!r}, "
                          f"{gamma!r}, {demo_weight!r}")  # fmt: skip
    torch.set_num_threads(1)
    out = Path(out)
    if (out / "decision.pt").exists():
        raise CheckpointError(f"{out} already holds a decision model (decision.pt): pass another --out")
    out.mkdir(parents=True, exist_ok=True)
    rc = reward if isinstance(reward, DecisionRewardConfig) else DecisionRewardConfig(**(reward or {}))
    tr = mission_transitions(list(data), rc)
    n = len(tr["action"])
    cfg = {"gradient_steps": gradient_steps, "seed": seed, "hidden": list(hidden), "batch_size": batch_size,
           "gamma": gamma, "learning_rate": learning_rate, "target_update_interval": target_update_interval,
           "dqfd": {"demo_weight": demo_weight, "margin": margin, "pretrain_epochs": pretrain_epochs},
           "reward": rc.__dict__, "transitions": n, "missions": tr["missions"],
           "data": {str(p): file_sha256(p) for p in data}}  # fmt: skip
    DemoDQN = _demo_dqn()
    model = DemoDQN("MlpPolicy", _spaces_env(FEATURES_DIM, len(BEHAVIOURS)), seed=seed, device="cpu",
                    policy_kwargs={"net_arch": list(hidden)}, learning_rate=learning_rate, buffer_size=max(n, 1),
                    batch_size=batch_size, gamma=gamma, learning_starts=0)  # fmt: skip
    model.set_logger(configure(None, []))
    buf = model.replay_buffer
    for i in range(n):
        timeout = bool(tr["truncated"][i])
        buf.add(tr["obs"][i:i + 1], tr["next_obs"][i:i + 1], tr["action"][i:i + 1], tr["reward"][i:i + 1],
                np.asarray([tr["terminated"][i] or timeout]), [{"TimeLimit.truncated": timeout}])  # fmt: skip
    model.demo_x, model.demo_y = tr["obs"], tr["label"]
    model.demo_weight, model.margin = float(demo_weight), float(margin)
    cfg["dqfd"]["pretrain"] = pretrain_qnet(model.q_net, tr["obs"], tr["label"], pretrain_epochs, margin, seed=seed)
    model.q_net_target.load_state_dict(model.q_net.state_dict())
    echo(f"{n} transitions of {tr['missions']} missions; pretrained: {cfg['dqfd']['pretrain']}")
    t0 = time.perf_counter()
    rows, done = [], 0
    x_all = torch.from_numpy(tr["obs"])
    while done < gradient_steps:
        k = min(target_update_interval, gradient_steps - done)
        model.train(gradient_steps=k, batch_size=batch_size)
        done += k
        model.q_net_target.load_state_dict(model.q_net.state_dict())
        with torch.no_grad():
            greedy = model.q_net(x_all).argmax(dim=1).numpy()
        vals = model.logger.name_to_value
        rows.append({"gradient_steps": done, "td_loss": round(float(vals.get("train/loss", float("nan"))), 5),
                     "margin_loss": round(float(vals.get("train/demo_margin_loss", float("nan"))), 5),
                     "agreement_with_oracle": round(float(np.mean(greedy == tr["label"])), 4),
                     "wall_s": round(time.perf_counter() - t0, 2)})  # fmt: skip
        model.logger.dump(done)
    with (out / "log.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    meta = {"obs_dim": FEATURES_DIM, "n_actions": len(BEHAVIOURS), "hidden": list(hidden), "offline": True,
            "config": cfg}  # fmt: skip
    save_qnet(out / "decision.pt", model, meta)
    prov = {"command": command, "config": cfg, "seed": seed, "offline": True, "final": rows[-1],
            "wall_s": round(time.perf_counter() - t0, 1)}  # fmt: skip
    atomic_write_text(out / "provenance.json", json.dumps(prov, indent=2))
    echo(f"offline DQN: {rows[-1]}")
    return prov
