"""Shared pytest fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest

from lidarnav.data import data_root


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """The dataset folder; the test is skipped when it is missing."""
    root = data_root()
    if not root.is_dir():
        pytest.skip(f"dataset folder not found at {root}; set LIDARNAV_DATA")
    return root
