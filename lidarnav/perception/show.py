"""Before/after pictures of a point-cloud pipeline (top view coloured by height; ground in brown)."""

from __future__ import annotations

import io

import numpy as np

from lidarnav.fileio import atomic_write_bytes


def before_after_png(before, after, path, title: str = "", max_points: int = 200_000) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(13, 6.2), sharex=True, sharey=True)
    rng = np.random.default_rng(0)
    for ax, cloud, name in ((axes[0], before, "input"), (axes[1], after, "output")):
        xyz = cloud.xyz
        ok = np.all(np.isfinite(xyz), axis=1)
        idx = np.flatnonzero(ok)
        if idx.size > max_points:
            idx = np.sort(rng.choice(idx, max_points, replace=False))
        p = xyz[idx]
        if "ground" in cloud.fields and idx.size:
            g = np.asarray(cloud.fields["ground"])[idx].astype(bool)
            ax.scatter(p[g, 0], p[g, 1], s=0.3, c="#a0785a", label="ground")
            sc = ax.scatter(p[~g, 0], p[~g, 1], s=0.3, c=p[~g, 2], cmap="viridis", label="obstacle")
            ax.legend(loc="upper right", markerscale=10, fontsize=8)
        else:
            sc = ax.scatter(p[:, 0], p[:, 1], s=0.3, c=p[:, 2] if idx.size else [], cmap="viridis")
        ax.set_aspect("equal")
        ax.set_title(f"{name}: {len(cloud):,} points")
        ax.set_xlabel("x (m)")
    axes[0].set_ylabel("y (m)")
    if len(after):
        fig.colorbar(sc, ax=axes, label="z (m)", shrink=0.8)
    fig.suptitle(title)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())
