"""Stage protocol and registry for point-cloud processing.

A stage is a small configurable object: ``stage(cloud) -> cloud``. Its parameters are validated in
``__init__`` (``ConfigError`` naming the parameter); it never modifies its input in place; an empty
cloud goes through and comes out empty. Stages register under a name so that a ``Pipeline`` can be
built from YAML (``lidarnav.perception.pipeline``). A stage may leave a short report of its last run
in ``self.last_info`` (a dict of plain numbers, e.g. how many NaN points were dropped).
"""

from __future__ import annotations

from collections.abc import Callable

from lidarnav.errors import ConfigError
from lidarnav.pointcloud import PointCloud

STAGES: dict[str, type] = {}


def register_stage(name: str) -> Callable[[type], type]:
    def deco(cls: type) -> type:
        if name in STAGES and STAGES[name] is not cls:
            raise ConfigError(f"stage name {name!r} registered twice")
        cls.stage_name = name
        STAGES[name] = cls
        return cls

    return deco


STAGE_MODULES = ("filters", "ground", "cluster", "projection", "deskew", "features")


def load_stage_modules() -> None:
    """Import the modules that register stages (lazy, so that importing the base stays cheap)."""
    import importlib

    for mod in STAGE_MODULES:
        importlib.import_module(f"lidarnav.perception.{mod}")


def build_stage(name: str, **params) -> Stage:
    if name not in STAGES:
        load_stage_modules()
    try:
        cls = STAGES[name]
    except KeyError:
        raise ConfigError(f"unknown stage {name!r}; known stages: {sorted(STAGES)}") from None
    try:
        return cls(**params)
    except TypeError as e:
        raise ConfigError(f"stage {name!r}: {e}") from e


class Stage:
    """Base class: subclasses implement ``apply``; ``__call__`` handles the empty cloud."""

    stage_name = "stage"

    def __init__(self) -> None:
        self.last_info: dict = {}

    def __call__(self, cloud: PointCloud) -> PointCloud:
        self.last_info = {}
        if len(cloud) == 0:
            return cloud
        return self.apply(cloud)

    def apply(self, cloud: PointCloud) -> PointCloud:  # pragma: no cover - interface
        raise NotImplementedError

    def params(self) -> dict:
        """The stage's parameters as plain values (for --dump-config and saved run configs)."""
        return {k: v for k, v in vars(self).items() if not k.startswith("_") and k != "last_info"}


def positive(stage: str, name: str, value: float, allow_zero: bool = False) -> float:
    v = float(value)
    if not (v > 0 or (allow_zero and v == 0)) or v != v or v == float("inf"):
        raise ConfigError(f"{stage}: {name} must be {'>= 0' if allow_zero else '> 0'} and finite, got {value!r}")
    return v
