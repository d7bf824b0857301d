"""A Gymnasium environment whose step is one decision of paper 001's mission (§3.11; issue 20's DQN).

One episode = one mission of :class:`~lidarnav.navigation.behaviours.BehaviourNavigator` in a generated training
world (world seeds ``world_seed(seed, i, "train")`` < 10⁹: never an evaluation world) from its start to its goal,
the robot on its own map (planar scan, and the VLP-16 with ground segmentation when ``lidar3d``), its estimated
pose (``localization``: scan matching by default; ``lidar_odometry``, the VLP-16's, is what the street missions
use), realism layer. The action (``Discrete(3)``: ``normal``, ``search``, ``avoid``) holds until the next decision,
``decision_period`` s later; the observation is :meth:`DecisionFeatures.vector` — the robot's own view only.

The reward is the simulator's (training may use what the robot does not know; the policy does not see it), per
decision, with :class:`DecisionRewardConfig`'s weights:

    r = w_progress · (d_before - d_after)        true straight-line distance to the goal, m
      + w_coverage · (c_after - c_before)        the judge's coverage of the robot's map, fraction of the area
      - w_near · [true clearance < near]         at the decision's end
      - w_time                                   every decision
      + goal_bonus at a success, - collision_penalty at a collision (the episode ends: ``terminated``); the time
      limit or no progress after all recoveries end it ``truncated``.

The navigator runs in a worker thread that blocks at each decision until ``step`` hands it the action (only one of
the two threads runs at a time); ``close`` or a new ``reset`` stops a mission in flight.
"""

from __future__ import annotations

import math
import queue
import threading
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from lidarnav.errors import ConfigError

__all__ = ["DecisionEnv", "DecisionRewardConfig"]

OBS_BOUND = 10.0  # the features are scaled distances, cos / sin, speeds and fractions: far inside this


@dataclass(frozen=True)
class DecisionRewardConfig:
    w_progress: float = 1.0
    w_coverage: float = 20.0
    w_near: float = 1.0
    near: float = 0.3  # m
    w_time: float = 0.05
    goal_bonus: float = 10.0
    collision_penalty: float = 20.0

    def __post_init__(self) -> None:
        for k, v in self.__dict__.items():
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"DecisionRewardConfig.{k} must be a finite number >= 0, got {v!r}")


class _Stop(Exception):
    """Raised inside the navigator's thread to end a mission that the environment no longer wants."""


class DecisionEnv(gym.Env):
    """See the module docstring. ``kinds``: world kinds drawn in turn; ``seed``: the training collection seed."""

    metadata = {"render_modes": []}

    def __init__(self, kinds=("street",), seed: int = 0, lidar3d: bool = True, realism: bool = True,
                 robot: str = "p3dx", reward: DecisionRewardConfig | dict | None = None,
                 behaviour: dict | None = None, first_world: int = 0,
                 localization: str = "scan_matching") -> None:  # fmt: skip
        from lidarnav.navigation.behaviours import BEHAVIOURS, FEATURES_DIM, BehaviourConfig
        from lidarnav.world.generators import GENERATORS

        bad = [k for k in kinds if k not in GENERATORS]
        if bad or not kinds:
            raise ConfigError(f"DecisionEnv: unknown or no world kinds {bad or list(kinds)}")
        self.kinds = tuple(kinds)
        self.seed_ = int(seed)
        self.lidar3d, self.realism, self.robot_name = bool(lidar3d), bool(realism), robot
        if localization == "lidar_odometry" and not lidar3d:
            raise ConfigError("DecisionEnv: localization 'lidar_odometry' needs the VLP-16 (lidar3d)")
        self.localization = str(localization)
        self.reward_config = reward if isinstance(reward, DecisionRewardConfig) else DecisionRewardConfig(
            **(reward or {}))
        self.bconfig = BehaviourConfig(**(behaviour or {}))
        self.observation_space = gym.spaces.Box(-OBS_BOUND, OBS_BOUND, (FEATURES_DIM,), np.float32)
        self.action_space = gym.spaces.Discrete(len(BEHAVIOURS))
        self._behaviours = BEHAVIOURS
        self._world = int(first_world)
        self._thread: threading.Thread | None = None
        self._to_env: queue.Queue = queue.Queue()
        self._to_nav: queue.Queue = queue.Queue()
        self.nav = None
        self.world_seed: int | None = None

    # -- the navigator's side ---------------------------------------------------------------------
    def _decide(self, features):
        self._to_env.put(("decide", features))
        msg = self._to_nav.get()
        if msg is None:
            raise _Stop
        return self._behaviours[int(msg)]

    def _mission(self, start, goal) -> None:
        try:
            res = self.nav.run(start, goal)
        except _Stop:
            return
        except Exception as e:  # noqa: BLE001 - handed to the environment's thread, raised there
            self._to_env.put(("error", e))
            return
        self._to_env.put(("done", res))

    # -- the environment's side -------------------------------------------------------------------
    def _stop(self) -> None:
        if self._thread is not None and self._thread.is_alive():
            self._to_nav.put(None)
            self._thread.join(timeout=30.0)
        self._thread = None
        self._to_env, self._to_nav = queue.Queue(), queue.Queue()

    def _judge(self) -> tuple[float, float, float]:
        st = self.nav.sim.state
        d = math.hypot(self._goal.x - st.x, self._goal.y - st.y)
        cov = self._cov.coverage(self.nav.sensed) if self.nav.sensed is not None else 0.0
        return d, cov, float(self.nav.clearance_now())

    def _next(self):
        kind, payload = self._to_env.get()
        if kind == "error":
            raise payload
        return kind, payload

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        from lidarnav.learning.collect import world_seed
        from lidarnav.navigation.behaviours import BehaviourNavigator
        from lidarnav.navigation.frontier import CoverageRecorder
        from lidarnav.navigation.navigator import NavigatorConfig
        from lidarnav.planning.base import Goal
        from lidarnav.robot import preset
        from lidarnav.world.generators import generate

        self._stop()
        if seed is not None:  # a seeded reset replays world ``seed`` of the collection (Gymnasium's determinism)
            self._world = int(seed)
        i = self._world
        self._world += 1
        kind = self.kinds[i % len(self.kinds)]
        self.world_seed = world_seed(self.seed_, i, "train")
        scene = generate(kind, self.world_seed)
        robot = preset(self.robot_name)
        from lidarnav.eval.mrm import _time_limit

        extra = {"lidar3d": True, "ground_segmentation": True} if self.lidar3d else {}
        cfg = NavigatorConfig(controller="dwa", realism=self.realism, localization=self.localization,
                              time_limit=_time_limit(scene, robot), progress_timeout=30.0, **extra)  # fmt: skip
        self.nav = BehaviourNavigator(scene, robot, cfg, self.world_seed % (2**31), decider=self._decide,
                                      behaviour=self.bconfig)  # fmt: skip
        start = (*scene.start.center, scene.start_yaw or 0.0)
        self._goal = Goal(*scene.goal.center)
        self._cov = CoverageRecorder(scene, robot, start[:2])
        self._thread = threading.Thread(target=self._mission, args=(start, self._goal), daemon=True)
        self._thread.start()
        kind_msg, payload = self._next()
        if kind_msg != "decide":  # a mission that ended before its first decision (no path): an empty episode
            raise ConfigError(f"DecisionEnv: world {self.world_seed} ended before its first decision")
        self._before = self._judge()
        self._last = np.clip(payload.vector(), -OBS_BOUND, OBS_BOUND)
        return self._last, {"world_seed": self.world_seed, "kind": kind}

    def step(self, action):
        if self._thread is None:
            raise ConfigError("DecisionEnv.step before reset")
        rc = self.reward_config
        self._to_nav.put(int(action))
        kind, payload = self._next()
        d0, c0, _ = self._before
        d1, c1, clear = self._judge()
        r = rc.w_progress * (d0 - d1) + rc.w_coverage * (c1 - c0) - rc.w_time
        r -= rc.w_near * float(clear < rc.near)
        self._before = (d1, c1, clear)
        info = {"world_seed": self.world_seed, "coverage": c1}
        if kind == "decide":
            self._last = np.clip(payload.vector(), -OBS_BOUND, OBS_BOUND)
            return self._last, float(r), False, False, info
        res = payload
        self._thread = None
        info.update(success=bool(res.success), reason=res.reason)
        if res.success:
            r += rc.goal_bonus
        if res.collided:
            r -= rc.collision_penalty
        terminated = bool(res.success or res.collided)
        return self._last, float(r), terminated, not terminated, info  # the last view (a truncation bootstraps on it)

    def close(self) -> None:
        self._stop()
