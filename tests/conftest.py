"""Shared pytest fixtures."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import settings

from lidarnav.data import data_root

# CI runs hypothesis derandomized (the same examples every run, so a red CI is a real regression, not a draw);
# a developer's run explores new examples each time. Pick with HYPOTHESIS_PROFILE=ci|dev.
settings.register_profile("ci", derandomize=True, print_blob=True)
settings.register_profile("dev", print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "dev"))



@pytest.fixture(scope="session")
def data_dir() -> Path:
    """The dataset folder; the test is skipped when it is missing."""
    root = data_root()
    if not root.is_dir():
        pytest.skip(f"dataset folder not found at {root}; set LIDARNAV_DATA")
    return root


def write_traces(path, n_missions=4, steps=30, seed=0, rule=None):
    """A record file of ``n_missions`` synthetic traced missions (``eval 3dmrm --trace`` rows [features, oracle
    label, choice]): Gaussian features, the label by ``rule(features)`` (default: feature 0 above 0 / 1 → search /
    avoid), the choice always ``normal``."""
    import json

    import numpy as np

    from lidarnav.navigation.behaviours import BEHAVIOURS, FEATURES_DIM

    rule = rule or (lambda f: int(f[0] > 0) + int(f[0] > 1))
    rng = np.random.default_rng(seed)
    with open(path, "w") as fh:
        for _ in range(n_missions):
            tr = []
            for _ in range(steps):
                f = rng.normal(size=FEATURES_DIM).round(4).tolist()
                tr.append([f, BEHAVIOURS[rule(f)], "normal"])
            fh.write(json.dumps({"task": "t", "trace": tr}) + "\n")
    return path


@pytest.fixture
def traces():
    """:func:`write_traces` as a fixture (tests/ is not a package)."""
    return write_traces

