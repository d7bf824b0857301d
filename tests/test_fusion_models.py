"""Paper 002 fusion networks: Table 1-4 shapes, no biases, the gate dropout, the checked loader."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from lidarnav.errors import CheckpointError, SensorError
from lidarnav.learning.fusion.models import (
    ARCHS,
    FusionNet,
    GateDropout,
    Normalizer,
    build_fusion,
    check_inputs,
    load_fusion,
    save_fusion,
)

torch.set_num_threads(1)


def _stats() -> Normalizer:
    return Normalizer((100.0, 110.0, 120.0), (50.0, 51.0, 52.0), (3.0,), (2.0,))


@pytest.mark.parametrize("arch", ARCHS)
def test_paper_trunk_sizes_and_no_bias(arch):
    with torch.device("meta"):
        m = build_fusion(arch)
    assert not any("bias" in k for k in m.state_dict())
    convs = [x for x in m.cam if isinstance(x, torch.nn.Conv2d)]
    assert [c.out_channels for c in convs] == [16, 16, 32, 32, 48, 48, 64, 64]
    assert all(c.kernel_size == (3, 3) and c.stride == (1, 1) for c in convs)
    n = sum(p.numel() for p in m.parameters())
    # the paper's counts minus its FC bias terms (see the module docstring)
    assert n == {"emb": 4_753_290, "conemb": 9_242_506, "gated": 4_802_272, "gated_dropout": 4_802_272}[arch]


def test_flatten_sizes_match_table1():
    m = build_fusion("emb", size="paper")
    with torch.no_grad():
        assert m.cam(torch.zeros(1, 3, 120, 160)).shape == (1, 5120)
        assert m.lid(torch.zeros(1, 1, 900, 16)).shape == (1, 3648)
        assert m.cam[:-1](torch.zeros(1, 3, 120, 160)).shape == (1, 64, 8, 10)
        assert m.lid[:-1](torch.zeros(1, 1, 900, 16)).shape == (1, 64, 57, 1)


def test_gate_dropout_never_drops_both_and_draws_three_states():
    torch.manual_seed(0)
    d = GateDropout(0.5).train()
    out = d(torch.ones(30000, 2))
    kept = out > 0
    assert kept.any(dim=1).all()  # "both off" excluded
    pats = kept[:, 0].int() * 2 + kept[:, 1].int()
    freq = torch.bincount(pats, minlength=4).float() / len(pats)
    assert freq[0] == 0 and all(abs(float(f) - 1 / 3) < 0.02 for f in freq[1:])
    assert torch.allclose(out[kept], torch.full_like(out[kept], 2.0))  # kept weights scaled by 1 / (1 - p)
    assert torch.equal(d.eval()(torch.ones(5, 2)), torch.ones(5, 2))


def test_zero_modality_is_gated_out_exactly():
    torch.manual_seed(1)
    m = build_fusion("gated", size="compact").eval()
    cam, lid = torch.zeros(2, 3, 120, 160), torch.randn(2, 1, 900, 16)
    with torch.no_grad():
        e_c, e_l = m.embeddings(cam, lid)
        assert torch.count_nonzero(e_c) == 0  # no biases: an absent (zero) input gives a zero embedding
        y = m(cam, lid)
        g = m.last_gates
        assert torch.allclose(y, m.head(g[:, 1:] * e_l)[:, 0], rtol=1e-5, atol=0)
        # and the output depends on the LiDAR, not on a camera that is absent
        y2 = m(cam, torch.randn(2, 1, 900, 16))
        assert float((y - y2).abs().max()) > 1e-2 * float(y.abs().max())


def test_save_load_roundtrip_and_refusals(tmp_path):
    torch.manual_seed(2)
    m = build_fusion("gated_dropout", size="compact").eval()
    p = save_fusion(tmp_path / "w.pt", m, _stats(), {"note": "x"})
    m2, st, meta = load_fusion(p, expect_arch="gated_dropout")
    assert st == _stats() and meta["note"] == "x"
    c, lid = torch.randn(1, 3, 120, 160), torch.randn(1, 1, 900, 16)
    with torch.no_grad():
        assert torch.equal(m(c, lid), m2(c, lid))
    with pytest.raises(CheckpointError, match="expected 'gated'"):
        load_fusion(p, expect_arch="gated")
    side = json.loads(p.with_suffix(".json").read_text())
    side["stats"]["lidar_std"] = [9.0]
    p.with_suffix(".json").write_text(json.dumps(side))
    with pytest.raises(CheckpointError, match="stats differ"):
        load_fusion(p)
    side["stats"]["lidar_std"] = [1.0, 2.0]
    p.with_suffix(".json").write_text(json.dumps(side))
    with pytest.raises(CheckpointError, match="lidar_std must hold 1"):
        load_fusion(p)
    # a paper-size state under a compact config is refused with the shapes named
    big = torch.load(p, weights_only=True)
    big["config"]["size"] = "paper"
    torch.save(big, tmp_path / "b.pt")
    with pytest.raises(CheckpointError, match="shape of"):
        load_fusion(tmp_path / "b.pt")


def test_normalizer_fit_and_bad_stats():
    rng = np.random.default_rng(0)
    cam = rng.uniform(0, 255, (4, 3, 12, 16)).astype(np.float32)
    lid = rng.uniform(0, 10, (4, 1, 90, 16)).astype(np.float32)
    st = Normalizer.fit(cam, lid)
    a, b = st.apply(cam, lid)
    assert np.allclose(a.mean(axis=(0, 2, 3)), 0, atol=1e-4) and np.allclose(a.std(axis=(0, 2, 3)), 1, atol=1e-3)
    assert abs(float(b.mean())) < 1e-4
    with pytest.raises(CheckpointError, match="camera_std must be > 0"):
        Normalizer((0.0,) * 3, (0.0, 1.0, 1.0), (0.0,), (1.0,))


def test_check_inputs_names_the_field():
    cam = np.zeros((120, 160, 3), np.uint8)
    lid = np.zeros((1, 900, 16), np.float32)
    a, b = check_inputs(cam, lid)
    assert a.shape == (1, 3, 120, 160) and b.shape == (1, 1, 900, 16)
    with pytest.raises(SensorError, match="camera frame is missing"):
        check_inputs(None, lid)
    with pytest.raises(SensorError, match="lidar range image has shape"):
        check_inputs(cam, np.zeros((16, 900)))
    bad = lid.copy()
    bad[0, 3, 4] = np.nan
    with pytest.raises(SensorError, match="1 NaN"):
        check_inputs(cam, bad)
    assert isinstance(build_fusion("emb", size="compact"), FusionNet)
