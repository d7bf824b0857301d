"""Paper 000 §IV.B data augmentation (Table 1): stage 1 affine transforms, stage 2 data merging.

**Stage 1** applies planar transforms of the dihedral group D4 to the LiDAR input — the identity, rotations by
90°, 180° and 270° about the LiDAR's z axis, the left/right mirror (y → −y), the front/back mirror (x → −x) and the
two diagonal mirrors — eight copies of every sample, Table 1's 15,625 → 125,000. ``cloud`` (x, y) is transformed
point by point (z and the point order unchanged) and ``scan`` is permuted bin by bin (the 0.5° bins map exactly
onto each other). Labels:

- ``mode="paper"``: every label unchanged, as the paper does. A mirrored scene then keeps the expert's left turn
  where the obstacles now ask for a right turn.
- ``mode="consistent"``: the labels move with the scene: target (X_d, Y_d) → M·(X_d, Y_d), θ_d → the angle of
  M·(cos θ_d, sin θ_d); ω → det(M)·ω (a mirror flips the turn), v unchanged; ``behaviour`` left ↔ right under a
  mirror. Only the identity and the left/right mirror are exact symmetries of a forward-driving robot: after a
  90°/180° rotation or a front/back mirror the scene is consistent with the target but the robot's forward
  direction is not (the expert drove forwards; the transformed scene may have the obstacles ahead where they were
  beside), so those copies stay approximate in either mode.

**Stage 2** merges consecutive waypoint segments (C_d02 from C_d01 and C_d12, C_d13 from C_d12 and C_d23, ...):
every sample of segment s is copied with its target recomputed (eq. 2, from ``pose_gt`` and ``pose_odom``) to stop
s + 2, the waypoint after next, so targets lie further away; the path the expert drove through stop s + 1 is a
path to s + 2. A sample is merged only when segment s + 1 was driven to its end; in a closed tour (… → F → A) the
segment after F→A is A→B, so every sample has a successor and stage 2 doubles the count exactly — Table 1's
125,000 → 250,000. Merged samples carry ``merged = 1`` (and the same ``aug``, ``segment``, ``episode``).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from lidarnav.errors import CheckpointError, ConfigError
from lidarnav.learning.dataset import (
    SAMPLE_FIELDS,
    SCAN_BINS,
    TURN_LEFT,
    TURN_RIGHT,
    Manifest,
    ShardEntry,
    open_dataset,
    read_shard,
    relative_targets,
    write_shard,
)

# name -> 2x2 matrix acting on (x, y) in the LiDAR / robot frame
TRANSFORMS: dict[str, np.ndarray] = {
    "identity": np.array([[1.0, 0.0], [0.0, 1.0]]),
    "rot90": np.array([[0.0, -1.0], [1.0, 0.0]]),
    "rot180": np.array([[-1.0, 0.0], [0.0, -1.0]]),
    "rot270": np.array([[0.0, 1.0], [-1.0, 0.0]]),
    "flip_lr": np.array([[1.0, 0.0], [0.0, -1.0]]),  # mirror left/right: y -> -y
    "flip_fb": np.array([[-1.0, 0.0], [0.0, 1.0]]),  # mirror front/back: x -> -x
    "transpose": np.array([[0.0, 1.0], [1.0, 0.0]]),  # mirror about y = x
    "antitranspose": np.array([[0.0, -1.0], [-1.0, 0.0]]),  # mirror about y = -x
}
TRANSFORM_NAMES = tuple(TRANSFORMS)
MODES = ("paper", "consistent")


def table1_counts(n_recorded: int, n_transforms: int = len(TRANSFORMS), merge_factor: int = 2) -> dict[str, int]:
    """Sample counts of Table 1 for ``n_recorded`` closed-tour samples: 15,625 → 125,000 → 250,000."""
    s1 = n_recorded * n_transforms
    return {"recorded": n_recorded, "stage1_affine": s1, "stage2_merging": s1 * merge_factor}


def scan_permutation(name: str, n_bins: int = SCAN_BINS) -> np.ndarray:
    """Index array ``p`` with ``scan_transformed = scan[p]`` for the 360° scan of ``n_bins`` bins (bin i centred at
    -π + (i + ½)·2π/n); exact for every D4 element when ``n_bins`` is a multiple of 4."""
    M = _matrix(name)
    w = 2 * math.pi / n_bins
    a = -math.pi + (np.arange(n_bins) + 0.5) * w
    d = M @ np.vstack([np.cos(a), np.sin(a)])
    j = np.mod(np.rint((np.arctan2(d[1], d[0]) + math.pi) / w - 0.5).astype(np.int64), n_bins)
    p = np.empty(n_bins, np.int64)
    p[j] = np.arange(n_bins)  # bin i of the input lands in bin j of the output
    return p


def _matrix(name: str) -> np.ndarray:
    if name not in TRANSFORMS:
        raise ConfigError(f"unknown transform {name!r}; transforms: {', '.join(TRANSFORMS)}")
    return TRANSFORMS[name]


def transform_targets(target: np.ndarray, M: np.ndarray) -> np.ndarray:
    """(N, 3) C_d under the planar map M: position M·(x, y), heading the angle of M·(cos θ, sin θ)."""
    t = np.asarray(target, dtype=np.float64).reshape(-1, 3)
    out = np.empty_like(t)
    out[:, :2] = t[:, :2] @ M.T
    h = np.column_stack([np.cos(t[:, 2]), np.sin(t[:, 2])]) @ M.T
    out[:, 2] = np.arctan2(h[:, 1], h[:, 0])
    return out


def affine(arrays: dict[str, np.ndarray], name: str, mode: str = "paper") -> dict[str, np.ndarray]:
    """One stage-1 copy of per-sample ``arrays`` under transform ``name`` (see module doc); adds ``aug``."""
    if mode not in MODES:
        raise ConfigError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    M = _matrix(name)
    out = {k: v.copy() for k, v in arrays.items()}
    cloud = arrays["cloud"]
    xy = cloud[..., :2].astype(np.float64) @ M.T
    out["cloud"] = np.concatenate([xy.astype(np.float32), cloud[..., 2:3]], axis=-1)
    out["scan"] = np.ascontiguousarray(arrays["scan"][:, scan_permutation(name, arrays["scan"].shape[1])])
    if mode == "consistent":
        det = float(np.linalg.det(M))
        for k in ("target_gt", "target_odom"):
            out[k] = transform_targets(arrays[k], M).astype(np.float32)
        if det < 0:
            out["cmd"][:, 1] = -arrays["cmd"][:, 1]
            b = arrays["behaviour"]
            nb = b.copy()
            nb[b == TURN_LEFT] = TURN_RIGHT
            nb[b == TURN_RIGHT] = TURN_LEFT
            out["behaviour"] = nb
    out["aug"] = np.full(len(arrays["cmd"]), TRANSFORM_NAMES.index(name), np.int8)
    out.setdefault("merged", np.zeros(len(arrays["cmd"]), np.int8))
    return out


def merge_targets(arrays: dict[str, np.ndarray], stops: np.ndarray, closed: bool, legs_ok: int) -> np.ndarray:
    """Indices of the samples that get a stage-2 copy and, per copy, the stop it now aims at: (idx, stops_idx)."""
    seg = arrays["segment"].astype(np.int64)
    n_seg = len(stops) - 1
    nxt = seg + 2  # the waypoint after next
    if closed:
        ok = np.ones(seg.shape, bool)
        nxt = np.where(nxt > n_seg, nxt - n_seg, nxt)  # after F -> A comes A -> B: stop 1
    else:
        ok = seg + 1 < legs_ok  # segment s + 1 must have been driven to its end
    idx = np.flatnonzero(ok)
    return idx, nxt[idx]


def merged(
    arrays: dict[str, np.ndarray],
    stops: np.ndarray,
    closed: bool,
    legs_ok: int,
    name: str = "identity",
    mode: str = "paper",
) -> dict[str, np.ndarray]:
    """Stage-2 copies of (original, untransformed) ``arrays`` retargeted to the waypoint after next, then passed
    through the stage-1 transform ``name`` in ``mode`` (so merging commutes with stage 1)."""
    idx, tgt = merge_targets(arrays, stops, closed, legs_ok)
    sub = {k: v[idx] for k, v in arrays.items() if k not in ("aug", "merged")}
    goal = stops[tgt]
    sub["target_gt"] = relative_targets(sub["pose_gt"], goal).astype(np.float32)
    sub["target_odom"] = relative_targets(sub["pose_odom"], goal).astype(np.float32)
    out = affine(sub, name, mode)
    out["merged"] = np.ones(len(idx), np.int8)
    return out


def _concat(parts: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def augment_dataset(
    src,
    dst,
    mode: str = "paper",
    transforms=TRANSFORM_NAMES,
    merge: bool = True,
    split: str | None = None,
    progress: bool = False,
) -> dict:
    """Augment the dataset in ``src`` into ``dst``: one output shard per (input shard, transform) holding the
    transformed samples and, with ``merge``, their stage-2 copies. Returns the Table-1 style counts."""
    if mode not in MODES:
        raise ConfigError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    transforms = list(transforms)
    for t in transforms:
        _matrix(t)
    t0 = time.perf_counter()
    src, dst = Path(src), Path(dst)
    if src.resolve() == dst.resolve():
        raise ConfigError("augment: the output directory must differ from the input")
    ds = open_dataset(src, split=split)
    if not ds.shards:
        raise CheckpointError(f"{src}: no usable shard (skipped: {len(ds.skipped)})")
    man = Manifest(
        kind="augmented",
        config={
            "source": str(src),
            "source_config": ds.manifest.config,
            "mode": mode,
            "transforms": transforms,
            "merge": merge,
            "skipped_inputs": [{"file": f, "reason": r} for f, r in ds.skipped],
        },
        worlds=ds.manifest.worlds,
    )
    n_rec = n_s1 = n_s2 = 0
    it = ds.shards
    bar = None
    if progress:
        from rich.progress import track

        bar = track(it, description="augment")
        it = bar
    for entry in it:
        sh = read_shard(src / entry.file)
        meta = sh.pop("meta")
        base = {k: v for k, v in sh.items() if k in SAMPLE_FIELDS}
        stops = np.asarray(meta["waypoints"], np.float64)
        closed, legs_ok = bool(meta.get("closed", False)), int(meta.get("legs_ok", 0))
        n_rec += len(base["cmd"])
        for name in transforms:
            parts = [affine(base, name, mode)]
            n_s1 += len(base["cmd"])
            if merge:
                m = merged(base, stops, closed, legs_ok, name, mode)
                parts.append(m)
                n_s2 += len(m["cmd"])
            out = _concat(parts)
            stem = Path(entry.file).stem
            fname = f"{stem}_{name}.npz"
            smeta = {**meta, "augment": {"transform": name, "mode": mode, "merge": merge, "source": entry.file}}
            info = write_shard(dst / fname, out, smeta)
            man.upsert(
                ShardEntry(
                    file=fname,
                    kind=entry.kind,
                    seed=entry.seed,
                    split=entry.split,
                    episode=entry.episode,
                    samples=info["samples"],
                    bytes=info["bytes"],
                    sha256=info["sha256"],
                    info={"transform": name, "source": entry.file},
                )
            )
    counts = {
        "recorded": n_rec,
        "stage1_affine": n_s1,
        "stage2_merging": n_s1 + n_s2 if merge else n_s1,
        "merged_added": n_s2,
        "skipped_inputs": len(ds.skipped),
    }
    man.config["table1"] = counts
    man.save(dst)
    counts["wall_s"] = round(time.perf_counter() - t0, 2)
    return counts
