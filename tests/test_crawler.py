"""Paper 004's tracked crawler preset: eq. 6 (virtual track spacing d_LR), its tie to the realism layer's
yaw slip, and the limits of the paper's tests (1 m/s, 1.5 rad/s)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lidarnav.errors import ConfigError
from lidarnav.robot import PRESETS, TrackModel, preset, track_model
from lidarnav.sim.realism import realism_for
from lidarnav.world.scene import Scene


def test_crawler_preset_limits_and_realism_name():
    cfg = preset("crawler")
    assert cfg.name == "crawler" and cfg.max_v == 1.0 and cfg.max_omega == 1.5
    assert cfg.footprint == "rect" and cfg.lidar_mount[2] > cfg.height
    # the realism preset is found by the robot's name and carries the same slip as the track model
    tm = track_model(cfg)
    assert realism_for(cfg.name).yaw_slip_mean == pytest.approx(tm.yaw_slip)
    assert tm.gauge == pytest.approx(cfg.wheel_base)


def test_eq6_virtual_track_spacing_by_hand():
    tm = TrackModel(gauge=0.42, yaw_slip=0.15)
    assert tm.d_lr == pytest.approx(0.42 / 0.85)
    v, w = tm.twist(0.4, 0.6)
    assert v == pytest.approx(0.5) and w == pytest.approx(0.2 / tm.d_lr)
    # r_c = v / ω = (v_l + v_r) d_LR / (2 (v_r − v_l))
    assert tm.turn_radius(0.4, 0.6) == pytest.approx(v / w) == pytest.approx(1.0 * tm.d_lr / 0.4)
    assert tm.turn_radius(0.5, 0.5) == math.inf
    for v, w in [(0.7, 0.3), (0.0, 1.5), (-0.2, -1.0)]:
        assert tm.twist(*tm.track_speeds(v, w)) == pytest.approx((v, w))
    # no slip: d_LR is the gauge (a wheeled differential drive)
    assert TrackModel(0.42, 0.0).d_lr == pytest.approx(0.42)


def test_track_model_validation():
    with pytest.raises(ConfigError, match="gauge"):
        TrackModel(0.0)
    with pytest.raises(ConfigError, match="yaw_slip"):
        TrackModel(0.4, 0.6)
    with pytest.raises(ConfigError, match="track model"):
        track_model(PRESETS["p3dx"])


def test_simulated_crawler_turns_at_eq6_yaw_rate_on_average():
    """Tracks commanded for a rigid yaw rate ω_w turn the body at about (1 − s) ω_w = (v_r − v_l) / d_LR:
    the realism layer's per-episode yaw slip is eq. 6's d_LR."""
    from lidarnav.sim.simulator import Simulator

    cfg = preset("crawler")
    tm = track_model(cfg)
    scene = Scene(bounds=(-10.0, -10.0, 10.0, 10.0))
    ratios = []
    for seed in range(12):
        sim = Simulator(scene, cfg, {}, dt=0.1, realism=realism_for("crawler").with_(seed=seed))
        sim.reset((0.0, 0.0, 0.0))
        body, wheel = 0.0, 0.0
        for _ in range(30):
            r = sim.step((0.3, 1.0))
            body += r.state.omega
            wheel += r.state.wheel_twist()[1]
        ratios.append(body / wheel)
    ratios = np.array(ratios)
    assert ratios.mean() == pytest.approx(1.0 - tm.yaw_slip, abs=0.06)
    assert ratios.std() > 0.02  # the floor varies from episode to episode
    assert np.all(ratios < 1.0 + 0.1)
