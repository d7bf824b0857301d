"""The fixed-rate simulator: one robot in one Scene, its sensors, collision and goal events, and
the recorded trajectory.

Each ``step`` applies a (v, ω) command through the robot's limits, integrates the exact unicycle
arc over ``dt``, checks the footprint swept along the arc against the Scene (solids that occupy height
between ``collision_band``; :func:`lidarnav.sim.collision.first_contact`, no miss, false alarms only within
0.1 mm), and reads every sensor at the new time. A collision stops the robot at the contact pose: the last
collision-free pose of the arc, so the robot rests touching the obstacle, not inside it.

With a ``realism`` config (:mod:`lidarnav.sim.realism`) a step is integrated in substeps: the command acts
after its latency, the velocity follows it through the motor's first-order lag within the limits, the body
slips against the wheels, every substep arc is swept for collision; exteroceptive sensors are read at the
pose the robot had ``scan_delay`` ago. Without it (unit tests of geometry) motion is the ideal arc.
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
from lidarnav.sim.collision import SWEEP_TOL, first_contact
from lidarnav.sim.realism import CommandChannel, RealismConfig, episode_slip

CONTACT_TOL = SWEEP_TOL  # m: the rest pose after a contact is within this of the contact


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
        realism: RealismConfig | None = None,
        actuator=None,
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
        if realism is not None and not isinstance(realism, RealismConfig):
            raise ConfigError(f"realism must be a RealismConfig or None, got {type(realism).__name__}")
        self.realism = realism
        # an ActuatorFault (lidarnav.sim.faults) between the command and the motors, or None
        self.actuator = actuator
        self._hist: list[tuple] = []  # recent (t, x, y, theta, v, omega) for delayed sensor reads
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
        if self.realism is not None:
            # an explicit reset seed re-seeds the realism layer too (each run its own slip and latency draws)
            rs = seed + 7919 if seed is not None else (self.realism.seed if self.realism.seed is not None else 7919)
            self._rng = np.random.default_rng(rs)
            self._channel = CommandChannel(self.realism, self._rng)
            self.slip = episode_slip(self.realism, self._rng)
            self._wheel = (0.0, 0.0)
        self._hist = [(0.0, pose.x, pose.y, pose.theta, 0.0, 0.0)]
        self.collided = False
        self.events = []
        self._traj = []
        for i, s in enumerate(self.sensors.values()):
            s.reset(None if seed is None else seed + 1000 * i)
        self._log()
        return self.observe()

    def observe(self) -> dict:
        delayed = None
        out = {}
        for name, s in self.sensors.items():
            if s.exteroceptive and self.realism is not None and self.realism.scan_delay > 0:
                if delayed is None:
                    delayed = self.state_at(self.state.t - self.realism.scan_delay)
                out[name] = s.read(self.packed, 0, delayed)
            else:
                out[name] = s.read(self.packed, 0, self.state)
        return out

    def state_at(self, t: float) -> RobotState:
        """The robot's state at an earlier time ``t`` of this episode (linear between recorded substeps; the
        start state before the episode began)."""
        h = self._hist
        if not h or t >= h[-1][0]:
            return self.state
        if t <= h[0][0]:
            _, x, y, th, v, w = h[0]
            return RobotState(x, y, th, v, w, 0.0, 0.0, t)
        i = len(h) - 1
        while h[i - 1][0] > t:
            i -= 1
        a, b = h[i - 1], h[i]
        f = (t - a[0]) / max(b[0] - a[0], 1e-12)
        dth = (b[3] - a[3] + math.pi) % (2 * math.pi) - math.pi
        return RobotState(
            a[1] + f * (b[1] - a[1]),
            a[2] + f * (b[2] - a[2]),
            (a[3] + f * dth + math.pi) % (2 * math.pi) - math.pi,
            a[4] + f * (b[4] - a[4]),
            a[5] + f * (b[5] - a[5]),
            0.0,
            0.0,
            t,
        )

    def _keep(self, t, x, y, th, v, w) -> None:
        self._hist.append((t, x, y, th, v, w))
        if len(self._hist) > 400:
            del self._hist[:200]

    def step(self, command: Command | tuple[float, float]) -> StepResult:
        if not isinstance(command, Command):
            try:
                v, w = command
                v, w = float(v), float(w)
            except (TypeError, ValueError) as e:
                raise InvalidCommandError(f"command must be a Command or a (v, omega) pair, got {command!r}") from e
            command = Command(v, w)
        st = self.state
        if self.actuator is not None:
            command = self.actuator.apply(st.t, command, self.robot.wheel_base)
        contact = -1
        if self.collided:  # stays in contact until reset
            new = RobotState(st.x, st.y, st.theta, 0.0, 0.0, 0.0, 0.0, st.t + self.dt)
        elif self.realism is not None:
            new, contact = self._step_real(st, command)
        else:
            new = self.drive.step(st, command, self.dt)
            frac, prim = self._sweep(st.x, st.y, st.theta, new.v, new.omega, self.dt)
            if prim >= 0:
                x, y, th = integrate_arc(st.x, st.y, st.theta, new.v, new.omega, frac * self.dt)
                new = RobotState(x, y, th, 0.0, 0.0, -st.v / self.dt, -st.omega / self.dt, new.t)
                contact = prim
            self._keep(new.t, new.x, new.y, new.theta, new.v, new.omega)
        if contact >= 0:
            self.collided = True
            self.events.append(Event(new.t, "collision", {"solid": contact, "x": new.x, "y": new.y}))
        self.state = new
        reached = self.goal is not None and self.goal_distance() <= self.goal_tolerance
        if reached and not any(e.kind == "goal" for e in self.events):
            self.events.append(Event(new.t, "goal", {"distance": self.goal_distance()}))
        self._log()
        return StepResult(new.t, new, self.observe(), self.collided, reached, contact)

    def _sweep(self, x: float, y: float, th: float, v: float, w: float, dt: float) -> tuple[float, int]:
        """(fraction of the arc that is free, solid touched or -1) for the footprint swept along the arc."""
        if self._packed_version != self.scene._version:
            self.packed = packed_for(self.scene)
            self._packed_version = self.scene._version
        A = self.packed.arrays
        frac, prim = first_contact(A, 0, x, y, th, v, w, dt, self._fp, self.collision_band, SWEEP_TOL)
        return float(frac), (-1 if prim < 0 else int(A.p_solid[prim]))

    def _step_real(self, st: RobotState, command: Command) -> tuple[RobotState, int]:
        """One control step through the realism layer (latency, motor lag within limits, slip, substeps)."""
        c = self.realism
        n = max(1, int(round(self.dt / c.substep)))
        h = self.dt / n
        self._channel.send(st.t, command.v, command.omega)
        alpha = 1.0 - math.exp(-h / c.motor_tau) if c.motor_tau > 0 else 1.0
        k_v, k_w = self.slip
        x, y, th = st.x, st.y, st.theta
        vw, ww = self._wheel
        vb, wb = st.v, st.omega
        rng = self._rng
        t = st.t
        for _ in range(n):
            vc, wc = self._channel.active(t)
            r = self.robot
            vc = min(max(vc, r.min_v), r.max_v)
            wc = min(max(wc, -r.max_omega), r.max_omega)
            vn, wn = self.drive.limit(vw + alpha * (vc - vw), ww + alpha * (wc - ww), vw, ww, h)
            if c.slip_noise > 0:
                e = rng.normal(0.0, c.slip_noise, 2)
                vb, wb = vn * k_v * (1.0 + e[0]), wn * k_w * (1.0 + e[1])
            else:
                vb, wb = vn * k_v, wn * k_w
            frac, prim = self._sweep(x, y, th, vb, wb, h)
            if prim >= 0:
                x, y, th = integrate_arc(x, y, th, vb, wb, frac * h)
                self._wheel = (0.0, 0.0)
                t_end = st.t + self.dt
                self._keep(t + frac * h, x, y, th, 0.0, 0.0)
                return RobotState(x, y, th, 0.0, 0.0, -st.v / self.dt, -st.omega / self.dt, t_end, 0.0, 0.0), prim
            x, y, th = integrate_arc(x, y, th, vb, wb, h)
            vw, ww = vn, wn
            t += h
            self._keep(t, x, y, th, vb, wb)
        self._wheel = (vw, ww)
        t_end = st.t + self.dt
        return (
            RobotState(x, y, th, vb, wb, (vb - st.v) / self.dt, (wb - st.omega) / self.dt, t_end, vw, ww),
            -1,
        )

    def _log(self) -> None:
        if self.record:
            s = self.state
            self._traj.append((s.t, s.x, s.y, s.theta, s.v, s.omega))
