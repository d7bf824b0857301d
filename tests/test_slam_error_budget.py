"""benchmarks/slam_error_budget.py: the relation error budget on poses whose errors are known."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from lidarnav.geometry import se2_between
from lidarnav.slam.relations import Relations


def _budget():
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "slam_error_budget.py"
    spec = importlib.util.spec_from_file_location("slam_error_budget", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.budget


def _track(n=200):
    t = np.arange(n, dtype=float)
    th = np.where(t < 100, 0.0, 0.02 * (t - 100))  # straight, then a slow turn
    x = np.cumsum(0.1 * np.cos(th))
    y = np.cumsum(0.1 * np.sin(th))
    return t, np.column_stack([x, y, th])


def _rels(poses, gap=15):
    i = np.arange(0, len(poses) - gap, 3)
    j = i + gap
    return Relations(i.astype(float), j.astype(float), i, j, se2_between(poses[i], poses[j]))


@pytest.mark.parametrize("scale", [1.0, 1.03])
def test_budget_sees_a_scale_error_and_nothing_else(scale):
    budget = _budget()
    t, truth = _track()
    rels = _rels(truth)
    est = truth.copy()
    est[:, :2] *= scale  # positions stretched: every straight relation reads `scale` long
    b = budget(est, rels, t)
    assert b["straight_length_ratio"]["median"] == pytest.approx(scale, abs=1e-6)
    if scale == 1.0:
        assert b["mean_m"] < 1e-9 and b["mean_share_above"]["0.2"] == 0.0
    else:
        assert b["median_m"] == pytest.approx(0.03 * 1.5, rel=0.05)  # 3 % of the 1.5 m relations
    assert sum(r["relations"] for r in b["by_rotation"]) == len(rels)


def test_budget_puts_a_jump_in_the_share_above_and_the_worst_list():
    budget = _budget()
    t, truth = _track()
    rels = _rels(truth)
    est = truth.copy()
    est[150:, 1] += 1.0  # a 1 m jump at scan 150: only relations across it are wrong
    b = budget(est, rels, t)
    across = int(np.sum((rels.i < 150) & (rels.j >= 150)))
    assert b["mean_share_above"]["0.5"] == pytest.approx(across * 1.0 / len(rels), rel=1e-6)
    assert b["median_m"] < 1e-9 and b["worst"][0]["error_m"] == pytest.approx(1.0, abs=1e-6)
    assert 135 <= b["worst"][0]["t1_s"] < 150 <= b["worst"][0]["t2_s"]
