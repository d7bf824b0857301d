"""The realism layer: what lies between a controller's command and the robot's motion, and between the world
and what a sensor reports. Each part is seeded and configurable; evaluations turn it on by default
(``--ideal`` turns it off), unit tests of geometry leave it off.

Between command and motion (applied by :class:`~lidarnav.sim.simulator.Simulator` when it has a realism
config, integrated every ``substep`` seconds):

- **command latency and jitter**: a command issued at time t takes effect at ``t + latency + N(0, jitter)``
  (clipped at 0, never before the previous command: commands do not overtake each other). The robot keeps
  executing the previous command until then.
- **motor response**: the wheel (body) velocity follows the commanded one through a first-order lag of time
  constant ``motor_tau``, and within the robot's acceleration, velocity and wheel-speed limits
  (:meth:`~lidarnav.robot.DiffDrive.limit` at each substep).
- **slip**: the body moves at ``k_v · v_wheel`` and ``k_w · ω_wheel``; ``k_v ~ N(1, slip_v_std)`` and
  ``k_w ~ N(1 - yaw_slip_mean, yaw_slip_std)`` are drawn once per episode (the floor), times a per-substep
  factor ``N(1, slip_noise)``. Wheel odometry measures the wheels, not the body (the
  :class:`~lidarnav.robot.RobotState` carries both), so slip is odometry drift the robot cannot see in
  its wheels. Skid-steer robots (Jackal, crawler) lose yaw rate when they turn: their presets have a
  mean yaw slip, differential robots on casters (P3-DX, TurtleBot3) only the small floor variation.

Between the world and the sensors:

- **sensor delay**: exteroceptive sensors (LiDARs, cameras) are read at the pose the robot had ``scan_delay``
  seconds before the step ends, so the controller gets a scan of age ``scan_delay`` (reported as the scan's
  time stamp). Proprioceptive sensors (odometry, IMU) are read at the current state.
- **wheel-odometry noise**: ``odometry_noise`` (multiplicative noise per wheel per reading) for the
  :class:`~lidarnav.sensors.WheelOdometry` the navigator builds.
- **LiDAR noise from the datasheet**: :data:`LIDAR_DATASHEETS` (used by the evaluations that model a
  named scanner, e.g. BARN's Hokuyo UST-10LX).

Values and where they come from (``REALISM_PRESETS``):

- latency 40 ms ± 10 ms: a ROS ``cmd_vel`` through the base driver to the motor controller: one 50 Hz
  control cycle of the base (Jackal's ``jackal_base`` runs its control loop at 50 Hz) plus message transport
  and the scheduler of a 10 Hz planner; jitter from non-real-time scheduling.
- scan delay 30 ms: a scan is stamped at the start of a 25 ms sweep (UST-10LX at 40 Hz) and reaches the
  planner after the driver's transfer; we take the age at the middle of the sweep plus transfer.
- motor time constant 0.1 s: typical of a velocity-controlled brushed DC base (the Jackal's PID loop on
  its motor encoders).
- slip: 2 % longitudinal variation across floors; skid-steer yaw loss 10 % ± 5 % for the Jackal (its ROS
  controller already scales the track by a measured multiplier, we model the residual), 15 % ± 7 % for a
  tracked crawler (paper 004's eq. 6 slip). Per-substep noise 1 %.
- odometry noise 2 % per wheel per reading.
- Hokuyo UST-10LX: 270°, 720 beams as BARN's simulated Jackal publishes, 0.1–30 m (detection range;
  10 m guaranteed on 10 % reflectivity), accuracy ±40 mm → σ = 0.02 m (±2σ).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import numpy as np

from lidarnav.errors import ConfigError

__all__ = [
    "LIDAR_DATASHEETS",
    "REALISM_PRESETS",
    "CommandChannel",
    "RealismConfig",
    "realism_config",
    "realism_for",
]


@dataclass(frozen=True)
class RealismConfig:
    command_latency: float = 0.04  # s
    command_jitter: float = 0.01  # s (std of the per-command latency)
    scan_delay: float = 0.03  # s: age of an exteroceptive reading when the controller gets it
    motor_tau: float = 0.1  # s: first-order time constant of the velocity loop (0 = instant, limits only)
    substep: float = 0.01  # s: integration step of motor, slip and swept collision
    slip_v_std: float = 0.02  # per-episode longitudinal scale std
    yaw_slip_mean: float = 0.0  # per-episode mean fraction of the wheel yaw rate lost (skid steer)
    yaw_slip_std: float = 0.02  # its std
    slip_noise: float = 0.01  # per-substep multiplicative noise on both
    odometry_noise: float = 0.02  # per-wheel multiplicative noise of wheel odometry readings
    seed: int | None = None  # None: seeded by the simulator's reset seed

    def __post_init__(self) -> None:
        for f in ("command_latency", "command_jitter", "scan_delay", "motor_tau", "slip_v_std", "yaw_slip_std",
                  "slip_noise", "odometry_noise"):
            v = getattr(self, f)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"RealismConfig.{f} must be a finite number >= 0, got {v!r}")
        if not (math.isfinite(self.substep) and 0 < self.substep <= 0.1):
            raise ConfigError(f"RealismConfig.substep must be in (0, 0.1] s, got {self.substep!r}")
        if not (math.isfinite(self.yaw_slip_mean) and 0 <= self.yaw_slip_mean < 0.5):
            raise ConfigError(f"RealismConfig.yaw_slip_mean must be in [0, 0.5), got {self.yaw_slip_mean!r}")
        if self.scan_delay > 0.5 or self.command_latency > 1.0:
            raise ConfigError("RealismConfig: scan_delay must be <= 0.5 s and command_latency <= 1 s")

    def to_dict(self) -> dict:
        return asdict(self)

    def with_(self, **kw) -> RealismConfig:
        return replace(self, **kw)


_BASE = RealismConfig()
REALISM_PRESETS: dict[str, RealismConfig] = {
    "default": _BASE,
    # skid steer: four wheels, no casters; yaw rate lost while turning
    "jackal": _BASE.with_(yaw_slip_mean=0.10, yaw_slip_std=0.05),
    "crawler": _BASE.with_(yaw_slip_mean=0.15, yaw_slip_std=0.07, slip_v_std=0.04),
}

# Scanner datasheets (Lidar2D settings): fov (rad), beams, min/max range (m), range noise std (m)
LIDAR_DATASHEETS: dict[str, dict] = {
    "ust-10lx": {"fov": math.radians(270.0), "n_beams": 720, "min_range": 0.1, "max_range": 30.0, "noise_std": 0.02},
}


def realism_for(robot: str | None) -> RealismConfig:
    """The realism preset of a robot preset name (skid-steer robots slip in yaw), else the default."""
    return REALISM_PRESETS.get(str(robot or "default"), _BASE)


def realism_config(robot: str | None, params: dict | None = None, seed: int | None = None) -> RealismConfig:
    """The robot's preset with ``params`` (RealismConfig fields) on top and ``seed``; unknown fields are a
    ConfigError naming them."""
    try:
        return realism_for(robot).with_(**{**(params or {}), "seed": seed})
    except TypeError as e:
        raise ConfigError(f"unknown realism setting in {sorted(params or {})}: {e}") from None


class CommandChannel:
    """Commands in flight: ``send(t, cmd)`` queues a command to act at t + latency (+ jitter);
    ``active(t)`` is the command acting at time t (the last that has arrived; zero before any)."""

    def __init__(self, config: RealismConfig, rng: np.random.Generator) -> None:
        self.config = config
        self.rng = rng
        self._queue: list[tuple[float, float, float]] = []  # (arrival, v, omega), arrival sorted
        self._current = (0.0, 0.0)
        self._last_arrival = -math.inf

    def send(self, t: float, v: float, omega: float) -> float:
        c = self.config
        lat = c.command_latency + (self.rng.normal(0.0, c.command_jitter) if c.command_jitter > 0 else 0.0)
        arrival = max(t + max(lat, 0.0), self._last_arrival)
        self._last_arrival = arrival
        self._queue.append((arrival, float(v), float(omega)))
        return arrival

    def active(self, t: float) -> tuple[float, float]:
        q = self._queue
        while q and q[0][0] <= t + 1e-12:
            _, v, w = q.pop(0)
            self._current = (v, w)
        return self._current


def episode_slip(config: RealismConfig, rng: np.random.Generator) -> tuple[float, float]:
    """(k_v, k_w) of one episode: the floor's longitudinal and yaw-rate efficiency."""
    k_v = 1.0 + (rng.normal(0.0, config.slip_v_std) if config.slip_v_std > 0 else 0.0)
    k_w = 1.0 - config.yaw_slip_mean + (rng.normal(0.0, config.yaw_slip_std) if config.yaw_slip_std > 0 else 0.0)
    return (float(np.clip(k_v, 0.8, 1.2)), float(np.clip(k_w, 0.5, 1.2)))
