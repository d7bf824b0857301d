"""Features (paper 001, §3.5): ring curvature edge / planar labels in a simulated box room, slope, elevation
gradient, and wall lines from a 2D scan of a rectangular room."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lidarnav.errors import ConfigError
from lidarnav.perception.base import build_stage
from lidarnav.perception.features import (
    FEATURE_EDGE,
    FEATURE_NONE,
    FEATURE_PLANAR,
    elevation_map,
    extract_lines,
    fit_line,
    lines_from_scan,
    ring_features,
)
from lidarnav.pointcloud import PointCloud
from lidarnav.robot import RobotState
from lidarnav.sensors import Lidar2D, Lidar3D, packed_for
from lidarnav.world.scene import Scene, Solid

W, H, TOP = 10.0, 8.0, 3.0
BOXES = [
    Solid.box(7.0, 2.5, 1.0, 0.8, 0.5, z_max=2.0),
    Solid.box(2.5, 5.5, 1.2, 1.0, -0.3, z_max=2.0),
    Solid.box(6.5, 6.0, 0.8, 0.8, 0.9, z_max=2.0),
]
EPS = 1e-3


def _room(w, h, top=2.5, t=0.3, extra=()) -> Scene:
    sc = Scene(bounds=(-1.0, -1.0, w + 1.0, h + 1.0))
    for r in ((-t, -t, w + t, 0.0), (-t, h, w + t, h + t), (-t, 0.0, 0.0, h), (w, 0.0, w + t, h)):
        sc.add(Solid.rect(*r, z_max=top))
    for s in extra:
        sc.add(s)
    return sc


@pytest.fixture(scope="module", params=[(4.0, 3.5, 0.3), (5.5, 4.2, -2.0)])
def box_room(request):
    x, y, th = request.param
    sc = _room(W, H, TOP, extra=BOXES)
    lid = Lidar3D()
    cloud = lid.read(packed_for(sc), 0, RobotState(x, y, th)).cloud
    o = lid.mount.world_origin(RobotState(x, y, th))
    c, s = math.cos(o[3]), math.sin(o[3])
    p = cloud.xyz.astype(np.float64)
    world = np.column_stack([o[0] + c * p[:, 0] - s * p[:, 1], o[1] + s * p[:, 0] + c * p[:, 1], o[2] + p[:, 2]])
    # which surface each return is on: 0-3 walls, 10 + 10 b + k face k of box b, -1 floor
    sid = np.full(len(p), -99)
    sid[np.abs(world[:, 2]) < EPS] = -1
    walls = (np.abs(world[:, 0]), np.abs(world[:, 0] - W), np.abs(world[:, 1]), np.abs(world[:, 1] - H))
    for k, dist in enumerate(walls):
        sid[(dist < EPS) & (world[:, 2] > EPS)] = k
    at_edge = np.zeros(len(p), bool)
    spacing = np.hypot(p[:, 0], p[:, 1]) * (2 * math.pi / 1800)  # horizontal distance between columns
    for b, box in enumerate(BOXES):
        n, d = box.halfplanes()
        e = world[:, :2] @ n.T - d
        on = (np.abs(e) < EPS) & (e.max(axis=1, keepdims=True) < EPS) & (world[:, 2:3] < box.z_max - EPS)
        for k in range(len(d)):
            sid[on[:, k]] = 10 + 10 * b + k
        dv = np.min(np.linalg.norm(world[:, None, :2] - box.vertices[None], axis=2), axis=1)
        at_edge |= on.any(axis=1) & (dv < 0.6 * spacing)  # the return(s) next to a vertical box edge
    col = np.rint((cloud.azimuth.astype(np.float64) + math.pi) / (2 * math.pi / 1800)).astype(np.int64) % 1800
    ring = cloud.ring.astype(np.int64)
    grid = np.full((16, 1800), -99)
    grid[ring, col] = sid
    same = np.ones(len(p), bool)
    for j in range(-5, 6):
        same &= grid[ring, (col + j) % 1800] == sid
    return cloud, sid, same, at_edge, ring, col


def test_walls_planar_and_box_edges_edge(box_room):
    cloud, sid, same, at_edge, _, _ = box_room
    f = ring_features(cloud)
    wall = (sid >= 0) & (sid < 4) & same  # wall points whose ring neighbourhood is all the same wall
    floor = (sid == -1) & same
    assert wall.sum() > 5000 and at_edge.sum() > 40
    frac_wall = float((f.label[wall] == FEATURE_PLANAR).mean())
    frac_edge = float((f.label[at_edge] == FEATURE_EDGE).mean())
    print(f"\nwalls planar {frac_wall:.4f} of {wall.sum()}, box edges edge {frac_edge:.4f} of {at_edge.sum()}")
    assert frac_wall >= 0.9 and frac_edge >= 0.9
    assert (f.label[floor] == FEATURE_PLANAR).mean() >= 0.9
    # edges are rare and sit on the boxes or at the room's corners
    assert (f.label == FEATURE_EDGE).mean() < 0.02
    assert np.all(np.isfinite(f.curvature[wall])) and np.nanmax(f.curvature[wall]) < 0.05
    # LOAM's own normalisation orders the points the same way
    loam = ring_features(cloud, mode="loam", edge_threshold=3e-3, planar_threshold=3e-4)
    assert (loam.label[wall] == FEATURE_PLANAR).mean() >= 0.9 and (loam.label[at_edge] == FEATURE_EDGE).mean() >= 0.9


def test_slope_floor_flat_walls_vertical(box_room):
    cloud, sid, same, _, ring, _ = box_room
    f = ring_features(cloud)
    floor = (sid == -1) & (ring > 0)
    wall = (sid >= 0) & (sid < 4) & (ring > 0)
    assert np.nanmedian(f.slope[floor]) < math.radians(1)
    assert np.nanmedian(f.slope[wall]) > math.radians(89)


def test_sector_caps_and_nms(box_room):
    cloud, _, _, _, ring, col = box_room
    free = ring_features(cloud)
    capped = ring_features(cloud, max_edges=2, max_planar=4, n_sectors=6)
    sector = ring * 6 + col * 6 // 1800
    for lab, cap in ((FEATURE_EDGE, 2), (FEATURE_PLANAR, 4)):
        counts = np.bincount(sector[capped.label == lab], minlength=96)
        assert counts.max() <= cap
    # the kept edges are the sharpest of their sector (occluding edges rank first)
    for s in np.unique(sector[capped.label == FEATURE_EDGE]):
        m = sector == s
        kept = capped.label[m] == FEATURE_EDGE
        cand = free.label[m] == FEATURE_EDGE
        score = np.where(free.boundary[m], np.inf, np.nan_to_num(free.curvature[m], nan=-np.inf))
        assert score[kept].min() >= score[cand & ~kept].max(initial=-np.inf)
    assert set(np.flatnonzero(capped.label == FEATURE_EDGE)) <= set(np.flatnonzero(free.label == FEATURE_EDGE))
    nms = ring_features(cloud, edge_nms=True)
    e = np.zeros((16, 1800), bool)
    e[ring[nms.label == FEATURE_EDGE], col[nms.label == FEATURE_EDGE]] = True
    assert not np.any(e & np.roll(e, 1, axis=1))  # no two neighbouring edges on a ring
    assert 0 < (nms.label == FEATURE_EDGE).sum() < (free.label == FEATURE_EDGE).sum()


def test_stage_fields_and_empty(box_room):
    cloud = box_room[0]
    stage = build_stage("loam_features")
    out = stage(cloud)
    assert {"curvature", "feature", "slope"} <= set(out.fields) and "feature" not in cloud.fields
    assert out.feature.dtype == np.int8 and out.curvature.dtype == np.float32
    assert stage.last_info["edge"] == int((out.feature == FEATURE_EDGE).sum())
    edges = build_stage("loam_features", keep="edge")(cloud)
    assert len(edges) == stage.last_info["edge"] and np.all(edges.feature == FEATURE_EDGE)
    feats = build_stage("loam_features", keep="features")(cloud)
    assert np.all(feats.feature != FEATURE_NONE)
    empty = stage(cloud[:0])
    assert len(empty) == 0 and empty.feature.shape == (0,)
    for bad in ({"k": 0}, {"mode": "sharp"}, {"planar_threshold": 0.5, "edge_threshold": 0.1}, {"keep": "x"}):
        with pytest.raises(ConfigError):
            build_stage("loam_features", **bad)


def test_points_outside_the_grid_get_no_label():
    pts = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 5.0], [np.nan, 0.0, 0.0]])
    f = ring_features(PointCloud(pts))
    assert np.all(f.label == FEATURE_NONE) and np.all(np.isnan(f.curvature))


# ---------------------------------------------------------------------------------------------------------
# elevation gradient
# ---------------------------------------------------------------------------------------------------------
def test_elevation_map_gradient_of_a_ramp_and_a_step():
    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 10, (60000, 2))
    z = np.where(xy[:, 0] < 5, 0.1 * xy[:, 0], 0.5 + 0.1 * (xy[:, 0] - 5) + 0.0)
    z = np.where((xy[:, 0] > 7) & (xy[:, 1] > 7), z + 1.0, z)  # a 1 m block
    em = elevation_map(np.column_stack([xy, z]), resolution=0.25, bounds=(0, 0, 10, 10))
    assert em.z_max.shape == (40, 40)
    interior = em.gradient[5:20, 2:18]  # on the ramp, away from the block
    assert np.nanmedian(interior) == pytest.approx(0.1, abs=0.02)
    assert np.nanmax(em.gradient[26:34, 26:30]) > 1.0  # the block's edge at x = 7
    assert np.nanmax(em.step[5:20, 2:18]) < 0.05


# ---------------------------------------------------------------------------------------------------------
# 2D lines
# ---------------------------------------------------------------------------------------------------------
def _wall_lines_in_sensor_frame(pose, w, h):
    """(alpha, rho) of the four inner walls x=0, x=w, y=0, y=h seen from the pose."""
    x, y, th = pose
    out = []
    for nrm, d in (((1.0, 0.0), 0.0), ((1.0, 0.0), w), ((0.0, 1.0), 0.0), ((0.0, 1.0), h)):
        n = np.array(nrm)
        ns = np.array([math.cos(th) * n[0] + math.sin(th) * n[1], -math.sin(th) * n[0] + math.cos(th) * n[1]])
        rho = d - n @ [x, y]
        if rho < 0:
            ns, rho = -ns, -rho
        out.append((math.atan2(ns[1], ns[0]), rho))
    return out


@pytest.mark.parametrize("noise", [0.0, 0.005])
@pytest.mark.parametrize("pose", [(2.0, 1.5, 0.3), (4.5, 3.0, -2.2), (1.0, 3.2, 1.2)])
def test_lines_recover_the_four_walls(pose, noise):
    w, h = 6.0, 4.0
    sc = _room(w, h, t=0.2, extra=[Solid.box(4.5, 1.0, 0.5, 0.5, 0.3, z_max=1.0)])
    scan = Lidar2D(n_beams=720, noise_std=noise, max_range=12.0, seed=1).read(packed_for(sc), 0, RobotState(*pose))
    lines = lines_from_scan(scan)
    assert len(lines) >= 4
    walls = _wall_lines_in_sensor_frame(pose, w, h)
    top4 = lines[:4]  # the walls have the most support; the box's faces come after
    for alpha, rho in walls:
        errs = [(abs(math.remainder(ln.alpha - alpha, 2 * math.pi)), abs(ln.rho - rho)) for ln in top4]
        da, dr = min(errs, key=lambda e: e[0] + e[1])
        assert math.degrees(da) < 1.0 and dr < 0.02, (alpha, rho, da, dr)
    # one line per wall
    angles = sorted(round(math.degrees(ln.alpha) % 360) for ln in top4)
    assert len(set(angles)) == 4


def test_fit_line_and_split():
    t = np.linspace(0, 2, 50)
    p = np.column_stack([1.0 + t, 2.0 - 0.5 * t])
    ln = fit_line(p)
    assert ln.rms < 1e-12 and np.abs(ln.distance(p)).max() < 1e-12 and ln.rho >= 0
    assert ln.length == pytest.approx(math.hypot(2, 1))
    # an L: split at the corner, both arms recovered
    arm2 = np.column_stack([3.0 + 0.0 * t[1:], 1.0 + t[1:]])
    lines = extract_lines(np.vstack([p, arm2]), min_points=5)
    assert len(lines) == 2 and all(ln.rms < 1e-9 for ln in lines)
    assert extract_lines(np.zeros((0, 2))) == []
    with pytest.raises(ValueError):
        fit_line(np.zeros((1, 2)))


def test_collinear_pieces_merge_across_a_gap():
    x = np.r_[np.linspace(0, 2, 40), np.linspace(3, 5, 40)]
    p = np.column_stack([x, np.full_like(x, 1.0)])
    lines = extract_lines(p, max_gap=0.2)
    assert len(lines) == 1 and lines[0].n_points == 80


@settings(max_examples=40, deadline=None)
@given(
    alpha=st.floats(-math.pi, math.pi),
    rho=st.floats(0.5, 8.0),
    length=st.floats(1.0, 6.0),
    n=st.integers(10, 200),
)
def test_a_single_segment_is_found_exactly(alpha, rho, length, n):
    nrm = np.array([math.cos(alpha), math.sin(alpha)])
    d = np.array([-nrm[1], nrm[0]])
    t = np.linspace(-length / 2, length / 2, n)
    p = rho * nrm + t[:, None] * d
    lines = extract_lines(p, min_points=5, max_gap=1.0)
    assert len(lines) == 1
    ln = lines[0]
    assert abs(math.remainder(ln.alpha - alpha, 2 * math.pi)) < 1e-6 and abs(ln.rho - rho) < 1e-9
