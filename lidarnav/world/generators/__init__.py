"""Seeded world generators for the kinds of place navigation papers test robots in.

Every generator is a function ``fn(seed: int, **params) -> Scene``; :data:`GENERATORS` maps a kind to its
function and :func:`generate` dispatches by name. All randomness comes from ``np.random.default_rng(seed)``,
so the same seed and params give the same scene, byte for byte in :func:`lidarnav.world.io.scene_to_text`,
in every process. A knob left at ``None`` is drawn from the seed; the draw happens either way, so fixing
one knob does not reshuffle the others.

Kinds and their knobs (sizes in metres):

``corridor``
    ``layout`` ("straight", "L", "T", "U", "network"), ``width`` (1.5-2.5), ``wall_thickness`` (0.1-0.15),
    ``wall_height`` (2.5), ``arm_length`` (6-12), ``n_doors``, ``door_width`` (0.9-1.1),
    ``open_door_fraction`` (0.3: open doorways into closets; the rest are door recesses),
    ``n_clutter`` (bins against the walls).
``office``
    ``size`` (~15 x 12), ``corridor_width`` (1.6-2.2), ``wall_thickness``, ``wall_height`` (2.5),
    ``door_width`` (>= 0.9), ``glass_fraction`` (0.2), ``n_furniture``, ``n_corridor_items``,
    ``min_solids`` (0: when larger, small floor clutter and objects on desks, tables and cabinets are
    added until the scene has at least that many solids; e.g. 300 or 2000 for scan benchmarks).
``hall``
    ``size`` (~20 x 16), ``pillar_spacing`` (4.5-6), ``pillar_shape`` ("circle", "box"),
    ``glass_facade`` (north wall as glass curtain), ``n_glass`` (glass panes), ``n_clutter``,
    ``wall_thickness`` (0.2), ``wall_height`` (4).
``warehouse``
    ``size`` (~27 x 20), ``aisle_width`` (1.8-2.6, >= 1.5), ``shelf_depth`` (1.0-1.6),
    ``shelf_height`` (1.9-2.4), ``n_blocks`` (1 or 2), ``n_pallets``, ``loaded_fraction`` (0.3),
    ``n_clutter``, ``wall_thickness`` (0.2), ``wall_height`` (5).
``cluttered``
    BARN-like field: ``size`` (10 x 10), ``density`` (covered fraction, 0.1-0.25), ``n_obstacles``
    (overrides density), ``obstacle_size`` (radius / half-extent range), ``height_range``,
    ``circle_fraction``, ``low_fraction``, ``n_waypoints``, ``wall_thickness``, ``wall_height`` (1).
``maze``
    Perfect maze (recursive backtracker): ``cells`` (nx, ny), ``cell_size`` (1.5-2), ``wall_thickness``,
    ``wall_height`` (2.5), ``n_clutter`` (0).
``gas_station``
    Fuel-station forecourt (paper 004, Fig. 6): ``size`` (~24-30 x 18-22), ``n_island_cols`` (2-3),
    ``n_island_rows`` (1-2), ``island_length`` (4-5.5), ``lane_width`` (3.5-4.5), ``kiosk_size``,
    ``n_parked`` (cars along the fences), ``n_clutter``, ``wall_thickness`` (0.2), ``wall_height`` (1.2).
``narrow_road``
    Long walled road with right-angle bends (paper 004, Fig. 7): ``width`` (2.4-3.6), ``n_bends`` (2-4),
    ``segment_length`` ((8, 14) m per eastward leg), ``n_parked`` (cars, bikes, bins, pallets against the
    walls), ``wall_thickness`` (0.15), ``wall_height`` (2).
``street``
    Urban street standing in for Toronto-3D (paper 001): ``length`` (60-90), ``lane_width`` (3.2-3.6, two lanes),
    ``parking_width`` (2.2), ``sidewalk_width`` (2.5-4.5), ``kerb_height`` (0.15), ``building_height`` (5-18),
    ``parked_fraction`` (0.3-0.7), ``tree_spacing`` (8-14), ``pole_spacing`` (18-28), ``n_bins``, ``n_signs``,
    ``glass_fraction`` (0.3: shop windows).

Every kind also takes ``robot_radius`` (0.3). The connectivity guarantee: the solids that occupy some
height in :data:`CONNECTIVITY_BAND` (so 0.15 m pallets count), rasterised at :data:`CONNECTIVITY_RESOLUTION`
and inflated by ``robot_radius``, leave the start and goal region centres free and 8-connected; this holds
for the "center" and the more conservative "touch" raster modes. The layout is connected by construction
along a "skeleton" of polylines (corridor centre lines, aisles, a route through doors); random items are
rejected where they come within ``robot_radius`` (plus a margin) of that skeleton, and the finished world is
verified once. Should the check fail anyway, the items that break it are dropped, first breaker first.

Layout: one module per kind (``corridors``, ``offices``, ``halls``, ``warehouses``, ``fields`` (cluttered),
``mazes``, ``gas_stations``, ``roads``), their shared builder and catalogues in ``_common``. A new kind is a new
module with ``fn(seed, **params) -> Scene`` and one line in :data:`GENERATORS`.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable
from typing import Any

from lidarnav.errors import ConfigError
from lidarnav.world.generators._common import (  # noqa: F401  (_World and the constants: the tests build worlds)
    CONNECTIVITY_BAND,
    CONNECTIVITY_RESOLUTION,
    DOOR_HEIGHT,
    KEEP_MARGIN,
    REGION_SIZE,
    _World,
)
from lidarnav.world.generators.corridors import corridor
from lidarnav.world.generators.fields import cluttered
from lidarnav.world.generators.gas_stations import gas_station
from lidarnav.world.generators.halls import hall
from lidarnav.world.generators.loops import corridor_loop
from lidarnav.world.generators.mazes import maze
from lidarnav.world.generators.offices import office
from lidarnav.world.generators.roads import narrow_road
from lidarnav.world.generators.streets import street
from lidarnav.world.generators.warehouses import warehouse
from lidarnav.world.grid import rasterize
from lidarnav.world.scene import Scene

__all__ = [
    "CONNECTIVITY_BAND",
    "CONNECTIVITY_RESOLUTION",
    "GENERATORS",
    "corridor",
    "cluttered",
    "gas_station",
    "generate",
    "hall",
    "is_connected",
    "maze",
    "narrow_road",
    "office",
    "street",
    "warehouse",
]


GENERATORS: dict[str, Callable[..., Scene]] = {
    "corridor": corridor,
    "office": office,
    "hall": hall,
    "warehouse": warehouse,
    "cluttered": cluttered,
    "maze": maze,
    "gas_station": gas_station,
    "narrow_road": narrow_road,
    "corridor_loop": corridor_loop,  # paper 002: one closed corridor round a floor
    "street": street,  # paper 001: urban street, stands in for Toronto-3D
}


def generate(kind: str, seed: int, **params: Any) -> Scene:
    """Generate a world of ``kind`` (a key of :data:`GENERATORS`) from ``seed`` and keyword params.

    Every kind also takes ``min_height`` (m, default none): floor-standing solids lower than this are removed after
    generation — the rest of the world is the same solid for solid — e.g. 0.45 for a sensor that cannot see low
    clutter near the robot (a VLP-16 at 0.6 m loses a 0.4 m box within 0.75 m); ``meta["removed_low"]`` counts them.
    """
    fn = GENERATORS.get(kind)
    if fn is None:
        raise ConfigError(f"unknown world kind {kind!r}; known kinds: {', '.join(GENERATORS)}")
    params = dict(params)
    min_height = params.pop("min_height", None)
    names = [p for p in inspect.signature(fn).parameters if p != "seed"]
    unknown = [k for k in params if k not in names]
    if unknown:
        known = ", ".join([*names, "min_height"])
        raise ConfigError(f"{kind}: unknown parameter(s) {', '.join(unknown)}; known: {known}")
    scene = fn(seed, **params)
    if min_height is not None:
        h = float(min_height)
        if not (math.isfinite(h) and h >= 0):
            raise ConfigError(f"{kind}: min_height must be a finite number >= 0, got {min_height!r}")
        g = scene.ground_z
        low = [s for s in scene.solids if s.z_min <= g + 1e-6 and s.z_max - g < h]
        if low:
            ids = {id(s) for s in low}
            scene.solids = [s for s in scene.solids if id(s) not in ids]
            scene._version += 1
        scene.meta = {**scene.meta, "removed_low": len(low), "min_height": h}
    return scene


def is_connected(scene: Scene, robot_radius: float = 0.3, mode: str = "center") -> bool:
    """The connectivity guarantee of this module, checked on any scene with a start and a goal."""
    if scene.start is None or scene.goal is None:
        raise ConfigError("is_connected needs a scene with start and goal regions")
    grid = rasterize(scene, CONNECTIVITY_RESOLUTION, CONNECTIVITY_BAND, mode=mode).inflate(robot_radius)
    return grid.connected(scene.start.center, scene.goal.center)
