"""A ``Pipeline`` of named stages built from config (YAML: a list of ``{stage: NAME, ...params}``), with
per-stage timing and point counts, and the preprocessing pipelines of papers 000 and 004 as presets.

Example YAML::

    - stage: pass_through
      field: z
      limits: [-2.0, 1.0]
    - stage: voxel_grid
      leaf: 0.1
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from lidarnav.errors import ConfigError
from lidarnav.perception.base import STAGES, Stage, build_stage, load_stage_modules
from lidarnav.pointcloud import PointCloud

# Paper 000 (Fig. 6): a cuboid around the robot in the LiDAR frame (the paper gives no sizes: ours keep
# 6 m around the robot and drop the ground below a VLP-16 mounted ~0.6 m high), then exactly 1080 points.
# Paper 004 (§3): pass-through, statistical outlier removal, conditional removal, voxel grid, ground segmentation.
PRESETS: dict[str, list[dict]] = {
    "paper000": [
        {"stage": "crop_box", "min_xyz": [-6.0, -6.0, -0.45], "max_xyz": [6.0, 6.0, 1.5]},
        {"stage": "random_sample", "n": 1080, "seed": 0},
    ],
    "paper004": [
        {"stage": "remove_nonfinite"},
        {"stage": "pass_through", "field": "z", "limits": [-3.0, 2.5]},
        {"stage": "statistical_outlier", "mean_k": 20, "std_ratio": 2.0},
        {
            "stage": "conditional",
            "condition": {
                "or": [
                    {"field": "x", "op": "GT", "value": 0.3},
                    {"field": "x", "op": "LT", "value": -0.3},
                    {"field": "y", "op": "GT", "value": 0.3},
                    {"field": "y", "op": "LT", "value": -0.3},
                ]
            },
        },
        {"stage": "voxel_grid", "leaf": 0.1},
        {"stage": "ground_linefit"},
    ],
}


@dataclass
class StageReport:
    name: str
    points_in: int
    points_out: int
    ms: float
    info: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "points_in": self.points_in,
            "points": self.points_out,
            "ms": round(self.ms, 4),
            **({"info": self.info} if self.info else {}),
        }


class Pipeline:
    def __init__(self, stages: list[Stage], name: str = "custom") -> None:
        self.stages = list(stages)
        self.name = name
        self.last_report: list[StageReport] = []

    @classmethod
    def from_config(cls, config, name: str = "custom") -> Pipeline:
        load_stage_modules()
        if isinstance(config, dict) and "stages" in config:
            name = config.get("name", name)
            config = config["stages"]
        if not isinstance(config, list):
            raise ConfigError(f"pipeline {name!r}: expected a list of stages, got {type(config).__name__}")
        stages = []
        for i, item in enumerate(config):
            if not isinstance(item, dict):
                raise ConfigError(f"pipeline {name!r}: stage {i} must be a mapping, got {item!r}")
            item = dict(item)
            if "stage" in item:
                sname = item.pop("stage")
                params = item
            elif len(item) == 1:
                sname, params = next(iter(item.items()))
                if params is not None and not isinstance(params, dict):
                    raise ConfigError(f"pipeline {name!r}: stage {i} ({sname!r}) parameters must be a mapping")
                params = dict(params or {})
            else:
                raise ConfigError(f"pipeline {name!r}: stage {i} needs a 'stage' key")
            try:
                stages.append(build_stage(sname, **params))
            except ConfigError as e:
                raise ConfigError(f"pipeline {name!r}, stage {i} ({sname!r}): {e}") from e
            except (TypeError, ValueError, KeyError, AttributeError) as e:  # a value of the wrong type or shape
                raise ConfigError(f"pipeline {name!r}, stage {i} ({sname!r}): bad parameters: {e}") from e
        return cls(stages, name)

    @classmethod
    def from_yaml(cls, path) -> Pipeline:
        path = Path(path)
        try:
            cfg = yaml.safe_load(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, yaml.YAMLError) as e:
            raise ConfigError(f"{path}: cannot read pipeline config: {e}") from e
        try:
            return cls.from_config(cfg, path.stem)
        except ConfigError as e:
            raise ConfigError(f"{path}: {e}") from e

    @classmethod
    def preset(cls, name: str) -> Pipeline:
        if name not in PRESETS:
            raise ConfigError(f"unknown pipeline preset {name!r}; presets: {sorted(PRESETS)}")
        return cls.from_config(PRESETS[name], name)

    @classmethod
    def resolve(cls, name_or_path: str, overrides: dict | None = None) -> Pipeline:
        """A preset name or a YAML file path; ``overrides`` maps "stage.param" (or "index.param") to values."""
        if name_or_path in PRESETS:
            config, name = [dict(st) for st in PRESETS[name_or_path]], name_or_path
        else:
            p = Path(name_or_path)
            if not (p.suffix in (".yaml", ".yml") and p.exists()):
                raise ConfigError(f"{name_or_path!r} is neither a pipeline preset {sorted(PRESETS)} nor a YAML file")
            try:
                config = yaml.safe_load(p.read_text(encoding="utf-8"))
            except (OSError, UnicodeDecodeError, yaml.YAMLError) as e:
                raise ConfigError(f"{p}: cannot read pipeline config: {e}") from e
            name = p.stem
            if isinstance(config, dict) and "stages" in config:
                config = config["stages"]
            if not isinstance(config, list):
                raise ConfigError(f"{p}: expected a list of stages")
            config = [dict(st) if isinstance(st, dict) else st for st in config]
        for key, value in (overrides or {}).items():
            target, _, param = key.rpartition(".")
            hits = [
                st
                for i, st in enumerate(config)
                if isinstance(st, dict) and (st.get("stage") == target or str(i) == target)
            ]
            if not target or not param or not hits:
                raise ConfigError(f"override {key!r}: expected STAGE.PARAM with a stage of pipeline {name!r}")
            for st in hits:
                st[param] = value
        if name_or_path in PRESETS:
            return cls.from_config(config, name)
        try:
            return cls.from_config(config, name)
        except ConfigError as e:
            raise ConfigError(f"{name_or_path}: {e}") from e

    def to_config(self) -> list[dict]:
        return [{"stage": s.stage_name, **s.params()} for s in self.stages]

    def run(self, cloud: PointCloud) -> tuple[PointCloud, list[StageReport]]:
        report = []
        for s in self.stages:
            n_in = len(cloud)
            t = time.perf_counter()
            cloud = s(cloud)
            report.append(
                StageReport(
                    s.stage_name,
                    n_in,
                    len(cloud),
                    (time.perf_counter() - t) * 1e3,
                    dict(getattr(s, "last_info", {}) or {}),
                )
            )
        self.last_report = report
        return cloud, report

    def __call__(self, cloud: PointCloud) -> PointCloud:
        return self.run(cloud)[0]


def available_stages() -> list[str]:
    load_stage_modules()
    return sorted(STAGES)
