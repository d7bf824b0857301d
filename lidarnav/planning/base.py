"""Shared planning types: goals, plan results, the observation a local controller sees, and the one
``Controller`` protocol that every way of driving implements (DWA, pure pursuit, learned policies, ...).

Controllers are registered by name (``register_controller``) and built with ``make_controller(name, **cfg)``,
so the simulator harness, the CLI and the evaluation never care which one they drive.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from lidarnav.errors import ConfigError
from lidarnav.robot import Command


@dataclass(frozen=True)
class Goal:
    """A goal pose in the world frame; ``yaw`` None means any heading."""

    x: float
    y: float
    yaw: float | None = None
    xy_tolerance: float = 0.25
    yaw_tolerance: float = math.pi

    def __post_init__(self) -> None:
        if not (math.isfinite(self.x) and math.isfinite(self.y)):
            raise ConfigError(f"goal must be finite, got ({self.x}, {self.y})")


@dataclass
class PlanResult:
    """A global plan: ``path`` (K, 2) world points from start to goal, or ``success=False`` with a reason."""

    success: bool
    path: np.ndarray | None = None
    length: float = math.inf
    expansions: int = 0
    time_ms: float = 0.0
    reason: str = ""
    planner: str = ""


@dataclass
class Observation:
    """What a local controller gets each control step. ``pose`` is the localisation estimate (x, y, θ) in
    the world frame, ``twist`` the measured (v, ω); ``scan`` a 2D LaserScan in the LiDAR frame (or None when
    missing), ``scan_age`` its age in seconds; ``path`` the current global path (K, 2) or None."""

    t: float
    pose: tuple[float, float, float]
    twist: tuple[float, float] = (0.0, 0.0)
    scan: object | None = None
    scan_age: float = 0.0
    lidar_mount: tuple[float, float, float] = (0.0, 0.0, 0.0)  # x, y, yaw of the LiDAR on the base
    path: np.ndarray | None = None
    extra: dict = field(default_factory=dict)


@runtime_checkable
class Controller(Protocol):
    def reset(self) -> None: ...

    def act(self, observation: Observation, goal: Goal) -> Command: ...


CONTROLLERS: dict[str, Callable[..., Controller]] = {}
# controllers whose module is imported on first use of the name (they import torch)
LAZY_CONTROLLERS: dict[str, str] = {"td3": "lidarnav.learning.rl.controller"}


def register_controller(name: str):
    def deco(factory):
        CONTROLLERS[name] = factory
        return factory

    return deco


def make_controller(name: str, **config) -> Controller:
    if name not in CONTROLLERS:
        import importlib

        for mod in ("dwa", "pure_pursuit", "pid"):
            try:
                importlib.import_module(f"lidarnav.planning.{mod}")
            except ModuleNotFoundError as e:
                if e.name != f"lidarnav.planning.{mod}":
                    raise
    if name not in CONTROLLERS and name in LAZY_CONTROLLERS:
        import importlib

        importlib.import_module(LAZY_CONTROLLERS[name])
    if name not in CONTROLLERS:
        raise ConfigError(f"unknown controller {name!r}; known: {sorted(CONTROLLERS)}")
    return CONTROLLERS[name](**config)
