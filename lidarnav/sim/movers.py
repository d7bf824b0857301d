"""Scripted moving obstacles (walking people, forklifts) in a Scene (issue 22's dynamic set).

The simulator had only static worlds; this is the minimal extension: a :class:`Mover` is one solid of the scene
that walks a closed polyline of waypoints back and forth (ping-pong) at its speed; :class:`Movers` advances them
all before every simulator step (:meth:`Movers.attach` wraps ``Simulator.step`` / ``reset``), replacing the
solids in ``scene.solids`` with translated copies and bumping the scene's version so that the simulator repacks
it: the sensors see the new positions and the collision check judges against them. A mover **yields**: it does
not take a step that would bring its footprint within ``yield_distance`` of the robot's bounding circle (people
and forklift drivers stop for a robot; a robot standing still is never run over — a collision is the robot
driving into a mover). A mover held that way for ``turn_back_after`` seconds turns back along its path (a person
who meets a robot in an aisle does not wait for ever; without it the mover and a robot waiting for it both stand
until the robot gives up — ``None`` keeps that old behaviour). Seeded and deterministic: the same seed gives the
same motion for the same robot motion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.world.scene import Solid


@dataclass
class Mover:
    index: int  # the solid's index in scene.solids
    template: Solid  # the solid at path[0]
    path: np.ndarray  # (K, 2) waypoints, ping-pong
    speed: float  # m/s
    yield_distance: float = 0.4  # m between its footprint and the robot's bounding circle
    kind: str = "person"
    s: float = 0.0  # distance travelled along the ping-pong path
    radius: float = 0.3  # its bounding radius (for the yield check)
    turn_back_after: float | None = 3.0  # s held by the robot before it turns back (None: it waits for ever)
    direction: float = 1.0  # +1 forward along the ping-pong path, -1 back
    held: float = 0.0  # s it has been held so far

    def __post_init__(self) -> None:
        self.path = np.asarray(self.path, float).reshape(-1, 2)
        if len(self.path) < 2 or not np.isfinite(self.path).all():
            raise ConfigError(f"Mover {self.kind}: needs >= 2 finite waypoints")
        if not (math.isfinite(self.speed) and self.speed >= 0):
            raise ConfigError(f"Mover {self.kind}: speed must be >= 0, got {self.speed!r}")
        if self.turn_back_after is not None and not (math.isfinite(self.turn_back_after) and self.turn_back_after > 0):
            raise ConfigError(f"Mover {self.kind}: turn_back_after must be > 0 s or None, got {self.turn_back_after!r}")
        seg = np.hypot(*np.diff(self.path, axis=0).T)
        self._cum = np.concatenate([[0.0], np.cumsum(seg)])
        if self._cum[-1] <= 0:
            raise ConfigError(f"Mover {self.kind}: its waypoints do not span any distance")

    def position(self, s: float) -> tuple[float, float]:
        L = self._cum[-1]
        u = s % (2 * L)
        u = u if u <= L else 2 * L - u
        k = int(np.clip(np.searchsorted(self._cum, u, side="right") - 1, 0, len(self.path) - 2))
        f = (u - self._cum[k]) / max(self._cum[k + 1] - self._cum[k], 1e-12)
        p = self.path[k] + f * (self.path[k + 1] - self.path[k])
        return float(p[0]), float(p[1])

    def solid_at(self, s: float) -> Solid:
        x, y = self.position(s)
        x0, y0 = self.path[0]
        t = self.template
        dx, dy = x - x0, y - y0
        if t.kind == "circle":
            return Solid.circle(t.center[0] + dx, t.center[1] + dy, t.radius, t.z_min, t.z_max, t.material, t.name)
        return Solid.polygon(np.asarray(t.vertices) + np.array([dx, dy]), t.z_min, t.z_max, t.material, t.name)


class Movers:
    """``Movers(scene, movers)``; ``attach(sim)`` makes them move with the simulator's clock."""

    def __init__(self, scene, movers: list[Mover]) -> None:
        self.scene = scene
        self.movers = list(movers)
        self._s0 = [m.s for m in self.movers]
        self.robot_radius = 0.0
        self._robot_xy = (math.inf, math.inf)

    def reset(self) -> None:
        for m, s0 in zip(self.movers, self._s0, strict=True):
            m.s, m.direction, m.held = s0, 1.0, 0.0
            self.scene.solids[m.index] = m.solid_at(m.s)
        self.scene._version += 1

    def advance(self, dt: float, robot_xy: tuple[float, float]) -> None:
        """Move every mover by ``dt`` seconds unless that brings it within its yield distance of the robot (then
        it waits, and turns back once it has waited ``turn_back_after`` seconds)."""
        rx, ry = robot_xy
        changed = False
        for m in self.movers:
            s1 = m.s + m.direction * m.speed * dt
            x, y = m.position(s1)
            if math.hypot(x - rx, y - ry) < m.radius + self.robot_radius + m.yield_distance:
                m.held += dt
                if m.turn_back_after is not None and m.held >= m.turn_back_after - 1e-9:
                    m.direction, m.held = -m.direction, 0.0
                continue
            m.held = 0.0
            m.s = s1
            self.scene.solids[m.index] = m.solid_at(s1)
            changed = True
        if changed:
            self.scene._version += 1

    def attach(self, sim) -> None:
        """Wrap ``sim.step`` (advance first, by the simulator's dt, from the robot's true position) and ``sim.reset``
        (movers back to their start)."""
        self.robot_radius = float(sim.robot.bounding_radius)
        step, reset = sim.step, sim.reset

        def moving_step(command):
            st = sim.state
            self.advance(sim.dt, (st.x, st.y))
            return step(command)

        def moving_reset(*a, **kw):
            self.reset()
            return reset(*a, **kw)

        sim.step = moving_step
        sim.reset = moving_reset
