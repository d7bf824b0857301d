"""Paper-000 models: shapes, parameter counts, the Conv1d == Conv2d(k x 3) equivalence, input cleaning,
TorchScript, and a tiny overfit."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from lidarnav.errors import ConfigError
from lidarnav.learning.models import (
    NavCNN,
    NavCNNConfig,
    PfeifferConfig,
    PfeifferNet,
    build_model,
    count_parameters,
    describe,
    model_config_from_dict,
)
from lidarnav.learning.synthetic_il import SyntheticILDataset

torch.set_num_threads(1)


def _inputs(model, batch=4, seed=0):
    g = torch.Generator().manual_seed(seed)
    c = model.config
    if c.kind == "navcnn":
        x = (torch.rand(batch, c.n_points, 3, generator=g) - 0.5) * 12
    else:
        x = torch.rand(batch, c.n_beams, generator=g) * 10
    return x, torch.randn(batch, 3, generator=g) * 3


@pytest.mark.parametrize(
    "kind,size,lo,hi",
    [
        ("navcnn", "paper", 1.85e6, 1.95e6),  # the issue's ~1.9 M
        ("navcnn", "compact", 1.0e5, 3.0e5),
        ("pfeiffer", "paper", 3.5e6, 5.0e6),
        ("pfeiffer", "compact", 1.0e5, 3.0e5),
    ],
)
def test_shapes_and_parameter_counts(kind, size, lo, hi):
    torch.manual_seed(0)
    m = build_model(kind, size)
    n = count_parameters(m)
    assert lo <= n <= hi, f"{kind}/{size}: {n} parameters"
    assert f"{n:,}" in describe(m)
    x, t = _inputs(m, batch=5)
    out = m(x, t)
    assert out.shape == (5, 2) and torch.isfinite(out).all()


def test_navcnn_paper_layout():
    m = NavCNN(NavCNNConfig.preset("paper"))
    # Fig. 5: two conv blocks (conv -> ReLU -> BN), max-pool, ResNet module, average pool
    b1, b2 = m.features[0], m.features[1]
    for b in (b1, b2):
        assert [type(x).__name__ for x in b] == ["Conv1d", "ReLU", "BatchNorm1d"]
    assert b1[0].in_channels == 3 and b1[0].out_channels == 64
    names = [type(x).__name__ for x in m.features]
    assert names[2:] == ["MaxPool1d", "ResBlock1d", "AdaptiveAvgPool1d", "Flatten"]
    # Fig. 7: linear 3 -> 210, then FC 1024 (ReLU), 1024 (ReLU), 512 (linear), 2 (linear)
    assert (m.target_fc.in_features, m.target_fc.out_features) == (3, 210)
    head = [type(x).__name__ for x in m.head]
    assert head == ["Linear", "ReLU", "Linear", "ReLU", "Linear", "Linear"]
    widths = [x.out_features for x in m.head if isinstance(x, torch.nn.Linear)]
    assert widths == [1024, 1024, 512, 2]
    assert m.head[0].in_features == 64 + 210


@pytest.mark.parametrize("width", [3, 10, 30, 105, 210, 300])
def test_target_width_is_configurable(width):
    m = build_model("navcnn", "compact", target_width=width)
    assert m.target_fc.out_features == width
    assert m.head[0].in_features == m.config.channels + width
    x, t = _inputs(m, batch=2)
    assert m(x, t).shape == (2, 2)


def test_pfeiffer_concatenates_raw_target():
    m = PfeifferNet(PfeifferConfig.preset("paper"))
    assert not hasattr(m, "target_fc")
    assert m.head[0].in_features == 64 * 40 + 3
    widths = [x.out_features for x in m.head if isinstance(x, torch.nn.Linear)]
    assert widths == [1024, 1024, 512, 2]
    # all three hidden FC layers have a ReLU
    assert [type(x).__name__ for x in m.head].count("ReLU") == 3


@settings(max_examples=10, deadline=None)
@given(k=st.integers(1, 9), stride=st.integers(1, 4), c_out=st.integers(1, 8), n=st.integers(12, 60))
def test_conv1d_equals_conv2d_over_points_by_coordinates(k, stride, c_out, n):
    """A Conv2d with a (k, 3) kernel on a 1 x N x 3 image == a Conv1d with 3 input channels on (3, N)."""
    torch.manual_seed(k * 100 + stride)
    c2 = torch.nn.Conv2d(1, c_out, (k, 3), stride=(stride, 1), padding=(k // 2, 0))
    c1 = torch.nn.Conv1d(3, c_out, k, stride=stride, padding=k // 2)
    with torch.no_grad():
        c1.weight.copy_(c2.weight[:, 0].permute(0, 2, 1))  # (C, k, 3) -> (C, 3, k)
        c1.bias.copy_(c2.bias)
    pts = torch.randn(2, n, 3)
    y2 = c2(pts[:, None])[..., 0]  # (B, C, L, 1) -> (B, C, L)
    y1 = c1(pts.transpose(1, 2))
    assert y1.shape == y2.shape
    torch.testing.assert_close(y1, y2, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("kind", ["navcnn", "pfeiffer"])
def test_nonfinite_inputs_give_finite_outputs(kind):
    torch.manual_seed(1)
    m = build_model(kind, "compact").eval()
    x, t = _inputs(m, batch=3)
    x[0].view(-1)[::7] = math.nan
    x[1].view(-1)[::5] = math.inf
    t[2, 0] = math.nan
    with torch.inference_mode():
        out = m(x, t)
    assert torch.isfinite(out).all()
    # cleaning is what the model sees: inf range == max_range for the scan model
    if kind == "pfeiffer":
        a = torch.full((1, m.config.n_beams), math.inf)
        b = torch.full((1, m.config.n_beams), m.config.max_range)
        tt = torch.zeros(1, 3)
        with torch.inference_mode():
            torch.testing.assert_close(m(a, tt), m(b, tt))


@pytest.mark.parametrize("kind", ["navcnn", "pfeiffer"])
def test_torchscript_matches_eager(kind):
    torch.manual_seed(2)
    m = build_model(kind, "compact").eval()
    s = torch.jit.script(m)
    x, t = _inputs(m, batch=3, seed=3)
    with torch.inference_mode():
        torch.testing.assert_close(s(x, t), m(x, t))


def test_config_errors_and_round_trip():
    with pytest.raises(ConfigError, match="unknown size"):
        NavCNNConfig.preset("huge")
    with pytest.raises(ConfigError, match="target_width"):
        NavCNNConfig.preset("compact", target_width=0)
    with pytest.raises(ConfigError, match="unknown model kind"):
        build_model("resnet50")
    with pytest.raises(ConfigError, match="kind"):
        model_config_from_dict({"channels": 3})
    c = PfeifferConfig.preset("compact", channels=16)
    assert model_config_from_dict(c.model_dump(mode="json")) == c


@pytest.mark.parametrize("kind", ["navcnn", "pfeiffer"])
def test_overfits_64_samples(kind):
    """The MAE (eq. 3) on 64 fixed synthetic samples must fall well below its starting value."""
    ds = SyntheticILDataset(episodes=4, steps=16, seed=5, n_points=270, n_beams=180)
    field = "cloud" if kind == "navcnn" else "scan"
    a = ds.arrays([field, "target_gt", "cmd"])
    x, t, y = (torch.from_numpy(a[k]) for k in (field, "target_gt", "cmd"))
    torch.manual_seed(0)
    size = {"n_points": 270} if kind == "navcnn" else {"n_beams": 180}
    m = build_model(kind, "compact", channels=8, fc=(64, 64, 32), **size)
    opt = torch.optim.Adam(m.parameters(), lr=3e-3)
    losses = []
    for _ in range(60):
        loss = (m(x, t) - y).abs().mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    first, last = np.mean(losses[:5]), np.mean(losses[-5:])
    assert last < 0.35 * first, f"MAE {first:.3f} -> {last:.3f}"
