"""Frontier and obstacle detection scoring (eval/map_detection.py, issue 20): the matched P/R/F1, the frontier mask,
the truth map of a drive, maps on different origins, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lidarnav.errors import ConfigError
from lidarnav.eval.map_detection import DetectionConfig, frontier_mask, prf, score_maps, truth_map
from lidarnav.navigation.costmap_layers import SensedMap, SensedMapConfig
from lidarnav.sensors.base import Mount
from lidarnav.sensors.lidar import Lidar2D
from lidarnav.world.scene import Scene, Solid


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(-3, 3), st.integers(-3, 3))
def test_a_shifted_copy_matches_within_the_tolerance(seed, dx, dy):
    rng = np.random.default_rng(seed)
    truth = np.zeros((40, 40), bool)
    truth[10:30, 10:30] = rng.random((20, 20)) < 0.2
    if not truth.any():
        truth[20, 20] = True
    det = np.roll(np.roll(truth, dy, axis=0), dx, axis=1)
    shift = math.hypot(dx, dy) * 0.05
    within = prf(det, truth, 0.05, shift)
    assert within["precision"] == within["recall"] == within["f1"] == 1.0
    assert prf(truth, truth, 0.05, 0.0)["f1"] == 1.0


def test_prf_counts_false_alarms_and_misses():
    truth = np.zeros((20, 20), bool)
    truth[5, 2:12] = True  # a 10-cell wall
    det = np.zeros_like(truth)
    det[5, 2:7] = True  # half of it found
    det[15, 15] = True  # one false alarm far away
    r = prf(det, truth, 0.05, 0.0)
    assert r["precision"] == pytest.approx(5 / 6) and r["recall"] == pytest.approx(0.5)
    assert prf(det, truth, 0.05, 0.05)["recall"] == pytest.approx(0.6)  # one more true cell within a cell
    far = np.roll(truth, 3, axis=0)  # the wall drawn 0.15 m off: beyond a 0.1 m tolerance
    assert prf(far, truth, 0.05, 0.1)["f1"] == 0.0 and prf(far, truth, 0.05, 0.15)["f1"] == 1.0
    assert r["f1"] == pytest.approx(2 * (5 / 6) * 0.5 / (5 / 6 + 0.5))
    none = prf(np.zeros_like(truth), truth, 0.05, 0.1)
    assert none["precision"] is None and none["recall"] == 0.0 and none["f1"] == 0.0
    only_false = prf(det, np.zeros_like(truth), 0.05, 0.1)
    assert only_false["recall"] is None and only_false["precision"] == 0.0 and only_false["f1"] == 0.0
    assert prf(np.zeros_like(truth), np.zeros_like(truth), 0.05, 0.1)["f1"] == 1.0
    with pytest.raises(ConfigError, match="shape"):
        prf(det, truth[:10], 0.05, 0.1)


def test_frontier_mask_is_the_free_rim_of_the_unknown_and_drops_short_segments():
    obs = np.zeros((10, 10), bool)
    unk = np.zeros((10, 10), bool)
    unk[:, 6:] = True  # unknown to the east
    obs[0:3, 5] = True  # a wall piece on the rim
    unk[8, 0] = True  # one lonely unknown cell at the edge: its rim is 3 cells
    fr = frontier_mask(obs, unk)
    assert fr[3:, 5].all() and not fr[0:3, 5].any() and not fr[:, 6:].any()
    assert fr[7, 0] and fr[8, 1]
    fr3 = frontier_mask(obs, unk, min_cells=4)
    assert not fr3[7, 0] and not fr3[8, 1] and not fr3[9, 0] and fr3[3:, 5].all()
    with pytest.raises(ConfigError, match="shape"):
        frontier_mask(obs, unk[:5])


def _room() -> Scene:
    sc = Scene(bounds=(-1.0, -1.0, 9.0, 5.0))
    for r in ((-1.0, -1.0, 9.0, -0.8), (-1.0, 4.8, 9.0, 5.0), (-1.0, -1.0, -0.8, 5.0), (8.8, -1.0, 9.0, 5.0)):
        sc.add(Solid.rect(*r))
    sc.add(Solid.rect(3.0, 1.0, 3.5, 3.0))  # a pillar that hides the space behind it
    return sc


def _drive(n: int = 20) -> np.ndarray:
    xs = np.linspace(0.5, 2.0, n)
    return np.column_stack([np.arange(n) * 0.1, xs, np.full(n, 2.0), np.zeros(n), np.zeros(n), np.zeros(n)])


LIDAR = Lidar2D(n_beams=720, max_range=10.0, noise_std=0.02, mount=Mount(0.0, 0.0, 0.3, 0.0))
CFG = SensedMapConfig(resolution=0.05)


def test_the_truth_map_of_a_drive_sees_the_walls_but_not_behind_the_pillar():
    tm = truth_map(_room(), _drive(), LIDAR, CFG, (0.5, 2.0, 2.0, 2.0))
    res, (ox, oy) = CFG.resolution, tm.grid.origin

    def cell(x, y):
        return int(math.floor((y - oy) / res)), int(math.floor((x - ox) / res))

    assert tm.obstacles[cell(3.02, 2.0)] and tm.obstacles[cell(1.0, 4.82)]  # pillar face, north wall
    assert tm.unknown[cell(5.0, 2.0)]  # in the pillar's shadow
    assert not tm.unknown[cell(1.5, 3.0)] and not tm.obstacles[cell(1.5, 3.0)]  # seen free
    # the truth is noise-free even though the robot's scanner is not
    tm2 = truth_map(_room(), _drive(), LIDAR, CFG, (0.5, 2.0, 2.0, 2.0))
    np.testing.assert_array_equal(tm.obstacles, tm2.obstacles)
    with pytest.raises(ConfigError, match="trajectory"):
        truth_map(_room(), np.zeros((0, 6)), LIDAR, CFG, (0, 0, 1, 1))
    bad = _drive()
    bad[3, 1] = np.nan
    with pytest.raises(ConfigError, match="non-finite"):
        truth_map(_room(), bad, LIDAR, CFG, (0, 0, 1, 1))


def test_a_map_from_shifted_poses_scores_lower_than_one_from_the_true_poses():
    """The robot's map from noisy scans at its true poses is near the truth; the same drive with a pose error of
    0.3 m (a drifted estimate) loses obstacle and frontier precision and recall; origins may differ."""
    sc, tr = _room(), _drive()
    from lidarnav.robot import RobotState
    from lidarnav.sensors import packed_for

    def robot_map(offset):
        m = SensedMap(CFG, bounds=(0.0, 0.0, 2.5, 2.5))  # another origin than the truth's
        lid = Lidar2D(LIDAR.config)
        for row in tr:
            s = RobotState(row[1], row[2], row[3], t=row[0])
            scan = lid.read(packed_for(sc), 0, s)
            x, y, _, yaw = lid.mount.world_origin(s)
            m.update((x + offset, y, yaw), scan.ranges, scan.angles, scan.range_min, scan.range_max)
        return m

    truth = truth_map(sc, tr, LIDAR, CFG, (0.5, 2.0, 2.0, 2.0))
    good = score_maps(robot_map(0.0), truth, DetectionConfig(tolerance=0.1))
    off = score_maps(robot_map(0.3), truth, DetectionConfig(tolerance=0.1))
    assert good["obstacle"]["f1"] > 0.9 and good["frontier"]["f1"] > 0.7
    assert off["obstacle"]["f1"] < good["obstacle"]["f1"] - 0.3
    assert off["frontier"]["f1"] < good["frontier"]["f1"] - 0.2
    with pytest.raises(ConfigError, match="resolution"):
        score_maps(SensedMap(SensedMapConfig(resolution=0.1), bounds=(0, 0, 1, 1)), truth)


@pytest.mark.parametrize("kw", [{"tolerance": -0.1}, {"tolerance": float("nan")}, {"min_frontier_cells": 0}])
def test_bad_detection_configs(kw):
    with pytest.raises(ConfigError):
        DetectionConfig(**kw)


def test_eval_detection_refuses_unknown_kinds():
    from lidarnav.eval.map_detection import evaluate

    with pytest.raises(ConfigError, match="atlantis"):
        evaluate(["atlantis"], 1, 0)


def test_local_detection_leaves_the_drift_out_and_its_truth_is_the_drives():
    """A robot whose estimate is 0.3 m off (a constant drift) keeps a map that is right *around itself*: scored
    in its own frame, it matches the truth as well as the robot with the true pose; the global map score drops
    (previous test). The recorder's whole-drive truth is :func:`truth_map`'s."""
    from lidarnav.eval.map_detection import LocalDetectionRecorder
    from lidarnav.robot import RobotState
    from lidarnav.sensors import packed_for

    sc, tr = _room(), _drive()

    def drive(offset):
        rec = LocalDetectionRecorder(radius=2.5, period=0.2)
        m = SensedMap(CFG, bounds=(0.0, 0.0, 2.5, 2.5))
        lid = Lidar2D(LIDAR.config)
        for row in tr:
            s = RobotState(row[1], row[2], row[3], t=row[0])
            scan = lid.read(packed_for(sc), 0, s)
            x, y, _, yaw = lid.mount.world_origin(s)
            m.update((x + offset, y, yaw), scan.ranges, scan.angles, scan.range_min, scan.range_max)
            rec.sample(float(row[0]), m, (row[1] + offset, row[2], row[3]))
        return rec, rec.score(sc, tr, LIDAR, CFG, (0.5, 2.0, 2.0, 2.0)), m

    rec0, good, _ = drive(0.0)
    rec3, off, m3 = drive(0.3)
    assert good["snapshots"] == rec0.snapshots.__len__() >= 3
    assert good["obstacle"]["f1"] > 0.9 and good["frontier"]["f1"] > 0.9
    assert off["obstacle"]["f1"] > good["obstacle"]["f1"] - 0.03
    assert off["frontier"]["f1"] > good["frontier"]["f1"] - 0.05
    glob = score_maps(m3, rec3.truth, DetectionConfig(tolerance=0.1))
    assert glob["obstacle"]["f1"] < off["obstacle"]["f1"] - 0.3
    np.testing.assert_array_equal(rec3.truth.obstacles, truth_map(sc, tr, LIDAR, CFG, (0.5, 2.0, 2.0, 2.0)).obstacles)
    with pytest.raises(ConfigError, match="radius"):
        LocalDetectionRecorder(radius=0.0)


def test_pockets_between_beams_border_no_frontier_but_unexplored_space_does():
    obs = np.zeros((30, 30), bool)
    unk = np.zeros((30, 30), bool)
    unk[:, 20:] = True  # unexplored space east of x = 20
    unk[10, 2:15] = True  # a 1-cell stripe between two beams, inside the explored part
    unk[20:22, 4:12] = True  # and a 2-cell one
    with_pockets = frontier_mask(obs, unk, 3, min_unknown_width=1)
    clean = frontier_mask(obs, unk, 3, min_unknown_width=3)
    assert with_pockets[9, 5] and with_pockets[19, 6] and not clean[9, 5] and not clean[19, 6]
    np.testing.assert_array_equal(clean[:, 19], np.ones(30, bool))  # the real frontier stays, whole
    assert clean.sum() == 30 and not clean[unk].any()
    with pytest.raises(ConfigError, match="min_unknown_width"):
        DetectionConfig(min_unknown_width=0)
