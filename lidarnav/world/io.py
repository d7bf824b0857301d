"""Save and load a :class:`Scene` as YAML or JSON (chosen by the file suffix).

The text is deterministic: the same scene always writes the same bytes. Loading validates every
field and raises :class:`WorldFileError` naming the file and the field that is wrong.
"""

from __future__ import annotations

import json
from pathlib import Path

import yaml

from lidarnav.errors import GeometryError, WorldFileError
from lidarnav.fileio import atomic_write_text, yaml_safe_dump, yaml_safe_load
from lidarnav.world.scene import DEFAULT_MATERIALS, Material, Region, Scene, Solid


def scene_to_text(scene: Scene, fmt: str = "yaml") -> str:
    d = scene.to_dict()
    if fmt == "json":
        return json.dumps(d, indent=1) + "\n"
    return yaml_safe_dump(d, sort_keys=False, default_flow_style=None, width=120)


def save_scene(scene: Scene, path) -> Path:
    path = Path(path)
    fmt = "json" if path.suffix.lower() == ".json" else "yaml"
    return atomic_write_text(path, scene_to_text(scene, fmt))


def _num(path, field, v, *, allow_none=False):
    if v is None and allow_none:
        return None
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise WorldFileError(path, field, f"expected a number, got {v!r}")
    return float(v)


def _vec(path, field, v, n):
    if not isinstance(v, list | tuple) or len(v) != n:
        raise WorldFileError(path, field, f"expected a list of {n} numbers, got {v!r}")
    return [_num(path, f"{field}[{i}]", x) for i, x in enumerate(v)]


def scene_from_dict(d, path="<dict>") -> Scene:
    if not isinstance(d, dict):
        raise WorldFileError(path, "<root>", "expected a mapping at the top level")
    if d.get("lidarnav_scene") != 1:
        raise WorldFileError(path, "lidarnav_scene", "missing or unsupported version (expected 1)")
    materials = dict(DEFAULT_MATERIALS)
    raw_materials = d.get("materials") or {}
    if not isinstance(raw_materials, dict):
        raise WorldFileError(path, "materials", f"expected a mapping of name -> material, got {raw_materials!r:.80}")
    for k, m in raw_materials.items():
        if not isinstance(k, str) or not isinstance(m, dict):
            raise WorldFileError(path, f"materials.{k}", "expected a name and a mapping with color, lidar_visibility")
        try:
            materials[k] = Material(
                k,
                tuple(_vec(path, f"materials.{k}.color", m.get("color"), 3)),
                _num(path, f"materials.{k}.lidar_visibility", m.get("lidar_visibility", 1.0)),
            )
        except (GeometryError, AttributeError) as e:
            raise WorldFileError(path, f"materials.{k}", str(e)) from e
    solids = []
    raw = d.get("solids", [])
    if not isinstance(raw, list):
        raise WorldFileError(path, "solids", "expected a list")
    for i, s in enumerate(raw):
        f = f"solids[{i}]"
        if not isinstance(s, dict):
            raise WorldFileError(path, f, "expected a mapping")
        kind = s.get("kind")
        z = _vec(path, f"{f}.z", s.get("z"), 2)
        mat = s.get("material", "wall")
        if not isinstance(mat, str) or mat not in materials:
            raise WorldFileError(path, f"{f}.material", f"unknown material {mat!r}")
        try:
            if kind == "circle":
                c = _vec(path, f"{f}.center", s.get("center"), 2)
                solids.append(
                    Solid.circle(
                        c[0], c[1], _num(path, f"{f}.radius", s.get("radius")), z[0], z[1], mat, s.get("name", "")
                    )
                )
            elif kind == "polygon":
                vs = s.get("vertices")
                if not isinstance(vs, list) or len(vs) < 3:
                    raise WorldFileError(path, f"{f}.vertices", "expected a list of >= 3 [x, y] pairs")
                verts = [_vec(path, f"{f}.vertices[{j}]", v, 2) for j, v in enumerate(vs)]
                solids.append(Solid.polygon(verts, z[0], z[1], mat, s.get("name", "")))
            else:
                raise WorldFileError(path, f"{f}.kind", f"expected 'polygon' or 'circle', got {kind!r}")
        except GeometryError as e:
            raise WorldFileError(path, f, str(e)) from e
    try:
        scene = Scene(
            solids=[],
            bounds=tuple(_vec(path, "bounds", d.get("bounds"), 4)),
            ground_z=_num(path, "ground_z", d.get("ground_z", 0.0)),
            ceiling_z=_num(path, "ceiling_z", d.get("ceiling_z"), allow_none=True),
            materials=materials,
            ground_color=tuple(_vec(path, "ground_color", d.get("ground_color", [0.42, 0.42, 0.40]), 3)),
            ceiling_color=tuple(_vec(path, "ceiling_color", d.get("ceiling_color", [0.9, 0.9, 0.88]), 3)),
            start=Region(*_vec(path, "start", d["start"], 4)) if d.get("start") is not None else None,
            goal=Region(*_vec(path, "goal", d["goal"], 4)) if d.get("goal") is not None else None,
            start_yaw=_num(path, "start_yaw", d.get("start_yaw"), allow_none=True),
            name=str(d.get("name", "")),
            meta=dict(d.get("meta") or {}),
        )
    except GeometryError as e:
        raise WorldFileError(path, "bounds", str(e)) from e
    scene.extend(solids)
    return scene


def load_scene(path) -> Scene:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError as e:
        raise WorldFileError(path, "<file>", "no such file") from e
    except UnicodeDecodeError as e:
        raise WorldFileError(path, "<file>", f"not UTF-8 text (byte {e.start})") from e
    try:
        d = json.loads(text) if path.suffix.lower() == ".json" else yaml_safe_load(text)
    except (yaml.YAMLError, json.JSONDecodeError) as e:
        raise WorldFileError(path, "<syntax>", str(e).replace("\n", " ")) from e
    return scene_from_dict(d, path)
