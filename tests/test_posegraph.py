"""PoseGraph2D: GTSAM batch / iSAM2, robust loop kernels against a false loop closure."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lidarnav.errors import ConfigError
from lidarnav.geometry import wrap_angle
from lidarnav.io.g2o import chi2 as g2o_chi2
from lidarnav.io.g2o import se2_between, se2_compose
from lidarnav.slam.posegraph import PoseGraph2D, information_from


def _square_run(laps=2, side=10, step=1.0):
    """Ground-truth poses driving a square `laps` times (4*side nodes per lap)."""
    poses = [np.zeros(3)]
    for _ in range(laps):
        for _ in range(4):
            for k in range(side):
                turn = math.pi / 2 if k == side - 1 else 0.0
                poses.append(se2_compose(poses[-1], np.array([step, 0.0, turn])))
    return np.array(poses)


def _build(true, rng, false_loop: bool, kernel, drift=0.003, online=False, kp=1.0):
    """Odometry chain + lap-2-sees-lap-1 loops (+ one confident false loop).

    ``online``: optimise after every loop as a SLAM front end would, so each closure meets a corrected estimate.
    """
    n = len(true)
    g = PoseGraph2D()
    est = np.zeros(3)
    g.add_node(0, est)
    g.add_prior(0, true[0])
    odo_sig = np.array([0.05, 0.05, 0.01])
    per_lap = (n - 1) // 2
    for k in range(1, n):
        z = se2_between(true[k - 1], true[k]) + rng.normal(0, odo_sig) + np.array([0, 0, drift])
        est = se2_compose(g.pose(k - 1), z)
        g.add_node(k, est)
        g.add_odometry(k - 1, k, z, sigmas=odo_sig)
        added = False
        if k >= per_lap and k % 3 == 0:
            zl = se2_between(true[k - per_lap], true[k]) + rng.normal(0, [0.01, 0.01, 0.003])
            g.add_loop(k - per_lap, k, zl, sigmas=(0.05, 0.05, 0.02), kernel=kernel, kernel_param=kp)
            added = True
        if false_loop and k == per_lap + 25:  # a confident, wrong closure: far-apart places claimed to coincide
            g.add_loop(5, k, np.zeros(3), sigmas=(0.05, 0.05, 0.02), kernel=kernel, kernel_param=kp)
            added = True
        if online and added:
            g.optimize()
    return g


def _max_err(g, true):
    p = g if isinstance(g, np.ndarray) else g.poses()
    return float(np.linalg.norm(p[:, :2] - true[:, :2], axis=1).max())


def _close(a, b, tol):
    np.testing.assert_allclose(a[:, :2], b[:, :2], atol=tol)
    assert np.abs(wrap_angle(a[:, 2] - b[:, 2])).max() < tol


@pytest.mark.parametrize("kernel,kp", [("cauchy", 1.0), ("cauchy", 3.0), ("dcs", 10.0), ("gm", 10.0)])
@pytest.mark.parametrize("seed", [0, 1])
def test_false_loop_needs_robust_kernel(kernel, kp, seed):
    true = _square_run()
    drift_before = _max_err(_build(true, np.random.default_rng(seed), False, None), true)
    robust = _build(true, np.random.default_rng(seed), True, kernel, online=True, kp=kp)
    plain = _build(true, np.random.default_rng(seed), True, None, online=True)
    clean = _build(true, np.random.default_rng(seed), False, None, online=True)
    for g in (robust, plain, clean):
        g.optimize()
    assert drift_before > 0.5  # the odometry alone has drifted
    assert _max_err(clean, true) < drift_before
    ref = clean.poses()
    assert _max_err(robust, ref) < 0.15  # the robust kernel ignores the false closure: same map as without it
    assert _max_err(plain, ref) > 1.0  # without it, the map is wrecked
    # the false edge is the one with a huge residual after the robust solve
    errs, edges = robust.edge_errors(("loop",))
    worst = edges[int(np.argmax(errs))]
    assert (worst.i, worst.j) == (5, 40 + 25)


def test_huber_limits_damage():
    true = _square_run()
    hub = _build(true, np.random.default_rng(3), True, "huber", online=True)
    plain = _build(true, np.random.default_rng(3), True, None, online=True)
    hub.optimize()
    plain.optimize()
    clean = _build(true, np.random.default_rng(3), False, None)
    clean.optimize()
    assert _max_err(hub, clean.poses()) < 0.5 * _max_err(plain, clean.poses())


@pytest.mark.parametrize("method", ["lm", "gn"])
def test_isam2_matches_batch(method):
    true = _square_run(laps=1, side=6)
    a = _build(true, np.random.default_rng(4), False, None)
    b = _build(true, np.random.default_rng(4), False, None)
    rep = a.optimize(method=method)
    assert rep["chi2_after"] < rep["chi2_before"]
    b.update_incremental(extra_iterations=10)
    _close(a.poses(), b.poses(), 1e-3)


def test_isam2_incremental_growth():
    true = _square_run(laps=2, side=5)
    g = PoseGraph2D()
    g.add_node(0, true[0])
    g.add_prior(0, true[0])
    rng = np.random.default_rng(9)
    est = true[0].copy()
    for k in range(1, len(true)):
        z = se2_between(true[k - 1], true[k]) + rng.normal(0, [0.02, 0.02, 0.01])
        est = se2_compose(g.pose(k - 1), z)
        g.add_node(k, est)
        g.add_odometry(k - 1, k, z, sigmas=(0.02, 0.02, 0.01))
        if k > 20:
            g.add_loop(k - 20, k, se2_between(true[k - 20], true[k]), sigmas=(0.01, 0.01, 0.005))
        g.update_incremental(relinearize_threshold=1e-3)
    g.update_incremental(extra_iterations=5)
    assert _max_err(g, true) < 0.1
    b = PoseGraph2D()
    for k, p in zip(g.keys, g.poses(), strict=True):
        b.add_node(k, p)
    b.edges = list(g.edges)
    b.add_prior(0, true[0])
    b.optimize()
    _close(b.poses(), g.poses(), 0.05)  # iSAM2 skips relinearising small changes (threshold)
    assert g.chi2() == pytest.approx(b.chi2(), rel=0.02)


def test_chi2_matches_g2o_export():
    true = _square_run(laps=1, side=4)
    g = _build(true, np.random.default_rng(2), False, None)
    assert g.chi2() == pytest.approx(g2o_chi2(g.to_g2o()), rel=1e-9)
    g.optimize()
    assert g.chi2() == pytest.approx(g2o_chi2(g.to_g2o()), rel=1e-9)


@pytest.mark.parametrize(
    "kw",
    [dict(cov=np.eye(3), sigmas=(1, 1, 1)), dict(cov=-np.eye(3)), dict(sigmas=(1, 0, 1)), dict(information=np.eye(2)),
     {}],
)
def test_information_from_rejects(kw):
    with pytest.raises(ConfigError):
        information_from(**kw)


def test_information_from_cov_inverse():
    c = np.array([[0.04, 0.01, 0], [0.01, 0.09, 0], [0, 0, 0.01]])
    np.testing.assert_allclose(information_from(cov=c) @ c, np.eye(3), atol=1e-12)


@pytest.mark.parametrize(
    "call",
    [
        lambda g: g.add_node(0, (0, 0, 0)),
        lambda g: g.add_node(5, (0, math.nan, 0)),
        lambda g: g.add_edge(0, 9, (1, 0, 0), sigmas=(1, 1, 1)),
        lambda g: g.add_loop(0, 1, (1, 0, 0), kernel="bogus", sigmas=(1, 1, 1)),
    ],
)
def test_bad_graph_calls(call):
    g = PoseGraph2D()
    g.add_node(0, (0, 0, 0))
    g.add_node(1, (1, 0, 0))
    with pytest.raises(ConfigError):
        call(g)
