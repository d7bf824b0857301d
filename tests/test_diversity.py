"""Training-world diversity (issue 26): generator parameters and materials drawn per training world, seeded, never
in an evaluation world."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lidarnav.errors import ConfigError
from lidarnav.learning.diversity import draw_params, mix_surfaces, training_world
from lidarnav.learning.expert import ExpertConfig
from lidarnav.world.generators import generate

RANGES = {"cluttered": {"density": [0.05, 0.25], "n_waypoints": [2, 5], "circle_fraction": {"choice": [0.0, 1.0]}}}


@pytest.mark.parametrize("cfg, match", [
    ({"world_param_ranges": {"moon": {"size": [1, 2]}}}, r"unknown world kind 'moon'"),
    ({"world_param_ranges": {"office": {"colour": [1, 2]}}}, r"world_param_ranges\.office\.colour: office has no"),
    ({"world_param_ranges": {"office": {"glass_fraction": [0.5, 0.1]}}}, r"glass_fraction: expected \[lo, hi\]"),
    ({"world_param_ranges": {"office": {"glass_fraction": {"pick": [0.1]}}}}, r"expected \{choice"),
    ({"surface_mix": {"mirror": 0.1}}, r"surface_mix: unknown material 'mirror'"),
    ({"surface_mix": {"glass": 1.5}}, r"surface_mix\.glass: expected a fraction"),
    ({"surface_mix": {"glass": 0.7, "black": 0.6}}, r"add up to more than 1"),
])
def test_bad_diversity_settings_name_the_key(cfg, match):
    with pytest.raises(ConfigError, match=match):
        ExpertConfig.from_dict(cfg)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10**8))
def test_drawn_parameters_lie_in_their_ranges_and_repeat_per_seed(ws):
    p = draw_params("cluttered", ws, {"size": [8.0, 8.0]}, RANGES)
    assert p["size"] == [8.0, 8.0]  # the fixed ones stay
    assert 0.05 <= p["density"] <= 0.25 and isinstance(p["n_waypoints"], int) and 2 <= p["n_waypoints"] <= 5
    assert p["circle_fraction"] in (0.0, 1.0)
    assert draw_params("cluttered", ws, {"size": [8.0, 8.0]}, RANGES) == p
    assert draw_params("office", ws, {}, RANGES) == {}  # a kind without ranges is as fixed


def test_worlds_differ_across_seeds_and_the_default_is_the_old_world():
    draws = {round(draw_params("cluttered", ws, {}, RANGES)["density"], 6) for ws in range(20)}
    assert len(draws) == 20
    c = ExpertConfig(world_param_ranges=RANGES)
    a, b = training_world("cluttered", 21_000_001, c), training_world("cluttered", 21_000_001, c)
    import numpy as np

    assert len(a.solids) == len(b.solids) and all(
        np.array_equal(np.asarray(x.vertices), np.asarray(y.vertices)) for x, y in zip(a.solids, b.solids, strict=True))
    plain = training_world("cluttered", 21_000_001, ExpertConfig())
    ref = generate("cluttered", 21_000_001)
    assert len(plain.solids) == len(ref.solids) and all(
        x.material == y.material and x.z_max == y.z_max for x, y in zip(plain.solids, ref.solids, strict=True))


def test_surface_mix_remakes_a_drawn_share_of_the_solids():
    scene = generate("office", 21_000_003)
    n = len(scene.solids)
    mixed = mix_surfaces(scene, 21_000_003, {"glass": 0.4, "black": 0.4})
    share = mixed.meta["surface_mix"]
    assert 0 <= share["glass"] <= 0.4 and 0 <= share["black"] <= 0.4
    kinds = [s.material for s in mixed.solids]
    n_black = kinds.count("black")
    assert "black" in mixed.materials and mixed.materials["black"].lidar_visibility < 0.5
    assert abs(n_black / n - share["black"]) < 0.15  # the drawn share, within sampling
    # geometry unchanged, every other solid untouched
    for s, t in zip(scene.solids, mixed.solids, strict=True):
        assert s.kind == t.kind and s.z_min == t.z_min and s.z_max == t.z_max
        assert t.material in (s.material, "glass", "black")
    assert mix_surfaces(scene, 21_000_003, {}) is scene


def test_an_evaluation_world_is_never_diversified():
    with pytest.raises(ConfigError, match="evaluation world seed"):
        training_world("office", 1_000_000_005, ExpertConfig(surface_mix={"glass": 0.2}))
    training_world("office", 1_000_000_005, ExpertConfig())  # without diversity: as any world


def test_the_collection_records_tours_in_the_drawn_worlds():
    from lidarnav.learning.expert import record_tour

    c = ExpertConfig(world_param_ranges={"cluttered": {"density": [0.02, 0.03]}}, surface_mix={"black": 1.0},
                     max_steps=30)
    t = record_tour("cluttered", 21_000_002, c)
    assert t.samples == 30 and t.meta["world_seed"] == 21_000_002


def test_a_range_the_generator_refuses_is_named():
    c = ExpertConfig(world_param_ranges={"office": {"door_width": [0.5, 0.6]}})
    with pytest.raises(ConfigError, match=r"training world office/21000004 with the drawn parameters .*narrow "
                                          r"world_param_ranges\.office"):
        training_world("office", 21_000_004, c)


def test_the_diverse_recipe_makes_every_kind():
    from pathlib import Path

    from lidarnav.learning.lko import load_lko_config

    cfg = load_lko_config(Path(__file__).resolve().parents[1] / "configs" / "lko" / "diverse.yaml")
    c = ExpertConfig.from_dict(dict(cfg.collect.expert))
    assert c.surface_mix == {"glass": 0.15, "black": 0.15} and c.mount_height_jitter == 0.05
    for k in cfg.kinds:
        assert c.world_param_ranges[k]
        training_world(k, 21_000_000 + 7, c)


def test_the_lidar_pitch_is_drawn_per_tour():
    from lidarnav.learning.expert import ExpertTourer, record_tour

    with pytest.raises(ConfigError, match="mount_pitch_jitter"):
        ExpertConfig(mount_pitch_jitter=7.0)
    c = ExpertConfig(mount_pitch_jitter=2.0, max_steps=20)
    scene = generate("corridor", 21_000_001)
    pitches = {round(ExpertTourer(scene, c, seed=s).lidar_pitch, 6) for s in range(8)}
    assert len(pitches) == 8 and all(abs(p) <= 2.0 for p in pitches)
    t = ExpertTourer(scene, c, seed=3)
    assert t.lidar3d.config.tilt_deg == (t.lidar_pitch, 0.0)
    assert ExpertTourer(scene, ExpertConfig(), seed=3).lidar3d.config.tilt_deg == (0.0, 0.0)
    assert abs(record_tour("corridor", 21_000_001, c).meta["lidar_pitch_deg"]) <= 2.0


def test_targets_from_the_scan_matching_estimate():
    """pose_estimate = scan_matching records the estimate eval il gives the robot as pose_odom / target_odom: on a
    tour whose wheels slip badly it stays near the truth where the wheels alone drift away."""
    import numpy as np

    from lidarnav.learning.expert import record_tour

    with pytest.raises(ConfigError, match="pose_estimate must be one of wheels, scan_matching"):
        ExpertConfig(pose_estimate="gps")
    base = {"odometry_slip": 0.25, "max_steps": 150}
    wheels = record_tour("corridor", 21_000_005, ExpertConfig(**base))
    sm = record_tour("corridor", 21_000_005, ExpertConfig(**base, pose_estimate="scan_matching"))
    assert sm.meta["pose_estimate"] == "scan_matching" and wheels.meta["pose_estimate"] == "wheels"
    np.testing.assert_array_equal(sm.arrays["pose_gt"], wheels.arrays["pose_gt"])  # the same drive

    def err(t):
        d = t.arrays["pose_odom"][:, :2] - t.arrays["pose_gt"][:, :2]
        return float(np.hypot(d[:, 0], d[:, 1])[-1])

    assert err(sm) < 0.06 and err(sm) < 0.5 * err(wheels), (err(sm), err(wheels))  # 0.028 vs 0.100 m
    goals = sm.arrays["target_gt"]  # the targets are recomputed from the recorded estimate
    assert goals.shape == sm.arrays["target_odom"].shape
    assert np.allclose(sm.arrays["target_odom"][0, :2], goals[0, :2], atol=0.05)
