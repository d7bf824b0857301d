"""Imitation-learning trainer of paper 000 (§III.B, eq. 3): one file, read top to bottom.

``train(config)`` fits a ``NavCNN`` (cloud + target) or a ``PfeifferNet`` (scan + target) to the expert's
commands with the MAE loss of eq. 3 (mean of |ĉ - c| over the batch and the two outputs, as Keras' MAE) and Adam.

- Data: ``open_dataset(config.dataset, config.dataset_split)`` (``lidarnav.learning.dataset``), or
  ``dataset: synthetic`` (``SyntheticILDataset``, for smoke runs). Samples whose target or command is not finite
  are dropped and counted. The validation split is **by episode** (whole episodes, drawn with ``seed``), never
  by sample: neighbouring samples of one drive are near copies, and a split by sample would measure memory.
- ``near_weight`` > 0 weights the loss of the samples whose planar scan (the dataset's ``scan`` field) has a
  return nearer than ``near_range`` by ``1 + near_weight`` (:func:`near_weights`; the loss is the weighted mean):
  the few steps beside a table or a door jamb decide a collision, the many in free space do not. The reported
  training and validation MAE stay unweighted, so runs with and without it compare.
- Each epoch: a progress bar over shuffled batches (order from ``default_rng([seed, epoch])``, so a resumed run
  draws the same batches as an uninterrupted one), then the validation MAE (total, v, ω).
- ``checkpoint_dir/last.pt`` after every epoch: model + optimiser state, epochs done, best so far, history,
  config, seed and the dataset manifest hash; written to a temporary file and renamed (``atomic_write_bytes``).
  ``resume=True`` continues from it after checking that model, data and optimisation settings are the same.
- ``best.pt`` (state_dict only) + ``best.json`` (model config, train config, seed, manifest hash, epoch, MAE)
  whenever the validation MAE improves by more than ``min_delta``; ``model.ts`` (TorchScript) of the best weights
  at the end; ``history.json`` and ``summary.json``. Early stopping after ``patience`` epochs without improvement.
- Loading: ``load_weights(path)``; everything is read with ``torch.load(weights_only=True)``; weights or a
  checkpoint of another architecture or size raise ``CheckpointError`` naming the keys / shapes that differ.

Command line: ``python -m lidarnav.learning.train_il configs/il/compact.yaml [--resume]`` (``lidarnav train il``
calls :func:`main`). Relative paths in the YAML are relative to the working directory.
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import math
import platform
import sys
import time
import warnings
from pathlib import Path
from typing import Literal

import numpy as np
import torch
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from lidarnav.errors import CheckpointError, ConfigError
from lidarnav.fileio import atomic_write_bytes, atomic_write_text
from lidarnav.learning.models import (
    ModelConfig,
    NavCNNConfig,
    PfeifferConfig,
    build_model,
    count_parameters,
    describe,
    model_config_from_dict,
)

__all__ = [
    "CHECKPOINT_FORMAT",
    "WEIGHTS_FORMAT",
    "ModelSection",
    "TrainILConfig",
    "check_state_dict",
    "dataset_fingerprint",
    "export_torchscript",
    "load_checkpoint",
    "load_config",
    "load_weights",
    "main",
    "script_model",
    "split_by_episode",
    "train",
]

CHECKPOINT_FORMAT = "lidarnav-il-checkpoint/1"
WEIGHTS_FORMAT = "lidarnav-il-weights/1"
# train-config keys a resumed run may change; any other difference is refused
# (the dataset path may move: the manifest hash is what must match)
_RESUMABLE_CHANGES = {
    "epochs", "patience", "min_delta", "progress", "threads", "torchscript", "checkpoint_dir", "dataset"
}

# model-config fields that only change what the input holds, not a parameter's shape (the average pool makes the
# signal CNN length-free): init_from may start a longer-input model from a shorter-input one's weights
_INPUT_FIELDS = {"memory_points", "memory_steps", "memory_radius", "memory_slope", "memory_margin", "scan_points",
                 "scan_range", "scan_z"}


# ---------------------------------------------------------------------------------------------------------
# config
# ---------------------------------------------------------------------------------------------------------
class ModelSection(BaseModel):
    """Which model: ``kind`` (navcnn | pfeiffer), a ``size`` preset (paper | compact), field ``overrides``."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    kind: Literal["navcnn", "pfeiffer"] = "navcnn"
    size: str = "compact"
    overrides: dict = Field(default_factory=dict)

    def build_config(self) -> ModelConfig:
        cls = NavCNNConfig if self.kind == "navcnn" else PfeifferConfig
        return cls.preset(self.size, **self.overrides)


class SyntheticSection(BaseModel):
    """Size of the synthetic dataset used when ``dataset: synthetic``."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    episodes: int = Field(40, ge=2)
    steps: int = Field(32, ge=1)
    seed: int = Field(0, ge=0)


class TrainILConfig(BaseModel):
    """Everything a training run depends on; saved next to its weights."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    dataset: str | list[str] = Field(
        "out/datasets/il", description="dataset folder (or a list of folders, read as one), or 'synthetic'"
    )
    dataset_split: str | None = Field(None, description="split passed to open_dataset (None: all samples)")
    synthetic: SyntheticSection = Field(default_factory=SyntheticSection)
    model: ModelSection = Field(default_factory=ModelSection)
    target_source: Literal["gt", "odom"] = Field("gt", description="C_d from ground truth or odometry poses")
    optimiser: Literal["adam"] = "adam"
    lr: float = Field(1e-3, gt=0)
    weight_decay: float = Field(0.0, ge=0)
    batch_size: int = Field(64, ge=2)
    epochs: int = Field(30, ge=1)
    seed: int = Field(0, ge=0)
    val_fraction: float = Field(0.2, gt=0, lt=1, description="fraction of EPISODES held out for validation")
    patience: int = Field(5, ge=0, description="early stopping after this many epochs without improvement; 0 = off")
    min_delta: float = Field(1e-4, ge=0, description="smallest validation-MAE drop that counts as improvement")
    checkpoint_dir: str = "out/il/compact"
    init_from: str | None = Field(
        None, description="start from these weights (best.pt / last.pt of the same architecture): DAgger rounds"
    )
    threads: int | None = Field(2, ge=1, description="torch.set_num_threads; None leaves torch's default")
    max_train_batches: int | None = Field(None, ge=1, description="cap on batches per epoch (smoke runs)")
    mirror: bool = Field(
        False,
        description="on-the-fly consistent left/right mirror of a random half of each training batch (y -> -y in "
        "the cloud / reversed scan, C_d -> (x, -y, -θ), ω -> -ω): removes a turn bias, doubles the scenes seen",
    )
    mirror_labels: Literal["consistent", "paper"] = Field(
        "consistent", description="'paper': mirror the scene only and keep C_d and ω (paper 000's augmentation)"
    )
    near_weight: float = Field(
        0.0, ge=0, description="extra loss weight of samples with a scan return nearer than near_range (0 = off)"
    )
    near_range: float = Field(0.6, gt=0, description="m, horizontal range from the LiDAR that counts as near")
    progress: bool = True
    torchscript: bool = True


def load_config(path) -> TrainILConfig:
    path = Path(path)
    try:
        raw = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as e:
        raise ConfigError(f"{path}: cannot read training config: {e}") from e
    return config_from_dict(raw or {}, str(path))


def config_from_dict(raw: dict, source: str = "config") -> TrainILConfig:
    if not isinstance(raw, dict):
        raise ConfigError(f"{source}: expected a mapping, got {type(raw).__name__}")
    bad = [k for k in raw if not isinstance(k, str)]
    if bad:
        raise ConfigError(f"{source}: field names must be strings, got {bad[0]!r}")
    try:
        cfg = TrainILConfig(**raw)
        cfg.model.build_config()
    except ValidationError as e:
        err = e.errors()[0]
        field = ".".join(str(p) for p in err["loc"])
        raise ConfigError(f"{source}: field {field!r}: {err['msg']} (got {err.get('input')!r:.80})") from e
    except ConfigError as e:
        raise ConfigError(f"{source}: field 'model': {e}") from e
    return cfg


# ---------------------------------------------------------------------------------------------------------
# data
# ---------------------------------------------------------------------------------------------------------
def _open_dataset(cfg: TrainILConfig):
    if cfg.dataset == "synthetic":
        from lidarnav.learning.synthetic_il import SyntheticILDataset

        s = cfg.synthetic
        return SyntheticILDataset(s.episodes, s.steps, s.seed)
    from lidarnav.learning.dataset import open_datasets

    return open_datasets(cfg.dataset, cfg.dataset_split)


def dataset_fingerprint(dataset, directory: str | None = None) -> str:
    """sha256 of the dataset manifest (its ``manifest`` attribute, or ``manifest.json`` in ``directory``)."""
    manifest = getattr(dataset, "manifest", None)
    if isinstance(manifest, dict | list):
        blob = json.dumps(manifest, sort_keys=True, default=str).encode()
    elif directory and (Path(directory) / "manifest.json").is_file():
        blob = (Path(directory) / "manifest.json").read_bytes()
    else:
        ep = dataset.arrays(["episode", "cmd"])
        blob = np.ascontiguousarray(ep["episode"]).tobytes() + np.ascontiguousarray(ep["cmd"]).tobytes()
    return hashlib.sha256(blob).hexdigest()


def split_by_episode(episodes: np.ndarray, val_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Sample indices (train, val): whole episodes go to validation, ``ceil(val_fraction * E)`` of them, at least
    one and at most E - 1, chosen by ``default_rng(seed)``."""
    episodes = np.asarray(episodes)
    ids = np.unique(episodes)
    if len(ids) < 2:
        raise ConfigError(f"validation split by episode needs >= 2 episodes, the dataset has {len(ids)}")
    n_val = min(max(1, math.ceil(val_fraction * len(ids))), len(ids) - 1)
    val_ids = np.random.default_rng(seed).choice(ids, size=n_val, replace=False)
    is_val = np.isin(episodes, val_ids)
    return np.flatnonzero(~is_val), np.flatnonzero(is_val)


def near_weights(scan: np.ndarray, near_range: float, near_weight: float) -> np.ndarray:
    """Per-sample loss weights (float32 (N,)): ``1 + near_weight`` where the scan (N, bins) has a return nearer
    than ``near_range``, else 1."""
    scan = np.asarray(scan)
    if scan.ndim != 2 or scan.shape[1] == 0:
        raise ConfigError(f"near_weights needs (N, bins) scans with bins > 0, got shape {scan.shape}")
    return (1.0 + near_weight * (scan.min(axis=1) < near_range)).astype(np.float32)


def _load_arrays(dataset, model_cfg: ModelConfig, cfg: TrainILConfig):
    """Inputs, targets, commands, episode ids, the finite-sample mask and the loss weights (None: unweighted)."""
    x_field = "cloud" if model_cfg.kind == "navcnn" else "scan"
    t_field = f"target_{cfg.target_source}"
    n_scan = model_cfg.scan_points if model_cfg.kind == "navcnn" else 0
    want_scan = bool(n_scan or cfg.near_weight > 0) and x_field != "scan"
    from lidarnav.learning.dataset import SAMPLE_FIELDS

    n = len(dataset)
    wide = (
        model_cfg.kind == "navcnn"
        and model_cfg.input_points > model_cfg.n_points
        and model_cfg.n_points == SAMPLE_FIELDS["cloud"][1][0]
    )
    # A wider input (cloud + memory + scan points) is allocated once and the clouds are read into its first
    # columns: a concatenation would hold the clouds twice (≈ 13 KB a sample each; 640k samples overflow 24 GB).
    x = np.empty((n, model_cfg.input_points, 3), np.float32) if wide else None
    fields = [x_field, t_field, "cmd", "episode"] + (["scan"] if want_scan else [])
    arr = dataset.arrays(fields, out={"cloud": x[:, : model_cfg.n_points]} if wide else None)
    w = near_weights(arr["scan"], cfg.near_range, cfg.near_weight) if cfg.near_weight > 0 else None
    t, y, ep = arr[t_field], arr["cmd"], np.asarray(arr["episode"])
    want = (n, model_cfg.n_points, 3) if model_cfg.kind == "navcnn" else (n, model_cfg.n_beams)
    if wide:
        k = model_cfg.n_points
        if model_cfg.memory_points > 0:
            x[:, k : k + model_cfg.memory_points] = _dataset_memory(dataset, model_cfg, cfg, x[:, :k], ep)
            k += model_cfg.memory_points
        if n_scan:
            from lidarnav.learning.scan_points import scan_points

            x[:, k:] = scan_points(arr["scan"], n_scan, model_cfg.scan_range, model_cfg.scan_z)
        want = (n, model_cfg.input_points, 3)
    else:
        x = arr[x_field]
    for name, a, shape in ((x_field, x, want), (t_field, t, (n, 3)), ("cmd", y, (n, 2))):
        if tuple(a.shape) != shape:
            raise ConfigError(
                f"dataset field {name!r}: shape {tuple(a.shape)}, the {model_cfg.kind} model needs {shape}"
            )
    ok = np.isfinite(t).all(axis=1) & np.isfinite(y).all(axis=1)
    return x, np.asarray(t, np.float32), np.asarray(y, np.float32), ep, ok, w


def _dataset_memory(dataset, model_cfg, cfg: TrainILConfig, clouds: np.ndarray, episode: np.ndarray) -> np.ndarray:
    """Every sample's memory points (``lidarnav.learning.memory``), from the poses its targets came from."""
    from lidarnav.learning.memory import MemoryConfig, dataset_memory, lidar_poses
    from lidarnav.robot import preset

    manifests = getattr(dataset, "manifest", None)
    manifests = manifests if isinstance(manifests, list) else [manifests]
    robots = set()
    for m in manifests:
        d = m.model_dump(mode="json") if hasattr(m, "model_dump") else (m or {})
        if d.get("kind") not in (None, "demonstrations", "dagger", "synthetic"):
            raise ConfigError(
                f"memory_points > 0 needs the tours' consecutive samples; a {d.get('kind')!r} dataset (stage-1/2 "
                "augmentation) breaks them: train on the collected tours with mirror: true instead"
            )
        robots.add(((d.get("config") or {}).get("expert") or {}).get("robot", "p3dx"))
    if len(robots) != 1:
        raise ConfigError(f"memory_points > 0: the datasets were driven by different robots {sorted(robots)}")
    mount = preset(robots.pop()).lidar_mount
    arr = dataset.arrays([f"pose_{cfg.target_source}", "t"])
    poses = lidar_poses(arr[f"pose_{cfg.target_source}"], (mount[0], mount[1], 0.0))
    return dataset_memory(clouds, poses, episode, arr["t"], MemoryConfig.from_model(model_cfg))


def _batch(a: np.ndarray, idx: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(a[idx], dtype=np.float32))


def mirror_batch(
    x: torch.Tensor, t: torch.Tensor, y: torch.Tensor, flip: torch.Tensor, kind: str, labels=True, scan_points: int = 0
):
    """Mirror the samples ``flip`` (bool (B,)) left/right, labels consistently (``augment``'s ``flip_lr`` in
    ``consistent`` mode): cloud y -> -y (NavCNN, (B, N, 3)) or the 360° scan reversed (Pfeiffer, (B, n_beams) with
    bin centres symmetric about 0), C_d (x, y, θ) -> (x, -y, -θ), (v, ω) -> (v, -ω); with ``labels=False`` only the
    scene (paper 000's label-keeping augmentation). A NavCNN input ending in ``scan_points`` bearing-ordered scan
    points (``lidarnav.learning.scan_points``) also has that block reversed, so the mirrored block is again in
    bearing order — what the scan of the mirrored scene gives. Returns new tensors."""
    x, t, y = x.clone(), t.clone(), y.clone()
    if kind == "navcnn":
        x[flip, :, 1] = -x[flip, :, 1]
        if scan_points:
            x[flip, -scan_points:] = torch.flip(x[flip, -scan_points:], dims=[1])
    else:
        x[flip] = torch.flip(x[flip], dims=[1])
    if labels:
        t[flip, 1:] = -t[flip, 1:]
        y[flip, 1] = -y[flip, 1]
    return x, t, y


# ---------------------------------------------------------------------------------------------------------
# checkpoints and weights
# ---------------------------------------------------------------------------------------------------------
def _torch_save_atomic(obj, path: Path) -> None:
    buf = io.BytesIO()
    torch.save(obj, buf)
    atomic_write_bytes(path, buf.getvalue())


def _torch_load(path) -> object:
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint / weights file")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # torch raises RuntimeError, UnpicklingError, EOFError, ... for bad files
        raise CheckpointError(f"{path}: not a readable torch file (weights_only=True): {e}") from e


def check_state_dict(model: torch.nn.Module, state: dict, source: str) -> None:
    """Raise ``CheckpointError`` naming the missing / unexpected keys and the shapes that differ."""
    if not isinstance(state, dict):
        raise CheckpointError(f"{source}: expected a state_dict, got {type(state).__name__}")
    expected = model.state_dict()
    problems = []
    missing = [k for k in expected if k not in state]
    unexpected = [k for k in state if k not in expected]
    if missing:
        problems.append(f"missing keys {missing[:5]}{' ...' if len(missing) > 5 else ''}")
    if unexpected:
        problems.append(f"unexpected keys {unexpected[:5]}{' ...' if len(unexpected) > 5 else ''}")
    not_tensors = [k for k in expected if k in state and not isinstance(state[k], torch.Tensor)]
    if not_tensors:
        problems.append(f"not tensors: {not_tensors[:5]}")
    for k, v in expected.items():
        if k in state and tuple(getattr(state[k], "shape", ())) != tuple(v.shape):
            problems.append(f"shape of {k!r}: file {tuple(state[k].shape)} vs model {tuple(v.shape)}")
            if len(problems) >= 8:
                break
    if problems:
        raise CheckpointError(f"{source}: does not fit {type(model).__name__}: " + "; ".join(problems))


def _config_diff(a: dict, b: dict, ignore=()) -> list[str]:
    keys = sorted((set(a) | set(b)) - set(ignore))
    return [f"{k}: {a.get(k)!r} vs {b.get(k)!r}" for k in keys if a.get(k) != b.get(k)]


def load_checkpoint(path) -> dict:
    ckpt = _torch_load(path)
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        fmt = ckpt.get("format") if isinstance(ckpt, dict) else type(ckpt).__name__
        raise CheckpointError(f"{path}: not a {CHECKPOINT_FORMAT} checkpoint (format {fmt!r})")
    return ckpt


def load_weights(path, expect_kind: str | None = None) -> tuple[torch.nn.Module, dict]:
    """A model in eval mode and its metadata from ``best.pt`` + ``best.json`` (or from a full checkpoint)."""
    path = Path(path)
    obj = _torch_load(path)
    if isinstance(obj, dict) and obj.get("format") == CHECKPOINT_FORMAT:
        meta = {k: v for k, v in obj.items() if k not in ("model_state", "optim_state")}
        if "model_state" not in obj:
            raise CheckpointError(f"{path}: checkpoint without 'model_state'")
        state = obj["model_state"]
    else:
        meta_path = path.with_suffix(".json")
        if not meta_path.is_file():
            raise CheckpointError(f"{path}: no {meta_path.name} beside the weights, so the architecture is unknown")
        try:
            meta = json.loads(meta_path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise CheckpointError(f"{meta_path}: unreadable metadata: {e}") from e
        if not isinstance(meta, dict):
            raise CheckpointError(f"{meta_path}: expected a JSON object, got {type(meta).__name__}")
        if meta.get("format") != WEIGHTS_FORMAT:
            raise CheckpointError(f"{meta_path}: format {meta.get('format')!r}, expected {WEIGHTS_FORMAT!r}")
        state = obj
    try:
        mcfg = model_config_from_dict(meta.get("model_config"))
    except ConfigError as e:
        raise CheckpointError(f"{path}: model_config: {e}") from e
    if expect_kind is not None and mcfg.kind != expect_kind:
        raise CheckpointError(f"{path}: holds a {mcfg.kind!r} model, expected {expect_kind!r}")
    # the shapes are checked on a model without storage first: a config that claims a huge network is refused
    # here, before its parameters are allocated (the weights that pass are as large as the file); a config that
    # claims more layers than the file holds tensors is refused before even that (building 10^21 blocks never ends)
    held = len(state) if isinstance(state, dict) else 0
    layers = mcfg.n_res_blocks + len(mcfg.fc)
    if layers > held:
        raise CheckpointError(f"{path}: model_config claims {layers} residual blocks + FC layers, the weights hold "
                              f"{held} tensors")
    try:
        with torch.device("meta"):
            check_state_dict(build_model(mcfg), state, str(path))
    except (ConfigError, ValueError, RuntimeError, TypeError, OverflowError) as e:  # torch's errors for odd sizes
        raise CheckpointError(f"{path}: model_config {mcfg.kind!r} does not build: {str(e).splitlines()[0]}") from e
    model = build_model(mcfg)
    try:
        model.load_state_dict(state)
    except (RuntimeError, TypeError, ValueError) as e:
        raise CheckpointError(f"{path}: cannot load the weights: {e}") from e
    model.eval()
    return model, meta


def _export_best(model, cfg: TrainILConfig, mcfg: ModelConfig, manifest: str, epoch: int, metrics: dict, out: Path):
    _torch_save_atomic(model.state_dict(), out / "best.pt")
    meta = {
        "format": WEIGHTS_FORMAT,
        "model_kind": mcfg.kind,
        "model_config": mcfg.model_dump(mode="json"),
        "parameters": count_parameters(model),
        "train_config": cfg.model_dump(mode="json"),
        "seed": cfg.seed,
        "dataset_manifest_sha256": manifest,
        "epoch": epoch,
        **metrics,
        "versions": {"torch": torch.__version__, "numpy": np.__version__, "python": platform.python_version()},
    }
    atomic_write_text(out / "best.json", json.dumps(meta, indent=2) + "\n")


def script_model(model: torch.nn.Module):
    """``torch.jit.script`` of a model in eval mode (torch 2.13 marks TorchScript deprecated: the warning is muted)."""
    model.eval()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        return torch.jit.script(model)


def export_torchscript(model: torch.nn.Module, path) -> Path:
    buf = io.BytesIO()
    scripted = script_model(model)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.jit.save(scripted, buf)
    return atomic_write_bytes(path, buf.getvalue())


# ---------------------------------------------------------------------------------------------------------
# training
# ---------------------------------------------------------------------------------------------------------
@torch.inference_mode()
def evaluate(model, x, t, y, idx: np.ndarray, batch: int = 512) -> dict:
    """MAE over ``idx``: total (eq. 3) and per output."""
    model.eval()
    tot = torch.zeros(2, dtype=torch.float64)
    for i in range(0, len(idx), batch):
        b = idx[i : i + batch]
        tot += (model(_batch(x, b), _batch(t, b)) - _batch(y, b)).abs().sum(0).double()
    mae = (tot / max(len(idx), 1)).tolist()
    return {"val_mae": 0.5 * (mae[0] + mae[1]), "val_mae_v": mae[0], "val_mae_w": mae[1]}


def train(config: TrainILConfig | dict, dataset=None, resume: bool = False, log=print) -> dict:
    """Train; returns the summary (also written to ``checkpoint_dir/summary.json``)."""
    cfg = config if isinstance(config, TrainILConfig) else config_from_dict(config)
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    out = Path(cfg.checkpoint_dir)
    last_path = out / "last.pt"
    if last_path.exists() and not resume:
        raise ConfigError(
            f"{last_path} exists: pass resume=True (--resume) to continue it, or use another checkpoint_dir"
        )
    for tmp in out.glob(".*.tmp"):  # a write killed before its rename (atomic_write_bytes): never read, removed
        tmp.unlink(missing_ok=True)

    ds = dataset if dataset is not None else _open_dataset(cfg)
    for name, why in getattr(ds, "skipped", []) or []:
        log(f"dataset: skipped shard {name}: {why}")
    one_dir = isinstance(cfg.dataset, str) and cfg.dataset != "synthetic"
    manifest = dataset_fingerprint(ds, cfg.dataset if one_dir else None)
    mcfg = cfg.model.build_config()
    x, t, y, ep, ok, weights = _load_arrays(ds, mcfg, cfg)
    train_idx, val_idx = split_by_episode(ep, cfg.val_fraction, cfg.seed)
    dropped = int((~ok).sum())
    train_idx, val_idx = train_idx[ok[train_idx]], val_idx[ok[val_idx]]
    if len(train_idx) < 2 or len(val_idx) < 1:
        raise ConfigError(f"too few usable samples: {len(train_idx)} train, {len(val_idx)} validation")

    torch.manual_seed(cfg.seed)
    model = build_model(mcfg)
    if cfg.init_from and not (resume and last_path.exists()):
        init, _ = load_weights(cfg.init_from, expect_kind=mcfg.kind)
        a, b = init.config.model_dump(mode="json"), mcfg.model_dump(mode="json")
        diff = _config_diff(a, b, ignore=_INPUT_FIELDS)
        if diff:
            raise CheckpointError(f"init_from {cfg.init_from}: another model config ({'; '.join(diff)})")
        check_state_dict(model, init.state_dict(), f"init_from {cfg.init_from}")
        model.load_state_dict(init.state_dict())
        changed = _config_diff(a, b)
        log(f"initialised from {cfg.init_from}" + (f" (input changed: {'; '.join(changed)})" if changed else ""))
    optim = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    log(describe(model))
    log(
        f"samples: {len(train_idx)} train / {len(val_idx)} validation in {len(np.unique(ep))} episodes "
        f"(split by episode, seed {cfg.seed}); {dropped} dropped (non-finite target or command)"
    )
    if weights is not None:
        near = float(np.mean(weights[train_idx] > 1.0))
        log(f"near weighting: {near:.1%} of the training samples (a return within {cfg.near_range} m) weigh "
            f"{1 + cfg.near_weight:g}")

    start, best, best_epoch, bad, history, stopped = 0, math.inf, -1, 0, [], False
    if resume and last_path.exists():
        ck = load_checkpoint(last_path)
        if ck["model_config"] != mcfg.model_dump(mode="json"):
            diff = _config_diff(ck["model_config"], mcfg.model_dump(mode="json"))
            raise CheckpointError(f"{last_path}: model config differs: {'; '.join(diff)}")
        if ck["dataset_manifest_sha256"] != manifest:
            raise CheckpointError(f"{last_path}: trained on another dataset (manifest hash differs)")
        diff = _config_diff(ck["train_config"], cfg.model_dump(mode="json"), ignore=_RESUMABLE_CHANGES)
        if diff:
            raise CheckpointError(f"{last_path}: training config differs: {'; '.join(diff)}")
        check_state_dict(model, ck["model_state"], str(last_path))
        model.load_state_dict(ck["model_state"])
        optim.load_state_dict(ck["optim_state"])
        start, best, best_epoch, bad = ck["epochs_done"], ck["best_val_mae"], ck["best_epoch"], ck["bad_epochs"]
        history = list(ck["history"])
        stopped = bool(cfg.patience and bad >= cfg.patience)  # a larger patience lets a stopped run go on
        log(f"resumed {last_path} after epoch {start} (best validation MAE {best:.4f} at epoch {best_epoch})")

    from tqdm import tqdm

    for epoch in range(start, cfg.epochs):
        if stopped:
            break
        model.train()
        order = np.random.default_rng([cfg.seed, epoch]).permutation(train_idx)
        mirror_rng = np.random.default_rng([cfg.seed, epoch, 1])
        n_batches = len(order) // cfg.batch_size + (len(order) % cfg.batch_size >= 2)
        if cfg.max_train_batches:
            n_batches = min(n_batches, cfg.max_train_batches)
        t0, seen, loss_sum = time.perf_counter(), 0, 0.0
        bar = tqdm(range(n_batches), desc=f"epoch {epoch + 1}/{cfg.epochs}", disable=not cfg.progress, leave=False)
        for i in bar:
            b = order[i * cfg.batch_size : (i + 1) * cfg.batch_size]
            xb, tb, yb = _batch(x, b), _batch(t, b), _batch(y, b)
            if cfg.mirror:
                flip = torch.from_numpy(mirror_rng.random(len(b)) < 0.5)
                xb, tb, yb = mirror_batch(xb, tb, yb, flip, mcfg.kind, cfg.mirror_labels == "consistent",
                                          getattr(mcfg, "scan_points", 0))
            err = (model(xb, tb) - yb).abs()
            if weights is None:
                loss = err.mean()  # eq. 3
            else:  # eq. 3 as a weighted mean over the batch
                wb = _batch(weights, b)
                loss = (err.mean(dim=1) * wb).sum() / wb.sum()
            optim.zero_grad(set_to_none=True)
            loss.backward()
            optim.step()
            loss_sum += float(err.detach().mean()) * len(b)
            seen += len(b)
            bar.set_postfix(mae=f"{loss_sum / seen:.4f}")
        bar.close()
        train_s = time.perf_counter() - t0
        metrics = evaluate(model, x, t, y, val_idx)
        row = {
            "epoch": epoch + 1,
            "train_mae": loss_sum / max(seen, 1),
            **metrics,
            "train_seconds": train_s,
            "samples_per_s": seen / max(train_s, 1e-9),
        }
        history.append(row)
        if metrics["val_mae"] < best - cfg.min_delta:
            best, best_epoch, bad = metrics["val_mae"], epoch + 1, 0
            _export_best(model, cfg, mcfg, manifest, epoch + 1, metrics, out)
        else:
            bad += 1
        stopped = bool(cfg.patience and bad >= cfg.patience)
        ckpt = {
            "format": CHECKPOINT_FORMAT,
            "model_kind": mcfg.kind,
            "model_config": mcfg.model_dump(mode="json"),
            "train_config": cfg.model_dump(mode="json"),
            "seed": cfg.seed,
            "dataset_manifest_sha256": manifest,
            "epochs_done": epoch + 1,
            "best_val_mae": best,
            "best_epoch": best_epoch,
            "bad_epochs": bad,
            "early_stopped": stopped,
            "history": history,
            "model_state": model.state_dict(),
            "optim_state": optim.state_dict(),
        }
        _torch_save_atomic(ckpt, last_path)
        atomic_write_text(out / "history.json", json.dumps(history, indent=2) + "\n")
        log(
            f"epoch {epoch + 1}: train MAE {row['train_mae']:.4f}, validation MAE {metrics['val_mae']:.4f} "
            f"(v {metrics['val_mae_v']:.4f}, ω {metrics['val_mae_w']:.4f}), {row['samples_per_s']:.0f} samples/s"
            + (" *" if best_epoch == epoch + 1 else "")
        )
        if stopped:
            log(f"early stop: no improvement for {bad} epochs")

    if best_epoch < 0:
        raise CheckpointError(f"{out}: no epoch was trained, nothing to export")
    # again: a run killed between the last epoch's last.pt and its history.json resumes straight to here
    atomic_write_text(out / "history.json", json.dumps(history, indent=2) + "\n")
    best_model, _ = load_weights(out / "best.pt")
    if cfg.torchscript:
        export_torchscript(best_model, out / "model.ts")
    summary = {
        "model_kind": mcfg.kind,
        "parameters": count_parameters(best_model),
        "epochs_done": len(history),
        "best_epoch": best_epoch,
        "best_val_mae": best,
        "early_stopped": stopped,
        "train_samples": int(len(train_idx)),
        "val_samples": int(len(val_idx)),
        "dropped_samples": dropped,
        "dataset_manifest_sha256": manifest,
        "weights": str(out / "best.pt"),
        "torchscript": str(out / "model.ts") if cfg.torchscript else None,
        "threads": torch.get_num_threads(),
    }
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    return summary


def main(config_path, resume: bool = False) -> dict:
    """``lidarnav train il --config FILE [--resume]``: load the YAML, train, print the summary as JSON."""
    summary = train(load_config(config_path), resume=resume)
    print(json.dumps(summary))
    return summary


def _cli(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m lidarnav.learning.train_il", description=__doc__.split("\n")[0])
    p.add_argument("config", nargs="?", help="training YAML (configs/il/compact.yaml, configs/il/paper.yaml)")
    p.add_argument("--resume", action="store_true", help="continue checkpoint_dir/last.pt")
    p.add_argument("--dump-config", action="store_true", help="print the default config as YAML and exit")
    a = p.parse_args(argv)
    if a.dump_config:
        print(yaml.safe_dump(TrainILConfig().model_dump(mode="json"), sort_keys=False))
        return 0
    if not a.config:
        p.error("a config file is needed")
    main(a.config, resume=a.resume)
    return 0


if __name__ == "__main__":
    sys.exit(_cli())
