"""3D pose graph (GTSAM Pose3, robust loops) and the simulated warehouse loop with loop closure + voxel map."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lidarnav.errors import ConfigError, MatchError
from lidarnav.eval.loop3d import Loop3DConfig, TrajectoryError, loop_route, run_loop3d, simulate_keyframes
from lidarnav.io.pointcloud_io import read_cloud
from lidarnav.slam.posegraph3d import PoseGraph3D, PoseGraph3DConfig, relative, robust_weight, se2_to_T
from lidarnav.world.generators import generate

ODOM_SIGMAS = np.array([0.002, 0.002, 0.01, 0.03, 0.03, 0.01])
LOOP_SIGMAS = [0.01, 0.01, 0.01, 0.05, 0.05, 0.05]


def circle(n: int = 40, radius: float = 8.0, seed: int = 0):
    rng = np.random.default_rng(seed)
    gt = [se2_to_T(radius * math.cos(a), radius * math.sin(a), a + math.pi / 2)
          for a in 2 * math.pi * np.arange(n) / n]
    est = [gt[0]]
    for k in range(1, n):
        e = rng.normal(0.0, 1.0, 6) * ODOM_SIGMAS
        est.append(est[-1] @ relative(gt[k - 1], gt[k]) @ se2_to_T(e[3], e[4], e[2]))
    return gt, est


def ate(poses, gt) -> float:
    return math.sqrt(np.mean([np.sum((poses[k][:3, 3] - gt[k][:3, 3]) ** 2) for k in range(len(gt))]))


def graph_for(est, kernel="dcs", loops=(), bad_loop=False) -> PoseGraph3D:
    g = PoseGraph3D(PoseGraph3DConfig(loop_kernel=kernel))
    for k, T in enumerate(est):
        g.add_node(k, T)
    for k in range(1, len(est)):
        g.add_odometry(k - 1, k, relative(est[k - 1], est[k]), sigmas=ODOM_SIGMAS)
    for i, j, T in loops:
        g.add_loop(i, j, T, sigmas=LOOP_SIGMAS)
    if bad_loop:
        g.add_loop(len(est) // 2, 2, se2_to_T(1.0, 1.0, 0.5), sigmas=LOOP_SIGMAS)
    return g


@settings(max_examples=30, deadline=None)
@given(st.floats(-20, 20), st.floats(-20, 20), st.floats(-4, 4), st.floats(-3, 3), st.floats(-3, 3), st.floats(-4, 4))
def test_relative_inverts_composition(x, y, a, dx, dy, b):
    Ti, D = se2_to_T(x, y, a, 0.3), se2_to_T(dx, dy, b, -0.1)
    np.testing.assert_allclose(relative(Ti, Ti @ D), D, atol=1e-9)


@pytest.mark.parametrize("kernel", ["none", "huber", "cauchy", "dcs"])
def test_loop_closure_reduces_drift(kernel):
    gt, est = circle()
    n = len(gt)
    loops = [(n - 1, 0, relative(gt[n - 1], gt[0])), (n - 2, 0, relative(gt[n - 2], gt[0]))]
    before = ate(est, gt)
    res = graph_for(est, kernel, loops).optimize()
    after = ate(res.poses, gt)
    assert after < 0.4 * before
    assert res.final_error < res.initial_error
    np.testing.assert_allclose(res.poses[0], gt[0], atol=1e-3)  # the anchor stays


@pytest.mark.parametrize("kernel", ["cauchy", "dcs"])
def test_robust_kernel_survives_a_false_loop(kernel):
    gt, est = circle(seed=1)
    n = len(gt)
    loops = [(n - 1, 0, relative(gt[n - 1], gt[0])), (n - 2, 0, relative(gt[n - 2], gt[0]))]
    clean = ate(graph_for(est, kernel, loops).optimize().poses, gt)
    res = graph_for(est, kernel, loops, bad_loop=True).optimize()
    assert ate(res.poses, gt) < clean + 0.02
    assert res.loop_weights[(n // 2, 2)] < 0.05  # the false loop lost its weight
    assert res.loop_weights[(n - 1, 0)] > 0.5
    # without a kernel the same false loop wrecks the trajectory
    wrecked = ate(graph_for(est, "none", loops, bad_loop=True).optimize().poses, gt)
    assert wrecked > 5 * clean


def test_information_equals_sigmas():
    gt, est = circle(n=12, seed=2)
    a = graph_for(est, "none", [(11, 0, relative(gt[11], gt[0]))])
    b = PoseGraph3D(PoseGraph3DConfig(loop_kernel="none"))
    for k, T in enumerate(est):
        b.add_node(k, T)
    for k in range(1, 12):
        b.add_odometry(k - 1, k, relative(est[k - 1], est[k]), information=np.diag(1 / ODOM_SIGMAS**2))
    b.add_loop(11, 0, relative(gt[11], gt[0]), information=np.diag(1 / np.asarray(LOOP_SIGMAS) ** 2))
    ra, rb = a.optimize(), b.optimize()
    for k in range(12):
        np.testing.assert_allclose(ra.poses[k], rb.poses[k], atol=1e-8)


@pytest.mark.parametrize(("kernel", "r", "w"), [("huber", 0.5, 1.0), ("huber", 4.0, 0.25), ("cauchy", 1.0, 0.5),
                                                ("tukey", 2.0, 0.0), ("dcs", 0.5, 1.0), ("none", 100.0, 1.0)])
def test_robust_weights(kernel, r, w):
    assert robust_weight(r, kernel, 1.0) == pytest.approx(w)


def test_graph_errors():
    g = PoseGraph3D()
    with pytest.raises(MatchError, match="no nodes"):
        g.optimize()
    g.add_node(0, np.eye(4))
    with pytest.raises(MatchError, match="node 1 was not added"):
        g.add_odometry(0, 1, np.eye(4), sigmas=[0.1] * 6)
    g.add_node(1, np.eye(4))
    with pytest.raises(ConfigError, match="six finite"):
        g.add_odometry(0, 1, np.eye(4), sigmas=[0.1] * 5)
    with pytest.raises(ConfigError, match="exactly one"):
        g.add_odometry(0, 1, np.eye(4))
    with pytest.raises(ConfigError, match="positive definite"):
        g.add_loop(0, 1, np.eye(4), information=np.zeros((6, 6)))
    with pytest.raises(MatchError, match="not a rotation"):
        g.add_node(2, np.diag([2.0, 1.0, 1.0, 1.0]))
    with pytest.raises(MatchError, match="itself"):
        g.add_loop(1, 1, np.eye(4), sigmas=[0.1] * 6)
    with pytest.raises(ConfigError, match="loop_kernel"):
        PoseGraph3DConfig(loop_kernel="l1")


@pytest.mark.parametrize("seed", [7, 11])
def test_loop_route_is_a_clear_closed_rectangle(seed):
    scene = generate("warehouse", seed, size=[15.0, 12.0], n_blocks=1)
    route = loop_route(scene)
    assert route.shape == (5, 2)
    np.testing.assert_array_equal(route[0], route[-1])
    dense = np.concatenate([np.linspace(a, b, 100) for a, b in zip(route[:-1], route[1:], strict=True)])
    grid = scene.occupancy_grid(0.05, (0.02, 2.0)).inflate(0.3)
    assert not grid.occupied_at(dense[:, 0], dense[:, 1]).any()


def test_trajectory_error_of_known_offsets():
    gt = np.zeros((4, 3))
    est = gt + np.array([[0, 0, 0], [0.3, 0.4, 0], [0, 0, math.radians(2)], [0.1, 0, 0]])
    e = TrajectoryError.of(est, gt)
    assert e.final_xy == pytest.approx(0.1) and e.max_xy == pytest.approx(0.5)
    assert e.rmse_xy == pytest.approx(math.sqrt((0.25 + 0.01) / 4))
    assert e.rmse_yaw_deg == pytest.approx(1.0)


@pytest.fixture(scope="module")
def fast_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("loop3d")
    return run_loop3d(Loop3DConfig.fast(), out), out


def test_fast_loop_closes_and_improves(fast_run):
    res, _ = fast_run
    e = res.errors
    assert res.gt.shape[0] >= 15 and len(res.loops) >= 1
    assert e["before_loop_closure"].rmse_xy < 0.5 * e["odometry"].rmse_xy  # ICP beats wheel odometry
    assert e["after_loop_closure"].rmse_xy <= e["before_loop_closure"].rmse_xy + 1e-3
    assert e["after_loop_closure"].final_xy < e["before_loop_closure"].final_xy
    assert e["after_loop_closure"].rmse_xy < 0.05
    for _, _, fitness, rmse in res.loops:
        assert fitness >= res.config.loop_min_fitness and rmse <= res.config.loop_max_rmse
    assert res.timings["total"] < 30.0


def test_fast_loop_writes_map_and_summary(fast_run):
    res, out = fast_run
    cloud = read_cloud(out / "map.ply")
    assert len(cloud) == len(res.voxel_map) > 1000
    assert int(cloud.count.sum()) == int(res.voxel_map.counts.sum())
    lo, hi = cloud.xyz.min(axis=0), cloud.xyz.max(axis=0)
    assert lo[2] > -0.3 and hi[0] - lo[0] > 8.0  # a floor at z = 0 and the warehouse's extent
    summary = json.loads((out / "summary.json").read_text())
    assert summary["loops"] == len(res.loops)
    assert summary["errors"]["after_loop_closure"]["rmse_xy"] == pytest.approx(
        res.errors["after_loop_closure"].rmse_xy, abs=1e-4)
    lines = (out / "trajectory.csv").read_text().splitlines()
    assert len(lines) == res.gt.shape[0] + 1 and lines[0].startswith("k,gt_x")


def test_odometry_frontend_loop_closure_halves_final_error():
    res = run_loop3d(Loop3DConfig.fast(frontend="odometry"))
    e = res.errors
    assert len(res.loops) >= 1
    np.testing.assert_allclose(res.frontend, res.odometry, atol=1e-9)  # no scan matching in this mode
    assert e["after_loop_closure"].final_xy < 0.5 * e["before_loop_closure"].final_xy
    assert e["after_loop_closure"].rmse_xy < e["before_loop_closure"].rmse_xy


def test_simulation_is_deterministic():
    cfg = Loop3DConfig.fast()
    _, _, gt1, od1, sw1 = simulate_keyframes(cfg)
    _, _, gt2, od2, sw2 = simulate_keyframes(cfg)
    np.testing.assert_array_equal(gt1, gt2)
    np.testing.assert_array_equal(od1, od2)
    assert all(np.array_equal(a, b) for a, b in zip(sw1, sw2, strict=True))


@pytest.mark.parametrize(("kw", "match"), [({"frontend": "gps"}, "frontend"), ({"speed": 0.0}, "speed"),
                                           ({"laps": 0}, "laps"), ({"loop_min_fitness": 2.0}, "loop_min_fitness")])
def test_bad_config(kw, match):
    with pytest.raises(ConfigError, match=match):
        Loop3DConfig(**kw)
