"""Paper 001 eq. 17 around the four wheels of the omnidirectional (mecanum) base.

:class:`MecanumWheelPID` is :class:`lidarnav.planning.pid.WheelPIDController`'s loop for four wheels: the target
body twist (v_x, v_y, ω) becomes four wheel speeds through :class:`lidarnav.robot.MecanumModel`, each clipped to
the preset's ``max_wheel_speed``; one :class:`~lidarnav.planning.pid.PID` per wheel runs against the measured
wheel speeds; the wheel command is the target (feed-forward) plus the PID correction, clipped to the wheel limit;
:meth:`MecanumWheelPID.twist` is the body twist those commands give. A target the wheels cannot reach is scaled
down as a whole (the direction of travel is kept), as :class:`lidarnav.robot.OmniDrive` does.
"""

from __future__ import annotations

import math

import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.planning.pid import PID, WheelPIDConfig, wheel_gains
from lidarnav.robot import RobotConfig, mecanum_model, preset


class MecanumWheelPID:
    """``MecanumWheelPID(robot="mecanum", config=None, **gains)`` (gains as :class:`WheelPIDConfig`);
    ``update(target_twist, measured_wheels, dt) -> wheel commands (4,)`` (front-left, front-right, rear-left,
    rear-right, rad/s)."""

    def __init__(self, robot: RobotConfig | str = "mecanum", config: WheelPIDConfig | None = None, **params) -> None:
        self.robot = preset(robot) if isinstance(robot, str) else robot
        self.model = mecanum_model(self.robot)
        cfg = config if config is not None else WheelPIDConfig(**params)
        lim = cfg.max_wheel_speed or self.robot.max_wheel_speed
        if lim is None:
            raise ConfigError(f"robot {self.robot.name!r} needs max_wheel_speed for the mecanum wheel loop")
        self.config = cfg.replace(max_wheel_speed=float(lim))
        gains = wheel_gains(cfg, lim)
        self.pids = tuple(PID(gains) for _ in range(4))
        self.wheel_commands = np.zeros(4)

    def reset(self) -> None:
        for p in self.pids:
            p.reset()
        self.wheel_commands = np.zeros(4)

    def target_wheels(self, target_twist) -> np.ndarray:
        vx, vy, w = (float(a) for a in target_twist)
        if not all(math.isfinite(a) for a in (vx, vy, w)):
            return np.zeros(4)  # a bad target stops the wheels
        t = self.model.wheel_speeds(vx, vy, w)
        m = float(np.abs(t).max())
        lim = self.config.max_wheel_speed
        return t * (lim / m) if m > lim else t

    def update(self, target_twist, measured_wheels, dt: float) -> np.ndarray:
        meas = np.asarray(measured_wheels, dtype=float).ravel()
        if meas.shape != (4,):
            raise ConfigError(f"MecanumWheelPID needs four measured wheel speeds, got {measured_wheels!r}")
        lim = self.config.max_wheel_speed
        out = np.empty(4)
        for i, (pid, tgt) in enumerate(zip(self.pids, self.target_wheels(target_twist), strict=True)):
            u = pid.update(float(tgt), float(meas[i]), dt)
            out[i] = min(max(tgt + u if self.config.feedforward else u, -lim), lim)
        self.wheel_commands = out
        return out.copy()

    def twist(self, wheels=None) -> tuple[float, float, float]:
        """The body twist (v_x, v_y, ω) of the wheel speeds (default: the last commands)."""
        return self.model.twist(self.wheel_commands if wheels is None else wheels)
