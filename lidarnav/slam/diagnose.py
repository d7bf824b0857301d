"""Self-diagnosis of a 2D SLAM run (:func:`lidarnav.slam.slam2d.run_slam`) that a user can read.

:func:`write_diagnosis` writes into a directory:

- ``closures.json`` — every verified loop-closure candidate, accepted or refused, with its scores (correlative
  score, ICP inlier ratio and mean error, the correction it applies, its chi² against the front end's drift and
  against other closures), the stage that refused it and why; plus the run's diagnosis (counts, edge chi²,
  warnings);
- ``map.png`` — the occupancy map of the optimised poses with the trajectory (red), accepted closures (green,
  a line between the two keyframes and a ring at the newer one; after optimisation a true closure's keyframes
  lie close together) and closures refused after passing the match scores (orange: odometry or pairwise
  consistency, yellow: unconfirmed, magenta: the final residual check).

:func:`closures_summary` is the short form for the ``--json`` line of ``lidarnav slam eval|run``.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from lidarnav.fileio import atomic_write_bytes, atomic_write_text

_COLOURS = {"accepted": (20, 170, 40), "consistency": (240, 140, 0), "odometry": (240, 140, 0),
            "unconfirmed": (250, 200, 0), "final": (200, 0, 200)}


def closures_summary(result, max_listed: int = 200) -> dict:
    """Diagnosis plus the accepted closures and those refused after the match scores (at most ``max_listed``)."""
    listed = [c.to_dict() for c in result.closures if c.status == "accepted" or c.stage not in ("match", "")]
    return {
        "diagnosis": result.diagnosis,
        "closures": listed[:max_listed],
        "closures_left_out": max(0, len(listed) - max_listed),
    }


def write_diagnosis(directory, log, result, resolution: float = 0.1) -> dict:
    """Write ``closures.json`` and ``map.png`` (see the module doc) into ``directory``; returns their paths."""
    from PIL import Image, ImageDraw

    from lidarnav.slam.occupancy import OccupancyConfig, build_map

    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    doc = {
        "log": log.source,
        "scans": len(log.scans),
        "keyframes": int(len(result.keyframes)),
        "diagnosis": result.diagnosis,
        "closures": [c.to_dict() for c in result.closures],
    }
    jpath = atomic_write_text(d / "closures.json", json.dumps(doc, indent=1, allow_nan=False) + "\n")
    grid = build_map(log, result.poses, OccupancyConfig(resolution=resolution), every=2).cropped()
    img = Image.fromarray(grid.image(), mode="L").convert("RGB")
    draw = ImageDraw.Draw(img)
    h = grid.data.shape[0]

    def px(xy):
        c = (np.asarray(xy, float)[..., :2] - grid.origin) / grid.resolution
        return c[..., 0], h - c[..., 1]

    u, v = px(result.poses)
    draw.line(list(zip(u.tolist(), v.tolist(), strict=True)), fill=(220, 30, 30), width=1)
    kfp = result.keyframe_poses
    order = sorted(result.closures, key=lambda c: c.status == "accepted")  # accepted drawn last, on top
    for c in order:
        key = "accepted" if c.status == "accepted" else c.stage
        col = _COLOURS.get(key)
        if col is None or c.kf_from >= len(kfp) or c.kf_to >= len(kfp):
            continue
        (u0, u1), (v0, v1) = px(np.stack([kfp[c.kf_from], kfp[c.kf_to]]))
        draw.line([(float(u0), float(v0)), (float(u1), float(v1))], fill=col, width=2 if key == "accepted" else 1)
        rad = 2 if key == "accepted" else 1
        draw.ellipse([float(u1) - rad, float(v1) - rad, float(u1) + rad, float(v1) + rad], outline=col)
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    ppath = atomic_write_bytes(d / "map.png", buf.getvalue())
    return {"closures_json": str(jpath), "map_png": str(ppath)}
