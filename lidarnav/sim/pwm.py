"""Paper 002 §4's steering actuator: a differential PWM command (%) -> yaw rate, with first-order dynamics.

The paper's UGV takes a steering command ω_pwm in [-100, 100] (% of the differential PWM from neutral, eq. 2)
and measured its steady-state yaw rate at 4 %, 8 % and 16 %: 0.15, 0.56 and 1.89 rad/s. Here:

- **Gain curve** :func:`pwm_to_omega`: piecewise linear through (0, 0), (4, 0.15), (8, 0.56), (16, 1.89) rad/s,
  odd, with the paper's sign (§6.3.1: above +10 % is a right turn), so positive % = clockwise = ω < 0; beyond 16 % the
  last segment's slope (0.166 rad/s per %), and clipped at ``omega_max`` (the robot's limit). Convex like the
  measurements: small commands barely turn (friction of the skid-steer base), the yaw rate grows fast beyond.
  :func:`omega_to_pwm` is its inverse on [-omega_max, omega_max] (what a demonstrator records as its label).
- **Dynamics** :class:`PwmActuator`: the yaw rate follows the curve's steady-state value through a first-order
  lag of time constant ``tau`` (default 0.25 s; the paper gives no time constant, so this is an assumption
  of ours, of the order of a small tracked base's response). It sits between the command and the robot as the
  simulator's ``actuator`` (the hook :class:`~lidarnav.sim.faults.ActuatorFault` uses): a controller commands
  ``Command(v, pwm_to_omega(pwm))`` (the steady-state yaw rate its PWM asks for) and the robot gets, over each
  control step, the mean of the lagged response. ``reset()`` between episodes.

Sign convention of the data, the paper's: positive PWM % = a right (clockwise) turn, negative = left; the
discretised classes of Tables 7-8 are < -10 % left, [-10, 10] % straight, > +10 % right.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.robot import Command

__all__ = ["PWM_POINTS", "PwmActuator", "omega_to_pwm", "pwm_to_omega"]

# (differential PWM %, steady-state yaw rate rad/s), §4
PWM_POINTS = ((0.0, 0.0), (4.0, 0.15), (8.0, 0.56), (16.0, 1.89))
PWM_MAX = 100.0
_P = np.array([p for p, _ in PWM_POINTS])
_W = np.array([w for _, w in PWM_POINTS])
_SLOPE = (_W[-1] - _W[-2]) / (_P[-1] - _P[-2])


def pwm_to_omega(pwm, omega_max: float = math.inf):
    """Steady-state yaw rate (rad/s, + = counter-clockwise) of a PWM command (%, + = right turn), clipped."""
    p = np.clip(np.asarray(pwm, dtype=float), -PWM_MAX, PWM_MAX)
    a = np.abs(p)
    w = np.where(a <= _P[-1], np.interp(a, _P, _W), _W[-1] + _SLOPE * (a - _P[-1]))
    out = -np.sign(p) * np.minimum(w, omega_max)
    return float(out) if out.ndim == 0 else out


def omega_to_pwm(omega, omega_max: float = math.inf):
    """The PWM % whose steady-state yaw rate is ``omega`` (clipped to ±omega_max and to ±100 %)."""
    w = np.asarray(omega, dtype=float)
    a = np.minimum(np.abs(w), omega_max)
    p = np.where(a <= _W[-1], np.interp(a, _W, _P), _P[-1] + (a - _W[-1]) / _SLOPE)
    out = -np.sign(w) * np.minimum(p, PWM_MAX)
    return float(out) if out.ndim == 0 else out


@dataclass
class PwmActuator:
    """First-order yaw-rate response to the commanded steady-state yaw rate; ``v`` passes through."""

    tau: float = 0.25  # s
    dt: float = 0.1  # s: the control period the simulator steps with

    def __post_init__(self) -> None:
        if not (math.isfinite(self.tau) and self.tau >= 0):
            raise ConfigError(f"PwmActuator.tau must be a finite number >= 0, got {self.tau!r}")
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise ConfigError(f"PwmActuator.dt must be > 0, got {self.dt!r}")
        self.reset()

    def reset(self) -> None:
        self.omega = 0.0

    def apply(self, t: float, command: Command, wheel_base: float) -> Command:
        target = float(command.omega)
        if self.tau == 0:
            self.omega = target
            return Command(command.v, target)
        e = math.exp(-self.dt / self.tau)
        mean = target + (self.omega - target) * self.tau / self.dt * (1.0 - e)
        self.omega = target + (self.omega - target) * e
        return Command(command.v, mean)
