"""The ``street`` kind: an urban street for paper 001 (3DMRM-MP), standing in for Toronto-3D.

Paper 001 evaluates on Toronto-3D, a mobile-laser-scanned kilometre of an urban road, which cannot be fetched
here. This generator builds the same kind of place as 2.5D prisms: a straight road running east (two driving
lanes and a parking lane on each side), kerbs, raised sidewalks, street-light poles and sign posts, trees
(trunk and canopy), waste bins, parked cars (body and cabin) and building fronts with alleys between them and
glass shop windows on some ground floors. The robot drives on the road: the kerbs and sidewalk slabs are low
solids it cannot climb. Start at the west end of the south driving lane, goal at the east end.

Across the street (y, south to north): building zone, sidewalk, kerb, parking lane, driving lanes, parking lane,
kerb, sidewalk, building zone. Materials come from the default table (sidewalk and buildings ``wall``, kerbs
``pillar``, poles and cars ``metal``, trunks ``wood``, canopies ``bin`` (green), shop windows ``glass``).
"""

from __future__ import annotations

import math

from lidarnav.errors import ConfigError
from lidarnav.world.generators._common import (
    _count,
    _fraction,
    _pick,
    _positive,
    _q,
    _region,
    _rng,
    _World,
)
from lidarnav.world.scene import Scene, Solid


def _range(name: str, value, drawn: tuple[float, float]) -> tuple[float, float]:
    lo, hi = (float(v) for v in _pick(value, drawn))
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
        raise ConfigError(f"street: {name} must be (min, max) with 0 < min <= max, got {value!r}")
    return lo, hi


def street(
    seed: int,
    *,
    length: float | None = None,
    lane_width: float | None = None,
    parking_width: float = 2.2,
    sidewalk_width: float | None = None,
    kerb_height: float = 0.15,
    kerb_width: float = 0.2,
    building_depth: float = 6.0,
    building_height: tuple[float, float] | None = None,
    parked_fraction: float | None = None,
    tree_spacing: float | None = None,
    pole_spacing: float | None = None,
    n_bins: int | None = None,
    n_signs: int | None = None,
    glass_fraction: float = 0.3,
    robot_radius: float = 0.3,
) -> Scene:
    """A straight urban street (module docstring). Sizes in metres; ``parked_fraction`` of the parking lanes'
    length is taken by cars; trees and poles stand every ``tree_spacing`` / ``pole_spacing`` (±30 %) along each
    sidewalk near the kerb; ``glass_fraction`` of the buildings have a glass shop window on the ground floor."""
    rng = _rng(seed)
    r = _positive("robot_radius", robot_radius)
    L = _q(_positive("length", _pick(length, rng.uniform(60.0, 90.0))))
    lane = _q(_positive("lane_width", _pick(lane_width, rng.uniform(3.2, 3.6))))
    park = _q(_positive("parking_width", parking_width))
    sw = _q(_positive("sidewalk_width", _pick(sidewalk_width, rng.uniform(2.5, 4.5))))
    kh, kw = _positive("kerb_height", kerb_height), _q(_positive("kerb_width", kerb_width))
    bd = _q(_positive("building_depth", building_depth))
    bh = _range("building_height", building_height, (5.0, 18.0))
    pf = _fraction("parked_fraction", _pick(parked_fraction, rng.uniform(0.3, 0.7)))
    tree_sp = _positive("tree_spacing", _pick(tree_spacing, rng.uniform(8.0, 14.0)))
    pole_sp = _positive("pole_spacing", _pick(pole_spacing, rng.uniform(18.0, 28.0)))
    n_bins = _count("n_bins", _pick(n_bins, int(rng.integers(3, 9))))
    n_signs = _count("n_signs", _pick(n_signs, int(rng.integers(2, 6))))
    gf = _fraction("glass_fraction", glass_fraction)
    if lane < 2.0 * r + 0.4:
        raise ConfigError(f"street: lane_width {lane} m leaves no room for a robot of radius {r} m")
    if L < 20.0 or sw < 1.0 or bd < 2.0:
        raise ConfigError(f"street: needs length >= 20, sidewalk_width >= 1, building_depth >= 2; got {L}, {sw}, {bd}")
    # cross-section, south to north
    y_sw_s = bd
    y_kerb_s = y_sw_s + sw
    y_road0 = y_kerb_s + kw
    y_drive0 = y_road0 + park
    y_drive1 = y_drive0 + 2 * lane
    y_road1 = y_drive1 + park
    y_kerb_n = y_road1
    y_sw_n = y_kerb_n + kw
    y_bld_n = y_sw_n + sw
    W = _q(y_bld_n + bd)
    world = _World((0.0, 0.0, L, W), r)
    # kerbs and sidewalk slabs (the robot cannot climb them: they are in the connectivity band)
    for y0, y1, mat, nm in (
        (y_sw_s, y_kerb_s, "wall", "sidewalk"),
        (y_kerb_s, y_road0, "pillar", "kerb"),
        (y_kerb_n, y_sw_n, "pillar", "kerb"),
        (y_sw_n, y_bld_n, "wall", "sidewalk"),
    ):
        world.add_structure(Solid.rect(0.0, y0, L, y1, 0.0, kh, mat, world.name(nm)))
    # building fronts: blocks with alleys, set back a little, some with a glass shop window
    for south in (True, False):
        x = _q(rng.uniform(0.0, 3.0))
        while x < L - 3.0:
            w = min(_q(rng.uniform(6.0, 20.0)), L - x)
            setback = _q(rng.uniform(0.0, 0.8))
            h = float(rng.uniform(*bh))
            glass = rng.random() < gf
            if south:
                y0, y1, yf0, yf1 = 0.0, y_sw_s - setback, y_sw_s - setback - 0.6, y_sw_s - setback
            else:
                y0, y1, yf0, yf1 = y_bld_n + setback, W, y_bld_n + setback, y_bld_n + setback + 0.6
            if glass and w > 3.0:
                # ground floor set back behind a glass window; the facade above comes out to the front
                body = (y0, yf0) if south else (yf1, y1)
                world.add_structure(Solid.rect(x, body[0], x + w, body[1], 0.0, h, "wall", world.name("building")))
                world.add_structure(Solid.rect(x, yf0, x + w, yf1, 3.0, h, "wall", world.name("facade")))
                gy = (yf1 - 0.1, yf1) if south else (yf0, yf0 + 0.1)
                world.add_structure(
                    Solid.rect(x + 0.3, gy[0], x + w - 0.3, gy[1], 0.0, 3.0, "glass", world.name("shop"))
                )
            else:
                world.add_structure(Solid.rect(x, y0, x + w, y1, 0.0, h, "wall", world.name("building")))
            x += w + (_q(rng.uniform(2.0, 4.0)) if rng.random() < 0.35 else 0.0)
    # the driving lanes stay free: the skeleton runs along the south lane's centre
    y_lane = _q(y_drive0 + 0.5 * lane)
    start_c, goal_c = (2.5, y_lane), (L - 2.5, y_lane)
    world.path([start_c, goal_c])
    world.path([(2.5, y_drive0 + 1.5 * lane), (L - 2.5, y_drive0 + 1.5 * lane)])
    start, goal = _region(*start_c), _region(*goal_c)
    world.keep_rect(start)
    world.keep_rect(goal)
    # parked cars: body and cabin, nose to tail with gaps, in both parking lanes
    for y0 in (y_road0, y_road1 - park):
        x = float(rng.uniform(0.5, 6.0))
        while x < L - 5.0:
            clen = float(rng.uniform(4.2, 4.8))
            if rng.random() < pf:
                cw = float(rng.uniform(1.75, 1.9))
                cy = y0 + 0.5 * park
                body = Solid.box(x + 0.5 * clen, cy, clen, cw, 0.0, 0.0, 1.0, "metal", world.name("car"))
                k = world.place(body)
                if k >= 0:
                    cab = Solid.box(x + 0.45 * clen, cy, 0.55 * clen, cw - 0.15, 0.0, 1.0, float(rng.uniform(1.4, 1.6)),
                                    "glass", world.name("car_cabin"))  # fmt: skip
                    world.add_on(k, cab)
            x += clen + float(rng.uniform(0.8, 2.5))
    # sidewalk furniture (standing on the slab, so placed with overlap and spaced here): trees 0.7 m and street
    # lights 0.3 m from the kerb, signs and bins in the back half of the sidewalk
    for south in (True, False):
        edge, back = (y_kerb_s, -1.0) if south else (y_sw_n, 1.0)
        x = float(rng.uniform(3.0, 3.0 + tree_sp))
        while x < L - 3.0:
            tr = float(rng.uniform(0.15, 0.25))
            y = edge + back * 0.7
            k = world.place(Solid.circle(x, y, tr, kh, kh + 2.6, "wood", world.name("tree_trunk")), overlap=True)
            if k >= 0:
                cr = float(rng.uniform(1.5, 2.5))
                top = float(rng.uniform(5.0, 8.0))
                world.add_on(k, Solid.circle(x, y, cr, kh + 2.6, top, "bin", world.name("tree_canopy")))
            x += tree_sp * float(rng.uniform(0.7, 1.3))
        x = float(rng.uniform(1.0, pole_sp))
        while x < L - 1.0:
            h = kh + float(rng.uniform(6.0, 8.0))
            world.place(Solid.circle(x, edge + back * 0.3, 0.1, kh, h, "metal", world.name("pole")), overlap=True)
            x += pole_sp * float(rng.uniform(0.7, 1.3))
    spots: list[tuple[float, float]] = []
    if sw >= 2.2:
        bands = [(y_sw_s + 0.4, y_kerb_s - 1.5), (y_sw_n + 1.5, y_bld_n - 0.4)]
        for kind, count in (("sign", n_signs), ("bin", n_bins)):
            done = 0
            for _ in range(30 * max(count, 1)):
                if done >= count:
                    break
                ya, yb = bands[int(rng.integers(2))]
                x, y = float(rng.uniform(1.0, L - 1.0)), float(rng.uniform(ya, max(ya, yb)))
                if any(math.hypot(x - a, y - b) < 1.2 for a, b in spots):
                    continue
                if kind == "sign":
                    s = Solid.circle(x, y, 0.04, kh, kh + 2.5, "metal", world.name("sign_post"))
                else:
                    yaw = float(rng.uniform(0, math.pi))
                    s = Solid.box(x, y, 0.6, 0.6, yaw, kh, kh + 1.1, "bin", world.name("bin"))
                if world.place(s, overlap=True) >= 0:
                    spots.append((x, y))
                    done += 1
    params = {
        "length": L,
        "lane_width": lane,
        "parking_width": park,
        "sidewalk_width": sw,
        "kerb_height": kh,
        "kerb_width": kw,
        "building_depth": bd,
        "building_height": list(bh),
        "parked_fraction": pf,
        "tree_spacing": tree_sp,
        "pole_spacing": pole_sp,
        "n_bins": n_bins,
        "n_signs": n_signs,
        "glass_fraction": gf,
        "robot_radius": r,
        "stands_in_for": "Toronto-3D (paper 001)",
    }
    return world.finish("street", seed, params, start, goal, 0.0, None)
