"""TD3 actor weights files (torch only, no Stable-Baselines3): ``torch.save`` of a dict

``{"format": "lidarnav-td3-actor", "version": 1, "state_dict": ..., "meta": {...}}``

``meta`` holds the observation layout the actor was trained on (``n_bins``, ``fov``, ``n_beams``, ``max_range``,
``goal_norm``, ``obs_dim``), the action scaling (``v_max``, ``omega_max``), the hidden sizes and a ``train``
record (config, env steps, validation result). :func:`load_actor` refuses a file of another format, a layout
that does not match its tensors, or (``expect``) another observation layout, naming the field.
Shipped models live in ``lidarnav/learning/weights/`` (``td3-nav.pt`` + ``td3-nav.provenance.json``).
"""

from __future__ import annotations

import math
from pathlib import Path

from lidarnav.errors import CheckpointError

__all__ = ["FORMAT", "LAYOUT_KEYS", "SHIPPED_RL_MODELS", "load_actor", "resolve_rl_weights", "save_actor", "task_meta"]

FORMAT = "lidarnav-td3-actor"
LAYOUT_KEYS = ("n_bins", "fov", "n_beams", "max_range", "goal_norm", "obs_dim")
WEIGHTS_DIR = Path(__file__).resolve().parent.parent / "weights"
SHIPPED_RL_MODELS = {"td3-nav": "td3-nav.pt"}


def task_meta(task) -> dict:
    """The observation layout and action scaling of a NavTaskConfig."""
    return {
        "n_bins": int(task.n_bins),
        "fov": float(task.fov),
        "n_beams": int(task.n_beams),
        "max_range": float(task.max_range),
        "goal_norm": float(task.goal_norm),
        "obs_dim": int(task.obs_dim),
        "v_max": float(task.v_max),
        "omega_max": float(task.omega_max),
    }


def save_actor(path, actor, task, train: dict | None = None) -> Path:
    from lidarnav.learning.tagged_weights import save_tagged

    meta = {**task_meta(task), "hidden": list(actor.hidden), "train": train or {}}
    return save_tagged(path, FORMAT, actor.state_dict(), meta)


def resolve_rl_weights(name_or_path) -> Path:
    s = str(name_or_path)
    if s in SHIPPED_RL_MODELS:
        p = WEIGHTS_DIR / SHIPPED_RL_MODELS[s]
        if not p.is_file():
            raise CheckpointError(f"shipped model {s!r} is not installed: {p} does not exist")
        return p
    p = Path(s)
    if p.is_dir():
        p = p / "best.pt"
    if not p.is_file():
        raise CheckpointError(
            f"model {s!r}: neither a TD3 weights file nor a shipped model {sorted(SHIPPED_RL_MODELS)}"
        )
    return p


def load_actor(name_or_path, expect: dict | None = None):
    """(ActorNet in eval mode, meta). ``expect``: layout values (LAYOUT_KEYS) the file must have."""
    from lidarnav.learning.rl.actor import ActorNet
    from lidarnav.learning.tagged_weights import load_tagged

    p = resolve_rl_weights(name_or_path)
    sd, meta = load_tagged(p, FORMAT, "TD3 actor")
    missing = [k for k in (*LAYOUT_KEYS, "v_max", "omega_max", "hidden") if k not in meta]
    if missing:
        raise CheckpointError(f"{p}: meta lacks {missing}")
    for k, v in (expect or {}).items():
        mv = meta.get(k)
        same = math.isclose(float(mv), float(v), rel_tol=1e-6, abs_tol=1e-9) if mv is not None else False
        if not same:
            raise CheckpointError(
                f"{p}: observation layout differs: the model was trained with {k}={mv!r}, this task has {k}={v!r}"
            )
    h = meta["hidden"]
    w0 = sd.get("mu.0.weight")
    if w0 is None or tuple(w0.shape) != (int(h[0]), int(meta["obs_dim"])):
        shape = None if w0 is None else tuple(w0.shape)
        raise CheckpointError(f"{p}: first layer {shape} does not match obs_dim {meta['obs_dim']} and hidden {h}")
    net = ActorNet(int(meta["obs_dim"]), (int(h[0]), int(h[1])))
    try:
        net.load_state_dict(sd)
    except RuntimeError as e:
        raise CheckpointError(f"{p}: tensors do not fit the actor of meta {h}: {e}") from None
    return net.eval(), meta
