"""Exceptions raised by lidarnav. Every one names what was wrong and where."""

from __future__ import annotations


class LidarnavError(Exception):
    """Base class of every error lidarnav raises on purpose."""


class ConfigError(LidarnavError, ValueError):
    """A configuration value is out of range or inconsistent."""


class WorldFileError(LidarnavError, ValueError):
    """A world / map file is missing, truncated or malformed.

    ``path`` is the file, ``field`` the key, line or element that is wrong.
    """

    def __init__(self, path: object, field: str, message: str) -> None:
        self.path = str(path)
        self.field = field
        self.message = message
        super().__init__(f"{self.path}: {field}: {message}")


class CloudFileError(LidarnavError, ValueError):
    """A point cloud file (PCD, PLY, KITTI .bin, .npy) is missing, truncated or malformed.

    ``path`` is the file, ``where`` the header field (``"POINTS"``, ``"property intensity"``, ...) or
    ``"byte offset N"`` where the problem was found.
    """

    def __init__(self, path: object, where: str, message: str) -> None:
        self.path = str(path)
        self.where = where
        self.message = message
        super().__init__(f"{self.path}: {where}: {message}")


class GeometryError(LidarnavError, ValueError):
    """A shape is degenerate (non-convex polygon, zero radius, z_max <= z_min, ...)."""


class SpawnError(LidarnavError, ValueError):
    """A robot was placed inside a solid or outside the scene."""


class InvalidCommandError(LidarnavError, ValueError):
    """A velocity command is NaN/inf or otherwise unusable."""


class SensorError(LidarnavError, ValueError):
    """A sensor was configured in a way that cannot produce readings."""


class LogFileError(LidarnavError, ValueError):
    """A recorded log (CARMEN .clf, g2o graph, ROS bag, relations file) is missing or malformed.

    ``path`` is the file, ``line`` the 1-based line number (0 when not line-based), ``message`` what was wrong.
    """

    def __init__(self, path: object, line: int, message: str) -> None:
        self.path = str(path)
        self.line = line
        self.message = message
        where = f"line {line}" if line else "file"
        super().__init__(f"{self.path}: {where}: {message}")


class CheckpointError(LidarnavError, ValueError):
    """A checkpoint or dataset shard does not match the architecture, config or schema that reads it."""


class MatchError(LidarnavError, ValueError):
    """A scan matcher or registration was given input it cannot work with (too few points, NaN poses)."""


class FitnessError(LidarnavError, ValueError):
    """An optimiser's fitness function returned something that is not one finite number per candidate."""
