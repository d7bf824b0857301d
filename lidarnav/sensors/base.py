"""Sensor base class, mounts and fault injection.

Every sensor is seeded (``seed`` in its config, ``reset(seed)`` to restart the stream) and can be
given :class:`Faults`: dropped beams, NaN / inf readings, a frozen output, a camera black-out,
each active in a time window. Faults are what the robustness work (paper 002) trains against.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lidarnav.errors import SensorError


@dataclass(frozen=True)
class Mount:
    """Pose of the sensor frame on the robot base: x, y, z (m) and yaw (rad)."""

    x: float = 0.0
    y: float = 0.0
    z: float = 0.3
    yaw: float = 0.0

    def world_origin(self, state) -> np.ndarray:
        """[x, y, z, yaw] of the sensor in the world frame for a robot state."""
        c, s = math.cos(state.theta), math.sin(state.theta)
        return np.array(
            [state.x + c * self.x - s * self.y, state.y + s * self.x + c * self.y, self.z, state.theta + self.yaw]
        )


@dataclass(frozen=True)
class Faults:
    """Faults applied to a sensor's output while ``t_start <= t < t_end``.

    drop_prob: fraction of beams / points that return nothing (inf); nan_prob / inf_prob: readings
    replaced by NaN / +inf; frozen: the output stops updating (the last good reading repeats, its time stamp
    included, so a consumer can see that it is stale); blackout: a camera returns black frames (a LiDAR returns
    all-inf); scale, bias: every finite reading becomes ``scale * value + bias`` (a LiDAR's range calibration
    error, an IMU's gyro bias, an odometry's scale error; LiDAR ranges stay >= 0). ``period`` > 0 repeats the
    window [t_start, t_end) every ``period`` seconds (black-out windows).
    """

    drop_prob: float = 0.0
    nan_prob: float = 0.0
    inf_prob: float = 0.0
    frozen: bool = False
    blackout: bool = False
    scale: float = 1.0
    bias: float = 0.0
    t_start: float = 0.0
    t_end: float = math.inf
    period: float = 0.0

    def __post_init__(self) -> None:
        for f in ("drop_prob", "nan_prob", "inf_prob"):
            v = getattr(self, f)
            if not 0.0 <= v <= 1.0:
                raise SensorError(f"Faults.{f} must be in [0, 1], got {v}")
        if not self.t_start <= self.t_end:
            raise SensorError(f"Faults window needs t_start <= t_end, got {self.t_start} > {self.t_end}")
        if not (math.isfinite(self.scale) and self.scale > 0 and math.isfinite(self.bias)):
            raise SensorError(f"Faults needs a finite scale > 0 and a finite bias, got {self.scale}, {self.bias}")
        if not (math.isfinite(self.period) and self.period >= 0):
            raise SensorError(f"Faults.period must be a finite number >= 0, got {self.period}")
        if self.period > 0 and not self.t_end - self.t_start < self.period:
            raise SensorError(f"Faults: a repeating window must be shorter than its period {self.period}")

    def active(self, t: float) -> bool:
        if self.period > 0:
            if t < self.t_start:
                return False
            return (t - self.t_start) % self.period < self.t_end - self.t_start
        return self.t_start <= t < self.t_end

    @property
    def any(self) -> bool:
        return bool(
            self.drop_prob or self.nan_prob or self.inf_prob or self.frozen or self.blackout or self.scale != 1.0
            or self.bias != 0.0
        )


class Sensor:
    """Base: holds the seeded generator, the mount, faults and the frozen-output memory."""

    name = "sensor"
    # exteroceptive sensors (LiDARs, cameras) are read with the realism layer's sensor delay; proprioceptive
    # ones (odometry, IMU) at the current state
    exteroceptive = False

    def __init__(self, mount: Mount, seed: int | None, faults: Faults | None) -> None:
        self.mount = mount
        self.faults = faults or Faults()
        self._seed = seed
        self.rng = np.random.default_rng(seed)
        self._last = None

    def reset(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(self._seed if seed is None else seed)
        self._last = None

    def set_faults(self, faults: Faults | None) -> None:
        self.faults = faults or Faults()

    # readings that are ranges (LiDARs) stay >= 0 under a bias
    _nonnegative = False

    def _corrupt(self, values: np.ndarray, t: float) -> np.ndarray:
        """Apply beam-level faults in place to a float array of readings."""
        f = self.faults
        if not f.any or not f.active(t):
            return values
        if f.blackout:
            values[...] = np.inf
            return values
        flat = values.reshape(-1)
        if f.scale != 1.0 or f.bias != 0.0:
            fin = np.isfinite(flat)
            out = flat[fin] * f.scale + f.bias
            flat[fin] = np.maximum(out, 0.0) if self._nonnegative else out
        for prob, fill in ((f.drop_prob, np.inf), (f.nan_prob, np.nan), (f.inf_prob, np.inf)):
            if prob > 0:
                flat[self.rng.random(flat.shape[0]) < prob] = fill
        return values

    def _freeze(self, reading, t: float):
        f = self.faults
        if f.frozen and f.active(t) and self._last is not None:
            return self._last
        self._last = reading
        return reading

    def read(self, packed, scene_id: int, state):  # pragma: no cover - interface
        raise NotImplementedError
