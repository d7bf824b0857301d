"""Deskew parameter selection (paper 001 §3.4): the distortion fitness of a simulated VLP-16 sequence recorded
while driving and turning with an uncalibrated gyro is smallest near the true gyro bias / scale / clock offset,
and the selected parameters leave less distortion against ground truth than no calibration."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lidarnav.errors import ConfigError
from lidarnav.geometry import se2_between
from lidarnav.perception.deskew_fit import (
    DEFAULT_BOUNDS,
    DeskewSequence,
    DistortionFitness,
    distortion_error,
    relative_poses,
    select_parameters,
    twists,
)
from lidarnav.sim.deskew_record import record_sequence, true_params

TRUE = np.array([0.04, 0.03, -0.02])  # errors that add up at the start (ω rising)


@pytest.fixture(scope="module")
def rec():
    return record_sequence("warehouse", 1, n_sweeps=3, params=TRUE)


def test_true_params_are_seeded_and_inside_the_search_box():
    a, b = true_params(5), true_params(6)
    assert np.array_equal(a, true_params(5)) and not np.array_equal(a, b)
    for p in (a, b):
        assert all(lo < v < hi for v, (lo, hi) in zip(p, DEFAULT_BOUNDS, strict=True))


def test_preintegration_at_the_true_parameters_matches_the_simulator(rec):
    seq, truth = rec
    rel = relative_poses(seq, TRUE)
    true_rel = se2_between(truth.poses[:-1], truth.poses[1:])
    assert np.allclose(rel[:, :2], true_rel[:, :2], atol=0.01)  # wheel slip noise only
    assert np.allclose(rel[:, 2], true_rel[:, 2], atol=2e-3)  # gyro noise only
    assert np.allclose(twists(seq, TRUE)[:, 1], truth.twists[:, 1], atol=0.02)
    # without the correction the yaw increments are off by about (k ω + b) Δt
    assert np.abs(relative_poses(seq, np.zeros(3))[:, 2] - true_rel[:, 2]).max() > 2e-3


def test_fitness_is_smallest_near_the_truth(rec):
    seq, _ = rec
    fit = DistortionFitness(seq)
    f_true = fit(TRUE)
    assert 0 < f_true < 0.05
    assert fit(np.zeros(3)) > f_true * 1.2
    for j, step in enumerate((0.05, 0.08, 0.03)):
        for sgn in (-1, 1):
            x = TRUE.copy()
            x[j] += sgn * step
            assert fit(x) > f_true * 1.1, (j, sgn)
    assert fit(TRUE) == f_true  # deterministic


def test_distortion_against_ground_truth(rec):
    seq, truth = rec
    raw = distortion_error(seq, None, truth.twists)
    nominal = distortion_error(seq, np.zeros(3), truth.twists)
    exact = distortion_error(seq, TRUE, truth.twists)
    assert raw > 0.05 > nominal > 3 * exact  # driving + turning bends the sweep by decimetres
    assert exact < 0.005  # the gyro's white noise only


@pytest.mark.slow
def test_bd_goa_selects_parameters_that_remove_the_distortion(rec):
    seq, truth = rec
    x, res = select_parameters(seq, "bd-goa", population=10, iterations=12, seed=0)
    assert res.evaluations == 130 and res.history[-1] <= res.history[0]
    assert distortion_error(seq, x, truth.twists) < 0.5 * distortion_error(seq, np.zeros(3), truth.twists)
    # bias and scale error trade off along a valley (ω varies little over three sweeps): the yaw rate they give
    # at the stamps is what must be right
    assert np.abs(twists(seq, x)[:, 1] - truth.twists[:, 1]).max() < 0.02


def test_bad_input(rec):
    seq, _ = rec
    fit = DistortionFitness(seq)
    with pytest.raises(ConfigError, match="finite"):
        fit([math.nan, 0.0, 0.0])
    with pytest.raises(ConfigError, match="gyro_scale > -0.5"):
        fit([0.0, -0.7, 0.0])
    with pytest.raises(ConfigError, match="at least 2 sweeps, got 1"):
        DeskewSequence(seq.clouds[:1], *(getattr(seq, f) for f in ("imu_stamps", "gyro_z", "odo_times", "odo_v")),
                       seq.mount, seq.elevations, seq.n_azimuth)  # fmt: skip
    bare = tuple(c.__class__(c.xyz, {"ring": c.ring}, c.frame, c.stamp) for c in seq.clouds)
    with pytest.raises(ConfigError, match=r"clouds\[0\] needs the per-point fields 't' and 'ring'"):
        DeskewSequence(bare, seq.imu_stamps, seq.gyro_z, seq.odo_times, seq.odo_v, seq.mount, seq.elevations, 1800)
    with pytest.raises(ConfigError, match="column_step 7 must divide n_azimuth 1800"):
        DistortionFitness(seq, column_step=7)
    with pytest.raises(ConfigError, match="cap <= gate"):
        DistortionFitness(seq, cap=2.0, gate=1.0)


def test_recorder_rejects_bad_settings():
    with pytest.raises(ConfigError, match="n_sweeps >= 2 and imu_rate > 0, got 1, 200.0"):
        record_sequence("street", 0, n_sweeps=1)
    with pytest.raises(ConfigError, match="imu_rate > 0"):
        record_sequence("street", 0, imu_rate=-5.0)
