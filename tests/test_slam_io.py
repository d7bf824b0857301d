"""Laser-log readers (CARMEN, ROS1 bags), the suffix dispatcher and the Kuemmerle relations metric."""

from __future__ import annotations

import bz2
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lidarnav.data import data_path
from lidarnav.errors import LogFileError
from lidarnav.io.carmen import read_carmen
from lidarnav.io.laserlog import read_laser_log
from lidarnav.io.rosbag import interpolate_poses, read_rosbag
from lidarnav.slam.relations import Relations, evaluate_relations, read_relations, relation_errors

RADISH = data_path("radish")


def _need(path):
    if not path.is_file():
        pytest.skip(f"dataset file {path} not found")
    return path


def _flaser(ranges, laser, odom, t):
    r = " ".join(f"{v:.3f}" for v in ranges)
    p = " ".join(f"{v:.6f}" for v in (*laser, *odom))
    return f"FLASER {len(ranges)} {r} {p} {t:.6f} host {t + 0.01:.6f}\n"


def _carmen_text():
    lines = ["# CARMEN Logfile\n", "PARAM robot_front_laser_max 30.0 1.0 host 1.0\n",
             "ODOM 0.0 0.0 0.0 0 0 0 1.000000 host 1.0\n", "SYNC foo 1.0 host 1.0\n", "\n"]
    odom1, odom2 = (1.0, 2.0, 0.5), (1.2, 2.1, 0.6)
    # laser 0.1 m ahead of the robot
    las = [(o[0] + 0.1 * math.cos(o[2]), o[1] + 0.1 * math.sin(o[2]), o[2]) for o in (odom1, odom2)]
    lines.append(_flaser([1.0] * 180, las[0], odom1, 10.5))
    lines.append("ODOM 1.1 2.0 0.5 0 0 0 10.600000 host 1.0\n")
    lines.append(_flaser([2.0] * 179 + [81.91], las[1], odom2, 10.7))
    return "".join(lines)


def test_carmen_flaser_fields(tmp_path):
    p = tmp_path / "a.clf"
    p.write_text(_carmen_text())
    log = read_carmen(p)
    assert len(log) == 2
    s0, s1 = log.scans
    assert s0.t == pytest.approx(10.5) and s1.t == pytest.approx(10.7)  # ipc_timestamp, not the logger time
    assert np.allclose(s0.odom, [1.0, 2.0, 0.5])
    assert np.allclose(s0.laser_offset, [0.1, 0.0, 0.0], atol=1e-6)
    assert s0.angles[0] == pytest.approx(-math.pi / 2)
    assert np.allclose(np.diff(s0.angles), math.radians(1.0))  # 180 beams: 1 deg
    assert s0.range_max == 30.0  # from PARAM
    assert s1.valid_mask().sum() == 179  # 81.91 = no return
    assert log.meta["odom"].shape == (2, 4)
    assert log.meta["tags"]["SYNC"] == 1
    # base-frame points are offset by the laser position
    assert np.allclose(s0.points("base")[90], [1.1, 0.0], atol=0.02)


def test_carmen_bz2_equals_plain(tmp_path):
    txt = _carmen_text()
    (tmp_path / "a.clf").write_text(txt)
    (tmp_path / "a.clf.bz2").write_bytes(bz2.compress(txt.encode()))
    a, b = read_carmen(tmp_path / "a.clf"), read_carmen(tmp_path / "a.clf.bz2")
    assert np.array_equal(a.times, b.times)
    assert all(np.array_equal(x.ranges, y.ranges) for x, y in zip(a.scans, b.scans, strict=True))
    assert len(read_laser_log(tmp_path / "a.clf.bz2")) == 2


@pytest.mark.parametrize("n,step", [(181, math.pi / 180), (361, math.pi / 360), (360, math.pi / 360)])
def test_carmen_beam_spacing(tmp_path, n, step):
    p = tmp_path / "b.clf"
    p.write_text(_flaser([1.0] * n, (0, 0, 0), (0, 0, 0), 1.0))
    s = read_carmen(p).scans[0]
    assert s.angles[0] == pytest.approx(-math.pi / 2)
    assert np.allclose(np.diff(s.angles), step)


def test_carmen_robotlaser1(tmp_path):
    n = 5
    rng = " ".join(["1.5"] * n)
    lx, ly = 1.0 + 0.22 * math.cos(0.3), 2.0 + 0.22 * math.sin(0.3)  # laser 0.22 m ahead of the robot
    line = (f"ROBOTLASER1 0 -0.5 1.0 0.25 20.0 0.01 0 {n} {rng} 0 "
            f"{lx:.9f} {ly:.9f} 0.3 1.0 2.0 0.3 0.1 0.0 0.5 0.5 0.2 123.456 host 1.0\n")
    p = tmp_path / "r.clf"
    p.write_text(line)
    s = read_carmen(p).scans[0]
    assert s.t == pytest.approx(123.456)
    assert np.allclose(s.angles, -0.5 + 0.25 * np.arange(n))
    assert s.range_max == 20.0
    assert np.allclose(s.odom, [1.0, 2.0, 0.3])
    assert np.allclose(s.laser_offset, [0.22, 0.0, 0.0], atol=1e-8)


@pytest.mark.parametrize(
    "bad,needle",
    [
        ("FLASER x 1 2 3\n", "not an integer"),
        ("FLASER 3 1.0 2.0\n", "need at least"),
        ("FLASER 3 1.0 abc 2.0 0 0 0 0 0 0 1.0 h 1.0\n", "'abc' is not a number"),
        ("ODOM 1 2\n", "ODOM"),
        ("FLASER 2 1.0 1.0 0 0 0 0 0 nan 1.0 h 1.0\n", "not finite"),
        ("PARAM robot_front_laser_max many 1 h 1\n", "not a number"),
    ],
)
def test_carmen_bad_line_names_file_and_line(tmp_path, bad, needle):
    p = tmp_path / "bad.clf"
    p.write_text(_carmen_text() + bad)
    with pytest.raises(LogFileError) as ei:
        read_carmen(p)
    assert ei.value.line == _carmen_text().count("\n") + 1
    assert needle in str(ei.value) and "bad.clf" in str(ei.value)


def test_carmen_missing_and_empty(tmp_path):
    with pytest.raises(LogFileError, match="file not found"):
        read_carmen(tmp_path / "nope.clf")
    (tmp_path / "e.clf").write_text("# nothing\nODOM 0 0 0 0 0 0 1 h 1\n")
    with pytest.raises(LogFileError, match="no FLASER"):
        read_carmen(tmp_path / "e.clf")
    with pytest.raises(LogFileError, match="unknown laser log"):
        read_laser_log(tmp_path / "x.txt")


@settings(max_examples=30, deadline=None)
@given(
    ranges=st.lists(st.floats(0.1, 79.0, allow_nan=False), min_size=3, max_size=60),
    pose=st.tuples(*[st.floats(-100, 100, allow_nan=False)] * 2, st.floats(-3.1, 3.1)),
    t=st.floats(0, 2e9),
)
def test_carmen_round_trip(tmp_path_factory, ranges, pose, t):
    p = tmp_path_factory.mktemp("rt") / "r.clf"
    p.write_text(_flaser(ranges, pose, pose, t))
    s = read_carmen(p).scans[0]
    assert np.allclose(s.ranges, np.round(ranges, 3), atol=1e-9)
    assert np.allclose(s.odom, np.round(pose, 6), atol=1e-9)
    assert s.t == pytest.approx(round(t, 6), abs=1e-6)
    assert np.allclose(s.laser_offset, 0.0, atol=1e-5)


def test_real_carmen_logs_counts():
    # its parse time (budget 20 s) is measured by benchmarks/bench_budgets.py, not here
    path = _need(RADISH / "intel.clf.bz2")
    log = read_carmen(path)
    assert len(log) == 13631 and log.scans[0].ranges.shape == (180,)
    assert log.meta["odom"].shape[0] == 26915
    # scans stay in file order: intel's ipc timestamps jitter backwards 631 times, the file order is the true one
    assert np.mean(np.diff(log.times) >= 0) > 0.95
    assert np.linalg.norm(np.diff(log.odometry[:, :2], axis=0), axis=1).sum() < 600.0
    mit = read_carmen(_need(RADISH / "mit-csail.clf.bz2"))
    assert len(mit) == 1988 and mit.scans[0].ranges.shape == (361,)
    assert np.ptp(mit.odometry[:, 0]) > 1.0  # odometry comes from inside FLASER
    clinic = read_carmen(_need(RADISH / "fr-clinic_robotlaser.clf.bz2"), max_scans=50)
    assert clinic.scans[0].ranges.shape[0] in (180, 181)
    assert clinic.scans[0].laser_offset[0] == pytest.approx(0.22, abs=1e-3)
    fr = read_carmen(_need(RADISH / "fr079.clf.bz2"), max_scans=50)
    assert fr.scans[0].laser_offset[0] == pytest.approx(-0.04, abs=1e-3)  # robot_frontlaser_offset -0.04
    assert fr.scans[0].range_max == pytest.approx(80.99)


# ------------------------------------------------------------------------------------------- ROS bags


def test_old_index_demo_bag():
    log = read_rosbag(_need(data_path("ros1_bag_hokuyo_scan_tools", "laser_scan_matcher_demo.bag")))
    assert log.meta["reader"] == "sequential"
    assert len(log) >= 278 and log.duration >= 27.6
    assert log.meta["has_odometry"] is False and np.all(log.odometry == 0)
    s = log.scans[0]
    assert s.ranges.shape[0] > 600 and s.angles[0] < -1.5
    assert s.valid_mask().sum() > 300


def test_bag_matches_carmen_log():
    bag = read_rosbag(_need(data_path("rosbags", "mit-csail.sort.bag")))
    clf = read_carmen(_need(RADISH / "mit-csail.clf.bz2"))
    assert bag.meta["scan_topic"] == "/scan" and bag.meta["odom_topic"] == "/odom"
    assert len(bag) == len(clf)
    assert np.abs(bag.times - clf.times).max() < 1e-6
    assert np.abs(bag.odometry - clf.odometry).max() < 1e-5
    assert np.nanmax(np.abs(bag.scans[5].ranges - clf.scans[5].ranges)) < 1e-4


def _write_bag(path, n_scan=10, n_odom=21, with_odom=True):
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    T = ts.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]

    def stamp(t):
        return Time(sec=int(t), nanosec=int(round((t - int(t)) * 1e9)))

    with Writer(path) as w:
        cs = w.add_connection("/base_scan", "sensor_msgs/msg/LaserScan", typestore=ts)
        co = w.add_connection("/wheel_odom", "nav_msgs/msg/Odometry", typestore=ts) if with_odom else None
        for k in range(n_scan):
            t = 100.0 + 0.1 * k + 0.05
            m = T["sensor_msgs/msg/LaserScan"](
                header=Header(seq=k, stamp=stamp(t), frame_id="laser"), angle_min=-1.0, angle_max=1.0,
                angle_increment=0.5, time_increment=0.0, scan_time=0.1, range_min=0.1, range_max=10.0,
                ranges=np.full(5, 2.0 + k, dtype=np.float32), intensities=np.zeros(0, dtype=np.float32))
            w.write(cs, int(t * 1e9), ts.serialize_ros1(m, "sensor_msgs/msg/LaserScan"))
        for k in range(n_odom if with_odom else 0):
            t = 100.0 + 0.05 * k
            yaw = 0.1 * k
            P = T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=0.5 * k, y=0.0, z=0.0),
                                            orientation=T["geometry_msgs/msg/Quaternion"](
                                                x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)))
            tw = T["geometry_msgs/msg/Twist"](linear=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                                              angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0))
            m = T["nav_msgs/msg/Odometry"](
                header=Header(seq=k, stamp=stamp(t), frame_id="odom"), child_frame_id="base_link",
                pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=P, covariance=np.zeros(36)),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=tw, covariance=np.zeros(36)))
            w.write(co, int(t * 1e9), ts.serialize_ros1(m, "nav_msgs/msg/Odometry"))


def test_bag_odometry_interpolated_and_topics_detected(tmp_path):
    p = tmp_path / "s.bag"
    _write_bag(p)
    log = read_laser_log(p)
    assert log.meta["scan_topic"] == "/base_scan" and log.meta["odom_topic"] == "/wheel_odom"
    assert len(log) == 10
    # scan k at t = 100.05 + 0.1 k sits halfway between odom 2k+1 and 2k+2: x = 0.5 (2k + 1), yaw = 0.1 (2k + 1)
    k = np.arange(10)
    assert np.allclose(log.odometry[:, 0], 0.5 * (2 * k + 1), atol=1e-6)
    assert np.allclose(np.unwrap(log.odometry[:, 2]), 0.1 * (2 * k + 1), atol=1e-6)
    assert np.allclose(log.scans[3].angles, [-1.0, -0.5, 0.0, 0.5, 1.0])
    assert np.allclose(log.scans[3].ranges, 5.0)
    with pytest.raises(LogFileError, match="not in the bag"):
        read_rosbag(p, scan_topic="/scan")
    with pytest.raises(LogFileError, match="expected"):
        read_rosbag(p, scan_topic="/wheel_odom")


def test_bag_without_odometry_and_garbage(tmp_path):
    p = tmp_path / "n.bag"
    _write_bag(p, with_odom=False)
    log = read_rosbag(p)
    assert log.meta["has_odometry"] is False and len(log) == 10
    g = tmp_path / "g.bag"
    g.write_bytes(b"not a bag at all")
    with pytest.raises(LogFileError):
        read_rosbag(g)


@settings(max_examples=30, deadline=None)
@given(st.floats(-3.0, 3.0), st.floats(0.05, 0.9), st.floats(0.0, 1.0))
def test_interpolate_poses_across_wrap(th0, dth, f):
    a = np.array([[0.0, 0.0, th0], [1.0, 2.0, th0 + dth]])
    a[:, 2] = (a[:, 2] + np.pi) % (2 * np.pi) - np.pi
    p = interpolate_poses(np.array([0.0, 1.0]), a, np.array([f]))[0]
    assert np.allclose(p[:2], [f, 2 * f])
    assert abs(math.remainder(p[2] - (th0 + f * dth), 2 * math.pi)) < 1e-9


# ------------------------------------------------------------------------------------------- relations


def test_relations_matching_mit_five_decimals_and_clinic_header():
    mit = read_carmen(_need(RADISH / "mit-csail.clf.bz2"))
    r = read_relations(_need(RADISH / "mit-csail.relations"), mit.times)
    assert len(r) == 1172 and r.n_unmatched == 0
    assert np.all(np.abs(mit.times[r.i] - r.t1) < 1e-4)
    raw = read_relations(RADISH / "fr-clinic.relations")
    assert len(raw) == 2820  # 2821 lines, the first a "#" header


def test_relations_file_errors(tmp_path):
    p = tmp_path / "r.relations"
    p.write_text("1 2 0 0 0 0 0 0\n1 2 0 0\n")
    with pytest.raises(LogFileError) as ei:
        read_relations(p)
    assert ei.value.line == 2
    p.write_text("1 2 0 0 0 0 0 x\n")
    with pytest.raises(LogFileError, match="not a number"):
        read_relations(p)
    p.write_text("1.0 5.0 0 0 0 0 0 0\n")
    r = read_relations(p, np.array([1.0, 2.0]))
    assert len(r) == 0 and r.n_unmatched == 1
    with pytest.raises(LogFileError, match="no scan within"):
        read_relations(p, np.array([1.0, 2.0]), strict=True)


def _compose(a, b):
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2]])


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-3, 3)), min_size=3, max_size=8),
    st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(-0.3, 0.3),
)
def test_relation_metric(poses, ex, ey, eth):
    poses = np.array(poses)
    n = len(poses)
    i, j = np.arange(n - 1), np.arange(1, n)
    from lidarnav.slam.odometry import between

    gt = np.array([between(poses[a], poses[b]) for a, b in zip(i, j, strict=True)])
    rels = Relations(np.arange(n - 1.0), np.arange(1.0, n) + np.r_[0.0, [5.0] * (n - 2)], i, j, gt)
    assert np.allclose(relation_errors(poses, rels), 0.0, atol=1e-9)
    # perturb the last pose by a known error in the frame of the ground truth relation
    est = poses.copy()
    est[-1] = _compose(poses[-1], np.array([ex, ey, eth]))
    e = relation_errors(est, rels)
    assert e[-1, 0] == pytest.approx(math.hypot(ex, ey), abs=1e-9)
    assert e[-1, 1] == pytest.approx(abs(eth), abs=1e-9)
    s = evaluate_relations(est, rels)
    assert s["relations"] == n - 1 and s["short_gap"]["relations"] == 1 and s["long_gap"]["relations"] == n - 2
    assert s["trans_mean_m"] == pytest.approx(math.hypot(ex, ey) / (n - 1), abs=1e-9)
