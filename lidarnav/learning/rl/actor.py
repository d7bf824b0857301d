"""The TD3 actor alone (torch only, no Stable-Baselines3): what the ``td3`` controller runs and exports."""

from __future__ import annotations

import torch as th
from torch import nn

__all__ = ["ActorNet"]


class ActorNet(nn.Module):
    """The actor alone (torch only): obs (B, obs_dim) → (B, 2) in [-1, 1]."""

    def __init__(self, obs_dim: int, hidden: tuple[int, int] = (800, 600), act_dim: int = 2) -> None:
        super().__init__()
        h1, h2 = int(hidden[0]), int(hidden[1])
        self.obs_dim, self.hidden = int(obs_dim), (h1, h2)
        self.mu = nn.Sequential(
            nn.Linear(obs_dim, h1), nn.ReLU(), nn.Linear(h1, h2), nn.ReLU(), nn.Linear(h2, act_dim), nn.Tanh()
        )

    def forward(self, obs: th.Tensor) -> th.Tensor:
        return self.mu(obs)
