"""The waypoint-tour expert: waypoints, recording, targets, odometry, determinism, centring."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lidarnav.errors import ConfigError, SpawnError
from lidarnav.learning.dataset import (
    CLOUD_POINTS,
    SAMPLE_FIELDS,
    SCAN_BINS,
    SCAN_RANGE_MAX,
    quantise_behaviour,
    relative_targets,
    validate_arrays,
)
from lidarnav.learning.expert import (
    ExpertConfig,
    ExpertTourer,
    centring_error,
    record_tour,
    sample_waypoints,
    tour_stops,
)
from lidarnav.robot import preset
from lidarnav.world.generators import generate

SHORT = dict(n_waypoints=2, min_leg=1.5, max_leg=3.0, world_params={"corridor": {"layout": "straight"}})


@pytest.mark.parametrize("kind,seed", [("corridor", 0), ("office", 1), ("hall", 2)])
def test_waypoints_free_spaced_and_seeded(kind, seed):
    scene = generate(kind, seed)
    robot = preset("p3dx")
    cfg = ExpertConfig()
    wp = sample_waypoints(scene, robot, cfg, np.random.default_rng(seed))
    assert wp.shape == (6, 2)
    grid = scene.occupancy_grid(0.05, (scene.ground_z + 0.02, scene.ground_z + robot.height), mode="touch")
    d = grid.distance_field()
    ix, iy = grid.world_to_cell(wp[:, 0], wp[:, 1])
    assert (d[iy, ix] >= robot.bounding_radius + cfg.waypoint_clearance - 1e-9).all()
    legs = np.hypot(*np.diff(wp, axis=0).T)
    assert ((legs >= cfg.min_leg) & (legs <= cfg.max_leg)).all()
    for k in range(1, 6):
        assert np.hypot(*(wp[:k] - wp[k]).T).min() >= cfg.min_separation
    again = sample_waypoints(scene, robot, cfg, np.random.default_rng(seed))
    assert np.array_equal(wp, again)
    assert not np.array_equal(wp, sample_waypoints(scene, robot, cfg, np.random.default_rng(seed + 1)))


def test_waypoints_impossible_raise():
    scene = generate("corridor", 0, layout="straight")
    with pytest.raises(SpawnError, match="could not place"):
        sample_waypoints(scene, preset("p3dx"), ExpertConfig(min_leg=200.0, max_leg=300.0), np.random.default_rng(0))


def test_tour_stops_close_the_loop():
    wp = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 3.0]])
    s = tour_stops(wp)
    assert s.shape == (4, 3) and np.array_equal(s[0, :2], s[-1, :2])
    assert s[1, 2] == pytest.approx(0.0) and s[2, 2] == pytest.approx(math.pi / 2)
    assert s[3, 2] == pytest.approx(math.atan2(-3.0, -4.0)) and s[0, 2] == pytest.approx(s[3, 2])


@pytest.mark.parametrize(
    "bad",
    [dict(n_waypoints=1), dict(min_leg=5.0, max_leg=2.0), dict(max_steps=0), dict(mount_height_jitter=-0.01)],
)
def test_config_validation(bad):
    with pytest.raises(ConfigError):
        ExpertConfig(**bad)


def test_config_round_trip_and_unknown():
    c = ExpertConfig(max_steps=10, world_params={"hall": {"size": [10, 10]}})
    assert ExpertConfig.from_dict(c.to_dict()) == c
    with pytest.raises(ConfigError, match="bogus"):
        ExpertConfig.from_dict({"bogus": 1})


@pytest.fixture(scope="module")
def short_tour():
    """A whole two-stop tour A -> B -> A in a straight corridor (a few seconds of driving)."""
    return record_tour("corridor", 5, ExpertConfig(**SHORT), episode=7)


def test_short_tour_schema_and_labels(short_tour):
    a, m = short_tour.arrays, short_tour.meta
    n = validate_arrays(a)
    assert n == short_tour.samples > 20
    assert m["closed"] and m["legs_ok"] == 2 and m["failure"] is None
    assert a["cloud"].shape == (n, CLOUD_POINTS, 3) and a["scan"].shape == (n, SCAN_BINS)
    assert set(a) == set(SAMPLE_FIELDS)
    assert (a["episode"] == 7).all() and m["episode"] == 7 and m["world_kind"] == "corridor"
    # segments run 0 then 1; the target is eq. 2 to the segment's stop, from either pose
    seg = a["segment"]
    assert seg[0] == 0 and seg[-1] == 1 and (np.diff(seg) >= 0).all()
    stops = m["waypoints"]
    assert np.allclose(a["target_gt"], relative_targets(a["pose_gt"], stops[seg + 1]), atol=1e-5)
    assert np.allclose(a["target_odom"], relative_targets(a["pose_odom"], stops[seg + 1]), atol=1e-5)
    # the first sample is at A, the end of each leg is within the goal tolerance (+ one step) of its stop
    assert np.hypot(*(a["pose_gt"][0, :2] - stops[0, :2])) < 1e-9
    last0 = np.flatnonzero(seg == 0)[-1]
    assert np.hypot(*a["target_gt"][last0, :2]) < 0.3 + 0.06
    # tour clock: 0.1 s steps without a restart at the leg change
    assert np.allclose(np.diff(a["t"]), 0.1, atol=1e-4)
    assert np.array_equal(a["behaviour"], quantise_behaviour(a["cmd"]))
    assert np.isfinite(a["scan"]).all() and (a["scan"] <= SCAN_RANGE_MAX).all() and (a["scan"] > 0).all()
    # a straight corridor: walls a metre or so left and right, so the side bins mostly have returns (not while the
    # robot turns round at B and looks along the corridor)
    side = np.concatenate([a["scan"][:, 170:190], a["scan"][:, 530:550]], axis=1).min(axis=1)
    assert np.mean(side < 3.0) > 0.7


def test_cloud_is_cropped_lidar_frame(short_tour):
    c = short_tour.arrays["cloud"]
    assert (np.abs(c[..., :2]) <= 6.0 + 1e-5).all() and (c[..., 2] >= -0.45 - 1e-5).all() and (c[..., 2] <= 1.5).all()
    # the floor (0.6 m below the LiDAR) is cut by the crop box: no point near z = -0.6
    assert (c[..., 2] > -0.5).all()


def test_odometry_drifts_but_stays_close(short_tour):
    a = short_tour.arrays
    err = np.hypot(*(a["pose_gt"][:, :2] - a["pose_odom"][:, :2]).T)
    assert err[0] == 0.0 and err[-1] > 1e-4 and err.max() < 0.5


def test_twist_carries_into_next_leg(short_tour):
    a = short_tour.arrays
    i = np.flatnonzero(a["segment"] == 1)[0]
    step = np.hypot(*(a["pose_gt"][i, :2] - a["pose_gt"][i - 1, :2]))
    step_next = np.hypot(*(a["pose_gt"][i + 1, :2] - a["pose_gt"][i, :2]))
    # the robot keeps moving through the stop (a stop-and-restart would show a zero step)
    assert step > 0.005 or step_next > 0.005


def test_tour_deterministic():
    cfg = ExpertConfig(max_steps=15, **SHORT)
    t1 = record_tour("corridor", 11, cfg)
    t2 = record_tour("corridor", 11, cfg)
    assert t1.samples == 15 and t1.meta["failure"] == "max_steps"
    for k in SAMPLE_FIELDS:
        assert np.array_equal(t1.arrays[k], t2.arrays[k]), k
    t3 = record_tour("corridor", 12, cfg)
    assert not np.array_equal(t1.arrays["cloud"], t3.arrays["cloud"])


def test_mount_height_jitter_moves_the_sensor_per_tour_within_bounds():
    nominal = preset("p3dx").lidar_mount[2]
    cfg = ExpertConfig(max_steps=5, mount_height_jitter=0.05, **SHORT)
    tourers = [ExpertTourer(generate("corridor", s), cfg, seed=s) for s in range(6)]
    heights = {e.lidar_height for e in tourers}
    assert len(heights) == 6 and all(abs(h - nominal) <= 0.05 for h in heights)
    assert all(e.lidar3d.mount.z == e.lidar_height for e in tourers)  # the recording sensor is the moved one
    assert ExpertTourer(generate("corridor", 3), ExpertConfig(**SHORT), seed=3).lidar_height == nominal
    t = record_tour("corridor", 11, cfg)
    t0 = record_tour("corridor", 11, ExpertConfig(max_steps=5, **SHORT))
    assert t.meta["lidar_height_m"] != t0.meta["lidar_height_m"] == round(nominal, 4)


def test_expert_costmap_centres_the_path():
    """The expert's wide, gentle inflation puts the global path near the corridor centre line; the
    Navigator's default (0.55 m, factor 5) leaves a flat zero-cost band where the path hugs one side."""
    scene = generate("corridor", 3, layout="L", width=2.4)
    robot = preset("p3dx")
    grid = scene.occupancy_grid(0.05, (scene.ground_z + 0.02, scene.ground_z + robot.height), mode="touch")
    dist = grid.distance_field()
    cfg = ExpertConfig()
    wp = sample_waypoints(
        scene, robot, ExpertConfig(min_leg=6.0, max_leg=30.0, n_waypoints=2), np.random.default_rng(0)
    )
    clear = {}
    for name, kw in [("expert", {}), ("default", dict(inflation_radius=0.55, cost_scaling_factor=5.0))]:
        t = ExpertTourer(scene, ExpertConfig(**{**cfg.to_dict(), **kw, "scan_z_band": cfg.scan_z_band}), 0)
        res = t.nav.planner.plan(t.nav.costmap, wp[0], wp[1])
        assert res.success
        p = res.path
        s = np.linspace(0, 1, 20)[:, None]
        pts = np.vstack([p[i] + s * (p[i + 1] - p[i]) for i in range(len(p) - 1)])
        ix, iy = grid.world_to_cell(pts[:, 0], pts[:, 1])
        clear[name] = dist[iy, ix]
    # corridor half-width 1.2 m: the expert's path keeps ~1 m from the walls on average, the default's less
    assert clear["expert"].mean() > clear["default"].mean() + 0.1
    assert np.percentile(clear["expert"], 10) > np.percentile(clear["default"], 10)


@pytest.mark.parametrize("left,right,expected", [(1.0, 1.0, 0.0), (0.5, 1.5, 0.5), (2.0, SCAN_RANGE_MAX, np.nan)])
def test_centring_error(left, right, expected):
    scan = np.full((1, SCAN_BINS), 5.0, np.float32)
    centres = -180.0 + (np.arange(SCAN_BINS) + 0.5) * 0.5
    scan[0, np.abs(centres - 90) <= 10] = left
    scan[0, np.abs(centres + 90) <= 10] = right
    got = centring_error(scan)[0]
    assert (np.isnan(got) and np.isnan(expected)) or got == pytest.approx(expected)
