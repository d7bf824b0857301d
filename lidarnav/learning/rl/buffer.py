"""A replay buffer with the "delayed reward update window" of paper 003 §4.3.

The paper names the window (10 steps) but gives no formula. We follow the authors' earlier work (Cimurs et
al. 2021, "delayed attributed awards", ref. [3] of paper 003): when an episode ends in a terminal event (goal
or collision) with reward R_T, the rewards already stored for the ``n`` steps before it are updated,

    r_{T-i} <- r_{T-i} + R_T / (i + 1),   i = 1 .. n,

so the steps that led into a collision (or to the goal) carry part of its reward at once instead of through
n bootstrapped updates. A step-limit end (timeout) changes nothing. Only steps of the same episode of the same
env are touched (an episode shorter than n updates just its own steps). ``window = 0`` is the plain buffer.
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.buffers import ReplayBuffer

__all__ = ["DelayedRewardReplayBuffer"]


class DelayedRewardReplayBuffer(ReplayBuffer):
    def __init__(self, *args, window: int = 10, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        if self.optimize_memory_usage:
            raise ValueError("DelayedRewardReplayBuffer does not support optimize_memory_usage")
        self.window = int(window)
        self._ep_len = np.zeros(self.n_envs, np.int64)  # steps of each env's current episode stored so far

    def add(self, obs, next_obs, action, reward, done, infos) -> None:
        pos = self.pos
        super().add(obs, next_obs, action, reward, done, infos)
        self._ep_len += 1
        done = np.asarray(done, dtype=bool).reshape(-1)
        if not done.any():
            return
        for e in np.flatnonzero(done):
            truncated = bool(infos[e].get("TimeLimit.truncated", False)) if infos else False
            if self.window > 0 and not truncated:
                r_t = float(self.rewards[pos, e])
                back = min(self.window, int(self._ep_len[e]) - 1, self.buffer_size - 1)
                for i in range(1, back + 1):
                    self.rewards[(pos - i) % self.buffer_size, e] += r_t / (i + 1)
            self._ep_len[e] = 0
