"""Paper 000 §IV.B augmentation: D4 transforms of clouds and scans, paper/consistent labels, segment merging and
Table 1's counts."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lidarnav.errors import CheckpointError, ConfigError
from lidarnav.learning.augment import (
    TRANSFORM_NAMES,
    TRANSFORMS,
    affine,
    augment_dataset,
    merge_targets,
    merged,
    scan_permutation,
    table1_counts,
    transform_targets,
)
from lidarnav.learning.dataset import (
    SAMPLE_FIELDS,
    SCAN_BINS,
    TURN_LEFT,
    TURN_RIGHT,
    Manifest,
    ShardEntry,
    open_dataset,
    relative_targets,
    synthetic_tour,
    write_shard,
)
from lidarnav.perception.projection import scan_from_cloud
from lidarnav.pointcloud import PointCloud


@pytest.mark.parametrize("name", TRANSFORM_NAMES)
def test_scan_permutation_matches_transformed_cloud(name):
    """Points at the bin centres: the scan of the transformed cloud is the permuted scan of the cloud."""
    rng = np.random.default_rng(1)
    a = -math.pi + (np.arange(SCAN_BINS) + 0.5) * (2 * math.pi / SCAN_BINS)
    r = rng.uniform(0.5, 9.0, SCAN_BINS)
    xyz = np.column_stack([r * np.cos(a), r * np.sin(a), np.zeros(SCAN_BINS)]).astype(np.float32)
    scan = scan_from_cloud(PointCloud(xyz), (-0.1, 0.1), SCAN_BINS, 2 * math.pi, 10.0).ranges
    M = TRANSFORMS[name]
    xyz2 = xyz.copy()
    xyz2[:, :2] = (xyz[:, :2].astype(np.float64) @ M.T).astype(np.float32)
    scan2 = scan_from_cloud(PointCloud(xyz2), (-0.1, 0.1), SCAN_BINS, 2 * math.pi, 10.0).ranges
    p = scan_permutation(name)
    assert sorted(p.tolist()) == list(range(SCAN_BINS))
    assert np.allclose(scan2, scan[p], atol=1e-5)


def test_transforms_form_the_group():
    mats = list(TRANSFORMS.values())
    assert len({tuple(np.rint(m).astype(int).ravel()) for m in mats}) == 8
    for a in mats:
        for b in mats:
            assert any(np.allclose(a @ b, c) for c in mats)
    assert sum(np.linalg.det(m) < 0 for m in mats) == 4


@pytest.mark.parametrize("name", TRANSFORM_NAMES)
def test_paper_mode_keeps_labels(name):
    arrays, _ = synthetic_tour(12, seed=2)
    out = affine(arrays, name, "paper")
    for k in ("target_gt", "target_odom", "cmd", "behaviour", "pose_gt", "segment", "episode"):
        assert np.array_equal(out[k], arrays[k]), k
    M = TRANSFORMS[name]
    assert np.allclose(out["cloud"][..., :2], arrays["cloud"][..., :2] @ M.T.astype(np.float32), atol=1e-5)
    assert np.array_equal(out["cloud"][..., 2], arrays["cloud"][..., 2])
    assert np.array_equal(out["scan"], arrays["scan"][:, scan_permutation(name)])
    assert (out["aug"] == TRANSFORM_NAMES.index(name)).all() and (out["merged"] == 0).all()
    assert np.array_equal(arrays["cloud"], synthetic_tour(12, seed=2)[0]["cloud"])  # input untouched


def test_consistent_mirror_flips_turns():
    arrays, _ = synthetic_tour(40, seed=4)
    out = affine(arrays, "flip_lr", "consistent")
    assert np.array_equal(out["cmd"][:, 0], arrays["cmd"][:, 0])
    assert np.array_equal(out["cmd"][:, 1], -arrays["cmd"][:, 1])
    for k in ("target_gt", "target_odom"):
        assert np.allclose(out[k][:, 0], arrays[k][:, 0])
        assert np.allclose(out[k][:, 1], -arrays[k][:, 1])
        assert np.allclose(np.cos(out[k][:, 2]), np.cos(arrays[k][:, 2]), atol=1e-6)
        assert np.allclose(np.sin(out[k][:, 2]), -np.sin(arrays[k][:, 2]), atol=1e-6)
    b, nb = arrays["behaviour"], out["behaviour"]
    assert (nb[b == TURN_LEFT] == TURN_RIGHT).all() and (nb[b == TURN_RIGHT] == TURN_LEFT).all()
    assert np.array_equal(nb[(b != TURN_LEFT) & (b != TURN_RIGHT)], b[(b != TURN_LEFT) & (b != TURN_RIGHT)])
    # a rotation keeps ω and the behaviour, rotates the target by 90°
    rot = affine(arrays, "rot90", "consistent")
    assert np.array_equal(rot["cmd"], arrays["cmd"]) and np.array_equal(rot["behaviour"], arrays["behaviour"])
    assert np.allclose(rot["target_gt"][:, 0], -arrays["target_gt"][:, 1], atol=1e-5)
    assert np.allclose(rot["target_gt"][:, 1], arrays["target_gt"][:, 0], atol=1e-5)


def test_unknown_transform_and_mode():
    arrays, _ = synthetic_tour(3)
    with pytest.raises(ConfigError, match="unknown transform"):
        affine(arrays, "shear", "paper")
    with pytest.raises(ConfigError, match="mode"):
        affine(arrays, "rot90", "labels")


@settings(max_examples=60, deadline=None)
@given(st.sampled_from(TRANSFORM_NAMES), st.floats(-20, 20), st.floats(-20, 20), st.floats(-math.pi, math.pi))
def test_transform_targets_is_a_rigid_map_of_the_goal_pose(name, x, y, th):
    """Transforming C_d equals transforming the goal pose's position and heading vector: distance kept, a point
    ahead of the goal along its heading maps to a point ahead of the new goal along the new heading."""
    M = TRANSFORMS[name]
    t = np.array([[x, y, th]])
    o = transform_targets(t, M)[0]
    assert math.hypot(o[0], o[1]) == pytest.approx(math.hypot(x, y), abs=1e-9)
    ahead = M @ np.array([x + math.cos(th), y + math.sin(th)])
    assert np.allclose(ahead, [o[0] + math.cos(o[2]), o[1] + math.sin(o[2])], atol=1e-9)


@pytest.mark.parametrize("closed", [True, False])
def test_merge_targets_waypoint_after_next(closed):
    arrays, meta = synthetic_tour(120, n_segments=6, seed=5, closed=closed)
    stops = meta["waypoints"]
    idx, tgt = merge_targets(arrays, stops, closed, meta["legs_ok"])
    seg = arrays["segment"]
    if closed:
        assert len(idx) == 120  # every segment has a successor: after F -> A comes A -> B
        assert (tgt[seg[idx] == 5] == 1).all() and (tgt[seg[idx] < 5] == seg[idx][seg[idx] < 5] + 2).all()
    else:
        # only segments whose successor was driven to its end: segments 0..3 of the 5 driven
        assert len(idx) == int(np.sum(seg < meta["legs_ok"] - 1)) and seg[idx].max() == meta["legs_ok"] - 2
        assert (tgt == seg[idx] + 2).all()
    m = merged(arrays, stops, closed, meta["legs_ok"])
    assert np.allclose(m["target_gt"], relative_targets(arrays["pose_gt"][idx], stops[tgt]), atol=1e-5)
    assert np.allclose(m["target_odom"], relative_targets(arrays["pose_odom"][idx], stops[tgt]), atol=1e-5)
    assert (m["merged"] == 1).all() and np.array_equal(m["cmd"], arrays["cmd"][idx])
    # merged targets lie further away than the originals (stop s+2 beyond stop s+1 on the circle of stops)
    d0 = np.hypot(*arrays["target_gt"][idx, :2].T)
    d1 = np.hypot(*m["target_gt"][:, :2].T)
    assert d1.mean() > d0.mean()


def test_merge_commutes_with_consistent_transform():
    arrays, meta = synthetic_tour(30, seed=6)
    stops = meta["waypoints"]
    a = merged(arrays, stops, True, 6, "flip_lr", "consistent")
    b = affine(merged(arrays, stops, True, 6), "flip_lr", "consistent")
    for k in SAMPLE_FIELDS:
        assert np.allclose(a[k], b[k]), k


@pytest.mark.parametrize("scale", [125, 625])
def test_table1_counts_at_scale(tmp_path, scale):
    """15,625 -> 125,000 -> 250,000, at 1/scale: stage 1 is x8, stage 2 (closed tours) x2, exactly."""
    assert table1_counts(15_625) == {"recorded": 15_625, "stage1_affine": 125_000, "stage2_merging": 250_000}
    n = 15_625 // scale
    src = tmp_path / "src"
    man = Manifest()
    sizes = [n // 3, n // 3, n - 2 * (n // 3)]
    for i, k in enumerate(sizes):
        arrays, meta = synthetic_tour(k, seed=i, episode=i)
        info = write_shard(src / f"e{i}.npz", arrays, meta)
        man.upsert(ShardEntry(file=f"e{i}.npz", kind="synthetic", seed=i, episode=i, **info))
    man.save(src)
    c = augment_dataset(src, tmp_path / "dst", "consistent")
    want = table1_counts(n)
    assert (c["recorded"], c["stage1_affine"], c["stage2_merging"]) == tuple(want.values())
    ds = open_dataset(tmp_path / "dst")
    assert len(ds) == want["stage2_merging"] and ds.skipped == [] and len(ds.shards) == 3 * 8
    a = ds.arrays(["aug", "merged", "episode"])
    assert np.bincount(a["aug"]).tolist() == [2 * n] * 8 and int(a["merged"].sum()) == 8 * n
    assert ds.manifest.kind == "augmented" and ds.manifest.config["table1"]["stage2_merging"] == 16 * n


def test_augment_identity_copy_equals_input_and_skips_bad(tmp_path):
    src = tmp_path / "src"
    man = Manifest()
    for i in range(2):
        arrays, meta = synthetic_tour(10, seed=i, episode=i)
        info = write_shard(src / f"e{i}.npz", arrays, meta)
        man.upsert(ShardEntry(file=f"e{i}.npz", kind="synthetic", seed=i, episode=i, **info))
    man.save(src)
    b = (src / "e1.npz").read_bytes()
    (src / "e1.npz").write_bytes(b[:1000])
    c = augment_dataset(src, tmp_path / "dst", "paper", ["identity", "rot90"], merge=False)
    assert c["recorded"] == 10 and c["stage1_affine"] == 20 and c["skipped_inputs"] == 1
    ds = open_dataset(tmp_path / "dst")
    a = ds.arrays(list(SAMPLE_FIELDS) + ["aug"])
    orig = synthetic_tour(10, seed=0, episode=0)[0]
    ident = a["aug"] == 0
    for k in SAMPLE_FIELDS:
        assert np.array_equal(a[k][ident], orig[k]), k
    assert "e1.npz" in ds.manifest.config["skipped_inputs"][0]["file"]
    with pytest.raises(ConfigError, match="differ"):
        augment_dataset(src, src)
    (src / "e0.npz").write_bytes(b[:1000])
    with pytest.raises(CheckpointError, match="no usable shard"):
        augment_dataset(src, tmp_path / "dst2")
