"""``lidarnav train td3``: Stable-Baselines3's TD3 with the paper's networks on VecSim.

The run directory (``run_dir`` of the config) gets:

- ``config.yaml`` — the resolved config (what ``--resume`` continues);
- ``log.csv`` — one row every ``log_every`` env steps: ``env_steps, wall_s, episodes`` (so far),
  ``train_success, train_collision, train_timeout`` (episodes that ended since the last row, with exploration
  noise), ``val_success, val_collision, val_timeout, val_episodes`` (a deterministic run on the validation
  worlds, every ``val_every`` steps; empty otherwise), ``sigma`` (exploration noise), ``steps_per_s``;
- ``best.pt`` / ``last.pt`` — the actor alone (:mod:`lidarnav.learning.rl.weights`; best by validation success,
  then lower collision), ``checkpoint.zip`` + ``replay.pkl`` — the whole SB3 model and its replay buffer, for
  ``--resume``; ``tb/`` — TensorBoard scalars when ``tensorboard: true``.

Validation: ``val_episodes`` episodes in the validation pool (training-range seeds disjoint from the training
pool), every env running one episode with the deterministic actor, the same conditions as training (realism,
sensor noise; the true relative goal, as VecSim gives it). It selects ``best.pt``, so it is tuned-on data.
"""

from __future__ import annotations

import csv
import math
import time
from pathlib import Path

import numpy as np
from stable_baselines3.common.noise import NormalActionNoise, VectorizedActionNoise

from lidarnav.errors import CheckpointError, ConfigError
from lidarnav.learning.rl.config import TD3TrainConfig
from lidarnav.learning.rl.evaluate import run_episodes, summarise_rl

__all__ = ["CSV_FIELDS", "DecayingGaussianNoise", "train"]

CSV_FIELDS = (
    "env_steps", "wall_s", "episodes", "train_success", "train_collision", "train_timeout", "val_success",
    "val_collision", "val_timeout", "val_episodes", "sigma", "steps_per_s",
)  # fmt: skip


class DecayingGaussianNoise(VectorizedActionNoise):
    """Gaussian exploration noise for all envs, its std falling linearly from ``start`` to ``end`` over
    ``decay_steps`` env steps (SB3's VectorizedActionNoise interface; ``done`` steps already taken)."""

    def __init__(self, n_envs: int, start: float, end: float, decay_steps: int, seed: int, done: int = 0) -> None:
        super().__init__(NormalActionNoise(np.zeros(2), np.full(2, start)), n_envs)
        self.start, self.end, self.decay_steps = float(start), float(end), int(decay_steps)
        self.env_steps = int(done)
        self.rng = np.random.default_rng(seed + 104729)

    @property
    def sigma(self) -> float:
        if self.decay_steps <= 0:
            return self.end
        f = min(self.env_steps / self.decay_steps, 1.0)
        return self.start + f * (self.end - self.start)

    def __call__(self) -> np.ndarray:
        s = self.sigma
        self.env_steps += self.n_envs
        return self.rng.normal(0.0, s, (self.n_envs, 2))

    def reset(self, indices=None) -> None:
        pass


def _make_sim(cfg: TD3TrainConfig, n_envs: int, seed: int, **task_over):
    from lidarnav.sim.vecsim import VecSim

    task = cfg.task_config(**task_over)
    return VecSim(n_envs, task, seed=seed, realism=cfg.realism_config())


def _write_yaml(path: Path, d: dict) -> None:
    import yaml

    from lidarnav.fileio import atomic_write_text

    atomic_write_text(path, yaml.safe_dump(d, sort_keys=False))


def train(cfg: TD3TrainConfig, resume: bool = False, progress: bool = True, echo=print) -> dict:
    """Train (or continue) the run of ``cfg``; returns the last CSV row."""
    import torch
    from stable_baselines3 import TD3
    from stable_baselines3.common.callbacks import BaseCallback

    from lidarnav.learning.rl.buffer import DelayedRewardReplayBuffer
    from lidarnav.learning.rl.nets import PaperTD3Policy, actor_from_policy
    from lidarnav.learning.rl.vec_env import SB3VecSim
    from lidarnav.learning.rl.weights import save_actor

    torch.set_num_threads(cfg.threads)
    run = Path(cfg.run_dir)
    ckpt, rbuf, log_path = run / "checkpoint.zip", run / "replay.pkl", run / "log.csv"
    if resume and not ckpt.is_file():
        raise CheckpointError(f"--resume: {ckpt} does not exist (start the run without --resume)")
    if not resume and log_path.exists():
        raise CheckpointError(f"{run} already holds a run (log.csv); pass --resume or another run_dir")
    run.mkdir(parents=True, exist_ok=True)
    _write_yaml(run / "config.yaml", cfg.to_dict())
    env = SB3VecSim(_make_sim(cfg, cfg.n_envs, cfg.seed), seed=cfg.seed)
    val_sim = None
    if cfg.val_every > 0:
        val_sim = _make_sim(
            cfg, cfg.val_episodes, cfg.seed + 1, world_seed=cfg.val_world_seed, pool_size=cfg.val_pool_size
        )
    task = cfg.task_config()
    tb = str(run / "tb") if cfg.tensorboard else None
    if tb is not None:
        import importlib.util

        if importlib.util.find_spec("tensorboard") is None:
            raise ConfigError(
                "tensorboard: true needs the tensorboard package (pip install tensorboard); log.csv is written anyway"
            )
    if resume:
        try:
            model = TD3.load(ckpt, env=env, device="cpu", tensorboard_log=tb)
        except (ValueError, KeyError) as e:  # SB3: "Observation spaces do not match", a foreign zip
            raise CheckpointError(f"{ckpt}: cannot continue this run with the config's task: {e}") from None
        if rbuf.is_file():
            model.load_replay_buffer(rbuf)
        done0 = int(model.num_timesteps)
    else:
        model = TD3(
            PaperTD3Policy,
            env,
            learning_rate=cfg.learning_rate,
            buffer_size=cfg.buffer_size,
            learning_starts=cfg.learning_starts,
            batch_size=cfg.batch_size,
            tau=cfg.tau,
            gamma=cfg.gamma,
            train_freq=(cfg.train_freq, "step"),
            gradient_steps=cfg.gradient_steps,
            replay_buffer_class=DelayedRewardReplayBuffer,
            replay_buffer_kwargs={"window": cfg.delayed_reward_window},
            policy_delay=cfg.policy_delay,
            target_policy_noise=cfg.target_policy_noise,
            target_noise_clip=cfg.target_noise_clip,
            policy_kwargs={"net_arch": list(cfg.net_arch)},
            tensorboard_log=tb,
            seed=cfg.seed,
            device="cpu",
            verbose=0,
        )
        done0 = 0
    noise = DecayingGaussianNoise(cfg.n_envs, cfg.noise_start, cfg.noise_end, cfg.noise_decay_steps, cfg.seed, done0)
    model.action_noise = noise

    prev = _read_csv(log_path) if resume else []
    wall0 = float(prev[-1]["wall_s"]) if prev else 0.0
    episodes0 = int(prev[-1]["episodes"]) if prev else 0
    best = _best_of(prev)

    class Logger(BaseCallback):
        def _on_training_start(self) -> None:
            self.t0 = time.perf_counter()
            self.counts = {"goal": 0, "collision": 0, "timeout": 0}
            self.episodes = episodes0
            self.next_log = (self.num_timesteps // cfg.log_every + 1) * cfg.log_every
            self.next_val = (self.num_timesteps // cfg.val_every + 1) * cfg.val_every if cfg.val_every else None
            self.next_ckpt = (self.num_timesteps // cfg.checkpoint_every + 1) * cfg.checkpoint_every
            self.last_t, self.last_n = self.t0, self.num_timesteps
            self.bar = None
            if progress:
                from tqdm import tqdm

                self.bar = tqdm(total=cfg.total_steps, initial=self.num_timesteps, unit="step", desc="td3",
                                mininterval=2.0, dynamic_ncols=True)  # fmt: skip
            self.val = None

        def _on_step(self) -> bool:
            for info in self.locals.get("infos", ()):
                o = info.get("outcome")
                if o:
                    self.counts[o] += 1
                    self.episodes += 1
            n = self.num_timesteps
            if self.bar is not None:
                self.bar.update(n - self.bar.n)
            if self.next_val is not None and n >= self.next_val:
                self.next_val += cfg.val_every
                self._validate(n)
            if n >= self.next_log:
                self.next_log += cfg.log_every
                self._row(n)
            if n >= self.next_ckpt:
                self.next_ckpt += cfg.checkpoint_every
                self._checkpoint()
            return True

        def _validate(self, n: int) -> None:
            nonlocal best
            actor = actor_from_policy(model.policy)

            def act(o):
                with torch.inference_mode():
                    return actor(torch.as_tensor(o)).numpy().astype(np.float64)

            r = summarise_rl([run_episodes(act, val_sim, cfg.val_episodes, cfg.seed + 1)])
            self.val = r
            rec = {"env_steps": n, "val_success": r["success"], "val_collision": r["collision"],
                   "config": cfg.to_dict()}  # fmt: skip
            save_actor(run / "last.pt", actor, task, rec)
            key = (r["success"], -r["collision"])
            if best is None or key > best:
                best = key
                save_actor(run / "best.pt", actor, task, rec)

        def _row(self, n: int) -> None:
            now = time.perf_counter()
            tot = sum(self.counts.values())
            row = {
                "env_steps": n,
                "wall_s": round(wall0 + now - self.t0, 1),
                "episodes": self.episodes,
                **{f"train_{k if k != 'goal' else 'success'}": (round(v / tot, 4) if tot else "")
                   for k, v in self.counts.items()},
                "val_success": "", "val_collision": "", "val_timeout": "", "val_episodes": "",
                "sigma": round(noise.sigma, 4),
                "steps_per_s": round((n - self.last_n) / max(now - self.last_t, 1e-9), 1),
            }  # fmt: skip
            if self.val is not None:
                row.update({f"val_{k}": round(self.val[k], 4) for k in ("success", "collision", "timeout")})
                row["val_episodes"] = self.val["episodes"]
                self.val = None
                self.logger.record("val/success", row["val_success"])
            self.logger.record("train/success_rate", row["train_success"] or 0.0)
            _append_csv(log_path, row)
            self.counts = {"goal": 0, "collision": 0, "timeout": 0}
            self.last_t, self.last_n = now, n
            if self.bar is not None:
                self.bar.set_postfix(train=row["train_success"], val=row["val_success"], sps=row["steps_per_s"])
            else:
                echo(f"{n} steps {row['wall_s']} s train success {row['train_success']} val {row['val_success']}")

        def _checkpoint(self) -> None:
            model.save(run / "checkpoint.zip")
            model.save_replay_buffer(run / "replay.pkl")

        def _on_training_end(self) -> None:
            if self.bar is not None:
                self.bar.close()

    remaining = cfg.total_steps - done0
    cb = Logger()
    if remaining > 0:
        model.learn(remaining, callback=cb, reset_num_timesteps=not resume, tb_log_name="td3")
        cb._checkpoint()
    rows = _read_csv(log_path)
    return rows[-1] if rows else {}


def _append_csv(path: Path, row: dict) -> None:
    new = not path.exists()
    with path.open("a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CSV_FIELDS)
        if new:
            w.writeheader()
        w.writerow(row)


def _read_csv(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def _best_of(rows: list[dict]):
    best = None
    for r in rows:
        if r.get("val_success") not in (None, ""):
            key = (float(r["val_success"]), -float(r["val_collision"]))
            best = key if best is None or key > best else best
    return best if best is not None and not math.isnan(best[0]) else None
