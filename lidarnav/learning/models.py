"""Imitation-learning models of paper 000 (§III, Figs. 5, 7, 8) and its baseline (the paper's ref. [17]).

``NavCNN`` — the navigation control CNN of paper 000
    *LiDAR signal CNN* (Fig. 5) on the ``1080 x 3`` preprocessed cloud: two convolution blocks
    (convolution -> ReLU -> batch norm), a max-pool, a ResNet module (``n_res_blocks`` basic residual blocks),
    an average pool. *Motion prediction network* (Fig. 7), FC sizes ``(210, 1024, 1024, 512, 2)``: a linear
    ``3 -> target_width`` layer lifts the relative target C_d = (X_d, Y_d, θ_d); it is concatenated with the
    point features; two FC + ReLU layers follow; the last two FC layers are linear and give (v, ω).
    ``target_width`` is the Fig. 8 ablation knob (paper: 3 ... 300, best 210).

``PfeifferNet`` — Pfeiffer et al. 2017, "From perception to decision" (ref. [17])
    A 1D residual CNN on a 2D laser scan (one range per beam): a strided convolution, a max-pool, two residual
    blocks, an average pool, then the raw target (3 values) is concatenated *directly* to the flattened scan
    features (no lifting layer: the difference the paper's Remark 2 and Fig. 8 are about) before FC layers
    ``1024, 1024, 512`` (ReLU) and a linear ``2`` output. Ref. [17] is not in ``shared/papers``: the layer sizes
    (conv 7/stride 3 with 64 filters, pool 3, two blocks of 3-wide convolutions, FC 1024-1024-512) are taken
    from our reading of that paper's architecture figure; every one is a config field.

Conv1d and the paper's 2D convolutions
    The paper (Keras) feeds the cloud as a ``1080 x 3`` single-channel image to 2D convolutions. A 2D kernel of
    shape ``(k, 3)`` that spans the three coordinates with valid padding along them is *exactly* a 1D
    convolution over the 1080 points with the coordinates as 3 input channels and kernel ``k`` (same weights,
    same outputs, width-1 feature maps afterwards, where every later ``(k, 1)`` 2D kernel is again a 1D one).
    We implement that form with ``Conv1d``: measured on this project's 2-core machine, ~300 training samples/s
    versus ~70 for the same network as ``Conv2d`` (batch 64, Adam). Fig. 5's exact kernel sizes are not in the
    text; ours follow ref. [17], which Fig. 5 says it is built on (7-wide stride-3 first layer, 3-wide others).

Both models clean their input inside ``forward`` (so training, the controller and a TorchScript export agree):
NaN -> 0 and coordinates clipped to ``±cloud_clip`` for the cloud; NaN/inf -> ``max_range`` for the scan;
then fixed scales (``cloud_scale``, ``max_range``, ``target_xy_scale``). Commands come out in SI units.

Sizes: ``NavCNNConfig.preset("paper")`` has 1,896,714 parameters (64 filters, FC 1024-1024-512, target 210);
``"compact"`` 172,202 (32 filters, FC 256-256-128). ``PfeifferConfig.preset("paper")`` 4,251,266 (its first FC
layer reads 40 x 64 scan features + 3), ``"compact"`` 178,370 (32 filters, 8 positions, FC 256-256-128).
"""

from __future__ import annotations

from typing import Literal

import torch
from pydantic import BaseModel, ConfigDict, Field, field_validator
from torch import nn

from lidarnav.errors import ConfigError
from lidarnav.learning.dataset import SCAN_BINS
from lidarnav.learning.memory import MemoryConfig as _Memory

__all__ = [
    "NavCNN",
    "NavCNNConfig",
    "PfeifferConfig",
    "PfeifferNet",
    "ResBlock1d",
    "build_model",
    "count_parameters",
    "describe",
    "model_config_from_dict",
]


# ---------------------------------------------------------------------------------------------------------
# configs
# ---------------------------------------------------------------------------------------------------------
class _ModelConfig(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    channels: int = Field(64, ge=1, description="filters of every convolution")
    conv1_kernel: int = Field(7, ge=1, description="width of the first (strided) convolution")
    conv1_stride: int = Field(3, ge=1)
    kernel: int = Field(3, ge=1, description="width of the other convolutions (odd keeps the length)")
    pool_kernel: int = Field(3, ge=1, description="max-pool window")
    pool_stride: int = Field(2, ge=1)
    n_res_blocks: int = Field(1, ge=0, description="basic residual blocks in the ResNet module")
    feature_length: int = Field(1, ge=1, description="positions left by the average pool (1 = global)")
    batch_norm: bool = True
    fc: tuple[int, ...] = Field((1024, 1024, 512), description="FC widths after the concatenation")
    n_relu_fc: int = Field(2, ge=0, description="how many of the FC layers have a ReLU (the rest are linear)")

    @field_validator("fc")
    @classmethod
    def _fc_positive(cls, v: tuple[int, ...]) -> tuple[int, ...]:
        if len(v) < 1 or any(int(w) < 1 for w in v):
            raise ValueError(f"fc must be a non-empty list of positive widths, got {v!r}")
        return tuple(int(w) for w in v)

    @classmethod
    def preset(cls, size: str = "paper", **overrides):
        presets = cls._presets()
        if size not in presets:
            raise ConfigError(f"{cls.__name__}: unknown size {size!r}; sizes: {sorted(presets)}")
        try:
            return cls(**{**presets[size], **overrides})
        except ValueError as e:
            raise ConfigError(f"{cls.__name__} ({size}): {e}") from e

    @classmethod
    def _presets(cls) -> dict[str, dict]:
        return {"paper": {}}


class NavCNNConfig(_ModelConfig):
    """Paper 000's navigation control CNN. Defaults are the ``paper`` size (~1.9 M parameters)."""

    kind: Literal["navcnn"] = "navcnn"
    n_points: int = Field(1080, ge=1, description="points of the preprocessed cloud (paper: 1080)")
    target_width: int = Field(210, ge=1, description="width of the linear target-lifting layer (Fig. 8)")
    cloud_scale: float = Field(6.0, gt=0, description="metres mapped to 1 (the paper000 crop box half-size)")
    cloud_clip: float = Field(50.0, gt=0, description="coordinates are clipped to ±this (m) before scaling")
    target_xy_scale: float = Field(5.0, gt=0, description="metres mapped to 1 for X_d, Y_d")
    # short-term memory (``lidarnav.learning.memory``; 0 = the paper's memoryless input): the input is the
    # n_points of the current sweep followed by memory_points remembered points the sweep cannot see now
    memory_points: int = Field(0, ge=0, description="remembered points appended to the input (0: none)")
    memory_steps: int = Field(_Memory.steps, ge=1, description="past inputs remembered (10 Hz)")
    memory_radius: float = Field(_Memory.radius, gt=0, description="m around the LiDAR")
    memory_slope: float = Field(_Memory.slope, ge=0, description="tan of the lowest beam's depression")
    memory_margin: float = Field(_Memory.margin, description="m: points below (cone + this) count as unseen")
    # the planar scan as points (``lidarnav.learning.scan_points``; 0 = none): appended after the memory points
    scan_points: int = Field(0, ge=0, description="points made from the 720-bin scan (a divisor of 720; 0: none)")
    scan_range: float = Field(6.0, gt=0, description="m: scan ranges clipped here (the crop box half-size)")
    scan_z: float = Field(0.0, description="m, LiDAR frame: height given to the scan points")

    @field_validator("scan_points")
    @classmethod
    def _scan_points_divide(cls, v: int) -> int:
        if v and SCAN_BINS % v:
            raise ValueError(f"scan_points must divide the scan's {SCAN_BINS} bins, got {v}")
        return v

    @property
    def input_points(self) -> int:
        """Length of the model's point sequence: the sweep's points, the memory's, the scan's."""
        return self.n_points + self.memory_points + self.scan_points

    @classmethod
    def _presets(cls) -> dict[str, dict]:
        return {
            "paper": {},
            "compact": {"channels": 32, "fc": (256, 256, 128)},
            "compact-memory": {"channels": 32, "fc": (256, 256, 128), "memory_points": 192},
            "compact-memory-scan": {"channels": 32, "fc": (256, 256, 128), "memory_points": 192, "scan_points": 360},
        }


class PfeifferConfig(_ModelConfig):
    """Ref. [17]'s residual scan CNN, target concatenated before the FC layers. Defaults: the ``paper`` size."""

    kind: Literal["pfeiffer"] = "pfeiffer"
    n_beams: int = Field(720, ge=1, description="beams of the input scan (ours: 360° at 0.5°)")
    n_res_blocks: int = Field(2, ge=0)
    feature_length: int = Field(40, ge=1, description="positions after the average pool (720/3/3/2 = 40)")
    n_relu_fc: int = Field(3, ge=0, description="ref. [17]: all three hidden FC layers are ReLU")
    max_range: float = Field(10.0, gt=0, description="ranges and no-returns clipped here, scaled to 1 (dataset: 10)")
    target_xy_scale: float = Field(5.0, gt=0)

    @classmethod
    def _presets(cls) -> dict[str, dict]:
        return {
            "paper": {},
            "compact": {"channels": 32, "feature_length": 8, "fc": (256, 256, 128)},
        }


ModelConfig = NavCNNConfig | PfeifferConfig
_CONFIGS: dict[str, type[_ModelConfig]] = {"navcnn": NavCNNConfig, "pfeiffer": PfeifferConfig}


def model_config_from_dict(d: dict) -> ModelConfig:
    """A model config from its ``model_dump()`` (``kind`` picks the class)."""
    if not isinstance(d, dict) or not isinstance(d.get("kind"), str) or d["kind"] not in _CONFIGS:
        raise ConfigError(f"model config needs kind in {sorted(_CONFIGS)}, got {d!r:.200}")
    if not all(isinstance(k, str) for k in d):
        raise ConfigError(f"model config keys must be strings, got {sorted(map(repr, d))}")
    try:
        return _CONFIGS[d["kind"]](**d)
    except ValueError as e:
        raise ConfigError(f"model config ({d['kind']}): {e}") from e


# ---------------------------------------------------------------------------------------------------------
# layers
# ---------------------------------------------------------------------------------------------------------
class ResBlock1d(nn.Module):
    """Basic residual block: conv-BN-ReLU-conv-BN, identity skip, ReLU (He et al. 2016)."""

    def __init__(self, channels: int, kernel: int = 3, batch_norm: bool = True) -> None:
        super().__init__()
        pad = kernel // 2
        self.conv1 = nn.Conv1d(channels, channels, kernel, padding=pad, bias=not batch_norm)
        self.bn1 = nn.BatchNorm1d(channels) if batch_norm else nn.Identity()
        self.conv2 = nn.Conv1d(channels, channels, kernel, padding=pad, bias=not batch_norm)
        self.bn2 = nn.BatchNorm1d(channels) if batch_norm else nn.Identity()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = torch.relu(self.bn1(self.conv1(x)))
        y = self.bn2(self.conv2(y))
        if y.shape[-1] != x.shape[-1]:  # even kernels change the length by one
            y = y[..., : x.shape[-1]]
        return torch.relu(x + y)


def _conv_block(c_in: int, c_out: int, kernel: int, stride: int, batch_norm: bool) -> nn.Sequential:
    """Paper 000 Fig. 5 order: convolution -> ReLU -> batch normalisation."""
    layers: list[nn.Module] = [nn.Conv1d(c_in, c_out, kernel, stride=stride, padding=kernel // 2), nn.ReLU()]
    if batch_norm:
        layers.append(nn.BatchNorm1d(c_out))
    return nn.Sequential(*layers)


def _signal_cnn(c_in: int, cfg: _ModelConfig, two_blocks: bool) -> nn.Sequential:
    layers: list[nn.Module] = [_conv_block(c_in, cfg.channels, cfg.conv1_kernel, cfg.conv1_stride, cfg.batch_norm)]
    if two_blocks:
        layers.append(_conv_block(cfg.channels, cfg.channels, cfg.kernel, 1, cfg.batch_norm))
    layers.append(nn.MaxPool1d(cfg.pool_kernel, stride=cfg.pool_stride, padding=cfg.pool_kernel // 2))
    layers += [ResBlock1d(cfg.channels, cfg.kernel, cfg.batch_norm) for _ in range(cfg.n_res_blocks)]
    layers.append(nn.AdaptiveAvgPool1d(cfg.feature_length))
    layers.append(nn.Flatten())
    return nn.Sequential(*layers)


def _fc_head(n_in: int, widths: tuple[int, ...], n_relu: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i, w in enumerate(widths):
        layers.append(nn.Linear(n_in, w))
        if i < n_relu:
            layers.append(nn.ReLU())
        n_in = w
    layers.append(nn.Linear(n_in, 2))
    return nn.Sequential(*layers)


# ---------------------------------------------------------------------------------------------------------
# models
# ---------------------------------------------------------------------------------------------------------
class NavCNN(nn.Module):
    """``forward(cloud (B, n_points, 3) robot frame [m], target (B, 3) = (X_d, Y_d, θ_d)) -> (B, 2) = (v, ω)``."""

    input_field = "cloud"

    def __init__(self, config: NavCNNConfig | None = None) -> None:
        super().__init__()
        self.config = config or NavCNNConfig()
        c = self.config
        self.cloud_scale = float(c.cloud_scale)
        self.cloud_clip = float(c.cloud_clip)
        self.target_xy_scale = float(c.target_xy_scale)
        self.features = _signal_cnn(3, c, two_blocks=True)
        self.target_fc = nn.Linear(3, c.target_width)  # linear activation (Fig. 7)
        self.head = _fc_head(c.channels * c.feature_length + c.target_width, c.fc, c.n_relu_fc)

    def forward(self, cloud: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        x = torch.nan_to_num(cloud, nan=0.0, posinf=self.cloud_clip, neginf=-self.cloud_clip)
        x = x.clamp(-self.cloud_clip, self.cloud_clip) / self.cloud_scale
        f = self.features(x.transpose(1, 2))
        t = _scale_target(target, self.target_xy_scale)
        return self.head(torch.cat([f, self.target_fc(t)], dim=1))


class PfeifferNet(nn.Module):
    """``forward(scan (B, n_beams) ranges [m], target (B, 3)) -> (B, 2)``; the target joins the scan features raw."""

    input_field = "scan"

    def __init__(self, config: PfeifferConfig | None = None) -> None:
        super().__init__()
        self.config = config or PfeifferConfig()
        c = self.config
        self.max_range = float(c.max_range)
        self.target_xy_scale = float(c.target_xy_scale)
        self.features = _signal_cnn(1, c, two_blocks=False)
        self.head = _fc_head(c.channels * c.feature_length + 3, c.fc, c.n_relu_fc)

    def forward(self, scan: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        r = torch.nan_to_num(scan, nan=self.max_range, posinf=self.max_range, neginf=0.0)
        r = r.clamp(0.0, self.max_range) / self.max_range
        f = self.features(r.unsqueeze(1))
        return self.head(torch.cat([f, _scale_target(target, self.target_xy_scale)], dim=1))


def _scale_target(target: torch.Tensor, xy_scale: float) -> torch.Tensor:
    t = torch.nan_to_num(target, nan=0.0, posinf=1e3, neginf=-1e3).clamp(-1e3, 1e3)
    return torch.cat([t[:, :2] / xy_scale, t[:, 2:3]], dim=1)


_MODELS: dict[str, type[nn.Module]] = {"navcnn": NavCNN, "pfeiffer": PfeifferNet}


def build_model(config: ModelConfig | dict | str, size: str = "paper", **overrides) -> nn.Module:
    """A model from a config object, its dict, or a kind name (``"navcnn"``/``"pfeiffer"``) + size + overrides."""
    if isinstance(config, str):
        if config not in _CONFIGS:
            raise ConfigError(f"unknown model kind {config!r}; kinds: {sorted(_CONFIGS)}")
        config = _CONFIGS[config].preset(size, **overrides)
    elif isinstance(config, dict):
        config = model_config_from_dict(config)
    return _MODELS[config.kind](config)


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def describe(model: nn.Module) -> str:
    """Parameter counts per top-level part and in total (what ``train_il`` prints)."""
    parts = [f"{name}={count_parameters(m):,}" for name, m in model.named_children()]
    return f"{type(model).__name__}: {count_parameters(model):,} parameters ({', '.join(parts)})"
