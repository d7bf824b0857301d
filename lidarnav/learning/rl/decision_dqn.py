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
"""

from __future__ import annotations

import csv
import json
import time
from pathlib import Path

from lidarnav.errors import CheckpointError, ConfigError

__all__ = ["FORMAT", "QDecider", "load_qnet", "train_decision"]

FORMAT = "lidarnav-decision-qnet"


def _qnet(n_in: int, hidden: tuple[int, ...], n_out: int):
    import torch.nn as nn

    layers, last = [], n_in
    for h in hidden:
        layers += [nn.Linear(last, int(h)), nn.ReLU()]
        last = int(h)
    layers.append(nn.Linear(last, n_out))
    return nn.Sequential(*layers)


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
                   hidden=(64, 64), resume: bool = False, command: str = "", echo=print) -> dict:  # fmt: skip
    """Train (or, with ``resume``, continue from ``out/model.zip``) for ``timesteps`` decisions in all."""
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
    env = DecisionEnv(kinds=tuple(kinds), seed=seed, lidar3d=lidar3d, first_world=done_eps)
    cfg = {"timesteps": timesteps, "kinds": list(kinds), "seed": seed, "lidar3d": lidar3d, "hidden": list(hidden),
           "reward": env.reward_config.__dict__, "behaviour": {"decision_period": env.bconfig.decision_period},
           "dqn": {"learning_rate": 1e-3, "buffer_size": 50_000, "learning_starts": 200, "batch_size": 64,
                   "gamma": 0.97, "train_freq": 4, "target_update_interval": 250, "exploration_fraction": 0.3,
                   "exploration_final_eps": 0.05}}  # fmt: skip
    if resume:
        try:  # our own run's SB3 file (it holds pickled objects: only a run this user made is continued)
            model = DQN.load(zip_path, env=env, device="cpu")
        except (ValueError, KeyError) as e:
            raise CheckpointError(f"{zip_path}: cannot continue this run: {e}") from None
    else:
        model = DQN("MlpPolicy", env, seed=seed, device="cpu", policy_kwargs={"net_arch": list(hidden)},
                    **cfg["dqn"])  # fmt: skip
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
