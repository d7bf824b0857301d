"""Proprioceptive sensors: an IMU (gyro z, accelerations with bias + noise) and wheel odometry that
integrates noisy wheel speeds (slip) and so drifts like the real thing."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from lidarnav.robot import RobotConfig, integrate_arc
from lidarnav.sensors.base import Faults, Mount, Sensor

GRAVITY = 9.80665


@dataclass(frozen=True)
class ImuReading:
    gyro: np.ndarray  # (3,) rad/s, body frame
    accel: np.ndarray  # (3,) m/s², body frame (specific force: +g on z at rest)
    t: float


@dataclass(frozen=True)
class ImuConfig:
    gyro_noise: float = 0.005  # rad/s (per reading)
    gyro_bias: float = 0.002  # rad/s initial bias std
    gyro_bias_walk: float = 1e-4  # rad/s / sqrt(s)
    accel_noise: float = 0.05
    accel_bias: float = 0.02
    accel_bias_walk: float = 1e-3
    seed: int | None = 0


class Imu(Sensor):
    name = "imu"

    def __init__(self, config: ImuConfig | None = None, faults: Faults | None = None, **kw) -> None:
        self.config = config or ImuConfig(**kw)
        super().__init__(Mount(0, 0, 0, 0), self.config.seed, faults)
        self._init_bias()

    def _init_bias(self) -> None:
        c = self.config
        self.bias_gyro = self.rng.normal(0, c.gyro_bias, 3)
        self.bias_accel = self.rng.normal(0, c.accel_bias, 3)
        self._t_last: float | None = None

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self._init_bias()

    def read(self, packed, scene_id: int, state) -> ImuReading:
        c = self.config
        dt = 0.0 if self._t_last is None else max(state.t - self._t_last, 0.0)
        self._t_last = state.t
        if dt > 0:
            self.bias_gyro += self.rng.normal(0, c.gyro_bias_walk * math.sqrt(dt), 3)
            self.bias_accel += self.rng.normal(0, c.accel_bias_walk * math.sqrt(dt), 3)
        gyro = np.array([0.0, 0.0, state.omega]) + self.bias_gyro + self.rng.normal(0, c.gyro_noise, 3)
        accel = (
            np.array([state.a, state.v * state.omega, GRAVITY]) + self.bias_accel + self.rng.normal(0, c.accel_noise, 3)
        )
        vals = np.concatenate([gyro, accel])
        vals = self._corrupt(vals, state.t)
        return self._freeze(ImuReading(vals[:3], vals[3:], state.t), state.t)


@dataclass(frozen=True)
class OdometryReading:
    pose: np.ndarray  # (3,) x, y, theta in the odom frame (starts at the robot's first pose)
    twist: np.ndarray  # (2,) v, omega measured from the wheels
    wheel_speeds: np.ndarray  # (2,) w_l, w_r rad/s as measured
    t: float


@dataclass(frozen=True)
class WheelOdometryConfig:
    slip_std: float = 0.02  # multiplicative noise on each wheel's speed
    wheel_radius_error: float = 0.0  # relative calibration error of the radius used for integration
    wheel_base_error: float = 0.0  # relative calibration error of the track used for integration
    robot: RobotConfig = field(default_factory=RobotConfig)
    seed: int | None = 0


class WheelOdometry(Sensor):
    """Integrates measured wheel speeds. The odom frame coincides with the world at the first reading."""

    name = "odometry"

    def __init__(self, config: WheelOdometryConfig | None = None, faults: Faults | None = None, **kw) -> None:
        self.config = config or WheelOdometryConfig(**kw)
        super().__init__(Mount(0, 0, 0, 0), self.config.seed, faults)
        self.pose: np.ndarray | None = None
        self._t_last = 0.0

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self.pose = None

    def read(self, packed, scene_id: int, state) -> OdometryReading:
        c, r = self.config, self.config.robot
        wv, ww = state.wheel_twist() if hasattr(state, "wheel_twist") else (state.v, state.omega)
        wl, wr = r.wheel_speeds(wv, ww)
        wl *= 1.0 + self.rng.normal(0, c.slip_std)
        wr *= 1.0 + self.rng.normal(0, c.slip_std)
        rad = r.wheel_radius * (1 + c.wheel_radius_error)
        base = r.wheel_base * (1 + c.wheel_base_error)
        v = 0.5 * rad * (wr + wl)
        w = rad / base * (wr - wl)
        if self.pose is None:
            self.pose = state.pose().astype(float)
        else:
            dt = max(state.t - self._t_last, 0.0)
            self.pose = np.array(integrate_arc(*self.pose, v, w, dt))
        self._t_last = state.t
        vals = self._corrupt(np.array([v, w]), state.t)
        return self._freeze(OdometryReading(self.pose.copy(), vals, np.array([wl, wr]), state.t), state.t)
