"""Named, seeded faults for closed-loop runs: the fault matrix's registry (issue 23).

A :class:`Fault` says what goes wrong and where, in the units of the part it hits:

- ``lidar`` / ``camera`` / ``imu`` / ``odometry``: :class:`~lidarnav.sensors.base.Faults` on that live sensor
  (dropped beams, NaN / inf returns, a frozen output that keeps its old stamp, black-out windows, scale and
  bias of the readings);
- ``odometry_scale``: the wheel odometry's radius calibration error (its pose drifts by this fraction);
- ``realism``: :class:`~lidarnav.sim.realism.RealismConfig` fields over the robot's preset (command latency and
  jitter, floor slip), so these faults need the realism layer, which every evaluation runs;
- ``actuator``: an :class:`ActuatorFault` between the command and the motors (saturation, a weak wheel);
- ``surfaces``: (material, fraction): that seeded fraction of the world's solids is made of glass or a black,
  absorbing material (returns only with the material's ``lidar_visibility``); the geometry, and so the judge,
  is unchanged.

``FAULTS`` is the registry (``register_fault`` adds one); names are short and stable: ``none``,
``lidar_dropout_10``, ``cmd_latency_200ms``, ... ``fault(name)`` looks one up, with a :class:`ConfigError`
listing the names for an unknown one. Consumers: the classic navigator (``NavigatorConfig.fault``) and the
learned-controller episodes (``ILEvalConfig.fault``); ``lidarnav eval faults`` runs the matrix.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.robot import Command
from lidarnav.sensors.base import Faults
from lidarnav.world.scene import Material

__all__ = ["FAULTS", "ActuatorFault", "Fault", "fault", "fault_names", "register_fault"]

# a black, absorbing surface (dark fabric, matte black paint): most beams come back too weak to count
BLACK = Material("black", (0.06, 0.06, 0.07), lidar_visibility=0.15)


@dataclass(frozen=True)
class ActuatorFault:
    """Between the command and the motors: |v| <= ``v_max`` and |ω| <= ``omega_max`` (saturation, m/s and
    rad/s) and wheel gains (a wheel that delivers ``right_gain`` of its commanded speed), while
    ``t_start <= t < t_end``. A differential base's wheel speeds are v ∓ ω·b/2; the weak wheel's loss turns
    the robot towards it."""

    v_max: float = math.inf
    omega_max: float = math.inf
    left_gain: float = 1.0
    right_gain: float = 1.0
    t_start: float = 0.0
    t_end: float = math.inf

    def __post_init__(self) -> None:
        if not (self.v_max > 0 and self.omega_max > 0):
            raise ConfigError(f"ActuatorFault needs v_max, omega_max > 0, got {self.v_max}, {self.omega_max}")
        if not (0 <= self.left_gain <= 1.5 and 0 <= self.right_gain <= 1.5):
            raise ConfigError(f"ActuatorFault wheel gains must be in [0, 1.5], got {self.left_gain}, {self.right_gain}")

    def apply(self, t: float, command: Command, wheel_base: float) -> Command:
        if not self.t_start <= t < self.t_end:
            return command
        v, w = float(command.v), float(command.omega)
        if self.left_gain != 1.0 or self.right_gain != 1.0:
            half = 0.5 * wheel_base
            vl, vr = (v - w * half) * self.left_gain, (v + w * half) * self.right_gain
            v, w = 0.5 * (vl + vr), (vr - vl) / wheel_base
        v = min(max(v, -self.v_max), self.v_max)
        w = min(max(w, -self.omega_max), self.omega_max)
        return Command(v, w)


@dataclass(frozen=True)
class Fault:
    name: str
    description: str
    lidar: Faults | None = None
    camera: Faults | None = None
    imu: Faults | None = None
    odometry: Faults | None = None
    odometry_scale: float = 0.0
    realism: dict = field(default_factory=dict)
    actuator: ActuatorFault | None = None
    surfaces: tuple[str, float] | None = None  # (material, fraction of solids)

    @property
    def needs_realism(self) -> bool:
        return bool(self.realism)

    def world(self, scene, seed: int):
        """The true world this fault runs in: ``scene`` itself, or a copy whose seeded fraction of solids is
        glass / black (geometry unchanged)."""
        if self.surfaces is None:
            return scene
        material, frac = self.surfaces
        rng = np.random.default_rng([int(seed) % (2**31), 23])
        mats = dict(scene.materials)
        if material == "black":
            mats["black"] = BLACK
        pick = rng.random(len(scene.solids)) < frac
        solids = [
            dataclasses.replace(s, material=material) if p else s for s, p in zip(scene.solids, pick, strict=True)
        ]
        return dataclasses.replace(scene, solids=solids, materials=mats)

    def realism_params(self, base: dict | None = None) -> dict:
        return {**(base or {}), **self.realism}


FAULTS: dict[str, Fault] = {}


def register_fault(f: Fault) -> Fault:
    if f.name in FAULTS:
        raise ConfigError(f"fault {f.name!r} is registered already")
    FAULTS[f.name] = f
    return f


def fault_names() -> list[str]:
    return list(FAULTS)


def fault(name: str | Fault | None) -> Fault:
    """The registered fault ``name`` (``None`` = ``none``); a Fault is returned as is."""
    if isinstance(name, Fault):
        return name
    key = "none" if name is None else str(name)
    if key not in FAULTS:
        raise ConfigError(f"unknown fault {key!r}; registered: {', '.join(FAULTS)}")
    return FAULTS[key]


def _register_defaults() -> None:
    r = register_fault
    r(Fault("none", "no fault"))
    for p in (10, 50, 90):
        r(Fault(f"lidar_dropout_{p}", f"{p} % of the LiDAR's beams return nothing (inf), drawn per beam and sweep",
                lidar=Faults(drop_prob=p / 100)))
    r(Fault("lidar_nan", "10 % of the LiDAR's readings are NaN", lidar=Faults(nan_prob=0.10)))
    r(Fault("lidar_inf", "10 % of the LiDAR's readings are +inf", lidar=Faults(inf_prob=0.10)))
    r(Fault("lidar_frozen", "the LiDAR's output freezes 2 s into the run (the last sweep repeats, stamp included)",
            lidar=Faults(frozen=True, t_start=2.0)))
    r(Fault("lidar_blackout", "the LiDAR returns nothing for 1 s out of every 5 s, from 2 s on",
            lidar=Faults(blackout=True, t_start=2.0, t_end=3.0, period=5.0)))
    r(Fault("lidar_bias", "every LiDAR range reads 0.10 m long (obstacles seem farther)", lidar=Faults(bias=0.10)))
    r(Fault("lidar_scale", "every LiDAR range reads 5 % long", lidar=Faults(scale=1.05)))
    r(Fault("glass", "40 % of the solids are glass (30 % of beams return)", surfaces=("glass", 0.4)))
    r(Fault("black_surfaces", "40 % of the solids are black, absorbing (15 % of beams return)",
            surfaces=("black", 0.4)))
    r(Fault("camera_off", "the camera returns black frames", camera=Faults(blackout=True)))
    r(Fault("camera_frozen", "the camera's image freezes 2 s into the run", camera=Faults(frozen=True, t_start=2.0)))
    r(Fault("odom_slip", "the floor slips: ±10 % longitudinal and 20 ± 10 % yaw-rate loss per episode, 5 % noise",
            realism={"slip_v_std": 0.10, "yaw_slip_mean": 0.20, "yaw_slip_std": 0.10, "slip_noise": 0.05}))
    r(Fault("odom_scale", "the wheel odometry's radius is 5 % off (its distance reads 5 % long)",
            odometry_scale=0.05))
    r(Fault("imu_bias", "the IMU reads +0.05 (rad/s, m/s²) on every axis", imu=Faults(bias=0.05)))
    for ms in (50, 100, 200, 300):
        r(Fault(f"cmd_latency_{ms}ms", f"commands act {ms} ms late (±{ms // 5} ms jitter)",
                realism={"command_latency": ms / 1000, "command_jitter": ms / 5000}))
    r(Fault("actuator_saturation", "the motors deliver at most 0.25 m/s and 0.5 rad/s",
            actuator=ActuatorFault(v_max=0.25, omega_max=0.5)))
    r(Fault("weak_wheel", "the right wheel delivers 70 % of its commanded speed",
            actuator=ActuatorFault(right_gain=0.7)))


_register_defaults()
