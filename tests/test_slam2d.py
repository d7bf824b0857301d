"""Full 2D SLAM (run_slam) on a synthetic drifting log and on the Radish intel log."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lidarnav.data import data_path
from lidarnav.errors import ConfigError
from lidarnav.io.g2o import se2_between, se2_compose
from lidarnav.io.laserlog import LaserLog, ScanRecord
from lidarnav.slam.slam2d import SlamConfig, run_slam

_BOXES = [(3, 2, 4.5, 3.2), (-4, -3.4, -2.5, -2.6), (6, -4, 7.5, -3.6), (-7, 2.5, -6.0, 4.0), (0.5, -4.2, 1.2, -2.8),
          (1.5, -0.8, 2.0, -0.5)]


def _segments():
    segs = [(-9, -5, 9, -5), (9, -5, 9, 5), (9, 5, -9, 5), (-9, 5, -9, -5), (2, 5, 2, 3), (-1, -5, -1, -4.0),
            (5, 5, 5.5, 2.5)]
    for x0, y0, x1, y1 in _BOXES:
        segs += [(x0, y0, x1, y0), (x1, y0, x1, y1), (x1, y1, x0, y1), (x0, y1, x0, y0)]
    return np.array(segs, float)


SEGS = _segments()


def _ranges(pose, angles):
    th = pose[2] + angles
    d = np.stack([np.cos(th), np.sin(th)], axis=1)
    p0 = SEGS[:, :2]
    e = SEGS[:, 2:] - p0
    w = p0[None, :, :] - np.asarray(pose[:2])[None, None, :]
    den = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[..., 0] * e[None, :, 1] - w[..., 1] * e[None, :, 0]) / den
        u = (w[..., 0] * d[:, None, 1] - w[..., 1] * d[:, None, 0]) / den
    t = np.where((np.abs(den) > 1e-12) & (u >= 0) & (u <= 1) & (t > 0), t, np.inf)
    return t.min(axis=1)


def _path(laps=2, step=0.1, turn=math.radians(10)):
    corners = [(7.5, 0.5), (7.5, -2.0), (-1.5, -2.0), (-1.5, 0.5)]
    poses = [np.array([-1.5, 0.5, 0.0])]
    for _ in range(laps):
        for cx, cy in corners:
            p = poses[-1]
            goal = math.atan2(cy - p[1], cx - p[0])
            while abs(math.remainder(goal - poses[-1][2], 2 * math.pi)) > 1e-9:
                dth = math.remainder(goal - poses[-1][2], 2 * math.pi)
                q = poses[-1].copy()
                q[2] = math.remainder(q[2] + float(np.clip(dth, -turn, turn)), 2 * math.pi)
                poses.append(q)
            while True:
                p = poses[-1]
                dist = math.hypot(cx - p[0], cy - p[1])
                if dist < 1e-9:
                    break
                s = min(step, dist)
                poses.append(np.array([p[0] + s * math.cos(p[2]), p[1] + s * math.sin(p[2]), p[2]]))
    return np.array(poses)


def synthetic_log(seed=0, laps=2, with_odometry=True, range_noise=0.01):
    """A drifting-odometry log around the synthetic room; returns (log, ground-truth poses)."""
    rng = np.random.default_rng(seed)
    true = _path(laps)
    angles = np.linspace(-math.pi / 2, math.pi / 2, 181)
    odo = true[0].copy()
    scans = []
    for k, p in enumerate(true):
        if k:
            d = se2_between(true[k - 1], true[k])
            d = d * np.array([1.03, 1.0, 1.0]) + np.array([0.0, 0.0, 0.004 * abs(d[0]) / 0.1 + 0.002 * d[2]])
            d = d + rng.normal(0, [0.003, 0.003, 0.002])
            odo = se2_compose(odo, d)
        r = _ranges(p, angles) + rng.normal(0, range_noise, angles.shape)
        r[~np.isfinite(r)] = 80.0
        scans.append(ScanRecord(t=0.1 * k, ranges=r, angles=angles, odom=odo.copy() if with_odometry else np.zeros(3),
                                range_max=80.0))
    return LaserLog(scans, "synthetic", {"has_odometry": with_odometry}), true


def _align_err(est, true):
    """Position error after expressing both trajectories relative to their first pose."""
    a = np.array([se2_between(est[0], p) for p in est])
    b = np.array([se2_between(true[0], p) for p in true])
    return np.linalg.norm(a[:, :2] - b[:, :2], axis=1)


@pytest.fixture(scope="module")
def synth():
    log, true = synthetic_log()
    return log, true, run_slam(log)


def test_synthetic_slam_beats_odometry(synth):
    log, true, res = synth
    assert res.poses.shape == (len(log), 3)
    odo_err = _align_err(log.odometry, true)
    slam_err = _align_err(res.poses, true)
    assert odo_err.max() > 0.5  # the wheel odometry drifts
    assert slam_err.max() < 0.1 and slam_err.mean() < 0.04
    assert len(res.loops) >= 1 and res.loop_attempts >= len(res.loops)
    assert all(lp.kf_to - lp.kf_from >= SlamConfig().loop.min_keyframe_gap for lp in res.loops)


def test_result_structure(synth):
    log, _, res = synth
    kf = res.keyframes
    assert kf[0] == 0 and np.all(np.diff(kf) > 0) and len(res.graph) == len(kf)
    # keyframe scans take exactly their node's pose; other scans ride on their anchor keyframe
    np.testing.assert_allclose(res.poses[kf], res.graph.poses(), atol=1e-12)
    assert np.all(res.anchors[kf] == np.arange(len(kf)))
    assert np.all(np.diff(res.anchors) >= 0)
    assert res.valid.mean() > 0.95
    t = res.timing
    assert t["total_s"] > 0 and t["realtime_factor"] == pytest.approx(log.duration / t["total_s"])
    kinds = {e.kind for e in res.graph.edges}
    assert kinds == {"odometry", "loop"}
    assert all(e.kernel == "cauchy" for e in res.graph.edges if e.kind == "loop")


def test_no_loop_closure_mode():
    log, true = synthetic_log(seed=1, laps=1)
    res = run_slam(log, SlamConfig(loop_closure=False))
    assert res.loops == [] and res.loop_attempts == 0
    assert {e.kind for e in res.graph.edges} == {"odometry"}
    assert _align_err(res.poses, true).max() < 0.3


def test_without_wheel_odometry():
    log, true = synthetic_log(seed=2, laps=1, with_odometry=False)
    res = run_slam(log)
    assert _align_err(res.poses, true).max() < 0.3


def test_progress_callback():
    log, _ = synthetic_log(seed=3, laps=1)
    small = LaserLog(log.scans[:30], "s", dict(log.meta))
    seen = []
    run_slam(small, progress=lambda k, n: seen.append((k, n)))
    assert seen[0] == (0, 30) and seen[-1] == (29, 30) and len(seen) == 30


def test_empty_and_single_scan():
    assert run_slam(LaserLog([])).poses.shape == (0, 3)
    log, _ = synthetic_log(laps=1)
    one = LaserLog(log.scans[:1], "s", dict(log.meta))
    r = run_slam(one)
    np.testing.assert_allclose(r.poses, [log.scans[0].odom])


@pytest.mark.parametrize(
    "kw",
    [dict(kf_dist_linear=-1), dict(loop_kernel="bogus"), dict(fallback_sigma=(0.1, 0, 0.1)), dict(loop_every=0),
     dict(keyframe_epsilon_scale=0)],
)
def test_config_rejects(kw):
    with pytest.raises(ConfigError):
        SlamConfig(**kw)


def test_intel_prefix_meets_targets():
    """First 2500 scans of intel (~8 min of the log, several loops): relation error under the issue's targets."""
    log_path = data_path("radish", "intel.clf.bz2")
    rel_path = data_path("radish", "intel.relations")
    if not log_path.is_file() or not rel_path.is_file():
        pytest.skip(f"Radish intel log {log_path} or {rel_path} not found")
    from lidarnav.io.carmen import read_carmen
    from lidarnav.slam.relations import evaluate_relations, read_relations

    log = read_carmen(log_path, max_scans=2500)
    rels = read_relations(rel_path, log.times)
    assert len(rels) > 300
    res = run_slam(log)
    ev = evaluate_relations(res.poses, rels)
    odo = evaluate_relations(log.odometry, rels)
    assert ev["trans_mean_m"] < 0.05 and ev["rot_mean_deg"] < 1.0
    assert ev["long_gap"]["trans_mean_m"] < 0.1 * odo["long_gap"]["trans_mean_m"]
    assert len(res.loops) > 5
