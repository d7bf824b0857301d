"""Loop-closure verification beyond the match scores (issue 21): odometry and pairwise consistency, final residual
check, the diagnosis; and the ROBOTLASER1 reader on a line of known geometry."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from lidarnav.geometry import se2_between, se2_compose
from lidarnav.io.carmen import read_carmen
from lidarnav.slam.loop_closure import chain_covariance, pair_consistency, se2_adjoint
from lidarnav.slam.posegraph import PoseGraph2D
from lidarnav.slam.slam2d import LoopEdge, SlamConfig, _ClosureGate, _final_check


# ------------------------------------------------------------------------------------------------ reader
def _robotlaser_line(start, res, ranges, laser, robot, t, rmax=81.9, remissions=()):
    rng = " ".join(f"{r:.3f}" for r in ranges)
    rem = " ".join(f"{v:.1f}" for v in remissions)
    return (f"ROBOTLASER1 0 {start:.6f} 3.141593 {res:.6f} {rmax:.6f} 0.010000 0 {len(ranges)} {rng} "
            f"{len(remissions)} {rem} {laser[0]:.6f} {laser[1]:.6f} {laser[2]:.6f} {robot[0]:.6f} {robot[1]:.6f} "
            f"{robot[2]:.6f} 0.300 0.000 0.550 0.050 0.200 {t:.6f} zoidberg2 1.0\n")


def test_robotlaser1_interlaced_geometry(tmp_path):
    """fr-clinic's lines: start angle shifted by 0/0.25/0.5/0.75 deg (interlaced 1-deg fans of 180 or 181 beams),
    max-range readings 81.91 > 81.9, laser 0.22 m ahead of the robot pose, which is the odometry."""
    res = 0.017453  # as the log prints it (1 deg to 6 decimals)
    robot = np.array([2.0, -1.0, 0.4])
    laser = se2_compose(robot, np.array([0.22, 0.0, 0.0]))
    lines = []
    for q, start in enumerate(np.round(np.radians([-90.0, -89.75, -89.5, -89.25]), 6)):
        n = 181 if q == 0 else 180
        a = start + res * np.arange(n)
        # a wall 3 m ahead of the laser (x = 3 in the laser frame); beams that miss it read max range
        with np.errstate(divide="ignore"):
            r = np.where(np.cos(a) > 0.3, 3.0 / np.cos(a), 81.91)
        lines.append(_robotlaser_line(start, res, r, laser, robot, 100.0 + q, remissions=[1.0, 2.0]))
    p = tmp_path / "clinic.clf"
    p.write_text("".join(lines))
    log = read_carmen(p)
    assert len(log) == 4
    for q, s in enumerate(log.scans):
        assert s.t == pytest.approx(100.0 + q)
        assert len(s.ranges) == (181 if q == 0 else 180)
        assert s.angles[0] == pytest.approx(math.radians(-90.0 + 0.25 * q), abs=1e-6)
        assert np.allclose(np.diff(s.angles), res, rtol=0, atol=1e-9)  # start_angle + i * angular_resolution
        assert s.range_max == pytest.approx(81.9)
        assert np.allclose(s.odom, robot, atol=1e-6)
        assert np.allclose(s.laser_offset, [0.22, 0.0, 0.0], atol=1e-5)
        m = s.valid_mask()
        assert m.sum() == int((np.cos(s.angles) > 0.3).sum())  # max-range readings are not returns
        pts = s.points("base")
        assert np.allclose(pts[:, 0], 3.22, atol=2e-3)  # the wall, 0.22 + 3 m ahead of the base
        assert np.all(np.diff(pts[:, 1]) > 0)  # beams counter-clockwise: right (y < 0) to left


# ------------------------------------------------------------------------------------------------ gate
def _line_graph(n=60, step=0.3, sig=(0.01, 0.01, math.radians(0.25))):
    """Keyframes on a straight line along x; per-edge front-end (rel, cov)."""
    poses = np.array([[step * k, 0.0, 0.0] for k in range(n)])
    rel = np.array([step, 0.0, 0.0])
    cov = np.diag(np.asarray(sig) ** 2)
    edges = [(np.zeros(3), np.zeros((3, 3)))] + [(rel, cov)] * (n - 1)

    def chain_cov(i, j):
        return chain_covariance([edges[q][0] for q in range(i + 1, j + 1)], [edges[q][1] for q in range(i + 1, j + 1)])

    return poses, chain_cov


def _closure(poses, a, b, offset=(0.0, 0.0, 0.0)):
    z = se2_compose(se2_between(poses[a], poses[b]), np.asarray(offset, float))
    return LoopEdge(a, b, a, b, z, 0.8, 0.9, 0.02, cov=np.diag([0.02**2, 0.02**2, math.radians(0.5) ** 2]))


def test_chain_covariance_grows_and_adjoint():
    poses, chain_cov = _line_graph()
    c5, c50 = chain_cov(0, 5), chain_cov(0, 50)
    assert c50[1, 1] > 10 * c5[1, 1]  # lateral error grows with the lever of the heading error
    assert c50[2, 2] == pytest.approx(50 * math.radians(0.25) ** 2)
    assert np.allclose(se2_adjoint([0, 0, 0]), np.eye(3))


def test_pair_consistency_separates_true_from_false():
    poses, chain_cov = _line_graph()
    t1, t2 = _closure(poses, 2, 50), _closure(poses, 4, 51)
    f = _closure(poses, 4, 51, offset=(1.5, 0.0, 0.0))  # a corridor alias 1.5 m off
    ok = pair_consistency(t1.pose, t1.cov, 2, 50, t2.pose, t2.cov, 4, 51, poses, chain_cov)
    bad = pair_consistency(t1.pose, t1.cov, 2, 50, f.pose, f.cov, 4, 51, poses, chain_cov)
    assert ok < 1.0 and bad > 100.0


def test_gate_refuses_planted_false_closure_and_accepts_true_ones():
    poses, chain_cov = _line_graph()
    cfg = SlamConfig()
    gate = _ClosureGate(cfg)
    # far beyond the drift since keyframe 2: refused by the odometry check
    wild = _closure(poses, 2, 50, offset=(0.0, 6.0, 0.5))
    assert gate.offer(wild, poses, chain_cov) == []
    assert wild.status == "refused" and wild.stage == "odometry"
    # the first true closure in a new area waits for a consistent partner, then both are accepted
    t1 = _closure(poses, 2, 50)
    assert gate.offer(t1, poses, chain_cov) == [] and t1.status == "pending"
    t2 = _closure(poses, 4, 51)
    got = gate.offer(t2, poses, chain_cov)
    assert {id(x) for x in got} == {id(t1), id(t2)} and t1.status == t2.status == "accepted"
    # a false closure plausible under the drift but contradicting the accepted ones: refused
    f = _closure(poses, 6, 53, offset=(0.0, 0.8, 0.0))  # lateral: within the heading drift
    assert gate.offer(f, poses, chain_cov) == []
    assert f.status == "refused" and f.stage == "consistency" and f.pair_chi2 > cfg.pair_chi2
    # a lone closure with no partner expires as unconfirmed
    gate2 = _ClosureGate(cfg)
    lone = _closure(poses, 1, 45, offset=(0.3, 0.0, 0.0))
    gate2.offer(lone, poses, chain_cov)
    gate2.expire(45 + cfg.cluster_window + 1)
    assert lone.status == "refused" and lone.stage == "unconfirmed"


# ------------------------------------------------------------------------------------------------ final check


def _square_graph(wrong: bool, kernel: str | None = None):
    """A 4 x 10 keyframe square with exact ICP edges, a true loop (last -> first) and optionally a wrong loop
    (as if the gates had let it through), both with the same covariance and kernel."""
    g = PoseGraph2D()
    pose = np.zeros(3)
    n = 40
    steps = [np.array([1.0, 0.0, 0.0]) if k % 10 else np.array([1.0, 0.0, math.pi / 2]) for k in range(1, n)]
    g.add_node(0, pose)
    for k, z in enumerate(steps, 1):
        pose = se2_compose(pose, z)
        g.add_node(k, pose)
        g.add_odometry(k - 1, k, z, sigmas=(0.01, 0.01, math.radians(0.25)))
    truth = g.poses()
    loops = []
    z = se2_between(truth[1], truth[n - 1])
    g.add_loop(1, n - 1, z, sigmas=(0.02, 0.02, 0.01), kernel=kernel)
    loops.append(LoopEdge(1, n - 1, 1, n - 1, z, 0.8, 0.9, 0.02, status="accepted"))
    if wrong:
        zw = se2_compose(se2_between(truth[5], truth[25]), np.array([0.0, 1.5, 0.2]))
        g.add_loop(5, 25, zw, sigmas=(0.02, 0.02, 0.01), kernel=kernel)
        loops.append(LoopEdge(5, 25, 5, 25, zw, 0.8, 0.9, 0.02, status="accepted"))
    g.optimize()
    return g, loops, truth


def test_final_check_drops_the_loop_that_strains_odometry():
    g, loops, truth = _square_graph(wrong=True)
    assert np.abs(g.poses()[:, :2] - truth[:, :2]).max() > 0.3  # the wrong loop bent the square
    kept = _final_check(g, loops, SlamConfig())
    assert [(q.kf_from, q.kf_to) for q in kept] == [(1, 39)]
    assert loops[1].status == "refused" and loops[1].stage == "final"
    assert np.abs(g.poses()[:, :2] - truth[:, :2]).max() < 0.02


def test_final_check_drops_an_outlier_loop_under_a_robust_kernel():
    g, loops, _ = _square_graph(wrong=True, kernel="cauchy")
    kept = _final_check(g, loops, SlamConfig())
    assert [(q.kf_from, q.kf_to) for q in kept] == [(1, 39)] and loops[1].stage == "final"


def test_final_check_keeps_true_loops():
    g, loops, _ = _square_graph(wrong=False)
    kept = _final_check(g, loops, SlamConfig())
    assert len(kept) == 1 and loops[0].status == "accepted"


# ------------------------------------------------------------------------------------------------ end to end
def test_synthetic_run_diagnosis_and_files(tmp_path):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from test_slam2d import synthetic_log

    from lidarnav.slam.diagnose import closures_summary, write_diagnosis
    from lidarnav.slam.slam2d import run_slam

    log, true = synthetic_log(laps=2)
    res = run_slam(log)
    d = res.diagnosis
    assert d["closures_accepted"] == len(res.loops) >= 1
    assert d["warnings"] == []
    # every accepted closure is true: its measured pose matches the ground truth of the two keyframes
    for lp in res.loops:
        gt = se2_between(true[lp.scan_from], true[lp.scan_to])
        assert math.hypot(*(lp.pose[:2] - gt[:2])) < 0.1
    s = closures_summary(res)
    assert len(s["closures"]) >= len(res.loops)
    out = write_diagnosis(tmp_path / "diag", log, res)
    doc = json.loads((tmp_path / "diag" / "closures.json").read_text())
    assert len(doc["closures"]) == len(res.closures)
    assert {c["status"] for c in doc["closures"]} <= {"accepted", "refused"}
    assert (tmp_path / "diag" / "map.png").stat().st_size > 1000 and out["map_png"].endswith("map.png")


def test_cli_eval_slam_json_and_diagnose(tmp_path):
    """``lidarnav slam eval LOG RELATIONS --mode slam --json --diagnose DIR`` on a synthetic CARMEN log."""
    import sys
    from pathlib import Path

    from typer.testing import CliRunner

    sys.path.insert(0, str(Path(__file__).parent))
    from test_slam2d import synthetic_log

    from lidarnav.slam.cli_slam import slam_app

    log, true = synthetic_log(laps=2)
    lines = []
    for s in log.scans:
        rng = " ".join(f"{r:.3f}" for r in s.ranges)
        o = s.odom
        lines.append(f"FLASER {len(s.ranges)} {rng} {o[0]:.6f} {o[1]:.6f} {o[2]:.6f} {o[0]:.6f} {o[1]:.6f} "
                     f"{o[2]:.6f} {1000 + s.t:.6f} host {s.t:.6f}\n")
    clf = tmp_path / "synth.clf"
    clf.write_text("".join(lines))
    rels = []
    for i in range(0, len(true) - 5, 7):
        for j in (i + 3, (i + 150) % len(true)):
            r = se2_between(true[i], true[j])
            rels.append(f"{1000 + log.scans[i].t:.6f} {1000 + log.scans[j].t:.6f} {r[0]:.6f} {r[1]:.6f} 0 0 0 "
                        f"{r[2]:.6f}\n")
    relf = tmp_path / "synth.relations"
    relf.write_text("".join(rels))
    out = CliRunner().invoke(slam_app, ["eval", str(clf), str(relf), "--mode", "slam", "--json", "--diagnose",
                                        str(tmp_path / "d")])
    assert out.exit_code == 0, out.output
    js = json.loads(out.stdout.strip().splitlines()[-1])
    assert js["trans_mean_m"] < 0.05 and js["loops_accepted"] >= 1
    assert js["diagnosis"]["closures_accepted"] == js["loops_accepted"]
    assert all(c["status"] == "accepted" or c["stage"] != "match" for c in js["closures"])
    assert (tmp_path / "d" / "map.png").is_file() and (tmp_path / "d" / "closures.json").is_file()
    bad = CliRunner().invoke(slam_app, ["eval", str(clf), str(relf), "--mode", "odometry", "--diagnose",
                                        str(tmp_path / "e")])
    assert bad.exit_code == 2


def test_icp_adaptive_trimming_drops_clutter():
    """``outliers_adaptive``: pairs above k x the median residual are dropped, whatever the fixed fraction."""
    from lidarnav.errors import ConfigError
    from lidarnav.slam.icp2d import IcpConfig, match_scans

    rng = np.random.default_rng(1)
    t = np.linspace(0, 2 * math.pi, 400, endpoint=False)
    ref = np.stack([4 * np.cos(t), 2.5 * np.sin(t)], axis=1)  # an ellipse "room", in beam order
    truth = np.array([0.05, -0.03, math.radians(1.0)])
    c, s = math.cos(truth[2]), math.sin(truth[2])
    cur = (ref - truth[:2]) @ np.array([[c, -s], [s, c]])  # the same room seen from the true pose
    cur = cur + rng.normal(0, 0.003, cur.shape)
    cur[::5] += rng.normal(0, 0.12, (80, 2))  # 20 % clutter within the correspondence gate
    base = IcpConfig(max_correspondence_dist=0.3, outliers_maxPerc=0.95)
    e_fixed = np.abs(match_scans(ref, cur, np.zeros(3), base).pose - truth)
    e_adapt = np.abs(match_scans(ref, cur, np.zeros(3), base.replace(outliers_adaptive=2.0)).pose - truth)
    assert e_adapt[:2].max() < 0.01 and e_adapt[:2].max() <= e_fixed[:2].max() + 1e-3
    with pytest.raises(ConfigError):
        IcpConfig(outliers_adaptive=-1.0)
