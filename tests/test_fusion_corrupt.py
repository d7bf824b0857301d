"""Paper 002 §6 corruption registry: names, seeding, and what each kind does to a frame."""

from __future__ import annotations

import numpy as np
import pytest

from lidarnav.errors import ConfigError
from lidarnav.learning.fusion import corrupt


def _frames():
    rng = np.random.default_rng(0)
    cam = rng.uniform(20, 235, (3, 120, 160)).astype(np.float32)
    lid = rng.uniform(0.5, 8.0, (1, 900, 16)).astype(np.float32)
    return cam, lid


def test_registry_names_and_columns():
    names = corrupt.resolve("all")
    assert names[0] == "clean" and len(names) == len(set(names))
    for n in (
        "camera_off",
        "lidar_off",
        "camera_occluded",
        "lidar_occluded",
        "camera_brightness",
        "camera_contrast",
        "camera_saturation",
        "both_additive",
        "lidar_multiplicative",
        "camera_salt_pepper",
    ):
        assert n in names
    assert "both_off" not in names
    assert [c for c, _ in corrupt.PAPER_COLUMNS] == corrupt.resolve("paper")
    with pytest.raises(ConfigError, match="unknown corruption condition 'nope'"):
        corrupt.resolve("clean,nope")


def test_off_and_clean_and_inputs_untouched():
    cam, lid = _frames()
    c0, l0 = cam.copy(), lid.copy()
    a, b = corrupt.apply("camera_off", cam, lid, np.random.default_rng(0))
    assert not a.any() and np.array_equal(b, lid)
    a, b = corrupt.apply("lidar_off", cam, lid, np.random.default_rng(0))
    assert np.array_equal(a, cam) and not b.any()
    a, b = corrupt.apply("clean", cam, lid, np.random.default_rng(0))
    assert np.array_equal(a, cam) and np.array_equal(b, lid)
    assert np.array_equal(cam, c0) and np.array_equal(lid, l0)


def test_occlusion_regions():
    cam, lid = _frames()
    a, _ = corrupt.apply("camera_occluded_left", cam, lid, np.random.default_rng(0))
    assert not a[:, :, :53].any() and np.array_equal(a[:, :, 53:], cam[:, :, 53:])
    _, b = corrupt.apply("lidar_occluded_low", cam, lid, np.random.default_rng(0))
    assert not b[:, :, :8].any() and np.array_equal(b[:, :, 8:], lid[:, :, 8:])
    a, _ = corrupt.apply("camera_occluded", cam, lid, np.random.default_rng(3))
    frac = float((a == 0).mean())
    assert 0.2 < frac < 0.6  # a third, a half or the centre quarter


def test_blends_noise_and_seeding():
    cam, lid = _frames()
    r = corrupt.sample_rng(7, "camera_brightness", 5)
    alpha = np.random.default_rng([7, __import__("zlib").crc32(b"camera_brightness"), 5]).uniform()
    a, _ = corrupt.apply("camera_brightness", cam, lid, r)
    assert np.allclose(a, alpha * cam, rtol=1e-5)
    a, _ = corrupt.apply("camera_saturation", cam, lid, corrupt.sample_rng(1, "x", 0))
    spread = lambda x: float(np.abs(x - x.mean(axis=0)).mean())  # noqa: E731  channel spread falls
    assert spread(a) < spread(cam)
    a1, b1 = corrupt.apply("both_additive", cam, lid, corrupt.sample_rng(3, "both_additive", 9))
    a2, b2 = corrupt.apply("both_additive", cam, lid, corrupt.sample_rng(3, "both_additive", 9))
    assert np.array_equal(a1, a2) and np.array_equal(b1, b2)
    assert 0 <= a1.min() and a1.max() <= 255 and b1.max() <= lid.max() + 1e-6
    d = np.abs(a1 - cam)
    assert 40 < float(d.mean()) < 80 and float(d.max()) <= 127.5 + 1e-3
    a, _ = corrupt.apply("camera_multiplicative", cam, lid, corrupt.sample_rng(0, "m", 0))
    assert (a <= cam + 1e-4).all() and abs(float((a / cam).mean()) - 0.5) < 0.01
    _, b = corrupt.apply("lidar_salt_pepper", cam, lid, corrupt.sample_rng(0, "s", 0))
    changed = float((b != lid).mean())
    assert abs(changed - corrupt.SALT_PEPPER_FRACTION) < 0.02
