"""The 2.5D world model: convex prisms (polygon or circle footprints) between z_min and z_max.

A :class:`Scene` holds solids, a ground plane at ``ground_z``, an optional ceiling, rectangular
bounds, a material table, and (for generated and imported worlds) the start and goal regions.
Polygon footprints must be convex (walls, boxes, shelves); non-convex shapes are several solids.
Every coordinate is metres in the ``world`` frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from lidarnav.errors import GeometryError


@dataclass(frozen=True)
class Material:
    """How a surface looks. ``lidar_visibility`` is the probability a LiDAR beam returns from it
    (1 = opaque; glass is seen only partly, as in the halls of paper 000)."""

    name: str
    color: tuple[float, float, float]
    lidar_visibility: float = 1.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.lidar_visibility <= 1.0:
            raise GeometryError(f"material {self.name!r}: lidar_visibility must be in [0, 1]")
        if len(self.color) != 3 or not all(0.0 <= c <= 1.0 for c in self.color):
            raise GeometryError(f"material {self.name!r}: color must be three values in [0, 1]")


DEFAULT_MATERIALS: dict[str, Material] = {
    m.name: m
    for m in (
        Material("wall", (0.78, 0.76, 0.70)),
        Material("door", (0.55, 0.35, 0.20)),
        Material("wood", (0.62, 0.45, 0.28)),
        Material("metal", (0.55, 0.58, 0.62)),
        Material("shelf", (0.20, 0.35, 0.65)),
        Material("pallet", (0.80, 0.62, 0.35)),
        Material("bin", (0.15, 0.55, 0.25)),
        Material("pillar", (0.60, 0.60, 0.60)),
        Material("glass", (0.65, 0.85, 0.92), lidar_visibility=0.3),
        Material("obstacle", (0.80, 0.25, 0.20)),
        Material("furniture", (0.45, 0.30, 0.50)),
        Material("unknown", (0.30, 0.30, 0.30)),
    )
}


@dataclass(frozen=True)
class Region:
    """An axis-aligned rectangle in the world frame (start or goal region)."""

    x_min: float
    y_min: float
    x_max: float
    y_max: float

    def __post_init__(self) -> None:
        if not (self.x_max >= self.x_min and self.y_max >= self.y_min):
            raise GeometryError(f"Region has max < min: {self}")

    @property
    def center(self) -> tuple[float, float]:
        return (0.5 * (self.x_min + self.x_max), 0.5 * (self.y_min + self.y_max))

    def contains(self, x: float, y: float) -> bool:
        return self.x_min <= x <= self.x_max and self.y_min <= y <= self.y_max

    def sample(self, rng: np.random.Generator) -> tuple[float, float]:
        return (float(rng.uniform(self.x_min, self.x_max)), float(rng.uniform(self.y_min, self.y_max)))

    def as_list(self) -> list[float]:
        return [self.x_min, self.y_min, self.x_max, self.y_max]


def _convex_ccw(vertices: np.ndarray, name: str) -> np.ndarray:
    v = np.asarray(vertices, dtype=float)
    if v.ndim != 2 or v.shape[1] != 2 or v.shape[0] < 3:
        raise GeometryError(f"solid {name!r}: polygon needs (K>=3, 2) vertices, got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        raise GeometryError(f"solid {name!r}: polygon vertices must be finite")
    # repeated consecutive vertices make zero-length edges, whose half-plane normals would be NaN
    v = v[np.any(v != np.roll(v, -1, axis=0), axis=1)]
    if v.shape[0] < 3:
        raise GeometryError(f"solid {name!r}: polygon needs at least 3 distinct vertices")
    e = np.roll(v, -1, axis=0) - v
    area2 = float(np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1]))
    if abs(area2) < 1e-12:
        raise GeometryError(f"solid {name!r}: polygon has zero area")
    if area2 < 0:
        v = v[::-1].copy()
        e = np.roll(v, -1, axis=0) - v
    cross = e[:, 0] * np.roll(e[:, 1], -1) - e[:, 1] * np.roll(e[:, 0], -1)
    if np.any(cross < -1e-9 * max(1.0, float(np.abs(cross).max()))):
        raise GeometryError(f"solid {name!r}: polygon footprint must be convex (split it into convex parts)")
    return v


@dataclass
class Solid:
    """A convex prism: a polygon (CCW, convex) or circle footprint extruded from z_min to z_max."""

    kind: Literal["polygon", "circle"]
    z_min: float
    z_max: float
    material: str = "wall"
    vertices: np.ndarray | None = None
    center: tuple[float, float] | None = None
    radius: float | None = None
    name: str = ""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.z_min) and math.isfinite(self.z_max)) or self.z_max <= self.z_min:
            raise GeometryError(f"solid {self.name!r}: need finite z_min < z_max, got {self.z_min}, {self.z_max}")
        if self.kind == "polygon":
            if self.vertices is None:
                raise GeometryError(f"solid {self.name!r}: polygon without vertices")
            self.vertices = _convex_ccw(self.vertices, self.name)
        elif self.kind == "circle":
            if self.center is None or self.radius is None:
                raise GeometryError(f"solid {self.name!r}: circle needs center and radius")
            if not (math.isfinite(self.radius) and self.radius > 0):
                raise GeometryError(f"solid {self.name!r}: circle radius must be > 0, got {self.radius}")
            if not all(math.isfinite(c) for c in self.center):
                raise GeometryError(f"solid {self.name!r}: circle center must be finite")
            self.center = (float(self.center[0]), float(self.center[1]))
            self.radius = float(self.radius)
        else:
            raise GeometryError(f"solid {self.name!r}: kind must be 'polygon' or 'circle', got {self.kind!r}")

    # -- constructors -------------------------------------------------------------------------
    @classmethod
    def box(
        cls,
        cx: float,
        cy: float,
        size_x: float,
        size_y: float,
        yaw: float = 0.0,
        z_min: float = 0.0,
        z_max: float = 2.5,
        material: str = "wall",
        name: str = "",
    ) -> Solid:
        hx, hy = 0.5 * size_x, 0.5 * size_y
        if hx <= 0 or hy <= 0:
            raise GeometryError(f"solid {name!r}: box sizes must be > 0, got {size_x} x {size_y}")
        c, s = math.cos(yaw), math.sin(yaw)
        local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        verts = np.column_stack([cx + c * local[:, 0] - s * local[:, 1], cy + s * local[:, 0] + c * local[:, 1]])
        return cls("polygon", z_min, z_max, material, vertices=verts, name=name)

    @classmethod
    def rect(cls, x_min, y_min, x_max, y_max, z_min=0.0, z_max=2.5, material="wall", name="") -> Solid:
        return cls.box(
            0.5 * (x_min + x_max),
            0.5 * (y_min + y_max),
            x_max - x_min,
            y_max - y_min,
            0.0,
            z_min,
            z_max,
            material,
            name,
        )

    @classmethod
    def segment_wall(cls, x0, y0, x1, y1, thickness=0.1, z_min=0.0, z_max=2.5, material="wall", name="") -> Solid:
        """A wall of ``thickness`` centred on the segment (x0, y0)-(x1, y1)."""
        length = math.hypot(x1 - x0, y1 - y0)
        if length <= 0:
            raise GeometryError(f"solid {name!r}: wall segment has zero length")
        return cls.box(
            0.5 * (x0 + x1),
            0.5 * (y0 + y1),
            length,
            thickness,
            math.atan2(y1 - y0, x1 - x0),
            z_min,
            z_max,
            material,
            name,
        )

    @classmethod
    def polygon(cls, vertices, z_min=0.0, z_max=2.5, material="wall", name="") -> Solid:
        return cls("polygon", z_min, z_max, material, vertices=np.asarray(vertices, float), name=name)

    @classmethod
    def circle(cls, cx, cy, radius, z_min=0.0, z_max=2.5, material="pillar", name="") -> Solid:
        return cls("circle", z_min, z_max, material, center=(cx, cy), radius=radius, name=name)

    # -- queries ------------------------------------------------------------------------------
    def aabb(self) -> tuple[float, float, float, float]:
        if self.kind == "circle":
            (cx, cy), r = self.center, self.radius
            return (cx - r, cy - r, cx + r, cy + r)
        v = self.vertices
        return (float(v[:, 0].min()), float(v[:, 1].min()), float(v[:, 0].max()), float(v[:, 1].max()))

    def overlaps_band(self, z_lo: float, z_hi: float) -> bool:
        """True when the prism occupies some height in [z_lo, z_hi]."""
        return self.z_min <= z_hi and self.z_max >= z_lo

    def contains_xy(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Vectorised point-in-footprint test."""
        x = np.asarray(x, float)
        y = np.asarray(y, float)
        if self.kind == "circle":
            return (x - self.center[0]) ** 2 + (y - self.center[1]) ** 2 <= self.radius**2
        n, d = self.halfplanes()
        inside = np.ones(np.broadcast(x, y).shape, dtype=bool)
        for k in range(n.shape[0]):
            inside &= n[k, 0] * x + n[k, 1] * y <= d[k] + 1e-12
        return inside

    def halfplanes(self) -> tuple[np.ndarray, np.ndarray]:
        """Outward unit normals n (K, 2) and offsets d (K,): inside is n·p <= d. Edge k runs v_k → v_k+1."""
        v = self.vertices
        e = np.roll(v, -1, axis=0) - v
        n = np.column_stack([e[:, 1], -e[:, 0]])
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        return n, np.einsum("ij,ij->i", n, v)

    def to_dict(self) -> dict:
        d: dict = {"kind": self.kind}
        if self.name:
            d["name"] = self.name
        d["material"] = self.material
        d["z"] = [_r(self.z_min), _r(self.z_max)]
        if self.kind == "circle":
            d["center"] = [_r(self.center[0]), _r(self.center[1])]
            d["radius"] = _r(self.radius)
        else:
            d["vertices"] = [[_r(x), _r(y)] for x, y in self.vertices]
        return d


def _r(v: float) -> float:
    """Round for serialisation: stable text, 0.1 mm is far below any sensor's resolution."""
    out = round(float(v), 6)
    return 0.0 if out == 0 else out


@dataclass
class Scene:
    """Static 2.5D world: solids, ground, optional ceiling, bounds and materials."""

    solids: list[Solid] = field(default_factory=list)
    bounds: tuple[float, float, float, float] = (0.0, 0.0, 10.0, 10.0)  # x_min, y_min, x_max, y_max
    ground_z: float = 0.0
    ceiling_z: float | None = None
    materials: dict[str, Material] = field(default_factory=lambda: dict(DEFAULT_MATERIALS))
    ground_color: tuple[float, float, float] = (0.42, 0.42, 0.40)
    ceiling_color: tuple[float, float, float] = (0.90, 0.90, 0.88)
    start: Region | None = None
    goal: Region | None = None
    start_yaw: float | None = None
    name: str = ""
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        b = tuple(float(v) for v in self.bounds)
        if len(b) != 4 or not (b[2] > b[0] and b[3] > b[1]) or not all(math.isfinite(v) for v in b):
            raise GeometryError(f"scene bounds must be (x_min, y_min, x_max, y_max) with max > min, got {b}")
        self.bounds = b
        if self.ceiling_z is not None and self.ceiling_z <= self.ground_z:
            raise GeometryError("ceiling_z must be above ground_z")
        self._version = 0

    def __len__(self) -> int:
        return len(self.solids)

    def add(self, solid: Solid) -> Solid:
        if solid.material not in self.materials:
            raise GeometryError(f"solid {solid.name!r}: unknown material {solid.material!r}")
        self.solids.append(solid)
        self._version += 1
        return solid

    def extend(self, solids) -> None:
        for s in solids:
            self.add(s)

    def material_of(self, solid: Solid) -> Material:
        return self.materials[solid.material]

    @property
    def size(self) -> tuple[float, float]:
        return (self.bounds[2] - self.bounds[0], self.bounds[3] - self.bounds[1])

    def occupancy_grid(
        self,
        resolution: float = 0.05,
        z_band: tuple[float, float] = (0.0, 2.0),
        mode: Literal["center", "touch"] = "center",
        bounds=None,
    ):
        """Rasterise solids that occupy some height in ``z_band`` (see :func:`lidarnav.world.grid.rasterize`)."""
        from lidarnav.world.grid import rasterize

        return rasterize(self, resolution, z_band, mode=mode, bounds=bounds)

    # -- serialisation ------------------------------------------------------------------------
    def to_dict(self) -> dict:
        d: dict = {
            "lidarnav_scene": 1,
            "name": self.name,
            "bounds": [_r(v) for v in self.bounds],
            "ground_z": _r(self.ground_z),
            "ceiling_z": None if self.ceiling_z is None else _r(self.ceiling_z),
            "ground_color": [_r(c) for c in self.ground_color],
            "ceiling_color": [_r(c) for c in self.ceiling_color],
        }
        custom = {k: m for k, m in self.materials.items() if DEFAULT_MATERIALS.get(k) != m}
        if custom:
            d["materials"] = {
                k: {"color": [_r(c) for c in m.color], "lidar_visibility": _r(m.lidar_visibility)}
                for k, m in custom.items()
            }
        if self.start is not None:
            d["start"] = [_r(v) for v in self.start.as_list()]
        if self.start_yaw is not None:
            d["start_yaw"] = _r(self.start_yaw)
        if self.goal is not None:
            d["goal"] = [_r(v) for v in self.goal.as_list()]
        if self.meta:
            d["meta"] = self.meta
        d["solids"] = [s.to_dict() for s in self.solids]
        return d

    def save(self, path) -> None:
        from lidarnav.world.io import save_scene

        save_scene(self, path)

    @classmethod
    def load(cls, path) -> Scene:
        from lidarnav.world.io import load_scene

        return load_scene(path)
