"""The fixed-rate simulator: one robot in one Scene, its sensors, collision and goal events, and
the recorded trajectory.

Each ``step`` applies a (v, ω) command through the robot's limits, integrates the exact unicycle
arc over ``dt``, checks the footprint against the Scene (solids that occupy height between
``collision_band``), and reads every sensor at the new time. A collision stops the robot at the
contact pose: the step is bisected along its arc to the last collision-free fraction, so the
robot rests touching the obstacle, not inside it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from lidarnav.errors import ConfigError, InvalidCommandError, SpawnError
from lidarnav.geometry import Pose2
from lidarnav.robot import Command, DiffDrive, RobotConfig, RobotState, integrate_arc
from lidarnav.sensors.base import Sensor
from lidarnav.sensors.raycast import footprint_hit, packed_for

CONTACT_TOL = 1e-4  # m: bisection stops when the free/colliding poses are this close


@dataclass
class StepResult:
    t: float
    state: RobotState
    observation: dict
    collided: bool
    reached_goal: bool
    contact_solid: int = -1  # index of the solid touched, -1 if none

    @property
    def done(self) -> bool:
        return self.collided or self.reached_goal


@dataclass
class Event:
    t: float
    kind: str  # "collision" | "goal"
    info: dict = field(default_factory=dict)


class Simulator:
    """``Simulator(scene, robot, sensors, dt)``; ``reset(pose, goal)``, then ``step(command)``."""

    def __init__(
        self,
        scene,
        robot: RobotConfig | str = "p3dx",
        sensors: dict[str, Sensor] | None = None,
        dt: float = 0.1,
        goal_tolerance: float = 0.3,
        collision_band: tuple[float, float] | None = None,
        record: bool = True,
    ) -> None:
        if not (dt > 0 and math.isfinite(dt)):
            raise ConfigError(f"dt must be > 0, got {dt}")
        self.scene = scene
        self.drive = DiffDrive(robot)
        self.robot = self.drive.config
        self.sensors: dict[str, Sensor] = dict(sensors or {})
        self.dt = float(dt)
        self.goal_tolerance = float(goal_tolerance)
        self.collision_band = collision_band or (scene.ground_z + 0.02, scene.ground_z + self.robot.height)
        self.record = record
        self.state = RobotState()
        self.goal: tuple[float, float] | None = None
        self.events: list[Event] = []
        self._traj: list[tuple] = []
        self.collided = False
        self.packed = packed_for(scene)
        self._packed_version = scene._version
        r = self.robot
        self._fp = (0, r.radius, 0.0, 0.0) if r.footprint == "circle" else (1, 0.0, 0.5 * r.length, 0.5 * r.width)

    # -- queries ------------------------------------------------------------------------------
    def collides(self, x: float, y: float, theta: float, margin: float = 0.0) -> int:
        """Index of the solid the footprint at (x, y, theta) touches, or -1."""
        if self._packed_version != self.scene._version:
            self.packed = packed_for(self.scene)
            self._packed_version = self.scene._version
        A = self.packed.arrays
        kind, rad, hl, hw = self._fp
        p = footprint_hit(A, 0, x, y, theta, kind, rad, hl, hw, self.collision_band[0], self.collision_band[1], margin)
        return -1 if p < 0 else int(A.p_solid[p])

    @property
    def pose(self) -> Pose2:
        return Pose2(self.state.x, self.state.y, self.state.theta)

    @property
    def trajectory(self) -> np.ndarray:
        """(N, 6) rows [t, x, y, theta, v, omega] of every state since reset."""
        return np.array(self._traj, dtype=float).reshape(-1, 6)

    def goal_distance(self) -> float:
        if self.goal is None:
            return math.inf
        return math.hypot(self.goal[0] - self.state.x, self.goal[1] - self.state.y)

    # -- episode ------------------------------------------------------------------------------
    def reset(
        self, pose: Pose2 | tuple | None = None, goal: tuple[float, float] | None = None, seed: int | None = None
    ) -> dict:
        sc = self.scene
        if pose is None:
            if sc.start is None:
                raise SpawnError("no start pose given and the scene has no start region")
            x, y = sc.start.center
            pose = Pose2(x, y, sc.start_yaw or 0.0)
        elif not isinstance(pose, Pose2):
            try:
                pose = Pose2(*pose)
            except (TypeError, ValueError) as e:
                raise SpawnError(f"start pose must be 3 finite numbers (x, y, theta), got {pose!r}") from e
        if goal is None and sc.goal is not None:
            goal = sc.goal.center
        x0, y0, x1, y1 = sc.bounds
        if not (x0 <= pose.x <= x1 and y0 <= pose.y <= y1):
            raise SpawnError(f"start pose ({pose.x:.3f}, {pose.y:.3f}) lies outside the scene bounds {sc.bounds}")
        hit = self.collides(pose.x, pose.y, pose.theta)
        if hit >= 0:
            s = sc.solids[hit]
            raise SpawnError(
                f"robot spawned at ({pose.x:.3f}, {pose.y:.3f}) overlaps solid {hit} "
                f"({s.name or s.kind}, material {s.material})"
            )
        if goal is not None:
            goal = (float(goal[0]), float(goal[1]))
            if not all(math.isfinite(g) for g in goal):
                raise ConfigError(f"goal must be finite, got {goal}")
        self.goal = goal
        self.state = RobotState(pose.x, pose.y, pose.theta)
        self.collided = False
        self.events = []
        self._traj = []
        for i, s in enumerate(self.sensors.values()):
            s.reset(None if seed is None else seed + 1000 * i)
        self._log()
        return self.observe()

    def observe(self) -> dict:
        return {name: s.read(self.packed, 0, self.state) for name, s in self.sensors.items()}

    def step(self, command: Command | tuple[float, float]) -> StepResult:
        if not isinstance(command, Command):
            try:
                v, w = command
                v, w = float(v), float(w)
            except (TypeError, ValueError) as e:
                raise InvalidCommandError(f"command must be a Command or a (v, omega) pair, got {command!r}") from e
            command = Command(v, w)
        st = self.state
        contact = -1
        if self.collided:  # stays in contact until reset
            new = RobotState(st.x, st.y, st.theta, 0.0, 0.0, 0.0, 0.0, st.t + self.dt)
        else:
            new = self.drive.step(st, command, self.dt)
            contact = self.collides(new.x, new.y, new.theta)
            if contact >= 0:
                new = self._contact(st, new)
                self.collided = True
                self.events.append(Event(new.t, "collision", {"solid": contact, "x": new.x, "y": new.y}))
        self.state = new
        reached = self.goal is not None and self.goal_distance() <= self.goal_tolerance
        if reached and not any(e.kind == "goal" for e in self.events):
            self.events.append(Event(new.t, "goal", {"distance": self.goal_distance()}))
        self._log()
        return StepResult(new.t, new, self.observe(), self.collided, reached, contact)

    def _contact(self, st: RobotState, new: RobotState) -> RobotState:
        """Bisect the step's arc for the last free pose (within CONTACT_TOL of the contact)."""
        lo, hi = 0.0, 1.0
        v, w = new.v, new.omega
        step_len = abs(v) * self.dt + self.robot.bounding_radius * abs(w) * self.dt
        while (hi - lo) * max(step_len, 1e-9) > CONTACT_TOL:
            mid = 0.5 * (lo + hi)
            x, y, th = integrate_arc(st.x, st.y, st.theta, v, w, mid * self.dt)
            if self.collides(x, y, th) >= 0:
                hi = mid
            else:
                lo = mid
        x, y, th = integrate_arc(st.x, st.y, st.theta, v, w, lo * self.dt)
        return RobotState(x, y, th, 0.0, 0.0, -st.v / self.dt, -st.omega / self.dt, new.t)

    def _log(self) -> None:
        if self.record:
            s = self.state
            self._traj.append((s.t, s.x, s.y, s.theta, s.v, s.omega))
