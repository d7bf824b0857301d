"""Fuzz targets of the readers: a small count in the normal test run, ``LIDARNAV_FUZZ_EXAMPLES=N`` for long runs."""

from __future__ import annotations

import os

from .harness import COUNTS, write_report


def pytest_sessionfinish(session, exitstatus):
    out = os.environ.get("LIDARNAV_FUZZ_REPORT")
    if out and COUNTS:
        write_report(out)
