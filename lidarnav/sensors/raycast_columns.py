"""Column casting: all rays of a fan that share one horizontal direction, in one grid walk.

A 3D LiDAR's fan is a column — its 16 rings share the azimuth and differ only in elevation — cast from one origin
per column (:meth:`lidarnav.sensors.lidar.Lidar3D.origins`). In a 2.5D scene those rays cross the same grid cells
and meet the same primitives' footprints; only the height test differs. :func:`cast_columns` walks the cells once
per column and tests each primitive's footprint once, then every ring's height interval — the per-ray kernel of
:mod:`lidarnav.sensors.raycast` repeats both per ring. Every ring keeps its own best hit, limit (ground, ceiling,
the scene's top), random visibility draw and the per-ray kernel's exact stopping rule (a ring stops being updated
after the cell where the per-ray walk would have stopped), so the results are the per-ray kernel's bit for bit
(``tests/test_raycast_columns.py``); :func:`lidarnav.sensors.raycast.cast_fan` takes this path for fans whose rays
all share one direction.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from lidarnav.sensors.raycast import (
    FACE_BOTTOM,
    FACE_CEILING,
    FACE_CIRCLE,
    FACE_GROUND,
    FACE_NONE,
    FACE_TOP,
    KIND_CIRCLE,
)

__all__ = ["cast_columns"]

COLUMN_CHUNK = 32


@nb.njit(cache=True)
def _columns_chunk(p_kind, p_zlo, p_zhi, p_vis, p_cx, p_cy, p_r, p_h0, p_h1, hp_nx, hp_ny, hp_d, g_x0, g_y0,
                   g_cs, g_nx, g_ny, g_off, g_ground, g_ceil, g_zmax, cell_ptr, cell_items, scene_ids, origins, caz0,
                   saz0, tzs, smaxs, urand, has_u, out_s, out_p, out_f, i0, i1):  # fmt: skip
    B = tzs.shape[0]
    best = np.empty(B)
    best_p = np.empty(B, np.int32)
    best_f = np.empty(B, np.int32)
    lim = np.empty(B)
    t1 = np.empty(B)
    live = np.zeros(B, np.bool_)
    for i in range(i0, i1):
        s = scene_ids[i]
        ox = origins[i, 0]
        oy = origins[i, 1]
        oz = origins[i, 2]
        cyaw = math.cos(origins[i, 3])
        syaw = math.sin(origins[i, 3])
        ux = cyaw * caz0 - syaw * saz0
        uy = syaw * caz0 + cyaw * saz0
        for j in range(B):
            tz = tzs[j]
            best[j] = np.inf
            best_p[j] = -1
            best_f[j] = FACE_NONE
            lm = smaxs[j]
            if tz < 0.0:
                sg = (oz - g_ground[s]) / (-tz)
                if sg <= lm:
                    lm = sg
                    best[j] = sg
                    best_f[j] = FACE_GROUND
            elif tz > 0.0:
                if not math.isnan(g_ceil[s]):
                    sc = (g_ceil[s] - oz) / tz
                    if sc <= lm:
                        lm = sc
                        best[j] = sc
                        best_f[j] = FACE_CEILING
                if oz < g_zmax[s]:
                    lm = min(lm, (g_zmax[s] - oz) / tz)
                elif best_f[j] == FACE_NONE:
                    lm = -1.0
            lim[j] = lm
        x0 = g_x0[s]
        y0 = g_y0[s]
        cs = g_cs[s]
        nx = g_nx[s]
        ny = g_ny[s]
        off = g_off[s]
        t0 = 0.0
        tb_box = np.inf  # the grid rectangle's exit, shared by the rings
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
            tb_box = min(tb_box, tb)
        if uy == 0.0:
            if oy < y0 or oy > y0 + ny * cs:
                inside = False
        else:
            ta = (y0 - oy) * iuy
            tb = (y0 + ny * cs - oy) * iuy
            if ta > tb:
                ta, tb = tb, ta
            t0 = max(t0, ta)
            tb_box = min(tb_box, tb)
        n_live = 0
        for j in range(B):
            # the per-ray kernel's t1 = min(min(lim, tb_x), tb_y): min is exact, so the order does not matter
            t1[j] = min(lim[j], tb_box)
            live[j] = inside and t0 <= t1[j]
            if live[j]:
                n_live += 1
        if n_live > 0:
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
                    dx = ox - p_cx[p]
                    dy = oy - p_cy[p]
                    b = dx * ux + dy * uy
                    disc = b * b - (dx * dx + dy * dy - p_r[p] * p_r[p])
                    if disc < 0.0:
                        continue
                    sq = math.sqrt(disc)
                    if -b + sq < 0.0:
                        continue
                    footprint = False  # the footprint interval, computed once, when a ring first needs it
                    fp_miss = False
                    t_in = 0.0
                    t_out = 0.0
                    face0 = FACE_NONE
                    for j in range(B):
                        if not live[j]:
                            continue
                        if vis < 1.0 and (urand[i, j] if has_u else 0.0) >= vis:
                            continue
                        if -b - sq > best[j]:
                            continue
                        if not footprint:
                            footprint = True
                            if p_kind[p] == KIND_CIRCLE:
                                t_in = -b - sq
                                t_out = -b + sq
                                face0 = FACE_CIRCLE
                            else:
                                n_in = -1.0
                                d_in = 0.0
                                n_out = 1.0
                                d_out = 0.0
                                for h in range(p_h0[p], p_h1[p]):
                                    den = hp_nx[h] * ux + hp_ny[h] * uy
                                    num = hp_d[h] - (hp_nx[h] * ox + hp_ny[h] * oy)
                                    if den == 0.0:
                                        if num < 0.0:
                                            fp_miss = True
                                            break
                                    elif den < 0.0:
                                        if d_in == 0.0 or num * d_in > n_in * den:
                                            n_in = num
                                            d_in = den
                                            face0 = h
                                    elif d_out == 0.0 or num * d_out < n_out * den:
                                        n_out = num
                                        d_out = den
                                if not fp_miss:
                                    t_in = n_in / d_in if d_in != 0.0 else -1e300
                                    t_out = n_out / d_out if d_out != 0.0 else 1e300
                                    if t_in > t_out:
                                        fp_miss = True
                        if fp_miss:
                            break  # no ring meets this footprint
                        tz = tzs[j]
                        zlo = p_zlo[p]
                        zhi = p_zhi[p]
                        face = face0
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
                        if enter <= ex and enter < best[j] and enter <= lim[j]:
                            best[j] = enter
                            best_p[j] = p
                            best_f[j] = face
                t_exit = tnx if tnx < tny else tny
                for j in range(B):
                    if live[j] and (best[j] <= t_exit or t_exit > t1[j]):
                        live[j] = False
                        n_live -= 1
                if n_live == 0:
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
        for j in range(B):
            out_s[i, j] = best[j]
            out_p[i, j] = best_p[j]
            out_f[i, j] = best_f[j]


@nb.njit(cache=True, parallel=True)
def _columns_parallel(A, scene_ids, origins, caz0, saz0, tzs, smaxs, urand, has_u, out_s, out_p, out_f):
    S = origins.shape[0]
    n_chunks = (S + COLUMN_CHUNK - 1) // COLUMN_CHUNK
    for c in nb.prange(n_chunks):
        _columns_chunk(A.p_kind, A.p_zlo, A.p_zhi, A.p_vis, A.p_cx, A.p_cy, A.p_r, A.p_h0, A.p_h1, A.hp_nx, A.hp_ny,
                       A.hp_d, A.g_x0, A.g_y0, A.g_cs, A.g_nx, A.g_ny, A.g_off, A.g_ground, A.g_ceil, A.g_zmax,
                       A.cell_ptr, A.cell_items, scene_ids, origins, caz0, saz0, tzs, smaxs, urand, has_u, out_s,
                       out_p, out_f, c * COLUMN_CHUNK, min(S, (c + 1) * COLUMN_CHUNK))  # fmt: skip


def cast_columns(A, scene_ids, origins, fan, urand, out) -> None:
    """Fill ``out`` = (s, primitive, face), each (S, B), for a ``fan`` whose B rays share one direction, from the
    S ``origins``; the arguments as :func:`lidarnav.sensors.raycast.cast_fan` passes them."""
    has_u = urand.shape[0] > 0
    _columns_parallel(A, scene_ids, origins, float(fan.caz[0]), float(fan.saz[0]), fan.tz, fan.smax,
                      urand, has_u, *out)  # fmt: skip
