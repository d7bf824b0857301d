"""Short-term point memory (lidarnav.learning.memory): geometry, selection rule, offline == online."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lidarnav.errors import ConfigError
from lidarnav.learning.memory import MemoryBuffer, MemoryConfig, dataset_memory, lidar_poses, memory_points


def _cloud(points, n=8):
    pts = np.asarray(points, np.float32).reshape(-1, 3)
    return np.resize(pts, (n, 3)).astype(np.float32)


def test_a_low_box_seen_earlier_is_remembered_where_it_now_is():
    cfg = MemoryConfig(points=4, steps=5, radius=2.0)
    # 1 s ago the robot stood 1.0 m further back and saw a low point 1.6 m ahead (z = -0.5: below the cone at 0.6 m)
    past = _cloud([[1.6, 0.2, -0.4]])
    mem = memory_points(past[None], np.array([[-1.0, 0.0, 0.0]]), np.array([0.0, 0.0, 0.0]), cfg)
    assert mem.shape == (4, 3)
    np.testing.assert_allclose(mem, np.tile([0.6, 0.2, -0.4], (4, 1)), atol=1e-6)


@pytest.mark.parametrize(
    ("point", "kept"),
    [
        ([0.6, 0.0, -0.4], True),  # below the lowest beam at 0.6 m: -0.6 * tan15 = -0.16 (-0.02 margin)
        ([0.6, 0.0, 0.0], False),  # the sweep sees it now
        ([2.5, 0.0, -0.44], False),  # outside the radius
        ([1.5, 0.0, -0.43], True),  # -1.5 * 0.268 - 0.02 = -0.42
        ([1.5, 0.0, -0.41], False),  # on the lowest ring's cone: the sweep sees it now
    ],
)
def test_selection_keeps_only_near_points_the_sweep_cannot_see(point, kept):
    cfg = MemoryConfig(points=2, steps=3)
    mem = memory_points(_cloud([point])[None], np.zeros((1, 3)), np.zeros(3), cfg)
    assert bool(np.any(mem != 0)) is kept


def test_rotation_moves_points_into_the_current_frame():
    cfg = MemoryConfig(points=1, steps=1, radius=3.0)
    # the robot has turned +90 deg since: a point that was 1 m ahead is now 1 m to its right (y = -1)
    mem = memory_points(_cloud([[1.0, 0.0, -0.4]])[None], np.zeros((1, 3)), np.array([0.0, 0.0, math.pi / 2]), cfg)
    np.testing.assert_allclose(mem[0], [0.0, -1.0, -0.4], atol=1e-6)


def test_reduction_is_even_over_azimuth_and_pads_by_repetition():
    cfg = MemoryConfig(points=3, steps=1, radius=3.0)
    angles = np.linspace(-3.0, 3.0, 12)
    pts = np.stack([np.cos(angles), np.sin(angles), np.full(12, -0.4)], axis=1)
    mem = memory_points(pts[None].astype(np.float32), np.zeros((1, 3)), np.zeros(3), cfg)
    got = np.arctan2(mem[:, 1], mem[:, 0])
    np.testing.assert_allclose(got, angles[[0, 4, 8]], atol=1e-5)
    few = memory_points(pts[None, :2].astype(np.float32), np.zeros((1, 3)), np.zeros(3), MemoryConfig(points=5))
    np.testing.assert_allclose(np.arctan2(few[:, 1], few[:, 0]), angles[[0, 1, 0, 1, 0]], atol=1e-5)


def test_nothing_to_remember_gives_zeros_and_nan_points_are_ignored():
    cfg = MemoryConfig(points=3)
    assert not memory_points(np.zeros((0, 8, 3)), np.zeros((0, 3)), np.zeros(3), cfg).any()
    bad = _cloud([[np.nan, 0.0, -0.4], [0.5, np.inf, -0.4]])
    assert not memory_points(bad[None], np.zeros((1, 3)), np.zeros(3), cfg).any()


def test_lidar_poses_compose_the_mount():
    p = lidar_poses(np.array([[1.0, 2.0, math.pi / 2]]), (0.5, 0.0, 0.1))
    np.testing.assert_allclose(p[0], [1.0, 2.5, math.pi / 2 + 0.1], atol=1e-12)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 8), st.integers(1, 40))
def test_offline_dataset_memory_equals_the_online_buffer(seed, steps, n):
    """The training set's memory and the controller's memory are the same numbers for the same tour."""
    rng = np.random.default_rng(seed)
    cfg = MemoryConfig(points=16, steps=steps, radius=2.0)
    clouds = rng.uniform([-2, -2, -0.45], [2, 2, 0.2], (n, 32, 3)).astype(np.float32)
    poses = np.cumsum(rng.normal(0, [0.05, 0.05, 0.05], (n, 3)), axis=0)
    t = np.arange(n) * 0.1
    episode = (np.arange(n) >= n // 2).astype(np.int32)  # two tours: memory never crosses
    off = dataset_memory(clouds, poses, episode, t, cfg)
    buf = MemoryBuffer(cfg)
    for i in range(n):
        if i == n // 2:
            buf.reset()
        np.testing.assert_array_equal(buf.step(float(t[i]), clouds[i], poses[i]), off[i])
    assert not off[0].any() and not off[n // 2].any()


def test_the_buffer_forgets_inputs_older_than_the_horizon_and_after_time_goes_back():
    cfg = MemoryConfig(points=2, steps=10, dt=0.1)
    buf = MemoryBuffer(cfg)
    low = _cloud([[0.5, 0.0, -0.4]])
    buf.step(0.0, low, np.zeros(3))
    assert buf.step(0.1, np.zeros((8, 3), np.float32), np.zeros(3)).any()
    assert len(buf) == 2
    assert not MemoryBuffer(cfg).step(0.0, low, np.zeros(3)).any()
    buf.step(5.0, np.zeros((8, 3), np.float32), np.zeros(3))  # 5 s later: the low point is forgotten
    assert len(buf) == 1
    buf.step(1.0, np.zeros((8, 3), np.float32), np.zeros(3))  # time went back: everything forgotten
    assert len(buf) == 1


def test_bad_configs_and_shapes_are_refused():
    with pytest.raises(ConfigError, match="points"):
        MemoryConfig(points=0)
    with pytest.raises(ConfigError, match="radius"):
        MemoryConfig(radius=0.0)
    with pytest.raises(ConfigError, match="clouds"):
        memory_points(np.zeros((2, 8, 3)), np.zeros((1, 3)), np.zeros(3), MemoryConfig())
    with pytest.raises(ConfigError, match="non-finite pose"):
        dataset_memory(np.zeros((2, 8, 3)), np.full((2, 3), np.nan), np.zeros(2), np.arange(2.0), MemoryConfig())


def test_training_with_memory_and_the_controller_use_the_longer_input(tmp_path):
    import torch

    from lidarnav.learning.il_controller import ILController
    from lidarnav.learning.train_il import load_weights, train
    from lidarnav.planning.base import Goal, Observation

    cfg = {
        "dataset": "synthetic",
        "synthetic": {"episodes": 4, "steps": 12},
        "model": {"kind": "navcnn", "size": "compact", "overrides": {"memory_points": 24, "memory_steps": 4}},
        "epochs": 1,
        "batch_size": 8,
        "checkpoint_dir": str(tmp_path / "run"),
        "progress": False,
        "torchscript": False,
    }
    train(cfg, log=lambda *_: None)
    model, _ = load_weights(tmp_path / "run" / "best.pt")
    assert model.config.input_points == 1080 + 24
    ctl = ILController(model=str(tmp_path / "run" / "best.pt"), jit=False)
    rng = np.random.default_rng(0)
    seen = []
    orig = ctl._net.forward

    def spy(x, t):
        seen.append(tuple(x.shape))
        return orig(x, t)

    ctl._net.forward = spy
    for k in range(3):
        cloud = rng.uniform([-3, -3, -0.4], [3, 3, 1.0], (1080, 3)).astype(np.float32)
        obs = Observation(t=0.1 * k, pose=(0.1 * k, 0.0, 0.0), extra={"cloud": cloud, "cloud_preprocessed": True})
        ctl.act(obs, Goal(5.0, 0.0))
    assert seen == [(1, 1104, 3)] * 3
    assert len(ctl._memory) == 3
    ctl.reset()
    assert len(ctl._memory) == 0
    assert isinstance(model, torch.nn.Module)
