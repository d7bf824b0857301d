"""Correlative scan-to-submap matching (branch and bound) + PL-ICP verification on synthetic scans."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lidarnav.errors import ConfigError, MatchError
from lidarnav.geometry import wrap_angle
from lidarnav.io.g2o import se2_between, se2_compose
from lidarnav.slam.loop_closure import (
    CorrelativeMatcher,
    LoopClosureConfig,
    find_candidates,
    prepare_scan,
    verify_loop,
)

# an asymmetric room: outer walls, boxes and a pillar, as line segments (x0, y0, x1, y1)
_BOXES = [(3, 2, 4.5, 3.2), (-4, -3, -2.5, -1.0), (6, -4, 7.5, -3.6), (-7, 2.5, -6.0, 4.0), (0.5, -4.2, 1.2, -2.8)]


def _segments():
    segs = [(-9, -5, 9, -5), (9, -5, 9, 5), (9, 5, -9, 5), (-9, 5, -9, -5), (2, 5, 2, 3), (-1, -5, -1, -4.0)]
    for x0, y0, x1, y1 in _BOXES:
        segs += [(x0, y0, x1, y0), (x1, y0, x1, y1), (x1, y1, x0, y1), (x0, y1, x0, y0)]
    return np.array(segs, float)


SEGS = _segments()


def scan_at(pose, n=360, fov=2 * math.pi, noise=0.0, rng=None):
    """Points (base frame) of a 2D LiDAR at ``pose`` in the room, ray-cast against the segments."""
    ang = -fov / 2 + fov * (np.arange(n) + 0.5) / n
    th = pose[2] + ang
    d = np.stack([np.cos(th), np.sin(th)], axis=1)
    p0 = SEGS[:, :2]
    e = SEGS[:, 2:] - p0
    o = np.asarray(pose[:2], float)
    # solve o + t d = p0 + u e for every (ray, segment)
    den = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]
    w = p0[None, :, :] - o[None, None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[..., 0] * e[None, :, 1] - w[..., 1] * e[None, :, 0]) / den
        u = (w[..., 0] * d[:, None, 1] - w[..., 1] * d[:, None, 0]) / den
    t = np.where((np.abs(den) > 1e-12) & (u >= 0) & (u <= 1) & (t > 0), t, np.inf)
    r = t.min(axis=1)
    if noise:
        r = r + (rng or np.random.default_rng(0)).normal(0, noise, r.shape)
    ok = np.isfinite(r) & (r < 30)
    return np.stack([r[ok] * np.cos(ang[ok]), r[ok] * np.sin(ang[ok])], axis=1)


def _submap(center, offsets, noise=0.01, seed=0):
    """Scans at ``center ⊕ offset`` merged into the frame of ``center``."""
    rng = np.random.default_rng(seed)
    pts = []
    for off in offsets:
        p = se2_compose(np.asarray(center, float), np.asarray(off, float))
        s = scan_at(p, noise=noise, rng=rng)
        c, sn = math.cos(off[2]), math.sin(off[2])
        pts.append(s @ np.array([[c, sn], [-sn, c]]) + np.asarray(off[:2]))
    return np.concatenate(pts)


CENTER = np.array([0.0, 0.0, 0.3])
OFFSETS = [(0, 0, 0), (0.5, 0.1, 0.05), (-0.5, 0.0, -0.05)]


def _brute_force(m: CorrelativeMatcher, scan, guess, w, angles):
    cfg = m.config
    pts = prepare_scan(scan, cfg)
    best = (-1.0, None)
    for a in angles:
        c, s = math.cos(a), math.sin(a)
        X = c * pts[:, 0] - s * pts[:, 1] + guess[0]
        Y = s * pts[:, 0] + c * pts[:, 1] + guess[1]
        ix = np.floor((X - m.origin[0]) / cfg.resolution).astype(int)
        iy = np.floor((Y - m.origin[1]) / cfg.resolution).astype(int)
        for dx in range(-w, w + 1):
            for dy in range(-w, w + 1):
                sc = m.field[iy + dy, ix + dx].mean()
                if sc > best[0]:
                    best = (sc, (dx, dy, a))
    return best


@pytest.mark.parametrize("depth", [0, 2, 4])
def test_branch_and_bound_is_exact(depth):
    cfg = LoopClosureConfig(linear_window=0.4, angular_window_deg=3.0, depth=depth, min_score=0.0, resolution=0.05)
    m = CorrelativeMatcher(_submap(CENTER, OFFSETS), cfg)
    true = np.array([1.0, 0.5, 0.2])
    scan = scan_at(se2_compose(CENTER, true), noise=0.01)
    guess = true + np.array([0.17, -0.23, 0.02])
    res = m.match(scan, guess)
    assert res.found
    # the same lattice of angles the matcher uses (recovered from its own step rule)
    pts = prepare_scan(scan, cfg)
    dmax = max(float(np.percentile(np.hypot(pts[:, 0], pts[:, 1]), 90)), 3 * cfg.resolution)
    step = math.acos(1 - cfg.resolution**2 / (2 * dmax**2))
    na = math.ceil(math.radians(3.0) / step)
    best, _ = _brute_force(m, scan, guess, 8, guess[2] + step * np.arange(-na, na + 1))
    assert res.score == pytest.approx(best, rel=1e-9)
    assert np.hypot(*(res.pose[:2] - true[:2])) < 0.08


@pytest.mark.parametrize(
    "err",
    [(2.0, -1.5, math.radians(25)), (-2.5, 2.0, math.radians(-28)), (1.0, 2.5, math.radians(10)), (0, 0, 0)],
)
def test_verify_recovers_large_initial_error(err):
    cfg = LoopClosureConfig(linear_window=3.0, angular_window_deg=30.0)
    sub = _submap(CENTER, OFFSETS)
    true = np.array([1.5, -0.8, 0.6])
    scan = scan_at(se2_compose(CENTER, true), noise=0.01, rng=np.random.default_rng(3))
    res = verify_loop(sub, scan, true + np.array(err), cfg)
    assert res.accepted, res.reason
    assert np.hypot(*(res.pose[:2] - true[:2])) < 0.03
    assert abs(wrap_angle(res.pose[2] - true[2])) < math.radians(0.5)
    assert res.score > cfg.min_score and res.inlier_ratio >= cfg.min_inlier_ratio
    assert np.all(np.linalg.eigvalsh(res.cov) > 0)


def test_verify_beats_plain_icp_from_far_guess():
    """ICP alone from a 2 m / 25° off guess does not get there; the correlative stage does."""
    from lidarnav.slam.icp2d import IcpConfig, match_scans

    sub = _submap(CENTER, OFFSETS)
    true = np.array([1.5, -0.8, 0.6])
    scan = scan_at(se2_compose(CENTER, true), noise=0.01)
    guess = true + np.array([2.0, -1.5, math.radians(25)])
    r = match_scans(sub, scan, guess, IcpConfig(max_correspondence_dist=0.5, max_linear_correction=5,
                                                 max_angular_correction_deg=90))
    assert not (r.valid and np.hypot(*(r.pose[:2] - true[:2])) < 0.05)
    assert verify_loop(sub, scan, guess).accepted


@pytest.mark.parametrize("where", [(-6.0, -3.8, 2.0), (7.0, 3.0, -1.0)])
def test_verify_rejects_wrong_place(where):
    """A scan from elsewhere in the room, with the guess claiming it is near the submap, is rejected."""
    sub = _submap(CENTER, OFFSETS)
    scan = scan_at(np.array(where), noise=0.01)
    res = verify_loop(sub, scan, np.array([0.5, 0.2, 0.0]))
    assert not res.accepted and res.reason


def test_window_limits_search():
    """With a window smaller than the error the best pose stays inside the window and is not the truth."""
    cfg = LoopClosureConfig(linear_window=0.5, angular_window_deg=5.0, min_score=0.0)
    m = CorrelativeMatcher(_submap(CENTER, OFFSETS), cfg)
    true = np.array([1.5, -0.8, 0.6])
    scan = scan_at(se2_compose(CENTER, true))
    guess = true + np.array([2.0, 0.0, 0.0])
    res = m.match(scan, guess)
    assert abs(res.pose[0] - guess[0]) <= 0.5 + 1e-9 and abs(res.pose[1] - guess[1]) <= 0.5 + 1e-9
    assert abs(res.pose[0] - true[0]) > 1.0


def test_score_is_mean_likelihood():
    m = CorrelativeMatcher(_submap(CENTER, [(0, 0, 0)], noise=0.0))
    scan = scan_at(CENTER)
    assert m.score(scan, np.zeros(3)) > 0.9
    assert m.score(scan, np.array([0.3, 0.3, 0.2])) < 0.5
    assert m.score(scan + 100.0, np.zeros(3)) == 0.0


def test_find_candidates():
    cfg = LoopClosureConfig(search_radius=2.0, min_keyframe_gap=5, min_time_gap=1.0, max_candidates=2,
                            submap_keyframes=2)
    poses = np.zeros((20, 3))
    poses[:, 0] = np.r_[np.arange(10), np.arange(10)[::-1]] * 1.0
    times = np.arange(20) * 1.0
    c = find_candidates(poses, times, 19, cfg)  # at x=0, back at the start
    assert c and c[0] == 0 and all(abs(poses[k, 0]) <= 2 for k in c)
    assert all(abs(a - b) >= 2 for a in c for b in c if a != b)
    assert find_candidates(poses, times, 4, cfg) == []  # too recent
    assert 0 not in find_candidates(poses, times, 19, cfg, exclude={0})


@pytest.mark.parametrize("kw", [dict(resolution=0.0), dict(depth=-1), dict(min_score=1.5), dict(sigma=-1)])
def test_config_rejects(kw):
    with pytest.raises(ConfigError):
        LoopClosureConfig(**kw)


def test_matcher_needs_points():
    with pytest.raises(MatchError):
        CorrelativeMatcher(np.zeros((3, 2)))
    r = verify_loop(np.zeros((3, 2)), scan_at(CENTER), np.zeros(3))
    assert not r.accepted and "need" in r.reason


def test_relative_pose_convention():
    """Verified pose = new keyframe in the candidate's frame: composing it with the candidate gives the world pose."""
    cand_world = np.array([-2.0, 1.0, -0.4])
    new_world = np.array([-0.5, 0.0, 0.3])
    sub = _submap(cand_world, [(0, 0, 0)])
    scan = scan_at(new_world, noise=0.005)
    guess = se2_between(cand_world, new_world) + np.array([0.8, -0.6, 0.15])
    res = verify_loop(sub, scan, guess)
    assert res.accepted
    np.testing.assert_allclose(se2_compose(cand_world, res.pose)[:2], new_world[:2], atol=0.03)
