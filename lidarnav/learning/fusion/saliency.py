"""Guided-backpropagation saliency of the fusion networks (paper 002 §6.2, Figs. 9-10).

The gradient of the steering output with respect to both inputs, with every ReLU passing back only positive
gradients where its forward activation was positive (guided backpropagation: the ReLU's own mask times a clamp
of the incoming gradient at 0). The map of an input is the largest absolute gradient over its channels, scaled
to [0, 1] by subtracting the minimum and dividing by the range, as §6.2 describes. :func:`saliency_png` writes
the camera frame and the range image each above its saliency map, and the saliency overlaid in red.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["guided_saliency", "saliency_png"]


def guided_saliency(net, stats, camera: np.ndarray, lidar: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """(camera map (120, 160), range-image map (900, 16), output PWM %) for one raw sample."""
    import torch

    hooks = [
        m.register_full_backward_hook(lambda _m, gin, _gout: (gin[0].clamp(min=0.0),))
        for m in net.modules()
        if isinstance(m, torch.nn.ReLU)
    ]
    try:
        c, l_ = stats.apply(camera[None].astype(np.float32), lidar[None].astype(np.float32))
        tc = torch.from_numpy(c).requires_grad_(True)
        tl = torch.from_numpy(l_).requires_grad_(True)
        net.eval()
        y = net(tc, tl)
        net.zero_grad()
        y.sum().backward()
    finally:
        for h in hooks:
            h.remove()

    def norm(g: np.ndarray) -> np.ndarray:
        m = np.abs(g).max(axis=0)
        lo, hi = float(m.min()), float(m.max())
        return (m - lo) / (hi - lo) if hi > lo else np.zeros_like(m)

    return norm(tc.grad[0].numpy()), norm(tl.grad[0].numpy()), float(y.detach()[0])


def saliency_png(
    path, camera: np.ndarray, lidar: np.ndarray, cam_map: np.ndarray, lid_map: np.ndarray, title: str = ""
) -> Path:
    """A PNG: camera | its saliency | overlay (top); range image | its saliency | overlay (bottom)."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from lidarnav.fileio import atomic_write_bytes

    rgb = np.clip(camera.transpose(1, 2, 0) / 255.0, 0, 1)
    rng = lidar[0].T[::-1]  # rings up, azimuth from the right edge (left in the image = right of the robot)
    lm = lid_map.T[::-1]
    fig, ax = plt.subplots(2, 3, figsize=(12, 4.5), gridspec_kw={"height_ratios": [3, 1]})
    ax[0, 0].imshow(rgb)
    ax[0, 1].imshow(cam_map, cmap="gray")
    over = rgb * 0.6
    over[..., 0] = np.clip(over[..., 0] + cam_map, 0, 1)
    ax[0, 2].imshow(over)
    ax[1, 0].imshow(rng, aspect="auto", cmap="viridis")
    ax[1, 1].imshow(lm, aspect="auto", cmap="gray")
    ax[1, 2].imshow(rng / max(float(rng.max()), 1e-6), aspect="auto", cmap="gray")
    ax[1, 2].imshow(np.ma.masked_less(lm, 0.2), aspect="auto", cmap="autumn", alpha=0.8)
    for a, t in zip(
        ax.ravel(), ("camera", "guided backprop", "overlay", "range image", "guided backprop", "overlay"), strict=True
    ):
        a.set_title(t, fontsize=9)
        a.set_xticks([])
        a.set_yticks([])
    if title:
        fig.suptitle(title, fontsize=10)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80, bbox_inches="tight")
    plt.close(fig)
    return atomic_write_bytes(Path(path), buf.getvalue())
