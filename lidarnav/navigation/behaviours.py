"""Paper 001's three behaviours and the decision hook that switches them (§3.11; issue 20's decision layer).

Paper 001's decision network chooses, from the robot's position, velocity and 3D map, among "normal run",
"enhanced search" and "avoidance run" without saying what each does. Here each is a concrete setting of the
classic navigator (A* on the map it builds + DWA, estimated pose, realism layer), switched at every decision
(``decision_period`` s, at a re-plan):

- ``normal`` — plan to the goal through unknown space (the optimistic A* of the plain navigator), full speed;
- ``search`` — plan to the nearest frontier of the robot's map (:func:`~lidarnav.navigation.frontier.nearest_frontier`)
  while the map knows no way to the goal, at ``search_speed`` (the pan-tilt camera has time to look); with no
  reachable frontier, as ``normal``;
- ``avoid`` — plan to the goal, linear and angular speed capped at ``avoid_speed`` / ``avoid_omega`` (a careful
  pass near obstacles or people; the collision monitor, when on, still judges every command).

A *decider* is any callable ``decider(features) -> behaviour`` (a name of :data:`BEHAVIOURS`), called with the
:class:`DecisionFeatures` the robot can compute from its own sensors and map — never the true world.
:func:`oracle_label` is the labeller that the decision accuracy is measured against: it looks at the true world
(the judge's view), so it labels, it does not drive a robot (a run with it as decider is a privileged upper bound).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.navigation.frontier import FrontierConfig, _goal_known_reachable, known_distances, nearest_frontier
from lidarnav.navigation.navigator import Navigator
from lidarnav.robot import Command

__all__ = ["BEHAVIOURS", "FEATURES_DIM", "BehaviourConfig", "BehaviourNavigator", "DecisionFeatures",
           "decision_features", "oracle_label"]

BEHAVIOURS = ("normal", "search", "avoid")
SECTORS = 8
FEATURES_DIM = 8 + 2 * SECTORS + len(BEHAVIOURS)  # DecisionFeatures.vector's length


@dataclass(frozen=True)
class BehaviourConfig:
    decision_period: float = 2.0  # s between decisions (rounded up to the navigator's re-plan period)
    search_speed: float = 0.6  # fraction of the robot's top speed while searching
    avoid_speed: float = 0.25  # m/s
    avoid_omega: float = 0.6  # rad/s
    window: float = 5.0  # m: the local map window the features describe
    frontier: FrontierConfig = field(default_factory=FrontierConfig)
    oracle_clearance: float = 0.3  # m: the oracle labels "avoid" when the true clearance is below this

    def __post_init__(self) -> None:
        for name in ("decision_period", "avoid_speed", "avoid_omega", "window", "oracle_clearance"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"BehaviourConfig.{name} must be a finite number > 0, got {v!r}")
        if not (0 < self.search_speed <= 1):
            raise ConfigError(f"BehaviourConfig.search_speed must be in (0, 1], got {self.search_speed!r}")
        if isinstance(self.frontier, dict):
            object.__setattr__(self, "frontier", FrontierConfig(**self.frontier))


@dataclass(frozen=True)
class DecisionFeatures:
    """What the robot knows at a decision: ``t``; goal distance (m) and bearing (rad, robot frame) from its pose
    estimate; measured ``v``, ``omega``; ``scan_min`` the nearest return of its last scan (m, inf if none);
    per sector of the ``window`` around it (8, counter-clockwise from its heading) the occupied and unknown
    fractions of its map; whether the map knows a way to the goal, and the nearest frontier's distance (m, inf
    if none); ``behaviour`` the one in force."""

    t: float
    goal_distance: float
    goal_bearing: float
    v: float
    omega: float
    scan_min: float
    occupied: tuple[float, ...]
    unknown: tuple[float, ...]
    goal_known: bool
    frontier_distance: float
    behaviour: str

    def vector(self, max_range: float = 10.0) -> np.ndarray:
        """The features as a float32 vector for a network (distances clipped at ``max_range`` and scaled)."""
        clip = lambda d: min(float(d), max_range) / max_range  # noqa: E731
        head = [clip(self.goal_distance), math.cos(self.goal_bearing), math.sin(self.goal_bearing), self.v,
                self.omega, clip(self.scan_min), float(self.goal_known), clip(self.frontier_distance)]
        onehot = [float(self.behaviour == b) for b in BEHAVIOURS]
        return np.asarray(head + list(self.occupied) + list(self.unknown) + onehot, dtype=np.float32)


class _Capped:
    """The local controller with a speed cap (v and ω scaled together: the arc stays the same)."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.v_cap = math.inf
        self.w_cap = math.inf

    def reset(self) -> None:
        self.inner.reset()

    def act(self, obs, goal) -> Command:
        cmd = self.inner.act(obs, goal)
        v, w = float(cmd.v), float(cmd.omega)
        s = 1.0
        if abs(v) > self.v_cap:
            s = min(s, self.v_cap / abs(v))
        if abs(w) > self.w_cap:
            s = min(s, self.w_cap / abs(w))
        return cmd if s >= 1.0 else Command(v * s, w * s)

    def __getattr__(self, name):
        return getattr(self.inner, name)


class BehaviourNavigator(Navigator):
    """The navigator whose behaviour a ``decider`` switches (module docstring). ``decisions``: (t, behaviour,
    features) of every decision; the first decision is made at the start."""

    def __init__(self, *a, decider=None, behaviour: BehaviourConfig | dict | None = None, **kw) -> None:
        super().__init__(*a, **kw)
        if self.config.map != "sensed":
            raise ConfigError("BehaviourNavigator decides on the map it builds: NavigatorConfig.map must be 'sensed'")
        self.bconfig = behaviour if isinstance(behaviour, BehaviourConfig) else BehaviourConfig(**(behaviour or {}))
        self.decider = decider if decider is not None else (lambda f: "normal")
        self.controller = _Capped(self.controller)
        self.behaviour = "normal"
        self.decisions: list[tuple[float, str, DecisionFeatures]] = []
        self._next_decision = 0.0
        self._last_obs: dict = {}  # the latest observation (its odometry reading gives the measured twist)
        reset, step = self.sim.reset, self.sim.step

        def reset_and_keep(*a, **kw):
            self._last_obs = reset(*a, **kw)
            return self._last_obs

        def step_and_keep(cmd):
            out = step(cmd)
            self._last_obs = out.observation
            return out

        self.sim.reset, self.sim.step = reset_and_keep, step_and_keep

    def run(self, start, goal, frames=None, frame_every: int = 5):
        self.behaviour = "normal"
        self.decisions = []
        self._next_decision = 0.0
        self._target = None
        return super().run(start, goal, frames, frame_every)

    def features(self, goal, dist=None) -> DecisionFeatures:
        """The robot's view at this moment (pose estimate, wheels, last scan, its own map)."""
        return decision_features(self, goal, self.bconfig, self.behaviour, self._last_obs, dist)

    def plan(self, start_xy, goal):
        t = float(self.sim.state.t)
        cm = self._current_costmap()
        # start_xy is the pose estimate (the navigator plans from it): one distance field for the features, the
        # goal check and the frontier, computed only when one of them is needed
        dist = None
        if t >= self._next_decision - 1e-9:
            dist = known_distances(cm, start_xy)
            f = self.features(goal, dist)
            b = self.decider(f)
            if b not in BEHAVIOURS:
                raise ConfigError(f"decider returned {b!r}; behaviours are {BEHAVIOURS}")
            self.behaviour = b
            self.decisions.append((round(t, 2), b, f))
            self._next_decision = t + self.bconfig.decision_period
            self._apply(b)
        target = (goal.x, goal.y)
        if self.behaviour == "search" and dist is None:
            dist = known_distances(cm, start_xy)
        if self.behaviour == "search" and not _goal_known_reachable(cm, start_xy, target, dist):
            fr = nearest_frontier(cm, start_xy, self.bconfig.frontier, keep=self._target, dist=dist)
            if fr is not None:
                target = (fr[0], fr[1])
        self._target = target if target != (goal.x, goal.y) else None
        res = self.planner.plan(cm, start_xy, target)
        if not res.success and target != (goal.x, goal.y):
            res = self.planner.plan(cm, start_xy, (goal.x, goal.y))
        return res

    def _apply(self, b: str) -> None:
        c = self.bconfig
        top = self._max_speed()
        if b == "normal":
            self.controller.v_cap, self.controller.w_cap = math.inf, math.inf
        elif b == "search":
            self.controller.v_cap, self.controller.w_cap = c.search_speed * top, math.inf
        else:
            self.controller.v_cap, self.controller.w_cap = c.avoid_speed, c.avoid_omega


def decision_features(nav: Navigator, goal, config: BehaviourConfig, behaviour: str = "normal",
                      obs: dict | None = None, dist=None) -> DecisionFeatures:
    """:class:`DecisionFeatures` of any navigator with a sensed map; ``obs`` the latest observation (its
    odometry reading gives the measured twist); ``dist``: :func:`~lidarnav.navigation.frontier.known_distances`
    from the pose estimate, when the caller has it."""
    x, y, th = (float(v) for v in nav.pose_estimate())
    v, w = nav._measured_twist(obs or {}) if obs else (0.0, 0.0)
    dx, dy = goal.x - x, goal.y - y
    bearing = (math.atan2(dy, dx) - th + math.pi) % (2 * math.pi) - math.pi
    r = np.asarray(getattr(nav._last_scan, "ranges", []), dtype=np.float64)
    r = r[np.isfinite(r) & (r > 0)]
    cm = nav._current_costmap()
    occ, unk = _sectors(cm, x, y, th, config.window)
    dist = known_distances(cm, (x, y)) if dist is None else dist
    f = nearest_frontier(cm, (x, y), config.frontier, dist=dist)
    return DecisionFeatures(
        t=round(float(nav.sim.state.t), 3), goal_distance=math.hypot(dx, dy), goal_bearing=bearing, v=v, omega=w,
        scan_min=float(r.min()) if r.size else math.inf, occupied=occ, unknown=unk,
        goal_known=_goal_known_reachable(cm, (x, y), (goal.x, goal.y), dist),
        frontier_distance=f[2] if f is not None else math.inf, behaviour=behaviour)


def _sectors(cm, x, y, th, win) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Occupied (254) and unknown (255) fractions of the costmap's cells within ``win`` m, per heading sector."""
    res = float(cm.resolution)
    ox, oy = (float(v) for v in cm.origin)
    cost = np.asarray(cm.cost)
    h, w = cost.shape
    j0, j1 = max(0, int((x - win - ox) / res)), min(w, int((x + win - ox) / res) + 1)
    i0, i1 = max(0, int((y - win - oy) / res)), min(h, int((y + win - oy) / res) + 1)
    occ, unk = [0.0] * SECTORS, [1.0] * SECTORS  # outside the map: unknown
    if j1 <= j0 or i1 <= i0:
        return tuple(occ), tuple(unk)
    jj, ii = np.meshgrid(np.arange(j0, j1), np.arange(i0, i1))
    cx, cy = cm.cell_to_world(jj, ii)
    cx, cy = cx - x, cy - y
    inside = cx * cx + cy * cy <= win * win
    ang = (np.arctan2(cy, cx) - th) % (2 * math.pi)
    sec = np.minimum((ang / (2 * math.pi / SECTORS)).astype(np.int64), SECTORS - 1)
    c = cost[i0:i1, j0:j1]
    for k in range(SECTORS):
        m = inside & (sec == k)
        if m.any():
            occ[k] = round(float(np.mean(c[m] == 254)), 4)
            unk[k] = round(float(np.mean(c[m] == 255)), 4)
    return tuple(occ), tuple(unk)


def oracle_label(nav: Navigator, features: DecisionFeatures, config: BehaviourConfig | None = None) -> str:
    """The labeller (judge's view): ``avoid`` when the robot's true footprint is within ``oracle_clearance`` of
    a true obstacle; else ``search`` when its map knows no way to the goal yet and a frontier is reachable; else
    ``normal``."""
    c = config or BehaviourConfig()
    if nav.clearance_now() < c.oracle_clearance:
        return "avoid"
    if not features.goal_known and math.isfinite(features.frontier_distance):
        return "search"
    return "normal"
