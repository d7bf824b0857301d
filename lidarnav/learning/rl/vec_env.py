"""VecSim as a Stable-Baselines3 ``VecEnv`` (SB3 does not take gymnasium's VectorEnv).

All ``num_envs`` robots step in one numba call (:class:`~lidarnav.sim.vecsim.VecSim`, realism inside); an env
that ends (goal, collision, the 500-step limit) is reset in the same step with a new world from the pool and
a new start/goal, and SB3 gets its last observation in ``infos[i]["terminal_observation"]`` and
``infos[i]["TimeLimit.truncated"]`` for a step-limit end (so the TD target bootstraps there). Each info also
carries ``outcome`` ("goal" | "collision" | "timeout") at an episode's end, which the training log counts.

Obstacles are re-randomised every episode: each reset draws one world of the pool (``pool_size`` generated
worlds of the configured kinds, seeds ``world_seed + i``) at random, so consecutive episodes of an env run in
different obstacle layouts (with a pool of a few hundred, nearly every episode a different one).
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from lidarnav.sim.envs import ACTION_SPACE, observation_space
from lidarnav.sim.vecsim import VecSim

__all__ = ["SB3VecSim"]


class SB3VecSim(VecEnv):
    def __init__(self, sim: VecSim, seed: int = 0) -> None:
        self.sim = sim
        self._seed = int(seed)
        self._actions: np.ndarray | None = None
        self._reset_seed: int | None = self._seed
        super().__init__(sim.num_envs, observation_space(sim.config), ACTION_SPACE)

    def reset(self) -> np.ndarray:
        obs = self.sim.reset(self._reset_seed)
        self._reset_seed = None  # later resets continue the stream
        return obs

    def seed(self, seed: int | None = None):
        self._reset_seed = None if seed is None else int(seed)
        return [seed] * self.num_envs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, 2)

    def step_wait(self):
        obs, rew, term, trunc, inf = self.sim.step(self._actions)
        dones = term | trunc
        infos: list[dict] = [{} for _ in range(self.num_envs)]
        if dones.any():
            for j, i in enumerate(inf["final_index"]):
                i = int(i)
                outcome = "goal" if inf["goal_reached"][i] else "collision" if inf["collision"][i] else "timeout"
                infos[i] = {
                    "terminal_observation": inf["final_obs"][j],
                    "TimeLimit.truncated": bool(trunc[i]),
                    "outcome": outcome,
                }
        return obs, rew.astype(np.float32), dones, infos

    def close(self) -> None:
        pass

    def get_attr(self, attr_name, indices=None):
        return [getattr(self, attr_name, None)] * len(self._idx(indices))

    def set_attr(self, attr_name, value, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name, *args, indices=None, **kwargs):
        return [None] * len(self._idx(indices))

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * len(self._idx(indices))

    def _idx(self, indices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        return [indices] if isinstance(indices, int) else list(indices)
