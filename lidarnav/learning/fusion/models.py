"""The four fusion networks of paper 002 (Tables 1-4), their input normalisation and the checked loader.

Inputs (Table 1): the RGB image ``(3, 120, 160)`` and the LiDAR range image ``(1, 900, 16)`` (front 180° of a
VLP-16, :func:`lidarnav.perception.projection.front_range_image` layout: azimuth column from the right, ring),
each channel normalised to zero mean / unit std with the training statistics (:class:`Normalizer`).

Shared trunk (layers 1-20, one per modality): four blocks of two 3x3 stride-1 padded convolutions + ReLU, then a
2x2 stride-2 max pool; 16, 32, 48, 64 channels. The pools round up (``ceil_mode``): that is what Table 1's
sizes say (225 x 4 -> 113 x 2 -> 57 x 1, 15 x 20 -> 8 x 10). Flattened: camera 64·8·10 = 5120, LiDAR 64·57·1 = 3648.

- ``emb`` (NetEmb, Table 1): each flat vector -> FC 512 + ReLU (the embedding), concatenated 1024 -> FC 32 +
  ReLU -> FC 10 + ReLU -> FC 1.
- ``conemb`` (NetConEmb, Table 2): the flat vectors concatenated (8768) -> FC 1024 + ReLU -> 32 -> 10 -> 1.
- ``gated`` (NetGated, Table 3): the two 512 embeddings -> gate network (concat 1024 -> FC 64 + ReLU -> FC 2),
  the two scalars multiply their embeddings, the products are added (512) -> FC 32 + ReLU -> FC 1. The table
  puts no squashing on the gate outputs, so none is applied (the weights are free real numbers).
- ``gated_dropout`` (NetGatedDropout, Table 4): NetGated with a dropout layer (p = 0.5) on the two gate weights
  that never drops both: in training each sample draws one of the 2^N - 1 = 3 keep patterns (both, camera only,
  LiDAR only; each 1/3 = a pair of independent p = 0.5 Bernoulli draws with "both off" excluded, §5.1) and, as
  PyTorch's dropout layer does, scales the kept weights by 1 / (1 - p). In ``eval()`` it is the identity.

No layer has a bias term (§5.2). Parameter counts, computed here: NetEmb 4,753,290, NetConEmb 9,242,506, NetGated
4,802,272, NetGatedDropout 4,802,272. The paper's 4,754,357 and 9,243,573 are exactly these plus the bias terms of
the fully connected layers only (1,067 each), so the paper's own models apparently kept FC biases; we follow its
text (no biases anywhere). A consequence used by the tests: an all-zero (normalised) modality input gives an
exactly zero embedding, so that modality contributes nothing to the fused vector.

``size="compact"`` halves the channels (8, 16, 24, 32) and quarters the embeddings (128); it is measured beside
the paper size (docs/BENCHMARKS.md), never a substitute for it.

Weights file: ``NAME.pt`` (a dict: ``format``, ``config``, ``stats``, ``state``) with ``NAME.json`` beside it
(the same config and normalisation statistics plus training metadata). :func:`load_fusion` refuses a file whose
config, statistics or tensor shapes do not fit, with a :class:`~lidarnav.errors.CheckpointError` naming the field.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from lidarnav.errors import CheckpointError, ConfigError

__all__ = [
    "ARCHS",
    "CAMERA_SHAPE",
    "LIDAR_SHAPE",
    "FusionConfig",
    "FusionNet",
    "Normalizer",
    "build_fusion",
    "load_fusion",
    "save_fusion",
]

CAMERA_SHAPE = (3, 120, 160)
LIDAR_SHAPE = (1, 900, 16)
ARCHS = ("emb", "conemb", "gated", "gated_dropout")
FORMAT = "lidarnav-fusion-v1"
PAPER_NAMES = {"emb": "NetEmb", "conemb": "NetConEmb", "gated": "NetGated", "gated_dropout": "NetGatedDropout"}
_SIZES = {"paper": ((16, 32, 48, 64), 512), "compact": ((8, 16, 24, 32), 128)}


@dataclass(frozen=True)
class FusionConfig:
    arch: str = "gated_dropout"
    size: str = "paper"
    gate_dropout: float = 0.5

    def __post_init__(self) -> None:
        if self.arch not in ARCHS:
            raise ConfigError(f"FusionConfig.arch must be one of {ARCHS}, got {self.arch!r}")
        if self.size not in _SIZES:
            raise ConfigError(f"FusionConfig.size must be one of {tuple(_SIZES)}, got {self.size!r}")
        if not 0.0 <= self.gate_dropout < 1.0:
            raise ConfigError(f"FusionConfig.gate_dropout must be in [0, 1), got {self.gate_dropout}")

    @classmethod
    def from_dict(cls, d, where: str = "config") -> FusionConfig:
        if not isinstance(d, dict):
            raise CheckpointError(f"{where}: expected an object with arch/size/gate_dropout, got {type(d).__name__}")
        extra = set(d) - {"arch", "size", "gate_dropout"}
        if extra:
            raise CheckpointError(f"{where}: unknown field(s) {sorted(extra)}")
        try:
            return cls(**d)
        except (ConfigError, TypeError) as e:
            raise CheckpointError(f"{where}: {e}") from e


def _trunk(c_in: int, widths: tuple[int, ...]) -> nn.Sequential:
    layers: list[nn.Module] = []
    c = c_in
    for w in widths:
        layers += [nn.Conv2d(c, w, 3, 1, 1, bias=False), nn.ReLU(), nn.Conv2d(w, w, 3, 1, 1, bias=False), nn.ReLU()]
        layers.append(nn.MaxPool2d(2, 2, ceil_mode=True))
        c = w
    layers.append(nn.Flatten())
    return nn.Sequential(*layers)


def _flat(shape: tuple[int, int, int], widths: tuple[int, ...]) -> int:
    h, w = shape[1], shape[2]
    for _ in widths:
        h, w = math.ceil(h / 2), math.ceil(w / 2)
    return widths[-1] * h * w


def _mlp(*sizes: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1], bias=False))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class GateDropout(nn.Module):
    """Dropout on the N gate weights that never drops them all: 2^N - 1 keep patterns (§5.1)."""

    def __init__(self, p: float = 0.5) -> None:
        super().__init__()
        self.p = float(p)

    def forward(self, g: torch.Tensor) -> torch.Tensor:
        if not self.training or self.p == 0.0:
            return g
        keep = torch.rand_like(g) >= self.p
        # redraw the rows whose every weight was dropped: rejection sampling = the distribution with "all off"
        # excluded, each remaining pattern equally likely for p = 0.5
        while True:
            dead = ~keep.any(dim=1)
            if not bool(dead.any()):
                break
            keep[dead] = torch.rand_like(g[dead]) >= self.p
        return g * keep.to(g.dtype) / (1.0 - self.p)


class FusionNet(nn.Module):
    """``forward(camera (B,3,120,160), lidar (B,1,900,16)) -> (B,)`` steering command, differential PWM %."""

    def __init__(self, config: FusionConfig | None = None) -> None:
        super().__init__()
        self.config = c = config or FusionConfig()
        widths, emb = _SIZES[c.size]
        self.cam = _trunk(CAMERA_SHAPE[0], widths)
        self.lid = _trunk(LIDAR_SHAPE[0], widths)
        n_cam, n_lid = _flat(CAMERA_SHAPE, widths), _flat(LIDAR_SHAPE, widths)
        self.last_gates: torch.Tensor | None = None
        if c.arch == "conemb":
            self.head = _mlp(n_cam + n_lid, 2 * emb, 32, 10, 1)
            return
        self.cam_emb = nn.Sequential(nn.Linear(n_cam, emb, bias=False), nn.ReLU())
        self.lid_emb = nn.Sequential(nn.Linear(n_lid, emb, bias=False), nn.ReLU())
        if c.arch == "emb":
            self.head = _mlp(2 * emb, 32, 10, 1)
        else:
            self.gate = _mlp(2 * emb, 64, 2)
            self.gate_drop = GateDropout(c.gate_dropout) if c.arch == "gated_dropout" else nn.Identity()
            self.head = _mlp(emb, 32, 1)

    def embeddings(self, camera: torch.Tensor, lidar: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.cam_emb(self.cam(camera)), self.lid_emb(self.lid(lidar))

    def forward(self, camera: torch.Tensor, lidar: torch.Tensor) -> torch.Tensor:
        if self.config.arch == "conemb":
            return self.head(torch.cat([self.cam(camera), self.lid(lidar)], 1))[:, 0]
        e_c, e_l = self.embeddings(camera, lidar)
        both = torch.cat([e_c, e_l], 1)
        if self.config.arch == "emb":
            return self.head(both)[:, 0]
        g = self.gate_drop(self.gate(both))
        self.last_gates = g.detach()
        return self.head(g[:, :1] * e_c + g[:, 1:] * e_l)[:, 0]


def build_fusion(config: FusionConfig | dict | str | None = None, **kw) -> FusionNet:
    if isinstance(config, str):
        config = FusionConfig(arch=config, **kw)
    elif isinstance(config, dict):
        config = FusionConfig(**config)
    return FusionNet(config or FusionConfig(**kw))


# ---------------------------------------------------------------------------------------------------------
# normalisation
# ---------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Normalizer:
    """Per-channel mean / std of the training inputs (camera in 0..255 units, LiDAR in metres, 0 = no return)."""

    camera_mean: tuple[float, ...]
    camera_std: tuple[float, ...]
    lidar_mean: tuple[float, ...]
    lidar_std: tuple[float, ...]

    def __post_init__(self) -> None:
        for name, n in (("camera_mean", 3), ("camera_std", 3), ("lidar_mean", 1), ("lidar_std", 1)):
            v = getattr(self, name)
            if not isinstance(v, tuple | list) or len(v) != n:
                raise CheckpointError(f"normalisation stats: {name} must hold {n} values, got {v!r}")
            if not all(isinstance(x, int | float) and math.isfinite(x) for x in v):
                raise CheckpointError(f"normalisation stats: {name} must be finite numbers, got {v!r}")
            if name.endswith("std") and not all(x > 0 for x in v):
                raise CheckpointError(f"normalisation stats: {name} must be > 0, got {v!r}")

    @classmethod
    def fit(cls, camera: np.ndarray, lidar: np.ndarray) -> Normalizer:
        """From (N, 3, H, W) camera and (N, 1, 900, 16) LiDAR arrays (float64 accumulation, chunked)."""

        def stats(a: np.ndarray) -> tuple[tuple[float, ...], tuple[float, ...]]:
            c = a.shape[1]
            s, s2, n = np.zeros(c), np.zeros(c), 0
            for i in range(0, a.shape[0], 256):
                x = a[i : i + 256].astype(np.float64)
                s += x.sum(axis=(0, 2, 3))
                s2 += (x * x).sum(axis=(0, 2, 3))
                n += x.shape[0] * x.shape[2] * x.shape[3]
            m = s / n
            sd = np.sqrt(np.maximum(s2 / n - m * m, 0.0))
            return tuple(float(v) for v in m), tuple(float(max(v, 1e-6)) for v in sd)

        cm, cs = stats(camera)
        lm, ls = stats(lidar)
        return cls(cm, cs, lm, ls)

    @classmethod
    def from_dict(cls, d, where: str = "stats") -> Normalizer:
        if not isinstance(d, dict):
            raise CheckpointError(f"{where}: expected an object, got {type(d).__name__}")
        keys = ("camera_mean", "camera_std", "lidar_mean", "lidar_std")
        missing = [k for k in keys if k not in d]
        if missing:
            raise CheckpointError(f"{where}: missing {missing}")
        try:
            return cls(*(tuple(d[k]) for k in keys))
        except TypeError as e:
            raise CheckpointError(f"{where}: {e}") from e

    def to_dict(self) -> dict:
        return {k: list(v) for k, v in asdict(self).items()}

    def apply(self, camera: np.ndarray, lidar: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Raw batches (B, 3, 120, 160) and (B, 1, 900, 16) -> normalised float32."""
        cm = np.asarray(self.camera_mean, np.float32)[None, :, None, None]
        cs = np.asarray(self.camera_std, np.float32)[None, :, None, None]
        lm = np.asarray(self.lidar_mean, np.float32)[None, :, None, None]
        ls = np.asarray(self.lidar_std, np.float32)[None, :, None, None]
        return (camera.astype(np.float32) - cm) / cs, (lidar.astype(np.float32) - lm) / ls


# ---------------------------------------------------------------------------------------------------------
# weights files
# ---------------------------------------------------------------------------------------------------------
def save_fusion(path, model: FusionNet, stats: Normalizer, meta: dict | None = None) -> Path:
    """``path`` (.pt) and the ``.json`` beside it, both written atomically."""
    import io

    from lidarnav.fileio import atomic_write_bytes, atomic_write_text

    path = Path(path)
    cfg = asdict(model.config)
    buf = io.BytesIO()
    payload = {"format": FORMAT, "config": cfg, "stats": stats.to_dict(), "state": model.state_dict()}
    if meta and "epochs_total" in meta:  # a training run's weights say which epoch they are (resume checks it)
        payload["epochs_total"] = int(meta["epochs_total"])
    torch.save(payload, buf)
    atomic_write_bytes(path, buf.getvalue())
    side = {"format": FORMAT, "config": cfg, "stats": stats.to_dict(), **(meta or {})}
    atomic_write_text(path.with_suffix(".json"), json.dumps(side, indent=1) + "\n")
    return path


def load_fusion(path, expect_arch: str | None = None) -> tuple[FusionNet, Normalizer, dict]:
    """(model in eval mode, normaliser, sidecar metadata); ``CheckpointError`` naming what does not fit."""
    from lidarnav.learning.train_il import _torch_load, check_state_dict

    path = Path(path)
    obj = _torch_load(path)
    if not isinstance(obj, dict) or obj.get("format") != FORMAT:
        fmt = obj.get("format") if isinstance(obj, dict) else type(obj).__name__
        raise CheckpointError(f"{path}: format {fmt!r}, expected a {FORMAT!r} fusion weights file")
    cfg = FusionConfig.from_dict(obj.get("config"), f"{path}: config")
    stats = Normalizer.from_dict(obj.get("stats"), f"{path}: stats")
    side_path = path.with_suffix(".json")
    meta: dict = {}
    if side_path.is_file():
        try:
            meta = json.loads(side_path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise CheckpointError(f"{side_path}: unreadable metadata: {e}") from e
        if not isinstance(meta, dict):
            raise CheckpointError(f"{side_path}: expected a JSON object")
        if "stats" in meta and Normalizer.from_dict(meta["stats"], f"{side_path}: stats") != stats:
            raise CheckpointError(f"{side_path}: stats differ from the normalisation statistics inside {path.name}")
        if "config" in meta and FusionConfig.from_dict(meta["config"], f"{side_path}: config") != cfg:
            raise CheckpointError(f"{side_path}: config differs from the one inside {path.name}")
    if expect_arch is not None and cfg.arch != expect_arch:
        raise CheckpointError(f"{path}: holds a {cfg.arch!r} network, expected {expect_arch!r}")
    model = FusionNet(cfg)
    check_state_dict(model, obj.get("state"), str(path))
    model.load_state_dict(obj["state"])
    model.eval()
    return model, stats, meta


def check_inputs(camera, lidar, where: str = "input") -> tuple[np.ndarray, np.ndarray]:
    """Raw camera (3, 120, 160) or (120, 160, 3) uint8/float and LiDAR (1, 900, 16) -> batched float32 arrays;
    a :class:`~lidarnav.errors.SensorError` naming the field for a missing, wrong-shaped or non-finite one."""
    from lidarnav.errors import SensorError

    if camera is None:
        raise SensorError(f"{where}: camera frame is missing")
    if lidar is None:
        raise SensorError(f"{where}: lidar range image is missing")
    cam = np.asarray(camera)
    if cam.shape == (CAMERA_SHAPE[1], CAMERA_SHAPE[2], 3):
        cam = cam.transpose(2, 0, 1)
    if cam.shape != CAMERA_SHAPE:
        raise SensorError(f"{where}: camera frame has shape {cam.shape}, expected {CAMERA_SHAPE} or (120, 160, 3)")
    lid = np.asarray(lidar, dtype=np.float32)
    if lid.shape != LIDAR_SHAPE:
        raise SensorError(f"{where}: lidar range image has shape {lid.shape}, expected {LIDAR_SHAPE}")
    cam = cam.astype(np.float32)
    if not np.isfinite(cam).all():
        raise SensorError(f"{where}: camera frame holds {int((~np.isfinite(cam)).sum())} NaN / inf pixels")
    if not np.isfinite(lid).all():
        raise SensorError(f"{where}: lidar range image holds {int((~np.isfinite(lid)).sum())} NaN / inf cells")
    return cam[None], lid[None]
