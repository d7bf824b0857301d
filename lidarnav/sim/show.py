"""``lidarnav world show``: one picture of a world and what the robot's sensors see in it."""

from __future__ import annotations

import io
import math

import numpy as np

from lidarnav.fileio import atomic_write_bytes


def _draw_solids(ax, scene) -> None:
    from matplotlib.patches import Circle, Polygon

    for s in scene.solids:
        col = scene.materials[s.material].color
        alpha = 0.45 if scene.materials[s.material].lidar_visibility < 1 else 0.95
        if s.kind == "circle":
            ax.add_patch(Circle(s.center, s.radius, fc=col, ec="k", lw=0.3, alpha=alpha))
        else:
            ax.add_patch(Polygon(s.vertices, closed=True, fc=col, ec="k", lw=0.3, alpha=alpha))


def render_world(scene, out_png, robot="p3dx", pose=None, seed: int = 0, dpi: int = 110) -> dict:
    """Map with solids (material colours), start/goal, the robot and one 2D scan; one VLP-16 sweep
    seen from above coloured by height; its range image; one camera frame."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Rectangle

    from lidarnav.robot import RobotState, preset
    from lidarnav.sensors import Camera, Lidar2D, Lidar3D, Mount, packed_for

    rc = preset(robot) if isinstance(robot, str) else robot
    if pose is None:
        if scene.start is not None:
            x, y = scene.start.center
            pose = (x, y, scene.start_yaw or 0.0)
        else:
            b = scene.bounds
            pose = (0.5 * (b[0] + b[2]), 0.5 * (b[1] + b[3]), 0.0)
    st = RobotState(*pose)
    packed = packed_for(scene)
    scan = Lidar2D(
        fov=2 * math.pi, n_beams=720, max_range=20.0, mount=Mount(*rc.lidar_mount[:2], 0.3, 0.0), seed=seed
    ).read(packed, 0, st)
    l3 = Lidar3D(seed=seed)
    sweep = l3.read(packed, 0, st)
    img = Camera(seed=seed).read(packed, 0, st)

    fig = plt.figure(figsize=(13, 9))
    gs = fig.add_gridspec(2, 2, height_ratios=[1.4, 1])
    ax = fig.add_subplot(gs[0, 0])
    _draw_solids(ax, scene)
    b = scene.bounds
    for reg, colr, lab in ((scene.start, "tab:blue", "start"), (scene.goal, "tab:green", "goal")):
        if reg is not None:
            ax.add_patch(
                Rectangle(
                    (reg.x_min, reg.y_min),
                    reg.x_max - reg.x_min,
                    reg.y_max - reg.y_min,
                    fc="none",
                    ec=colr,
                    lw=1.5,
                    label=lab,
                )
            )
    pts = scan.points()
    c, s = math.cos(st.theta), math.sin(st.theta)
    mx, my = rc.lidar_mount[0], rc.lidar_mount[1]
    wx = st.x + c * (pts[:, 0] + mx) - s * (pts[:, 1] + my)
    wy = st.y + s * (pts[:, 0] + mx) + c * (pts[:, 1] + my)
    ax.scatter(wx, wy, s=1.5, c="red", label="2D scan (0.3 m)")
    ax.add_patch(Circle((st.x, st.y), rc.bounding_radius, fc="none", ec="red", lw=1.5))
    ax.arrow(st.x, st.y, 0.6 * c, 0.6 * s, width=0.04, color="red")
    ax.set_xlim(b[0], b[2])
    ax.set_ylim(b[1], b[3])
    ax.set_aspect("equal")
    ax.legend(loc="upper right", fontsize=7)
    ax.set_title(f"{scene.name or 'world'}: {len(scene)} solids, {b[2] - b[0]:.1f} x {b[3] - b[1]:.1f} m")

    ax2 = fig.add_subplot(gs[0, 1])
    xyz = sweep.cloud.xyz
    wx3 = st.x + c * xyz[:, 0] - s * xyz[:, 1]
    wy3 = st.y + s * xyz[:, 0] + c * xyz[:, 1]
    z = xyz[:, 2] + l3.mount.z
    sc = ax2.scatter(wx3, wy3, c=z, s=0.4, cmap="viridis", vmin=0, vmax=max(2.5, float(np.nanmax(z)) if len(z) else 1))
    fig.colorbar(sc, ax=ax2, label="height (m)", shrink=0.8)
    ax2.set_xlim(b[0], b[2])
    ax2.set_ylim(b[1], b[3])
    ax2.set_aspect("equal")
    ax2.set_title(f"VLP-16 sweep: {len(sweep.cloud)} points (16 x 1800), coloured by height")

    ax3 = fig.add_subplot(gs[1, 0])
    ri = np.where(np.isfinite(sweep.range_image), sweep.range_image, np.nan)
    ax3.imshow(ri[::-1], aspect="auto", cmap="magma_r", extent=(-180, 180, -15, 15))
    ax3.set_xlabel("azimuth (deg)")
    ax3.set_ylabel("elevation (deg)")
    ax3.set_title("VLP-16 range image (16 x 1800)")
    ax4 = fig.add_subplot(gs[1, 1])
    ax4.imshow(img)
    ax4.set_title(f"camera {img.shape[1]}x{img.shape[0]}, 72° hfov")
    ax4.axis("off")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    atomic_write_bytes(out_png, buf.getvalue())
    return {
        "solids": len(scene),
        "scan_returns": int(np.isfinite(scan.ranges).sum()),
        "cloud_points": len(sweep.cloud),
        "pose": [round(v, 3) for v in pose],
    }
