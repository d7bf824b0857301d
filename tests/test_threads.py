"""``import lidarnav`` selects numba's workqueue threading layer (lidarnav/_threads.py), also when numba was
imported first, and leaves a layer the user chose alone."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

RUN_KERNEL = """
import {first}
import lidarnav
import numba
import numpy as np

@numba.njit(parallel=True)
def twice(a):
    out = np.empty_like(a)
    for i in numba.prange(a.size):
        out[i] = 2.0 * a[i]
    return out

assert twice(np.arange(1000.0))[999] == 1998.0
print(numba.threading_layer())
"""


def _layer(first: str, env_layer: str | None) -> str:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_THREADING_LAYER"}
    if env_layer is not None:
        env["NUMBA_THREADING_LAYER"] = env_layer
    res = subprocess.run(
        [sys.executable, "-c", RUN_KERNEL.format(first=first)], env=env, capture_output=True, text=True, timeout=120
    )
    if res.returncode != 0 and env_layer is not None and "threading layer" in res.stderr.lower():
        pytest.skip(f"numba's {env_layer!r} threading layer is not available here: {res.stderr.strip()[-200:]}")
    assert res.returncode == 0, res.stderr
    return res.stdout.strip().splitlines()[-1]


@pytest.mark.parametrize("first", ["lidarnav", "numba", "torch"])
def test_workqueue_layer_whatever_was_imported_first(first):
    assert _layer(first, None) == "workqueue"


def test_a_layer_the_user_chose_is_kept():
    assert _layer("lidarnav", "omp") == "omp"
