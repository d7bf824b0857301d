"""Fast top-down frames (PIL, no matplotlib) for Gymnasium ``render()`` and GIFs."""

from __future__ import annotations

import math

import numpy as np
from PIL import Image, ImageDraw

_cache: dict[int, tuple[int, np.ndarray, float, tuple[float, float]]] = {}


def _base_image(scene, max_px: int = 480):
    w, h = scene.size
    res = max(w, h) / max_px
    key = id(scene)
    hit = _cache.get(key)
    if hit is not None and hit[0] == scene._version:
        return hit[1], hit[2], hit[3]
    grid = scene.occupancy_grid(res, (scene.ground_z + 0.02, scene.ground_z + 2.0))
    img = np.full(grid.data.shape + (3,), 245, np.uint8)
    img[grid.data] = (60, 60, 70)
    img = img[::-1].copy()  # row 0 at the top
    _cache[key] = (scene._version, img, res, grid.origin)
    return img, res, grid.origin


def render_episode_frame(sim, scan=None) -> np.ndarray:
    """(H, W, 3) uint8: map, trajectory, goal, robot footprint and heading, optional 2D scan."""
    base, res, (x0, y0) = _base_image(sim.scene)
    H = base.shape[0]
    im = Image.fromarray(base)
    d = ImageDraw.Draw(im)

    def px(x, y):
        return ((x - x0) / res, H - (y - y0) / res)

    tr = sim.trajectory
    if tr.shape[0] > 1:
        d.line([px(x, y) for x, y in tr[:, 1:3]], fill=(40, 120, 220), width=2)
    if sim.goal is not None:
        gx, gy = px(*sim.goal)
        rr = sim.goal_tolerance / res
        d.ellipse([gx - rr, gy - rr, gx + rr, gy + rr], outline=(20, 170, 60), width=2)
    st = sim.state
    if scan is not None:
        pts = scan.points()
        if len(pts):
            m = sim.sensors.get("scan").mount if "scan" in sim.sensors else None
            mx, my, myaw = (m.x, m.y, m.yaw) if m is not None else (0.0, 0.0, 0.0)
            c, s = math.cos(st.theta), math.sin(st.theta)
            lx = mx + math.cos(myaw) * pts[:, 0] - math.sin(myaw) * pts[:, 1]
            ly = my + math.sin(myaw) * pts[:, 0] + math.cos(myaw) * pts[:, 1]
            wx, wy = st.x + c * lx - s * ly, st.y + s * lx + c * ly
            for x, y in zip(wx, wy, strict=True):
                u, v = px(x, y)
                d.point((u, v), fill=(230, 40, 40))
    r = sim.robot.bounding_radius / res
    cx, cy = px(st.x, st.y)
    d.ellipse([cx - r, cy - r, cx + r, cy + r], outline=(200, 30, 30), width=2)
    d.line(
        [(cx, cy), (cx + r * 1.6 * math.cos(st.theta), cy - r * 1.6 * math.sin(st.theta))], fill=(200, 30, 30), width=2
    )
    return np.asarray(im)
