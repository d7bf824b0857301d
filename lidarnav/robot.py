"""Differential-drive (unicycle) kinematics with velocity and acceleration limits, wheel speeds,
footprints and robot presets (Pioneer P3-DX, Clearpath Jackal, TurtleBot3-like).

Wheel speeds (rad/s) relate to the body twist by v = r/2 (w_r + w_l), ω = r/L (w_r − w_l).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from typing import Literal

import numpy as np

from lidarnav.errors import ConfigError, InvalidCommandError


@dataclass(frozen=True)
class Command:
    """A body velocity command: v (m/s, forward) and omega (rad/s, counter-clockwise)."""

    v: float
    omega: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.v) and math.isfinite(self.omega)):
            raise InvalidCommandError(f"command must be finite, got v={self.v!r}, omega={self.omega!r}")


@dataclass(frozen=True)
class RobotConfig:
    name: str = "generic"
    wheel_radius: float = 0.1
    wheel_base: float = 0.4  # L: distance between the wheels
    max_v: float = 1.0
    min_v: float = -0.5
    max_omega: float = 2.0
    max_acc: float = 1.5  # m/s²
    max_alpha: float = 3.0  # rad/s²
    max_wheel_speed: float | None = None  # rad/s; None = no wheel limit beyond max_v / max_omega
    footprint: Literal["circle", "rect"] = "circle"
    radius: float = 0.25
    length: float = 0.5
    width: float = 0.4
    height: float = 0.5
    lidar_mount: tuple[float, float, float] = (0.0, 0.0, 0.3)  # x, y, z of the default LiDAR on the base
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        for f in ("wheel_radius", "wheel_base", "max_v", "max_omega", "max_acc", "max_alpha", "height"):
            v = getattr(self, f)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"RobotConfig.{f} must be > 0, got {v!r}")
        if self.min_v > 0 or self.min_v > self.max_v:
            raise ConfigError(f"RobotConfig.min_v must be <= 0 and <= max_v, got {self.min_v}")
        if self.footprint not in ("circle", "rect"):
            raise ConfigError(f"RobotConfig.footprint must be 'circle' or 'rect', got {self.footprint!r}")
        if self.footprint == "circle" and not self.radius > 0:
            raise ConfigError("RobotConfig.radius must be > 0")
        if self.footprint == "rect" and not (self.length > 0 and self.width > 0):
            raise ConfigError("RobotConfig.length and width must be > 0")

    @property
    def bounding_radius(self) -> float:
        return self.radius if self.footprint == "circle" else 0.5 * math.hypot(self.length, self.width)

    @property
    def inscribed_radius(self) -> float:
        return self.radius if self.footprint == "circle" else 0.5 * min(self.length, self.width)

    def wheel_speeds(self, v: float, omega: float) -> tuple[float, float]:
        """(w_l, w_r) in rad/s for a body twist."""
        r, L = self.wheel_radius, self.wheel_base
        return ((v - 0.5 * L * omega) / r, (v + 0.5 * L * omega) / r)

    def twist_from_wheels(self, w_l: float, w_r: float) -> tuple[float, float]:
        r, L = self.wheel_radius, self.wheel_base
        return (0.5 * r * (w_r + w_l), r / L * (w_r - w_l))

    def to_dict(self) -> dict:
        return asdict(self)

    def with_(self, **kw) -> RobotConfig:
        return replace(self, **kw)


PRESETS: dict[str, RobotConfig] = {
    # Pioneer P3-DX (paper 000): 195 mm wheels, 381 mm track, ~0.45 m long x 0.38 m wide.
    "p3dx": RobotConfig(
        "p3dx",
        wheel_radius=0.0975,
        wheel_base=0.381,
        max_v=1.2,
        min_v=-0.3,
        max_omega=2.6,
        max_acc=1.0,
        max_alpha=2.5,
        footprint="circle",
        radius=0.26,
        length=0.455,
        width=0.381,
        height=0.5,
        lidar_mount=(0.0, 0.0, 0.6),
    ),
    # Clearpath Jackal (BARN): 0.508 x 0.430 m, 2.0 m/s; Hokuyo UST-10LX at (-0.065, 0, 0.01) above the base top.
    "jackal": RobotConfig(
        "jackal",
        wheel_radius=0.098,
        wheel_base=0.37559,
        max_v=2.0,
        min_v=-2.0,
        max_omega=4.0,
        max_acc=2.0,
        max_alpha=4.0,
        footprint="rect",
        radius=0.33,
        length=0.508,
        width=0.430,
        height=0.25,
        lidar_mount=(-0.065, 0.0, 0.2),
    ),
    # TurtleBot3 Burger-like: 33 mm wheels, 160 mm track, 0.22 m/s, 2.84 rad/s.
    "turtlebot3": RobotConfig(
        "turtlebot3",
        wheel_radius=0.033,
        wheel_base=0.160,
        max_v=0.22,
        min_v=-0.22,
        max_omega=2.84,
        max_acc=2.5,
        max_alpha=3.2,
        footprint="circle",
        radius=0.105,
        length=0.138,
        width=0.178,
        height=0.192,
        lidar_mount=(-0.032, 0.0, 0.172),
    ),
}


def preset(name: str) -> RobotConfig:
    try:
        return PRESETS[name]
    except KeyError:
        raise ConfigError(f"unknown robot preset {name!r}; choose from {sorted(PRESETS)}") from None


def integrate_arc(x: float, y: float, th: float, v: float, w: float, dt: float) -> tuple[float, float, float]:
    """Exact unicycle motion for constant (v, ω) over dt."""
    if abs(w) < 1e-9:
        return (x + v * dt * math.cos(th), y + v * dt * math.sin(th), th)
    th2 = th + w * dt
    R = v / w
    return (
        x + R * (math.sin(th2) - math.sin(th)),
        y - R * (math.cos(th2) - math.cos(th)),
        (th2 + math.pi) % (2 * math.pi) - math.pi,
    )


@dataclass
class RobotState:
    """Ground truth of a robot at time t (world frame); a = forward acceleration, alpha = angular."""

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0
    v: float = 0.0
    omega: float = 0.0
    a: float = 0.0
    alpha: float = 0.0
    t: float = 0.0
    # what the wheels turn at (the body twist before slip); NaN = the same as (v, omega). Wheel odometry reads
    # these, so slip (sim/realism.py) is drift the robot cannot see in its wheels.
    wheel_v: float = math.nan
    wheel_omega: float = math.nan

    def wheel_twist(self) -> tuple[float, float]:
        if math.isnan(self.wheel_v):
            return (self.v, self.omega)
        return (self.wheel_v, self.wheel_omega)

    def pose(self) -> np.ndarray:
        return np.array([self.x, self.y, self.theta])


class DiffDrive:
    """Applies limits to commands and integrates the unicycle model."""

    def __init__(self, config: RobotConfig | str = "p3dx") -> None:
        self.config = preset(config) if isinstance(config, str) else config

    def limit(self, v_cmd: float, w_cmd: float, v: float, w: float, dt: float) -> tuple[float, float]:
        """The twist actually reached after dt: velocity, acceleration and wheel-speed limits applied."""
        if not (math.isfinite(v_cmd) and math.isfinite(w_cmd)):
            raise InvalidCommandError(f"command must be finite, got v={v_cmd!r}, omega={w_cmd!r}")
        c = self.config
        v_t = min(max(v_cmd, c.min_v), c.max_v)
        w_t = min(max(w_cmd, -c.max_omega), c.max_omega)
        dv = c.max_acc * dt
        dw = c.max_alpha * dt
        v_n = v + min(max(v_t - v, -dv), dv)
        w_n = w + min(max(w_t - w, -dw), dw)
        if c.max_wheel_speed is not None:
            wl, wr = c.wheel_speeds(v_n, w_n)
            m = max(abs(wl), abs(wr))
            if m > c.max_wheel_speed:
                k = c.max_wheel_speed / m
                v_n, w_n = v_n * k, w_n * k
        return v_n, w_n

    def step(self, state: RobotState, cmd: Command, dt: float) -> RobotState:
        if not dt > 0:
            raise ConfigError(f"dt must be > 0, got {dt}")
        v_n, w_n = self.limit(cmd.v, cmd.omega, state.v, state.omega, dt)
        x, y, th = integrate_arc(state.x, state.y, state.theta, v_n, w_n, dt)
        return RobotState(x, y, th, v_n, w_n, (v_n - state.v) / dt, (w_n - state.omega) / dt, state.t + dt)
