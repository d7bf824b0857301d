"""Importers for public benchmark worlds: BARN (Gazebo SDF), ROS map_server maps and MovingAI grid maps.

Every loader returns a :class:`Scene` and raises :class:`WorldFileError` naming the file and the
element, key or line that is wrong. Grid maps become merged axis-aligned rectangles
(:func:`grid_to_rectangles`), so a map rasterised again at its own resolution gives back its grid.

Frames:

* BARN: the Gazebo world frame, unchanged.
* ROS map: ``origin`` is the world position of the lower-left pixel corner; the image's top row is
  the largest y (as map_server reads it).
* MovingAI: cell (x, y) = (column, row) with row 0 the top line of the file. The map is put in
  x in [0, W*cell], y in [0, H*cell] with row 0 at the *top* (largest y), so a plot with y up looks
  like the file: the centre of cell (x, y) is ((x + 0.5) * cell, (H - 1 - y + 0.5) * cell).
  See :func:`movingai_cell_to_world` and :func:`movingai_world_to_cell`.
"""

from __future__ import annotations

import copy
import gzip
import math
import re
import zlib
from pathlib import Path
from typing import Literal
from xml.etree import ElementTree as ET

import numpy as np
import yaml
from PIL import Image, UnidentifiedImageError

from lidarnav.errors import ConfigError, GeometryError, WorldFileError
from lidarnav.fileio import atomic_write_bytes, atomic_write_text
from lidarnav.world.grid import grid_to_rectangles, rasterize
from lidarnav.world.io import load_scene
from lidarnav.world.scene import Region, Scene, Solid

__all__ = [
    "BARN_GOAL",
    "BARN_GOAL_TOLERANCE",
    "BARN_START",
    "BARN_START_YAW",
    "barn_reference_length",
    "import_world",
    "load_barn_path",
    "load_barn_world",
    "load_movingai_grid",
    "load_movingai_map",
    "load_movingai_scen",
    "load_ros_map",
    "movingai_cell_to_world",
    "movingai_world_to_cell",
    "save_movingai_map",
    "save_ros_map",
]

# -- shared helpers ----------------------------------------------------------------------------


def _read_bytes(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except FileNotFoundError as e:
        raise WorldFileError(path, "<file>", "no such file") from e
    except OSError as e:
        raise WorldFileError(path, "<file>", f"cannot read: {e.strerror or e}") from e


def _rect_solids(
    mask: np.ndarray, origin: tuple[float, float], cell: float, z_max: float, material: str
) -> list[Solid]:
    """Solids covering the True cells of ``mask`` (row 0 = smallest y) exactly, as merged rectangles.

    Large maps make tens of thousands of rectangles, and validating each through numpy costs far
    more than the import itself; the rectangles are axis-aligned, CCW and non-degenerate by
    construction, so one validated solid is copied and only its vertices replaced.
    """
    rects = grid_to_rectangles(mask)
    if not rects:
        return []
    r = np.asarray(rects, dtype=float)
    xa, ya = origin[0] + r[:, 0] * cell, origin[1] + r[:, 1] * cell
    xb, yb = origin[0] + r[:, 2] * cell, origin[1] + r[:, 3] * cell
    verts = np.stack([np.column_stack(c) for c in ((xa, ya), (xb, ya), (xb, yb), (xa, yb))], axis=1)
    template = Solid.polygon(verts[0], 0.0, z_max, material)
    out = []
    for k in range(len(rects)):
        s = copy.copy(template)
        s.vertices = verts[k].copy()
        out.append(s)
    return out


def _scene_of(solids: list[Solid], like: Scene) -> Scene:
    """A scene with ``like``'s bounds holding ``solids`` (only for rasterising a subset)."""
    return Scene(solids=list(solids), bounds=like.bounds)


# -- BARN --------------------------------------------------------------------------------------

BARN_START = (-2.25, 3.0)
BARN_START_YAW = 1.57
BARN_GOAL = (-2.25, 13.0)
BARN_GOAL_TOLERANCE = 1.0
BARN_CYLINDER_RADIUS = 0.075
BARN_CYLINDER_LENGTH = 1.0
BARN_LATTICE = 0.15
POSE_LIMIT = 1e6  # |x|, |y|, |z| in m and |angles| in rad of an SDF <pose>: beyond it a world file is refused
_BARN_PATH_SHIFT = (-4.575, 5.075)


def _floats(path: Path, field: str, text: str | None, n: int) -> list[float]:
    parts = (text or "").split()
    try:
        vals = [float(v) for v in parts]
    except ValueError as e:
        raise WorldFileError(path, field, f"expected {n} numbers, got {text!r}") from e
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise WorldFileError(path, field, f"expected {n} finite numbers, got {text!r}")
    return vals


def _pose(path: Path, field: str, elem: ET.Element, required: bool) -> list[float]:
    """x y z roll pitch yaw of ``elem``'s own <pose> child; identity when optional and absent."""
    p = elem.find("pose")
    if p is None:
        if required:
            raise WorldFileError(path, field, "missing <pose>")
        return [0.0] * 6
    vals = _floats(path, field, p.text, 6)
    if any(abs(v) > POSE_LIMIT for v in vals):  # finite but absurd: the world's extent would overflow the lattice
        raise WorldFileError(path, field, f"values beyond ±{POSE_LIMIT:g} (m or rad): {p.text!r}")
    return vals


def _compose(a: list[float], b: list[float]) -> list[float]:
    """Pose b given in frame a, in a's parent frame. Exact for roll = pitch = 0; otherwise the result
    only keeps a non-zero tilt, for :func:`_check_upright` to refuse."""
    c, s = math.cos(a[5]), math.sin(a[5])
    tilt = abs(a[3]) + abs(a[4]) + abs(b[3]) + abs(b[4])
    return [a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2], tilt, 0.0, a[5] + b[5]]


def _check_upright(path: Path, field: str, pose: list[float]) -> None:
    if abs(pose[3]) > 1e-9 or abs(pose[4]) > 1e-9:
        raise WorldFileError(path, field, "tilted (roll/pitch != 0) geometry has no 2.5D equivalent")


def _geometry_solid(
    path: Path, field: str, geom: ET.Element, pose: list[float], name: str, ground_z: float
) -> Solid | None | Literal[False]:
    """The solid of one SDF <geometry>; None for a ground plane, False for a shape we do not import."""
    cyl, box = geom.find("cylinder"), geom.find("box")
    if geom.find("plane") is not None:
        return None
    if cyl is not None:
        r_el, l_el = cyl.find("radius"), cyl.find("length")
        radius = BARN_CYLINDER_RADIUS if r_el is None else _floats(path, f"{field}/radius", r_el.text, 1)[0]
        length = BARN_CYLINDER_LENGTH if l_el is None else _floats(path, f"{field}/length", l_el.text, 1)[0]
        half_z, make = 0.5 * length, "circle"
    elif box is not None:
        s_el = box.find("size")
        size = [1.0, 1.0, 1.0] if s_el is None else _floats(path, f"{field}/size", s_el.text, 3)
        half_z, make = 0.5 * size[2], "box"
    else:
        return False
    _check_upright(path, field, pose)
    # SDF shapes are centred on their frame; the part below the ground plane is cut off.
    z_lo, z_hi = max(ground_z, pose[2] - half_z), pose[2] + half_z
    if z_hi <= z_lo:
        return None
    try:
        if make == "circle":
            return Solid.circle(pose[0], pose[1], radius, z_lo, z_hi, material="obstacle", name=name)
        return Solid.box(pose[0], pose[1], size[0], size[1], pose[5], z_lo, z_hi, material="obstacle", name=name)
    except GeometryError as e:
        raise WorldFileError(path, field, str(e)) from e


def _barn_root(path: Path) -> ET.Element:
    raw = _read_bytes(path)
    if path.name.lower().endswith(".gz"):
        try:
            raw = gzip.decompress(raw)
        except (OSError, EOFError, zlib.error) as e:
            raise WorldFileError(path, "<gzip>", f"not a complete gzip stream: {e}") from e
    try:
        return ET.fromstring(raw)
    except ET.ParseError as e:
        line, col = e.position
        raise WorldFileError(path, "<xml>", f"line {line}, column {col}: {e}") from e


def load_barn_world(path, margin: float = 1.5) -> Scene:
    """A BARN Gazebo world (``world_N.world.gz`` or plain ``.world``) as a Scene.

    Each top-level ``<model>`` with cylinder or box collision geometry becomes a solid (material
    "obstacle") at its model pose (composed with link and collision poses when present);
    ``unit_cylinder_*`` models without geometry get the README's radius 0.075 m, length 1 m.
    Gazebo centres shapes on their pose, so BARN's cylinders (pose z = 0, length 1) stand 0.5 m
    above the ground. Start, start yaw and goal are BARN's fixed ones (regions of +-0.05 m); the
    1 m success radius is ``meta["goal_tolerance"]``. The world has no walls; bounds cover the
    content plus ``margin``, rounded outward to the 0.15 m cylinder lattice.
    """
    path = Path(path)
    root = _barn_root(path)
    world = root if root.tag == "world" else root.find("world")
    if world is None:
        raise WorldFileError(path, f"{root.tag}/world", "no <world> element")
    solids: list[Solid] = []
    skipped: list[str] = []
    for k, model in enumerate(world.findall("model")):
        mname = model.get("name") or f"model[{k}]"
        field = f"model {mname}"
        model_pose = _pose(path, f"{field}/pose", model, required=False)
        found = False
        n_before = len(solids)
        for link in model.findall("link"):
            lname = link.get("name", "")
            link_pose = _compose(model_pose, _pose(path, f"{field}/link {lname}/pose", link, False))
            for col in link.findall("collision"):
                geom = col.find("geometry")
                if geom is None:
                    continue
                cfield = f"{field}/link {lname}/collision {col.get('name', '')}"
                pose = _compose(link_pose, _pose(path, f"{cfield}/pose", col, False))
                solid = _geometry_solid(path, f"{cfield}/geometry", geom, pose, mname, 0.0)
                if solid is False:
                    skipped.append(mname)
                elif solid is not None:
                    solids.append(solid)
                found = True
        if not found and mname.startswith("unit_cylinder"):
            h = 0.5 * BARN_CYLINDER_LENGTH
            _check_upright(path, f"{field}/pose", model_pose)
            x, y, z = model_pose[:3]
            solids.append(
                Solid.circle(x, y, BARN_CYLINDER_RADIUS, max(0.0, z - h), z + h, material="obstacle", name=mname)
            )
        if len(solids) > n_before and model.find("pose") is None:  # an obstacle must say where it is
            raise WorldFileError(path, f"{field}/pose", "missing <pose>")
    if len({s.name for s in solids}) != len(solids):  # a model with several shapes: name each part
        counts: dict[str, int] = {}
        for s in solids:
            counts[s.name] = counts.get(s.name, 0) + 1
            s.name = f"{s.name}#{counts[s.name] - 1}"

    sx, sy = BARN_START
    gx, gy = BARN_GOAL
    start = Region(sx - 0.05, sy - 0.05, sx + 0.05, sy + 0.05)
    goal = Region(gx - 0.05, gy - 0.05, gx + 0.05, gy + 0.05)
    boxes = [s.aabb() for s in solids] + [tuple(start.as_list()), tuple(goal.as_list())]
    lo_x, lo_y = min(b[0] for b in boxes) - margin, min(b[1] for b in boxes) - margin
    hi_x, hi_y = max(b[2] for b in boxes) + margin, max(b[3] for b in boxes) + margin
    q = BARN_LATTICE
    bounds = (
        round(math.floor(lo_x / q + 1e-9) * q, 9),
        round(math.floor(lo_y / q + 1e-9) * q, 9),
        round(math.ceil(hi_x / q - 1e-9) * q, 9),
        round(math.ceil(hi_y / q - 1e-9) * q, 9),
    )
    m = re.search(r"world_(\d+)\.world", path.name)
    meta: dict = {"source": "barn"}
    if m:
        meta["world_index"] = int(m.group(1))
    meta["goal_tolerance"] = BARN_GOAL_TOLERANCE
    if skipped:
        meta["skipped_models"] = sorted(set(skipped))
    name = f"barn_world_{m.group(1)}" if m else path.name.split(".")[0]
    scene = Scene(bounds=bounds, start=start, goal=goal, start_yaw=BARN_START_YAW, name=name, meta=meta)
    scene.extend(solids)
    return scene


def load_barn_path(path) -> np.ndarray:
    """The organisers' reference path ``path_N.npy`` (grid cells) in world coordinates, (K, 2) float.

    README: x = p0 * 0.15 - 4.575, y = p1 * 0.15 + 5.075.
    """
    path = Path(path)
    if not path.exists():
        raise WorldFileError(path, "<file>", "no such file")
    from lidarnav.errors import CloudFileError
    from lidarnav.io.pointcloud_io import npy_array_from_bytes

    try:
        cells = npy_array_from_bytes(path, _read_bytes(path))
    except CloudFileError as e:
        raise WorldFileError(path, "<npy>", f"not a readable .npy array: {e.where}: {e.message}") from e
    if cells.ndim != 2 or cells.shape[1] != 2 or not np.issubdtype(cells.dtype, np.number):
        raise WorldFileError(path, "<npy>", f"expected a numeric (K, 2) array, got {cells.dtype} {cells.shape}")
    cells = cells.astype(float)
    return np.column_stack(
        [cells[:, 0] * BARN_LATTICE + _BARN_PATH_SHIFT[0], cells[:, 1] * BARN_LATTICE + _BARN_PATH_SHIFT[1]]
    )


def barn_reference_length(
    path_xy: np.ndarray, start: tuple[float, float] = BARN_START, goal: tuple[float, float] = BARN_GOAL
) -> float:
    """Length of start -> path points -> goal (the README's reference path length)."""
    pts = np.vstack(
        [np.asarray(start, float)[None], np.asarray(path_xy, float).reshape(-1, 2), np.asarray(goal, float)[None]]
    )
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())


# -- ROS map_server maps -----------------------------------------------------------------------

_UNKNOWN_AS = ("unknown", "occupied", "free")


def _read_yaml(path: Path) -> object:
    raw = _read_bytes(path)
    try:
        return yaml.safe_load(raw.decode("utf-8"))
    except UnicodeDecodeError as e:
        raise WorldFileError(path, "<file>", f"not UTF-8 text (byte {e.start})") from e
    except yaml.YAMLError as e:
        raise WorldFileError(path, "<syntax>", str(e).replace("\n", " ")) from e


def _pgm_tokens(path: Path, data: bytes, count: int) -> tuple[list[bytes], int]:
    """The first ``count`` header tokens (comments skipped) and the offset just after the last one."""
    tokens: list[bytes] = []
    i, n = 0, len(data)
    while len(tokens) < count:
        while i < n and data[i] in b" \t\r\n\x0b\x0c":
            i += 1
        if i < n and data[i] == ord("#"):
            while i < n and data[i] not in b"\r\n":
                i += 1
            continue
        if i >= n:
            names = ("magic", "width", "height", "maxval")
            raise WorldFileError(path, f"header.{names[len(tokens)]}", "file ends inside the header")
        j = i
        while j < n and data[j] not in b" \t\r\n\x0b\x0c#":
            j += 1
        tokens.append(data[i:j])
        i = j
    return tokens, i


def _read_pgm(path: Path) -> tuple[np.ndarray, int]:
    """A binary (P5) or ASCII (P2) PGM: (H, W) integer samples and maxval."""
    data = _read_bytes(path)
    magic, _ = _pgm_tokens(path, data, 1)
    if magic[0] not in (b"P2", b"P5"):
        raise WorldFileError(path, "header.magic", f"expected P2 or P5 (greyscale PGM), got {magic[0][:8]!r}")
    tokens, end = _pgm_tokens(path, data, 4)
    vals = []
    for name, tok in zip(("width", "height", "maxval"), tokens[1:], strict=True):
        if not tok.isdigit() or int(tok) <= 0:
            raise WorldFileError(path, f"header.{name}", f"expected a positive integer, got {tok[:16]!r}")
        vals.append(int(tok))
    w, h, maxval = vals
    if maxval > 65535:
        raise WorldFileError(path, "header.maxval", f"must be at most 65535, got {maxval}")
    if tokens[0] == b"P5":
        if end >= len(data) or data[end] not in b" \t\r\n\x0b\x0c":
            raise WorldFileError(path, "header.maxval", "expected one whitespace byte before the raster")
        dtype = np.dtype(">u2") if maxval > 255 else np.dtype(np.uint8)
        need = w * h * dtype.itemsize
        raster = data[end + 1 : end + 1 + need]
        if len(raster) < need:
            raise WorldFileError(path, "raster", f"truncated: {len(raster)} of {need} bytes")
        img = np.frombuffer(raster, dtype=dtype).reshape(h, w).astype(np.int64)
    else:
        body = re.sub(rb"#[^\r\n]*", b" ", data[end:]).split()
        if len(body) < w * h:
            raise WorldFileError(path, "raster", f"truncated: {len(body)} of {w * h} samples")
        try:
            img = np.array([int(t) for t in body[: w * h]], dtype=np.int64).reshape(h, w)
        except (ValueError, OverflowError) as e:
            raise WorldFileError(path, "raster", "non-integer sample (or one beyond 64 bits)") from e
    if img.size and int(img.max()) > maxval:
        raise WorldFileError(path, "raster", f"sample {int(img.max())} above maxval {maxval}")
    return img, maxval


def _read_map_image(yaml_path: Path, img_path: Path) -> tuple[np.ndarray, int]:
    """Greyscale samples (H, W) and their maxval; colour channels are averaged, alpha ignored."""
    if not img_path.is_file():
        raise WorldFileError(yaml_path, "image", f"no such file {img_path}")
    if img_path.suffix.lower() in (".pgm", ".pnm"):
        return _read_pgm(img_path)
    try:
        with Image.open(img_path) as im:
            im.load()
            if im.mode == "P":
                im = im.convert("RGB")
            elif im.mode == "1":
                im = im.convert("L")
            arr = np.asarray(im)
            mode = im.mode
    except (UnidentifiedImageError, OSError, ValueError, Image.DecompressionBombError) as e:
        raise WorldFileError(img_path, "<image>", f"cannot decode image: {e}") from e
    maxval = 65535 if mode.startswith("I") else 255
    if arr.ndim == 3:
        colour = arr[..., :3] if arr.shape[2] >= 3 else arr[..., :1]
        arr = np.rint(colour.astype(float).mean(axis=2))
    return arr.astype(np.int64), maxval


def _num_field(path: Path, d: dict, key: str, default: float | None = None) -> float:
    if key not in d:
        if default is None:
            raise WorldFileError(path, key, "missing")
        return default
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise WorldFileError(path, key, f"expected a number, got {v!r}")
    return float(v)


def load_ros_map(
    yaml_path, wall_height: float = 2.0, unknown_as: Literal["unknown", "occupied", "free"] = "unknown"
) -> Scene:
    """A ROS map_server map (YAML + PGM/PNG image) as a Scene of wall rectangles.

    Pixels become occupancy probabilities as map_server does: p = (maxval - v) / maxval
    (p = v / maxval with ``negate``); p > occupied_thresh is occupied, p < free_thresh free and the
    rest unknown (in "scale" mode too; "raw" mode reads v as percent, v > 100 unknown). Unknown
    cells become solids of material "unknown", walls, or nothing, per ``unknown_as``. Only a zero
    origin yaw is supported. Bounds are the map's extent.
    """
    path = Path(yaml_path)
    if unknown_as not in _UNKNOWN_AS:
        raise ConfigError(f"unknown_as must be one of {_UNKNOWN_AS}, got {unknown_as!r}")
    if not (wall_height > 0 and math.isfinite(wall_height)):
        raise ConfigError(f"wall_height must be > 0, got {wall_height}")
    d = _read_yaml(path)
    if not isinstance(d, dict):
        raise WorldFileError(path, "<root>", "expected a mapping at the top level")
    image = d.get("image")
    if not isinstance(image, str) or not image:
        raise WorldFileError(path, "image", "missing or not a file name")
    res = _num_field(path, d, "resolution")
    if res <= 0:
        raise WorldFileError(path, "resolution", f"must be > 0, got {res}")
    origin = d.get("origin")
    if (
        not isinstance(origin, list)
        or len(origin) not in (2, 3)
        or not all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in origin)
    ):
        raise WorldFileError(path, "origin", f"expected [x, y, yaw], got {origin!r}")
    if len(origin) == 3 and origin[2] != 0:
        raise WorldFileError(path, "origin", f"non-zero yaw {origin[2]} is not supported (rotated maps)")
    negate = d.get("negate", 0)
    if negate not in (0, 1):  # True/False compare equal to 1/0
        raise WorldFileError(path, "negate", f"expected 0 or 1, got {negate!r}")
    occ_th = _num_field(path, d, "occupied_thresh", 0.65)
    free_th = _num_field(path, d, "free_thresh", 0.196)
    if not 0.0 <= free_th <= occ_th <= 1.0:
        raise WorldFileError(
            path, "free_thresh", f"need 0 <= free_thresh <= occupied_thresh <= 1, got {free_th}, {occ_th}"
        )
    mode = d.get("mode", "trinary")
    if mode not in ("trinary", "scale", "raw"):
        raise WorldFileError(path, "mode", f"expected trinary, scale or raw, got {mode!r}")

    img_path = Path(image) if Path(image).is_absolute() else path.parent / image
    img, maxval = _read_map_image(path, img_path)
    if mode == "raw":
        p = img.astype(float) / 100.0
        valid = img <= 100
    else:
        p = (img if negate else maxval - img).astype(float) / maxval
        valid = np.ones(img.shape, dtype=bool)
    occupied = valid & (p > occ_th)
    unknown = ~occupied & ~(valid & (p < free_th))
    occupied, unknown = np.flipud(occupied), np.flipud(unknown)  # image top row = largest y
    if unknown_as == "occupied":
        occupied, unknown = occupied | unknown, np.zeros_like(unknown)
    ox, oy = float(origin[0]), float(origin[1])
    h, w = img.shape
    try:  # an origin or resolution so large that the cells collapse in floating point makes degenerate shapes
        scene = Scene(
            bounds=(ox, oy, ox + w * res, oy + h * res), name=path.stem, meta={"source": "ros_map", "resolution": res}
        )
        scene.extend(_rect_solids(occupied, (ox, oy), res, wall_height, "wall"))
        if unknown_as == "unknown":
            scene.extend(_rect_solids(unknown, (ox, oy), res, wall_height, "unknown"))
    except GeometryError as e:
        raise WorldFileError(path, "origin", f"origin {origin}, resolution {res}: degenerate cells ({e})") from e
    return scene


def save_ros_map(
    scene: Scene, yaml_path, resolution: float = 0.05, z_band: tuple[float, float] = (0.0, 2.0)
) -> tuple[Path, Path]:
    """Write ``scene`` as a map_server map: a P5 PGM beside ``yaml_path`` and the YAML; returns both paths.

    Cells are rasterised by centre; occupied cells are 0, free 254, and cells of "unknown"
    material solids 205 (unknown in trinary mode), so :func:`load_ros_map` gives the grid back.
    """
    yaml_path = Path(yaml_path)
    pgm_path = yaml_path.with_suffix(".pgm")
    known = [s for s in scene.solids if s.material != "unknown"]
    unknown = [s for s in scene.solids if s.material == "unknown"]
    occ = rasterize(_scene_of(known, scene), resolution, z_band, mode="center")
    unk = rasterize(_scene_of(unknown, scene), resolution, z_band, mode="center").data & ~occ.data
    pixels = np.full(occ.data.shape, 254, dtype=np.uint8)
    pixels[unk] = 205
    pixels[occ.data] = 0
    h, w = pixels.shape
    header = f"P5\n# lidarnav save_ros_map\n{w} {h}\n255\n".encode("ascii")
    atomic_write_bytes(pgm_path, header + np.flipud(pixels).tobytes())
    meta = {
        "image": pgm_path.name,
        "resolution": float(resolution),
        "origin": [float(occ.origin[0]), float(occ.origin[1]), 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
        "mode": "trinary",
    }
    atomic_write_text(yaml_path, yaml.safe_dump(meta, sort_keys=False, default_flow_style=None))
    return yaml_path, pgm_path


# -- MovingAI ----------------------------------------------------------------------------------

_MOVINGAI_PASSABLE = b".G"
_MOVINGAI_BLOCKED = b"@OTSW"


def movingai_cell_to_world(x, y, height: int, cell_size: float = 1.0):
    """World centre (wx, wy) of MovingAI cell (x = column, y = row from the top); ``height`` = map rows."""
    return ((np.asarray(x) + 0.5) * cell_size, (height - 1 - np.asarray(y) + 0.5) * cell_size)


def movingai_world_to_cell(wx, wy, height: int, cell_size: float = 1.0):
    """MovingAI cell (x = column, y = row from the top) holding world point (wx, wy)."""
    return (
        np.floor(np.asarray(wx) / cell_size).astype(int),
        height - 1 - np.floor(np.asarray(wy) / cell_size).astype(int),
    )


def _text_lines(path: Path) -> list[str]:
    raw = _read_bytes(path)
    try:
        text = raw.decode("ascii")
    except UnicodeDecodeError as e:
        line = raw[: e.start].count(b"\n") + 1
        raise WorldFileError(path, f"line {line}", f"non-ASCII byte 0x{raw[e.start]:02x}") from e
    return [ln.rstrip("\r") for ln in text.split("\n")]


def load_movingai_grid(path) -> np.ndarray:
    """Blocked cells of a MovingAI ``.map``, (H, W) bool, row 0 = the file's first map row (the top).

    Passable: '.', 'G'; blocked: '@', 'O', 'T', 'S', 'W'; any other character is an error.
    """
    path = Path(path)
    lines = _text_lines(path)
    if len(lines) < 4:
        raise WorldFileError(path, f"line {len(lines) + 1}", "file ends inside the 4-line header")
    if not lines[0].startswith("type"):
        raise WorldFileError(path, "line 1", f"expected 'type <name>', got {lines[0][:40]!r}")
    dims: dict[str, int] = {}
    for n in (2, 3):
        parts = lines[n - 1].split()
        if len(parts) != 2 or parts[0] not in ("height", "width") or not parts[1].isdigit():
            raise WorldFileError(path, f"line {n}", f"expected 'height H' / 'width W', got {lines[n - 1][:40]!r}")
        dims[parts[0]] = int(parts[1])
    if set(dims) != {"height", "width"} or min(dims.values()) <= 0:
        raise WorldFileError(path, "line 3", "need one positive 'height' and one positive 'width'")
    if lines[3].strip() != "map":
        raise WorldFileError(path, "line 4", f"expected 'map', got {lines[3][:40]!r}")
    h, w = dims["height"], dims["width"]
    rows = lines[4 : 4 + h]
    if len(rows) < h:
        raise WorldFileError(path, f"line {4 + len(rows) + 1}", f"file ends after {len(rows)} of {h} rows")
    for r, row in enumerate(rows):
        if len(row) != w:
            raise WorldFileError(path, f"line {5 + r}", f"row has {len(row)} characters, expected {w}")
    extra = [i for i, ln in enumerate(lines[4 + h :]) if ln.strip()]
    if extra:
        raise WorldFileError(path, f"line {5 + h + extra[0]}", f"more than the {h} rows the header declares")
    cells = np.frombuffer("".join(rows).encode("ascii"), dtype=np.uint8).reshape(h, w)
    table = np.full(256, 2, dtype=np.uint8)
    table[list(_MOVINGAI_PASSABLE)] = 0
    table[list(_MOVINGAI_BLOCKED)] = 1
    kind = table[cells]
    bad = np.argwhere(kind == 2)
    if bad.size:
        r, c = (int(v) for v in bad[0])
        raise WorldFileError(path, f"line {5 + r}", f"unexpected character {chr(cells[r, c])!r} at column {c + 1}")
    return kind == 1


def load_movingai_map(path, cell_size: float = 1.0, wall_height: float = 2.0) -> Scene:
    """A MovingAI ``.map`` as a Scene: blocked cells merged into wall rectangles, bounds [0, W*c] x [0, H*c].

    Row 0 of the file is the top of the world (largest y); see :func:`movingai_cell_to_world`.
    """
    path = Path(path)
    if not (cell_size > 0 and math.isfinite(cell_size)):
        raise ConfigError(f"cell_size must be > 0, got {cell_size}")
    if not (wall_height > 0 and math.isfinite(wall_height)):
        raise ConfigError(f"wall_height must be > 0, got {wall_height}")
    blocked = load_movingai_grid(path)
    h, w = blocked.shape
    scene = Scene(
        bounds=(0.0, 0.0, w * cell_size, h * cell_size),
        name=path.stem,
        meta={"source": "movingai", "cell_size": float(cell_size), "width": w, "height": h},
    )
    scene.extend(_rect_solids(np.flipud(blocked), (0.0, 0.0), cell_size, wall_height, "wall"))
    return scene


def save_movingai_map(scene: Scene, path, cell_size: float = 1.0, z_band: tuple[float, float] = (0.0, 2.0)) -> Path:
    """Rasterise ``scene`` (by cell centre) over its bounds and write it as a MovingAI ``.map``.

    The top row of the bounds becomes the file's first row; blocked cells are '@', free '.'.
    """
    grid = rasterize(scene, cell_size, z_band, mode="center")
    rows = np.flipud(grid.data)
    h, w = rows.shape
    chars = np.where(rows, ord("@"), ord(".")).astype(np.uint8)
    body = "\n".join(r.tobytes().decode("ascii") for r in chars)
    return atomic_write_text(Path(path), f"type octile\nheight {h}\nwidth {w}\nmap\n{body}\n")


def load_movingai_scen(path) -> list[dict]:
    """Scenarios of a MovingAI ``.scen`` (version 1): one dict per line with keys
    bucket, map, width, height, sx, sy, gx, gy (cells, row 0 = top) and optimal_length."""
    path = Path(path)
    lines = _text_lines(path)
    if not lines or not re.fullmatch(r"version\s+1(\.0)?\s*", lines[0]):
        raise WorldFileError(path, "line 1", f"expected 'version 1', got {(lines or [''])[0][:40]!r}")
    out = []
    for n, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        parts = line.split("\t")
        if len(parts) != 9:
            parts = line.split()
        if len(parts) != 9:
            raise WorldFileError(path, f"line {n}", f"expected 9 tab-separated fields, got {len(parts)}")
        try:
            bucket, width, height, sx, sy, gx, gy = (int(parts[i]) for i in (0, 2, 3, 4, 5, 6, 7))
            length = float(parts[8])
        except ValueError as e:
            raise WorldFileError(path, f"line {n}", f"bad number: {e}") from e
        if not (0 <= sx < width and 0 <= gx < width and 0 <= sy < height and 0 <= gy < height):
            raise WorldFileError(path, f"line {n}", f"start/goal outside the {width} x {height} map")
        if not (math.isfinite(length) and length >= 0):
            raise WorldFileError(path, f"line {n}", f"optimal length must be >= 0, got {parts[8]!r}")
        out.append(
            {
                "bucket": bucket,
                "map": parts[1],
                "width": width,
                "height": height,
                "sx": sx,
                "sy": sy,
                "gx": gx,
                "gy": gy,
                "optimal_length": length,
            }
        )
    return out


# -- dispatch ----------------------------------------------------------------------------------


def import_world(path, **kw) -> Scene:
    """Load any supported world by its suffix: ``.world``/``.world.gz`` (BARN), ``.yaml``/``.yml``
    (a lidarnav scene when it has ``lidarnav_scene``, a ROS map when it has ``image``), ``.map``
    (MovingAI), ``.json`` (lidarnav scene). ``kw`` goes to the loader."""
    path = Path(path)
    name = path.name.lower()
    if name.endswith((".world", ".world.gz")):
        return load_barn_world(path, **kw)
    if name.endswith(".map"):
        return load_movingai_map(path, **kw)
    if name.endswith((".yaml", ".yml")):
        d = _read_yaml(path)
        if isinstance(d, dict) and "lidarnav_scene" in d:
            return _load_scene_noopts(path, kw)
        if isinstance(d, dict) and "image" in d:
            return load_ros_map(path, **kw)
        raise WorldFileError(path, "<root>", "neither a lidarnav scene ('lidarnav_scene') nor a ROS map ('image')")
    if name.endswith(".json"):
        return _load_scene_noopts(path, kw)
    raise WorldFileError(path, "<suffix>", "unknown world format (expected .world[.gz], .yaml, .yml, .map, .json)")


def _load_scene_noopts(path: Path, kw: dict) -> Scene:
    if kw:
        raise TypeError(f"lidarnav scene files take no import options, got {sorted(kw)}")
    return load_scene(path)
