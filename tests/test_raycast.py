"""Ray casting: hand-computed hits, heights, glass, the uniform grid against a brute-force reference,
multi-scene packing, footprint collision and clearance."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lidarnav.robot import PRESETS
from lidarnav.sensors.raycast import (
    FACE_BOTTOM,
    FACE_CEILING,
    FACE_CIRCLE,
    FACE_GROUND,
    FACE_NONE,
    FACE_TOP,
    PackedScenes,
    RayFan,
    cast_fan,
    cast_rays,
    clearance,
    footprint_hit,
    packed_for,
)
from lidarnav.world.scene import Material, Scene, Solid

INF = math.inf


def _scene(*solids, bounds=(-10.0, -10.0, 10.0, 10.0), **kw) -> Scene:
    sc = Scene(bounds=bounds, **kw)
    sc.extend(solids)
    return sc


def _cast(scene, x, y, z, az, tz=0.0, smax=1e6, urand=None, packed=None):
    """Cast rays with world azimuths ``az`` (yaw 0) from one origin; returns (s, prim, face) 1D arrays."""
    az = np.atleast_1d(np.asarray(az, dtype=float))
    tz = np.broadcast_to(np.asarray(tz, dtype=float), az.shape)
    smax = np.broadcast_to(np.asarray(smax, dtype=float), az.shape)
    ps = packed if packed is not None else packed_for(scene)
    s, p, f = cast_rays(ps, 0, np.array([[x, y, z, 0.0]]), az, tz, smax, urand)
    return s[0], p[0], f[0]


def _face_normal(scene, prim, face):
    A = packed_for(scene).arrays
    assert A.p_h0[prim] <= face < A.p_h1[prim]
    return np.array([A.hp_nx[face], A.hp_ny[face]])


# ---------------------------------------------------------------------------------------------
# hand-computed hits
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("d", [0.3, 1.0, 4.25, 9.0])
@pytest.mark.parametrize("thickness", [0.01, 0.1, 1.5])
def test_wall_along_x_hit_at_exact_distance(d, thickness):
    sc = _scene(Solid.rect(d, -3.0, d + thickness, 3.0))
    s, p, f = _cast(sc, 0.0, 0.0, 0.3, [0.0])
    assert s[0] == pytest.approx(d, abs=1e-12)
    assert p[0] == 0
    np.testing.assert_allclose(_face_normal(sc, p[0], f[0]), [-1.0, 0.0], atol=1e-12)
    # the opposite direction sees nothing: the scene has no other solid
    s, p, f = _cast(sc, 0.0, 0.0, 0.3, [math.pi])
    assert s[0] == INF and p[0] == -1 and f[0] == FACE_NONE


@pytest.mark.parametrize("alpha", [0.0, 0.3, 1.0, math.pi / 2, 2.5, -2.0, -math.pi / 4])
@pytest.mark.parametrize("beta", [0.0, 0.2, -0.35])
def test_rotated_wall_hit(alpha, beta):
    """A wall perpendicular to direction alpha whose near face is at distance d from (1, 2): the ray at
    alpha + beta hits at d / cos(beta)."""
    ox, oy, d, th = 1.0, 2.0, 3.0, 0.2
    cx = ox + (d + th / 2) * math.cos(alpha)
    cy = oy + (d + th / 2) * math.sin(alpha)
    sc = _scene(Solid.box(cx, cy, th, 6.0, yaw=alpha))
    s, p, f = _cast(sc, ox, oy, 0.5, [alpha + beta])
    assert s[0] == pytest.approx(d / math.cos(beta), abs=1e-9)
    np.testing.assert_allclose(_face_normal(sc, p[0], f[0]), [-math.cos(alpha), -math.sin(alpha)], atol=1e-9)


def test_segment_wall_hit_both_sides():
    # wall of thickness 0.2 centred on the segment (-2, 3)-(2, 3): faces at y = 2.9 and y = 3.1
    sc = _scene(Solid.segment_wall(-2.0, 3.0, 2.0, 3.0, thickness=0.2))
    s, _, _ = _cast(sc, 0.0, 0.0, 1.0, [math.pi / 2])
    assert s[0] == pytest.approx(2.9, abs=1e-12)
    s, _, _ = _cast(sc, 0.0, 6.0, 1.0, [-math.pi / 2])
    assert s[0] == pytest.approx(2.9, abs=1e-12)
    # past the segment's end the ray misses
    s, _, _ = _cast(sc, 2.05, 0.0, 1.0, [math.pi / 2])
    assert s[0] == INF


@pytest.mark.parametrize("corner", [(2.0, 1.0), (2.0, -1.0), (-3.0, 0.5), (-3.0, -2.0)])
def test_ray_aimed_at_box_corner(corner):
    """A ray aimed exactly at the near corner of an axis-aligned box hits at the corner distance."""
    cx, cy = corner
    sx, sy = math.copysign(1.0, cx), math.copysign(1.0, cy)
    sc = _scene(Solid.rect(min(cx, cx + sx), min(cy, cy + sy), max(cx, cx + sx), max(cy, cy + sy)))
    s, p, _ = _cast(sc, 0.0, 0.0, 0.3, [math.atan2(cy, cx)])
    assert p[0] == 0
    assert s[0] == pytest.approx(math.hypot(cx, cy), abs=1e-9)


@pytest.mark.parametrize("d", [0.5, 2.0, 7.0])
def test_ray_aimed_at_diamond_vertex(d):
    a = 1.0
    sc = _scene(Solid.box(d + a / math.sqrt(2), 0.0, a, a, yaw=math.pi / 4))
    s, p, f = _cast(sc, 0.0, 0.0, 0.3, [0.0])
    assert p[0] == 0 and f[0] >= 0
    assert s[0] == pytest.approx(d, abs=1e-9)
    # slightly to the side the ray meets a 45° face: extra travel equals the lateral offset
    s, _, _ = _cast(sc, 0.0, 0.1, 0.3, [0.0])
    assert s[0] == pytest.approx(d + 0.1, abs=1e-9)


@pytest.mark.parametrize("offset", [1e-9, 1e-6, 1e-3])
def test_ray_grazing_axis_aligned_face(offset):
    """Rays parallel to the top face y = 2 of the box [2, 3] x [1, 2]: outside misses, inside hits."""
    sc = _scene(Solid.rect(2.0, 1.0, 3.0, 2.0))
    s_out, _, _ = _cast(sc, 0.0, 2.0 + offset, 0.3, [0.0])
    s_in, p_in, f_in = _cast(sc, 0.0, 2.0 - offset, 0.3, [0.0])
    assert s_out[0] == INF
    assert s_in[0] == pytest.approx(2.0, abs=1e-12)
    np.testing.assert_allclose(_face_normal(sc, p_in[0], f_in[0]), [-1.0, 0.0], atol=1e-12)
    # the same from the far side, going -x
    s_out, _, _ = _cast(sc, 5.0, 1.0 - offset, 0.3, [math.pi])
    s_in, _, _ = _cast(sc, 5.0, 1.0 + offset, 0.3, [math.pi])
    assert s_out[0] == INF
    assert s_in[0] == pytest.approx(2.0, abs=1e-12)


@pytest.mark.parametrize("yaw", [0.3, 1.1, -2.2])
@pytest.mark.parametrize("offset", [1e-6, 1e-4])
def test_ray_grazing_rotated_face(yaw, offset):
    """A rotated box (length 4 along yaw, width 1); rays along yaw just outside / inside its side face."""
    cx, cy = 1.0, -0.5
    sc = _scene(Solid.box(cx, cy, 4.0, 1.0, yaw=yaw))
    c, s_ = math.cos(yaw), math.sin(yaw)
    nx, ny = -s_, c  # normal of the side face at local y = +0.5
    start = (cx - 4.0 * c, cy - 4.0 * s_)  # 4 m behind the centre along the axis: 2 m before the end face
    for sign, expect_hit in ((1.0, False), (-1.0, True)):
        lat = 0.5 + sign * offset
        ox, oy = start[0] + lat * nx, start[1] + lat * ny
        s, _, _ = _cast(sc, ox, oy, 0.3, [yaw])
        if expect_hit:
            assert s[0] == pytest.approx(2.0, abs=1e-9)
        else:
            assert s[0] == INF


@pytest.mark.parametrize("d, r", [(3.0, 0.5), (1.0, 0.9), (8.0, 0.05)])
def test_circle_hits(d, r):
    sc = _scene(Solid.circle(d, 0.0, r))
    s, p, f = _cast(sc, 0.0, 0.0, 0.3, [0.0])
    assert s[0] == pytest.approx(d - r, abs=1e-12)
    assert p[0] == 0 and f[0] == FACE_CIRCLE
    # off-axis: the chord entry of a ray at angle a
    a = 0.5 * math.asin(r / d)
    s, _, _ = _cast(sc, 0.0, 0.0, 0.3, [a])
    expect = d * math.cos(a) - math.sqrt(r * r - (d * math.sin(a)) ** 2)
    assert s[0] == pytest.approx(expect, abs=1e-9)
    # tangent rays: just inside the tangent angle hits near the tangent point, just outside misses
    tang = math.asin(r / d)
    for sgn in (1.0, -1.0):
        s_in, _, _ = _cast(sc, 0.0, 0.0, 0.3, [sgn * (tang - 1e-9)])
        s_out, _, _ = _cast(sc, 0.0, 0.0, 0.3, [sgn * (tang + 1e-9)])
        assert s_in[0] == pytest.approx(math.sqrt(d * d - r * r), abs=1e-3)
        assert s_out[0] == INF


@pytest.mark.parametrize("gap", [1e-6, 1e-3, 0.05])
def test_origin_in_free_space_next_to_obstacles(gap):
    """An origin ``gap`` away from a wall face: the ray into the wall hits at gap; away from it, the
    opposite wall; sideways along the gap, nothing but the far walls."""
    sc = _scene(Solid.rect(1.0, -5.0, 1.5, 5.0), Solid.rect(-4.5, -5.0, -4.0, 5.0), Solid.circle(0.0, 3.0, 0.5))
    ox = 1.0 - gap
    s, p, _ = _cast(sc, ox, 0.0, 0.3, [0.0, math.pi, math.pi / 2, -math.pi / 2])
    assert s[0] == pytest.approx(gap, abs=1e-12) and p[0] == 0
    assert s[1] == pytest.approx(ox + 4.0, abs=1e-12) and p[1] == 1
    assert s[2] == INF and s[3] == INF
    # next to the circle
    s, p, f = _cast(sc, 0.0, 2.5 - gap, 0.3, [math.pi / 2])
    assert s[0] == pytest.approx(gap, abs=1e-9) and p[0] == 2 and f[0] == FACE_CIRCLE


def test_rays_leaving_the_scene_return_inf():
    sc = _scene(Solid.rect(3.0, -1.0, 4.0, 1.0), bounds=(-5.0, -5.0, 5.0, 5.0))
    az = np.linspace(-math.pi, math.pi, 73)
    s, p, f = _cast(sc, 0.0, 0.0, 0.3, az)
    hit = np.abs(np.arctan2(np.sin(az), np.cos(az))) < math.atan2(1.0, 3.0) - 1e-9
    assert hit.sum() > 0
    assert np.all(np.isfinite(s[hit]))
    assert np.all(s[~hit] == INF) and np.all(p[~hit] == -1) and np.all(f[~hit] == FACE_NONE)
    # from outside the bounds: away from the scene nothing, towards it the box
    s, _, _ = _cast(sc, 20.0, 0.0, 0.3, [0.0, math.pi])
    assert s[0] == INF
    assert s[1] == pytest.approx(16.0, abs=1e-12)
    s, _, _ = _cast(sc, -30.0, 30.0, 0.3, [0.0, -math.pi / 2])
    assert s[0] == INF and s[1] == INF


def test_max_range_cut_off():
    sc = _scene(Solid.rect(5.0, -1.0, 6.0, 1.0))
    s, p, f = _cast(sc, 0.0, 0.0, 0.3, [0.0, 0.0, 0.0, 0.0], smax=[4.999, 5.0, 5.001, 100.0])
    assert s[0] == INF and p[0] == -1 and f[0] == FACE_NONE
    np.testing.assert_array_equal(s[1:], [5.0, 5.0, 5.0])
    # the ground is cut off the same way: tz = -0.1 from z = 0.3 meets it at s = 3
    s, _, f = _cast(sc, 0.0, 0.0, 0.3, [math.pi, math.pi], tz=-0.1, smax=[2.99, 3.01])
    assert s[0] == INF and f[0] == FACE_NONE
    assert s[1] == pytest.approx(3.0, abs=1e-12) and f[1] == FACE_GROUND


def test_polygon_with_repeated_vertices_behaves_like_the_clean_one():
    """A repeated vertex (as closing a ring by repeating the first point does) is a zero-length edge:
    it must not leave a NaN half-plane that makes the footprint empty for point queries."""
    clean = Solid.polygon([[2, -1], [3, -1], [3, 1], [2, 1]])
    dup = Solid.polygon([[2, -1], [3, -1], [3, -1], [3, 1], [2, 1], [2, -1]])
    np.testing.assert_array_equal(dup.vertices, clean.vertices)
    n, d = dup.halfplanes()
    assert np.all(np.isfinite(n)) and np.all(np.isfinite(d))
    assert dup.contains_xy(2.5, 0.0) and not dup.contains_xy(3.5, 0.0)
    az = np.array([0.0, 0.3, -0.3])
    np.testing.assert_array_equal(_cast(_scene(dup), 0, 0, 0.3, az)[0], _cast(_scene(clean), 0, 0, 0.3, az)[0])
    with pytest.raises(ValueError):
        Solid.polygon([[0, 0], [0, 0], [1, 1]])


def test_cache_follows_scene_changes():
    sc = _scene(Solid.rect(5.0, -1.0, 6.0, 1.0))
    s, _, _ = _cast(sc, 0.0, 0.0, 0.3, [0.0])
    assert s[0] == 5.0
    sc.add(Solid.rect(2.0, -1.0, 2.5, 1.0))
    s, p, _ = _cast(sc, 0.0, 0.0, 0.3, [0.0])
    assert s[0] == 2.0 and p[0] == 1


# ---------------------------------------------------------------------------------------------
# heights: pallets, ground, ceiling
# ---------------------------------------------------------------------------------------------
def _pallet_scene(**kw):
    return _scene(
        Solid.rect(1.5, -0.5, 2.3, 0.5, z_max=0.15, material="pallet"),
        Solid.rect(4.0, -3.0, 4.2, 3.0, z_max=2.5),
        **kw,
    )


def test_planar_ray_passes_over_low_pallet_and_hits_wall():
    sc = _pallet_scene()
    s, p, _ = _cast(sc, 0.0, 0.0, 0.3, [0.0, 0.1, -0.1])
    np.testing.assert_allclose(s, [4.0, 4.0 / math.cos(0.1), 4.0 / math.cos(0.1)], atol=1e-12)
    assert np.all(p == 1)
    # at z = 0.1 the planar ray hits the pallet's front face
    s, p, f = _cast(sc, 0.0, 0.0, 0.1, [0.0])
    assert s[0] == pytest.approx(1.5) and p[0] == 0
    np.testing.assert_allclose(_face_normal(sc, p[0], f[0]), [-1.0, 0.0], atol=1e-12)


@pytest.mark.parametrize("s_top", [1.6, 1.9, 2.25])
def test_downward_ray_hits_pallet_top(s_top):
    sc = _pallet_scene()
    h = 0.3
    tz = -(h - 0.15) / s_top  # reaches z = 0.15 at s_top, above the pallet's footprint
    s, p, f = _cast(sc, 0.0, 0.0, h, [0.0], tz=tz)
    assert p[0] == 0 and f[0] == FACE_TOP
    assert s[0] == pytest.approx(s_top, abs=1e-9)


def test_downward_ray_hits_pallet_front_face_or_passes_over_it():
    sc = _pallet_scene()
    # steep enough to be below 0.15 at x = 1.5: side face
    s, p, f = _cast(sc, 0.0, 0.0, 0.3, [0.0], tz=-0.15)
    assert s[0] == pytest.approx(1.5, abs=1e-12) and p[0] == 0 and f[0] >= 0
    # shallow: above the pallet until x = 2.3 (z = 0.3 - 0.05 * 2.3 = 0.185), then hits the wall at x = 4
    s, p, f = _cast(sc, 0.0, 0.0, 0.3, [0.0], tz=-0.05)
    assert s[0] == pytest.approx(4.0, abs=1e-12) and p[0] == 1 and f[0] >= 0


@pytest.mark.parametrize("h", [0.2, 0.6, 1.5])
@pytest.mark.parametrize("elev_deg", [1.0, 5.0, 15.0, 45.0, 80.0])
def test_ground_hit_distance(h, elev_deg):
    sc = _scene()
    e = math.radians(elev_deg)
    s, p, f = _cast(sc, 0.0, 0.0, h, [0.3], tz=-math.tan(e))
    assert f[0] == FACE_GROUND and p[0] == -1
    assert s[0] == pytest.approx(h / math.tan(e), rel=1e-12)


def test_ground_hit_with_raised_ground():
    sc = _scene(ground_z=0.5)
    s, _, f = _cast(sc, 0.0, 0.0, 1.0, [0.0], tz=-0.25)
    assert f[0] == FACE_GROUND and s[0] == pytest.approx(2.0, abs=1e-12)


@pytest.mark.parametrize("tz", [0.1, 0.5, 2.0])
def test_ceiling_hit(tz):
    sc = _scene(ceiling_z=2.5)
    s, p, f = _cast(sc, 0.0, 0.0, 0.3, [1.0], tz=tz)
    assert f[0] == FACE_CEILING and p[0] == -1
    assert s[0] == pytest.approx(2.2 / tz, rel=1e-12)
    # without a ceiling an upward ray sees nothing
    s, _, f = _cast(_scene(), 0.0, 0.0, 0.3, [1.0], tz=tz)
    assert s[0] == INF and f[0] == FACE_NONE


def test_upward_ray_hits_bottom_of_overhang():
    sc = _scene(Solid.rect(2.0, -1.0, 4.0, 1.0, z_min=1.0, z_max=1.2, material="shelf"), ceiling_z=3.0)
    s, p, f = _cast(sc, 0.0, 0.0, 0.3, [0.0], tz=0.25)  # z = 1.0 at s = 2.8
    assert p[0] == 0 and f[0] == FACE_BOTTOM and s[0] == pytest.approx(2.8, abs=1e-12)
    # a planar ray at 0.3 passes under it
    s, _, _ = _cast(sc, 0.0, 0.0, 0.3, [0.0])
    assert s[0] == INF
    # a steeper upward ray passes the front edge above the shelf (z = 1.2 at x = 2 needs tz > 0.45)
    s, _, f = _cast(sc, 0.0, 0.0, 0.3, [0.0], tz=0.6)
    assert f[0] == FACE_CEILING and s[0] == pytest.approx(2.7 / 0.6, abs=1e-12)


# ---------------------------------------------------------------------------------------------
# glass
# ---------------------------------------------------------------------------------------------
def _glass_scene():
    return _scene(
        Solid.rect(2.0, -2.0, 2.05, 2.0, material="glass"),
        Solid.rect(4.0, -3.0, 4.5, 3.0, material="wall"),
    )


def test_glass_is_hit_without_urand():
    sc = _glass_scene()
    s, p, _ = _cast(sc, 0.0, 0.0, 0.3, np.linspace(-0.5, 0.5, 21))
    assert np.all(p == 0)
    np.testing.assert_allclose(s, 2.0 / np.cos(np.linspace(-0.5, 0.5, 21)), atol=1e-12)


def test_glass_returns_about_thirty_percent_with_urand():
    sc = _glass_scene()
    assert sc.materials["glass"].lidar_visibility == 0.3
    n = 5000
    rng = np.random.default_rng(123)
    az = rng.uniform(-0.4, 0.4, n)
    u = rng.random((1, n))
    s, p, _ = _cast(sc, 0.0, 0.0, 0.3, az, urand=u)
    glass = p == 0
    wall = p == 1
    assert np.all(glass | wall)
    frac = glass.mean()
    assert abs(frac - 0.3) < 4 * math.sqrt(0.3 * 0.7 / n)
    # the rule is exact: a beam returns from the glass when its uniform is below the visibility
    np.testing.assert_array_equal(glass, u[0] < 0.3)
    np.testing.assert_allclose(s[glass], 2.0 / np.cos(az[glass]), atol=1e-12)
    np.testing.assert_allclose(s[wall], 4.0 / np.cos(az[wall]), atol=1e-12)


def test_invisible_and_opaque_materials():
    sc = Scene(bounds=(-10, -10, 10, 10))
    sc.materials["ghost"] = Material("ghost", (0.5, 0.5, 0.5), lidar_visibility=0.0)
    sc.add(Solid.rect(1.0, -1.0, 1.1, 1.0, material="ghost"))
    sc.add(Solid.rect(3.0, -1.0, 3.1, 1.0, material="wall"))
    u = np.array([[0.0, 0.5, 0.999]])
    s, p, _ = _cast(sc, 0.0, 0.0, 0.3, [0.0, 0.0, 0.0], urand=u)
    assert np.all(p == 1) and np.all(s == 3.0)


# ---------------------------------------------------------------------------------------------
# grid acceleration vs brute force
# ---------------------------------------------------------------------------------------------
def _random_convex(rng, cx, cy, scale):
    k = int(rng.integers(3, 9))
    ang = np.sort(rng.uniform(0, 2 * math.pi, k))
    ang += np.arange(k) * 1e-3  # keep vertices distinct
    rx, ry = scale * rng.uniform(0.3, 1.0, 2)
    rot = rng.uniform(0, 2 * math.pi)
    px, py = rx * np.cos(ang), ry * np.sin(ang)
    c, s = math.cos(rot), math.sin(rot)
    return np.column_stack([cx + c * px - s * py, cy + s * px + c * py])


def _random_scene(seed: int, n: int) -> Scene:
    rng = np.random.default_rng(seed)
    ceiling = None if rng.random() < 0.5 else float(rng.uniform(2.0, 4.0))
    sc = Scene(bounds=(0.0, 0.0, 20.0, 20.0), ceiling_z=ceiling, ground_z=float(rng.choice([0.0, -0.1])))
    sc.materials["halfglass"] = Material("halfglass", (0.5, 0.6, 0.7), lidar_visibility=0.7)
    mats = ["wall", "wall", "wall", "pallet", "glass", "halfglass"]
    while len(sc) < n:
        cx, cy = rng.uniform(-2.0, 22.0, 2)
        z0 = float(rng.choice([0.0, rng.uniform(0.0, 1.5)]))
        z1 = z0 + float(rng.uniform(0.05, 3.0))
        mat = mats[int(rng.integers(len(mats)))]
        kind = rng.random()
        try:
            if kind < 0.4:
                sx, sy = rng.uniform(0.05, 3.0, 2)
                sc.add(
                    Solid.box(
                        cx, cy, sx, sy, yaw=float(rng.uniform(-math.pi, math.pi)), z_min=z0, z_max=z1, material=mat
                    )
                )
            elif kind < 0.55:
                sc.add(Solid.rect(cx, cy, cx + rng.uniform(0.05, 3), cy + rng.uniform(0.05, 3), z0, z1, mat))
            elif kind < 0.8:
                sc.add(Solid.circle(cx, cy, float(rng.uniform(0.05, 1.5)), z_min=z0, z_max=z1, material=mat))
            else:
                sc.add(Solid.polygon(_random_convex(rng, cx, cy, rng.uniform(0.1, 2.0)), z0, z1, mat))
        except ValueError:  # a degenerate random polygon: draw again
            continue
    return sc


def _brute_force(scene, ox, oy, oz, ux, uy, tz, smax, u):
    """Reference: every ray against every solid by exact slab clipping of its convex prism.

    Returns the nearest horizontal distance s, the solid index (-1: none, ground or ceiling) and the
    second-nearest candidate distance (to tell unambiguous winners)."""
    n = ox.shape[0]
    best = np.full(n, INF)
    second = np.full(n, INF)
    who = np.full(n, -1)
    lim = smax.copy()
    down = tz < 0
    with np.errstate(divide="ignore", invalid="ignore"):
        sg = np.where(down, (oz - scene.ground_z) / -tz, INF)
    g = down & (sg <= lim)
    lim[g] = sg[g]
    best[g] = sg[g]
    if scene.ceiling_z is not None:
        up = tz > 0
        with np.errstate(divide="ignore", invalid="ignore"):
            sc_ = np.where(up, (scene.ceiling_z - oz) / tz, INF)
        c = up & (sc_ <= lim)
        lim[c] = sc_[c]
        best[c] = sc_[c]
    flat = tz == 0
    for i, sol in enumerate(scene.solids):
        vis = scene.materials[sol.material].lidar_visibility
        ok = np.ones(n, bool) if vis >= 1.0 else (u < vis)
        if sol.kind == "circle":
            dx, dy = ox - sol.center[0], oy - sol.center[1]
            b = dx * ux + dy * uy
            disc = b * b - (dx * dx + dy * dy - sol.radius**2)
            ok &= disc >= 0
            sq = np.sqrt(np.maximum(disc, 0.0))
            t_in, t_out = -b - sq, -b + sq
        else:
            v = sol.vertices
            t_in = np.full(n, -INF)
            t_out = np.full(n, INF)
            for k in range(v.shape[0]):
                a, bb = v[k], v[(k + 1) % v.shape[0]]
                e = bb - a
                nrm = np.array([e[1], -e[0]]) / math.hypot(e[0], e[1])  # outward for CCW vertices
                dist = nrm @ a
                den = nrm[0] * ux + nrm[1] * uy
                num = dist - (nrm[0] * ox + nrm[1] * oy)
                ok &= ~((den == 0) & (num < 0))
                with np.errstate(divide="ignore", invalid="ignore"):
                    t = num / den
                t_in = np.where((den < 0) & (t > t_in), t, t_in)
                t_out = np.where((den > 0) & (t < t_out), t, t_out)
            ok &= t_in <= t_out
        with np.errstate(divide="ignore", invalid="ignore"):
            za = (sol.z_min - oz) / tz
            zb = (sol.z_max - oz) / tz
        z_in = np.where(flat, -INF, np.minimum(za, zb))
        z_out = np.where(flat, INF, np.maximum(za, zb))
        ok &= ~flat | ((oz >= sol.z_min) & (oz <= sol.z_max))
        enter = np.maximum(np.maximum(t_in, z_in), 0.0)
        leave = np.minimum(t_out, z_out)
        ok &= (enter <= leave) & (enter <= lim)
        cand = np.where(ok, enter, INF)
        closer = cand < best
        second = np.where(closer, best, np.minimum(second, cand))
        who = np.where(closer, i, who)
        best = np.where(closer, cand, best)
    return best, who, second


def _check_against_brute_force(scene: Scene, seed: int) -> None:
    rng = np.random.default_rng(seed + 7)
    S, B = 40, 30
    origins = np.column_stack(
        [rng.uniform(-3, 23, S), rng.uniform(-3, 23, S), rng.uniform(0.02, 3.0, S), rng.uniform(-4, 4, S)]
    )
    az = rng.uniform(-math.pi, math.pi, B)
    az[:4] = [0.0, math.pi / 2, math.pi, -math.pi / 2]  # axis-parallel rays (ux or uy == 0)
    tz = np.where(rng.random(B) < 0.4, 0.0, rng.normal(0.0, 0.3, B))
    smax = rng.choice([1.0, 5.0, 15.0, 40.0, 1e9], B)
    u = rng.random((S, B))
    fan = RayFan(az, tz, smax)
    cy, sy = np.cos(origins[:, 3])[:, None], np.sin(origins[:, 3])[:, None]
    ux = (cy * fan.caz[None] - sy * fan.saz[None]).ravel()
    uy = (sy * fan.caz[None] + cy * fan.saz[None]).ravel()
    rep = lambda a: np.repeat(a, B)  # noqa: E731
    til = lambda a: np.tile(a, S)  # noqa: E731
    ref_s, ref_who, ref_2nd = _brute_force(
        scene, rep(origins[:, 0]), rep(origins[:, 1]), rep(origins[:, 2]), ux, uy, til(tz), til(smax), u.ravel()
    )
    assert np.isfinite(ref_s).sum() > 0.1 * ref_s.size  # the draw is not trivially empty
    rox, roy, oz, rtz = rep(origins[:, 0]), rep(origins[:, 1]), rep(origins[:, 2]), til(tz)
    for cell in (None, 0.3, 1.0, 5.0, 1e6):
        ps = PackedScenes([scene], cell_size=cell)
        if cell == 1e6:
            assert ps.arrays.g_nx[0] == 1 and ps.arrays.g_ny[0] == 1
        for parallel in (False, True):
            s, p, f = cast_fan(ps, 0, origins, fan, urand=u, parallel=parallel)
            s, p, f = s.ravel(), p.ravel(), f.ravel()
            both_inf = np.isinf(s) & np.isinf(ref_s)
            assert np.array_equal(np.isinf(s), np.isinf(ref_s)), f"cell {cell}: hit/miss differs"
            np.testing.assert_allclose(s[~both_inf], ref_s[~both_inf], rtol=0, atol=1e-9, err_msg=f"cell {cell}")
            solid = np.where(p >= 0, ps.arrays.p_solid[np.maximum(p, 0)], -1)
            with np.errstate(invalid="ignore"):
                clear = (ref_2nd - ref_s > 1e-7) & np.isfinite(ref_s)
            np.testing.assert_array_equal(solid[clear], ref_who[clear], err_msg=f"cell {cell}")
            # every face code names a surface the hit point actually lies on
            A = ps.arrays
            k = np.isfinite(s) & (s > 1e-9)
            sk = np.where(k, s, 0.0)
            hx, hy, hz = rox + sk * ux, roy + sk * uy, oz + sk * rtz
            pk = np.maximum(p, 0)
            fk = np.maximum(f, 0)
            on = {
                FACE_GROUND: (p == -1) & (np.abs(hz - scene.ground_z) < 1e-9),
                FACE_CEILING: (p == -1) & (np.abs(hz - (scene.ceiling_z or np.nan)) < 1e-9),
                FACE_TOP: (p >= 0) & (np.abs(hz - A.p_zhi[pk]) < 1e-9),
                FACE_BOTTOM: (p >= 0) & (np.abs(hz - A.p_zlo[pk]) < 1e-9),
                FACE_CIRCLE: (p >= 0) & (np.abs(np.hypot(hx - A.p_cx[pk], hy - A.p_cy[pk]) - A.p_r[pk]) < 1e-7),
            }
            side = (p >= 0) & (A.p_h0[pk] <= f) & (f < A.p_h1[pk])
            side &= np.abs(A.hp_nx[fk] * hx + A.hp_ny[fk] * hy - A.hp_d[fk]) < 1e-9
            valid = np.where(f >= 0, side, False)
            for code, ok in on.items():
                valid |= (f == code) & ok
            assert np.all(valid[k]), f"cell {cell}: bad face codes at {np.flatnonzero(k & ~valid)[:5]}"


@pytest.mark.parametrize("seed, n", [(0, 1), (1, 5), (2, 40), (3, 300)])
def test_grid_matches_brute_force_fixed(seed, n):
    _check_against_brute_force(_random_scene(seed, n), seed)


@settings(deadline=None, max_examples=15, derandomize=True)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 300))
def test_grid_matches_brute_force_property(seed, n):
    _check_against_brute_force(_random_scene(seed, n), seed)


def test_empty_scene_only_ground_and_ceiling():
    sc = Scene(bounds=(0.0, 0.0, 5.0, 5.0), ceiling_z=3.0)
    s, p, f = _cast(sc, 2.0, 2.0, 1.0, [0.0, 1.0, 2.0], tz=[0.0, -0.5, 0.5])
    assert s[0] == INF and f[0] == FACE_NONE
    assert f[1] == FACE_GROUND and s[1] == pytest.approx(2.0)
    assert f[2] == FACE_CEILING and s[2] == pytest.approx(4.0)
    assert np.all(p == -1)


# ---------------------------------------------------------------------------------------------
# multi-scene packing
# ---------------------------------------------------------------------------------------------
def test_multi_scene_packing_equals_separate_casts():
    a = _random_scene(11, 60)
    b = _random_scene(12, 25)
    b.ceiling_z = 2.2
    both = PackedScenes([a, b])
    assert both.n_primitives == len(a) + len(b)
    rng = np.random.default_rng(5)
    B = 64
    az = rng.uniform(-math.pi, math.pi, B)
    tz = np.where(rng.random(B) < 0.5, 0.0, rng.normal(0, 0.3, B))
    fan = RayFan(az, tz, 30.0)
    origins = np.column_stack(
        [rng.uniform(0, 20, 6), rng.uniform(0, 20, 6), rng.uniform(0.1, 2, 6), rng.uniform(-3, 3, 6)]
    )
    ids = np.array([0, 1, 1, 0, 1, 0])
    s, p, f = cast_fan(both, ids, origins, fan)
    for row, sid in enumerate(ids):
        scene = a if sid == 0 else b
        single = PackedScenes([scene])
        s1, p1, f1 = cast_fan(single, 0, origins[row : row + 1], fan)
        np.testing.assert_array_equal(s[row], s1[0])
        # primitive and half-plane indices are global: compare the solids and the face normals
        hitp = p1[0] >= 0
        np.testing.assert_array_equal(p[row] >= 0, hitp)
        np.testing.assert_array_equal(both.arrays.p_solid[p[row][hitp]], single.arrays.p_solid[p1[0][hitp]])
        off = 0 if sid == 0 else len(a)
        np.testing.assert_array_equal(p[row][hitp], p1[0][hitp] + off)
        side = f1[0] >= 0
        np.testing.assert_array_equal(f[row][~side], f1[0][~side])
        np.testing.assert_array_equal(both.arrays.hp_nx[f[row][side]], single.arrays.hp_nx[f1[0][side]])
        np.testing.assert_array_equal(both.arrays.hp_ny[f[row][side]], single.arrays.hp_ny[f1[0][side]])
    assert b.ceiling_z is not None and np.any(f[ids == 1] == FACE_CEILING)


# ---------------------------------------------------------------------------------------------
# footprints and clearance
# ---------------------------------------------------------------------------------------------
def _fp(scene, x, y, yaw=0.0, kind=0, radius=0.3, hl=0.0, hw=0.0, zlo=0.0, zhi=2.0, margin=0.0):
    return footprint_hit(packed_for(scene).arrays, 0, x, y, yaw, kind, radius, hl, hw, zlo, zhi, margin)


@pytest.mark.parametrize("radius", [0.1, 0.26, 0.5])
@pytest.mark.parametrize("margin", [0.0, 0.05])
def test_circle_footprint_touching_wall(radius, margin):
    sc = _scene(Solid.rect(2.0, -3.0, 2.5, 3.0), Solid.circle(-2.0, 0.0, 0.4))
    reach = radius + margin
    assert _fp(sc, 2.0 - reach - 1e-6, 0.0, radius=radius, margin=margin) == -1
    assert _fp(sc, 2.0 - reach + 1e-6, 0.0, radius=radius, margin=margin) == 0
    assert _fp(sc, -1.6 + reach + 1e-6, 0.0, radius=radius, margin=margin) == -1
    assert _fp(sc, -1.6 + reach - 1e-6, 0.0, radius=radius, margin=margin) == 1
    # near the wall's corner (2, 3) the distance is Euclidean
    d = reach / math.sqrt(2)
    assert _fp(sc, 2.0 - d - 1e-6, 3.0 + d + 1e-6, radius=radius, margin=margin) == -1
    assert _fp(sc, 2.0 - d + 1e-6, 3.0 + d - 1e-6, radius=radius, margin=margin) == 0


def test_footprint_height_band():
    sc = _scene(Solid.rect(1.0, -1.0, 2.0, 1.0, z_max=0.15, material="pallet"))
    assert _fp(sc, 1.5, 0.0, zlo=0.0, zhi=0.5) == 0
    assert _fp(sc, 1.5, 0.0, zlo=0.2, zhi=0.5) == -1
    assert clearance(packed_for(sc).arrays, 0, 0.0, 0.0, 0.2, 2.0, 5.0) == 5.0
    assert clearance(packed_for(sc).arrays, 0, 0.0, 0.0, 0.0, 2.0, 5.0) == pytest.approx(1.0)


def test_jackal_rect_at_45_degrees_near_box_corner():
    jackal = PRESETS["jackal"]
    hl, hw = jackal.length / 2, jackal.width / 2
    sc = _scene(Solid.rect(0.0, 0.0, 2.0, 2.0, material="obstacle"))
    diag = np.array([1.0, 1.0]) / math.sqrt(2)
    for yaw in (math.pi / 4, -3 * math.pi / 4):
        # the rect's short side faces the corner (2, 2) along the diagonal: contact at centre distance hl
        # at hl + 0.05 the rect's axis-aligned bounding box (half extent (hl + hw) / √2 = 0.33) overlaps
        # the box while the rect does not: only a true SAT answers -1 there
        for t, expect in ((hl + 1e-6, -1), (hl - 1e-6, 0), (hl + 0.05, -1)):
            c = np.array([2.0, 2.0]) + t * diag
            assert _fp(sc, float(c[0]), float(c[1]), yaw=yaw, kind=1, hl=hl, hw=hw) == expect
    # rotated a further 90°: the long side faces the corner, contact at hw
    for t, expect in ((hw + 1e-6, -1), (hw - 1e-6, 0)):
        c = np.array([2.0, 2.0]) + t * diag
        assert _fp(sc, float(c[0]), float(c[1]), yaw=-math.pi / 4, kind=1, hl=hl, hw=hw) == expect


def _rect_samples(x, y, yaw, hl, hw, n=41):
    a, b = np.meshgrid(np.linspace(-hl, hl, n), np.linspace(-hw, hw, n))
    a, b = a.ravel(), b.ravel()
    c, s = math.cos(yaw), math.sin(yaw)
    return x + c * a - s * b, y + s * a + c * b


def _dist_to_solid(sol: Solid, px, py):
    if sol.kind == "circle":
        return np.maximum(np.hypot(px - sol.center[0], py - sol.center[1]) - sol.radius, 0.0)
    v = sol.vertices
    inside = sol.contains_xy(px, py)
    best = np.full(px.shape, INF)
    for k in range(v.shape[0]):
        a, b = v[k], v[(k + 1) % v.shape[0]]
        e = b - a
        t = np.clip(((px - a[0]) * e[0] + (py - a[1]) * e[1]) / (e @ e), 0.0, 1.0)
        best = np.minimum(best, np.hypot(px - a[0] - t * e[0], py - a[1] - t * e[1]))
    return np.where(inside, 0.0, best)


@pytest.mark.parametrize("target", ["box", "diamond", "circle", "hexagon"])
def test_rect_footprint_sat_vs_sampling(target):
    """SAT against a brute force: dense samples of the jackal rectangle inside the solid → overlap;
    all samples farther than the sample spacing → separated; in between is left undecided."""
    jackal = PRESETS["jackal"]
    hl, hw = jackal.length / 2, jackal.width / 2
    solid = {
        "box": Solid.rect(0.0, 0.0, 1.0, 0.6),
        "diamond": Solid.box(0.5, 0.3, 0.7, 0.7, yaw=math.pi / 4),
        "circle": Solid.circle(0.5, 0.3, 0.35),
        "hexagon": Solid.polygon(
            [[0.5 + 0.4 * math.cos(a), 0.3 + 0.4 * math.sin(a)] for a in np.arange(6) * math.pi / 3]
        ),
    }[target]
    sc = _scene(solid)
    n = 41
    spacing = 2 * max(hl, hw) / (n - 1)
    rng = np.random.default_rng(99)
    n_hit = n_free = 0
    for _ in range(400):
        x, y = rng.uniform(-0.6, 1.6), rng.uniform(-0.6, 1.2)
        yaw = rng.uniform(-math.pi, math.pi)
        px, py = _rect_samples(x, y, yaw, hl, hw, n)
        d = _dist_to_solid(solid, px, py)
        got = _fp(sc, x, y, yaw=yaw, kind=1, hl=hl, hw=hw)
        if d.min() == 0.0 and np.sum(d == 0.0) > 1:
            assert got == 0, (x, y, yaw)
            n_hit += 1
        elif d.min() > spacing:
            assert got == -1, (x, y, yaw)
            n_free += 1
    assert n_hit > 50 and n_free > 50


def test_rect_footprint_margin_grows_it():
    sc = _scene(Solid.rect(2.0, -1.0, 3.0, 1.0))
    hl, hw = 0.3, 0.2
    assert _fp(sc, 2.0 - hl - 0.04, 0.0, kind=1, hl=hl, hw=hw) == -1
    assert _fp(sc, 2.0 - hl - 0.04, 0.0, kind=1, hl=hl, hw=hw, margin=0.05) == 0
    # sideways (yaw 90°): the half width faces the wall
    assert _fp(sc, 2.0 - hw - 1e-6, 0.0, yaw=math.pi / 2, kind=1, hl=hl, hw=hw) == -1
    assert _fp(sc, 2.0 - hw + 1e-6, 0.0, yaw=math.pi / 2, kind=1, hl=hl, hw=hw) == 0


@pytest.mark.parametrize("cell", [0.05, 0.1, 0.25, 1.0])
def test_footprint_answer_does_not_depend_on_grid(cell):
    """A square 0.4 x 0.4 at 45° grown by 0.3 is a diamond reaching 0.707 along x: a small box at x = 0.65
    touches it, whatever the cell size (the search must cover the grown corners, not hypot(hl, hw) + m)."""
    sc = _scene(Solid.rect(0.64, -0.01, 0.66, 0.01), bounds=(-2.0, -2.0, 2.0, 2.0))
    A = PackedScenes([sc], cell_size=cell).arrays
    assert footprint_hit(A, 0, 0.0, 0.0, math.pi / 4, 1, 0.0, 0.2, 0.2, 0.0, 2.0, 0.3) == 0
    assert footprint_hit(A, 0, 0.0, 0.0, math.pi / 4, 1, 0.0, 0.2, 0.2, 0.0, 2.0, 0.2) == -1  # reaches 0.566
    # random scenes and placements: same collision answer as a single-cell grid
    big = _random_scene(21, 120)
    A = PackedScenes([big], cell_size=cell).arrays
    A1 = PackedScenes([big], cell_size=1e6).arrays
    rng = np.random.default_rng(int(cell * 100))
    n_hit = 0
    for _ in range(300):
        x, y, yaw = rng.uniform(0, 20), rng.uniform(0, 20), rng.uniform(-math.pi, math.pi)
        kind = int(rng.integers(2))
        rad, hl, hw, margin = rng.uniform(0.1, 0.5), rng.uniform(0.1, 0.6), rng.uniform(0.1, 0.4), rng.uniform(0, 0.4)
        got = footprint_hit(A, 0, x, y, yaw, kind, rad, hl, hw, 0.0, 2.0, margin) >= 0
        ref = footprint_hit(A1, 0, x, y, yaw, kind, rad, hl, hw, 0.0, 2.0, margin) >= 0
        assert got == ref, (x, y, yaw, kind, margin)
        n_hit += got
        c_got = clearance(A, 0, x, y, 0.0, 2.0, 2.0)
        assert c_got == clearance(A1, 0, x, y, 0.0, 2.0, 2.0)
    assert 30 < n_hit < 270


@settings(deadline=None, max_examples=60, derandomize=True)
@given(x=st.floats(-4.0, 8.0), y=st.floats(-4.0, 8.0))
def test_clearance_equals_analytic_distance(x, y):
    sc = _scene(Solid.rect(1.0, 1.0, 3.0, 2.0), Solid.circle(5.0, 4.0, 0.5), Solid.rect(-3, 5, 0, 5.5))
    dx = max(1.0 - x, 0.0, x - 3.0)
    dy = max(1.0 - y, 0.0, y - 2.0)
    d_box = math.hypot(dx, dy)
    d_circ = max(math.hypot(x - 5.0, y - 4.0) - 0.5, 0.0)
    d_wall = math.hypot(max(-3.0 - x, 0.0, x), max(5.0 - y, 0.0, y - 5.5))
    expect = min(d_box, d_circ, d_wall)
    A = packed_for(sc).arrays
    search = 3.0
    got = clearance(A, 0, x, y, 0.0, 2.0, search)
    assert got == pytest.approx(min(expect, search), abs=1e-9)
    # the circle footprint test agrees with the clearance
    if expect > 1e-3:
        assert footprint_hit(A, 0, x, y, 0.0, 0, expect - 1e-6, 0.0, 0.0, 0.0, 2.0, 0.0) == -1
        assert footprint_hit(A, 0, x, y, 0.0, 0, expect + 1e-6, 0.0, 0.0, 0.0, 2.0, 0.0) >= 0
