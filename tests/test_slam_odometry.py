"""LiDAR odometry (lidarnav.slam.odometry) on a synthetic log and real data, and the ``lidarnav slam`` CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from lidarnav.data import data_path
from lidarnav.errors import ConfigError
from lidarnav.io.laserlog import LaserLog, ScanRecord
from lidarnav.slam.odometry import OdometryConfig, between, compose, has_wheel_odometry, run_odometry

ROOM = [
    [(-6, -4), (7, -4), (7, 3), (2, 3), (2, 5), (-6, 5)],
    [(1, 0), (2, 0), (2, 1), (1, 1)],
    [(-3, 1), (-2.5, 1.5), (-3, 2)],
    [(4, -2), (4.5, -2), (4.5, -1.5), (4, -1.5)],
]


def _segments(polys):
    out = []
    for poly in polys:
        p = np.asarray(poly, float)
        for i in range(len(p)):
            out.append(np.r_[p[i], p[(i + 1) % len(p)]])
    return np.array(out)


SEGS = _segments(ROOM)


def _ranges(pose, angles, rmax=20.0):
    x, y, th = pose
    d = np.stack([np.cos(angles + th), np.sin(angles + th)], 1)
    a, e = SEGS[:, :2], SEGS[:, 2:] - SEGS[:, :2]
    den = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]
    den = np.where(np.abs(den) < 1e-12, np.nan, den)
    w = a[None] - np.array([x, y])[None, None]
    t = (w[..., 0] * e[None, :, 1] - w[..., 1] * e[None, :, 0]) / den
    u = (w[..., 0] * d[:, None, 1] - w[..., 1] * d[:, None, 0]) / den
    with np.errstate(invalid="ignore"):
        t = np.where((t > 1e-9) & (u >= 0) & (u <= 1), t, np.inf).min(1)
    t[t > rmax] = np.inf
    return t


def synthetic_log(n=60, seed=0, odom_noise=(0.02, 0.01), with_odom=True, blind=()):
    """A robot driving an arc through ROOM; odometry drifts (per-step noise in distance and heading)."""
    rng = np.random.default_rng(seed)
    angles = np.linspace(-math.pi, math.pi, 360, endpoint=False)
    truth = [np.array([-4.0, -2.0, 0.2])]
    for _ in range(n - 1):
        truth.append(compose(truth[-1], np.array([0.05, 0.0, 0.015])))
    truth = np.array(truth)
    odom = [truth[0].copy()]
    for k in range(1, n):
        d = between(truth[k - 1], truth[k])
        d = d * np.array([1 + odom_noise[0], 1.0, 1.0]) + np.array([0.0, 0.0, odom_noise[1]]) \
            + rng.normal(0, 0.002, 3)
        odom.append(compose(odom[-1], d))
    scans = []
    for k in range(n):
        r = _ranges(truth[k], angles) + rng.normal(0, 0.005, 360)
        if k in blind:
            r[:] = np.inf
        scans.append(ScanRecord(t=0.2 * k, ranges=r, angles=angles, odom=odom[k] if with_odom else np.zeros(3),
                                range_max=20.0))
    return LaserLog(scans, source="synthetic"), truth


def _drift(poses, truth):
    e = between(between(poses[0], poses[-1]), between(truth[0], truth[-1]))
    return math.hypot(e[0], e[1]), abs(e[2])


@pytest.mark.parametrize("with_odom", [True, False])
def test_scan_matching_beats_drifting_odometry(with_odom):
    log, truth = synthetic_log(with_odom=with_odom)
    assert has_wheel_odometry(log) is with_odom
    res = run_odometry(log)
    assert res.poses.shape == (len(log), 3)
    assert res.valid.all(), res.reasons
    et, er = _drift(res.poses, truth)
    assert et < 0.08 and er < math.radians(1.0)
    if with_odom:
        ot, orr = _drift(log.odometry, truth)
        assert et < 0.5 * ot and er < 0.5 * orr
    # keyframes: a new one roughly every kf_dist_linear of travel, never every scan
    assert 5 < res.keyframe.sum() < len(log)
    assert res.inlier_ratio[1:].min() > 0.5 and np.nanmax(res.mean_error) < 0.05


@pytest.mark.parametrize("kf_lin,kf_ang", [(0.0, 0.0), (0.5, math.radians(30.0))])
def test_keyframe_thresholds(kf_lin, kf_ang):
    log, truth = synthetic_log(n=30)
    res = run_odometry(log, OdometryConfig(kf_dist_linear=kf_lin, kf_dist_angular=kf_ang))
    if kf_lin == 0.0:
        assert res.keyframe.all()
    else:
        assert res.keyframe.sum() <= 30 * 0.05 / 0.5 + 2
    assert _drift(res.poses, truth)[0] < 0.08


def test_invalid_match_falls_back_to_odometry():
    log, truth = synthetic_log(n=30, blind=(10, 11))
    res = run_odometry(log)
    assert not res.valid[10] and not res.valid[11]
    assert "too few points" in res.reasons[10]
    # the blind steps follow the odometry increments exactly
    for k in (10, 11):
        assert np.allclose(between(res.poses[k - 1], res.poses[k]),
                           between(log.scans[k - 1].odom, log.scans[k].odom), atol=1e-9)
    assert res.valid[12:].all()
    assert not res.keyframe[10] and not res.keyframe[11]  # a blind scan never becomes the reference


def test_progress_callback_and_config_errors():
    log, _ = synthetic_log(n=8)
    seen = []
    run_odometry(log, progress=lambda k, p: seen.append(k))
    assert seen == list(range(8))
    with pytest.raises(ConfigError):
        OdometryConfig(kf_dist_linear=-1)
    with pytest.raises(ConfigError):
        OdometryConfig(min_inlier_ratio=2.0)
    empty = run_odometry(LaserLog([]))
    assert empty.poses.shape == (0, 3)


def _mit(n):
    p = data_path("radish", "mit-csail.clf.bz2")
    if not p.is_file():
        pytest.skip(f"mit-csail log {p} not found")
    from lidarnav.io.carmen import read_carmen

    return read_carmen(p, max_scans=n), data_path("radish", "mit-csail.relations")


def test_real_log_short_gap_relations_improve():
    from lidarnav.slam.relations import evaluate_relations, read_relations

    log, rp = _mit(600)
    rels = read_relations(rp, log.times)
    res = run_odometry(log)
    odo = evaluate_relations(log.odometry, rels)["short_gap"]
    sm = evaluate_relations(res.poses, rels)["short_gap"]
    assert sm["relations"] > 50
    assert sm["rot_mean_deg"] < 0.5 * odo["rot_mean_deg"]
    assert sm["trans_mean_m"] < 0.05
    assert res.valid.mean() > 0.95


# ------------------------------------------------------------------------------------------------ CLI

runner = CliRunner()


def _app():
    from lidarnav.cli import app

    return app


def _write_clf(path, log):
    lines = []
    for s in log.scans:
        r = np.where(np.isfinite(s.ranges), s.ranges, 81.91)
        # FLASER holds 180 deg: write the front half of the 360-beam synthetic scan
        front = (s.angles >= -math.pi / 2) & (s.angles < math.pi / 2)
        vals = " ".join(f"{v:.3f}" for v in r[front])
        o = " ".join(f"{v:.6f}" for v in (*s.odom, *s.odom))
        lines.append(f"FLASER {front.sum()} {vals} {o} {1000 + s.t:.6f} host {s.t:.6f}\n")
    path.write_text("".join(lines))


@pytest.mark.parametrize("mode", ["odometry", "scan-matching"])
def test_cli_eval_json_last_line(tmp_path, mode):
    log, truth = synthetic_log(n=40)
    clf = tmp_path / "s.clf"
    _write_clf(clf, log)
    rel = tmp_path / "s.relations"
    rows = []
    for i, j in [(0, 1), (5, 6), (10, 30), (2, 39)]:
        d = between(truth[i], truth[j])
        rows.append(f"{1000 + 0.2 * i:.6f} {1000 + 0.2 * j:.6f} {d[0]:.6f} {d[1]:.6f} 0 0 0 {d[2]:.6f}\n")
    rel.write_text("".join(rows))
    r = runner.invoke(_app(), ["slam", "eval", str(clf), str(rel), "--mode", mode, "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.output.strip().splitlines()[-1])
    for k in ("relations", "trans_mean_m", "trans_std_m", "rot_mean_deg", "rot_std_deg", "realtime_factor"):
        assert k in out
    assert out["relations"] == 4 and out["short_gap"]["relations"] == 2 and out["long_gap"]["relations"] == 2
    if mode == "scan-matching":
        assert out["trans_mean_m"] < 0.08
    else:
        assert out["trans_mean_m"] > 0.05  # the drifting odometry
    r2 = runner.invoke(_app(), ["slam", "eval", str(clf), str(rel), "--mode", mode])
    assert "short gap" in r2.output and json.loads(r2.output.strip().splitlines()[-1])["relations"] == 4


def test_cli_run_writes_map_poses_and_ros_map(tmp_path):
    log, _ = synthetic_log(n=25)
    clf = tmp_path / "s.clf"
    _write_clf(clf, log)
    png, poses, yml = tmp_path / "m.png", tmp_path / "p.txt", tmp_path / "m.yaml"
    r = runner.invoke(_app(), ["slam", "run", str(clf), "-o", str(png), "--poses", str(poses), "--ros-map", str(yml)])
    assert r.exit_code == 0, r.output
    rows = np.loadtxt(poses)
    assert rows.shape == (25, 4) and np.allclose(rows[:, 0], 1000 + 0.2 * np.arange(25))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert yml.is_file() and yml.with_suffix(".pgm").is_file()
    assert not (tmp_path / "p.txt.partial").exists()
    from lidarnav.world.importers import load_ros_map

    assert len(load_ros_map(yml).solids) > 10


def test_cli_errors(tmp_path):
    bad = tmp_path / "b.clf"
    bad.write_text("FLASER 3 1 2\n")
    r = runner.invoke(_app(), ["slam", "run", str(bad), "-o", str(tmp_path / "m.png"), "--poses",
                               str(tmp_path / "p.txt")])
    assert r.exit_code == 2 and "line 1" in r.output
    r = runner.invoke(_app(), ["slam", "eval", str(tmp_path / "missing.clf"), str(tmp_path / "x.relations")])
    assert r.exit_code == 2 and "file not found" in r.output


def test_cli_run_ros_bag(tmp_path):
    bag = data_path("ros1_bag_hokuyo_scan_tools", "laser_scan_matcher_demo.bag")
    if not bag.is_file():
        pytest.skip(f"demo bag {bag} not found")
    r = runner.invoke(_app(), ["slam", "run", str(bag), "-o", str(tmp_path / "m.png"), "--poses",
                               str(tmp_path / "p.txt"), "--max-scans", "60"])
    assert r.exit_code == 0, r.output
    rows = np.loadtxt(tmp_path / "p.txt")
    assert rows.shape == (60, 4) and np.all(np.isfinite(rows))
    assert json.loads(r.output.strip().splitlines()[-1])["match_valid_ratio"] > 0.9


def test_stale_odometry_is_not_counted_twice():
    """Odometry that repeats a reading for several scans and then jumps (mit-csail) must not derail the guess."""
    log, truth = synthetic_log(n=45, odom_noise=(0.0, 0.0))
    for k, s in enumerate(log.scans):
        s.odom = log.scans[k - k % 4].odom.copy() if k % 4 else s.odom
    res = run_odometry(log, OdometryConfig(icp=OdometryConfig().icp.replace(max_linear_correction=0.12)))
    assert res.stale_odometry >= 30
    assert res.valid.all(), res.reasons
    assert _drift(res.poses, truth)[0] < 0.08
