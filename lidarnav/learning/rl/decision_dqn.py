"""Paper 001's decision maker by deep Q-learning (§3.11, eqs. 18-22; issue 20): Stable-Baselines3's DQN on
:class:`~lidarnav.learning.rl.decision_env.DecisionEnv`, and the trained Q-network as a decider.

Eqs. 18-22 are Q-learning with a network: Q(s, a) = r + γ max Q(s', a'), the best action argmax Q, the squared
error to the target as the loss — what SB3's DQN does (with a replay buffer, a target network and ε-greedy
exploration, which the paper does not describe). The paper's "Markov decision" reward (eq. 19) is the expected
discounted return; ours is :class:`~lidarnav.learning.rl.decision_env.DecisionRewardConfig`.

``train_decision`` writes into ``out``: ``model.zip`` (SB3's, to resume — it holds pickled objects, so it is read
only to resume a run this user made), ``decision.pt`` (the Q-network's tensors in our own format, read with
``torch.load(weights_only=True)``), ``provenance.json`` (command, config, seed, env steps, episodes) and
``log.csv`` (one row per finished training mission: world, return, success, coverage). ``QDecider`` loads
``decision.pt`` and picks argmax Q on the robot's own features.

Demonstrations (``demos``: ``eval 3dmrm --split train --trace`` record files, the oracle's labelled decisions in
training worlds) make it DQfD (Hester et al., AAAI 2018, "Deep Q-learning from Demonstrations"): one mission of the
decision environment costs minutes here, so the Q-network is first fitted to the demonstrations by DQfD's
large-margin loss ``max_a [Q(s, a) + l(a_E, a)] − Q(s, a_E)`` (``l`` = ``margin`` for a ≠ a_E, 0 for the
demonstrated action) for ``pretrain_epochs``, and the same loss, weighted ``demo_weight``, is added to every TD
update on a batch of demonstrations (:class:`DemoDQN`, SB3's DQN with its ``train`` step extended), with a
smaller ε (0.1 → 0.02) since the policy starts from the demonstrator's. The TD targets still come from the
environment's reward; the demonstrations carry no reward (the labeller's choices only), so DQfD's n-step demo
returns are left out. Without ``demos`` it is SB3's DQN unchanged.
"""

from __future__ import annotations

import csv
import json
import time
from pathlib import Path

from lidarnav.errors import CheckpointError, ConfigError

__all__ = ["FORMAT", "QDecider", "load_qnet", "margin_loss", "pretrain_qnet", "train_decision"]

FORMAT = "lidarnav-decision-qnet"


def _qnet(n_in: int, hidden: tuple[int, ...], n_out: int):
    import torch.nn as nn

    layers, last = [], n_in
    for h in hidden:
        layers += [nn.Linear(last, int(h)), nn.ReLU()]
        last = int(h)
    layers.append(nn.Linear(last, n_out))
    return nn.Sequential(*layers)


def margin_loss(q, a_e, margin: float):
    """DQfD's large-margin classification loss, batch mean: max_a [Q(s, a) + margin·(a ≠ a_E)] − Q(s, a_E) (≥ 0,
    zero once the demonstrated action leads every other by ``margin``)."""
    import torch

    a_e = a_e.long().reshape(-1, 1)
    lift = torch.full_like(q, float(margin)).scatter_(1, a_e, 0.0)
    return ((q + lift).max(dim=1).values - q.gather(1, a_e).squeeze(1)).mean()


def _demo_arrays(paths) -> tuple:
    """(features (N, D) float32 clipped as the environment's observations, actions (N,) int64, files' SHA-256)."""
    import numpy as np

    from lidarnav.learning.dataset import file_sha256
    from lidarnav.learning.decision_sup import load_missions
    from lidarnav.learning.rl.decision_env import OBS_BOUND
    from lidarnav.navigation.behaviours import FEATURES_DIM

    missions = load_missions(paths)
    x = np.concatenate([m[0] for m in missions]).astype(np.float32)
    if x.shape[1] != FEATURES_DIM:
        raise ConfigError(f"demonstrations {list(map(str, paths))}: {x.shape[1]} features, the decision layer has "
                          f"{FEATURES_DIM}")  # fmt: skip
    y = np.concatenate([m[1] for m in missions]).astype(np.int64)
    return np.clip(x, -OBS_BOUND, OBS_BOUND), y, {str(p): file_sha256(p) for p in paths}


def pretrain_qnet(q_net, x, y, epochs: int = 200, margin: float = 0.8, lr: float = 1e-3, batch: int = 64,
                  seed: int = 0) -> dict:  # fmt: skip
    """Fit ``q_net`` (obs → Q) to demonstrations by :func:`margin_loss` (Adam, L2 1e-5 as DQfD); returns the last
    epoch's loss and the argmax agreement with the demonstrations."""
    import numpy as np
    import torch

    if not (isinstance(epochs, int) and epochs >= 0 and margin > 0 and len(x) == len(y) and len(x) > 0):
        raise ConfigError(f"pretrain: need epochs >= 0, margin > 0 and matching non-empty data, got epochs "
                          f"{epochs!r}, margin {margin!r}, {len(x)} / {len(y)} rows")  # fmt: skip
    gen = np.random.default_rng(seed)
    xt, yt = torch.from_numpy(np.asarray(x, np.float32)), torch.from_numpy(np.asarray(y, np.int64))
    opt = torch.optim.Adam(q_net.parameters(), lr=lr, weight_decay=1e-5)
    loss_v = float("nan")
    for _ in range(epochs):
        order = torch.from_numpy(gen.permutation(len(xt)))
        tot = 0.0
        for i in range(0, len(order), batch):
            idx = order[i:i + batch]
            loss = margin_loss(q_net(xt[idx]), yt[idx], margin)
            opt.zero_grad()
            loss.backward()
            opt.step()
            tot += loss.item() * len(idx)
        loss_v = tot / len(xt)
    with torch.no_grad():
        agree = float((q_net(xt).argmax(dim=1) == yt).float().mean())
    return {"epochs": epochs, "margin_loss": round(loss_v, 5), "agreement": round(agree, 4), "decisions": len(xt)}


def _demo_dqn():
    """SB3's DQN whose TD update also carries DQfD's margin loss on a batch of demonstrations (built lazily:
    SB3 and torch are imported only when a run trains)."""
    import numpy as np
    import torch
    import torch.nn.functional as F
    from stable_baselines3 import DQN

    class DemoDQN(DQN):
        demo_x = None
        demo_y = None
        demo_weight = 1.0
        margin = 0.8
        demo_rng = None

        def _excluded_save_params(self) -> list[str]:
            return [*super()._excluded_save_params(), "demo_x", "demo_y", "demo_rng"]

        def train(self, gradient_steps: int, batch_size: int = 100) -> None:
            if self.demo_x is None:
                return super().train(gradient_steps, batch_size)
            self.policy.set_training_mode(True)
            self._update_learning_rate(self.policy.optimizer)
            if self.demo_rng is None:
                self.demo_rng = np.random.default_rng(int(self.seed or 0))
            td_losses, demo_losses = [], []
            for _ in range(gradient_steps):
                b = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
                gamma = b.discounts if b.discounts is not None else self.gamma
                with torch.no_grad():
                    best_next = self.q_net_target(b.next_observations).max(dim=1).values.reshape(-1, 1)
                    target = b.rewards + (1 - b.dones) * gamma * best_next
                q_taken = self.q_net(b.observations).gather(1, b.actions.long())
                td = F.smooth_l1_loss(q_taken, target)
                idx = self.demo_rng.integers(0, len(self.demo_x), batch_size)
                xd = torch.as_tensor(self.demo_x[idx], device=self.device)
                yd = torch.as_tensor(self.demo_y[idx], device=self.device)
                demo = margin_loss(self.q_net(xd), yd, self.margin)
                loss = td + self.demo_weight * demo
                self.policy.optimizer.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
                self.policy.optimizer.step()
                td_losses.append(td.item())
                demo_losses.append(demo.item())
            self._n_updates += gradient_steps
            self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
            self.logger.record("train/loss", float(np.mean(td_losses)))
            self.logger.record("train/demo_margin_loss", float(np.mean(demo_losses)))

    return DemoDQN


def save_qnet(path, model, meta: dict) -> Path:
    """The SB3 DQN's online Q-network (``policy.q_net.q_net``) as our weights file."""
    from lidarnav.learning.tagged_weights import save_tagged

    return save_tagged(path, FORMAT, model.policy.q_net.q_net.state_dict(), meta)


def load_qnet(path):
    """(Q-network in eval mode, meta); a file of another format or shape is refused, naming what differs."""
    from lidarnav.learning.tagged_weights import load_tagged

    p = Path(path)
    if p.is_dir():
        p = p / "decision.pt"
    sd, meta = load_tagged(p, FORMAT, "decision Q-network")
    for k in ("obs_dim", "n_actions", "hidden"):
        if k not in meta:
            raise CheckpointError(f"{p}: meta lacks {k!r}")
    net = _qnet(int(meta["obs_dim"]), tuple(meta["hidden"]), int(meta["n_actions"]))
    try:
        net.load_state_dict(sd)
    except RuntimeError as e:
        raise CheckpointError(
            f"{p}: tensors do not fit obs_dim {meta['obs_dim']}, hidden {meta['hidden']}: {e}") from None
    return net.eval(), meta


class QDecider:
    """``decider(features) -> behaviour``: argmax of the trained Q-network on the features vector."""

    def __init__(self, path) -> None:
        from lidarnav.learning.rl.decision_env import OBS_BOUND
        from lidarnav.navigation.behaviours import BEHAVIOURS, FEATURES_DIM

        self.net, self.meta = load_qnet(path)
        n = FEATURES_DIM
        if int(self.meta["obs_dim"]) != n or int(self.meta["n_actions"]) != len(BEHAVIOURS):
            raise CheckpointError(f"{path}: trained for {self.meta['obs_dim']} features / {self.meta['n_actions']} "
                                  f"actions, this decision layer has {n} / {len(BEHAVIOURS)}")
        self.bound = OBS_BOUND
        self.behaviours = BEHAVIOURS

    def __call__(self, features) -> str:
        import numpy as np
        import torch

        x = torch.from_numpy(np.clip(features.vector(), -self.bound, self.bound)[None])
        with torch.no_grad():
            return self.behaviours[int(self.net(x).argmax(dim=1)[0])]


def train_decision(out, timesteps: int = 3000, kinds=("street",), seed: int = 0, lidar3d: bool = True,
                   hidden=(64, 64), resume: bool = False, command: str = "", echo=print,
                   localization: str = "scan_matching", demos=None, pretrain_epochs: int = 200,
                   demo_weight: float = 1.0, margin: float = 0.8) -> dict:  # fmt: skip
    """Train (or, with ``resume``, continue from ``out/model.zip``) for ``timesteps`` decisions in all; with
    ``demos`` as DQfD (the module docstring)."""
    import torch
    from stable_baselines3 import DQN
    from stable_baselines3.common.callbacks import BaseCallback

    from lidarnav.fileio import atomic_write_text
    from lidarnav.learning.rl.decision_env import DecisionEnv

    torch.set_num_threads(1)
    if not (isinstance(timesteps, int) and timesteps >= 1):
        raise ConfigError(f"train decision: timesteps must be an integer >= 1, got {timesteps!r}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    zip_path = out / "model.zip"
    log_path = out / "log.csv"
    prov_path = out / "provenance.json"
    if resume and not zip_path.is_file():
        raise CheckpointError(f"--resume: {zip_path} does not exist (start the run without --resume)")
    if not resume and log_path.exists():
        raise CheckpointError(f"{out} already holds a run (log.csv); pass --resume or another --out")
    done_eps = 0
    if resume and prov_path.is_file():
        prov = json.loads(prov_path.read_text())
        done_eps = int(prov.get("episodes", 0))
    demo = _demo_arrays(list(demos)) if demos else None
    if resume and prov_path.is_file():
        was = json.loads(prov_path.read_text()).get("config", {}).get("demos")
        if (was or None) != (demo[2] if demo else None):
            raise CheckpointError(f"--resume: the run in {out} was trained with demonstrations {was}, not "
                                  f"{demo[2] if demo else None}: pass the same --demos")  # fmt: skip
    env = DecisionEnv(kinds=tuple(kinds), seed=seed, lidar3d=lidar3d, first_world=done_eps,
                      localization=localization)  # fmt: skip
    explore = ({"exploration_initial_eps": 0.1, "exploration_final_eps": 0.02} if demo else
               {"exploration_final_eps": 0.05})  # fmt: skip
    cfg = {"timesteps": timesteps, "kinds": list(kinds), "seed": seed, "lidar3d": lidar3d, "hidden": list(hidden),
           "localization": localization,
           "reward": env.reward_config.__dict__, "behaviour": {"decision_period": env.bconfig.decision_period},
           "dqn": {"learning_rate": 1e-3, "buffer_size": 50_000, "learning_starts": 200, "batch_size": 64,
                   "gamma": 0.97, "train_freq": 4, "target_update_interval": 250, "exploration_fraction": 0.3,
                   **explore},
           "demos": demo[2] if demo else None}  # fmt: skip
    if demo:
        cfg["dqfd"] = {"pretrain_epochs": pretrain_epochs, "demo_weight": demo_weight, "margin": margin,
                       "decisions": int(len(demo[0]))}  # fmt: skip
    cls = _demo_dqn() if demo else DQN
    if resume:
        try:  # our own run's SB3 file (it holds pickled objects: only a run this user made is continued)
            model = cls.load(zip_path, env=env, device="cpu")
        except (ValueError, KeyError) as e:
            raise CheckpointError(f"{zip_path}: cannot continue this run: {e}") from None
    else:
        model = cls("MlpPolicy", env, seed=seed, device="cpu", policy_kwargs={"net_arch": list(hidden)},
                    **cfg["dqn"])  # fmt: skip
    if demo:
        model.demo_x, model.demo_y = demo[0], demo[1]
        model.demo_weight, model.margin = float(demo_weight), float(margin)
        if not resume:
            cfg["dqfd"]["pretrain"] = pretrain_qnet(model.q_net, demo[0], demo[1], pretrain_epochs, margin, seed=seed)
            model.q_net_target.load_state_dict(model.q_net.state_dict())
            echo(f"pretrained on {len(demo[0])} demonstrated decisions: {cfg['dqfd']['pretrain']}")
        elif prov_path.is_file():
            cfg["dqfd"]["pretrain"] = json.loads(prov_path.read_text()).get("config", {}).get("dqfd", {}).get(
                "pretrain")
    t0 = time.perf_counter()
    state = {"episodes": done_eps, "ret": 0.0}

    class _Log(BaseCallback):
        def _on_step(self) -> bool:
            state["ret"] += float(self.locals["rewards"][0])
            if self.locals["dones"][0]:
                info = self.locals["infos"][0]
                row = {"episode": state["episodes"], "world_seed": info.get("world_seed"),
                       "return": round(state["ret"], 3), "success": int(bool(info.get("success"))),
                       "reason": info.get("reason", ""), "coverage": round(float(info.get("coverage", 0.0)), 4),
                       "env_steps": int(self.num_timesteps), "wall_s": round(time.perf_counter() - t0, 1)}  # fmt: skip
                new = not log_path.exists()
                with log_path.open("a", newline="") as fh:
                    w = csv.DictWriter(fh, fieldnames=list(row))
                    if new:
                        w.writeheader()
                    w.writerow(row)
                echo(f"mission {row['episode']}: world {row['world_seed']} return {row['return']} "
                     f"{'success' if row['success'] else row['reason']}, coverage {row['coverage']}")  # fmt: skip
                state["episodes"] += 1
                state["ret"] = 0.0
                checkpoint()  # after every mission: a run cut short resumes from here (replay buffer not kept)
            return True

    def checkpoint() -> dict:
        tmp = out / "model.tmp.zip"
        model.save(tmp)
        tmp.replace(zip_path)  # atomic: a kill mid-save leaves the last checkpoint
        meta = {"obs_dim": int(env.observation_space.shape[0]), "n_actions": int(env.action_space.n),
                "hidden": list(hidden), "env_steps": int(model.num_timesteps), "config": cfg}  # fmt: skip
        save_qnet(out / "decision.pt", model, meta)
        prov = {"command": command, "config": cfg, "seed": seed, "env_steps": int(model.num_timesteps),
                "episodes": state["episodes"], "worlds": "training seeds world_seed(seed, i, 'train') < 1e9",
                "wall_s": round(time.perf_counter() - t0, 1)}  # fmt: skip
        atomic_write_text(prov_path, json.dumps(prov, indent=2))
        return prov

    remaining = max(0, timesteps - int(model.num_timesteps))
    model.learn(total_timesteps=remaining, callback=_Log(), reset_num_timesteps=False)
    env.close()
    return checkpoint()
