"""DAgger tours (learner drives, expert labels), the geodesic leg bound, dataset unions and warm starts."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from lidarnav.errors import CheckpointError, ConfigError
from lidarnav.learning.collect import collect
from lidarnav.learning.dagger import DaggerConfig, record_dagger_tour
from lidarnav.learning.dataset import SAMPLE_FIELDS, DatasetUnion, open_dataset, open_datasets, validate_arrays
from lidarnav.learning.expert import ExpertConfig, sample_waypoints
from lidarnav.learning.il_controller import ILController
from lidarnav.learning.train_il import load_weights, train
from lidarnav.planning.astar import geodesic_distances
from lidarnav.robot import preset
from lidarnav.world.generators import generate

torch.set_num_threads(1)
SHORT = dict(n_waypoints=2, min_leg=1.5, max_leg=3.0, world_params={"corridor": {"layout": "straight"}})
TINY = {"channels": 8, "fc": [32, 32, 16]}


# -- geodesic distances --------------------------------------------------------------------------------------
def test_geodesic_open_grid_is_octile():
    free = np.ones((30, 40), bool)
    d = geodesic_distances(free, (3, 5), 0.1)
    i, j = np.mgrid[0:30, 0:40]
    di, dj = np.abs(i - 3), np.abs(j - 5)
    octile = 0.1 * (np.maximum(di, dj) + (math.sqrt(2) - 1) * np.minimum(di, dj))
    assert np.allclose(d, octile)


def test_geodesic_wall_with_gap_and_unreachable():
    free = np.ones((21, 21), bool)
    free[10, :] = False
    free[10, 18] = True  # the only gap, far right
    d = geodesic_distances(free, (5, 2), 1.0)
    assert 2 * 16 < d[15, 2] < 2 * (16 + 5 * (math.sqrt(2) - 1)) + 2  # round by the gap, not 10 cells straight
    assert math.isinf(d[10, 0])
    free[10, 18] = False
    assert math.isinf(geodesic_distances(free, (5, 2), 1.0)[15, 2])


def test_geodesic_no_corner_cutting():
    free = np.ones((3, 3), bool)
    free[0, 1] = free[1, 0] = False  # diagonal neighbours blocked on both sides
    d = geodesic_distances(free, (0, 0), 1.0)
    assert math.isinf(d[1, 1])


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000))
def test_geodesic_matches_scipy_dijkstra(seed):
    """Peer: scipy's csgraph Dijkstra on the same 8-connected graph (both-sides rule for diagonals)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    rng = np.random.default_rng(seed)
    free = rng.random((12, 15)) > 0.3
    free[0, 0] = True
    ny, nx = free.shape
    rows, cols, w = [], [], []
    for i in range(ny):
        for j in range(nx):
            if not free[i, j]:
                continue
            for di in (-1, 0, 1):
                for dj in (-1, 0, 1):
                    a, b = i + di, j + dj
                    if (di or dj) and 0 <= a < ny and 0 <= b < nx and free[a, b]:
                        if di and dj and not (free[i, b] and free[a, j]):
                            continue
                        rows.append(i * nx + j)
                        cols.append(a * nx + b)
                        w.append(0.5 * math.hypot(di, dj))
    g = coo_matrix((w, (rows, cols)), shape=(ny * nx, ny * nx)).tocsr()
    ref = dijkstra(g, indices=0).reshape(ny, nx)
    ours = geodesic_distances(free, (0, 0), 0.5)
    assert np.allclose(np.where(np.isinf(ref), -1, ref), np.where(np.isinf(ours), -1, ours))


def test_geodesic_bad_input():
    with pytest.raises(ConfigError, match="not free"):
        geodesic_distances(np.zeros((3, 3), bool), (1, 1), 0.1)
    with pytest.raises(ConfigError, match="outside"):
        geodesic_distances(np.ones((3, 3), bool), (5, 1), 0.1)
    with pytest.raises(ConfigError, match="res"):
        geodesic_distances(np.ones((3, 3), bool), (1, 1), 0.0)


def test_expert_legs_respect_max_detour():
    scene = generate("corridor", 3, layout="U")
    robot = preset("p3dx")
    cfg = ExpertConfig(max_detour=1.3)
    wp = sample_waypoints(scene, robot, cfg, np.random.default_rng(3))
    grid = scene.occupancy_grid(0.05, (scene.ground_z + 0.02, scene.ground_z + robot.height), mode="touch")
    conn = grid.distance_field() >= robot.bounding_radius + 0.05
    ix, iy = grid.world_to_cell(wp[:, 0], wp[:, 1])
    for k in range(1, len(wp)):
        geo = geodesic_distances(conn, (iy[k - 1], ix[k - 1]), 0.05)[iy[k], ix[k]]
        assert geo <= 1.3 * math.hypot(*(wp[k] - wp[k - 1])) + 0.05
    with pytest.raises(ConfigError, match="max_detour"):
        ExpertConfig(max_detour=0.9)


# -- DAgger tours ----------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory):
    d = tmp_path_factory.mktemp("tiny")
    base = {"dataset": "synthetic", "synthetic": {"episodes": 4, "steps": 8}, "epochs": 1, "batch_size": 8,
            "threads": 1, "progress": False, "torchscript": False}
    train({**base, "model": {"kind": "navcnn", "size": "compact", "overrides": TINY},
           "checkpoint_dir": str(d / "cnn")}, log=lambda *a: None)
    return str(d / "cnn" / "best.pt")


@pytest.mark.parametrize("beta", [0.0, 1.0])
def test_dagger_tour_labels_are_the_experts(tiny_model, beta):
    cfg = ExpertConfig(max_steps=40, **SHORT)
    tour = record_dagger_tour("corridor", 5, cfg, DaggerConfig(model=tiny_model, beta=beta, safety_clearance=None))
    a, m = tour.arrays, tour.meta
    n = validate_arrays(a)
    assert 0 < n <= 40 and set(a) == set(SAMPLE_FIELDS) | {"cmd_exec"}
    assert m["dagger"]["beta"] == beta and len(m["dagger"]["model_sha256"]) == 64
    if beta == 1.0:  # the expert drove every step: executed = label
        assert m["learner_steps"] == 0 and np.array_equal(a["cmd"], a["cmd_exec"])
    else:  # the learner drove: its commands are what a fresh copy outputs on the recorded inputs
        assert m["learner_steps"] == n
        ctl = ILController(model=tiny_model, kind=None, jit=False)
        from lidarnav.planning.base import Goal, Observation

        stops = m["waypoints"]
        for i in (0, n // 2, n - 1):
            g = stops[a["segment"][i] + 1]
            obs = Observation(0.0, tuple(a["pose_gt"][i]), extra={"cloud": a["cloud"][i], "cloud_preprocessed": True})
            c = ctl.act(obs, Goal(float(g[0]), float(g[1]), float(g[2]), xy_tolerance=0.3))
            assert np.allclose((c.v, c.omega), a["cmd_exec"][i], atol=1e-4)
        # the labels are the expert's own commands, not the learner's
        assert not np.allclose(a["cmd"], a["cmd_exec"], atol=1e-3)
    again = record_dagger_tour("corridor", 5, cfg, DaggerConfig(model=tiny_model, beta=beta, safety_clearance=None))
    assert all(np.array_equal(a[k], again.arrays[k]) for k in a)


def test_dagger_tour_records_the_scan_matching_estimate(tiny_model):
    """pose_estimate = scan_matching (issue 26): the DAgger tour's pose_odom is the scan matcher's estimate (near
    the truth where the slipping wheels drift) and the learner is handed that estimate, as eval il does."""
    base = dict(max_steps=60, **{**SHORT, "odometry_slip": 0.25})
    dc = DaggerConfig(model=tiny_model, beta=1.0, safety_clearance=None)
    sm = record_dagger_tour("corridor", 5, ExpertConfig(**base, pose_estimate="scan_matching"), dc)
    wheels = record_dagger_tour("corridor", 5, ExpertConfig(**base), dc)
    assert sm.meta["pose_estimate"] == "scan_matching"
    np.testing.assert_array_equal(sm.arrays["pose_gt"], wheels.arrays["pose_gt"])  # beta 1: the same drive

    def err(t):
        return float(np.hypot(*(t.arrays["pose_odom"][-1, :2] - t.arrays["pose_gt"][-1, :2])))

    assert err(sm) < err(wheels)


def test_dagger_config_validation(tiny_model):
    for bad in (dict(beta=1.5), dict(beta=-0.1), dict(progress_timeout=0.0), dict(takeover_time=-1.0)):
        with pytest.raises(ConfigError):
            DaggerConfig(model=tiny_model, **bad)
    with pytest.raises(ConfigError, match="unknown"):
        DaggerConfig.from_dict({"model": tiny_model, "gamma": 1})
    with pytest.raises(CheckpointError):
        DaggerConfig(model="/nonexistent/best.pt").to_dict()


def test_collect_dagger_refuses_mixing(tiny_model, tmp_path):
    exp = ExpertConfig(max_steps=12, **SHORT)
    out = tmp_path / "dag"
    rep = collect(out, ["corridor"], 1, 0, expert=exp, use_ray=False, progress=False,
                  dagger={"model": tiny_model, "beta": 0.5})
    assert len(rep.written) == 1
    ds = open_dataset(out)
    assert ds.manifest.kind == "dagger" and ds.manifest.config["dagger"]["beta"] == 0.5
    assert ds.arrays(["cmd_exec"])["cmd_exec"].shape == (len(ds), 2)
    with pytest.raises(ConfigError, match="DAgger config.*beta"):
        collect(out, ["corridor"], 1, 0, expert=exp, use_ray=False, progress=False,
                dagger={"model": tiny_model, "beta": 0.2})
    with pytest.raises(ConfigError, match="holds DAgger tours, not expert"):
        collect(out, ["corridor"], 1, 0, expert=exp, use_ray=False, progress=False)
    with pytest.raises(ConfigError, match="training data"):
        collect(tmp_path / "t", ["corridor"], 1, 0, "test", expert=exp, use_ray=False, progress=False,
                dagger={"model": tiny_model})
    # expert tours + DAgger read as one: episodes renumbered apart
    rep2 = collect(tmp_path / "exp", ["corridor"], 2, 0, expert=exp, use_ray=False, progress=False)
    assert len(rep2.written) == 2
    u = open_datasets([tmp_path / "exp", out])
    assert isinstance(u, DatasetUnion) and len(u) == len(open_dataset(tmp_path / "exp")) + len(ds)
    ep = u.arrays(["episode"])["episode"]
    n0 = len(open_dataset(tmp_path / "exp"))
    assert set(ep[:n0]).isdisjoint(set(ep[n0:]))
    # an expert-tour shard has no cmd_exec: zeros of the right shape
    assert u.arrays(["cmd_exec"])["cmd_exec"].shape == (len(u), 2)


def test_train_on_union_with_warm_start(tiny_model, tmp_path):
    exp = ExpertConfig(max_steps=12, **SHORT)
    collect(tmp_path / "a", ["corridor"], 2, 0, expert=exp, use_ray=False, progress=False)
    collect(tmp_path / "b", ["corridor"], 2, 1, expert=exp, use_ray=False, progress=False)
    base = {"dataset": [str(tmp_path / "a"), str(tmp_path / "b")], "epochs": 1, "batch_size": 8, "threads": 1,
            "progress": False, "torchscript": False, "val_fraction": 0.25,
            "model": {"kind": "navcnn", "size": "compact", "overrides": TINY}}
    s = train({**base, "checkpoint_dir": str(tmp_path / "r0"), "lr": 1e-12, "init_from": tiny_model},
              log=lambda *a: None)
    assert s["train_samples"] + s["val_samples"] == 48
    # lr ~ 0: the warm-started weights are the initial ones (up to batch-norm running statistics)
    w0, _ = load_weights(tiny_model)
    w1, _ = load_weights(tmp_path / "r0" / "best.pt")
    p0 = {k: v for k, v in w0.state_dict().items() if "running" not in k and "num_batches" not in k}
    p1 = w1.state_dict()
    assert all(torch.allclose(p0[k], p1[k], atol=1e-6) for k in p0)
    with pytest.raises(CheckpointError, match="another model config"):
        train({**base, "checkpoint_dir": str(tmp_path / "r1"), "init_from": tiny_model,
               "model": {"kind": "navcnn", "size": "compact", "overrides": {"channels": 16, "fc": [32, 32, 16]}}},
              log=lambda *a: None)


# -- on-the-fly mirror -----------------------------------------------------------------------------------------
def test_mirror_batch_equals_the_consistent_flip_lr_augmentation():
    from lidarnav.learning.augment import affine
    from lidarnav.learning.dataset import synthetic_tour
    from lidarnav.learning.train_il import mirror_batch

    arrays, _ = synthetic_tour(30, seed=4)
    ref = affine(arrays, "flip_lr", "consistent")
    flip = torch.zeros(30, dtype=torch.bool)
    flip[::2] = True
    for kind, field in (("navcnn", "cloud"), ("pfeiffer", "scan")):
        x, t, y = (torch.from_numpy(np.ascontiguousarray(arrays[f], np.float32)) for f in (field, "target_gt", "cmd"))
        mx, mt, my = mirror_batch(x, t, y, flip, kind)
        f = flip.numpy()
        np.testing.assert_allclose(mx[f].numpy(), ref[field][f], atol=1e-6)
        np.testing.assert_allclose(mt[f].numpy(), ref["target_gt"][f], atol=1e-5)
        np.testing.assert_allclose(my[f].numpy(), ref["cmd"][f], atol=1e-7)
        assert torch.equal(mx[~flip], x[~flip]) and torch.equal(my[~flip], y[~flip])  # the others untouched
        assert not torch.equal(mx, x)  # and the inputs were not modified in place
        ax, at, ay = mirror_batch(mx, mt, my, flip, kind)
        assert torch.allclose(ax, x) and torch.allclose(at, t) and torch.allclose(ay, y)


def test_mirror_batch_paper_mode_keeps_the_labels():
    from lidarnav.learning.train_il import mirror_batch

    x, t, y = torch.randn(6, 1080, 3), torch.randn(6, 3), torch.randn(6, 2)
    flip = torch.tensor([True, False, True, False, True, False])
    mx, mt, my = mirror_batch(x, t, y, flip, "navcnn", labels=False)
    assert torch.equal(mt, t) and torch.equal(my, y)
    assert torch.equal(mx[flip][..., 1], -x[flip][..., 1]) and torch.equal(mx[~flip], x[~flip])


# -- worlds without clutter the sensor cannot see ----------------------------------------------------------------
@pytest.mark.parametrize("kind", ["office", "hall"])
def test_generate_min_height_drops_only_low_floor_solids(kind):
    a = generate(kind, 1_000_000_002)
    b = generate(kind, 1_000_000_002, min_height=0.45)
    low = [s for s in a.solids if s.z_min <= 1e-6 and s.z_max < 0.45]
    assert low and b.meta["removed_low"] == len(low) and len(b) == len(a) - len(low)
    assert all(not (s.z_min <= 1e-6 and s.z_max < 0.45) for s in b.solids)
    kept = {(s.name, s.z_max) for s in b.solids}
    assert kept == {(s.name, s.z_max) for s in a.solids if s not in low}
    with pytest.raises(ConfigError, match="min_height"):
        generate(kind, 1, min_height=-1.0)


@pytest.mark.parametrize("scan", [0, 180])
def test_memory_model_drives_a_tour_and_training_rebuilds_exactly_its_inputs(tmp_path, scan):
    """The memory a learner saw while driving (online, ring buffer) is what training rebuilds from the shard; so
    is the scan-point block (``scan_points``), from the scan DAgger records and hands the learner."""
    from lidarnav.learning.memory import MemoryConfig, dataset_memory, lidar_poses
    from lidarnav.learning.scan_points import scan_points
    from lidarnav.planning.base import Goal, Observation

    base = {"dataset": "synthetic", "synthetic": {"episodes": 4, "steps": 8}, "epochs": 1, "batch_size": 8,
            "threads": 1, "progress": False, "torchscript": False}
    over = {**TINY, "memory_points": 32, "memory_steps": 6, "scan_points": scan}
    train({**base, "model": {"kind": "navcnn", "size": "compact", "overrides": over},
           "checkpoint_dir": str(tmp_path / "mem")}, log=lambda *a: None)
    weights = str(tmp_path / "mem" / "best.pt")
    cfg = ExpertConfig(max_steps=30, **SHORT)
    # beta 1: the expert drives (the tiny learner would barely move, and a robot at rest remembers nothing), the
    # learner still acts on every step, so its ring buffer sees the whole tour
    tour = record_dagger_tour("corridor", 5, cfg, DaggerConfig(model=weights, beta=1.0, safety_clearance=None))
    a, m = tour.arrays, tour.meta
    n = len(a["cmd"])
    model, _ = load_weights(weights)
    mount = preset("p3dx").lidar_mount
    mem = dataset_memory(a["cloud"], lidar_poses(a["pose_gt"], (mount[0], mount[1], 0.0)),
                         np.zeros(n, np.int32), a["t"], MemoryConfig.from_model(model.config))
    assert mem.shape == (n, 32, 3) and (np.abs(mem).sum(axis=(1, 2)) > 0).sum() >= n // 2  # walls' lower parts
    ctl = ILController(model=weights, kind=None, jit=False, stop_at_goal=False)  # a forward pass every step
    seen = []
    fwd = ctl._net.forward
    ctl._net.forward = lambda x, t: (seen.append(x[0].numpy().copy()), fwd(x, t))[1]
    stops = m["waypoints"]
    for i in range(n):
        g = stops[a["segment"][i] + 1]
        obs = Observation(float(a["t"][i]), tuple(a["pose_gt"][i]),
                          extra={"cloud": a["cloud"][i], "cloud_preprocessed": True, "scan_bins": a["scan"][i]})
        ctl.act(obs, Goal(float(g[0]), float(g[1]), float(g[2]), xy_tolerance=0.3))
        tail = [scan_points(a["scan"][i], scan)] if scan else []
        np.testing.assert_array_equal(seen[-1], np.concatenate([a["cloud"][i], mem[i], *tail]))
