"""Repeatability of the arrival pose (paper 004 §5): two-point and multi-point runs, the summary."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lidarnav.eval.repeatability import (
    DEFAULT_PATHS,
    DEFAULT_TARGETS,
    ROOM_OFFSET,
    Arrival,
    _Session,
    format_table,
    multi_point_runs,
    open_room,
    precision_config,
    summarize,
    two_point_runs,
)


def test_the_room_and_the_targets_fit():
    room = open_room()
    assert room.bounds == (0.0, 0.0, 12.0, 12.0) and len(room.solids) == 4
    for t in (*DEFAULT_TARGETS, *(p for path in DEFAULT_PATHS for p in path)):
        x, y = t[0] + ROOM_OFFSET[0], t[1] + ROOM_OFFSET[1]
        assert 0.9 <= x <= 11.1 and 0.9 <= y <= 11.1, t
    assert len(DEFAULT_PATHS) == 4 and all(len(p) == 6 for p in DEFAULT_PATHS)
    cfg = precision_config()
    assert cfg.localization == "odometry" and cfg.xy_goal_tolerance == 0.05 and cfg.yaw_goal_tolerance == 0.05


def test_ground_truth_localisation_stops_within_the_tolerance():
    arr = two_point_runs(n=2, targets=((3.0, 3.0, math.pi),), localization="ground_truth")
    assert len(arr) == 2
    for a in arr:
        assert a.success, a
        ex, ey, eyaw = a.true_error
        assert math.hypot(ex, ey) <= 0.05 and abs(eyaw) <= 0.06, a  # at rest, after the final in-place turn
        assert a.est_error == pytest.approx(a.true_error)  # the estimate is the truth
        assert 5.0 < a.time_s < 40.0


def test_odometry_runs_report_true_error_with_drift():
    arr = two_point_runs(n=3, targets=((3.0, 3.0, math.pi),), localization="odometry", seed=4)
    assert [a.run for a in arr] == [0, 1, 2] and all(a.success for a in arr)
    for a in arr:
        # the controller reached the goal in its own (odometry) frame ...
        assert math.hypot(*a.est_error[:2]) <= 0.05 and abs(a.est_error[2]) <= 0.06
        # ... and the true error is the estimate's error minus the odometry drift
        assert math.hypot(*a.drift[:2]) > 1e-4
        assert np.allclose(np.subtract(a.est_error, a.true_error), a.drift)
    # every run has its own noise
    assert len({round(a.true_error[0], 6) for a in arr}) == 3
    stats = summarize(arr)
    assert len(stats) == 1 and stats[0].n == 3 and stats[0].success == 3
    te = np.abs(np.array([a.true_error for a in arr]))
    assert stats[0].true_mean == pytest.approx(tuple(te.mean(0)), abs=1e-4)
    assert stats[0].true_max == pytest.approx(tuple(te.max(0)), abs=1e-4)
    assert stats[0].true_std == pytest.approx(tuple(te.std(0)), abs=1e-4)


def test_multi_point_carries_the_localisation_between_legs():
    path = ((2.0, 0.0, 0.0), (2.0, 2.0, math.pi / 2))
    arr = multi_point_runs(n=1, paths=(path,), localization="ground_truth")
    assert [a.leg for a in arr] == [0, 1] and all(a.success for a in arr)
    assert all(a.group == "path 1" for a in arr)
    # the second leg starts from the estimate the first ended with: an estimate 0.3 m off in x is kept,
    # so the robot stops 0.3 m short in truth
    ses = _Session(precision_config("odometry"), "p3dx", ROOM_OFFSET, open_room())
    start = ses.world((0.0, 0.0, 0.0))
    _, _, _, pose, odom = ses.leg(start, (2.0, 0.0, 0.0), 11, None)
    biased = odom + np.array([0.3, 0.0, 0.0])
    res, te, ee, _, _ = ses.leg(pose, (2.0, 2.0, math.pi / 2), 12, biased)
    # the navigator arrived in its own frame; judged on the true pose it stopped off the goal
    assert not res.success and res.reason.startswith("stopped off the goal")
    assert math.hypot(*ee[:2]) <= 0.05
    assert te[0] == pytest.approx(-0.3, abs=0.06)


def test_summary_and_table():
    def arr(group, err):
        return Arrival(group, 0, 0, (0.0, 0.0, 0.0), True, "goal reached", err, err, 10.0, 0.1)

    stats = summarize([arr("a", (0.01, -0.02, 0.03)), arr("a", (-0.03, 0.0, -0.01)), arr("b", (0.0, 0.0, 0.0))])
    assert [s.group for s in stats] == ["a", "b", "all"]
    a = stats[0]
    assert a.true_mean == pytest.approx((0.02, 0.01, 0.02)) and a.true_max == pytest.approx((0.03, 0.02, 0.03))
    assert stats[2].n == 3 and stats[2].drift_mean == 0.0
    table = format_table(stats, "title")
    assert table.splitlines()[0] == "title" and "all" in table.splitlines()[-1]
