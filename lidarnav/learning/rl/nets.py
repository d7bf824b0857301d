"""The paper-003 networks (§4.2) — an actor and twin critics — as a Stable-Baselines3 TD3 policy.

Actor: the observation (21 laser bins + the polar waypoint) → FC(h1) + ReLU → FC(h2) + ReLU → FC(2) + tanh;
the two outputs a1, a2 in [-1, 1] are scaled by eq. 3 (``lidarnav.sim.task.action_to_twist``) to
v = v_max (a1 + 1) / 2 in [0, 0.5] m/s and ω = ω_max a2 in [-1, 1] rad/s. This is SB3's own TD3 actor with
``net_arch=[h1, h2]``.

Critic (each of the two): the state through FC(h1) + ReLU (the state layer), then two transformation layers,
one for the state features (FC(h1 → h2)) and one for the action (FC(2 → h2)); their sum goes through ReLU and
an output layer to a scalar Q. SB3 uses the minimum of the two target critics in the TD target (TD3's clipped
double Q). :class:`PaperCritic` replaces SB3's concatenating MLP critic by this one.

Sizes: the paper does not give them; the defaults 800 / 600 are those of the authors' reference code
(Cimurs et al.); ``net_arch`` sets others (smaller nets update faster on a CPU, see docs/BENCHMARKS.md).

:func:`actor_from_policy` copies the actor into :class:`~lidarnav.learning.rl.actor.ActorNet` (torch only), what
the ``td3`` controller runs and what is exported to TorchScript.
"""

from __future__ import annotations

import torch as th
from stable_baselines3.common.policies import ContinuousCritic
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.td3.policies import TD3Policy
from torch import nn

from lidarnav.learning.rl.actor import ActorNet

__all__ = ["ActorNet", "PaperCritic", "PaperQ", "PaperTD3Policy", "actor_from_policy"]


class PaperQ(nn.Module):
    """One critic of §4.2: relu(L_s(relu(L1 s)) + L_a a) → L_out."""

    def __init__(self, obs_dim: int, act_dim: int, h1: int, h2: int) -> None:
        super().__init__()
        self.state = nn.Linear(obs_dim, h1)
        self.state_t = nn.Linear(h1, h2)
        self.action_t = nn.Linear(act_dim, h2, bias=False)  # one bias for the sum (state_t's)
        self.out = nn.Linear(h2, 1)

    def forward(self, s: th.Tensor, a: th.Tensor) -> th.Tensor:
        z = th.relu(self.state(s))
        return self.out(th.relu(self.state_t(z) + self.action_t(a)))


class PaperCritic(ContinuousCritic):
    """SB3's ContinuousCritic interface (forward → tuple of Q, q1_forward) over ``n_critics`` :class:`PaperQ`."""

    def __init__(self, observation_space, action_space, net_arch, features_extractor, features_dim, **kw) -> None:
        super().__init__(observation_space, action_space, [], features_extractor, features_dim, **kw)
        if len(net_arch) != 2:
            raise ValueError(f"the paper critic has two hidden sizes, got net_arch {net_arch}")
        for idx in range(self.n_critics):
            delattr(self, f"qf{idx}")
        act_dim = get_action_dim(self.action_space)
        self.q_networks = []
        for idx in range(self.n_critics):
            q = PaperQ(features_dim, act_dim, int(net_arch[0]), int(net_arch[1]))
            self.add_module(f"qf{idx}", q)
            self.q_networks.append(q)

    def forward(self, obs: th.Tensor, actions: th.Tensor) -> tuple[th.Tensor, ...]:
        with th.set_grad_enabled(not self.share_features_extractor):
            features = self.extract_features(obs, self.features_extractor)
        return tuple(q(features, actions) for q in self.q_networks)

    def q1_forward(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        with th.no_grad():
            features = self.extract_features(obs, self.features_extractor)
        return self.q_networks[0](features, actions)


class PaperTD3Policy(TD3Policy):
    """SB3's TD3 policy with the paper's critics (the actor is SB3's: two FC + ReLU, tanh output)."""

    def make_critic(self, features_extractor=None) -> PaperCritic:
        kw = self._update_features_extractor(self.critic_kwargs, features_extractor)
        return PaperCritic(**kw).to(self.device)


def actor_from_policy(policy: TD3Policy) -> ActorNet:
    """A torch-only copy of an SB3 TD3 policy's actor (the same weights; SB3's ``mu`` has the same layout)."""
    lin = [m for m in policy.actor.mu if isinstance(m, nn.Linear)]
    if len(lin) != 3:
        raise ValueError(f"expected an actor of 3 linear layers, got {len(lin)}")
    net = ActorNet(lin[0].in_features, (lin[0].out_features, lin[1].out_features), lin[2].out_features)
    net.mu.load_state_dict({k: v.detach().cpu().clone() for k, v in policy.actor.mu.state_dict().items()})
    return net.eval()
