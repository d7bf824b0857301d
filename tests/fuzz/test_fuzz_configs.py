"""Fuzz targets: configuration files (perception pipeline YAML, controller configs, IL training configs)."""

from __future__ import annotations

import json

import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

from lidarnav.learning.train_il import TrainILConfig, load_config
from lidarnav.perception.pipeline import PRESETS, Pipeline
from lidarnav.planning.dwa import DWAConfig
from lidarnav.planning.pid import PIDConfig, WheelPIDConfig
from lidarnav.planning.pure_pursuit import RegulatedPurePursuitConfig

from .harness import ODD_VALUES, doc_inputs, fuzz_settings, run_reader

PIPELINE_SEEDS = [list(PRESETS["paper000"]), {"name": "p", "stages": list(PRESETS["paper004"])},
                  [{"voxel_grid": {"leaf": 0.2}}, {"stage": "remove_nonfinite"}]]
PIPELINE_VALUES = (*ODD_VALUES, "voxel_grid", "crop_box", "random_sample", "GT", "z", {"field": "x", "op": "GT"},
                   {"or": []}, {"and": [{"field": "z", "op": "LT", "value": 1}]}, [-1, 1], [1, -1])


@pytest.fixture(scope="module")
def stage_modules():
    from lidarnav.perception.base import load_stage_modules

    load_stage_modules()  # the first import of every stage module is slow: not inside a per-input time limit


@fuzz_settings(80)
@given(data=st.data(), how=st.sampled_from(["from_yaml", "resolve"]))
def test_fuzz_pipeline_yaml(tmp_path, stage_modules, data, how):
    blob = data.draw(doc_inputs(PIPELINE_SEEDS, values=PIPELINE_VALUES), label="yaml bytes")
    reader = Pipeline.from_yaml if how == "from_yaml" else (lambda p: Pipeline.resolve(str(p)))

    def check(pipe):
        assert isinstance(pipe, Pipeline) and isinstance(pipe.stages, list)

    run_reader("pipeline_yaml", reader, tmp_path / "pipe.yaml", blob, check)


def test_pipeline_seeds_load(tmp_path):
    for k, doc in enumerate(PIPELINE_SEEDS):
        p = tmp_path / f"{k}.yaml"
        p.write_text(yaml.safe_dump(doc))
        assert len(Pipeline.from_yaml(p).stages) >= 2


def _plain(d: dict) -> dict:
    return json.loads(json.dumps(d, default=list))


CONTROLLERS = {
    "dwa": DWAConfig, "pid": PIDConfig, "wheel_pid": WheelPIDConfig, "pure_pursuit": RegulatedPurePursuitConfig,
}


@pytest.fixture(scope="module")
def controller_seeds():
    out = {}
    for name, cls in CONTROLLERS.items():
        d = _plain(cls().to_dict())
        d = {k: v for k, v in d.items() if not isinstance(v, dict)}
        assert cls.from_dict(d) is not None
        out[name] = [d, {"Controller": dict(list(d.items())[:3])}]
    return out


@fuzz_settings(80)
@given(data=st.data(), name=st.sampled_from(sorted(CONTROLLERS)))
def test_fuzz_controller_config(tmp_path, controller_seeds, data, name):
    cls = CONTROLLERS[name]
    blob = data.draw(doc_inputs(controller_seeds[name]), label="yaml bytes")

    def check(cfg):
        assert isinstance(cfg, cls)

    run_reader("controller_config", cls.from_yaml, tmp_path / f"{name}.yaml", blob, check)


@fuzz_settings(60)
@given(data=st.data())
def test_fuzz_train_config(tmp_path, data):
    seed = _plain(TrainILConfig(dataset="synthetic").model_dump(mode="json"))
    blob = data.draw(doc_inputs([seed, {"dataset": "synthetic", "epochs": 2}]), label="yaml bytes")

    def check(cfg):
        assert isinstance(cfg, TrainILConfig)

    run_reader("train_config", load_config, tmp_path / "train.yaml", blob, check)
