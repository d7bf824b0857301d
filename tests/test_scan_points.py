"""The planar scan as an ordered point block of the NavCNN input (lidarnav.learning.scan_points): geometry,
mirror symmetry, training == controller input, warm start across input changes."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from lidarnav.errors import CheckpointError, ConfigError
from lidarnav.learning.dataset import SCAN_BINS
from lidarnav.learning.models import NavCNNConfig
from lidarnav.learning.scan_points import scan_points

DIVISORS = [1, 2, 90, 180, 360, 720]
ranges = arrays(np.float32, SCAN_BINS, elements=st.floats(0.0, 12.0, width=32))


@settings(max_examples=40, deadline=None)
@given(scan=ranges, k=st.sampled_from(DIVISORS), r_max=st.floats(0.5, 10.0))
def test_each_point_is_its_groups_nearest_return_at_the_groups_centre_bearing(scan, k, r_max):
    p = scan_points(scan, k, r_max, z=0.25)
    assert p.shape == (k, 3) and p.dtype == np.float32
    want = np.minimum(scan.reshape(k, -1).min(axis=1), np.float32(r_max))
    np.testing.assert_allclose(np.hypot(p[:, 0], p[:, 1]), want, rtol=1e-5, atol=1e-5)
    centre = -math.pi + (np.arange(k) + 0.5) * 2 * math.pi / k
    far = want > 1e-3
    d = np.angle(np.exp(1j * (np.arctan2(p[far, 1], p[far, 0]) - centre[far])))
    assert np.abs(d).max(initial=0.0) < 1e-4
    assert (p[:, 2] == np.float32(0.25)).all()


@settings(max_examples=40, deadline=None)
@given(scan=ranges, k=st.sampled_from(DIVISORS))
def test_the_mirrored_scene_gives_the_reversed_block_with_y_negated(scan, k):
    """Bin i of the mirrored scan is bin 719 - i of the scan (centres symmetric about 0): the block of the
    mirrored scan is the block reversed with y -> -y — what ``mirror_batch`` does to the input's tail."""
    from lidarnav.learning.train_il import mirror_batch

    a, b = scan_points(scan, k), scan_points(scan[::-1], k)
    np.testing.assert_allclose(b, (a * [1, -1, 1])[::-1], atol=1e-5)
    x = torch.from_numpy(np.concatenate([np.random.default_rng(0).normal(size=(10, 3)), a]).astype(np.float32))[None]
    mx, _, _ = mirror_batch(x, torch.zeros(1, 3), torch.zeros(1, 2), torch.tensor([True]), "navcnn", True, k)
    np.testing.assert_allclose(mx[0, -k:].numpy(), b, atol=1e-5)
    np.testing.assert_array_equal(mx[0, :10].numpy(), x[0, :10].numpy() * [1, -1, 1])  # the head: y only


def test_no_return_and_non_finite_bins_read_the_clip_range_and_batches_keep_their_shape():
    s = np.full((2, 4, SCAN_BINS), 10.0, np.float32)
    s[0, 0, :4] = [np.nan, np.inf, 7.0, 0.4]
    p = scan_points(s, 180, r_max=6.0)
    assert p.shape == (2, 4, 180, 3)
    r = np.hypot(p[..., 0], p[..., 1])
    assert r[0, 0, 0] == pytest.approx(0.4, abs=1e-6) and np.allclose(r.reshape(-1)[1:], 6.0, atol=1e-5)


@pytest.mark.parametrize(
    "args, match",
    [((np.zeros(719), 360), "720 bins"), ((np.zeros(720), 7), "divide"), ((np.zeros(720), 0), "divide"),
     ((np.full(720, -1.0), 360), "negative"), ((np.zeros(720), 360, float("nan")), "r_max")],
)
def test_bad_scans_and_sizes_are_refused(args, match):
    with pytest.raises(ConfigError, match=match):
        scan_points(*args)


def test_config_counts_the_block_and_refuses_a_size_that_does_not_divide_the_scan():
    c = NavCNNConfig.preset("compact-memory-scan")
    assert (c.memory_points, c.scan_points, c.input_points) == (192, 360, 1080 + 192 + 360)
    with pytest.raises(ConfigError, match="divide"):
        NavCNNConfig.preset("compact", scan_points=100)


def _train(tmp_path, name, overrides, **extra):
    from lidarnav.learning.train_il import train

    cfg = {"dataset": "synthetic", "synthetic": {"episodes": 4, "steps": 10}, "epochs": 1, "batch_size": 8,
           "threads": 1, "progress": False, "torchscript": False, "checkpoint_dir": str(tmp_path / name),
           "model": {"kind": "navcnn", "size": "compact", "overrides": {"channels": 8, "fc": [32, 32, 16],
                                                                         **overrides}}, **extra}
    return train(cfg, log=lambda *a: None), str(tmp_path / name / "best.pt")


def test_training_builds_the_block_from_the_scan_field_and_the_controller_feeds_the_same(tmp_path):
    from lidarnav.learning.dataset import synthetic_tour
    from lidarnav.learning.il_controller import ILController
    from lidarnav.planning.base import Goal, Observation

    _, w = _train(tmp_path, "scan", {"scan_points": 90, "memory_points": 16, "memory_steps": 3})
    ctl = ILController(model=w, jit=False, stop_at_goal=False)
    seen = []
    fwd = ctl._net.forward
    ctl._net.forward = lambda x, t: (seen.append(x[0].numpy().copy()), fwd(x, t))[1]
    a, _ = synthetic_tour(3, seed=2)
    for i in range(3):
        obs = Observation(0.1 * i, (0.0, 0.0, 0.0),
                          extra={"cloud": a["cloud"][i], "cloud_preprocessed": True, "scan_bins": a["scan"][i]})
        ctl.act(obs, Goal(4.0, 1.0))
        assert seen[-1].shape == (1080 + 16 + 90, 3)
        np.testing.assert_array_equal(seen[-1][:1080], a["cloud"][i])
        np.testing.assert_array_equal(seen[-1][-90:], scan_points(a["scan"][i], 90))
    # a preprocessed cloud without its sweep's scan: the robot stops and says why
    cmd = ctl.act(Observation(1.0, (0.0, 0.0, 0.0), extra={"cloud": a["cloud"][0], "cloud_preprocessed": True}),
                  Goal(4.0, 1.0))
    assert (cmd.v, cmd.omega) == (0.0, 0.0) and "scan_bins" in ctl.last_info["stopped"]
    bad = ctl.act(Observation(1.1, (0.0, 0.0, 0.0), extra={"cloud": a["cloud"][0], "cloud_preprocessed": True,
                                                            "scan_bins": np.zeros(10)}), Goal(4.0, 1.0))
    assert (bad.v, bad.omega) == (0.0, 0.0) and "shape" in ctl.last_info["stopped"]


def test_the_controller_bins_a_raw_sweep_exactly_as_the_expert_recorded_it():
    """Evaluation passes the raw sweep: the controller's scan of it must be the dataset's ``scan`` field."""
    from lidarnav.learning.expert import ExpertConfig, ExpertTourer
    from lidarnav.learning.il_controller import ILController
    from lidarnav.learning.models import NavCNN
    from lidarnav.pointcloud import PointCloud

    rng = np.random.default_rng(3)
    xyz = rng.uniform([-8, -8, -0.7], [8, 8, 0.8], (20_000, 3)).astype(np.float32)
    ctl = ILController(model_object=NavCNN(NavCNNConfig.preset("compact", scan_points=360)), jit=False)
    rec = ExpertTourer.__new__(ExpertTourer)  # scan_of reads the config only
    rec.config = ExpertConfig()
    np.testing.assert_array_equal(ctl._scan_from_cloud(xyz, SCAN_BINS), rec.scan_of(PointCloud(xyz)))


def test_init_from_may_lengthen_the_input_but_not_change_a_layer(tmp_path):
    from lidarnav.learning.train_il import load_weights

    _, w0 = _train(tmp_path, "base", {})
    _, w1 = _train(tmp_path, "longer", {"scan_points": 180}, init_from=w0, lr=1e-12)
    a, _ = load_weights(w0)
    b, _ = load_weights(w1)
    assert b.config.scan_points == 180 and a.config.scan_points == 0
    pa = {k: v for k, v in a.state_dict().items() if "running" not in k and "num_batches" not in k}
    assert all(torch.allclose(pa[k], b.state_dict()[k], atol=1e-6) for k in pa)
    with pytest.raises(CheckpointError, match="another model config"):
        _train(tmp_path, "wider", {"channels": 16}, init_from=w0)
