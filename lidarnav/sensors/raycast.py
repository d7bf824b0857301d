"""Ray casting against 2.5D scenes: packed primitive arrays, a uniform-grid acceleration structure
and numba kernels.

Every solid becomes one convex prism primitive (circle, or polygon as half-planes). Each scene gets a
uniform 2D grid whose cells list the primitives whose bounding box touches them; a ray walks the
cells in order (Amanatides–Woo DDA) and stops as soon as its best hit lies inside the current cell,
so cost grows with the cells crossed, not with the number of solids. Several scenes can be packed
together (``pack_scenes``) so that one kernel call serves many environments (``VecSim``).

A ray is given by its origin (x, y, z), its horizontal direction (unit (ux, uy)), ``tz = tan(elevation)``
and a horizontal travel limit; it is parametrised by the horizontal distance ``s`` travelled, so
z(s) = z + s·tz and the 3D range is s·sqrt(1 + tz²). Results are ``s`` (inf for no hit), the primitive
hit (-1 for ground/ceiling/none) and a face code:

  face >= 0: side of a polygon (global half-plane index; its outward normal is ``hp_n[face]``)
  FACE_CIRCLE: side of a circle, FACE_TOP / FACE_BOTTOM: top or bottom cap of a prism,
  FACE_GROUND, FACE_CEILING, FACE_NONE.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

FACE_CIRCLE = -1
FACE_TOP = -2
FACE_BOTTOM = -3
FACE_GROUND = -4
FACE_CEILING = -5
FACE_NONE = -6

KIND_POLYGON = 0
KIND_CIRCLE = 1

PARALLEL_MIN_RAYS = 4096


class Packed(NamedTuple):
    """All primitives of one or more scenes, plus one uniform grid per scene (CSR cell lists)."""

    p_kind: np.ndarray  # int8 (P,)
    p_zlo: np.ndarray  # f8
    p_zhi: np.ndarray
    p_vis: np.ndarray  # LiDAR visibility in [0, 1]
    p_mat: np.ndarray  # int32 index into the scene's material list
    p_solid: np.ndarray  # int32 index of the solid in its scene
    p_cx: np.ndarray  # circle centre / radius (for a polygon: its bounding circle)
    p_cy: np.ndarray
    p_r: np.ndarray
    p_h0: np.ndarray  # int32 half-plane range [h0, h1) of a polygon
    p_h1: np.ndarray
    hp_nx: np.ndarray  # outward normal, inside is n·p <= d; edge k runs from vertex k (v_x, v_y)
    hp_ny: np.ndarray
    hp_d: np.ndarray
    v_x: np.ndarray
    v_y: np.ndarray
    g_x0: np.ndarray  # per scene: grid origin, cell size, dims, offset of its first cell
    g_y0: np.ndarray
    g_cs: np.ndarray
    g_nx: np.ndarray  # int64
    g_ny: np.ndarray
    g_off: np.ndarray
    g_ground: np.ndarray  # ground z per scene
    g_ceil: np.ndarray  # ceiling z per scene (nan: none)
    g_zmax: np.ndarray  # highest solid top per scene: a rising ray above it can hit nothing more
    cell_ptr: np.ndarray  # int64 (total_cells + 1,)
    cell_items: np.ndarray  # int32


class PackedScenes:
    """Packed arrays for a list of scenes, with the per-scene material tables kept for rendering."""

    def __init__(self, scenes, cell_size: float | None = None) -> None:
        self.scenes = list(scenes)
        self.arrays = _pack(self.scenes, cell_size)
        self.material_names = [list(s.materials) for s in self.scenes]
        self.has_partial = bool(np.any(self.arrays.p_vis < 1.0))  # glass-like surfaces need random draws
        self.material_colors = [
            np.array([m.color for m in s.materials.values()], dtype=np.float64) for s in self.scenes
        ]

    @property
    def n_primitives(self) -> int:
        return int(self.arrays.p_kind.shape[0])


_cache: dict[int, tuple[int, PackedScenes]] = {}


def packed_for(scene) -> PackedScenes:
    """A cached single-scene packing, rebuilt when the scene has been changed since."""
    key = id(scene)
    hit = _cache.get(key)
    if hit is not None and hit[0] == scene._version and hit[1].scenes[0] is scene:
        return hit[1]
    ps = PackedScenes([scene])
    _cache[key] = (scene._version, ps)
    if len(_cache) > 64:
        _cache.pop(next(iter(_cache)))
    return ps


def _auto_cell(scene, n: int) -> float:
    w, h = scene.size
    cs = math.sqrt(max(w * h, 1e-6) / max(n, 1)) * 0.8
    cs = min(max(cs, 0.25), 4.0)
    while (w / cs) * (h / cs) > 2_000_000:
        cs *= 1.5
    return cs


def _pack(scenes, cell_size) -> Packed:
    kinds, zlo, zhi, vis, mat, sid = [], [], [], [], [], []
    cx, cy, cr, h0, h1 = [], [], [], [], []
    hnx, hny, hd, vx, vy = [], [], [], [], []
    gx0, gy0, gcs, gnx, gny, goff, gground, gceil, gzmax = [], [], [], [], [], [], [], [], []
    ptr_parts, item_parts = [], []
    n_h = 0
    n_cells = 0
    n_items = 0
    for scene in scenes:
        first = len(kinds)
        mat_index = {name: i for i, name in enumerate(scene.materials)}
        boxes = []
        for i, s in enumerate(scene.solids):
            kinds.append(KIND_CIRCLE if s.kind == "circle" else KIND_POLYGON)
            zlo.append(s.z_min)
            zhi.append(s.z_max)
            vis.append(scene.materials[s.material].lidar_visibility)
            mat.append(mat_index[s.material])
            sid.append(i)
            if s.kind == "circle":
                cx.append(s.center[0])
                cy.append(s.center[1])
                cr.append(s.radius)
                h0.append(n_h)
                h1.append(n_h)
            else:
                n, d = s.halfplanes()
                centre = s.vertices.mean(axis=0)
                cx.append(float(centre[0]))
                cy.append(float(centre[1]))
                cr.append(float(np.max(np.hypot(*(s.vertices - centre).T))) * (1 + 1e-9) + 1e-9)
                h0.append(n_h)
                n_h += n.shape[0]
                h1.append(n_h)
                hnx.extend(n[:, 0])
                hny.extend(n[:, 1])
                hd.extend(d)
                vx.extend(s.vertices[:, 0])
                vy.extend(s.vertices[:, 1])
            boxes.append(s.aabb())
        boxes = np.array(boxes, dtype=float).reshape(-1, 4)
        bx0, by0, bx1, by1 = scene.bounds
        if len(boxes):
            bx0, by0 = min(bx0, boxes[:, 0].min()), min(by0, boxes[:, 1].min())
            bx1, by1 = max(bx1, boxes[:, 2].max()), max(by1, boxes[:, 3].max())
        cs = float(cell_size) if cell_size else _auto_cell(scene, len(scene.solids))
        nx = max(1, int(math.ceil((bx1 - bx0) / cs)))
        ny = max(1, int(math.ceil((by1 - by0) / cs)))
        counts, items = _bin_boxes(boxes, bx0, by0, cs, nx, ny, first)
        ptr = np.concatenate([[0], np.cumsum(counts)]) + n_items
        ptr_parts.append(ptr[:-1] if True else ptr)
        item_parts.append(items)
        n_items += items.shape[0]
        gx0.append(bx0)
        gy0.append(by0)
        gcs.append(cs)
        gnx.append(nx)
        gny.append(ny)
        goff.append(n_cells)
        n_cells += nx * ny
        gground.append(scene.ground_z)
        gceil.append(np.nan if scene.ceiling_z is None else scene.ceiling_z)
        gzmax.append(max((so.z_max for so in scene.solids), default=scene.ground_z))
    cell_ptr = np.concatenate(ptr_parts + [np.array([n_items])]).astype(np.int64)
    f = lambda a: np.asarray(a, dtype=np.float64)  # noqa: E731
    i32 = lambda a: np.asarray(a, dtype=np.int32)  # noqa: E731
    i64 = lambda a: np.asarray(a, dtype=np.int64)  # noqa: E731
    return Packed(
        np.asarray(kinds, dtype=np.int8),
        f(zlo),
        f(zhi),
        f(vis),
        i32(mat),
        i32(sid),
        f(cx),
        f(cy),
        f(cr),
        i32(h0),
        i32(h1),
        f(hnx),
        f(hny),
        f(hd),
        f(vx),
        f(vy),
        f(gx0),
        f(gy0),
        f(gcs),
        i64(gnx),
        i64(gny),
        i64(goff),
        f(gground),
        f(gceil),
        f(gzmax),
        cell_ptr,
        np.concatenate(item_parts).astype(np.int32) if item_parts else np.zeros(0, np.int32),
    )


def _bin_boxes(boxes, x0, y0, cs, nx, ny, first):
    if boxes.shape[0] == 0:
        return np.zeros(nx * ny, np.int64), np.zeros(0, np.int32)
    ix0 = np.clip(np.floor((boxes[:, 0] - x0) / cs).astype(np.int64), 0, nx - 1)
    iy0 = np.clip(np.floor((boxes[:, 1] - y0) / cs).astype(np.int64), 0, ny - 1)
    ix1 = np.clip(np.floor((boxes[:, 2] - x0) / cs).astype(np.int64), 0, nx - 1)
    iy1 = np.clip(np.floor((boxes[:, 3] - y0) / cs).astype(np.int64), 0, ny - 1)
    return _bin_kernel(ix0, iy0, ix1, iy1, nx, ny, first)


@nb.njit(cache=True)
def _bin_kernel(ix0, iy0, ix1, iy1, nx, ny, first):
    counts = np.zeros(nx * ny, np.int64)
    for p in range(ix0.shape[0]):
        for iy in range(iy0[p], iy1[p] + 1):
            for ix in range(ix0[p], ix1[p] + 1):
                counts[iy * nx + ix] += 1
    starts = np.zeros(nx * ny + 1, np.int64)
    for c in range(nx * ny):
        starts[c + 1] = starts[c] + counts[c]
    items = np.empty(starts[-1], np.int32)
    fill = starts[:-1].copy()
    for p in range(ix0.shape[0]):
        for iy in range(iy0[p], iy1[p] + 1):
            for ix in range(ix0[p], ix1[p] + 1):
                c = iy * nx + ix
                items[fill[c]] = first + p
                fill[c] += 1
    return counts, items


# --------------------------------------------------------------------------------------------
# kernels
# --------------------------------------------------------------------------------------------
# One function does a whole chunk of rays with the primitive tests written inline: numba passes
# arrays between jitted functions by value, and a call per ray or per primitive costs more than
# the geometry itself.
@nb.njit(cache=True, _nrt=False)
def _cast_chunk(
    p_kind,
    p_zlo,
    p_zhi,
    p_vis,
    p_cx,
    p_cy,
    p_r,
    p_h0,
    p_h1,
    hp_nx,
    hp_ny,
    hp_d,
    g_x0,
    g_y0,
    g_cs,
    g_nx,
    g_ny,
    g_off,
    g_ground,
    g_ceil,
    g_zmax,
    cell_ptr,
    cell_items,
    scene_ids,
    origins,
    caz,
    saz,
    tzs,
    smaxs,
    urand,
    has_u,
    out_s,
    out_p,
    out_f,
    k0,
    k1,
):
    nb_rays = caz.shape[0]
    last_i = -1
    cyaw = 1.0
    syaw = 0.0
    i = k0 // nb_rays
    j = k0 - i * nb_rays - 1
    for _k in range(k0, k1):
        j += 1
        if j == nb_rays:
            j = 0
            i += 1
        s = scene_ids[i]
        ox = origins[i, 0]
        oy = origins[i, 1]
        oz = origins[i, 2]
        if i != last_i:
            cyaw = math.cos(origins[i, 3])
            syaw = math.sin(origins[i, 3])
            last_i = i
        ux = cyaw * caz[j] - syaw * saz[j]
        uy = syaw * caz[j] + cyaw * saz[j]
        tz = tzs[j]
        urnd = urand[i, j] if has_u else 0.0
        best = np.inf
        best_p = -1
        best_f = FACE_NONE
        lim = smaxs[j]
        if tz < 0.0:
            sg = (oz - g_ground[s]) / (-tz)
            if sg <= lim:
                lim = sg
                best = sg
                best_f = FACE_GROUND
        elif tz > 0.0:
            if not math.isnan(g_ceil[s]):
                sc = (g_ceil[s] - oz) / tz
                if sc <= lim:
                    lim = sc
                    best = sc
                    best_f = FACE_CEILING
            if oz < g_zmax[s]:
                lim = min(lim, (g_zmax[s] - oz) / tz)  # above the highest top nothing can be hit
            elif best_f == FACE_NONE:
                lim = -1.0
        x0 = g_x0[s]
        y0 = g_y0[s]
        cs = g_cs[s]
        nx = g_nx[s]
        ny = g_ny[s]
        off = g_off[s]
        # clip the ray to the grid rectangle
        t0 = 0.0
        t1 = lim
        inside = True
        iux = 1.0 / ux if ux != 0.0 else 0.0
        iuy = 1.0 / uy if uy != 0.0 else 0.0
        if ux == 0.0:
            if ox < x0 or ox > x0 + nx * cs:
                inside = False
        else:
            ta = (x0 - ox) * iux
            tb = (x0 + nx * cs - ox) * iux
            if ta > tb:
                ta, tb = tb, ta
            t0 = max(t0, ta)
            t1 = min(t1, tb)
        if uy == 0.0:
            if oy < y0 or oy > y0 + ny * cs:
                inside = False
        else:
            ta = (y0 - oy) * iuy
            tb = (y0 + ny * cs - oy) * iuy
            if ta > tb:
                ta, tb = tb, ta
            t0 = max(t0, ta)
            t1 = min(t1, tb)
        if inside and t0 <= t1:
            ics = 1.0 / cs
            ix = min(max(int((ox + ux * t0 - x0) * ics), 0), nx - 1)
            iy = min(max(int((oy + uy * t0 - y0) * ics), 0), ny - 1)
            if ux > 0.0:
                stepx = 1
                tnx = (x0 + (ix + 1) * cs - ox) * iux
                tdx = cs * iux
            elif ux < 0.0:
                stepx = -1
                tnx = (x0 + ix * cs - ox) * iux
                tdx = -cs * iux
            else:
                stepx = 0
                tnx = np.inf
                tdx = np.inf
            if uy > 0.0:
                stepy = 1
                tny = (y0 + (iy + 1) * cs - oy) * iuy
                tdy = cs * iuy
            elif uy < 0.0:
                stepy = -1
                tny = (y0 + iy * cs - oy) * iuy
                tdy = -cs * iuy
            else:
                stepy = 0
                tny = np.inf
                tdy = np.inf
            while True:
                c = off + iy * nx + ix
                for kk in range(cell_ptr[c], cell_ptr[c + 1]):
                    p = cell_items[kk]
                    vis = p_vis[p]
                    if vis < 1.0 and urnd >= vis:
                        continue
                    # --- ray vs convex prism p: bounding circle, footprint interval [t_in, t_out], z interval
                    dx = ox - p_cx[p]
                    dy = oy - p_cy[p]
                    b = dx * ux + dy * uy
                    disc = b * b - (dx * dx + dy * dy - p_r[p] * p_r[p])
                    if disc < 0.0:
                        continue
                    sq = math.sqrt(disc)
                    if -b - sq > best or -b + sq < 0.0:
                        continue
                    face = FACE_NONE
                    if p_kind[p] == KIND_CIRCLE:
                        t_in = -b - sq
                        t_out = -b + sq
                        face = FACE_CIRCLE
                    else:
                        # entering/leaving parameters kept as fractions num/den (no division per edge)
                        n_in = -1.0
                        d_in = 0.0  # t_in = -inf
                        n_out = 1.0
                        d_out = 0.0  # t_out = +inf
                        miss = False
                        for h in range(p_h0[p], p_h1[p]):
                            den = hp_nx[h] * ux + hp_ny[h] * uy
                            num = hp_d[h] - (hp_nx[h] * ox + hp_ny[h] * oy)
                            if den == 0.0:
                                if num < 0.0:
                                    miss = True
                                    break
                            elif den < 0.0:
                                # t = num / den > n_in / d_in  (both dens < 0, or t_in still -inf)
                                if d_in == 0.0 or num * d_in > n_in * den:
                                    n_in = num
                                    d_in = den
                                    face = h
                            elif d_out == 0.0 or num * d_out < n_out * den:
                                n_out = num
                                d_out = den
                        if miss:
                            continue
                        t_in = n_in / d_in if d_in != 0.0 else -1e300
                        t_out = n_out / d_out if d_out != 0.0 else 1e300
                        if t_in > t_out:
                            continue
                    zlo = p_zlo[p]
                    zhi = p_zhi[p]
                    if tz == 0.0:
                        if oz < zlo or oz > zhi:
                            continue
                        z_in = -1e300
                        z_out = 1e300
                        zface = FACE_NONE
                    elif tz > 0.0:
                        z_in = (zlo - oz) / tz
                        z_out = (zhi - oz) / tz
                        zface = FACE_BOTTOM
                    else:
                        z_in = (zhi - oz) / tz
                        z_out = (zlo - oz) / tz
                        zface = FACE_TOP
                    enter = t_in
                    if z_in > enter:
                        enter = z_in
                        face = zface
                    ex = t_out if t_out < z_out else z_out
                    if enter < 0.0:
                        enter = 0.0
                    if enter <= ex and enter < best and enter <= lim:
                        best = enter
                        best_p = p
                        best_f = face
                t_exit = tnx if tnx < tny else tny
                if best <= t_exit or t_exit > t1:
                    break
                if tnx < tny:
                    ix += stepx
                    if ix < 0 or ix >= nx:
                        break
                    tnx += tdx
                else:
                    iy += stepy
                    if iy < 0 or iy >= ny:
                        break
                    tny += tdy
        out_s[i, j] = best
        out_p[i, j] = best_p
        out_f[i, j] = best_f


CHUNK = 256


@nb.njit(cache=True, _nrt=False)
def _cast_serial(A, scene_ids, origins, caz, saz, tz, smax, urand, out_s, out_p, out_f):
    n = origins.shape[0] * caz.shape[0]
    _cast_chunk(
        A.p_kind,
        A.p_zlo,
        A.p_zhi,
        A.p_vis,
        A.p_cx,
        A.p_cy,
        A.p_r,
        A.p_h0,
        A.p_h1,
        A.hp_nx,
        A.hp_ny,
        A.hp_d,
        A.g_x0,
        A.g_y0,
        A.g_cs,
        A.g_nx,
        A.g_ny,
        A.g_off,
        A.g_ground,
        A.g_ceil,
        A.g_zmax,
        A.cell_ptr,
        A.cell_items,
        scene_ids,
        origins,
        caz,
        saz,
        tz,
        smax,
        urand,
        urand.shape[0] > 0,
        out_s,
        out_p,
        out_f,
        0,
        n,
    )


@nb.njit(cache=True, parallel=True, _nrt=False)
def _cast_parallel(A, scene_ids, origins, caz, saz, tz, smax, urand, out_s, out_p, out_f):
    n = origins.shape[0] * caz.shape[0]
    n_chunks = (n + CHUNK - 1) // CHUNK
    for c in nb.prange(n_chunks):
        _cast_chunk(
            A.p_kind,
            A.p_zlo,
            A.p_zhi,
            A.p_vis,
            A.p_cx,
            A.p_cy,
            A.p_r,
            A.p_h0,
            A.p_h1,
            A.hp_nx,
            A.hp_ny,
            A.hp_d,
            A.g_x0,
            A.g_y0,
            A.g_cs,
            A.g_nx,
            A.g_ny,
            A.g_off,
            A.g_ground,
            A.g_ceil,
            A.g_zmax,
            A.cell_ptr,
            A.cell_items,
            scene_ids,
            origins,
            caz,
            saz,
            tz,
            smax,
            urand,
            urand.shape[0] > 0,
            out_s,
            out_p,
            out_f,
            c * CHUNK,
            min(n, (c + 1) * CHUNK),
        )


class RayFan:
    """A fixed bundle of B rays in a sensor frame, precomputed once: azimuth cos/sin, tan(elevation), limits."""

    def __init__(self, az, tz, smax) -> None:
        az = np.ascontiguousarray(az, dtype=np.float64).ravel()
        self.az = az
        self.caz = np.cos(az)
        self.saz = np.sin(az)
        self.tz = np.ascontiguousarray(np.broadcast_to(tz, az.shape), dtype=np.float64)
        self.smax = np.ascontiguousarray(np.broadcast_to(smax, az.shape), dtype=np.float64)
        # every ray in one horizontal direction (a 3D LiDAR's column): cast_fan walks the grid once per origin
        same = len(az) > 1 and (self.caz == self.caz[0]).all() and (self.saz == self.saz[0]).all()
        self.shared_direction = bool(same)

    def __len__(self) -> int:
        return self.az.shape[0]


def cast_fan(packed, scene_ids, origins, fan: RayFan, urand=None, parallel: bool | None = None, out=None,
             columns: bool | None = None):
    """Cast ``fan`` from each of S origins (S, 4) [x, y, z, yaw]; see :func:`cast_rays`. A fan whose rays share
    one direction goes through :mod:`lidarnav.sensors.raycast_columns` (one grid walk per origin, the same
    results); ``columns=False`` forces the per-ray kernel."""
    A = packed.arrays if isinstance(packed, PackedScenes) else packed
    if origins.dtype != np.float64 or origins.ndim != 2 or not origins.flags.c_contiguous:
        origins = np.ascontiguousarray(origins, dtype=np.float64).reshape(-1, 4)
    S, B = origins.shape[0], len(fan)
    if isinstance(scene_ids, np.ndarray) and scene_ids.dtype == np.int64 and scene_ids.shape == (S,):
        sids = scene_ids
    elif isinstance(scene_ids, int | np.integer):
        sids = _SID0 if (S == 1 and scene_ids == 0) else np.full(S, scene_ids, dtype=np.int64)
    else:
        sids = np.ascontiguousarray(np.broadcast_to(scene_ids, (S,)), dtype=np.int64)
    if out is None:
        out = (np.empty((S, B)), np.empty((S, B), np.int32), np.empty((S, B), np.int32))
    if fan.shared_direction and columns is not False:
        from lidarnav.sensors.raycast_columns import cast_columns

        cast_columns(A, sids, origins, fan, _NO_RAND if urand is None else urand, out)
        return out
    if parallel is None:
        parallel = S * B >= PARALLEL_MIN_RAYS
    fn = _cast_parallel if parallel else _cast_serial
    fn(A, sids, origins, fan.caz, fan.saz, fan.tz, fan.smax, _NO_RAND if urand is None else urand, *out)
    return out


_SID0 = np.zeros(1, dtype=np.int64)


def cast_rays(packed, scene_ids, origins, az, tz, smax, urand=None, parallel: bool | None = None):
    """Cast a fan of B rays from each of S origins.

    origins: (S, 4) [x, y, z, yaw] in the world frame; az (B,) ray azimuths relative to yaw;
    tz (B,) tan(elevation); smax (B,) horizontal travel limits; urand (S, B) uniforms in [0, 1)
    deciding which partly-visible surfaces (glass) return (None: all surfaces are seen).
    Returns s (S, B) horizontal hit distances (inf: none), prim (S, B), face (S, B).
    """
    return cast_fan(
        packed, scene_ids, np.asarray(origins, dtype=np.float64).reshape(-1, 4), RayFan(az, tz, smax), urand, parallel
    )


_NO_RAND = np.zeros((0, 0))


# --------------------------------------------------------------------------------------------
# footprint queries (collision, clearance)
# --------------------------------------------------------------------------------------------
@nb.njit(cache=True, _nrt=False)
def _point_prim_dist(A, p, x, y):
    """Distance from (x, y) to the footprint of prim p (0 inside)."""
    if A.p_kind[p] == KIND_CIRCLE:
        d = math.hypot(x - A.p_cx[p], y - A.p_cy[p]) - A.p_r[p]
        return d if d > 0.0 else 0.0
    h0 = A.p_h0[p]
    h1 = A.p_h1[p]
    inside = True
    for h in range(h0, h1):
        if A.hp_nx[h] * x + A.hp_ny[h] * y > A.hp_d[h]:
            inside = False
            break
    if inside:
        return 0.0
    best = np.inf
    for h in range(h0, h1):
        ax = A.v_x[h]
        ay = A.v_y[h]
        hn = h + 1 if h + 1 < h1 else h0
        bx = A.v_x[hn]
        by = A.v_y[hn]
        ex = bx - ax
        ey = by - ay
        ll = ex * ex + ey * ey
        t = ((x - ax) * ex + (y - ay) * ey) / ll if ll > 0 else 0.0
        t = min(max(t, 0.0), 1.0)
        d = math.hypot(x - ax - t * ex, y - ay - t * ey)
        if d < best:
            best = d
    return best


@nb.njit(cache=True, _nrt=False)
def _rect_prim_overlap(A, p, x, y, c, s, hl, hw, margin):
    """Separating-axis test: oriented rectangle (centre x, y, axes (c, s), half sizes hl, hw)
    grown by margin vs prim p. True when they overlap."""
    if A.p_kind[p] == KIND_CIRCLE:
        dx = A.p_cx[p] - x
        dy = A.p_cy[p] - y
        lx = c * dx + s * dy
        ly = -s * dx + c * dy
        qx = max(abs(lx) - hl, 0.0)
        qy = max(abs(ly) - hw, 0.0)
        r = A.p_r[p] + margin
        return qx * qx + qy * qy < r * r
    hl = hl + margin
    hw = hw + margin
    # polygon's axes
    for h in range(A.p_h0[p], A.p_h1[p]):
        nx = A.hp_nx[h]
        ny = A.hp_ny[h]
        ext = hl * abs(nx * c + ny * s) + hw * abs(-nx * s + ny * c)
        if nx * x + ny * y - ext >= A.hp_d[h]:
            return False
    # rectangle's axes
    for axis in range(2):
        ax = c if axis == 0 else -s
        ay = s if axis == 0 else c
        half = hl if axis == 0 else hw
        cproj = ax * x + ay * y
        lo = 1e300
        hi = -1e300
        for h in range(A.p_h0[p], A.p_h1[p]):
            v = ax * A.v_x[h] + ay * A.v_y[h]
            lo = min(lo, v)
            hi = max(hi, v)
        if lo >= cproj + half or hi <= cproj - half:
            return False
    return True


@nb.njit(cache=True, _nrt=False)
def footprint_hit(A, s, x, y, yaw, kind, radius, hl, hw, zlo, zhi, margin):
    """First primitive that a footprint touches within the height band [zlo, zhi], or -1.

    kind 0: circle of ``radius``; kind 1: rectangle with half length hl (along yaw), half width hw.
    ``margin`` grows the footprint (a safety distance)."""
    # the rectangle is grown by margin on both axes, so its corners reach hypot(hl + m, hw + m)
    reach = radius + margin if kind == 0 else math.hypot(hl + margin, hw + margin)
    cs = A.g_cs[s]
    nx = A.g_nx[s]
    ny = A.g_ny[s]
    ix0 = max(int(math.floor((x - reach - A.g_x0[s]) / cs)), 0)
    ix1 = min(int(math.floor((x + reach - A.g_x0[s]) / cs)), nx - 1)
    iy0 = max(int(math.floor((y - reach - A.g_y0[s]) / cs)), 0)
    iy1 = min(int(math.floor((y + reach - A.g_y0[s]) / cs)), ny - 1)
    c = math.cos(yaw)
    sn = math.sin(yaw)
    for iy in range(iy0, iy1 + 1):
        for ix in range(ix0, ix1 + 1):
            cell = A.g_off[s] + iy * nx + ix
            for k in range(A.cell_ptr[cell], A.cell_ptr[cell + 1]):
                p = A.cell_items[k]
                if A.p_zlo[p] > zhi or A.p_zhi[p] < zlo:
                    continue
                if kind == 0:
                    if _point_prim_dist(A, p, x, y) < radius + margin:
                        return p
                elif _rect_prim_overlap(A, p, x, y, c, sn, hl, hw, margin):
                    return p
    return -1


@nb.njit(cache=True, _nrt=False)
def clearance(A, s, x, y, zlo, zhi, search):
    """Distance from (x, y) to the nearest footprint in band [zlo, zhi] within ``search`` m (else search)."""
    cs = A.g_cs[s]
    nx = A.g_nx[s]
    ny = A.g_ny[s]
    ix0 = max(int(math.floor((x - search - A.g_x0[s]) / cs)), 0)
    ix1 = min(int(math.floor((x + search - A.g_x0[s]) / cs)), nx - 1)
    iy0 = max(int(math.floor((y - search - A.g_y0[s]) / cs)), 0)
    iy1 = min(int(math.floor((y + search - A.g_y0[s]) / cs)), ny - 1)
    best = search
    for iy in range(iy0, iy1 + 1):
        for ix in range(ix0, ix1 + 1):
            cell = A.g_off[s] + iy * nx + ix
            for k in range(A.cell_ptr[cell], A.cell_ptr[cell + 1]):
                p = A.cell_items[k]
                if A.p_zlo[p] > zhi or A.p_zhi[p] < zlo:
                    continue
                d = _point_prim_dist(A, p, x, y)
                if d < best:
                    best = d
    return best
