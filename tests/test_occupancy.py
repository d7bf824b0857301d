"""Log-odds occupancy mapping (lidarnav.slam.occupancy): Bresenham tracing, clamping, growth, exports."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lidarnav.errors import ConfigError
from lidarnav.io.laserlog import LaserLog, ScanRecord
from lidarnav.slam.occupancy import LogOddsGrid, OccupancyConfig, _trace, build_map

CFG = OccupancyConfig(resolution=0.1, grow_margin=2.0)


@settings(max_examples=60, deadline=None)
@given(st.integers(-30, 30), st.integers(-30, 30), st.booleans())
def test_bresenham_cells(dx, dy, hit):
    g = np.zeros((80, 80), dtype=np.float32)
    x0, y0 = 40, 40
    _trace(g, x0, y0, np.array([x0 + dx]), np.array([y0 + dy]), np.array([hit]), np.float32(-0.4),
           np.float32(0.85), np.float32(-2.0), np.float32(3.5))
    touched = np.argwhere(g != 0)
    assert len(touched) == max(abs(dx), abs(dy)) + 1  # one cell per step of the major axis, plus the end
    end = g[y0 + dy, x0 + dx]
    assert end == pytest.approx(0.85 if hit else -0.4)
    if dx or dy:
        assert g[y0, x0] == pytest.approx(-0.4)
        # every touched cell lies within half a cell of the ideal line
        pts = touched[:, ::-1] - np.array([x0, y0])
        d = np.abs(pts[:, 0] * dy - pts[:, 1] * dx) / math.hypot(dx, dy)
        assert d.max() <= 0.75


def test_clamping_and_probability():
    g = LogOddsGrid(CFG)
    ang = np.array([0.0])
    for _ in range(20):
        g.integrate((0.0, 0.0, 0.0), np.array([1.0]), ang)
    ix, iy = g.world_to_cell(np.array([1.0, 0.0]))
    assert g.data[iy, ix] == pytest.approx(CFG.l_max)
    jx, jy = g.world_to_cell(np.array([0.5, 0.0]))
    assert g.data[jy, jx] == pytest.approx(CFG.l_min)
    p = g.probability()
    assert p[iy, ix] > 0.95 and p[jy, jx] < 0.15
    t = g.trinary()
    assert t[iy, ix] == 1 and t[jy, jx] == 0 and (t == -1).sum() > 0


def test_grid_grows_and_keeps_contents():
    g = LogOddsGrid(CFG)
    g.integrate((0.0, 0.0, 0.0), np.array([1.0]), np.array([0.0]))
    before = g.data.copy()
    cx, cy = g.world_to_cell(np.array([1.0, 0.0]))
    val = g.data[cy, cx]
    shape0 = g.shape
    g.integrate((0.0, 0.0, 0.0), np.array([8.0, 9.0]), np.array([math.pi / 2, math.pi]))
    assert g.shape[0] > shape0[0] and g.shape[1] > shape0[1]
    cx, cy = g.world_to_cell(np.array([1.0, 0.0]))
    assert g.data[cy, cx] == val
    assert np.count_nonzero(g.data) > np.count_nonzero(before)
    x0, x1, y0, y1 = g.extent
    assert x0 <= -9.0 and y1 >= 8.0


@pytest.mark.parametrize("free_range,expect_free", [(0.0, False), (2.0, True)])
def test_no_return_beams(free_range, expect_free):
    g = LogOddsGrid(OccupancyConfig(resolution=0.1, free_range=free_range))
    g.integrate((0.0, 0.0, 0.0), np.array([np.inf, np.nan, 1.0]), np.array([0.0, 0.1, math.pi / 2]), range_max=5.0)
    ix, iy = g.world_to_cell(np.array([1.5, 0.0]))
    assert (g.data[iy, ix] < 0) == expect_free
    assert (g.data > 0).sum() == 1  # only the one real return is occupied


def _room_log():
    walls = np.array([[-3, -2, 3, -2], [3, -2, 3, 2], [3, 2, -3, 2], [-3, 2, -3, -2]], float)
    ang = np.linspace(-math.pi, math.pi, 720, endpoint=False)
    poses = np.array([[-1.0, 0.0, 0.0], [0.0, 0.5, 0.5], [1.0, -0.5, -1.0]])
    scans = []
    for p in poses:
        d = np.stack([np.cos(ang + p[2]), np.sin(ang + p[2])], 1)
        a, e = walls[:, :2], walls[:, 2:] - walls[:, :2]
        den = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]
        den = np.where(np.abs(den) < 1e-12, np.nan, den)
        w = a[None] - p[None, None, :2]
        t = (w[..., 0] * e[None, :, 1] - w[..., 1] * e[None, :, 0]) / den
        u = (w[..., 0] * d[:, None, 1] - w[..., 1] * d[:, None, 0]) / den
        with np.errstate(invalid="ignore"):
            r = np.where((t > 0) & (u >= 0) & (u <= 1), t, np.inf).min(1)
        scans.append(ScanRecord(t=0.0, ranges=r, angles=ang, odom=p.copy(), range_max=20.0))
    return LaserLog(scans), poses


def test_build_map_of_a_room():
    log, poses = _room_log()
    g = build_map(log, poses, OccupancyConfig(resolution=0.05))
    t = g.trinary()
    ys, xs = np.nonzero(t == 1)
    wx = g.origin[0] + (xs + 0.5) * 0.05
    wy = g.origin[1] + (ys + 0.5) * 0.05
    dist = np.minimum(np.abs(np.abs(wx) - 3.0), np.abs(np.abs(wy) - 2.0))
    assert len(xs) > 150 and dist.max() < 0.08  # occupied cells are on the walls
    inside = (np.abs(wx) < 2.7) & (np.abs(wy) < 1.7)
    assert not inside.any()
    fy, fx = np.nonzero(t == 0)
    fwx, fwy = g.origin[0] + (fx + 0.5) * 0.05, g.origin[1] + (fy + 0.5) * 0.05
    assert np.all((np.abs(fwx) < 3.05) & (np.abs(fwy) < 2.05))  # no free space behind the walls
    assert len(fx) > 0.8 * (5.8 * 3.8 / 0.05**2)
    with pytest.raises(ConfigError):
        build_map(log, poses[:2])


def test_exports_round_trip(tmp_path):
    from lidarnav.world.grid import rasterize
    from lidarnav.world.importers import load_ros_map

    log, poses = _room_log()
    g = build_map(log, poses, OccupancyConfig(resolution=0.05)).cropped()
    png = g.save_png(tmp_path / "m.png", trajectory=poses, scale=2)
    from PIL import Image

    im = Image.open(png)
    assert im.size == (2 * g.shape[1], 2 * g.shape[0])
    arr = np.asarray(im)
    assert (arr[..., 0] > 200).any() and ((arr[..., 0] > 200) & (arr[..., 1] < 60)).any()  # red trajectory
    yml, pgm = g.save_ros_map(tmp_path / "m.yaml")
    assert pgm.read_bytes().startswith(b"P5")
    scene = load_ros_map(yml, unknown_as="free")
    occ = rasterize(scene, 0.05, mode="center")
    assert occ.data.shape == g.shape
    assert np.array_equal(occ.data, g.trinary() == 1)


@pytest.mark.parametrize(
    "kw", [{"resolution": 0}, {"l_occ": -1.0}, {"l_min": 1.0}, {"max_range": 0}, {"free_thresh": 0.9}]
)
def test_config_errors(kw):
    with pytest.raises(ConfigError):
        OccupancyConfig(**kw)
