"""PID control (paper 001 §3.10, eq. 17) and a wheel-speed loop that tracks a body twist through it.

Eq. 17 is ``T = G_P·E(t) + G_I·∫E(t)dt + G_D·dE/dt``. :class:`PID` implements it in discrete time with the
usual practical additions:

* **derivative on measurement** (default): the D term uses −d(measurement)/dt, equal to dE/dt while the
  setpoint is constant but without the "derivative kick" when it steps; optionally low-pass filtered
  (first order, time constant ``derivative_filter_tau``);
* **integral clamp**: the integral term G_I·∫E is kept within ±``integral_limit``;
* **anti-windup** by conditional integration: while the output is saturated at an output limit, error
  that would push it further into saturation is not integrated;
* **output limits** [``output_min``, ``output_max``].

:class:`WheelPIDController` (registered as ``"pid-wheel"``) closes eq. 17 around each wheel: the target
twist (v, ω) is turned into wheel speeds with ``RobotConfig.wheel_speeds``, one PID per wheel runs against
the measured wheel speeds (an ``OdometryReading`` in ``obs.extra["odometry"]``, or
``obs.extra["wheel_speeds"]``, else the measured twist converted to wheel speeds), and the resulting wheel
commands (feed-forward target + PID correction, clipped to ``max_wheel_speed``) are turned back into the
body twist with ``RobotConfig.twist_from_wheels``. The target comes from an inner controller (e.g.
``inner="dwa"``), from ``obs.extra["target_twist"]``, or directly from :meth:`WheelPIDController.update`.

:class:`FirstOrderMotors` is the plant used in the tests: each wheel follows its command with a first-order
lag, dω/dt = (u − ω) / τ, optionally with a gain error and a speed limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.planning.base import Controller, Goal, Observation, make_controller, register_controller
from lidarnav.planning.controller_common import ControllerConfig, resolve_config, resolve_robot
from lidarnav.robot import Command

__all__ = ["PID", "FirstOrderMotors", "PIDConfig", "WheelPIDConfig", "WheelPIDController", "step_response"]


@dataclass(frozen=True)
class PIDConfig(ControllerConfig):
    """Gains and limits of one PID loop (eq. 17: kp = G_P, ki = G_I, kd = G_D)."""

    kp: float = 1.0
    ki: float = 0.0
    kd: float = 0.0
    output_min: float = -math.inf
    output_max: float = math.inf
    integral_limit: float = math.inf  # bound on |ki · ∫e dt| (the integral term itself)
    anti_windup: bool = True  # conditional integration while the output is saturated
    derivative_on_measurement: bool = True
    derivative_filter_tau: float = 0.0  # s; 0 = no filter

    ALIASES: ClassVar[dict[str, str]] = {"p": "kp", "i": "ki", "d": "kd", "G_P": "kp", "G_I": "ki", "G_D": "kd"}

    def __post_init__(self) -> None:
        for f in ("kp", "ki", "kd", "derivative_filter_tau"):
            v = getattr(self, f)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"PIDConfig.{f} must be finite and >= 0, got {v!r}")
        if math.isnan(self.output_min) or math.isnan(self.output_max) or self.output_min > self.output_max:
            raise ConfigError(f"PIDConfig needs output_min <= output_max, got {self.output_min}, {self.output_max}")
        if math.isnan(self.integral_limit) or self.integral_limit < 0:
            raise ConfigError(f"PIDConfig.integral_limit must be >= 0, got {self.integral_limit!r}")


class PID:
    """``PID(config=None, **gains)``; ``update(setpoint, measurement, dt) -> output``. State: the integral
    term, the last measurement / error (for the derivative) and the filtered derivative."""

    def __init__(self, config: PIDConfig | dict | None = None, **params) -> None:
        if config is None:
            cfg = PIDConfig.from_dict(params)
        elif isinstance(config, PIDConfig):
            cfg = config.replace(**params) if params else config
        elif isinstance(config, dict):
            cfg = PIDConfig.from_dict(config, **params)
        else:
            raise ConfigError(f"PID config must be a PIDConfig or dict, got {type(config).__name__}")
        self.config = cfg
        self.reset()

    def reset(self) -> None:
        self.integral = 0.0  # the integral *term* ki·∫e dt
        self._prev_meas: float | None = None
        self._prev_err: float | None = None
        self._d = 0.0
        self.last_terms = (0.0, 0.0, 0.0)
        self.saturated = False

    def update(self, setpoint: float, measurement: float, dt: float) -> float:
        c = self.config
        if not (dt > 0 and math.isfinite(dt)):
            raise ConfigError(f"PID.update needs dt > 0, got {dt!r}")
        if not (math.isfinite(setpoint) and math.isfinite(measurement)):
            # a bad reading: hold the integral, drop the derivative, act on P alone if possible
            p = c.kp * (setpoint - measurement) if math.isfinite(setpoint - measurement) else 0.0
            return float(min(max(p + self.integral, c.output_min), c.output_max))
        err = setpoint - measurement
        p = c.kp * err
        # derivative (on measurement: no kick when the setpoint steps)
        if c.kd > 0.0:
            if c.derivative_on_measurement:
                raw = 0.0 if self._prev_meas is None else -(measurement - self._prev_meas) / dt
            else:
                raw = 0.0 if self._prev_err is None else (err - self._prev_err) / dt
            if c.derivative_filter_tau > 0.0:
                a = dt / (c.derivative_filter_tau + dt)
                self._d += a * (raw - self._d)
            else:
                self._d = raw
        d = c.kd * self._d
        self._prev_meas, self._prev_err = measurement, err
        # integral with clamp and conditional integration (anti-windup)
        candidate = self.integral + c.ki * err * dt
        candidate = min(max(candidate, -c.integral_limit), c.integral_limit)
        unsat = p + candidate + d
        if c.anti_windup and ((unsat > c.output_max and err > 0) or (unsat < c.output_min and err < 0)):
            candidate = self.integral  # integrating would only wind further into saturation
        self.integral = candidate
        out = p + self.integral + d
        self.saturated = out > c.output_max or out < c.output_min
        self.last_terms = (p, self.integral, d)
        return float(min(max(out, c.output_min), c.output_max))


class FirstOrderMotors:
    """Two wheel motors with a first-order lag: dω/dt = (gain·u − ω) / tau, integrated exactly over each
    step; speeds clipped to ±max_speed (rad/s) when given."""

    def __init__(self, tau: float = 0.15, gain: float = 1.0, max_speed: float | None = None) -> None:
        if not (tau > 0 and math.isfinite(tau)):
            raise ConfigError(f"FirstOrderMotors.tau must be > 0, got {tau!r}")
        self.tau, self.gain, self.max_speed = float(tau), float(gain), max_speed
        self.speeds = np.zeros(2)

    def reset(self, speeds=(0.0, 0.0)) -> None:
        self.speeds = np.asarray(speeds, dtype=float).copy()

    def step(self, commands, dt: float) -> np.ndarray:
        u = self.gain * np.asarray(commands, dtype=float)
        a = math.exp(-dt / self.tau)
        self.speeds = u + (self.speeds - u) * a
        if self.max_speed is not None:
            self.speeds = np.clip(self.speeds, -self.max_speed, self.max_speed)
        return self.speeds.copy()


@dataclass(frozen=True)
class WheelPIDConfig(ControllerConfig):
    """Per-wheel PID gains (rad/s of wheel command per rad/s of wheel speed error) and the loop rate."""

    kp: float = 1.0
    ki: float = 4.0
    kd: float = 0.0
    integral_limit: float = 5.0  # rad/s
    derivative_filter_tau: float = 0.02  # s
    feedforward: bool = True  # command = target + PID correction (else the PID output alone)
    max_wheel_speed: float | None = None  # rad/s; None = the robot's, or the speed of max_v
    controller_frequency: float = 10.0  # Hz, the dt used when observation times do not give one

    def __post_init__(self) -> None:
        self._check(
            nonnegative=("kp", "ki", "kd", "integral_limit", "derivative_filter_tau"),
            positive=("max_wheel_speed", "controller_frequency"),
        )


def wheel_gains(cfg: WheelPIDConfig, lim: float) -> PIDConfig:
    """The per-wheel PID of eq. 17 from a wheel-loop config: its output bounded by the wheel limit ``lim`` (twice
    that with feed-forward, which the PID then corrects)."""
    return PIDConfig(
        kp=cfg.kp,
        ki=cfg.ki,
        kd=cfg.kd,
        integral_limit=cfg.integral_limit,
        derivative_filter_tau=cfg.derivative_filter_tau,
        output_min=-2 * lim if cfg.feedforward else -lim,
        output_max=2 * lim if cfg.feedforward else lim,
    )


@register_controller("pid-wheel")
class WheelPIDController:
    """Tracks a body twist through the wheel speeds (paper 001 eq. 17, one PID per wheel).

    ``WheelPIDController(config=None, robot="p3dx", inner=None, **params)``. As a ``Controller``,
    ``act(obs, goal)`` takes the target from ``inner.act(obs, goal)`` (``inner`` a Controller or a registered
    name) or ``obs.extra["target_twist"]``, and the measured wheel speeds from the observation.
    :meth:`update` is the loop itself."""

    def __init__(self, config=None, robot=None, inner: Controller | str | None = None, **params) -> None:
        cfg = resolve_config(WheelPIDConfig, config, params, "wheel PID")
        self.robot = resolve_robot(robot)
        if cfg.max_wheel_speed is None:
            r = self.robot
            top = r.max_wheel_speed or (abs(r.max_v) + 0.5 * r.wheel_base * r.max_omega) / r.wheel_radius
            cfg = cfg.replace(max_wheel_speed=float(top))
        self.config = cfg
        self.inner = make_controller(inner, robot=self.robot) if isinstance(inner, str) else inner
        gains = wheel_gains(cfg, cfg.max_wheel_speed)
        self.pids = (PID(gains), PID(gains))
        self.reset()

    def reset(self) -> None:
        for p in self.pids:
            p.reset()
        if self.inner is not None:
            self.inner.reset()
        self._t: float | None = None
        self.last_info: dict = {}
        self.wheel_commands = np.zeros(2)

    def update(self, target_twist, measured_wheels, dt: float) -> tuple[float, float]:
        """One loop step: target (v, ω), measured (w_l, w_r) rad/s -> commanded twist (v, ω)."""
        c = self.config
        v_t, w_t = (float(a) for a in target_twist)
        if not (math.isfinite(v_t) and math.isfinite(w_t)):
            v_t, w_t = 0.0, 0.0
        target = self.robot.wheel_speeds(v_t, w_t)
        lim = c.max_wheel_speed
        out = []
        for pid, tgt, meas in zip(self.pids, target, measured_wheels, strict=True):
            tgt = min(max(tgt, -lim), lim)
            u = pid.update(tgt, float(meas), dt)
            cmd = tgt + u if c.feedforward else u
            out.append(min(max(cmd, -lim), lim))
        self.wheel_commands = np.array(out)
        v, w = self.robot.twist_from_wheels(out[0], out[1])
        self.last_info = {"target_wheels": target, "measured_wheels": tuple(measured_wheels), "wheel_commands": out}
        return float(v), float(w)

    def measured_wheels(self, obs: Observation) -> tuple[float, float]:
        odo = obs.extra.get("odometry") if obs.extra else None
        ws = getattr(odo, "wheel_speeds", None) if odo is not None else None
        if ws is None and obs.extra:
            ws = obs.extra.get("wheel_speeds")
        if ws is not None:
            ws = np.asarray(ws, dtype=float).reshape(-1)
            if ws.shape[0] == 2 and np.isfinite(ws).all():
                return float(ws[0]), float(ws[1])
        v, w = (float(a) for a in obs.twist)
        return self.robot.wheel_speeds(v, w) if math.isfinite(v) and math.isfinite(w) else (0.0, 0.0)

    def act(self, obs: Observation, goal: Goal) -> Command:
        if self.inner is not None:
            inner_cmd = self.inner.act(obs, goal)
            target = (inner_cmd.v, inner_cmd.omega)
            inner_info = getattr(self.inner, "last_info", {})
            if "stopped" in inner_info:  # a safety stop is passed straight through, the loop reset
                for p in self.pids:
                    p.reset()
                self.last_info = {"stopped": inner_info["stopped"], "inner": inner_info}
                return Command(0.0, 0.0)
        elif obs.extra and "target_twist" in obs.extra:
            target = tuple(obs.extra["target_twist"])
        else:
            raise ConfigError("pid-wheel needs an inner controller or obs.extra['target_twist']")
        dt = 1.0 / self.config.controller_frequency
        if self._t is not None and math.isfinite(obs.t) and obs.t > self._t:
            dt = obs.t - self._t
        self._t = obs.t if math.isfinite(obs.t) else self._t
        v, w = self.update(target, self.measured_wheels(obs), dt)
        self.last_info["target_twist"] = target
        return Command(v, w)


def step_response(pid: PID, plant_tau: float, setpoint: float = 1.0, dt: float = 0.01, duration: float = 3.0):
    """Closed-loop step response of ``pid`` on a first-order plant dy/dt = (u − y) / tau (exact
    discretisation). Returns (t, y) arrays; the tests read overshoot and settling time from them."""
    pid.reset()
    n = int(round(duration / dt))
    t = np.arange(n + 1) * dt
    y = np.zeros(n + 1)
    a = math.exp(-dt / plant_tau)
    for k in range(n):
        u = pid.update(setpoint, y[k], dt)
        y[k + 1] = u + (y[k] - u) * a
    return t, y
