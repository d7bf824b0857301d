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
